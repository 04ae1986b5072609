//! Boards the project did not print: a 6x6 tag36h11 grid drawn by OpenCV's aruco module
//! (the `opencv-python-headless` wheel, `tests/py/opencv_aprilgrid.py`), numbered as
//! Kalibr's aprilgrid and described by a Kalibr `aprilgrid.yaml`, seen in 24 rendered
//! views through a known camera. `calib intrinsics` must find how it was printed and
//! recover the camera; a board file that names a wrong layout is used as told and
//! warned about.

use std::path::Path;
use std::process::Command;

use common::camera::CameraIntrinsics;
use vision::board::{Print, render_plane};

mod support;
use support::{board, capture_poses, tmp};

const PX_PER_M: f64 = 2000.0; // 10 px a tag cell
const MARGIN_PX: u32 = 20;

/// Draws the grid with OpenCV and renders `n` views of it into `dir`.
fn opencv_board_views(dir: &Path, kalibr_numbering: bool, cam: &CameraIntrinsics, n: usize) {
    let b = board();
    let png = dir.join("opencv_board.png");
    let mut args = vec![
        concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/py/opencv_aprilgrid.py").to_string(),
        png.display().to_string(),
        b.rows.to_string(),
        b.cols.to_string(),
        b.tag_size_m.to_string(),
        b.spacing.to_string(),
        PX_PER_M.to_string(),
        MARGIN_PX.to_string(),
    ];
    if kalibr_numbering {
        args.push("--kalibr".into());
    }
    let out = Command::new(tests::python()).args(&args).output().expect("run OpenCV");
    assert!(out.status.success(), "opencv_aprilgrid.py: {}", String::from_utf8_lossy(&out.stderr));
    eprintln!("{}", String::from_utf8_lossy(&out.stdout).trim());
    let img = vision::capture::read_image(&png).expect("OpenCV's board image");
    let gray = common::camera::rgb_to_luma(&img.rgb);
    std::fs::remove_file(&png).expect("not a view");
    let print = Print {
        gray: &gray,
        width: img.width,
        height: img.height,
        pixels_per_m: PX_PER_M,
        origin_px: (f64::from(MARGIN_PX), f64::from(MARGIN_PX)),
    };
    for (k, (r, t)) in capture_poses(&b, n).iter().enumerate() {
        let view = render_plane(cam, r, t, 2.0, k as u64, &|x, y| print.shade(x, y));
        view.write_png(&dir.join(format!("view_{k:02}.png"))).expect("write");
    }
}

/// Where `calib` writes the camera of the views in `views`.
fn camera_file(views: &Path) -> std::path::PathBuf {
    views.with_file_name(format!("{}-camera.yaml", views.file_name().and_then(|n| n.to_str()).unwrap_or("c")))
}

/// Runs `calib intrinsics` on `views` with `board_yaml`: (success, stdout, stderr).
fn calib(board_yaml: &str, views: &Path) -> (bool, String, String) {
    let board_file = views.with_extension("yaml");
    std::fs::write(&board_file, board_yaml).expect("board file");
    let run = Command::new(env!("CARGO_BIN_EXE_calib"))
        .args(["intrinsics", "--board"])
        .arg(&board_file)
        .arg(views)
        .arg("--out")
        .arg(camera_file(views))
        .output()
        .expect("calib intrinsics");
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    (run.status.success(), text(&run.stdout), text(&run.stderr))
}

/// The camera `calib` wrote, as `air` reads it.
fn read_back(views: &Path) -> CameraIntrinsics {
    let yaml = std::fs::read_to_string(camera_file(views)).expect("camera.yaml");
    CameraIntrinsics::from_yaml_str(&yaml).expect("air reads it")
}

const KALIBR_APRILGRID: &str =
    "target_type: 'aprilgrid' #gridtype\ntagCols: 6\ntagRows: 6\ntagSize: 0.04\ntagSpacing: 0.3\n";

#[test]
fn a_kalibr_aprilgrid_drawn_by_opencv_calibrates_to_the_true_camera() {
    let truth = CameraIntrinsics::d435i_640x480();
    let dir = tmp("opencv-kalibr").join("views");
    std::fs::create_dir_all(&dir).expect("dir");
    opencv_board_views(&dir, true, &truth, 24);
    let (ok, out, err) = calib(KALIBR_APRILGRID, &dir);
    assert!(ok, "calib intrinsics refused OpenCV's board: {out}\n{err}");
    eprintln!("{out}");
    assert!(
        out.contains("board layout: numbering from the bottom-left, tags turned 180° (found from the views"),
        "the layout it found, in its output: {out}"
    );
    let k = read_back(&dir);
    assert!((k.fx / truth.fx - 1.0).abs() < 0.002, "fx {} vs {}", k.fx, truth.fx);
    assert!((k.fy / truth.fy - 1.0).abs() < 0.002, "fy {} vs {}", k.fy, truth.fy);
    assert!((k.cx - truth.cx).abs() < 0.3, "cx {} vs {}", k.cx, truth.cx);
    assert!((k.cy - truth.cy).abs() < 0.3, "cy {} vs {}", k.cy, truth.cy);
    let rms: f64 = out
        .lines()
        .find_map(|l| l.strip_prefix("RMS reprojection error "))
        .and_then(|l| l.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .expect("an RMS line");
    assert!(rms < 0.2, "RMS {rms} px");

    // Named in the board file, the wrong way: used as told, and the better fit pointed out
    // (the calibration then fails on its residuals, as any wrong board does).
    let (ok, out, err) = calib(&format!("{KALIBR_APRILGRID}numbering: top-left\ntag_turn_deg: 0\n"), &dir);
    assert!(err.contains("fits the views far better"), "{err}");
    assert!(!ok, "a wrong layout calibrates: {out}");
    assert!(err.contains("does not match"), "{err}");
}

#[test]
fn opencv_s_own_numbering_is_found_too() {
    let truth = CameraIntrinsics::d435i_640x480();
    let dir = tmp("opencv-own").join("views");
    std::fs::create_dir_all(&dir).expect("dir");
    opencv_board_views(&dir, false, &truth, 12);
    let (ok, out, err) = calib(KALIBR_APRILGRID, &dir);
    assert!(ok, "{out}\n{err}");
    assert!(out.contains("board layout: numbering from the top-left, tags turned 180°"), "{out}");
    assert!((read_back(&dir).fx / truth.fx - 1.0).abs() < 0.005, "{out}");
}

#[test]
fn calib_desired_reads_a_tag_printed_by_opencv_as_one_printed_the_apriltag_way() {
    use nalgebra::{Rotation3, Vector3};
    let cam = CameraIntrinsics::d435i_640x480();
    let size = 0.16;
    let tag = vision::board::Board { rows: 1, cols: 1, tag_size_m: size, spacing: 0.3, first_id: 0 };
    let dir = tmp("desired-opencv");
    // OpenCV's tag 0 at 1000 px a metre: a 160 px black square, 20 px of white round it.
    let png = dir.join("opencv_tag.png");
    let out = Command::new(tests::python())
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/py/opencv_aprilgrid.py"))
        .arg(&png)
        .args(["1", "1", &size.to_string(), "0.3", "1000", "20"])
        .output()
        .expect("run OpenCV");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let img = vision::capture::read_image(&png).expect("OpenCV's tag");
    let gray = common::camera::rgb_to_luma(&img.rgb);
    let print =
        Print { gray: &gray, width: img.width, height: img.height, pixels_per_m: 1000.0, origin_px: (20.0, 20.0) };
    let patterns = tag.patterns().expect("pattern");
    // Seen from 1.5 m, turned 0.3 rad about the vertical: a clear yaw feature.
    let r = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.3).into_inner();
    let t = Vector3::new(-size / 2.0, -size / 2.0, 1.5);
    let t = r * t;
    let ours = vision::board::render_view(&tag, &patterns, &cam, &r, &t, 2.0, 3);
    let theirs = render_plane(&cam, &r, &t, 2.0, 3, &|x, y| print.shade(x, y));
    let (a, b) = (dir.join("ours.png"), dir.join("opencv.png"));
    ours.write_png(&a).expect("png");
    theirs.write_png(&b).expect("png");
    let ours = calib::desired::measure(&a, &cam, size, Some(0)).expect("our print");
    let theirs = calib::desired::measure(&b, &cam, size, Some(0)).expect("OpenCV's print");
    eprintln!("ours {ours:?}\nOpenCV's {theirs:?}");
    assert_eq!(ours.turned_quarters, 0);
    assert_eq!(theirs.turned_quarters, 2, "OpenCV draws tag36h11 turned 180°");
    assert!(theirs.toml(size).contains("turned 180°"), "{}", theirs.toml(size));
    assert!((ours.z_star_m - theirs.z_star_m).abs() < 0.01, "z* {} vs {}", ours.z_star_m, theirs.z_star_m);
    assert!((ours.a_star / theirs.a_star - 1.0).abs() < 0.01);
    assert!(ours.q_star[3].abs() > 0.05, "a yaw to compare: {}", ours.q_star[3]);
    assert!((ours.q_star[3] - theirs.q_star[3]).abs() < 0.02, "yaw {} vs {}", ours.q_star[3], theirs.q_star[3]);
}
