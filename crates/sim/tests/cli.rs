//! `sim` has a real `--help`, writes the frames it is asked for, and explains bad input.

use tests::{TempDir, run};

const SIM: &str = env!("CARGO_BIN_EXE_sim");

#[test]
fn help_names_render_and_px4() {
    let (code, out, _) = run(SIM, &["--help"]);
    assert_eq!(code, 0);
    for w in ["render", "px4"] {
        assert!(out.contains(w), "sim --help mentions {w}:\n{out}");
    }
}

#[test]
fn render_writes_the_frame_and_its_depth() {
    let dir = TempDir::new("sim-render");
    let (code, out, err) =
        run(SIM, &["render", "--pose", "0,0,-1,0,0,0", "--out", &dir.arg("f.png"), "--depth-out", &dir.arg("d.png")]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("640x480"), "{out}");
    let bytes = std::fs::read(dir.join("f.png")).expect("frame written");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert!(std::fs::metadata(dir.join("d.png")).expect("depth written").len() > 1000);
}

#[test]
fn a_short_pose_says_what_is_expected() {
    let (code, _, err) = run(SIM, &["render", "--pose", "0,0,-1,0,0", "--out", "x.png"]);
    assert_eq!(code, 1);
    assert!(err.contains("--pose needs six comma-separated numbers"), "{err}");
}

#[test]
fn a_bad_arena_names_the_file_and_the_field() {
    let dir = TempDir::new("sim-bad-arena");
    std::fs::write(
        dir.join("bad.toml"),
        "[room]\nx_m = [0.0, 5.0]\ny_m = [0.0, 5.0]\nheight_m = 3.0\n[takeoff]\nposition_m = [9.0, 1.0]\n",
    )
    .expect("write");
    let (code, _, err) =
        run(SIM, &["render", "--arena", &dir.arg("bad.toml"), "--pose", "1,1,-1,0,0,0", "--out", "x.png"]);
    assert_eq!(code, 1);
    assert!(err.contains("bad.toml: `takeoff.position_m` must lie inside the room"), "{err}");
}
