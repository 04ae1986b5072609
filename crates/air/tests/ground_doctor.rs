//! The pre-flight doctor reaches the ground station: `air run` against a `sim px4` whose
//! COM_OF_LOSS_T is a dangerous 10 s tells a connecting ground station (driven by
//! `gcs_tui`'s own state machine and link session) `doctor FAIL: PX4 COM_OF_LOSS_T` in
//! its events panel, and the station then asks twice before it sends an arm.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use gcs_tui::app::Overlay;
use groundlink::GroundCommand;
use tests::{Killed, TempDir, free_udp_port, root, sibling};

mod support;
use support::Client;

#[test]
fn a_doctor_fail_is_shown_on_connect_and_arming_past_it_asks_twice() {
    let tmp = TempDir::new("ground-doctor");
    let dir = tmp.path();
    let px4_port = free_udp_port();
    let _px4 = Killed(
        Command::new(sibling(env!("CARGO_BIN_EXE_air"), "sim"))
            .args(["px4", "--mavlink", &format!("udpin:127.0.0.1:{px4_port}"), "--duration-s", "60"])
            .args(["--param", "COM_OF_LOSS_T=10"])
            .stderr(Stdio::null())
            .spawn()
            .expect("sim px4"),
    );
    std::thread::sleep(Duration::from_millis(300));
    let key_path = dir.join("ground.key");
    groundlink::key::write_key(&key_path, true).expect("key");
    let key = groundlink::key::read_key(&key_path).expect("key");
    let ground: std::net::SocketAddr = format!("127.0.0.1:{}", free_udp_port()).parse().expect("addr");
    let log = std::fs::File::create(dir.join("air.log")).expect("log");
    let _air = Killed(
        Command::new(env!("CARGO_BIN_EXE_air"))
            .arg("run")
            .arg("--config")
            .arg(root().join("config/mission.example.toml"))
            .args(["--camera", "sim", "--mavlink", &format!("udpout:127.0.0.1:{px4_port}")])
            .args(["--ground", &ground.to_string(), "--max-time-s", "60"])
            .arg("--key")
            .arg(&key_path)
            .arg("--run-dir")
            .arg(dir.join("run"))
            .stdout(log.try_clone().expect("log"))
            .stderr(log)
            .spawn()
            .expect("air run"),
    );
    let air_log = || std::fs::read_to_string(dir.join("air.log")).unwrap_or_default();
    let mut gcs = Client::new(ground, key);
    let t0 = Instant::now();
    while gcs.app.doctor_fail.is_none() {
        let now = t0.elapsed().as_secs_f64();
        assert!(now < 30.0, "no doctor verdict; events {:?}\nair:\n{}", gcs.app.events, air_log());
        gcs.pump(now);
        std::thread::sleep(Duration::from_millis(10));
    }
    // A little longer, for the lines after the verdict.
    let until = t0.elapsed().as_secs_f64() + 1.0;
    while t0.elapsed().as_secs_f64() < until {
        gcs.pump(t0.elapsed().as_secs_f64());
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(gcs.app.doctor_fail.as_deref(), Some("doctor FAIL: PX4 COM_OF_LOSS_T"));
    let lines: Vec<_> = gcs.app.events.iter().filter(|e| e.text.contains("COM_OF_LOSS_T")).collect();
    assert!(lines.iter().all(|e| e.warning), "shown as warnings: {lines:?}");
    assert!(gcs.saw("PX4 COM_OF_LOSS_T: 10.0 s"), "the line itself follows: {:?}", gcs.app.events);
    assert!(air_log().contains("FAIL PX4 COM_OF_LOSS_T: 10.0 s"), "and air printed it:\n{}", air_log());

    // The operator arms: one yes is not enough, the second sends it.
    let now = t0.elapsed().as_secs_f64();
    gcs.key('a', now);
    gcs.key('y', now);
    assert_eq!(gcs.app.overlay, Overlay::ConfirmPastFail(GroundCommand::Arm));
    assert!(gcs.app.pending().is_empty(), "nothing sent after one yes");
    gcs.key('y', now);
    assert_eq!(gcs.app.pending(), vec![GroundCommand::Arm], "sent after the second");
}
