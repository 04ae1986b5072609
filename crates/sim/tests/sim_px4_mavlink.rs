//! A real MAVLink client (pymavlink, from PyPI) flies `sim px4` over UDP on loopback.
//! The client is the test's fake end of the link; the simulator under test is real.

use std::process::{Command, Stdio};

use tests::{Killed, free_udp_port, python};

fn fly(scenario: &str) -> serde_json::Value {
    let port = free_udp_port();
    let sim = Command::new(env!("CARGO_BIN_EXE_sim"))
        .args(["px4", "--mavlink", &format!("udpin:127.0.0.1:{port}"), "--duration-s", "60"])
        .stderr(Stdio::null())
        .spawn()
        .expect("start sim px4");
    let _sim = Killed(sim);
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/py/px4_offboard.py");
    let out =
        Command::new(python()).args([script, &port.to_string(), scenario]).output().expect("run pymavlink client");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "client failed: {stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    eprintln!("{scenario}: {}", stdout.trim());
    serde_json::from_str(stdout.trim()).expect("one JSON line")
}

const ACCEPTED: i64 = 0;
const TEMPORARILY_REJECTED: i64 = 1;

#[test]
fn pymavlink_arms_enters_offboard_flies_forward_and_lands() {
    let r = fly("fly");
    assert_eq!(r["autopilot"], 12, "MAV_AUTOPILOT_PX4: {r}");
    assert_eq!(r["mavtype"], 2, "MAV_TYPE_QUADROTOR: {r}");
    assert_eq!(r["offboard_without_stream"], TEMPORARILY_REJECTED, "{r}");
    assert_eq!(r["arm"], ACCEPTED, "{r}");
    assert_eq!(r["offboard"], ACCEPTED, "{r}");
    let alt = r["altitude_m"].as_f64().expect("altitude");
    assert!(alt > 1.0 && alt < 2.2, "climbed 3 s at 0.5 m/s: {alt}");
    // 1 m/s for 2 s: 2 m less the time to accelerate, plus the coast while stopping.
    let fwd = r["forward_m"].as_f64().expect("forward");
    let lat = r["lateral_m"].as_f64().expect("lateral");
    assert!((1.5..=2.6).contains(&fwd), "forward {fwd} m: {r}");
    assert!(lat.abs() < 0.3, "lateral {lat} m: {r}");
    assert_eq!(r["land"], ACCEPTED, "{r}");
    assert_eq!(r["landed"], true, "{r}");
    assert_eq!(r["disarmed"], true, "PX4 disarms after landing: {r}");
}

#[test]
fn stopping_the_stream_leaves_offboard_after_com_of_loss_t() {
    let r = fly("failsafe");
    assert_eq!(r["offboard"], ACCEPTED, "{r}");
    assert_eq!(r["mode_before"], 6, "{r}");
    let dt = r["left_offboard_after_s"].as_f64().expect("left OFFBOARD");
    // COM_OF_LOSS_T = 1 s after the last setpoint, seen through a 1 Hz heartbeat.
    assert!((0.95..=2.3).contains(&dt), "left after {dt} s: {r}");
    assert_eq!(r["mode_after"], serde_json::json!([4, 3]), "AUTO.LOITER: {r}");
    assert_eq!(r["failsafe_text"], true, "{r}");
}
