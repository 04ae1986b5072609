//! Real MAVLink clients fly `sim px4` over UDP on loopback: pymavlink (from PyPI) as a
//! companion computer writes it message by message, and MAVSDK (the `mavsdk` wheel, its
//! native core) as MAVSDK documents it. The clients are the tests' fake end of the link;
//! the simulator under test is real.

use std::process::{Command, Stdio};

use tests::{Killed, free_udp_port, python};

/// Starts `sim px4` with `sim_args`, runs the Python client `script` against it and
/// returns the one JSON line it prints.
fn client(script: &str, args: &[&str], sim_args: &[&str]) -> serde_json::Value {
    let port = free_udp_port();
    let sim = Command::new(env!("CARGO_BIN_EXE_sim"))
        .args(["px4", "--mavlink", &format!("udpin:127.0.0.1:{port}"), "--duration-s", "60"])
        .args(sim_args)
        .stderr(Stdio::null())
        .spawn()
        .expect("start sim px4");
    let _sim = Killed(sim);
    let script = format!("{}/../../tests/py/{script}", env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(python()).arg(&script).arg(port.to_string()).args(args).output().expect("run the client");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "client failed: {stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    eprintln!("{script} {args:?}: {}", stdout.trim());
    serde_json::from_str(stdout.trim()).expect("one JSON line")
}

fn fly(scenario: &str) -> serde_json::Value {
    client("px4_offboard.py", &[scenario], &[])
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

#[test]
fn mavsdk_discovers_arms_starts_offboard_flies_body_velocity_and_lands() {
    let r = client("mavsdk_offboard.py", &[], &[]);
    assert_eq!(r["connection"], "SUCCESS", "{r}");
    assert_eq!(r["discovered"], true, "{r}");
    assert_eq!(r["arm"], "SUCCESS", "{r}");
    assert_eq!(r["takeoff"], "SUCCESS", "{r}");
    // One setpoint, then offboard.start(): accepted, as PX4 accepts it.
    assert_eq!(r["offboard_start"], "SUCCESS", "{r}");
    assert_eq!(r["flight_mode"], "OFFBOARD", "{r}");
    // set_velocity_body(1 m/s forward) for 2 s, then 0 for 1.5 s.
    let fwd = r["forward_m"].as_f64().expect("forward");
    let lat = r["lateral_m"].as_f64().expect("lateral");
    assert!((1.5..=2.6).contains(&fwd), "forward {fwd} m: {r}");
    assert!(lat.abs() < 0.3, "lateral {lat} m: {r}");
    assert_eq!(r["offboard_stop"], "SUCCESS", "{r}");
    assert_eq!(r["land"], "SUCCESS", "{r}");
    assert_eq!(r["landed"], true, "{r}");
    assert_eq!(r["disarmed"], true, "{r}");
}

#[test]
fn a_stricter_sim_px4_refuses_mavsdk_s_offboard_start_with_px4_s_words() {
    // `--offboard-min-stream-s 1` wants a second of setpoints first: MAVSDK's flow is
    // refused, as this simulator refused it before it followed PX4.
    let r = client("mavsdk_offboard.py", &[], &["--offboard-min-stream-s", "1"]);
    assert_eq!(r["arm"], "SUCCESS", "{r}");
    assert_eq!(r["offboard_start"], "COMMAND_DENIED", "{r}");
    assert_eq!(r["land"], "SUCCESS", "{r}");
}
