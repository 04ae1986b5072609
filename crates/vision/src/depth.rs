//! Monocular depth with MiDaS small through ONNX Runtime (`ort`, loaded dynamically).
//!
//! - The ONNX Runtime library comes from, in order: the config's `library`, the
//!   `ORT_DYLIB_PATH` environment variable, then the copy `scripts/setup.sh` unpacks from
//!   the `onnxruntime` wheel into `.local/onnxruntime/lib/`. Nothing is downloaded.
//! - The model is the user's file (`midas_v21_small_256.onnx`). On load its signature is
//!   checked: one float NCHW image input with 3 channels, one single-channel output
//!   (`[N, H, W]` or `[N, 1, H, W]`); sizes and tensor names are read from the model.
//! - Pre-processing is MiDaS small's: resize to the model size (bilinear), RGB in [0, 1],
//!   normalize with the ImageNet mean (0.485, 0.456, 0.406) and std (0.229, 0.224, 0.225).
//! - The output is relative inverse depth (larger is nearer), at the model's resolution;
//!   [`DepthMap::resized`] aligns it with the camera frame.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// Where ONNX Runtime should run the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Provider {
    Cpu,
    /// NVIDIA CUDA (needs an ONNX Runtime build with CUDA, as on a Jetson, and `air` built
    /// with `--features cuda`).
    Cuda,
    /// NVIDIA TensorRT (same requirements).
    Tensorrt,
}

impl std::str::FromStr for Provider {
    type Err = String;

    /// `cpu`, `cuda` or `tensorrt` (the command line's `--providers tensorrt,cuda,cpu`).
    fn from_str(s: &str) -> Result<Provider, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "cpu" => Ok(Provider::Cpu),
            "cuda" => Ok(Provider::Cuda),
            "tensorrt" | "trt" => Ok(Provider::Tensorrt),
            other => Err(format!("unknown execution provider `{other}`: use cpu, cuda or tensorrt")),
        }
    }
}

/// Depth settings (the `[depth]` table of the runtime config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthConfig {
    /// The MiDaS ONNX file.
    pub model: PathBuf,
    /// libonnxruntime.so; empty: ORT_DYLIB_PATH, then the copy from scripts/setup.sh.
    pub library: PathBuf,
    /// Intra-op threads of ONNX Runtime.
    pub threads: usize,
    /// Execution providers in order of preference; CPU is always the fallback.
    pub providers: Vec<Provider>,
}

impl Default for DepthConfig {
    fn default() -> Self {
        DepthConfig {
            model: PathBuf::from("midas_v21_small_256.onnx"),
            library: PathBuf::new(),
            threads: 2,
            providers: vec![Provider::Cpu],
        }
    }
}

/// MiDaS small's input normalization (ImageNet statistics).
pub const MEAN: [f32; 3] = [0.485, 0.456, 0.406];
pub const STD: [f32; 3] = [0.229, 0.224, 0.225];

/// A relative inverse-depth map, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthMap {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

impl DepthMap {
    /// Bilinear resize with pixel centres aligned (as OpenCV's INTER_LINEAR does).
    pub fn resized(&self, width: usize, height: usize) -> DepthMap {
        DepthMap { width, height, data: resize_bilinear(&self.data, self.width, self.height, 1, width, height) }
    }
}

/// Bilinear resize of an interleaved image with `channels` channels, OpenCV's geometry:
/// destination pixel centre x maps to source `(x + 0.5) * sw / dw - 0.5`, clamped.
pub fn resize_bilinear(src: &[f32], sw: usize, sh: usize, channels: usize, dw: usize, dh: usize) -> Vec<f32> {
    resize_bilinear_with(sw, sh, channels, dw, dh, |k| src[k])
}

/// [`resize_bilinear`] of the image whose value at flat index k is `at(k)`, computed only
/// where a sample needs it (a transform of a large source costs what the output costs).
pub fn resize_bilinear_with(
    sw: usize,
    sh: usize,
    channels: usize,
    dw: usize,
    dh: usize,
    at: impl Fn(usize) -> f32,
) -> Vec<f32> {
    let mut out = vec![0f32; dw * dh * channels];
    if sw == 0 || sh == 0 {
        return out;
    }
    let (sx, sy) = (sw as f32 / dw as f32, sh as f32 / dh as f32);
    let xs: Vec<(usize, usize, f32)> = (0..dw)
        .map(|x| {
            let fx = ((x as f32 + 0.5) * sx - 0.5).clamp(0.0, (sw - 1) as f32);
            let x0 = fx.floor() as usize;
            (x0, (x0 + 1).min(sw - 1), fx - x0 as f32)
        })
        .collect();
    for y in 0..dh {
        let fy = ((y as f32 + 0.5) * sy - 0.5).clamp(0.0, (sh - 1) as f32);
        let y0 = fy.floor() as usize;
        let y1 = (y0 + 1).min(sh - 1);
        let ay = fy - y0 as f32;
        for (x, &(x0, x1, ax)) in xs.iter().enumerate() {
            for c in 0..channels {
                let p = |xx: usize, yy: usize| at((yy * sw + xx) * channels + c);
                let top = p(x0, y0) * (1.0 - ax) + p(x1, y0) * ax;
                let bottom = p(x0, y1) * (1.0 - ax) + p(x1, y1) * ax;
                out[(y * dw + x) * channels + c] = top * (1.0 - ay) + bottom * ay;
            }
        }
    }
    out
}

/// MiDaS pre-processing: RGB8 frame → NCHW f32 tensor data of `(1, 3, h, w)`.
pub fn preprocess(rgb: &[u8], width: usize, height: usize, w: usize, h: usize) -> Vec<f32> {
    let src: Vec<f32> = rgb.iter().map(|&v| f32::from(v) / 255.0).collect();
    let resized = resize_bilinear(&src, width, height, 3, w, h);
    let mut out = vec![0f32; 3 * w * h];
    for i in 0..w * h {
        for c in 0..3 {
            out[c * w * h + i] = (resized[i * 3 + c] - MEAN[c]) / STD[c];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resize_matches_opencv_geometry() {
        // 2x2 -> 4x4: corner pixels keep their value, the rest interpolate.
        let src = [0.0, 1.0, 2.0, 3.0];
        let out = resize_bilinear(&src, 2, 2, 1, 4, 4);
        assert_eq!(out[0], 0.0);
        assert_eq!(out[15], 3.0);
        assert!((out[1] - 0.25).abs() < 1e-6, "{}", out[1]);
        // Identity when sizes match.
        assert_eq!(resize_bilinear(&src, 2, 2, 1, 2, 2), src.to_vec());
    }

    #[test]
    fn preprocess_normalizes_with_imagenet_statistics() {
        // A uniform grey frame: every value is (g/255 - mean) / std per channel.
        let rgb = vec![128u8; 8 * 6 * 3];
        let t = preprocess(&rgb, 8, 6, 4, 4);
        for c in 0..3 {
            let want = (128.0 / 255.0 - MEAN[c]) / STD[c];
            for v in &t[c * 16..(c + 1) * 16] {
                assert!((v - want).abs() < 1e-6);
            }
        }
    }
}
