//! The moving-obstacle rule in the mission: a yield while servoing, the interrupted
//! manoeuvre resumed, and the wait at a gate whose opening is blocked.

use super::*;
use crate::avoidance::{Body, Manoeuvre, MotionParams};

fn mission_moving(p: MissionParams) -> Mission {
    mission_with(p, true).with_motion(MotionParams::default())
}

/// A depth report at `t` whose watch sees one body centred at `u` with `inverse_depth`,
/// and `ahead` straight ahead.
fn watched(t: f64, u: Option<f64>, inverse_depth: f64, ahead: Option<f64>) -> ObstacleReport {
    let body = u.map(|u| Body { u, width: 0.1, inverse_depth });
    ObstacleReport {
        frame_time_s: t,
        side: ObstacleSide::Clear,
        analysis: MaskAnalysis::default(),
        watch: Watch { bodies: [body, None, None, None], ahead_inverse_depth: ahead },
        scan: Scan::default(),
        opening: None,
    }
}

fn fly(m: &mut Mission, t: f64, alt: f64, view: View, report: Option<ObstacleReport>) -> MissionOutput {
    let tags = view.tags();
    let vehicle = VehicleState { armed: true, offboard: true, landed: false, altitude_m: alt, pose: None };
    m.step(t, &StepInput { vehicle, tags: &tags, obstacle: report.as_ref() })
}

#[test]
fn a_body_walking_toward_the_line_makes_the_servo_yield_until_it_has_passed() {
    let (mut m, _) = run(mission_moving(params()), &to_search());
    let mut t = 2.0;
    // Tracking a far tag; a body walks in from the left at 0.3 widths/s.
    for k in 0..8 {
        t += 0.1;
        let out = fly(&mut m, t, 1.0, View::FarLeft(0), Some(watched(t, Some(0.1 + 0.03 * k as f64), 500.0, None)));
        if matches!(m.state(), MissionState::Avoid { manoeuvre: Manoeuvre::Yield, .. }) {
            assert_eq!(out.setpoint, Some(BodyVelocitySetpoint::HOLD), "a yield holds");
            break;
        }
    }
    assert!(m.is_yielding(), "yields once the watch has seen it walk in: {:?}", m.state());
    // It keeps walking (the yield holds), then stands still: the yield ends.
    for k in 0..3 {
        t += 0.1;
        fly(&mut m, t, 1.0, View::FarLeft(0), Some(watched(t, Some(0.5 + 0.03 * k as f64), 500.0, None)));
        assert!(m.is_yielding(), "still walking: still yielding");
    }
    for _ in 0..14 {
        t += 0.1;
        fly(&mut m, t, 1.0, View::FarLeft(0), Some(watched(t, Some(0.8), 500.0, None)));
    }
    assert!(!m.is_yielding(), "what stands still is the static rule's: {:?}", m.state());
    assert!(m.yield_time_s() > 0.3, "the time held is counted: {}", m.yield_time_s());
    // The paper's rule alone never yields.
    let (mut s, _) = run(mission_with(params(), true), &to_search());
    for k in 0..8 {
        let t = 2.1 + 0.1 * k as f64;
        fly(&mut s, t, 1.0, View::FarLeft(0), Some(watched(t, Some(0.1 + 0.03 * k as f64), 500.0, None)));
    }
    assert!(!s.is_yielding() && !s.motion_enabled());
}

/// Climbs gate 0 (z* 1 m, climb 0.5 m) and returns the mission in its wait and the time.
fn to_the_wait() -> (Mission, f64) {
    let mut rows = to_search();
    rows.extend([
        (2.1, step(FLY, 1.0, View::AtGoal(0)), "track"),
        (2.8, step(FLY, 1.0, View::AtGoal(0)), "track"),
        (3.3, step(FLY, 1.0, View::AtGoal(0)), "pass-climb"),
        (3.9, step(FLY, 1.49, View::Nothing), "pass-wait"),
    ]);
    let (m, _) = run(mission_moving(params()), &rows);
    (m, 3.9)
}

#[test]
fn a_blocked_opening_holds_the_pass_until_it_clears() {
    let (mut m, mut t) = to_the_wait();
    // Something 1.1 m ahead (nearer than the gate's 1 m plus the 0.4 m margin) stands in it.
    let near = CALIBRATED_SCALE_F64 / 1.1;
    for _ in 0..12 {
        t += 0.1;
        let out = fly(&mut m, t, 1.5, View::Nothing, Some(watched(t, None, 0.0, Some(near))));
        assert_eq!(m.state().name(), "pass-wait");
        assert_eq!(out.setpoint.map(|s| s.forward_m_s), Some(0.0), "waits in front of the opening");
    }
    // Nearer than the goal distance (the hover drifted): it backs away.
    t += 0.1;
    let out = fly(&mut m, t, 1.5, View::Nothing, Some(watched(t, None, 0.0, Some(CALIBRATED_SCALE_F64 / 0.7))));
    assert!(out.setpoint.expect("sp").forward_m_s < 0.0, "{out:?}");
    // It leaves: through the gate after enough clear maps for the watch.
    let far = CALIBRATED_SCALE_F64 / 4.0;
    let mut went = None;
    for k in 0..10 {
        t += 0.1;
        fly(&mut m, t, 1.5, View::Nothing, Some(watched(t, None, 0.0, Some(far))));
        if m.state().name() == "pass-forward" {
            went = Some(k + 1);
            break;
        }
    }
    let p = MotionParams::default();
    assert_eq!(went, Some(p.min_reports.max(p.clear_reports) as usize), "clear maps needed");
}

#[test]
fn after_a_long_wait_the_vehicle_servos_to_the_tag_again() {
    let (mut m, mut t) = to_the_wait();
    let near = CALIBRATED_SCALE_F64 / 1.1;
    for _ in 0..30 {
        t += 0.1;
        fly(&mut m, t, 1.5, View::Nothing, Some(watched(t, None, 0.0, Some(near))));
    }
    let far = CALIBRATED_SCALE_F64 / 4.0;
    for _ in 0..5 {
        t += 0.1;
        fly(&mut m, t, 1.5, View::Nothing, Some(watched(t, None, 0.0, Some(far))));
    }
    assert!(
        matches!(m.state(), MissionState::Search { gate: 0, phase: SearchPhase::Hinted(SearchHint::Down), .. }),
        "down to the tag of the same gate: {:?}",
        m.state()
    );
}

#[test]
fn an_opening_that_never_clears_lands_the_vehicle() {
    let (mut m, mut t) = to_the_wait();
    let near = CALIBRATED_SCALE_F64 / 1.1;
    let wait = MotionParams::default().gate_wait_s;
    while t < 3.9 + wait + 0.5 {
        t += 0.1;
        fly(&mut m, t, 1.5, View::Nothing, Some(watched(t, None, 0.0, Some(near))));
    }
    match m.state() {
        MissionState::Land { outcome: Outcome::GateBlocked(why) } => assert!(why.contains("gate 1"), "{why}"),
        other => panic!("lands after {wait} s: {other:?}"),
    }
}

/// The static rule does not check the opening: its wait only centres on it, and with no
/// map of it goes on.
#[test]
fn without_the_rule_the_climb_goes_through_without_a_gate_check() {
    let mut rows = to_search();
    rows.extend([
        (2.1, step(FLY, 1.0, View::AtGoal(0)), "track"),
        (2.8, step(FLY, 1.0, View::AtGoal(0)), "track"),
        (3.3, step(FLY, 1.0, View::AtGoal(0)), "pass-climb"),
        (3.9, step(FLY, 1.49, View::Nothing), "pass-wait"),
        (4.6, step(FLY, 1.5, View::Nothing), "pass-forward"),
    ]);
    run(mission_with(params(), true), &rows);
}

const CALIBRATED_SCALE_F64: f64 = crate::avoidance::CALIBRATED_SCALE;
