//! The fuzz targets: one function per parser of outside data, each taking arbitrary bytes
//! and panicking only on a bug (a parser must refuse bad input with an error, never
//! panic, and what it accepts must be consistent).
//!
//! Two fuzzers drive the same functions:
//! - the stable toolchain's mutation fuzzer (`tests::fuzz`, run by `tests/stable.rs` in
//!   the test suite, 2,000 inputs a target, or `FUZZ_SECONDS` each);
//! - cargo-fuzz's libFuzzer, coverage-guided (`fuzz/fuzz_targets/`, `scripts/fuzz.sh`).
//!
//! Both start from the seeds in `fuzz/corpus/<target>/`.

use mavlink::dialects::common::MavMessage;
use mavlink::{MavlinkReader, MavlinkVersion};

use common::camera::CameraIntrinsics;
use common::config::Config;
use common::frames::BodyVelocitySetpoint;
use flight::px4_link::{LinkParams, Px4Link};
use groundlink::codec::Codec;
use sim::arena::Arena;
use sim::faults::{Fault, FaultPlan};

/// A target: its corpus name, the tokens a mutator may splice in, and the function.
pub struct Target {
    pub name: &'static str,
    pub tokens: &'static [&'static [u8]],
    pub run: fn(&[u8]),
}

/// Every target, by its corpus folder's name.
pub const TARGETS: [Target; 7] = [
    Target { name: "ground_frame", tokens: &[&[0xFD], &[0xFE], &[0x01, 0x00]], run: ground_frame },
    Target {
        name: "mission_config",
        tokens: &[b"[[mission.gates]]\n", b" = ", b"\"", b"[ibvs.gain.adaptive]\n", b"1e400", b"nan"],
        run: mission_config,
    },
    Target {
        name: "camera_yaml",
        tokens: &[b"data: [", b"]\n", b"rows: 3\n", b"!!opencv-matrix", b"-", b": "],
        run: camera_yaml,
    },
    Target {
        name: "arena",
        tokens: &[b"[[gates]]\n", b"[[obstacles]]\n", b"[gates.tag]\n", b" = [", b"], ", b"-1e300"],
        run: arena,
    },
    Target { name: "fault_list", tokens: &[b"@", b"+", b"=", b"\", \"", b"gust", b"tag-occlusion"], run: fault_list },
    Target {
        name: "board_yaml",
        tokens: &[b"tagCols: ", b"first_id: ", b"spacing: ", b"1e12", b"-5", b"\n"],
        run: board_yaml,
    },
    Target { name: "px4_messages", tokens: &[&[0xFD], &[0x00, 0x00, 0x00]], run: px4_messages },
];

/// The key the ground-link target signs with (the seeds are signed with it).
pub const GROUND_KEY: [u8; 32] = [7; 32];

/// Ground-link frames: decoding and verification, signed and unsigned; every datagram
/// is counted once, accepted or rejected.
pub fn ground_frame(bytes: &[u8]) {
    let mut signed = Codec::signed(GROUND_KEY, 1, 1, 191);
    let mut open = Codec::insecure(1, 191);
    let a = signed.decode(bytes);
    let b = open.decode(bytes);
    assert_eq!(signed.counters.rx_ok + signed.counters.rx_rejected(), a.len() as u32);
    assert_eq!(open.counters.rx_ok + open.counters.rx_rejected(), b.len() as u32);
}

/// The mission file: what it accepts round-trips.
pub fn mission_config(bytes: &[u8]) {
    if let Ok(text) = std::str::from_utf8(bytes)
        && let Ok(c) = Config::from_toml_str(text, "fuzz.toml")
    {
        Config::from_toml_str(&c.to_toml(), "again.toml").expect("a checked config round-trips");
    }
}

/// Camera intrinsics, OpenCV and ROS YAML.
pub fn camera_yaml(bytes: &[u8]) {
    if let Ok(text) = std::str::from_utf8(bytes) {
        let _ = CameraIntrinsics::from_yaml_str(text);
    }
}

/// The arena file.
pub fn arena(bytes: &[u8]) {
    if let Ok(text) = std::str::from_utf8(bytes) {
        let _ = Arena::from_toml_str(text, "fuzz.toml");
    }
}

/// Fault lists: each fault it accepts prints and parses back to itself.
pub fn fault_list(bytes: &[u8]) {
    if let Ok(text) = std::str::from_utf8(bytes)
        && let Ok(plan) = FaultPlan::from_toml_str(text, "fuzz.toml")
    {
        for f in &plan.faults {
            assert_eq!(f.to_string().parse::<Fault>().as_ref(), Ok(f), "round trip of {f}");
        }
    }
}

/// Board files: ours and Kalibr's `aprilgrid.yaml`.
pub fn board_yaml(bytes: &[u8]) {
    if let Ok(text) = std::str::from_utf8(bytes) {
        let _ = calib::boardfile::parse(text, "fuzz.yaml");
    }
}

/// The autopilot's datagrams into the PX4 link: whatever arrives, the setpoints sent
/// stay finite.
pub fn px4_messages(bytes: &[u8]) {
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
}
