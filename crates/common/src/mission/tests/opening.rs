//! The pass centred on the gate's opening in the depth maps once the tag is below the view.

use super::*;
use crate::avoidance::{LocalPose, OpeningView};

/// A map's view of gate 0's 1 m opening whose centre is `centre_m` right of the camera and
/// whose plane is `distance_m` ahead.
fn view(centre_m: f64, distance_m: f64) -> OpeningView {
    OpeningView { left_tan: Some((centre_m - 0.5) / distance_m), right_tan: Some((centre_m + 0.5) / distance_m) }
}

fn report_of(t: f64, opening: OpeningView) -> ObstacleReport {
    ObstacleReport {
        frame_time_s: t,
        side: ObstacleSide::Clear,
        analysis: MaskAnalysis::default(),
        watch: Watch::default(),
        scan: Scan::default(),
        opening: Some(opening),
    }
}

/// The test gate's opening (z* = 1 m, so its plane 1 m ahead at the climb's end).
fn opening_report(t: f64, centre_m: f64) -> ObstacleReport {
    report_of(t, view(centre_m, 1.0))
}

fn fly_at(m: &mut Mission, t: f64, alt: f64, report: Option<ObstacleReport>, pose: Option<LocalPose>) -> MissionOutput {
    let vehicle = VehicleState { armed: true, offboard: true, landed: false, altitude_m: alt, pose };
    m.step(t, &StepInput { vehicle, tags: &[], obstacle: report.as_ref() })
}

fn fly(m: &mut Mission, t: f64, alt: f64, report: Option<ObstacleReport>) -> MissionOutput {
    fly_at(m, t, alt, report, None)
}

/// Climbs gate 0 (z* 1 m, climb 0.5 m) with the paper's rule (`avoidance`) or none.
fn to_the_climb_end(avoidance: bool, last: &'static str) -> (Mission, f64) {
    let mut rows = to_search();
    rows.extend([
        (2.1, step(FLY, 1.0, View::AtGoal(0)), "track"),
        (2.8, step(FLY, 1.0, View::AtGoal(0)), "track"),
        (3.3, step(FLY, 1.0, View::AtGoal(0)), "pass-climb"),
        (3.9, step(FLY, 1.49, View::Nothing), last),
    ]);
    let (m, _) = run(mission_with(params(), avoidance), &rows);
    (m, 3.9)
}

#[test]
fn the_wait_centres_on_the_opening_then_the_leg_keeps_centring() {
    let (mut m, mut t) = to_the_climb_end(true, "pass-wait");
    // The opening's centre 0.2 m to the right: the hover slides right, and waits.
    for _ in 0..5 {
        t += 0.1;
        let sp = fly(&mut m, t, 1.5, Some(opening_report(t, 0.2))).setpoint.expect("sp");
        assert!(sp.right_m_s > 0.1 && sp.forward_m_s == 0.0, "{sp:?}");
        assert_eq!(m.state().name(), "pass-wait");
    }
    // Centred: through.
    t += 0.1;
    fly(&mut m, t, 1.5, Some(opening_report(t, 0.03)));
    assert_eq!(m.state().name(), "pass-forward");
    // The leg steers on the last view while it is fresh; from under 1 m of the gate's
    // plane the posts are beside the view, and a map's opening is not taken.
    t += 0.1;
    let sp = fly(&mut m, t, 1.5, Some(opening_report(t, -0.3))).setpoint.expect("sp");
    assert!(sp.right_m_s > 0.0 && sp.forward_m_s > 0.0, "{sp:?}");
    t += 1.0;
    assert_eq!(fly(&mut m, t, 1.5, None).setpoint.expect("sp").right_m_s, 0.0);
}

#[test]
fn a_view_is_placed_where_it_was_seen_and_must_fit_the_gate() {
    let (mut m, mut t) = to_the_climb_end(true, "pass-wait");
    let pose = |east_m: f64| Some(LocalPose { north_m: 0.0, east_m, yaw_rad: 0.0 });
    // Seen 0.2 m to the right; the vehicle then slides 0.1 m right: half the error is left.
    t += 0.1;
    let first = fly_at(&mut m, t, 1.5, Some(opening_report(t, 0.2)), pose(0.0)).setpoint.expect("sp");
    t += 0.1;
    let later = fly_at(&mut m, t, 1.5, None, pose(0.1)).setpoint.expect("sp");
    assert!((later.right_m_s - first.right_m_s / 2.0).abs() < 1e-9, "{first:?} {later:?}");
    // Posts whose spread puts them 2 m away are not this gate's at 1 m: not taken.
    let (mut m, mut t) = to_the_climb_end(true, "pass-wait");
    t += 0.1;
    let sp = fly(&mut m, t, 1.5, Some(report_of(t, view(0.2, 2.0)))).setpoint.expect("sp");
    assert_eq!(sp.right_m_s, 0.0, "{sp:?}");
    // One post in view: placed half the gate's width beside it.
    t += 0.1;
    let one = OpeningView { left_tan: Some(-0.3), right_tan: None };
    let sp = fly(&mut m, t, 1.5, Some(report_of(t, one))).setpoint.expect("sp");
    assert!(sp.right_m_s > 0.0, "the opening's centre 0.2 m right: {sp:?}");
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
