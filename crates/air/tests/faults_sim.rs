//! The README's fault table, row by row: each fault is injected into the default mission
//! (seed 1, lockstep) at the time the row gives, seconds after takeoff, and the flight must
//! end as the row says, touch nothing, and leave the row's event in the run folder.
//! (`mission_sim.rs` has the rows for px4-heartbeat and camera-stall.)

use tests::flight::Flight;

const AIR: &str = env!("CARGO_BIN_EXE_air");

fn fly(fault: &str) -> Flight {
    fly_with(fault, &[])
}

/// On the true state (`--no-estimator`): for the row timed to the paper's timeline (tag 1
/// tracked from about 14 s after takeoff). With the estimator, seed 1's first gate pass
/// drifts about 0.3 m to the right, tag 1 hides behind the first cylinder, and the search
/// finds it only after its full turn and relocation (README, "The simulated autopilot's
/// estimator"), so at 16 s the vehicle is searching, not tracking.
fn fly_on_truth(fault: &str) -> Flight {
    fly_with(fault, &["--no-estimator"])
}

fn fly_with(fault: &str, extra: &[&str]) -> Flight {
    let name = fault.replace(['@', '+', '='], "-");
    let mut args = vec!["--fault", fault];
    args.extend(extra);
    let f = Flight::fly(AIR, &format!("fault-{name}{}", extra.join("")), &args);
    assert_eq!(f.collisions(), 0, "{fault}: {}", f.summary);
    f
}

fn assert_outcome(f: &Flight, outcome: &str) {
    assert_eq!(f.summary["outcome"], outcome, "{}", f.summary);
}

fn assert_event(f: &Flight, text: &str) {
    let events = f.file("events.log");
    assert!(events.contains(text), "no `{text}` in events.log:\n{events}");
}

#[test]
fn px4_link_lost_lands_by_the_failsafe_and_resends_the_land() {
    let f = fly("px4-link@6+5");
    assert_outcome(&f, "failsafe");
    assert_event(&f, "failsafe: autopilot heartbeat lost");
    assert_event(&f, "HeartbeatRegained");
    assert_eq!(f.offboard_entries(), 1, "OFFBOARD is never entered again");
    let landed = f.summary["flight_time_s"].as_f64().expect("flight time");
    assert!(landed < 30.0, "landed soon after the link came back, not at the time limit: {}", f.summary);
}

/// The heartbeat failsafe while the vehicle flies through the first gate (its forward leg
/// is 10.0-12.2 s after takeoff, after the gate check at the climb's end; the failsafe fires 3 s
/// into the outage): the landing waits until it is through, not on the gate.
#[test]
fn heartbeat_lost_in_a_gate_lands_once_through() {
    let f = fly("px4-heartbeat@8+5");
    assert_outcome(&f, "failsafe");
    assert_event(&f, "landing once through gate 1");
    assert_eq!(f.summary["gates_passed"], 1, "{}", f.summary);
    assert_eq!(f.offboard_entries(), 1);
}

/// The control steps in the 10 s of the fault, against 300 frames at 30 Hz: about 30 %
/// of them must be missing (216 measured; a fault that dropped nothing leaves all 300).
#[test]
fn frames_dropped_at_random_do_not_stop_the_mission() {
    let f = fly("frame-drop=0.3@2+10");
    assert_outcome(&f, "completed");
    assert_event(&f, "fault planned: frame-drop=0.3@2+10");
    let t0 = f.takeoff_s() + 2.0;
    let steps = f.numbers("time_s").iter().filter(|t| (t0..t0 + 10.0).contains(*t)).count();
    assert!((165..=255).contains(&steps), "{steps} control steps in the 10 s of the fault, not about 210");
    let before = f.numbers("time_s").iter().filter(|t| (t0 - 2.0..t0).contains(*t)).count();
    assert!(before >= 55, "{before} steps in the 2 s before it: every frame (57 measured)");
}

#[test]
fn dark_frames_lose_the_tag_and_the_search_finds_it_again() {
    let f = fly("camera-black@4+2");
    assert_outcome(&f, "completed");
    assert_event(&f, "lost tag 0");
}

/// While tag 0 is tracked (2.6-8.3 s after takeoff): held still after 1 s without a depth
/// result, landed after 3 s.
#[test]
fn a_stalled_depth_network_holds_then_lands() {
    let f = fly("depth-stall@3+5");
    assert_outcome(&f, "failsafe");
    assert_eq!(f.summary["failsafes"], serde_json::json!(["DepthStalled"]), "{}", f.summary);
    assert_event(&f, "depth late: holding still while tracking");
    assert_eq!(f.offboard_entries(), 1);
}

#[test]
fn garbage_depth_is_rejected_counted_and_never_steers() {
    // From just before tag 1, behind the cylinders, is first tracked (about 14 s after
    // takeoff on the true state) until after the first cylinder would have been decided.
    let f = fly_on_truth("depth-garbage@13.5+2.5");
    assert_outcome(&f, "completed");
    let rejected = f.summary["depth_maps_rejected"].as_u64().expect("count");
    assert!((18..=30).contains(&rejected), "2.5 s at 10 Hz: {rejected}");
    assert_event(&f, "depth map rejected");
    assert_event(&f, "depth late: holding still while tracking");
    // No manoeuvre was decided while the maps were garbage (takeoff at 5 s: 18.5-21 s).
    let events = f.file("events.log");
    let decided_in_window = events.lines().filter(|l| l.contains("LOCKED")).any(|l| {
        let t: f64 = l.split_whitespace().next().and_then(|t| t.parse().ok()).unwrap_or(0.0);
        (18.5..21.0).contains(&t)
    });
    assert!(!decided_in_window, "{events}");
}

#[test]
fn a_covered_tag_is_searched_for_and_found_again() {
    let f = fly("tag-occlusion=0@4+1.5");
    assert_outcome(&f, "completed");
    assert_event(&f, "lost tag 0");
}

#[test]
fn a_pilot_takeover_stops_the_mission_for_good() {
    let f = fly("pilot-takeover@10");
    assert_outcome(&f, "stopped");
    assert_event(&f, "Pilot took over: POSCTL");
    assert_event(&f, "stopped: PX4 left OFFBOARD");
    assert_eq!(f.offboard_entries(), 1, "the companion never takes control back");
    let sim = f.summary["sim_time_s"].as_f64().expect("sim time");
    assert!(sim < 40.0, "the run ends once the pilot has the vehicle: {}", f.summary);
}

/// The gust must push the vehicle off the line the same flight takes without it, and the
/// mission must still complete.
#[test]
fn a_gust_is_ridden_out() {
    let f = fly("gust=1@17+2");
    assert_outcome(&f, "completed");
    assert_event(&f, "fault planned: gust=1@17+2");
    let calm = Flight::fly(AIR, "fault-none", &[]);
    let t = f.takeoff_s() + 19.0;
    let (Some(a), Some(b)) = (f.true_xy_at(t), calm.true_xy_at(t)) else { panic!("no row at {t} s") };
    let pushed = ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt();
    assert!(pushed > GUST_PUSH_M, "the gust moved the vehicle {pushed:.3} m from the calm flight's path");
}

/// Half what a 1 m/s gust of 2 s does to the default mission's vehicle at its end: 0.197 m
/// from the calm flight's path, measured with this comparison (2026-12-20).
const GUST_PUSH_M: f64 = 0.1;

#[test]
fn a_critical_battery_lets_px4_land_and_the_companion_stand_by() {
    let f = fly("battery-low@10");
    assert_outcome(&f, "stopped");
    assert_event(&f, "Critical battery level! Landing");
    assert_event(&f, "Landing detected, disarmed");
    assert_eq!(f.offboard_entries(), 1);
}
