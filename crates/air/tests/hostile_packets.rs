//! Hostile packets against a live `air sim --wait-for-gcs`: unsigned commands, a wrong key,
//! replays of correctly signed commands (in the same process, and as a new process sees a
//! capture more than a minute old), and a flood of 20,000 garbage datagrams a second for
//! 10 s on the ground port. Nothing is executed, air counts every rejection by reason, and
//! the setpoint stream the simulated PX4 receives keeps its rate (gap p99 under 100 ms).
//! The attacker is this test's own UDP socket, the other end of the link.

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use groundlink::codec::Codec;
use groundlink::command::GroundCommand;
use groundlink::dialect::ibvs_drone::IbvsMissionState;
use mavlink_core::{MAVLinkMessageRaw, MavlinkReader};
use tests::TempDir;

mod support;
use support::{Client, LiveAir};

/// `command` as the ground station encodes it, signed by `codec` (or unsigned).
fn command_bytes(codec: &mut Codec, command: GroundCommand) -> Vec<u8> {
    codec.encode(&command.to_message(1, groundlink::AIR_COMPONENT, 0).into())
}

/// The same signed frame with its signature timestamp moved back by `back` (10 µs units)
/// and signed again with `key`: what a recording made that long ago looks like.
fn backdated(frame: &[u8], key: &[u8; 32], back: u64) -> Vec<u8> {
    let mut reader = MavlinkReader::new(frame);
    let Ok(MAVLinkMessageRaw::V2(mut raw)) = reader.read_any_raw_message::<groundlink::GroundMessage>() else {
        panic!("not a MAVLink 2 frame");
    };
    let ts = raw.signature_timestamp().saturating_sub(back).to_le_bytes();
    raw.signature_timestamp_bytes_mut().copy_from_slice(&ts[..6]);
    let mut sig = [0u8; 6];
    raw.calculate_signature(key, &mut sig);
    raw.signature_value_mut().copy_from_slice(&sig);
    raw.raw_bytes().to_vec()
}

#[test]
fn hostile_packets_execute_nothing_are_counted_and_leave_the_setpoint_stream_alone() {
    let tmp = TempDir::new("hostile");
    let dir = tmp.path();
    let LiveAir { mut air, addr, key, wrong, json } = LiveAir::spawn(dir, 150);
    let air_log = || std::fs::read_to_string(dir.join("air.log")).unwrap_or_default();
    let attacker = UdpSocket::bind("127.0.0.1:0").expect("socket");
    let mut gcs = Client::new(addr, key);
    let t0 = Instant::now();
    let now = || t0.elapsed().as_secs_f64();
    let wait = |what: &str, limit_s: f64, gcs: &mut Client, done: &dyn Fn(&Client) -> bool| {
        let until = now() + limit_s;
        loop {
            gcs.pump(now());
            if done(gcs) {
                return;
            }
            assert!(now() < until, "waited {limit_s} s for {what}; events {:?}\nair:\n{}", gcs.app.events, air_log());
            std::thread::sleep(Duration::from_millis(10));
        }
    };
    let stats = |gcs: &Client| gcs.app.air_stats.as_ref().map(|(_, s)| s.clone());
    wait("the link and a waiting mission", 30.0, &mut gcs, &|c| {
        c.app.vehicle.heartbeat_s.is_some() && c.app.status.as_ref().is_some_and(|(_, s)| s.waiting_for_start == 1)
    });

    // Before any mission: unsigned, wrong-key and stale (2 minutes old) arms and starts.
    let mut unsigned = Codec::insecure(255, 190);
    let mut intruder = Codec::signed(wrong, 9, 255, 190);
    let mut recorder = Codec::signed(key, 11, 255, 190);
    for _ in 0..5 {
        for c in [GroundCommand::Arm, GroundCommand::Start] {
            attacker.send_to(&command_bytes(&mut unsigned, c), addr).expect("send");
            attacker.send_to(&command_bytes(&mut intruder, c), addr).expect("send");
            let stale = backdated(&command_bytes(&mut recorder, c), &key, 120 * 100_000);
            attacker.send_to(&stale, addr).expect("send");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    wait("air to count 10 unsigned and 20 badly signed packets", 10.0, &mut gcs, &|c| {
        stats(c).is_some_and(|s| s.ground_rx_unsigned >= 10 && s.ground_rx_bad_signature >= 20)
    });
    std::thread::sleep(Duration::from_millis(500));
    gcs.pump(now());
    assert!(!gcs.app.vehicle.armed, "nothing armed the vehicle");
    assert_eq!(gcs.state(), Some(IbvsMissionState::IBVS_MISSION_STATE_IDLE), "nothing started the mission");

    // The operator arms and starts; the mission flies.
    for attempt in 0.. {
        gcs.key('a', now());
        gcs.key('y', now());
        wait("an answer to arm", 5.0, &mut gcs, &|c| {
            c.app.vehicle.armed || c.app.events.iter().filter(|e| e.text.contains("Arming denied")).count() > attempt
        });
        if gcs.app.vehicle.armed {
            break;
        }
        assert!(attempt < 5, "PX4 kept refusing to arm: {:?}", gcs.app.events);
        std::thread::sleep(Duration::from_millis(500));
    }
    gcs.key('s', now());
    wait("tracking tag 0", 40.0, &mut gcs, &|c| c.state() == Some(IbvsMissionState::IBVS_MISSION_STATE_TRACK));

    // Same-process replays: a signed arm, accepted (and refused by the running mission),
    // then sent again twice; and an abort stamped before it, as if recorded earlier.
    let before = stats(&gcs).expect("stats");
    let arm = command_bytes(&mut recorder, GroundCommand::Arm);
    let abort = backdated(&command_bytes(&mut recorder, GroundCommand::Abort), &key, 1000);
    attacker.send_to(&arm, addr).expect("send");
    std::thread::sleep(Duration::from_millis(100));
    for bytes in [&arm, &arm, &abort] {
        attacker.send_to(bytes, addr).expect("send");
    }
    wait("the replays counted", 5.0, &mut gcs, &|c| {
        stats(c).is_some_and(|s| s.ground_rx_bad_signature >= before.ground_rx_bad_signature + 3)
    });

    // The flood: 20,000 datagrams a second of garbage for 10 s, while the mission flies.
    let flood_start = before.ground_rx_malformed;
    let started = Instant::now();
    let mut sent = 0u64;
    let mut rng = 0x2545_F491_4F6C_DD1Du64;
    while started.elapsed() < Duration::from_secs(10) {
        let due = (started.elapsed().as_secs_f64() * 20_000.0) as u64;
        while sent < due {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            let len = 8 + (rng % 56) as usize;
            let garbage: Vec<u8> = (0..len).map(|i| (rng >> (i % 8 * 8)) as u8 ^ i as u8).collect();
            let _ = attacker.send_to(&garbage, addr);
            sent += 1;
        }
        gcs.pump(now());
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(sent >= 195_000, "sent {sent}");
    wait("the flood counted", 10.0, &mut gcs, &|c| {
        stats(c).is_some_and(|s| s.ground_rx_malformed > flood_start + 10_000)
    });
    let after = stats(&gcs).expect("stats");
    assert!(
        !matches!(
            gcs.state(),
            Some(IbvsMissionState::IBVS_MISSION_STATE_LAND | IbvsMissionState::IBVS_MISSION_STATE_HOLD)
        ),
        "no replayed abort landed the vehicle: {:?}",
        gcs.state()
    );

    // The operator's own abort still works; air ends the run.
    gcs.key('x', now());
    wait("abort accepted", 5.0, &mut gcs, &|c| c.saw("abort: accepted"));
    let deadline = Instant::now() + Duration::from_secs(40);
    let status = loop {
        if let Some(s) = air.0.try_wait().expect("wait") {
            break s;
        }
        assert!(Instant::now() < deadline, "air did not exit after the landing:\n{}", air_log());
        gcs.pump(now());
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success(), "{}", air_log());
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("summary")).expect("json");
    // Our abort ended it (one that comes during a gate pass lands once through the gate).
    assert_eq!(s["outcome"], "aborted", "{s}");
    let p99 = s["px4_setpoint_gap_ms_p99"].as_f64().expect("setpoint gaps");
    eprintln!(
        "flood: sent {sent}, air counted {} malformed; setpoint gap p99 {p99:.1} ms, max {} ms",
        after.ground_rx_malformed - flood_start,
        s["px4_setpoint_gap_ms_max"]
    );
    assert!(p99 < 100.0, "setpoint gap p99 {p99} ms: {s}");
    let events = std::fs::read_to_string(dir.join("run/events.log")).expect("events.log");
    assert!(events.contains("ground: rejected a packet") && events.contains(" unsigned, "), "{events}");
    assert_eq!(events.matches("ground: abort accepted").count(), 1, "only the operator's abort: {events}");
}
