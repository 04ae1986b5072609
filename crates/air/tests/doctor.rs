//! `air doctor` against `sim px4` (the simulator's PX4, answering PX4's parameter protocol
//! with PX4's defaults), the simulated camera, rendered frames and wrong files: every line
//! ok when everything is right, and a FAIL naming what is wrong when one thing is not.

use std::process::{Command, Stdio};

use tests::{Killed, TempDir, free_udp_port, root, sibling};

const AIR: &str = env!("CARGO_BIN_EXE_air");

/// `sim px4` on a free loopback port with `params` (NAME=VALUE); its address for air.
fn sim_px4(params: &[&str]) -> (Killed, String) {
    let port = free_udp_port();
    let mut c = Command::new(sibling(AIR, "sim"));
    c.args(["px4", "--mavlink", &format!("udpin:127.0.0.1:{port}"), "--duration-s", "60"]);
    for p in params {
        c.args(["--param", p]);
    }
    let child = c.stderr(Stdio::null()).spawn().expect("sim px4");
    std::thread::sleep(std::time::Duration::from_millis(300));
    (Killed(child), format!("udpout:127.0.0.1:{port}"))
}

/// Runs `air doctor --json` with `args`; the exit code and the lines by check name.
fn doctor(args: &[&str]) -> (i32, Vec<serde_json::Value>, String) {
    let out = Command::new(AIR).arg("doctor").args(args).arg("--json").output().expect("air doctor");
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    let v: serde_json::Value = serde_json::from_str(stdout.trim())
        .unwrap_or_else(|e| panic!("{e}: {stdout}\n{}", String::from_utf8_lossy(&out.stderr)));
    (out.status.code().unwrap_or(-1), v["lines"].as_array().expect("lines").clone(), stdout)
}

fn line<'a>(lines: &'a [serde_json::Value], check: &str) -> &'a serde_json::Value {
    lines.iter().find(|l| l["check"] == check).unwrap_or_else(|| panic!("no `{check}` line in {lines:?}"))
}

fn default_config() -> String {
    root().join("config/mission.example.toml").display().to_string()
}

#[test]
fn the_default_config_against_sim_px4_is_ok_on_every_line() {
    let (_px4, mavlink) = sim_px4(&[]);
    let (code, lines, out) = doctor(&["--config", &default_config(), "--camera", "sim", "--mavlink", &mavlink]);
    assert_eq!(code, 0, "{out}");
    for l in &lines {
        assert_eq!(l["verdict"], "ok", "{l}");
    }
    // Every check the issue lists is there, in a user's order.
    let checks: Vec<&str> = lines.iter().filter_map(|l| l["check"].as_str()).collect();
    for want in [
        "config",
        "camera size",
        "camera rate",
        "camera exposure",
        "tag",
        "intrinsics",
        "depth model",
        "ONNX Runtime",
        "PX4 heard",
        "PX4 COM_OF_LOSS_T",
        "PX4 COM_OBL_RC_ACT",
        "PX4 COM_RC_OVERRIDE",
        "PX4 EKF2 aiding",
        "PX4 MAVLink ports",
    ] {
        assert!(checks.contains(&want), "{want} missing: {checks:?}");
    }
    assert!(line(&lines, "PX4 heard")["found"].as_str().unwrap().contains("firmware 1.15.4"), "{out}");
    assert!(line(&lines, "tag")["found"].as_str().unwrap().contains("tag 0 of gate 1 seen at"), "{out}");
}

#[test]
fn a_ten_second_offboard_loss_timeout_fails_naming_it() {
    let (_px4, mavlink) = sim_px4(&["COM_OF_LOSS_T=10"]);
    let (code, lines, out) = doctor(&["--config", &default_config(), "--mavlink", &mavlink, "--no-avoidance"]);
    assert_eq!(code, 1, "{out}");
    let l = line(&lines, "PX4 COM_OF_LOSS_T");
    assert_eq!(l["verdict"], "fail", "{out}");
    assert!(l["found"].as_str().unwrap().contains("10.0 s"), "{l}");
    assert!(l["fix"].as_str().unwrap().contains("COM_OF_LOSS_T 1"), "{l}");
    // The rest of PX4's lines are still judged.
    assert_eq!(line(&lines, "PX4 EKF2 aiding")["verdict"], "ok", "{out}");
}

#[test]
fn intrinsics_of_another_image_size_fail_naming_both_sizes() {
    let tmp = TempDir::new("doctor-intrinsics");
    let frames = tmp.join("frames");
    std::fs::create_dir_all(&frames).expect("frames folder");
    vision::image::RgbImage::new(640, 480).write_png(&frames.join("0001.png")).expect("a 640x480 frame");
    let mut k = common::camera::CameraIntrinsics::d435i_640x480();
    (k.width, k.height) = (1280, 720);
    let yaml = tmp.join("hd.yaml");
    // As `calib intrinsics` writes it, with a poor fit recorded.
    std::fs::write(&yaml, format!("{}avg_reprojection_error: 1.8\ncalib_coverage: 0.4\n", k.to_opencv_yaml()))
        .expect("intrinsics");
    let text = std::fs::read_to_string(root().join("config/mission.example.toml")).expect("config");
    let config = tmp.join("mission.toml");
    std::fs::write(&config, text.replace("intrinsics = \"\"", &format!("intrinsics = \"{}\"", yaml.display())))
        .expect("config");
    let (code, lines, out) = doctor(&[
        "--config",
        config.to_str().unwrap(),
        "--camera",
        frames.to_str().unwrap(),
        "--no-avoidance",
        "--mavlink",
        &format!("udpout:127.0.0.1:{}", free_udp_port()),
        "--px4-timeout-s",
        "0.5",
    ]);
    assert_eq!(code, 1, "{out}");
    let l = line(&lines, "camera size");
    assert_eq!(l["verdict"], "fail", "{out}");
    let found = l["found"].as_str().unwrap();
    assert!(found.contains("640x480") && found.contains("1280x720"), "{found}");
    let l = line(&lines, "intrinsics");
    assert_eq!(l["verdict"], "warn", "{out}");
    assert!(l["found"].as_str().unwrap().contains("RMS 1.80 px, coverage 40 %"), "{l}");
}

#[test]
fn no_autopilot_fails_after_the_stated_timeout() {
    let start = std::time::Instant::now();
    let (code, lines, out) = doctor(&[
        "--config",
        &default_config(),
        "--no-avoidance",
        "--mavlink",
        &format!("udpout:127.0.0.1:{}", free_udp_port()),
        "--px4-timeout-s",
        "2",
    ]);
    let took = start.elapsed().as_secs_f64();
    assert_eq!(code, 1, "{out}");
    let l = line(&lines, "PX4 heard");
    assert_eq!(l["verdict"], "fail", "{out}");
    assert!(
        l["found"].as_str().unwrap().contains("no autopilot heartbeat")
            && l["found"].as_str().unwrap().contains("in 2 s"),
        "{l}"
    );
    assert!(took >= 2.0, "gave up after {took:.1} s, before its 2 s");
}

#[test]
fn the_text_form_prints_one_line_per_check_and_the_fix() {
    let out = Command::new(AIR)
        .args(["doctor", "--config", &default_config(), "--no-avoidance", "--px4-timeout-s", "0.3"])
        .args(["--mavlink", &format!("udpout:127.0.0.1:{}", free_udp_port())])
        .output()
        .expect("air doctor");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.lines().any(|l| l.starts_with("FAIL PX4 heard: no autopilot heartbeat")), "{text}");
    assert!(text.lines().any(|l| l.starts_with("     fix: ")), "{text}");
    assert!(text.lines().any(|l| l.starts_with("warn camera: not checked")), "{text}");
    assert!(text.trim_end().ends_with("1 FAIL"), "{text}");
}

#[test]
fn the_model_line_times_one_inference_and_names_the_provider() {
    let tmp = TempDir::new("doctor-model");
    tests::make_models(tmp.path());
    let model = tmp.join("tiny_depth.onnx");
    let dead = format!("udpout:127.0.0.1:{}", free_udp_port());
    let base = ["--config", &default_config(), "--mavlink", &dead, "--px4-timeout-s", "0.3"];
    let (_, lines, out) = doctor(&[&base[..], &["--model", model.to_str().unwrap()]].concat());
    let l = line(&lines, "depth model");
    assert_eq!(l["verdict"], "ok", "{out}");
    let found = l["found"].as_str().unwrap();
    assert!(
        found.contains("input `image` 32x24") && found.contains("one inference") && found.contains("on CPU"),
        "{found}"
    );
    assert!(line(&lines, "ONNX Runtime")["found"].as_str().unwrap().contains("version 1."), "{out}");
    // The GPU providers on a build without them: a FAIL that says how to get them.
    let (_, lines, out) =
        doctor(&[&base[..], &["--model", model.to_str().unwrap(), "--providers", "cuda,cpu"]].concat());
    let l = line(&lines, "depth model");
    assert_eq!(l["verdict"], "fail", "{out}");
    assert!(l["found"].as_str().unwrap().contains("--features cuda"), "{l}");
    // A missing model names the way out.
    let (_, lines, out) = doctor(&[&base[..], &["--model", "/nonexistent/m.onnx"]].concat());
    let l = line(&lines, "depth model");
    assert_eq!(l["verdict"], "fail", "{out}");
    assert!(l["fix"].as_str().unwrap().contains("--no-avoidance"), "{l}");
}
