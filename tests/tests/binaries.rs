//! Every binary of the workspace has a real `--help` and explains bad input in one line.

use tests::run;

#[test]
fn every_binary_explains_itself() {
    for (pkg, bin, words) in [
        ("air", "air", &["ibvs-demo", "sim", "run", "detect", "depth"][..]),
        ("sim", "sim", &["render", "px4"][..]),
        ("gcs-tui", "gcs-tui", &["--connect", "--key", "abort"][..]),
        ("calib", "calib", &["board", "intrinsics", "desired"][..]),
    ] {
        let (code, out, _) = run(pkg, bin, &["--help"]);
        assert_eq!(code, 0, "{bin} --help");
        for w in words {
            assert!(out.contains(w), "{bin} --help mentions {w}:\n{out}");
        }
    }
}

#[test]
fn gcs_tui_explains_bad_arguments_and_a_missing_terminal() {
    let (code, _, err) = run("gcs-tui", "gcs-tui", &["--key", "/nonexistent/ground.key"]);
    assert_eq!(code, 1);
    assert!(err.contains("cannot read key file /nonexistent/ground.key") && err.contains("--insecure"), "{err}");
    let (code, _, err) = run("gcs-tui", "gcs-tui", &["--insecure", "--connect", "tcp:1.2.3.4:5"]);
    assert_eq!(code, 1);
    assert!(err.contains("expected udp:HOST:PORT"), "{err}");
    // Under `cargo test` stdin is no terminal: a clear error, no panic, nothing left raw.
    let (code, _, err) = run("gcs-tui", "gcs-tui", &["--insecure"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("gcs-tui: error:") && !err.contains("panicked"), "{err}");
}

#[test]
fn air_keygen_writes_a_private_key_where_both_ends_look() {
    let dir = std::env::temp_dir().join(format!("ibvs-keygen-cli-{}", std::process::id()));
    let out = std::process::Command::new(tests::bin("air", "air"))
        .arg("keygen")
        .env("XDG_CONFIG_HOME", &dir)
        .output()
        .expect("spawn");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let key = dir.join("ibvs-drone/ground.key");
    let text = std::fs::read_to_string(&key).expect("key written at the default path");
    assert_eq!(text.trim().len(), 64);
    let again = std::process::Command::new(tests::bin("air", "air"))
        .arg("keygen")
        .env("XDG_CONFIG_HOME", &dir)
        .output()
        .expect("spawn");
    assert!(!again.status.success() && String::from_utf8_lossy(&again.stderr).contains("--force"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ibvs_demo_prints_a_decaying_error() {
    let (code, out, err) = run("air", "air", &["ibvs-demo", "--every-s", "1"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("converged in"), "{out}");
    // The error column decreases row after row.
    let errors: Vec<f64> = out
        .lines()
        .filter_map(|l| {
            let mut cols = l.split_whitespace();
            let t = cols.next()?.parse::<f64>().ok()?;
            let e = cols.next()?.parse::<f64>().ok()?;
            (t >= 0.0).then_some(e)
        })
        .collect();
    assert!(errors.len() > 5, "{out}");
    assert!(errors.windows(2).all(|w| w[1] <= w[0] + 1e-9), "{errors:?}");
    assert!(errors.last().copied().unwrap_or(1.0) <= 1.05e-3, "{errors:?}");
}

#[test]
fn ibvs_demo_rejects_bad_arguments_with_one_line() {
    let (code, _, err) = run("air", "air", &["ibvs-demo", "--gain=-2"]);
    assert_eq!(code, 1);
    assert!(err.contains("--gain = -2 is out of range"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}

#[test]
fn check_config_accepts_the_example_and_names_the_bad_field() {
    let example = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/mission.example.toml");
    let (code, out, err) = run("air", "air", &["check-config", example]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("valid") && out.contains("tag_id = 1"), "{out}");

    let dir = std::env::temp_dir().join(format!("ibvs-check-config-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    let bad = dir.join("bad.toml");
    let text = std::fs::read_to_string(example).expect("example").replace("lambda = 0.6", "lambda = -0.6");
    std::fs::write(&bad, text).expect("write");
    let (code, _, err) = run("air", "air", &["check-config", bad.to_str().expect("utf8")]);
    assert_eq!(code, 1);
    assert!(err.contains("bad.toml: `ibvs.gain.constant.lambda` = -0.6 must be positive"), "{err}");
    assert!(err.contains("fix:"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");

    let (code, _, err) = run("air", "air", &["check-config", "/nonexistent/m.toml"]);
    assert_eq!(code, 1);
    assert!(err.contains("cannot read /nonexistent/m.toml"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sim_render_writes_the_frame_and_its_depth() {
    let dir = std::env::temp_dir().join(format!("ibvs-sim-render-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    let (frame, depth) = (dir.join("f.png"), dir.join("d.png"));
    let (code, out, err) = run(
        "sim",
        "sim",
        &[
            "render",
            "--pose",
            "0,0,-1,0,0,0",
            "--out",
            frame.to_str().expect("utf8"),
            "--depth-out",
            depth.to_str().expect("utf8"),
        ],
    );
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("640x480"), "{out}");
    // PNG signature and a plausible size.
    let bytes = std::fs::read(&frame).expect("frame written");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert!(std::fs::metadata(&depth).expect("depth written").len() > 1000);

    let (code, _, err) = run("sim", "sim", &["render", "--pose", "0,0,-1,0,0", "--out", "x.png"]);
    assert_eq!(code, 1);
    assert!(err.contains("--pose needs six comma-separated numbers"), "{err}");
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        "[room]\nx_m = [0.0, 5.0]\ny_m = [0.0, 5.0]\nheight_m = 3.0\n[takeoff]\nposition_m = [9.0, 1.0]\n",
    )
    .expect("write");
    let (code, _, err) = run(
        "sim",
        "sim",
        &["render", "--arena", bad.to_str().expect("utf8"), "--pose", "1,1,-1,0,0,0", "--out", "x.png"],
    );
    assert_eq!(code, 1);
    assert!(err.contains("bad.toml: `takeoff.position_m` must lie inside the room"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn calib_board_writes_printable_boards_and_the_board_file() {
    let dir = std::env::temp_dir().join(format!("ibvs-calib-board-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    for ext in ["png", "svg", "pdf"] {
        let out = dir.join(format!("board.{ext}"));
        let (code, text, err) = run(
            "calib",
            "calib",
            &["board", "--rows", "4", "--cols", "5", "--dpi", "150", "--out", out.to_str().expect("utf8")],
        );
        assert_eq!(code, 0, "{err}");
        assert!(text.contains("print it at 100 %"), "{text}");
        let bytes = std::fs::read(&out).expect("written");
        let magic: &[u8] = match ext {
            "png" => b"\x89PNG",
            "svg" => b"<svg",
            _ => b"%PDF",
        };
        assert!(bytes.starts_with(magic), "{ext}");
    }
    let yaml = std::fs::read_to_string(dir.join("board.yaml")).expect("board file");
    assert!(yaml.contains("rows: 4") && yaml.contains("cols: 5") && yaml.contains("tag_size_m: 0.04"), "{yaml}");
    let (code, _, err) =
        run("calib", "calib", &["board", "--spacing", "0.1", "--out", dir.join("x.png").to_str().expect("utf8")]);
    assert_eq!(code, 1);
    assert!(err.contains("`spacing` = 0.1 must be at least 0.25"), "{err}");
    let (code, _, err) = run(
        "calib",
        "calib",
        &["intrinsics", "--board", dir.join("board.yaml").to_str().expect("utf8"), "/nonexistent"],
    );
    assert_eq!(code, 1);
    assert!(err.contains("cannot read folder /nonexistent"), "{err}");
}
