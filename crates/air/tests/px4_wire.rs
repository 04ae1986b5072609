//! The PX4 rules hold on the wire. `air run --camera sim` flies the simulated PX4 (the
//! same endpoint `sim px4` serves, started in this test) through a UDP proxy (the test's
//! fake middle of the link), which records every message the companion sends: heartbeat,
//! setpoint rate, frame and type_mask, and OFFBOARD asked only after more than 1 s of
//! setpoints. The rules are checked on the link's own socket: before it opens, `air run`'s
//! pre-flight doctor reads PX4's parameters from a socket of its own and closes it.

use std::net::UdpSocket;
use std::process::Stdio;
use std::time::{Duration, Instant};

use mavlink::dialects::common::{MavCmd, MavMessage};
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion};

use flight::runtime::TruthProbe;
use tests::{Killed, TempDir, free_udp_port};

#[test]
fn companion_traffic_follows_the_px4_offboard_rules() {
    let p_proxy = free_udp_port();
    let px4 = lab::sim::px4::SimPx4::spawn(sim::arena::Arena::paper_default(), 1, true, None).expect("simulated PX4");
    let p_sim = px4.port();
    let front = UdpSocket::bind(("127.0.0.1", p_proxy)).expect("proxy socket");
    let back = UdpSocket::bind("127.0.0.1:0").expect("proxy back socket");
    front.set_read_timeout(Some(Duration::from_millis(1))).expect("timeout");
    back.set_read_timeout(Some(Duration::from_millis(1))).expect("timeout");
    let dir = TempDir::new("wire");
    let _air = Killed(
        tests::air_run_sim_camera(env!("CARGO_BIN_EXE_air"), &format!("udpout:127.0.0.1:{p_proxy}"), &dir.arg("run"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("air run"),
    );
    // Forward both ways for 14 s and keep what the companion sends, with arrival times.
    let start = Instant::now();
    let mut air_addr = None;
    let mut heard: Vec<(f64, std::net::SocketAddr, MavHeader, MavMessage)> = Vec::new();
    let mut buf = [0u8; 2048];
    while start.elapsed() < Duration::from_secs(14) {
        if let Ok((n, from)) = front.recv_from(&mut buf) {
            air_addr = Some(from);
            let _ = back.send_to(&buf[..n], ("127.0.0.1", p_sim));
            let mut r = MavlinkReader::new(&buf[..n]);
            while let Ok((h, m)) = r.read_message::<MavMessage>(MavlinkVersion::V2) {
                heard.push((start.elapsed().as_secs_f64(), from, h, m));
            }
        }
        if let Ok((n, _)) = back.recv_from(&mut buf)
            && let Some(a) = air_addr
        {
            let _ = front.send_to(&buf[..n], a);
        }
    }

    // The doctor's socket spoke first (parameter reads), then only the link's.
    let link = air_addr.expect("air spoke");
    let probe_end = heard.iter().filter(|(_, f, ..)| *f != link).map(|(t, ..)| *t).fold(0.0, f64::max);
    let link_start = heard.iter().find(|(_, f, ..)| *f == link).map(|(t, ..)| *t).expect("the link spoke");
    assert!(probe_end <= link_start, "the doctor's probe ({probe_end:.2} s) overlapped the link ({link_start:.2} s)");
    assert!(
        heard.iter().any(|(_, f, _, m)| *f != link && matches!(m, MavMessage::PARAM_REQUEST_READ(_))),
        "the pre-flight doctor read PX4's parameters"
    );
    let sent: Vec<(f64, MavHeader, MavMessage)> =
        heard.into_iter().filter(|(_, f, ..)| *f == link).map(|(t, _, h, m)| (t, h, m)).collect();

    // Heartbeat: ONBOARD_CONTROLLER, autopilot INVALID, component 191, system 1, 1 Hz.
    let beats: Vec<f64> = sent
        .iter()
        .filter_map(|(t, h, m)| match m {
            MavMessage::HEARTBEAT(hb) => {
                assert_eq!(hb.mavtype as u32, 18, "ONBOARD_CONTROLLER");
                assert_eq!(hb.autopilot as u32, 8, "MAV_AUTOPILOT_INVALID");
                assert_eq!((h.system_id, h.component_id), (1, 191));
                Some(*t)
            }
            _ => None,
        })
        .collect();
    let span = 14.0 - link_start;
    assert!(beats.len() as f64 >= span - 1.5 && span > 10.0, "about 1 Hz over {span:.1} s: {}", beats.len());
    for w in beats.windows(2) {
        assert!((0.8..=1.3).contains(&(w[1] - w[0])), "heartbeat gap {} s", w[1] - w[0]);
    }

    // Setpoints: frame BODY_NED (8), type_mask 1479, at 20 Hz or more once streaming.
    let setpoints: Vec<f64> = sent
        .iter()
        .filter_map(|(t, _, m)| match m {
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(s) => {
                assert_eq!(s.coordinate_frame as u32, 8, "BODY_NED");
                assert_eq!(s.type_mask.bits(), 1479, "velocity and yaw rate only");
                assert_eq!(s.target_system, 1);
                Some(*t)
            }
            _ => None,
        })
        .collect();
    assert!(setpoints.len() > 40, "the stream started: {}", setpoints.len());
    let span = setpoints[setpoints.len() - 1] - setpoints[0];
    let rate = (setpoints.len() - 1) as f64 / span;
    assert!(rate >= 20.0, "setpoint rate {rate:.1} Hz");
    let worst_gap = setpoints.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    assert!(worst_gap < 0.5, "no gap PX4 would call a lost stream: {worst_gap:.3} s");

    // OFFBOARD (DO_SET_MODE 1, 6) only after more than 1 s of setpoints.
    let offboard: Vec<f64> = sent
        .iter()
        .filter_map(|(t, _, m)| match m {
            MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_SET_MODE && c.param2 == 6.0 => Some(*t),
            _ => None,
        })
        .collect();
    let first = *offboard.first().expect("OFFBOARD was requested");
    assert!(first - setpoints[0] > 1.0, "OFFBOARD {:.2} s after the first setpoint", first - setpoints[0]);
    let armed = sent.iter().any(|(_, _, m)| matches!(m, MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && c.param1 == 1.0));
    assert!(armed, "the companion armed the vehicle");
    drop(_air);
    px4.finish();
}
