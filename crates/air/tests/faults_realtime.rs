//! Faults in the real-time simulation (`air sim --fault` without `--lockstep`): the
//! simulated PX4 behind its UDP socket loses its heartbeat, the simulated camera stalls,
//! the depth engine returns garbage, and the stack's own threads react as in lockstep
//! (the README's fault table). Two short flights, each ending in its failsafe.

use tests::flight::Flight;

const AIR: &str = env!("CARGO_BIN_EXE_air");

fn events(f: &Flight) -> String {
    f.file("events.log")
}

#[test]
fn heartbeat_lost_in_real_time_lands_by_the_failsafe() {
    let f = Flight::fly_in(AIR, "rt-heartbeat", false, &["--fault", "px4-heartbeat@1+5"]);
    assert_eq!(f.summary["outcome"], "failsafe", "{}", f.summary);
    assert_eq!(f.summary["failsafes"], serde_json::json!(["HeartbeatLost"]), "{}", f.summary);
    assert_eq!(f.collisions(), 0, "{}", f.summary);
    let e = events(&f);
    for text in
        ["fault planned: px4-heartbeat@1+5", "fault begins: px4-heartbeat@1+5", "failsafe: autopilot heartbeat lost"]
    {
        assert!(e.contains(text), "no `{text}` in events.log:\n{e}");
    }
    assert_eq!(f.offboard_entries(), 1, "OFFBOARD is never entered again");
}

#[test]
fn garbage_depth_is_refused_and_a_camera_stall_lands_in_real_time() {
    let f =
        Flight::fly_in(AIR, "rt-camera", false, &["--fault", "depth-garbage@0.5+1.5", "--fault", "camera-stall@3+2"]);
    assert_eq!(f.summary["outcome"], "failsafe", "{}", f.summary);
    assert_eq!(f.summary["failsafes"], serde_json::json!(["CameraStalled"]), "{}", f.summary);
    assert!(f.summary["depth_maps_rejected"].as_u64().is_some_and(|n| n > 0), "{}", f.summary);
    assert_eq!(f.collisions(), 0, "{}", f.summary);
    let e = events(&f);
    for text in [
        "fault begins: depth-garbage@0.5+1.5",
        "depth map rejected",
        "fault begins: camera-stall@3+2",
        "camera stalled",
    ] {
        assert!(e.contains(text), "no `{text}` in events.log:\n{e}");
    }
}
