//! Real MAVLink clients fly `sim px4` over UDP (and TCP) on loopback: pymavlink (from
//! PyPI) as a companion computer writes it message by message, and MAVSDK (the `mavsdk`
//! wheel, its native core) as MAVSDK documents it; both read and write PX4's parameters. The clients are the tests' fake end of the link;
//! the simulator under test is real.

use std::process::{Command, Stdio};

use tests::{Killed, free_udp_port, python};

/// Starts `sim px4` with `sim_args`, runs the Python client `script` against it and
/// returns the one JSON line it prints.
fn client(script: &str, args: &[&str], sim_args: &[&str]) -> serde_json::Value {
    let port = free_udp_port();
    client_on(&format!("udpin:127.0.0.1:{port}"), &port.to_string(), script, args, sim_args)
}

/// As [`client`], with `sim px4` on `serve` and the client's first argument `reach`.
fn client_on(serve: &str, reach: &str, script: &str, args: &[&str], sim_args: &[&str]) -> serde_json::Value {
    let sim = Command::new(env!("CARGO_BIN_EXE_sim"))
        .args(["px4", "--mavlink", serve, "--duration-s", "60"])
        .args(sim_args)
        .stderr(Stdio::null())
        .spawn()
        .expect("start sim px4");
    let _sim = Killed(sim);
    // A TCP listener must be up before the client connects.
    if serve.starts_with("tcpin:") {
        let at = serve.trim_start_matches("tcpin:");
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        while std::net::TcpStream::connect(at).is_err() {
            assert!(std::time::Instant::now() < deadline, "sim px4 never listened on {serve}");
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
    }
    let script = format!("{}/../../tests/py/{script}", env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(python()).arg(&script).arg(reach).args(args).output().expect("run the client");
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
fn pymavlink_flies_sim_px4_over_tcp_too() {
    // The same transport `air run --mavlink tcpout:` uses, served by `sim px4`.
    let port = free_udp_port();
    let r = client_on(
        &format!("tcpin:127.0.0.1:{port}"),
        &format!("tcp:127.0.0.1:{port}"),
        "px4_offboard.py",
        &["fly"],
        &[],
    );
    assert_eq!(r["arm"], ACCEPTED, "{r}");
    assert_eq!(r["offboard"], ACCEPTED, "{r}");
    let fwd = r["forward_m"].as_f64().expect("forward");
    assert!((1.5..=2.6).contains(&fwd), "forward {fwd} m: {r}");
    assert_eq!(r["landed"], true, "{r}");
}

const MAV_PARAM_TYPE_INT32: i64 = 6;
const MAV_PARAM_TYPE_REAL32: i64 = 9;

/// `tests/py/px4_params.py` with `peer` (pymavlink or mavsdk) against `sim px4`.
fn params(peer: &str, sim_args: &[&str]) -> serde_json::Value {
    let port = free_udp_port();
    client_on(
        &format!("udpin:127.0.0.1:{port}"),
        peer,
        "px4_params.py",
        &[&format!("udpout:127.0.0.1:{port}")],
        sim_args,
    )
}

#[test]
fn pymavlink_reads_and_writes_px4_parameters() {
    let r = params("pymavlink", &[]);
    assert!(r.get("error").is_none(), "{r}");
    assert_eq!(r["COM_OF_LOSS_T"], 1.0, "PX4's default: {r}");
    assert_eq!(r["COM_OF_LOSS_T_type"], MAV_PARAM_TYPE_REAL32, "{r}");
    assert_eq!(r["MAV_0_CONFIG"], 101, "TELEM 1, decoded byte-wise: {r}");
    assert_eq!(r["MAV_0_CONFIG_type"], MAV_PARAM_TYPE_INT32, "{r}");
    assert_eq!(r["unknown_answered"], false, "PX4 does not answer a name it lacks: {r}");
    assert_eq!(r["set_confirmed"], 0.5, "{r}");
    assert_eq!(r["read_back"], 0.5, "{r}");
    assert_eq!(r["listed"], r["count"], "{r}");
}

#[test]
fn a_parameter_set_on_the_command_line_is_what_a_client_reads() {
    let r = params("pymavlink", &["--param", "COM_OF_LOSS_T=10"]);
    assert_eq!(r["COM_OF_LOSS_T"], 10.0, "{r}");
}

#[test]
fn mavsdk_reads_and_writes_px4_parameters() {
    let r = params("mavsdk", &[]);
    assert!(r.get("error").is_none(), "{r}");
    assert_eq!(r["COM_OF_LOSS_T"], 1.0, "{r}");
    assert_eq!(r["MAV_0_CONFIG"], 101, "{r}");
    assert_eq!(r["EKF2_OF_CTRL"], 1, "{r}");
    assert_eq!(r["read_back"], 0.5, "{r}");
}

#[test]
fn a_bad_parameter_setting_stops_sim_px4_with_the_list() {
    let out = Command::new(env!("CARGO_BIN_EXE_sim"))
        .args(["px4", "--duration-s", "1", "--param", "COM_OF_LOSS=10"])
        .output()
        .expect("sim px4");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no parameter COM_OF_LOSS") && err.contains("COM_OF_LOSS_T"), "{err}");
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
