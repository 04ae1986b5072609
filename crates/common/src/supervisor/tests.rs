//! Every rule of the supervisor on a manual clock: the test says what the loop saw and
//! when, and checks what the supervisor decided.

use super::*;
use crate::avoidance::{DecisionParams, ManoeuvreParams};
use crate::ibvs::IbvsParams;
use crate::mission::{GatePlan, MissionParams, Outcome, SearchHint, VehicleRequest};

fn mission() -> Mission {
    // The gate's geometry does not matter to the supervisor's rules.
    let p = MissionParams { gates: vec![GatePlan::standard(0, 0.16, SearchHint::Left)], ..MissionParams::default() };
    Mission::new(p, IbvsParams::default(), DecisionParams::default(), ManoeuvreParams::default(), true)
        .expect("mission")
}

fn supervisor(autostart: bool) -> Supervisor {
    let params =
        SupervisorParams { runtime: RuntimeSection::default(), autostart, max_time_s: 100.0, depth_expected: true };
    Supervisor::new(params, mission(), 0.0)
}

const FLYING: VehicleState = VehicleState { armed: true, offboard: true, landed: false, altitude_m: 1.0, pose: None };
const ON_GROUND: VehicleState =
    VehicleState { armed: false, offboard: false, landed: true, altitude_m: 0.0, pose: None };

/// Everything healthy at `t`: heartbeat, frame and depth all fresh.
fn healthy(t: f64, vehicle: VehicleState) -> Observed {
    Observed { vehicle, heartbeat_s: Some(t), last_frame_s: Some(t), last_depth_s: Some(t), ..Observed::default() }
}

/// A supervisor whose mission was started at t = 0.5 and is searching for its tag at t = 1.
fn searching() -> Supervisor {
    let mut s = supervisor(false);
    s.tick(0.1, &healthy(0.1, ON_GROUND));
    s.command(0.5, OperatorCommand::Start, true).expect("start");
    let no_tags = StepInput { vehicle: FLYING, tags: &[], obstacle: None };
    s.step(0.6, &no_tags, false); // arming -> takeoff
    let high = VehicleState { altitude_m: 3.0, ..FLYING };
    s.step(0.7, &StepInput { vehicle: high, ..no_tags }, false); // takeoff -> search
    assert_eq!(s.mission().state().name(), "search");
    s
}

fn notes_text(s: &mut Supervisor) -> Vec<String> {
    s.take_notes().into_iter().map(|n| n.text).collect()
}

#[test]
fn autostart_comes_the_configured_delay_after_the_start() {
    let mut s = supervisor(true);
    s.tick(1.0, &healthy(1.0, ON_GROUND));
    s.tick(2.9, &healthy(2.9, ON_GROUND));
    assert_eq!(s.mission_start_s(), None, "2.9 s after the start, the delay is 3 s");
    s.tick(3.0, &healthy(3.0, ON_GROUND));
    assert_eq!(s.mission_start_s(), Some(3.0));
}

#[test]
fn autostart_waits_for_the_autopilot() {
    let mut s = supervisor(true);
    s.tick(5.0, &Observed::default());
    assert_eq!(s.mission_start_s(), None, "no autopilot heard");
    s.tick(6.0, &healthy(6.0, ON_GROUND));
    assert_eq!(s.mission_start_s(), Some(6.0));
}

#[test]
fn autostart_tries_once() {
    let mut s = supervisor(true);
    for k in 0..100 {
        let t = 2.0 + f64::from(k) * 0.1;
        s.tick(t, &healthy(t, ON_GROUND));
    }
    let starts = notes_text(&mut s).iter().filter(|t| t.starts_with("start:")).count();
    assert_eq!(starts, 1);
}

#[test]
fn without_autostart_the_mission_waits_for_the_operator() {
    let mut s = supervisor(false);
    s.tick(10.0, &healthy(10.0, ON_GROUND));
    assert!(s.waiting_for_start());
}

#[test]
fn arm_and_start_are_refused_while_the_autopilot_is_unheard() {
    let mut s = supervisor(false);
    let e = s.command(1.0, OperatorCommand::Start, false).expect_err("unheard");
    assert!(e.0.contains("not been heard"), "{e}");
}

#[test]
fn abort_is_accepted_while_the_autopilot_is_unheard() {
    let mut s = supervisor(false);
    assert_eq!(s.command(1.0, OperatorCommand::Abort, false), Ok(()));
}

#[test]
fn a_lost_heartbeat_lands_the_vehicle() {
    let mut s = searching();
    let seen = Observed { heartbeat_s: Some(1.0), ..healthy(4.1, FLYING) };
    let out = s.tick(4.1, &seen).expect("an output at once");
    assert!(out.requests.contains(&VehicleRequest::Land), "{:?}", out.requests);
}

#[test]
fn a_heartbeat_within_the_limit_raises_nothing() {
    let mut s = searching();
    let seen = Observed { heartbeat_s: Some(1.0), ..healthy(3.9, FLYING) };
    assert_eq!(s.tick(3.9, &seen), None);
}

#[test]
fn a_lost_heartbeat_is_recorded_as_the_failsafe() {
    let mut s = searching();
    s.tick(4.1, &Observed { heartbeat_s: Some(1.0), ..healthy(4.1, FLYING) });
    assert_eq!(s.failsafes(), &[Failsafe::HeartbeatLost]);
}

#[test]
fn a_regained_heartbeat_does_not_resume_the_mission() {
    let mut s = searching();
    s.tick(4.1, &Observed { heartbeat_s: Some(1.0), ..healthy(4.1, FLYING) });
    s.tick(6.0, &healthy(6.0, FLYING));
    assert_eq!(s.mission().state().name(), "land");
}

#[test]
fn a_camera_stall_lands_the_vehicle() {
    let mut s = searching();
    let seen = Observed { last_frame_s: Some(1.0), ..healthy(1.6, FLYING) };
    s.tick(1.6, &seen);
    assert!(
        matches!(s.mission().state(), MissionState::Land { outcome: Outcome::Failsafe(r) } if r.contains("camera"))
    );
}

#[test]
fn a_camera_gap_under_the_limit_raises_nothing() {
    let mut s = searching();
    let seen = Observed { last_frame_s: Some(1.0), ..healthy(1.4, FLYING) };
    assert_eq!(s.tick(1.4, &seen), None);
}

#[test]
fn while_the_camera_is_stalled_the_mission_steps_blind_until_it_ends() {
    let mut s = searching();
    s.tick(1.6, &Observed { last_frame_s: Some(1.0), ..healthy(1.6, FLYING) });
    s.tick(5.0, &Observed { last_frame_s: Some(1.0), ..healthy(5.0, ON_GROUND) });
    assert!(s.mission().outcome().is_some());
}

#[test]
fn a_depth_stall_while_a_gate_is_flown_lands_the_vehicle() {
    let mut s = searching();
    s.tick(4.1, &Observed { last_depth_s: Some(1.0), ..healthy(4.1, FLYING) });
    assert_eq!(s.failsafes(), &[Failsafe::DepthStalled]);
}

#[test]
fn no_depth_stall_before_a_gate_is_flown() {
    let mut s = supervisor(false);
    s.tick(10.0, &Observed { last_depth_s: None, ..healthy(10.0, ON_GROUND) });
    assert!(s.failsafes().is_empty());
}

#[test]
fn no_failsafe_on_the_ground() {
    let mut s = supervisor(false);
    s.tick(10.0, &Observed { heartbeat_s: Some(1.0), last_frame_s: None, ..healthy(10.0, ON_GROUND) });
    assert!(s.failsafes().is_empty());
}

#[test]
fn the_time_limit_lands_and_is_recorded() {
    let mut s = searching();
    s.tick(100.5, &healthy(100.5, FLYING));
    assert!(s.measured(100.5).timed_out);
}

#[test]
fn after_the_time_limit_the_run_ends_when_the_grace_has_passed() {
    let mut s = searching();
    s.tick(100.5, &healthy(100.5, FLYING));
    assert!(s.is_over(130.6, &healthy(130.6, FLYING)));
}

#[test]
fn a_crash_ends_the_run_after_the_configured_delay() {
    let mut s = searching();
    let crashed = Observed { crashed: true, ..healthy(2.0, FLYING) };
    s.tick(2.0, &crashed);
    assert!(!s.is_over(2.9, &crashed));
    assert!(s.is_over(3.1, &crashed));
}

#[test]
fn an_interrupt_on_the_ground_ends_at_once() {
    let mut s = supervisor(false);
    let seen = Observed { interrupted: true, ..healthy(1.0, ON_GROUND) };
    s.tick(1.0, &seen);
    assert!(s.is_over(1.0, &seen));
}

#[test]
fn an_interrupt_in_flight_lands_first() {
    let mut s = searching();
    let seen = Observed { interrupted: true, ..healthy(2.0, FLYING) };
    s.tick(2.0, &seen);
    assert_eq!(s.mission().state().name(), "land");
}

#[test]
fn an_unwatched_mission_ends_with_its_outcome() {
    let mut s = searching();
    s.command(2.0, OperatorCommand::Abort, true).expect("abort");
    s.step(2.1, &StepInput { vehicle: ON_GROUND, tags: &[], obstacle: None }, false);
    assert!(s.is_over(2.1, &healthy(2.1, ON_GROUND)));
}

#[test]
fn a_watched_mission_stays_up_until_the_vehicle_has_disarmed_for_two_seconds() {
    let mut s = searching();
    s.command(2.0, OperatorCommand::Abort, true).expect("abort");
    let landed_armed = VehicleState { armed: true, landed: true, ..FLYING };
    s.step(2.1, &StepInput { vehicle: landed_armed, tags: &[], obstacle: None }, false);
    let watched = |t: f64, v| Observed { watched: true, ..healthy(t, v) };
    s.tick(3.0, &watched(3.0, landed_armed));
    assert!(!s.is_over(3.0, &watched(3.0, landed_armed)));
    s.tick(4.0, &watched(4.0, ON_GROUND));
    assert!(!s.is_over(5.9, &watched(5.9, ON_GROUND)));
    assert!(s.is_over(6.1, &watched(6.1, ON_GROUND)));
}

#[test]
fn flight_time_runs_from_takeoff_to_landing_as_reported() {
    let mut s = supervisor(false);
    s.tick(1.0, &healthy(1.0, ON_GROUND));
    s.tick(2.0, &healthy(2.0, FLYING));
    s.tick(12.0, &healthy(12.0, VehicleState { armed: true, landed: true, ..FLYING }));
    assert!((s.measured(15.0).flight_time_s() - 10.0).abs() < 1e-9);
}

#[test]
fn mission_events_become_notes_on_the_supervisors_clock() {
    let params = SupervisorParams {
        runtime: RuntimeSection::default(),
        autostart: false,
        max_time_s: 100.0,
        depth_expected: false,
    };
    let mut s = Supervisor::new(params, mission(), 50.0);
    s.command(51.0, OperatorCommand::Start, true).expect("start");
    s.step(51.5, &StepInput { vehicle: FLYING, tags: &[], obstacle: None }, false);
    let n = s.take_notes();
    assert!(n.iter().any(|n| n.source == NoteSource::Mission && (n.time_s - 1.5).abs() < 1e-9), "{n:?}");
}

#[test]
fn a_failed_worker_lands_the_vehicle_and_is_noted_with_its_report() {
    let mut s = searching();
    s.take_notes();
    let out = s.worker_failed(2.0, "thread depth panicked: bad map", FLYING).expect("an output at once");
    assert!(out.requests.contains(&VehicleRequest::Land), "{:?}", out.requests);
    assert!(notes_text(&mut s).iter().any(|t| t == "thread depth panicked: bad map"));
}

#[test]
fn a_failed_worker_on_the_ground_is_only_noted() {
    let mut s = supervisor(false);
    assert_eq!(s.worker_failed(2.0, "thread camera panicked", ON_GROUND), None);
}

/// A supervisor tracking its tag at t = 1 (the tag seen squarely, far away).
fn tracking() -> Supervisor {
    let mut s = searching();
    let far = crate::ibvs::DesiredFeatures { a_star: 0.0016, ..crate::ibvs::DesiredFeatures::facing(0.16, 1.2) };
    let tags = [crate::mission::TagObservation { id: 0, corners: far.corners() }];
    s.tick(1.0, &healthy(1.0, FLYING));
    s.step(1.0, &StepInput { vehicle: FLYING, tags: &tags, obstacle: None }, false);
    assert_eq!(s.mission().state().name(), "track");
    s
}

fn track_step(s: &mut Supervisor, t: f64, last_depth_s: f64) -> crate::frames::BodyVelocitySetpoint {
    let far = crate::ibvs::DesiredFeatures { a_star: 0.0016, ..crate::ibvs::DesiredFeatures::facing(0.16, 1.2) };
    let tags = [crate::mission::TagObservation { id: 0, corners: far.corners() }];
    s.tick(t, &Observed { last_depth_s: Some(last_depth_s), ..healthy(t, FLYING) });
    let out = s.step(t, &StepInput { vehicle: FLYING, tags: &tags, obstacle: None }, false);
    out.setpoint.expect("a setpoint while tracking")
}

#[test]
fn late_depth_while_tracking_holds_still_until_depth_returns() {
    let mut s = tracking();
    let hold = RuntimeSection::default().depth_hold_s;
    assert!(track_step(&mut s, 1.1, 1.0).forward_m_s > 0.0, "fresh depth: the servo flies");
    let held = track_step(&mut s, 1.0 + hold + 0.1, 1.0);
    assert_eq!(held, crate::frames::BodyVelocitySetpoint::HOLD, "depth {hold} s late");
    assert_eq!(s.mission().state().name(), "track", "still tracking, not a failsafe");
    assert!(track_step(&mut s, 2.5, 2.45).forward_m_s > 0.0, "depth back: the servo flies again");
    let notes = notes_text(&mut s);
    assert!(notes.iter().any(|n| n.contains("depth late: holding still")), "{notes:?}");
    assert!(notes.iter().any(|n| n.contains("depth back")), "{notes:?}");
}

#[test]
fn a_stopped_mission_with_no_one_watching_ends_without_taking_control_back() {
    let mut s = tracking();
    let posctl = VehicleState { offboard: false, ..FLYING };
    s.tick(2.0, &healthy(2.0, posctl));
    s.step(2.0, &StepInput { vehicle: posctl, tags: &[], obstacle: None }, false);
    assert_eq!(s.mission().state().name(), "stopped");
    assert!(!s.is_over(4.0, &healthy(4.0, posctl)), "the pilot flies; the run lingers");
    let watched = Observed { watched: true, ..healthy(7.5, posctl) };
    assert!(!s.is_over(7.5, &watched), "a ground station may start again");
    assert!(s.is_over(7.5, &healthy(7.5, posctl)), "5 s after stopping, with no one watching");
    // The time limit in this state sends nothing: no land request, no setpoint.
    let out = s.tick(101.0, &healthy(101.0, posctl));
    assert!(out.as_ref().is_none_or(|o| o.requests.is_empty() && o.setpoint.is_none()), "{out:?}");
    assert_eq!(s.mission().state().name(), "done");
}

/// A searching supervisor whose mission holds on a stall (`mission.failsafe = "hold"`).
fn searching_with_hold() -> Supervisor {
    let p = MissionParams {
        gates: vec![GatePlan::standard(0, 0.16, SearchHint::Left)],
        failsafe: crate::mission::FailsafeAction::Hold,
        ..MissionParams::default()
    };
    let m = Mission::new(p, IbvsParams::default(), DecisionParams::default(), ManoeuvreParams::default(), true)
        .expect("mission");
    let params = SupervisorParams {
        runtime: RuntimeSection::default(),
        autostart: false,
        max_time_s: 100.0,
        depth_expected: false,
    };
    let mut s = Supervisor::new(params, m, 0.0);
    s.tick(0.1, &healthy(0.1, ON_GROUND));
    s.command(0.5, OperatorCommand::Start, true).expect("start");
    let no_tags = StepInput { vehicle: FLYING, tags: &[], obstacle: None };
    s.step(0.6, &no_tags, false);
    s.step(0.7, &StepInput { vehicle: VehicleState { altitude_m: 3.0, ..FLYING }, ..no_tags }, false);
    assert_eq!(s.mission().state().name(), "search");
    s
}

/// The outcome the table changes on purpose: with `mission.failsafe = "hold"` a camera
/// stall holds, and a heartbeat loss after it lands (before the table, the hold ignored
/// every later failsafe and the vehicle hovered without its autopilot's heartbeat).
#[test]
fn a_hold_for_a_camera_stall_becomes_a_landing_when_the_heartbeat_is_lost() {
    let mut s = searching_with_hold();
    // Frames stop at 1.0; the heartbeat goes on until 2.0.
    let stalled = |hb: f64| Observed { last_frame_s: Some(1.0), ..healthy(hb, FLYING) };
    s.tick(1.6, &stalled(1.6));
    assert_eq!(s.mission().state().name(), "hold", "camera stalled: hold");
    s.tick(4.0, &stalled(2.0));
    assert_eq!(s.mission().state().name(), "hold", "2 s without a heartbeat is under the 3 s limit");
    s.tick(5.1, &stalled(2.0));
    assert!(
        matches!(s.mission().state(), MissionState::Land { outcome: Outcome::Failsafe(r) } if r.contains("heartbeat")),
        "{:?}",
        s.mission().state()
    );
    assert_eq!(s.failsafes(), &[Failsafe::CameraStalled, Failsafe::HeartbeatLost]);
    let notes = notes_text(&mut s);
    assert!(notes.iter().any(|n| n == "failsafe: autopilot heartbeat lost for 3 s"), "{notes:?}");
}

/// A landing is never softened: a camera stall after a heartbeat landing changes nothing.
#[test]
fn a_landing_is_not_softened_into_a_hold() {
    let mut s = searching_with_hold();
    let lost = Observed { heartbeat_s: Some(1.0), ..healthy(4.5, FLYING) };
    s.tick(4.5, &lost);
    assert_eq!(s.mission().state().name(), "land");
    s.tick(5.5, &Observed { last_frame_s: Some(4.5), ..lost });
    assert_eq!(s.mission().state().name(), "land");
    assert_eq!(s.failsafes(), &[Failsafe::HeartbeatLost]);
}

/// A flipped vehicle is killed at once, over any milder failsafe already taken.
#[test]
fn a_flipped_vehicle_is_killed() {
    let mut s = searching_with_hold();
    s.tick(1.6, &Observed { last_frame_s: Some(1.0), ..healthy(1.6, FLYING) });
    assert_eq!(s.mission().state().name(), "hold");
    let out = s.tick(1.7, &Observed { tilt_rad: 1.4, last_frame_s: Some(1.0), ..healthy(1.7, FLYING) });
    assert_eq!(s.mission().state().name(), "done");
    assert!(out.is_some_and(|o| o.requests.contains(&VehicleRequest::Kill)), "force disarm asked for");
}

/// Only an operator's command leaves a latched failsafe; a condition that still holds then
/// raises it again.
#[test]
fn an_operator_command_clears_the_latch() {
    let mut s = searching_with_hold();
    s.tick(1.6, &Observed { last_frame_s: Some(1.0), ..healthy(1.6, FLYING) });
    assert_eq!(s.mission().state().name(), "hold");
    s.tick(2.0, &healthy(2.0, FLYING));
    assert_eq!(s.mission().state().name(), "hold", "frames back: the hold stays");
    s.command(2.1, OperatorCommand::Abort, true).expect("abort");
    assert_eq!(s.mission().state().name(), "land");
}
