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

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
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

/// Finds libonnxruntime: config, then ORT_DYLIB_PATH, then scripts/setup.sh's copy.
pub fn resolve_library(configured: &Path) -> Result<PathBuf> {
    if !configured.as_os_str().is_empty() {
        if configured.exists() {
            return Ok(configured.to_path_buf());
        }
        bail!("ONNX Runtime library {} (depth.library) does not exist", configured.display());
    }
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH") {
        let p = PathBuf::from(p);
        if p.exists() {
            return Ok(p);
        }
        bail!("ONNX Runtime library {} (ORT_DYLIB_PATH) does not exist", p.display());
    }
    // The setup script's copy, found from the executable (target/<profile>/air) or the
    // working directory (the repository root).
    let mut candidates = Vec::new();
    if let Ok(exe) = std::env::current_exe() {
        for up in exe.ancestors().skip(1).take(5) {
            candidates.push(up.join(".local/onnxruntime/lib/libonnxruntime.so"));
        }
    }
    candidates.push(PathBuf::from(".local/onnxruntime/lib/libonnxruntime.so"));
    candidates
        .push(PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../.local/onnxruntime/lib/libonnxruntime.so")));
    candidates.into_iter().find(|p| p.exists()).context(
        "ONNX Runtime library not found: run scripts/setup.sh (it unpacks it from the onnxruntime wheel), or set ORT_DYLIB_PATH or depth.library",
    )
}

static ORT_ENV: std::sync::OnceLock<std::result::Result<ort::environment::Environment, String>> =
    std::sync::OnceLock::new();

/// The process-wide ONNX Runtime environment, loading the library once.
fn environment(library: &Path) -> Result<&'static ort::environment::Environment> {
    let env = ORT_ENV.get_or_init(|| {
        let lib = resolve_library(library).map_err(|e| format!("{e:#}"))?;
        let builder =
            ort::init_from(&lib).map_err(|e| format!("cannot load ONNX Runtime from {}: {e}", lib.display()))?;
        builder.with_name("air-depth").build().map_err(|e| format!("cannot start ONNX Runtime: {e}"))
    });
    env.as_ref().map_err(|e| anyhow::anyhow!("{e}"))
}

/// The checked signature of a depth model.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Signature {
    pub input_name: String,
    pub output_name: String,
    pub input_width: usize,
    pub input_height: usize,
}

/// Checks one float NCHW 3-channel input and one single-channel output.
pub fn check_signature(
    model: &Path,
    inputs: &[ort::value::Outlet],
    outputs: &[ort::value::Outlet],
) -> Result<Signature> {
    use ort::value::TensorElementType;
    let m = model.display();
    if inputs.len() != 1 {
        bail!("{m}: not a depth model: it has {} inputs, a MiDaS model has one image input", inputs.len());
    }
    if outputs.len() != 1 {
        bail!("{m}: not a depth model: it has {} outputs, a MiDaS model has one depth output", outputs.len());
    }
    let input = &inputs[0];
    let (Some(ty), Some(shape)) = (input.dtype().tensor_type(), input.dtype().tensor_shape()) else {
        bail!("{m}: input `{}` is not a tensor", input.name());
    };
    if ty != TensorElementType::Float32 {
        bail!("{m}: input `{}` is {ty:?}, expected float32 (an RGB image)", input.name());
    }
    let dims: Vec<i64> = shape.to_vec();
    if dims.len() != 4 || dims[1] != 3 {
        bail!("{m}: input `{}` has shape {dims:?}, expected [N, 3, H, W] (NCHW RGB)", input.name());
    }
    let side = |d: i64| if d > 0 { d as usize } else { 256 };
    let (ih, iw) = (side(dims[2]), side(dims[3]));
    let output = &outputs[0];
    let (Some(oty), Some(oshape)) = (output.dtype().tensor_type(), output.dtype().tensor_shape()) else {
        bail!("{m}: output `{}` is not a tensor", output.name());
    };
    if oty != TensorElementType::Float32 {
        bail!("{m}: output `{}` is {oty:?}, expected float32 relative inverse depth", output.name());
    }
    let od: Vec<i64> = oshape.to_vec();
    let single = match od.len() {
        3 => true,
        4 => od[1] == 1,
        _ => false,
    };
    if !single {
        bail!("{m}: output `{}` has shape {od:?}, expected one channel ([N, H, W] or [N, 1, H, W])", output.name());
    }
    Ok(Signature {
        input_name: input.name().to_string(),
        output_name: output.name().to_string(),
        input_width: iw,
        input_height: ih,
    })
}

/// A loaded depth network.
pub struct DepthNet {
    session: ort::session::Session,
    pub signature: Signature,
}

impl std::fmt::Debug for DepthNet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DepthNet").field("signature", &self.signature).finish()
    }
}

impl DepthNet {
    /// Loads and checks the model. Each failure is one line naming the file and the fix.
    pub fn load(config: &DepthConfig) -> Result<DepthNet> {
        let model = &config.model;
        if !model.exists() {
            bail!(
                "depth model {} not found: download midas_v21_small_256.onnx (see the README) and pass it with --model or depth.model",
                model.display()
            );
        }
        if config.threads == 0 || config.threads > 64 {
            bail!("depth.threads = {} must be in 1..=64", config.threads);
        }
        let env = environment(&config.library)?;
        let mut builder = ort::session::Session::builder(env).map_err(|e| anyhow::anyhow!("ONNX Runtime: {e}"))?;
        builder =
            builder.with_intra_threads(config.threads).map_err(|e| anyhow::anyhow!("ONNX Runtime threads: {e}"))?;
        builder = with_providers(builder, &config.providers)?;
        let session = builder
            .commit_from_file(model)
            .map_err(|e| anyhow::anyhow!("{}: not a valid ONNX model ({e})", model.display()))?;
        let signature = check_signature(model, session.inputs(), session.outputs())?;
        Ok(DepthNet { session, signature })
    }

    /// Runs the network on an RGB8 frame; returns relative inverse depth at model size.
    pub fn infer(&mut self, rgb: &[u8], width: usize, height: usize) -> Result<DepthMap> {
        let (w, h) = (self.signature.input_width, self.signature.input_height);
        let input = preprocess(rgb, width, height, w, h);
        self.infer_tensor(input)
    }

    /// Runs the network on already pre-processed NCHW data.
    pub fn infer_tensor(&mut self, input: Vec<f32>) -> Result<DepthMap> {
        let (w, h) = (self.signature.input_width, self.signature.input_height);
        let tensor = ort::value::Tensor::from_array(([1usize, 3, h, w], input))
            .map_err(|e| anyhow::anyhow!("input tensor: {e}"))?;
        let name = self.signature.input_name.clone();
        let outputs =
            self.session.run(ort::inputs![name => tensor]).map_err(|e| anyhow::anyhow!("inference failed: {e}"))?;
        let (shape, data) =
            outputs[0].try_extract_tensor::<f32>().map_err(|e| anyhow::anyhow!("reading the output: {e}"))?;
        let dims: Vec<i64> = shape.to_vec();
        let (oh, ow) = (dims[dims.len() - 2] as usize, dims[dims.len() - 1] as usize);
        if data.len() < oh * ow {
            bail!("the model returned {} values for a {ow}x{oh} map", data.len());
        }
        Ok(DepthMap { width: ow, height: oh, data: data[..oh * ow].to_vec() })
    }
}

#[allow(clippy::vec_init_then_push)]
fn with_providers(
    builder: ort::session::builder::SessionBuilder,
    providers: &[Provider],
) -> Result<ort::session::builder::SessionBuilder> {
    let mut eps: Vec<ort::ep::ExecutionProviderDispatch> = Vec::new();
    for p in providers {
        match p {
            Provider::Cpu => eps.push(ort::ep::CPU::default().build()),
            #[cfg(feature = "cuda")]
            Provider::Cuda => eps.push(ort::ep::CUDA::default().build()),
            #[cfg(feature = "cuda")]
            Provider::Tensorrt => eps.push(ort::ep::TensorRT::default().build()),
            #[cfg(not(feature = "cuda"))]
            Provider::Cuda | Provider::Tensorrt => {
                bail!(
                    "depth.providers: {p:?} needs `air` built with `--features cuda` and an ONNX Runtime with that provider"
                )
            }
        }
    }
    builder.with_execution_providers(eps).map_err(|e| anyhow::anyhow!("execution providers: {e}"))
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
