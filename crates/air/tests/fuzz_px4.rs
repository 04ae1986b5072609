//! Fuzzing the PX4 link's handling of what the autopilot sends, on the stable toolchain
//! (see `tests::fuzz`): any datagram is parsed as MAVLink 2 and every message in it fed to
//! `Px4Link::on_message`, then the link is polled; nothing may panic, and the setpoints
//! it sends stay finite.

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion};

use air::px4_link::{LinkParams, Px4Link};
use common::frames::BodyVelocitySetpoint;

#[test]
fn autopilot_datagrams_never_panic_the_link() {
    tests::fuzz::fuzz("px4_messages", &[&[0xFD], &[0x00, 0x00, 0x00]], |bytes| {
        let mut link = Px4Link::new(LinkParams::default());
        link.set_command(0.0, BodyVelocitySetpoint { forward_m_s: 0.3, ..BodyVelocitySetpoint::HOLD });
        let mut reader = MavlinkReader::new(bytes);
        let mut t = 0.0;
        while let Ok((h, msg)) = reader.read_message::<MavMessage>(MavlinkVersion::V2) {
            t += 0.01;
            link.on_message(t, h.component_id, &msg);
            for m in link.poll(t) {
                if let MavMessage::SET_POSITION_TARGET_LOCAL_NED(s) = m {
                    assert!(s.vx.is_finite() && s.vy.is_finite() && s.vz.is_finite() && s.yaw_rate.is_finite());
                }
            }
        }
        let _ = link.vehicle_state();
        let _ = link.tilt();
    });
}

/// The seed corpus is one datagram of each message the simulated PX4 streams, and one with
/// all of them: written here into a temporary folder (`FUZZ_WRITE_SEEDS=1` writes the
/// corpus itself) and compared with the committed seeds.
#[test]
fn the_seeds_are_what_the_simulated_px4_sends() {
    let tmp = tests::TempDir::new("px4-seeds");
    let dir = if std::env::var_os("FUZZ_WRITE_SEEDS").is_some() {
        tests::root().join("fuzz/corpus/px4_messages")
    } else {
        tmp.path().to_path_buf()
    };
    std::fs::create_dir_all(&dir).expect("corpus folder");
    let px4 = sim::px4::Px4Sim::new(sim::arena::Arena::paper_default(), Default::default(), Default::default());
    let header = MavHeader { system_id: 1, component_id: 1, sequence: 0 };
    let mut all = Vec::new();
    for name in sim::px4::STREAMS.iter().map(|(n, _)| *n) {
        let mut bytes = Vec::new();
        mavlink::write_v2_msg(&mut bytes, header, &px4.telemetry(name)).expect("encode");
        std::fs::write(dir.join(name), &bytes).expect("seed");
        all.extend(bytes);
    }
    mavlink::write_v2_msg(&mut all, header, &px4.heartbeat()).expect("encode");
    std::fs::write(dir.join("all"), &all).expect("seed");
    let fresh = std::fs::read(dir.join("all")).expect("written");
    let committed = std::fs::read(tests::root().join("fuzz/corpus/px4_messages/all")).expect("committed seed");
    assert_eq!(fresh, committed, "the corpus is stale: FUZZ_WRITE_SEEDS=1 rewrites it");
}
