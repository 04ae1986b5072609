//! The memory's near guard in the mission: what a map shows a few decimetres away pushes a
//! search's setpoint away from it, and maps from the takeoff (the floor just ahead) are
//! not remembered.

use super::*;
use crate::avoidance::{LocalPose, SCAN_BANDS};

/// A CLEAR report whose scan has something `depth_m` straight ahead.
fn near_ahead(t: f64, depth_m: f32) -> ObstacleReport {
    let mut scan = Scan::default();
    scan.bands[SCAN_BANDS / 2] = Some(MemoryParams::default().inverse_depth_scale as f32 / depth_m);
    scan.bands[SCAN_BANDS / 2 - 1] = scan.bands[SCAN_BANDS / 2];
    ObstacleReport {
        frame_time_s: t,
        side: ObstacleSide::Clear,
        analysis: MaskAnalysis::default(),
        watch: Watch::default(),
        scan,
        opening: None,
    }
}

fn step_at(m: &mut Mission, t: f64, alt: f64, report: Option<&ObstacleReport>) -> MissionOutput {
    let pose = Some(LocalPose::default());
    let vehicle = VehicleState { armed: true, offboard: true, landed: false, altitude_m: alt, pose };
    m.step(t, &StepInput { vehicle, tags: &[], obstacle: report })
}

/// A mission taken off, with a near map shown during its takeoff; it is searching at t = 2.
fn searching_after_a_near_takeoff_map() -> Mission {
    let mut m = mission_with(params(), true).with_memory(MemoryParams::first_map_counts());
    m.command(0.0, OperatorCommand::Start).expect("start");
    step_at(&mut m, 0.5, 0.0, None);
    assert_eq!(m.state().name(), "takeoff");
    step_at(&mut m, 1.0, 0.4, Some(&near_ahead(1.0, 0.3)));
    step_at(&mut m, 2.0, 1.0, None);
    assert_eq!(m.state().name(), "search");
    m
}

#[test]
fn a_map_from_the_takeoff_is_not_remembered() {
    let mut m = searching_after_a_near_takeoff_map();
    let sp = step_at(&mut m, 2.1, 1.0, None).setpoint.expect("a setpoint");
    assert_eq!((sp.forward_m_s, sp.right_m_s), (0.0, 0.0), "a turn in place: {sp:?}");
    assert!(sp.yaw_rate_rad_s != 0.0);
}

#[test]
fn something_near_ahead_pushes_a_search_back_and_says_so() {
    let mut m = searching_after_a_near_takeoff_map();
    let first = step_at(&mut m, 2.1, 1.0, Some(&near_ahead(2.1, 0.3)));
    let sp = first.setpoint.expect("a setpoint");
    assert!(sp.forward_m_s < 0.0 && sp.yaw_rate_rad_s != 0.0, "backs away while it turns: {sp:?}");
    let second = step_at(&mut m, 2.2, 1.0, None);
    assert!(second.setpoint.expect("a setpoint").forward_m_s < 0.0, "remembered: {second:?}");
    let said = |o: &MissionOutput| o.events.iter().filter(|e| e.message.starts_with("guard:")).count();
    assert_eq!((said(&first), said(&second)), (1, 0), "said once a spell");
}

#[test]
fn without_avoidance_there_is_no_guard() {
    let mut m = mission_with(params(), false).with_memory(MemoryParams::first_map_counts());
    m.command(0.0, OperatorCommand::Start).expect("start");
    step_at(&mut m, 0.5, 0.0, None);
    step_at(&mut m, 2.0, 1.0, None);
    let sp = step_at(&mut m, 2.1, 1.0, Some(&near_ahead(2.1, 0.3))).setpoint.expect("a setpoint");
    assert_eq!((sp.forward_m_s, sp.right_m_s), (0.0, 0.0), "{sp:?}");
}
