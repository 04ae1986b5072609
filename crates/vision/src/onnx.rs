//! MiDaS through ONNX Runtime (`ort`, loaded dynamically; feature `onnx`): finding the
//! library, loading and checking a model, and inference. See [`crate::depth`] for the
//! pre- and post-processing, which need no runtime.

use std::path::{Path, PathBuf};

use crate::depth::{DepthConfig, DepthMap, Provider, preprocess};
use crate::error::{Error, Result};

/// Finds libonnxruntime: config, then ORT_DYLIB_PATH, then scripts/setup.sh's copy.
pub fn resolve_library(configured: &Path) -> Result<PathBuf> {
    if !configured.as_os_str().is_empty() {
        if configured.exists() {
            return Ok(configured.to_path_buf());
        }
        return Err(Error::Depth(format!(
            "ONNX Runtime library {} (depth.library) does not exist",
            configured.display()
        )));
    }
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH") {
        let p = PathBuf::from(p);
        if p.exists() {
            return Ok(p);
        }
        return Err(Error::Depth(format!("ONNX Runtime library {} (ORT_DYLIB_PATH) does not exist", p.display())));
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
    candidates.into_iter().find(|p| p.exists()).ok_or_else(|| {
        Error::Depth(
            "ONNX Runtime library not found: run scripts/setup.sh (it unpacks it from the onnxruntime wheel), or set ORT_DYLIB_PATH to libonnxruntime.so"
                .into(),
        )
    })
}

static ORT_ENV: std::sync::OnceLock<std::result::Result<ort::environment::Environment, Error>> =
    std::sync::OnceLock::new();

/// The process-wide ONNX Runtime environment, loading the library once (ONNX Runtime
/// allows one per process; a benchmark that builds its own session takes this one).
pub fn environment(library: &Path) -> Result<&'static ort::environment::Environment> {
    let env = ORT_ENV.get_or_init(|| {
        let lib = resolve_library(library)?;
        let builder = ort::init_from(&lib)
            .map_err(|e| Error::OnnxLibrary { path: lib.clone(), source: std::sync::Arc::new(e) })?;
        builder.with_name("air-depth").build().map_err(Error::onnx("cannot start"))
    });
    env.as_ref().map_err(Error::clone_first_failure)
}

/// The ONNX Runtime library in use and its version ("1.22.0"), loading it if needed.
pub fn runtime_version(library: &Path) -> Result<(PathBuf, String)> {
    let path = resolve_library(library)?;
    environment(library)?;
    // The library's file name carries the version (libonnxruntime.so.1.22.0, the link's
    // target); a release build's info string does too ("git-branch=rel-1.22.0").
    let file = std::fs::canonicalize(&path).unwrap_or_else(|_| path.clone());
    let from_name = file
        .file_name()
        .and_then(|n| n.to_str())
        .and_then(|n| n.split_once(".so."))
        .map(|(_, v)| v.to_string())
        .filter(|v| v.split('.').all(|p| p.parse::<u32>().is_ok()));
    let info = ort::info();
    let from_info = info
        .split(|c: char| c == ',' || c.is_whitespace())
        .find_map(|w| w.strip_prefix("git-branch=rel-"))
        .map(str::to_string);
    let version = from_name.or(from_info).unwrap_or_else(|| format!("unknown ({info})"));
    Ok((path, version))
}

/// The execution provider sessions will run on: the first of `providers` this ONNX
/// Runtime library was built with (CPU, always there, last).
pub fn provider_in_use(providers: &[Provider]) -> &'static str {
    for p in providers {
        match p {
            Provider::Cpu => return "CPU",
            #[cfg(feature = "cuda")]
            Provider::Cuda => {
                use ort::ep::ExecutionProvider as _;
                if ort::ep::CUDA::is_available().unwrap_or(false) {
                    return "CUDA";
                }
            }
            #[cfg(feature = "cuda")]
            Provider::Tensorrt => {
                use ort::ep::ExecutionProvider as _;
                if ort::ep::TensorRT::is_available().unwrap_or(false) {
                    return "TensorRT";
                }
            }
            #[cfg(not(feature = "cuda"))]
            Provider::Cuda | Provider::Tensorrt => {}
        }
    }
    "CPU"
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
        return Err(Error::Depth(format!(
            "{m}: not a depth model: it has {} inputs, a MiDaS model has one image input",
            inputs.len()
        )));
    }
    if outputs.len() != 1 {
        return Err(Error::Depth(format!(
            "{m}: not a depth model: it has {} outputs, a MiDaS model has one depth output",
            outputs.len()
        )));
    }
    let input = &inputs[0];
    let (Some(ty), Some(shape)) = (input.dtype().tensor_type(), input.dtype().tensor_shape()) else {
        return Err(Error::Depth(format!("{m}: input `{}` is not a tensor", input.name())));
    };
    if ty != TensorElementType::Float32 {
        return Err(Error::Depth(format!("{m}: input `{}` is {ty:?}, expected float32 (an RGB image)", input.name())));
    }
    let dims: Vec<i64> = shape.to_vec();
    if dims.len() != 4 || dims[1] != 3 {
        return Err(Error::Depth(format!(
            "{m}: input `{}` has shape {dims:?}, expected [N, 3, H, W] (NCHW RGB)",
            input.name()
        )));
    }
    let side = |d: i64| if d > 0 { d as usize } else { 256 };
    let (ih, iw) = (side(dims[2]), side(dims[3]));
    let output = &outputs[0];
    let (Some(oty), Some(oshape)) = (output.dtype().tensor_type(), output.dtype().tensor_shape()) else {
        return Err(Error::Depth(format!("{m}: output `{}` is not a tensor", output.name())));
    };
    if oty != TensorElementType::Float32 {
        return Err(Error::Depth(format!(
            "{m}: output `{}` is {oty:?}, expected float32 relative inverse depth",
            output.name()
        )));
    }
    let od: Vec<i64> = oshape.to_vec();
    let single = match od.len() {
        3 => true,
        4 => od[1] == 1,
        _ => false,
    };
    if !single {
        return Err(Error::Depth(format!(
            "{m}: output `{}` has shape {od:?}, expected one channel ([N, H, W] or [N, 1, H, W])",
            output.name()
        )));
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
            return Err(Error::Depth(format!(
                "depth model {} not found: download midas_v21_small_256.onnx (see the README) and pass it with --model FILE (`air run --no-avoidance`, IBVS alone, needs none)",
                model.display()
            )));
        }
        if config.threads == 0 || config.threads > 64 {
            return Err(Error::Depth(format!("depth.threads = {} must be in 1..=64", config.threads)));
        }
        let env = environment(&config.library)?;
        let mut builder = ort::session::Session::builder(env).map_err(Error::onnx("a session"))?;
        builder = builder
            .with_intra_threads(config.threads)
            .map_err(Error::onnx(format!("depth.threads = {}", config.threads)))?;
        builder = with_providers(builder, &config.providers)?;
        let session = builder
            .commit_from_file(model)
            .map_err(Error::onnx(format!("{}: not a valid ONNX model", model.display())))?;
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
        let tensor =
            ort::value::Tensor::from_array(([1usize, 3, h, w], input)).map_err(Error::onnx("the input tensor"))?;
        let name = self.signature.input_name.clone();
        let outputs = self.session.run(ort::inputs![name => tensor]).map_err(Error::onnx("inference failed"))?;
        let (shape, data) = outputs[0].try_extract_tensor::<f32>().map_err(Error::onnx("reading the output"))?;
        let dims: Vec<i64> = shape.to_vec();
        let (oh, ow) = (dims[dims.len() - 2] as usize, dims[dims.len() - 1] as usize);
        if data.len() < oh * ow {
            return Err(Error::Depth(format!("the model returned {} values for a {ow}x{oh} map", data.len())));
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
                return Err(Error::Depth(format!(
                    "depth.providers: {p:?} needs `air` built with `--features cuda` and an ONNX Runtime with that provider"
                )));
            }
        }
    }
    builder.with_execution_providers(eps).map_err(Error::onnx("execution providers (depth.providers)"))
}
