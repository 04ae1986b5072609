//! Fuzzing the pure core's parsers of outside data on the stable toolchain (see
//! `tests::fuzz`): the mission file and camera intrinsics YAML (OpenCV and ROS) must
//! answer any input with a value or an error, never a panic.

use common::camera::CameraIntrinsics;
use common::config::Config;

#[test]
fn mission_files_never_panic_the_parser() {
    let tokens: &[&[u8]] = &[b"[[mission.gates]]\n", b" = ", b"\"", b"[ibvs.gain.adaptive]\n", b"1e400", b"nan"];
    tests::fuzz::fuzz("mission_config", tokens, |bytes| {
        if let Ok(text) = std::str::from_utf8(bytes)
            && let Ok(c) = Config::from_toml_str(text, "fuzz.toml")
        {
            // What parses and validates prints and parses again.
            Config::from_toml_str(&c.to_toml(), "again.toml").expect("a checked config round-trips");
        }
    });
}

#[test]
fn camera_yaml_never_panics_the_parser() {
    let tokens: &[&[u8]] = &[b"data: [", b"]\n", b"rows: 3\n", b"!!opencv-matrix", b"-", b": "];
    tests::fuzz::fuzz("camera_yaml", tokens, |bytes| {
        if let Ok(text) = std::str::from_utf8(bytes) {
            let _ = CameraIntrinsics::from_yaml_str(text);
        }
    });
}
