//! PX4 on a serial port, as a Jetson reaches it (TELEM2 at 921600 baud): `air run --mavlink
//! serial:DEVICE:BAUD` flies the default mission with the simulated PX4 on a serial port
//! too, the two joined by pseudo-terminals (posix_openpt) as by a null-modem cable. `air`
//! opens one pty's slave as it would /dev/ttyTHS1, the simulated PX4 the other's, each
//! through the same serial transport; the test is the cable between the two masters (it
//! copies bytes, changes nothing) and reads what the companion sends as a byte stream, so
//! the wire rules of `px4_wire.rs` are checked over the serial transport too. The same
//! mission flies over TCP (`tcpout:`) as well.

use std::io::{Read, Write};
use std::os::fd::AsRawFd;
use std::process::Stdio;
use std::time::{Duration, Instant};

use groundlink::transport::Deframer;
use mavlink::dialects::common::MavMessage;
use nix::fcntl::{FcntlArg, OFlag, fcntl};
use nix::pty::{PtyMaster, grantpt, posix_openpt, ptsname_r, unlockpt};
use nix::sys::termios;

use flight::runtime::TruthProbe;
use tests::{Killed, TempDir};

/// A pty pair: the master (non-blocking), and the slave's path for `air` to open.
fn open_pty() -> (PtyMaster, String) {
    let master = posix_openpt(OFlag::O_RDWR | OFlag::O_NOCTTY).expect("posix_openpt");
    grantpt(&master).expect("grantpt");
    unlockpt(&master).expect("unlockpt");
    let slave = ptsname_r(&master).expect("ptsname");
    // Raw from the start, as a UART is: no echo, no newline translation, before either
    // program opens its end (a cooked pty would echo and mangle the first frames).
    let tty = std::fs::OpenOptions::new().read(true).write(true).open(&slave).expect("the pty's slave");
    let mut t = termios::tcgetattr(tty.as_raw_fd()).expect("tcgetattr");
    termios::cfmakeraw(&mut t);
    termios::tcsetattr(tty.as_raw_fd(), termios::SetArg::TCSANOW, &t).expect("tcsetattr");
    // Non-blocking reads of the master, so one thread can carry both directions.
    fcntl(master.as_raw_fd(), FcntlArg::F_SETFL(OFlag::O_NONBLOCK)).expect("O_NONBLOCK");
    (master, slave)
}

/// Writes all of `bytes` into a non-blocking master, waiting while the other end's input
/// queue is full (a cable does not lose bytes; a reader that stops for a second is a bug
/// the test should see as a failed flight, not as a lost write here).
fn carry(to: &mut PtyMaster, mut bytes: &[u8]) {
    let deadline = Instant::now() + Duration::from_secs(1);
    while !bytes.is_empty() {
        match to.write(bytes) {
            Ok(n) => bytes = &bytes[n..],
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock && Instant::now() < deadline => {
                std::thread::sleep(Duration::from_micros(200));
            }
            Err(e) => panic!("writing into the pty: {e}"),
        }
    }
}

#[test]
fn the_default_mission_flies_over_a_serial_link() {
    let (mut master, slave) = open_pty();
    let (mut px4_master, px4_slave) = open_pty();
    let px4_port = format!("serial:{px4_slave}:921600").parse().expect("address");
    let px4 = lab::sim::px4::SimPx4::spawn_on(&px4_port, sim::arena::Arena::paper_default(), 1, true, None)
        .expect("simulated PX4 on a serial port");
    let dir = TempDir::new("serial");
    let summary = dir.path().join("run/summary.json");
    let mut air = Killed(
        tests::air_run_sim_camera(env!("CARGO_BIN_EXE_air"), &format!("serial:{slave}:921600"), &dir.arg("run"))
            .args(["--max-time-s", "150"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("air run"),
    );

    // Carry bytes both ways until air ends; read the companion's side as a stream.
    let start = Instant::now();
    let mut buf = [0u8; 4096];
    let mut from_air = Deframer::default();
    let (mut beats, mut setpoints) = (Vec::new(), 0usize);
    let status = loop {
        if let Some(s) = air.0.try_wait().expect("wait") {
            break s;
        }
        assert!(start.elapsed() < Duration::from_secs(200), "air did not end");
        let mut idle = true;
        if let Ok(n) = master.read(&mut buf)
            && n > 0
        {
            idle = false;
            carry(&mut px4_master, &buf[..n]);
            from_air.buffer().extend_from_slice(&buf[..n]);
            while let Some((_, m)) = from_air.next_message() {
                match m {
                    MavMessage::HEARTBEAT(_) => beats.push(start.elapsed().as_secs_f64()),
                    MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) => {
                        // The same setpoint as over UDP: BODY_NED velocity and yaw rate.
                        assert_eq!(sp.coordinate_frame as u32, 8, "BODY_NED");
                        assert_eq!(sp.type_mask.bits(), 1479, "velocity and yaw rate only");
                        setpoints += 1;
                    }
                    _ => {}
                }
            }
        }
        if let Ok(n) = px4_master.read(&mut buf)
            && n > 0
        {
            idle = false;
            carry(&mut master, &buf[..n]);
        }
        if idle {
            std::thread::sleep(Duration::from_micros(300));
        }
    };
    let mut err = String::new();
    if let Some(mut e) = air.0.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    assert!(status.success(), "{err}");
    assert_eq!(from_air.skipped_bytes, 0, "the serial stream from air held bytes outside valid frames");
    completed_by_truth(&summary, &px4);
    // The wire rules over serial: air's heartbeat at 1 Hz, setpoints streamed at 20 Hz or more.
    let flight = beats.last().copied().unwrap_or(0.0) - beats.first().copied().unwrap_or(0.0);
    assert!(beats.len() as f64 >= 0.9 * flight && flight > 30.0, "{} heartbeats over {flight:.0} s", beats.len());
    assert!(setpoints as f64 >= 20.0 * (flight - 5.0), "{setpoints} setpoints over {flight:.0} s");
}

#[test]
fn the_default_mission_flies_over_tcp() {
    // `air run --mavlink tcpout:` against the simulated PX4 listening on TCP (as a MAVLink
    // TCP server, mavlink-router's or PX4 SITL's 5760, would).
    let port = tests::free_udp_port();
    let serve = format!("tcpin:127.0.0.1:{port}").parse().expect("address");
    let px4 = lab::sim::px4::SimPx4::spawn_on(&serve, sim::arena::Arena::paper_default(), 1, true, None)
        .expect("simulated PX4 on TCP");
    let dir = TempDir::new("tcp");
    let summary = dir.path().join("run/summary.json");
    let out =
        tests::air_run_sim_camera(env!("CARGO_BIN_EXE_air"), &format!("tcpout:127.0.0.1:{port}"), &dir.arg("run"))
            .args(["--max-time-s", "150"])
            .output()
            .expect("air run");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    completed_by_truth(&summary, &px4);
}

/// The flight completed, as `air run` believed and as the simulator's truth (which air run
/// cannot see here) judges it: every gate's opening in order, nothing touched.
fn completed_by_truth(summary: &std::path::Path, px4: &lab::sim::px4::SimPx4) {
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(summary).expect("summary.json")).expect("json");
    assert_eq!(s["outcome"], "completed", "{s}");
    let truth = px4.finish().expect("the simulated PX4's record");
    let through: Vec<usize> = truth.crossings.iter().filter(|c| c.through_opening).map(|c| c.gate).collect();
    assert_eq!(through, vec![0, 1], "{:?}", truth.crossings);
    assert!(truth.collisions.is_empty(), "{:?}", truth.collisions);
}
