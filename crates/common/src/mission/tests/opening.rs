//! The pass centred on the gate's opening in the depth maps once the tag is below the view.

use super::*;
use crate::avoidance::LocalPose;
use crate::mission::pass_line::view_of;

/// A view of a 1 m opening whose centre is `centre_m` right of the vehicle, the posts at
/// the gate's distance (z* = 1 m: the servo ended there, and the tests' vehicle flies
/// sideways only).
fn opening_report(t: f64, centre_m: f64) -> ObstacleReport {
    ObstacleReport {
        frame_time_s: t,
        side: ObstacleSide::Clear,
        analysis: MaskAnalysis::default(),
        watch: Watch::default(),
        scan: Scan::default(),
        opening: Some(view_of(centre_m, 1.0, 1.0)),
    }
}

/// The estimate's pose `right_m` east of the start, facing north (right is east).
fn pose(right_m: f64) -> Option<LocalPose> {
    Some(LocalPose { north_m: 0.0, east_m: right_m, yaw_rad: 0.0 })
}

fn fly_at(
    m: &mut Mission,
    t: f64,
    alt: f64,
    right_m: f64,
    view: View,
    report: Option<ObstacleReport>,
) -> MissionOutput {
    let vehicle = VehicleState { armed: true, offboard: true, landed: false, altitude_m: alt, pose: pose(right_m) };
    m.step(t, &StepInput { vehicle, tags: &view.tags(), obstacle: report.as_ref() })
}

fn fly(m: &mut Mission, t: f64, alt: f64, report: Option<ObstacleReport>) -> MissionOutput {
    fly_at(m, t, alt, 0.0, View::Nothing, report)
}

/// Climbs gate 0 (z* 1 m, climb 0.5 m) with the paper's rule (`avoidance`) or none, the
/// estimate's pose at the origin.
fn to_the_climb_end(avoidance: bool, last: &'static str) -> (Mission, f64) {
    let (mut m, _) = run(mission_with(params(), avoidance), &to_search());
    for (t, alt, view, want) in [
        (2.1, 1.0, View::AtGoal(0), "track"),
        (2.8, 1.0, View::AtGoal(0), "track"),
        (3.3, 1.0, View::AtGoal(0), "pass-climb"),
        (3.9, 1.49, View::Nothing, last),
    ] {
        fly_at(&mut m, t, alt, 0.0, view, None);
        assert_eq!(m.state().name(), want, "at {t}");
    }
    (m, 3.9)
}

#[test]
fn the_wait_centres_on_the_opening_then_the_leg_keeps_centring() {
    let (mut m, mut t) = to_the_climb_end(true, "pass-wait");
    // The opening's centre 0.2 m right of where the servo ended: the first view steers
    // nothing, the second agrees with it, and the hover slides right (the estimate
    // follows the command) until centred.
    let (mut right_m, start) = (0.0, t);
    let mut sliding = 0;
    while m.state().name() == "pass-wait" && t < start + 3.0 {
        t += 0.1;
        let sp = fly_at(&mut m, t, 1.5, right_m, View::Nothing, Some(opening_report(t, 0.2 - right_m))).setpoint;
        let sp = sp.expect("sp");
        if m.state().name() == "pass-wait" {
            assert_eq!(sp.forward_m_s, 0.0, "{sp:?}");
        }
        if sp.right_m_s > 0.0 {
            sliding += 1;
        }
        right_m += 0.1 * sp.right_m_s;
    }
    assert_eq!(m.state().name(), "pass-forward", "through once centred");
    assert!(sliding >= 3 && (right_m - 0.2).abs() <= 0.07, "{sliding} steps sliding, at {right_m:.3} m");
    // Once the posts are out of view, the leg holds the line through the opening's centre
    // on the estimate: a vehicle the estimate puts 0.1 m left of it steers right.
    t += 0.5;
    let sp = fly_at(&mut m, t, 1.5, 0.1, View::Nothing, None).setpoint.expect("sp");
    assert!(sp.right_m_s > 0.05 && sp.forward_m_s > 0.0, "{sp:?}");
}

#[test]
fn an_opening_never_centred_or_never_seen_does_not_hold_the_pass() {
    // Never centred (the maps keep it 0.2 m off): through after the centring's limit.
    let (mut m, mut t) = to_the_climb_end(true, "pass-wait");
    let start = t;
    while m.state().name() == "pass-wait" && t < start + 5.0 {
        t += 0.1;
        fly(&mut m, t, 1.5, Some(opening_report(t, 0.2)));
    }
    assert_eq!(m.state().name(), "pass-forward");
    assert!(t - start > 1.0 && t - start < 2.0, "{}", t - start);
    // Never seen (a network that misses the posts): through, as before the hold.
    let (mut m, mut t) = to_the_climb_end(true, "pass-wait");
    while m.state().name() == "pass-wait" && t < start + 5.0 {
        t += 0.1;
        let sp = fly(&mut m, t, 1.5, None).setpoint.expect("sp");
        assert_eq!(sp.right_m_s, 0.0);
    }
    assert_eq!(m.state().name(), "pass-forward");
    assert!(t - start < 1.0, "{}", t - start);
}

#[test]
fn views_that_are_not_the_gates_opening_steer_nothing() {
    // What a network's map of thin posts showed in docs/eval/network-27000/: an opening
    // whose centre jumps about from one map to the next. None steers, and the pass goes
    // through on the estimate as if no map had shown the opening.
    // As the centre the edges give: off the axis, then one far from the next each time.
    let wrong = [0.43, 0.3, -0.05, 0.2, -0.12, 0.1].map(|c| view_of(c, 1.0, 1.0));
    let (mut m, mut t) = to_the_climb_end(true, "pass-wait");
    let start = t;
    for view in wrong.iter().cycle() {
        if m.state().name() != "pass-wait" || t > start + 5.0 {
            break;
        }
        t += 0.1;
        let report = ObstacleReport { opening: Some(*view), ..opening_report(t, 0.0) };
        let sp = fly(&mut m, t, 1.5, Some(report)).setpoint.expect("sp");
        assert_eq!(sp.right_m_s, 0.0, "{view:?} steered: {sp:?}");
    }
    assert_eq!(m.state().name(), "pass-forward");
    assert!(t - start < 1.0, "the wait did not wait for them: {}", t - start);
}

#[test]
fn without_avoidance_there_is_no_map_and_no_wait() {
    let (m, _) = to_the_climb_end(false, "pass-forward");
    assert_eq!(m.state().name(), "pass-forward");
}

#[test]
fn with_the_centring_off_the_pass_flies_as_before() {
    let p = MissionParams { pass_centre_on_opening: false, ..params() };
    let mut rows = to_search();
    rows.extend([
        (2.1, step(FLY, 1.0, View::AtGoal(0)), "track"),
        (2.8, step(FLY, 1.0, View::AtGoal(0)), "track"),
        (3.3, step(FLY, 1.0, View::AtGoal(0)), "pass-climb"),
        (3.9, step(FLY, 1.49, View::Nothing), "pass-forward"),
    ]);
    let (mut m, _) = run(mission_with(p, true), &rows);
    let sp = fly(&mut m, 4.0, 1.5, Some(opening_report(4.0, 0.2))).setpoint.expect("sp");
    assert_eq!(sp.right_m_s, 0.0, "the opening steers nothing: {sp:?}");
}
