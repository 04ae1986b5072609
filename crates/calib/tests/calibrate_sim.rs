//! Calibration on simulator-rendered captures with known intrinsics and distortion, noise
//! on: the recovered intrinsics, the refusal of a wrong board, `calib desired` at a known
//! distance, and the written YAML read back by `air` and by OpenCV.

use std::path::Path;
use std::process::Command;

use nalgebra::{Matrix3, Vector3};

use calib::{boardfile, desired, intrinsics};
use common::camera::CameraIntrinsics;
use vision::board::{Board, render_view};

mod support;
use support::{board, capture_poses, tmp};

fn render_captures(dir: &Path, b: &Board, cam: &CameraIntrinsics, n: usize) {
    let patterns = b.patterns().expect("patterns");
    for (k, (r, t)) in capture_poses(b, n).iter().enumerate() {
        let img = render_view(b, &patterns, cam, r, t, 2.0, k as u64);
        img.write_png(&dir.join(format!("view_{k:02}.png"))).expect("write");
    }
}

#[test]
fn intrinsics_from_rendered_board_views() {
    let truth = CameraIntrinsics::d435i_640x480();
    let b = board();
    let dir = tmp("views");
    render_captures(&dir, &b, &truth, 24);
    let mut warnings = vec![];
    let collected = intrinsics::collect_views(&dir, &b, None, &mut |_, _| {}, &mut warnings).expect("views");
    assert_eq!(collected.layout.layout, vision::board::Layout::OURS, "our own board, found as ours");
    let (views, size) = (collected.views, collected.size);
    assert!(views.len() >= 20, "{} usable views; {warnings:?}", views.len());
    let c = intrinsics::calibrate(&views, size, 6).expect("calibrates");
    let k = &c.camera;
    eprintln!(
        "fx {:.3} fy {:.3} cx {:.3} cy {:.3} dist {:?} rms {:.3} coverage {:.2}",
        k.fx, k.fy, k.cx, k.cy, k.distortion, c.rms_px, c.coverage
    );
    assert!((k.fx / truth.fx - 1.0).abs() < 0.005, "fx {} vs {}", k.fx, truth.fx);
    assert!((k.fy / truth.fy - 1.0).abs() < 0.005, "fy {} vs {}", k.fy, truth.fy);
    assert!((k.cx - truth.cx).abs() < 2.0 && (k.cy - truth.cy).abs() < 2.0, "cx {} cy {}", k.cx, k.cy);
    assert!(c.rms_px < 0.5, "RMS {}", c.rms_px);

    // The same through the command line, whose YAML air and OpenCV both read back.
    let out = dir.join("out").join("camera.yaml");
    std::fs::create_dir_all(out.parent().expect("parent")).expect("dir");
    let board_file = dir.join("out").join("board.yaml");
    std::fs::write(&board_file, boardfile::to_yaml(&b)).expect("board file");
    let run = Command::new(env!("CARGO_BIN_EXE_calib"))
        .args([
            "intrinsics",
            "--board",
            board_file.to_str().expect("utf8"),
            dir.to_str().expect("utf8"),
            "--out",
            out.to_str().expect("utf8"),
        ])
        .output()
        .expect("calib intrinsics");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let text = String::from_utf8_lossy(&run.stdout);
    assert!(text.contains("RMS reprojection error") && text.contains("coverage"), "{text}");
    let yaml = std::fs::read_to_string(&out).expect("yaml");
    let back = CameraIntrinsics::from_yaml_str(&yaml).expect("air reads the OpenCV YAML");
    assert!((back.fx / truth.fx - 1.0).abs() < 0.005);
    let ros = std::fs::read_to_string(out.with_file_name("camera_ros.yaml")).expect("ros yaml");
    assert!((CameraIntrinsics::from_yaml_str(&ros).expect("air reads the ROS YAML").fy / truth.fy - 1.0).abs() < 0.005);
    use opencv::core::{FileNodeTraitConst, FileStorage, FileStorageTraitConst, MatTraitConst};
    let fs = FileStorage::new_def(out.to_str().expect("utf8"), opencv::core::FileStorage_Mode::READ as i32)
        .expect("OpenCV opens it");
    let m = fs.get("camera_matrix").expect("node").mat().expect("a matrix");
    assert_eq!((m.rows(), m.cols()), (3, 3));
    assert!((*m.at_2d::<f64>(0, 0).expect("fx") - back.fx).abs() < 1e-9, "OpenCV reads the same fx");
    let d = fs.get("distortion_coefficients").expect("node").mat().expect("a matrix");
    assert_eq!(d.total(), 5);
    assert!(out.with_file_name("camera_report.png").exists());

    // The fisheye option runs on the same views; air refuses its YAML with a clear line.
    let f = intrinsics::calibrate_fisheye(&views, size, 6).expect("fisheye calibrates");
    eprintln!("fisheye: {f:?}");
    assert!((f.fx / truth.fx - 1.0).abs() < 0.05 && f.rms_px < 1.0, "{f:?}");
    let e = CameraIntrinsics::from_yaml_str(&f.to_opencv_yaml()).expect_err("air reads pinhole only").to_string();
    assert!(e.contains("distortion_model") && e.contains("plumb_bob"), "{e}");
}

#[test]
fn a_board_file_that_does_not_match_is_refused() {
    let truth = CameraIntrinsics::d435i_640x480();
    let dir = tmp("wrong");
    render_captures(&dir, &board(), &truth, 10);
    for wrong in [Board { cols: 5, rows: 5, ..board() }, Board { spacing: 0.5, ..board() }] {
        let mut warnings = vec![];
        let result = intrinsics::collect_views(&dir, &wrong, None, &mut |_, _| {}, &mut warnings)
            .and_then(|c| intrinsics::calibrate(&c.views, c.size, 6));
        let e = match result {
            Ok(c) => panic!("a wrong board must be refused; got RMS {}", c.rms_px),
            Err(e) => format!("{e:#}"),
        };
        assert!(e.contains("does not match"), "{e}");
    }
    let e = format!(
        "{:#}",
        intrinsics::collect_views(&tmp("empty"), &board(), None, &mut |_, _| {}, &mut vec![]).expect_err("empty")
    );
    assert!(e.contains("no images"), "{e}");
    let e =
        boardfile::parse("rows: 6\ncols: 6\ntag_size_m: 0.04\n", "b.yaml").expect_err("spacing missing").to_string();
    assert!(e.contains("b.yaml") && e.contains("spacing"), "{e}");
    let kalibr = boardfile::parse(
        "target_type: 'aprilgrid'\ntagCols: 6\ntagRows: 6\ntagSize: 0.088\ntagSpacing: 0.3\n",
        "april.yaml",
    )
    .expect("Kalibr keys")
    .board;
    assert_eq!((kalibr.rows, kalibr.cols, kalibr.tag_size_m), (6, 6, 0.088));
}

#[test]
fn desired_features_at_a_known_distance() {
    // Tag 0 (0.16 m) seen square-on from 1.5 m, its centre on the optical axis.
    let cam = CameraIntrinsics::d435i_640x480();
    let size = 0.16;
    let tag = Board { rows: 1, cols: 1, tag_size_m: size, spacing: 0.3, first_id: 0 };
    let distance = 1.5;
    let t_cam_board = Vector3::new(-size / 2.0, -size / 2.0, distance);
    let patterns = tag.patterns().expect("pattern");
    let rgb = render_view(&tag, &patterns, &cam, &Matrix3::identity(), &t_cam_board, 2.0, 3);
    let dir = tmp("desired");
    let img = dir.join("goal.png");
    rgb.write_png(&img).expect("png");
    let d = desired::measure(&img, &cam, size, Some(0)).expect("measured");
    let a_true = (size / distance).powi(2);
    eprintln!("z* {:.4} a* {:.6} (true {a_true:.6})", d.z_star_m, d.a_star);
    assert!((d.z_star_m / distance - 1.0).abs() < 0.01, "z* {}", d.z_star_m);
    assert!((d.a_star / a_true - 1.0).abs() < 0.01, "a* {} vs {a_true}", d.a_star);
    assert!(d.xg_star.abs() < 0.01 && d.yg_star.abs() < 0.01, "{d:?}");
    // The vanishing-point yaw of a tag seen square-on is noise-limited (two nearly parallel
    // edges): a few hundredths of a radian here.
    assert!(d.q_star[3].abs() < 0.08, "{d:?}");
    let snippet = d.toml(size);
    let z_line = snippet.lines().find_map(|l| l.trim().strip_prefix("z_star_m = ")).expect("a z_star_m line");
    let z: f64 = z_line.split_whitespace().next().and_then(|v| v.parse().ok()).expect("a number");
    assert!((z - distance).abs() < 0.02, "{snippet}");
}

#[test]
fn capture_saves_frames_that_add_coverage() {
    let truth = CameraIntrinsics::d435i_640x480();
    let b = board();
    let src = tmp("capture-src");
    render_captures(&src, &b, &truth, 8);
    let board_file = src.join("board.yaml");
    std::fs::write(&board_file, boardfile::to_yaml(&b)).expect("board file");
    let out = tmp("capture-out");
    let run = Command::new(env!("CARGO_BIN_EXE_calib"))
        .args([
            "capture",
            "--device",
            src.to_str().expect("utf8"),
            "--board",
            board_file.to_str().expect("utf8"),
            "--out",
            out.to_str().expect("utf8"),
        ])
        .output()
        .expect("calib capture");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let text = String::from_utf8_lossy(&run.stdout);
    let saved = std::fs::read_dir(&out).expect("out").count();
    assert!(saved >= 3, "saved {saved}: {text}");
    assert!(text.contains(&format!("saved {saved} frames")), "{text}");
    assert!(text.contains("board tags in view"), "the live view is drawn: {text}");
}

#[test]
fn a_single_tag_also_calibrates_roughly() {
    let truth = CameraIntrinsics::d435i_640x480();
    let b = Board { rows: 1, cols: 1, tag_size_m: 0.12, spacing: 0.3, first_id: 0 };
    let dir = tmp("single");
    render_captures(&dir, &b, &truth, 20);
    let c = intrinsics::collect_views(&dir, &b, None, &mut |_, _| {}, &mut vec![]).expect("views");
    let (views, size) = (c.views, c.size);
    assert!(views.len() >= 15, "{} views", views.len());
    let c = intrinsics::calibrate(&views, size, 6).expect("calibrates");
    eprintln!(
        "single tag: fx {:.1} fy {:.1} cx {:.1} cy {:.1} rms {:.3}",
        c.camera.fx, c.camera.fy, c.camera.cx, c.camera.cy, c.rms_px
    );
    assert!((c.camera.fx / truth.fx - 1.0).abs() < 0.05, "fx {}", c.camera.fx);
}
