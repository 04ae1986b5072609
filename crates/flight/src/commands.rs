//! `air detect` and `air depth`: what a user runs to check a camera, a printed tag and a
//! depth model.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Result, bail};
use serde::Serialize;

use common::avoidance::{DecisionParams, MaskParams, Threshold, obstacle_mask};
use vision::camera::{CameraSource, RawImage, list_images};
use vision::capture::{VideoCaptureSource, read_image};
use vision::depth::DepthConfig;
use vision::detect::{Detection, DetectorConfig, TagDetector};
use vision::intrinsics::load_intrinsics;
use vision::obstacles::ObstacleDetector;
use vision::onnx::DepthNet;
use vision::pose::{TagPose, tag_pose};

/// What `air detect` reads and how (the command line's flags).
#[derive(Debug, Clone)]
pub struct DetectOptions {
    /// Image files, folders of images, or cameras (0, /dev/video0, a GStreamer pipeline).
    pub inputs: Vec<String>,
    /// One JSON object per image (JSON Lines) instead of a table.
    pub json: bool,
    /// Camera intrinsics (OpenCV or ROS YAML); with `tag_size_m`, the tag pose too.
    pub intrinsics: Option<PathBuf>,
    /// Edge of the tag's black square, m.
    pub tag_size_m: Option<f64>,
    /// Keep only these ids (empty: all).
    pub ids: Vec<u32>,
    /// Quad decimation (1 = full resolution).
    pub decimation: f32,
    /// Drop detections with a lower decision margin.
    pub min_margin: f32,
    /// Frames to grab from a camera, or at most from a video file.
    pub frames: usize,
}

/// What `air depth` runs and where it writes (the command line's flags).
#[derive(Debug, Clone)]
pub struct DepthOptions {
    /// Input image.
    pub image: PathBuf,
    /// The ONNX depth model.
    pub model: PathBuf,
    /// Output PNG of the coloured depth map.
    pub out: PathBuf,
    /// Output PNG of the obstacle mask (`None`: `<out>_mask.png` beside it).
    pub mask_out: Option<PathBuf>,
    /// Raw threshold on the network's output (the paper's tau).
    pub threshold_raw: Option<f32>,
    /// Threshold on the min-max normalized map instead, in [0, 1].
    pub threshold_normalized: Option<f32>,
    /// libonnxruntime.so (`None`: ORT_DYLIB_PATH, then the copy from scripts/setup.sh).
    pub library: Option<PathBuf>,
    /// ONNX Runtime threads.
    pub threads: usize,
}

#[derive(Debug, Serialize)]
struct DetectionOut {
    #[serde(flatten)]
    detection: Detection,
    #[serde(skip_serializing_if = "Option::is_none")]
    pose: Option<TagPose>,
}

#[derive(Debug, Serialize)]
struct ImageOut {
    image: String,
    width: usize,
    height: usize,
    detections: Vec<DetectionOut>,
}

fn is_device(input: &str) -> bool {
    input.parse::<i32>().is_ok() || input.starts_with("/dev/video") || input.contains('!')
}

/// The images of `air detect`'s inputs (files, folders, cameras), by name; inputs that
/// are none of these go to `errors`.
fn gather_inputs(a: &DetectOptions, errors: &mut Vec<String>) -> Vec<(String, vision::Result<RawImage>)> {
    let mut images: Vec<(String, vision::Result<RawImage>)> = Vec::new();
    for input in &a.inputs {
        let p = PathBuf::from(input);
        if p.is_dir() {
            match list_images(&p) {
                Ok(files) if files.is_empty() => errors.push(format!("{input}: no images in this folder")),
                Ok(files) => images.extend(files.into_iter().map(|f| (f.display().to_string(), read_image(&f)))),
                Err(e) => errors.push(e.report()),
            }
        } else if p.is_file() && !is_video_file(&p) {
            images.push((input.clone(), read_image(&p)));
        } else if p.is_file() || is_device(input) {
            // A camera, or a recorded clip: up to --frames frames, fewer if the clip ends.
            let mut src = VideoCaptureSource::new(input);
            match src.open() {
                Ok(()) => {
                    for k in 0..a.frames {
                        let frame = src.grab().and_then(|f| {
                            f.ok_or_else(|| vision::Error::Camera { camera: input.clone(), reason: "stopped".into() })
                        });
                        match frame {
                            Ok(f) => images.push((format!("{input}#{k}"), Ok(f))),
                            // The clip ended before --frames: not an error.
                            Err(_) if p.is_file() && k > 0 => break,
                            Err(e) => {
                                images.push((format!("{input}#{k}"), Err(e)));
                                break;
                            }
                        }
                    }
                }
                Err(e) => errors.push(e.report()),
            }
        } else {
            errors.push(format!("{input}: no such file, folder or camera"));
        }
    }
    images
}

/// A file OpenCV reads as video rather than as one image, by its extension.
fn is_video_file(p: &std::path::Path) -> bool {
    const VIDEO: [&str; 12] = ["mp4", "avi", "mkv", "mov", "webm", "m4v", "mpg", "mpeg", "mjpeg", "h264", "ogv", "wmv"];
    p.extension().and_then(|e| e.to_str()).is_some_and(|e| VIDEO.iter().any(|v| e.eq_ignore_ascii_case(v)))
}

/// `air detect`. Returns the text for stdout; failures per input go to `errors`.
pub fn detect(a: &DetectOptions, errors: &mut Vec<String>) -> Result<String> {
    let cam = a.intrinsics.as_deref().map(load_intrinsics).transpose()?;
    if a.tag_size_m.is_some() != cam.is_some() {
        bail!("pose needs both --intrinsics FILE and --tag-size-m METRES");
    }
    if let Some(s) = a.tag_size_m
        && !(s > 0.0 && s < 10.0)
    {
        bail!("--tag-size-m = {s} must be a positive edge length in metres (the black square)");
    }
    let config = DetectorConfig {
        decimation: a.decimation,
        min_decision_margin: a.min_margin,
        ..DetectorConfig::full_resolution()
    };
    let mut det = TagDetector::new(config)?;
    let mut out = String::new();
    for (name, img) in gather_inputs(a, errors) {
        let img = match img {
            Ok(i) => i,
            Err(e) => {
                errors.push(e.report());
                continue;
            }
        };
        if let Some(c) = &cam
            && (c.width as usize != img.width || c.height as usize != img.height)
        {
            errors.push(format!(
                "{name}: image is {}x{} but the intrinsics are for {}x{}; recalibrate or resize",
                img.width, img.height, c.width, c.height
            ));
            continue;
        }
        let gray: Vec<u8> = common::camera::rgb_to_luma(&img.rgb);
        let dets = det.detect(&gray, img.width, img.height, &a.ids);
        let mut rows = Vec::new();
        for d in dets {
            let pose = match (&cam, a.tag_size_m) {
                (Some(c), Some(s)) => tag_pose(&d, c, s).ok(),
                _ => None,
            };
            rows.push(DetectionOut { detection: d, pose });
        }
        if a.json {
            let o = ImageOut { image: name, width: img.width, height: img.height, detections: rows };
            let _ = writeln!(out, "{}", serde_json::to_string(&o)?);
        } else {
            let _ = writeln!(out, "{name}: {}x{}, {} tag(s)", img.width, img.height, rows.len());
            for r in &rows {
                let d = &r.detection;
                let c: Vec<String> = d.corners_px.iter().map(|p| format!("({:.2}, {:.2})", p[0], p[1])).collect();
                let _ = write!(
                    out,
                    "  id {:>3}  margin {:>6.1}  hamming {}  centre ({:.2}, {:.2})  corners BL BR TR TL {}",
                    d.id,
                    d.decision_margin,
                    d.hamming,
                    d.centre_px[0],
                    d.centre_px[1],
                    c.join(" ")
                );
                if let Some(p) = &r.pose {
                    let t = p.translation_m;
                    let _ = write!(
                        out,
                        "  pose t = ({:+.3}, {:+.3}, {:+.3}) m, distance {:.3} m",
                        t[0], t[1], t[2], p.distance_m
                    );
                }
                let _ = writeln!(out);
            }
        }
    }
    Ok(out)
}

/// A perceptual colour ramp (dark blue → teal → yellow) for inverse depth in [0, 1].
fn colour(v: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 5] =
        [[0.05, 0.03, 0.25], [0.25, 0.15, 0.55], [0.1, 0.55, 0.6], [0.55, 0.8, 0.3], [0.98, 0.9, 0.15]];
    let x = v.clamp(0.0, 1.0) * 4.0;
    let i = (x.floor() as usize).min(3);
    let t = x - i as f32;
    let c: Vec<u8> = (0..3).map(|k| ((STOPS[i][k] * (1.0 - t) + STOPS[i + 1][k] * t) * 255.0) as u8).collect();
    [c[0], c[1], c[2]]
}

/// `air depth`: runs the model and writes the coloured map and the mask.
pub fn depth(a: &DepthOptions) -> Result<String> {
    let img = read_image(&a.image)?;
    let config = DepthConfig {
        model: a.model.clone(),
        library: a.library.clone().unwrap_or_default(),
        threads: a.threads,
        ..DepthConfig::default()
    };
    let mut net = DepthNet::load(&config)?;
    let map = net.infer(&img.rgb, img.width, img.height)?;
    let aligned = map.resized(img.width, img.height);
    let threshold = match (a.threshold_raw, a.threshold_normalized) {
        (Some(_), Some(_)) => bail!("give --threshold-raw or --threshold-normalized, not both"),
        (Some(t), None) => Threshold::Raw(t),
        (None, Some(t)) if (0.0..=1.0).contains(&t) => Threshold::Normalized(t),
        (None, Some(t)) => bail!("--threshold-normalized = {t} must be in [0, 1]"),
        (None, None) => Threshold::Raw(900.0),
    };
    let mask_params = MaskParams { threshold, ..MaskParams::default() };
    let detector = ObstacleDetector::new(mask_params, DecisionParams::default());
    let report = detector.report(&map, 0.0).map_err(|e| anyhow::anyhow!("{}: {e}", a.image.display()))?;
    let (lo, hi) = aligned.data.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &v| (l.min(v), h.max(v)));
    let span = (hi - lo).max(1e-6);
    let rgb: Vec<u8> = aligned.data.iter().flat_map(|v| colour((v - lo) / span)).collect();
    vision::image::RgbImage { width: img.width, height: img.height, data: rgb }.write_png(&a.out)?;
    let mask = obstacle_mask(&aligned.data, aligned.width, aligned.height, &mask_params);
    let mask_path = a.mask_out.clone().unwrap_or_else(|| {
        let stem = a.out.file_stem().and_then(|s| s.to_str()).unwrap_or("depth");
        a.out.with_file_name(format!("{stem}_mask.png"))
    });
    let bytes: Vec<u8> = mask.iter().map(|m| if *m { 255 } else { 0 }).collect();
    vision::image::write_gray_png(&mask_path, img.width, img.height, &bytes)?;
    let mut out = String::new();
    let s = &net.signature;
    let _ = writeln!(
        out,
        "model {}: input `{}` {}x{}, output `{}`",
        a.model.display(),
        s.input_name,
        s.input_width,
        s.input_height,
        s.output_name
    );
    let _ =
        writeln!(out, "inverse depth range [{lo:.1}, {hi:.1}]; wrote {} and {}", a.out.display(), mask_path.display());
    let an = &report.analysis;
    let centroid = an
        .centroid_px
        .map(|(u, v)| {
            format!(
                "({:.0}, {:.0}) px",
                u * img.width as f64 / an.width as f64,
                v * img.height as f64 / an.height as f64
            )
        })
        .unwrap_or_else(|| "none".into());
    let _ = writeln!(
        out,
        "obstacle decision: {} (white fraction {:.3}, centroid {centroid}, left/centre/right {:.2}/{:.2}/{:.2})",
        report.side, an.white_fraction, an.thirds[0], an.thirds[1], an.thirds[2]
    );
    Ok(out)
}
