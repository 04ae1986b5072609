//! `air detect` and `air depth` as a user runs them: on frames the simulator renders, and
//! with models tests/py/make_models.py generates.

use std::path::Path;
use std::process::Command;

use tests::{TempDir, python, run};

const AIR: &str = env!("CARGO_BIN_EXE_air");

/// A frame of the default arena from a body pose (x, y, z, roll, pitch, yaw), as PNG.
fn render(pose: [f64; 6], path: &Path) {
    let arena = sim::arena::Arena::paper_default();
    let r = sim::render::Renderer::new(common::camera::CameraIntrinsics::d435i_640x480(), &arena);
    let p = nalgebra::Vector3::new(pose[0], pose[1], pose[2]);
    let cam = sim::render::CameraPose::from_body(p, pose[3], pose[4], pose[5], &Default::default());
    let (rgb, _) = r.render(&cam, &sim::render::Effects::default());
    rgb.write_png(path).expect("frame written");
}

fn s(p: &std::path::Path) -> &str {
    p.to_str().expect("utf-8 path")
}

#[test]
fn detect_finds_the_rendered_tag_and_its_distance() {
    let tmp = TempDir::new("perception-detect");
    let dir = tmp.path();
    let frame = dir.join("frame.png");
    // 2.0 m in front of gate 1's tag (tag centre at x = 2.97, 1.0 m up).
    render([0.97, 0.0, -1.0, 0.0, 0.0, 0.0], &frame);
    let yaml = dir.join("camera.yaml");
    std::fs::write(&yaml, common::camera::CameraIntrinsics::d435i_640x480().to_opencv_yaml()).expect("yaml");
    let (code, out, err) = run(AIR, &["detect", s(&frame), "--json", "--intrinsics", s(&yaml), "--tag-size-m", "0.16"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).expect("one JSON line");
    let d = &v["detections"][0];
    assert_eq!(d["id"], 0, "{v}");
    let dist = d["pose"]["distance_m"].as_f64().expect("distance");
    assert!((dist - 2.0).abs() < 0.03, "distance {dist}");
    let z = d["pose"]["translation_m"][2].as_f64().expect("z");
    assert!((z - 2.0).abs() < 0.03, "tag straight ahead: {z}");

    // The table form, a folder input, an unreadable file and a missing path.
    std::fs::write(dir.join("broken.png"), b"not a png").expect("write");
    let (code, out, err) = run(AIR, &["detect", s(dir), "/nonexistent/x.png"]);
    assert_eq!(code, 1, "some inputs failed");
    assert!(out.contains("frame.png: 640x480, 1 tag(s)"), "{out}");
    assert!(out.contains("id   0"), "{out}");
    assert!(err.contains("broken.png"), "names the unreadable file: {err}");
    assert!(err.contains("/nonexistent/x.png: no such file, folder or camera"), "{err}");
}

#[test]
fn depth_runs_a_model_and_refuses_bad_ones() {
    let tmp = TempDir::new("perception-depth");
    let dir = tmp.path();
    let status = Command::new(python())
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/py/make_models.py"))
        .arg(dir)
        .status()
        .expect("python");
    assert!(status.success());
    let frame = dir.join("frame.png");
    render([0.0, 0.0, -1.0, 0.0, 0.0, 0.0], &frame);
    let out_png = dir.join("depth.png");
    let model = dir.join("tiny_depth.onnx");
    let (code, out, err) = run(AIR, &["depth", s(&frame), "--model", s(&model), "--out", s(&out_png)]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("input `image` 32x24, output `depth`"), "{out}");
    assert!(out.contains("obstacle decision:"), "{out}");
    assert!(out_png.exists());
    assert!(dir.join("depth_mask.png").exists());

    let bad = dir.join("two_inputs.onnx");
    let (code, _, err) = run(AIR, &["depth", s(&frame), "--model", s(&bad), "--out", s(&out_png)]);
    assert_eq!(code, 1);
    assert!(err.contains("not a depth model"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");

    let (code, _, err) = run(
        AIR,
        &[
            "depth",
            s(&frame),
            "--model",
            s(&model),
            "--out",
            s(&out_png),
            "--library",
            "/nonexistent/libonnxruntime.so",
        ],
    );
    assert_eq!(code, 1);
    assert!(err.contains("/nonexistent/libonnxruntime.so (depth.library) does not exist"), "{err}");
}
