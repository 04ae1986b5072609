//! Depth through ONNX Runtime with models this project generates (tests/py/make_models.py
//! writes them with the `onnx` package): shapes, normalization and alignment against a
//! hand computation, and refusal of models with the wrong signature.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use vision::depth::{DepthConfig, MEAN, STD};
use vision::onnx::DepthNet;

fn models() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let root = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
        let python =
            std::env::var_os("IBVS_PYTHON").map(PathBuf::from).unwrap_or_else(|| root.join(".local/venv/bin/python"));
        assert!(python.exists(), "no Python at {}: run scripts/setup.sh", python.display());
        let dir = std::env::temp_dir().join(format!("ibvs-models-{}", std::process::id()));
        let status = std::process::Command::new(python)
            .arg(root.join("tests/py/make_models.py"))
            .arg(&dir)
            .status()
            .expect("run make_models.py");
        assert!(status.success(), "make_models.py failed");
        dir
    })
}

fn load(name: &str) -> vision::Result<DepthNet> {
    DepthNet::load(&DepthConfig { model: models().join(name), threads: 1, ..DepthConfig::default() })
}

/// OpenCV-style bilinear sample of channel `c` of an RGB8 image at destination pixel
/// (x, y) of a `dw` x `dh` resize — written out again here, independently of the crate.
#[allow(clippy::too_many_arguments)]
fn sample(rgb: &[u8], w: usize, h: usize, dw: usize, dh: usize, x: usize, y: usize, c: usize) -> f64 {
    let fx = ((x as f64 + 0.5) * w as f64 / dw as f64 - 0.5).clamp(0.0, (w - 1) as f64);
    let fy = ((y as f64 + 0.5) * h as f64 / dh as f64 - 0.5).clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (fx.floor() as usize, fy.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (ax, ay) = (fx - x0 as f64, fy - y0 as f64);
    let p = |xx: usize, yy: usize| f64::from(rgb[(yy * w + xx) * 3 + c]) / 255.0;
    (p(x0, y0) * (1.0 - ax) + p(x1, y0) * ax) * (1.0 - ay) + (p(x0, y1) * (1.0 - ax) + p(x1, y1) * ax) * ay
}

#[test]
fn tiny_model_output_matches_a_hand_computation() {
    let mut net = load("tiny_depth.onnx").expect("tiny model loads");
    assert_eq!((net.signature.input_width, net.signature.input_height), (32, 24), "size read from the model");
    assert_eq!((net.signature.input_name.as_str(), net.signature.output_name.as_str()), ("image", "depth"));
    // A 64x48 frame with a different gradient in each channel.
    let (w, h) = (64usize, 48usize);
    let rgb: Vec<u8> =
        (0..w * h).flat_map(|i| [((i % w) * 4) as u8, ((i / w) * 5) as u8, (((i % w) + (i / w)) * 2) as u8]).collect();
    let map = net.infer(&rgb, w, h).expect("inference");
    assert_eq!((map.width, map.height), (32, 24));
    for y in 0..24 {
        for x in 0..32 {
            let want: f64 = 0.5
                + (0..3)
                    .map(|c| {
                        (c + 1) as f64 * (sample(&rgb, w, h, 32, 24, x, y, c) - f64::from(MEAN[c])) / f64::from(STD[c])
                    })
                    .sum::<f64>();
            let got = f64::from(map.data[y * 32 + x]);
            assert!((got - want).abs() < 1e-3, "({x}, {y}): {got} vs {want}");
        }
    }
    // Aligned with the frame: the map resized back to 64x48 keeps left-right and top-bottom.
    let aligned = map.resized(w, h);
    assert_eq!((aligned.width, aligned.height), (w, h));
    let at = |x: usize, y: usize| aligned.data[y * w + x];
    assert!(at(60, 24) > at(4, 24), "red grows to the right, so does the output");
    assert!(at(32, 44) > at(32, 4), "green grows downward, so does the output");
}

#[test]
fn wrong_models_are_refused_with_one_clear_line() {
    for (name, want) in [
        ("two_inputs.onnx", "has 2 inputs, a MiDaS model has one image input"),
        ("rgb_output.onnx", "expected one channel"),
        ("int_input.onnx", "expected float32"),
        ("missing.onnx", "not found: download midas_v21_small_256.onnx"),
    ] {
        let e = format!("{:#}", load(name).expect_err(name));
        assert!(e.contains(name) && e.contains(want), "{name}: {e}");
        assert!(!e.contains('\n'), "one line: {e}");
    }
    let garbage = models().join("garbage.onnx");
    std::fs::write(&garbage, b"not a model").expect("write");
    let e = format!("{:#}", load("garbage.onnx").expect_err("garbage"));
    assert!(e.contains("garbage.onnx: not a valid ONNX model"), "{e}");
}
