//! `air depth-threshold`: the raw threshold for a wanted obstacle distance, fitted to a depth
//! source's output over an obstacle at known distances. On the simulator's own MiDaS-like
//! source, whose scale is known (raw = 1350 / z, jittered a few percent per frame), it must
//! give back about 900 for 1.5 m, the paper's τ; captures and their errors go through the
//! same command.

use tests::{TempDir, run};

const AIR: &str = env!("CARGO_BIN_EXE_air");

#[test]
fn the_simulators_source_gives_back_its_own_tau() {
    let (code, out, err) = run(AIR, &["depth-threshold", "--render", "--sim-depth", "--distance-m", "1.5"]);
    assert_eq!(code, 0, "{err}");
    let raw: f64 = out
        .lines()
        .find_map(|l| l.strip_prefix("raw = "))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("no raw line: {out}"));
    assert!((raw - 900.0).abs() < 60.0, "tau for 1.5 m: {raw}\n{out}");
    assert!(out.contains("[avoidance.mask.threshold]"), "{out}");
    assert_eq!(out.lines().filter(|l| l.starts_with("rendered cylinder")).count(), 6, "{out}");
    // Nearer wanted, higher threshold.
    let (_, out2, _) = run(AIR, &["depth-threshold", "--render", "--sim-depth", "--distance-m", "1.0"]);
    let raw2: f64 = out2.lines().find_map(|l| l.strip_prefix("raw = ")).and_then(|v| v.trim().parse().ok()).unwrap();
    assert!(raw2 > raw * 1.3, "1.0 m: {raw2}, 1.5 m: {raw}");
}

#[test]
fn captures_are_read_as_file_equals_metres_and_bad_ones_say_why() {
    let tmp = TempDir::new("depth-threshold");
    tests::make_models(tmp.path());
    let model = tmp.join("tiny_depth.onnx");
    let img = tmp.join("a.png");
    vision::image::RgbImage::new(64, 48).write_png(&img).expect("png");
    let m = model.to_str().unwrap();
    let i = img.to_str().unwrap();
    for (args, want) in [
        (vec!["depth-threshold", "--model", m, &format!("{i}=soon")], "must be a positive number of metres"),
        (vec!["depth-threshold", "--model", m, i], "expected FILE=METRES"),
        (vec!["depth-threshold", "--model", m, &format!("{i}=1.0"), &format!("{i}=1.0")], "two distances or more"),
        (vec!["depth-threshold", "--model", m, "/nonexistent.png=1.0", &format!("{i}=2.0")], "/nonexistent.png"),
        (vec!["depth-threshold", &format!("{i}=1.0")], "--model FILE is needed"),
        (vec!["depth-threshold", "--model", m], "no images"),
        (vec!["depth-threshold", "--model", m, "--roi", "0.9,0,0.3,1", &format!("{i}=1")], "inside the image"),
    ] {
        let (code, _, err) = run(AIR, &args);
        assert_eq!(code, if want == "inside the image" { 2 } else { 1 }, "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
    }
}

/// Calibrated on the floor first, the simulator's source reads 1350 / z whatever its frame's
/// scale and shift: the threshold for 1.5 m comes out near 900 again (in calibrated units),
/// and the printed lines turn the calibration on. A capture without the camera's height
/// cannot be calibrated, and says so.
#[test]
fn floor_calibrated_thresholds_are_in_calibrated_units() {
    let (code, out, err) = run(AIR, &["depth-threshold", "--render", "--sim-depth", "--floor-calibration"]);
    assert_eq!(code, 0, "{err}");
    let raw: f64 = out.lines().find_map(|l| l.strip_prefix("raw = ")).and_then(|v| v.trim().parse().ok()).unwrap();
    assert!((raw - 900.0).abs() < 150.0, "calibrated tau for 1.5 m: {raw}\n{out}");
    assert!(out.contains("[avoidance.mask]\nfloor_calibration = true\n[avoidance.mask.threshold]"), "{out}");
    let tmp = TempDir::new("depth-threshold-floor");
    tests::make_models(tmp.path());
    let model = tmp.join("tiny_depth.onnx");
    let img = tmp.join("a.png");
    vision::image::RgbImage::new(64, 48).write_png(&img).expect("png");
    let (m, i) = (model.to_str().unwrap(), img.to_str().unwrap());
    let (code, _, err) =
        run(AIR, &["depth-threshold", "--model", m, "--floor-calibration", &format!("{i}=1"), &format!("{i}=2")]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("needs --height-m"), "{err}");
}

/// `--arenas N` views the cylinders of N evaluation arenas as a flight meets them: many
/// views at several distances, and the simulator's exact source still gives a threshold
/// that grows as the wanted distance shrinks. (Calibrated on the floor one frame at a time,
/// the busy scenes scatter it: 763 for 1.5 m with a 55 % residual on 2026-12-24, where
/// the empty room gives 900; in flight the median of recent frames' fits smooths this,
/// `[avoidance.mask] floor_fit_window_s`.) `--arenas 0` says what to do.
#[test]
fn thresholds_from_cylinders_in_busy_arenas() {
    let tau = |wanted: &str| {
        let args = ["depth-threshold", "--render", "--sim-depth", "--arenas", "12", "--distance-m", wanted];
        let (code, out, err) = run(AIR, &args);
        assert_eq!(code, 0, "{err}");
        let views = out.lines().filter(|l| l.starts_with("rendered cylinder")).count();
        assert!(views >= 25, "{views} views:\n{out}");
        out.lines().find_map(|l| l.strip_prefix("raw = ")).and_then(|v| v.trim().parse::<f64>().ok()).unwrap()
    };
    let (near, far) = (tau("1.0"), tau("1.5"));
    assert!((far - 900.0).abs() < 100.0, "uncalibrated exact source, 1.5 m: {far}");
    assert!(near > far * 1.3, "1.0 m: {near}, 1.5 m: {far}");
    let (code, _, err) = run(AIR, &["depth-threshold", "--render", "--sim-depth", "--arenas", "0"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("--arenas 0"), "{err}");
}
