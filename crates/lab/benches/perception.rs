//! Perception benchmarks, run with `cargo bench -p air --bench perception`:
//! - AprilTag detection per 640x480 frame: this crate's wrapper against a bare call of the
//!   C detector on the same frame (same settings), to show what the wrapper costs; and the
//!   wrapper at `air sim`'s decimation 2 on one and two threads;
//! - depth pre-processing (640x480 RGB → 256x256 normalized NCHW) and post-processing
//!   (256x256 map → mask analysis → report, plus the resize aligned with the frame);
//! - depth inference on 2 threads with MiDaS v2.1 small's published layers (random
//!   weights, built by tests/py/make_models.py --midas-small: 16.6 M parameters in the
//!   graph, 4.6 G multiply-accumulates at 256x256): bare ONNX Runtime beside `air`'s
//!   depth path, in one run;
//! - the project's own depth network (models/depth/tiny-depth.onnx) and its INT8 copy, on
//!   one and two threads, bare ONNX Runtime beside `air`'s depth path, in one run
//!   (`cargo bench -p lab --features opencv,onnx --bench perception -- tiny_depth`).

#![allow(unsafe_code)] // the bare C detector is called through apriltag-sys

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;

use common::avoidance::{DecisionParams, MaskParams};
use common::camera::CameraIntrinsics;
use common::frames::CameraMount;
use sim::arena::Arena;
use sim::render::{CameraPose, Effects, Renderer};
use vision::depth::{DepthConfig, DepthMap, preprocess};
use vision::detect::{DetectorConfig, TagDetector};
use vision::obstacles::ObstacleDetector;
use vision::onnx::DepthNet;

fn frame() -> vision::image::RgbImage {
    let arena = Arena::paper_default();
    let r = Renderer::new(CameraIntrinsics::d435i_640x480(), &arena);
    let pose = CameraPose::from_body(Vector3::new(0.97, 0.0, -1.0), 0.0, 0.0, 0.0, &CameraMount::default());
    r.render(&pose, &Effects { noise_sigma: 2.0, seed: 1, ..Effects::default() }).0
}

/// The C detector with the wrapper's settings, called directly.
struct BareDetector {
    td: *mut apriltag_sys::apriltag_detector_t,
    fam: *mut apriltag_sys::apriltag_family_t,
    im: *mut apriltag_sys::image_u8_t,
}

impl BareDetector {
    fn new(gray: &[u8], w: usize, h: usize) -> BareDetector {
        // SAFETY: plain use of the C API: create, configure, fill an image of the right
        // size row by row within its stride; everything is destroyed in Drop.
        unsafe {
            let td = apriltag_sys::apriltag_detector_create();
            let fam = apriltag_sys::tag36h11_create();
            apriltag_sys::apriltag_detector_add_family_bits(td, fam, 1);
            (*td).quad_decimate = 1.0;
            (*td).quad_sigma = 0.0;
            (*td).nthreads = 1;
            (*td).refine_edges = 1;
            (*td).qtp.min_white_black_diff = i32::from(DetectorConfig::default().min_white_black_diff);
            let im = apriltag_sys::image_u8_create_alignment(w as u32, h as u32, 96);
            let stride = (*im).stride as usize;
            for y in 0..h {
                std::ptr::copy_nonoverlapping(gray.as_ptr().add(y * w), (*im).buf.add(y * stride), w);
            }
            BareDetector { td, fam, im }
        }
    }

    fn detect(&self) -> usize {
        // SAFETY: td and im are valid (see new); the detections are freed here.
        unsafe {
            let dets = apriltag_sys::apriltag_detector_detect(self.td, self.im);
            let n = (*dets).size as usize;
            apriltag_sys::apriltag_detections_destroy(dets);
            n
        }
    }
}

impl Drop for BareDetector {
    fn drop(&mut self) {
        // SAFETY: each pointer was created in new and is destroyed once.
        unsafe {
            apriltag_sys::image_u8_destroy(self.im);
            apriltag_sys::apriltag_detector_destroy(self.td);
            apriltag_sys::tag36h11_destroy(self.fam);
        }
    }
}

fn detection(c: &mut Criterion) {
    let f = frame();
    let gray = f.to_gray();
    let mut wrapper =
        TagDetector::new(DetectorConfig { min_decision_margin: 0.0, ..DetectorConfig::full_resolution() })
            .expect("detector");
    assert_eq!(wrapper.detect(&gray, f.width, f.height, &[]).len(), 1, "the frame shows one tag");
    let bare = BareDetector::new(&gray, f.width, f.height);
    assert_eq!(bare.detect(), 1);
    let mut g = c.benchmark_group("detect_640x480");
    g.bench_function("bare_c", |b| b.iter(|| black_box(bare.detect())));
    g.bench_function("wrapper", |b| b.iter(|| black_box(wrapper.detect(black_box(&gray), f.width, f.height, &[]))));
    // The settings `air sim` flies with (decimation 2), on one and on two threads.
    for threads in [1, 2] {
        let cfg = DetectorConfig { decimation: 2.0, threads, min_decision_margin: 0.0, ..DetectorConfig::default() };
        let mut d = TagDetector::new(cfg).expect("detector");
        assert_eq!(d.detect(&gray, f.width, f.height, &[]).len(), 1);
        g.bench_function(format!("wrapper_decimate2_threads{threads}"), |b| {
            b.iter(|| black_box(d.detect(black_box(&gray), f.width, f.height, &[])))
        });
    }
    g.finish();
}

fn depth_processing(c: &mut Criterion) {
    let f = frame();
    let mut g = c.benchmark_group("depth_processing");
    g.bench_function("preprocess_640x480_to_256", |b| {
        b.iter(|| preprocess(black_box(&f.data), f.width, f.height, 256, 256))
    });
    let map = DepthMap { width: 256, height: 256, data: (0..256 * 256).map(|i| ((i % 256) as f32) * 4.0).collect() };
    let det = ObstacleDetector::new(MaskParams::default(), DecisionParams::default());
    g.bench_function("postprocess_report_256", |b| b.iter(|| det.report(black_box(&map), 0.0)));
    g.bench_function("postprocess_align_to_640x480", |b| b.iter(|| black_box(&map).resized(640, 480)));
    g.finish();
}

/// MiDaS v2.1 small's architecture with random weights (tests/py/make_models.py
/// --midas-small), built once into target/bench-models/.
fn midas_small_model() -> PathBuf {
    let root = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    let dir = root.join("target/bench-models");
    let model = dir.join("midas_v21_small_arch.onnx");
    if !model.exists() {
        let python =
            std::env::var_os("IBVS_PYTHON").map(PathBuf::from).unwrap_or_else(|| root.join(".local/venv/bin/python"));
        let ok = std::process::Command::new(python)
            .arg(root.join("tests/py/make_models.py"))
            .arg(&dir)
            .arg("--midas-small")
            .status()
            .is_ok_and(|s| s.success());
        assert!(ok, "could not build the benchmark model: run scripts/setup.sh first");
    }
    if let Ok(counts) = std::fs::read_to_string(dir.join("midas_v21_small_arch.json")) {
        eprintln!("benchmark network: {counts}");
    }
    model
}

/// Depth inference, 2 threads, on MiDaS v2.1 small's layers: ONNX Runtime called bare
/// (its own session, a ready input tensor, `Session::run`) beside `air`'s depth path (the
/// depth thread's work per frame: `DepthEngine::infer` on a 640x480 RGB frame, i.e.
/// pre-processing, inference and the map copied out, then the obstacle report).
fn inference(c: &mut Criterion) {
    let model = midas_small_model();
    let config = DepthConfig { model: model.clone(), threads: 2, ..DepthConfig::default() };
    let mut bare = bare_session(&config);
    let mut net = DepthNet::load(&config).expect("model loads");
    let f = frame();
    let input = preprocess(&f.data, f.width, f.height, 256, 256);
    let tensor = ort::value::Tensor::from_array(([1usize, 3, 256, 256], input)).expect("tensor");
    let camera = camera_frame(&f);
    let det = ObstacleDetector::new(MaskParams::default(), DecisionParams::default());
    let mut g = c.benchmark_group("depth_midas_v21_small_256");
    g.sample_size(20);
    g.bench_function("bare_onnxruntime_two_threads", |b| {
        b.iter(|| {
            let out = bare.run(ort::inputs!["image" => tensor.view()]).expect("runs");
            black_box(out.len())
        })
    });
    g.bench_function("air_depth_path_two_threads", |b| {
        b.iter(|| {
            let map = flight::depth::DepthEngine::infer(&mut net, black_box(&camera)).expect("runs").expect("a map");
            black_box(det.report(&map, 0.0).is_ok())
        })
    });
    g.finish();
}

/// A plain ONNX Runtime session on the model, with the config's threads and nothing else.
fn bare_session(config: &DepthConfig) -> ort::session::Session {
    let env = vision::onnx::environment(&config.library).expect("ONNX Runtime: run scripts/setup.sh");
    ort::session::Session::builder(env)
        .expect("session builder")
        .with_intra_threads(config.threads)
        .map_err(|e| e.to_string())
        .expect("threads")
        .commit_from_file(&config.model)
        .expect("bare session")
}

/// The camera frame `air`'s depth path is given.
fn camera_frame(f: &vision::image::RgbImage) -> vision::camera::Frame {
    vision::camera::Frame {
        sequence: 0,
        time_s: 0.0,
        width: f.width,
        height: f.height,
        rgb: f.data.clone(),
        luma: None,
        depth_m: None,
    }
}

/// The committed network (float and INT8) on 1 and 2 threads: bare ONNX Runtime on a
/// pre-processed tensor beside `air`'s path from a 640x480 frame (pre-processing,
/// inference, the map copied out), as [`inference`] measures MiDaS small's layers.
fn tiny_depth(c: &mut Criterion) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let f = frame();
    let camera = camera_frame(&f);
    let input = preprocess(&f.data, f.width, f.height, 256, 256);
    let mut g = c.benchmark_group("tiny_depth");
    g.sample_size(30);
    for (name, file) in [("float", "tiny-depth.onnx"), ("int8", "tiny-depth-int8.onnx")] {
        let model = root.join("models/depth").join(file);
        for threads in [1, 2] {
            let config = DepthConfig { model: model.clone(), threads, ..DepthConfig::default() };
            let mut bare = bare_session(&config);
            let tensor = ort::value::Tensor::from_array(([1usize, 3, 256, 256], input.clone())).expect("tensor");
            g.bench_function(format!("{name}_bare_onnxruntime_{threads}_threads"), |b| {
                b.iter(|| {
                    let out = bare.run(ort::inputs!["image" => tensor.view()]).expect("runs");
                    black_box(out.len())
                })
            });
            let mut net = DepthNet::load(&config).expect("model loads");
            g.bench_function(format!("{name}_air_depth_path_{threads}_threads"), |b| {
                b.iter(|| flight::depth::DepthEngine::infer(&mut net, black_box(&camera)).expect("runs"))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, detection, depth_processing, inference, tiny_depth);
criterion_main!(benches);
