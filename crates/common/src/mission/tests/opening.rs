//! The pass centred on the gate's opening in the depth maps once the tag is below the view.

use super::*;
use crate::avoidance::OpeningView;

fn opening_report(t: f64, centre_m: f64) -> ObstacleReport {
    ObstacleReport {
        frame_time_s: t,
        side: ObstacleSide::Clear,
        analysis: MaskAnalysis::default(),
        watch: Watch::default(),
        scan: Scan::default(),
        opening: Some(OpeningView { centre_m, width_m: 1.0, depth_m: 1.2 }),
    }
}

fn fly(m: &mut Mission, t: f64, alt: f64, report: Option<ObstacleReport>) -> MissionOutput {
    let vehicle = VehicleState { armed: true, offboard: true, landed: false, altitude_m: alt, pose: None };
    m.step(t, &StepInput { vehicle, tags: &[], obstacle: report.as_ref() })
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
    // The leg goes on centring while the maps show the posts, and stops when they stop.
    t += 0.1;
    let sp = fly(&mut m, t, 1.5, Some(opening_report(t, -0.1))).setpoint.expect("sp");
    assert!(sp.right_m_s < 0.0 && sp.forward_m_s > 0.0, "{sp:?}");
    t += 1.0;
    assert_eq!(fly(&mut m, t, 1.5, None).setpoint.expect("sp").right_m_s, 0.0);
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
