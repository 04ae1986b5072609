//! The ground link against a live `air sim --wait-for-gcs`, driven by the ground station's
//! own state machine and link code (`gcs_tui::app` and `gcs_tui::net`, the terminal left
//! out): connect, arm, start, watch the target id and the IBVS error change, abort, see the
//! vehicle land. A second client with the wrong key is refused, and air counts it.

use std::time::{Duration, Instant};

use groundlink::dialect::ibvs_drone::IbvsMissionState;
use tests::TempDir;

mod support;
use support::{Client, LiveAir};

#[test]
fn a_ground_station_arms_starts_watches_and_aborts_a_live_air_sim() {
    let tmp = TempDir::new("ground-link");
    let dir = tmp.path();
    let LiveAir { mut air, addr, key, wrong, json } = LiveAir::spawn(dir, 120);
    let air_log = || std::fs::read_to_string(dir.join("air.log")).unwrap_or_default();

    let mut gcs = Client::new(addr, key);
    let mut intruder = Client::new(addr, wrong);
    let t0 = Instant::now();
    let wait_for =
        |what: &str, limit_s: f64, gcs: &mut Client, intruder: &mut Client, done: &dyn Fn(&Client) -> bool| {
            let until = t0.elapsed().as_secs_f64() + limit_s;
            loop {
                let now = t0.elapsed().as_secs_f64();
                gcs.pump(now);
                intruder.pump(now);
                if done(gcs) {
                    return now;
                }
                assert!(now < until, "waited {limit_s} s for {what}; events {:?}\nair:\n{}", gcs.app.events, air_log());
                std::thread::sleep(Duration::from_millis(10));
            }
        };

    // Connect: air waits for us, with the autopilot heard.
    wait_for("the link and a waiting mission", 30.0, &mut gcs, &mut intruder, &|c| {
        c.app.vehicle.heartbeat_s.is_some() && c.app.status.as_ref().is_some_and(|(_, s)| s.waiting_for_start == 1)
    });
    assert_eq!(gcs.state(), Some(IbvsMissionState::IBVS_MISSION_STATE_IDLE));
    assert!(!gcs.app.vehicle.armed);

    // The intruder tries to start the mission with the wrong key.
    let now = t0.elapsed().as_secs_f64();
    intruder.key('s', now);
    wait_for("air to count the wrong-key packets", 10.0, &mut gcs, &mut intruder, &|c| {
        c.app.air_stats.as_ref().is_some_and(|(_, s)| s.ground_rx_bad_signature >= 2)
    });
    assert!(!intruder.app.linked(t0.elapsed().as_secs_f64()), "air never answers a wrong key");
    assert_eq!(intruder.app.rx.rx_ok, 0);
    assert_eq!(gcs.state(), Some(IbvsMissionState::IBVS_MISSION_STATE_IDLE), "the intruder started nothing");

    // Arm behind the confirm prompt, as an operator would: again while PX4 says its
    // estimator is not ready (the simulated PX4 warms up for 2 s, as the real one does).
    for attempt in 0.. {
        let now = t0.elapsed().as_secs_f64();
        gcs.key('a', now);
        gcs.key('y', now);
        wait_for("an answer to arm", 5.0, &mut gcs, &mut intruder, &|c| {
            c.app.vehicle.armed || c.app.events.iter().filter(|e| e.text.contains("Arming denied")).count() > attempt
        });
        if gcs.app.vehicle.armed {
            break;
        }
        assert!(attempt < 5, "PX4 kept refusing to arm: {:?}", gcs.app.events);
        std::thread::sleep(Duration::from_millis(500));
    }
    assert!(gcs.saw("arm: accepted"));
    gcs.key('s', t0.elapsed().as_secs_f64());
    wait_for("start accepted", 5.0, &mut gcs, &mut intruder, &|c| c.saw("start: accepted"));
    assert!(gcs.app.status.as_ref().is_some_and(|(_, s)| s.target_id == -1), "no target before takeoff");

    // Watch the servo: target id 0 and an error that changes as the drone closes in.
    wait_for("tracking tag 0", 40.0, &mut gcs, &mut intruder, &|c| {
        c.state() == Some(IbvsMissionState::IBVS_MISSION_STATE_TRACK)
            && c.app.status.as_ref().is_some_and(|(_, s)| s.target_id == 0)
    });
    let first = gcs.app.history.len();
    let tracking_since = t0.elapsed().as_secs_f64();
    wait_for("3 s of IBVS error", 10.0, &mut gcs, &mut intruder, &|c| {
        c.app.history.back().is_some_and(|(t, _, _)| t - tracking_since > 3.0)
    });
    let norms: Vec<f64> = gcs.app.history.iter().skip(first.saturating_sub(1)).map(|h| h.2).collect();
    let (lo, hi) = norms.iter().fold((f64::MAX, f64::MIN), |(l, h), n| (l.min(*n), h.max(*n)));
    // IBVS_MISSION_STATUS comes at 10 Hz; a loaded CI machine runs the real-time
    // simulation slower (one run gave 20 in the 3 s), so a dozen is what is asked.
    assert!(norms.len() > 12 && hi - lo > 0.02, "the error changes while tracking: {norms:?}");
    assert!(gcs.app.avoidance.is_some(), "avoidance status arrives");

    // Abort: accepted at once, the vehicle lands and disarms.
    gcs.key('x', t0.elapsed().as_secs_f64());
    wait_for("abort accepted", 5.0, &mut gcs, &mut intruder, &|c| c.saw("abort: accepted"));
    wait_for("the vehicle landed and disarmed", 30.0, &mut gcs, &mut intruder, &|c| {
        c.app.vehicle.landed == Some(true) && !c.app.vehicle.armed
    });
    assert!(gcs.app.loss() < 0.05, "loopback loses little: {}", gcs.app.loss());

    // air ends the mission by itself and says why.
    let deadline = Instant::now() + Duration::from_secs(20);
    let status = loop {
        if let Some(s) = air.0.try_wait().expect("wait") {
            break s;
        }
        assert!(Instant::now() < deadline, "air did not exit after the landing:\n{}", air_log());
        gcs.pump(t0.elapsed().as_secs_f64());
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success(), "{}", air_log());
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("summary")).expect("json");
    assert_eq!(s["outcome"], "aborted", "{s}");
    assert_eq!(s["collisions"].as_array().map(Vec::len), Some(0), "{s}");
    let events = std::fs::read_to_string(dir.join("run/events.log")).expect("events.log");
    assert!(events.contains("ground: arm accepted") && events.contains("ground: abort accepted"), "{events}");
    assert!(events.contains("ground: rejected a packet from") && events.contains("bad signature"), "{events}");
}
