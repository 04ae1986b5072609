//! The paper's experiment and the supervisor's failsafes, in lockstep (simulated time):
//! - in the default arena the mission flies both gates through their openings (simulator
//!   ground truth) and touches nothing; with IBVS alone the same seed hits the first
//!   cylinder;
//! - the same seed twice gives byte-identical telemetry;
//! - the autopilot's heartbeat missing for 5 s, or the camera stalling for 2 s, mid-mission,
//!   ends in the failsafe's documented outcome: land, never re-enter OFFBOARD, no collision,
//!   the event in the run folder.

use std::sync::OnceLock;

const AIR: &str = env!("CARGO_BIN_EXE_air");

/// A lockstep flight of seed 1 in the default arena.
struct Flight;

impl Flight {
    fn fly(name: &str, extra: &[&str]) -> tests::flight::Flight {
        tests::flight::Flight::fly(AIR, name, extra)
    }
}

fn with_avoidance() -> &'static tests::flight::Flight {
    static F: OnceLock<tests::flight::Flight> = OnceLock::new();
    F.get_or_init(|| Flight::fly("avoid", &[]))
}

fn ibvs_alone() -> &'static tests::flight::Flight {
    static F: OnceLock<tests::flight::Flight> = OnceLock::new();
    F.get_or_init(|| Flight::fly("no-avoid", &["--no-avoidance"]))
}

fn on_truth() -> &'static tests::flight::Flight {
    static F: OnceLock<tests::flight::Flight> = OnceLock::new();
    F.get_or_init(|| Flight::fly("avoid-truth", &["--no-estimator"]))
}

fn heartbeat_lost() -> &'static tests::flight::Flight {
    static F: OnceLock<tests::flight::Flight> = OnceLock::new();
    F.get_or_init(|| Flight::fly("heartbeat", &["--fault", "px4-heartbeat@1+5"]))
}

fn camera_stalled() -> &'static tests::flight::Flight {
    static F: OnceLock<tests::flight::Flight> = OnceLock::new();
    F.get_or_init(|| Flight::fly("camera", &["--fault", "camera-stall@4+2"]))
}

#[test]
fn the_papers_mission_completes() {
    assert_eq!(with_avoidance().summary["outcome"], "completed", "{}", with_avoidance().summary);
}

#[test]
fn the_papers_mission_flies_each_gate_once_through_its_opening() {
    let s = &with_avoidance().summary;
    let through: Vec<bool> =
        s["gate_crossings"].as_array().expect("crossings").iter().map(|c| c["through_opening"] == true).collect();
    assert_eq!(through, vec![true, true], "{s}");
}

#[test]
fn the_papers_mission_touches_nothing() {
    assert_eq!(with_avoidance().collisions(), 0, "{}", with_avoidance().summary);
}

/// The paper's two manoeuvres (right of the first cylinder, left of the second) are flown
/// on the true state. With the estimator, seed 1's first gate pass drifts about 0.3 m to
/// the right (truth), tag 1 hides behind the first cylinder, and after the search has found
/// it from another place one manoeuvre is enough; both fly the course through its openings.
#[test]
fn the_papers_mission_avoids_the_cylinders() {
    let on_truth = on_truth();
    let events = on_truth.file("events.log");
    assert_eq!(events.matches("avoidance UNLOCKED").count(), 2, "{events}");
    assert_eq!(on_truth.summary["outcome"], "completed", "{}", on_truth.summary);
    let events = with_avoidance().file("events.log");
    assert!(events.matches("avoidance UNLOCKED").count() >= 1, "{events}");
}

/// The flight software flies on PX4's estimate, which drifts from the truth; without the
/// estimator the two agree.
#[test]
fn the_estimate_drifts_from_the_truth_and_only_with_the_estimator() {
    let drift = |f: &tests::flight::Flight| {
        let (tx, ty) = (f.numbers("truth_x_m"), f.numbers("truth_y_m"));
        let (en, ee) = (f.numbers("est_n_m"), f.numbers("est_e_m"));
        let (k, last) = (0, tx.len() - 1);
        // Both frames are north-east; the estimate's origin is the takeoff point.
        let (ox, oy) = (tx[k] - en[k], ty[k] - ee[k]);
        ((tx[last] - ox - en[last]).powi(2) + (ty[last] - oy - ee[last]).powi(2)).sqrt()
    };
    let with = drift(with_avoidance());
    assert!(with > 0.2, "the estimate ended {with:.3} m from the truth");
    let without = drift(on_truth());
    assert!(without < 0.01, "without the estimator the estimate is the truth, not {without:.3} m off");
}

#[test]
fn ibvs_alone_hits_the_first_cylinder() {
    let s = &ibvs_alone().summary;
    assert_eq!(s["outcome"], "collision", "{s}");
}

#[test]
fn the_same_seed_gives_identical_telemetry() {
    let again = Flight::fly("again", &[]);
    assert!(again.file("telemetry.csv") == with_avoidance().file("telemetry.csv"), "telemetry differs");
}

#[test]
fn the_same_seed_gives_identical_events() {
    let again = Flight::fly("again-events", &["--no-avoidance"]);
    assert_eq!(again.file("events.log"), ibvs_alone().file("events.log"));
}

#[test]
fn a_lost_heartbeat_ends_in_the_failsafe() {
    let s = &heartbeat_lost().summary;
    assert_eq!(s["outcome"], "failsafe", "{s}");
}

#[test]
fn a_lost_heartbeat_is_the_failsafe_raised() {
    let s = &heartbeat_lost().summary;
    assert_eq!(s["failsafes"], serde_json::json!(["HeartbeatLost"]), "{s}");
}

#[test]
fn a_lost_heartbeat_lands_without_a_collision() {
    assert_eq!(heartbeat_lost().collisions(), 0, "{}", heartbeat_lost().summary);
}

#[test]
fn a_lost_heartbeat_is_in_the_event_log() {
    let events = heartbeat_lost().file("events.log");
    assert!(events.contains("failsafe: autopilot heartbeat lost for 3 s"), "{events}");
}

#[test]
fn after_a_lost_heartbeat_offboard_is_never_entered_again() {
    let offboard = heartbeat_lost().offboard();
    let entries = offboard.windows(2).filter(|w| !w[0] && w[1]).count();
    assert_eq!(entries, 1, "entered OFFBOARD once, before the failsafe");
}

#[test]
fn a_camera_stall_ends_in_the_failsafe() {
    let s = &camera_stalled().summary;
    assert_eq!(s["failsafes"], serde_json::json!(["CameraStalled"]), "{s}");
}

#[test]
fn a_camera_stall_lands_without_a_collision() {
    assert_eq!(camera_stalled().collisions(), 0, "{}", camera_stalled().summary);
}

#[test]
fn a_camera_stall_is_in_the_event_log() {
    let events = camera_stalled().file("events.log");
    assert!(events.contains("failsafe: camera stalled"), "{events}");
}

#[test]
fn a_camera_gap_under_the_limit_changes_nothing() {
    let s = Flight::fly("camera-short", &["--fault", "camera-stall@4+0.3"]).summary;
    assert_eq!(s["outcome"], "completed", "{s}");
}
