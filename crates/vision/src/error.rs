//! The one error type of `vision`: what went wrong, with the file, camera or model it
//! concerns, and the underlying error kept as its source.

use std::path::PathBuf;

/// `Result` with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything `vision` can fail with. Each message names the file, device or setting and,
/// where there is one, the fix.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file or folder could not be read or written.
    #[error("cannot {action} {path}")]
    Io {
        action: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A file was read, but what it holds is not what was expected.
    #[error("{path}: {reason}")]
    BadFile { path: PathBuf, reason: String },
    /// A setting out of its range; `field` is its name in the mission file.
    #[error("{field}: {reason}")]
    Setting { field: &'static str, reason: String },
    /// An intrinsics file that does not parse or check.
    #[error("{path}")]
    Intrinsics {
        path: PathBuf,
        #[source]
        source: common::camera::CameraError,
    },
    /// A camera could not be opened or read.
    #[error("camera {camera}: {reason}")]
    Camera { camera: String, reason: String },
    /// The AprilTag C library refused to start.
    #[error("AprilTag detector: {0}")]
    Detector(String),
    /// The depth model, its runtime, or an inference.
    #[error("depth: {0}")]
    Depth(String),
    /// An ONNX Runtime call failed; its own error is the source (shared: the process's one
    /// runtime environment keeps the error of a failed start for every later caller).
    #[cfg(feature = "onnx")]
    #[error("ONNX Runtime: {context}")]
    Onnx {
        context: String,
        #[source]
        source: std::sync::Arc<ort::Error>,
    },
    /// The ONNX Runtime library could not be loaded (not a library, too old an API).
    #[cfg(feature = "onnx")]
    #[error("cannot load ONNX Runtime from {path}")]
    OnnxLibrary {
        path: PathBuf,
        #[source]
        source: std::sync::Arc<ort::LoadDynamicError>,
    },
    /// An OpenCV call failed.
    #[cfg(feature = "opencv")]
    #[error("OpenCV: {context}")]
    OpenCv {
        context: String,
        #[source]
        source: opencv::Error,
    },
}

impl Error {
    /// The message with every underlying cause, "a: b: c", for one log line.
    pub fn report(&self) -> String {
        let mut text = self.to_string();
        let mut cause = std::error::Error::source(self);
        while let Some(c) = cause {
            text.push_str(": ");
            text.push_str(&c.to_string());
            cause = c.source();
        }
        text
    }

    /// A copy of a cached failure for a later caller: the ONNX Runtime error keeps its
    /// source (shared); others keep their message.
    #[cfg(feature = "onnx")]
    pub(crate) fn clone_first_failure(e: &Error) -> Error {
        match e {
            Error::Onnx { context, source } => Error::Onnx { context: context.clone(), source: source.clone() },
            Error::OnnxLibrary { path, source } => Error::OnnxLibrary { path: path.clone(), source: source.clone() },
            other => Error::Depth(other.report()),
        }
    }

    pub(crate) fn bad_file(path: impl Into<PathBuf>, reason: impl Into<String>) -> Error {
        Error::BadFile { path: path.into(), reason: reason.into() }
    }

    pub(crate) fn io(action: &'static str, path: impl Into<PathBuf>, source: std::io::Error) -> Error {
        Error::Io { action, path: path.into(), source }
    }

    #[cfg(feature = "onnx")]
    pub(crate) fn onnx<E: Into<ort::Error>>(context: impl Into<String>) -> impl FnOnce(E) -> Error {
        let context = context.into();
        move |e| Error::Onnx { context, source: std::sync::Arc::new(e.into()) }
    }

    #[cfg(feature = "opencv")]
    pub(crate) fn opencv(context: impl Into<String>) -> impl FnOnce(opencv::Error) -> Error {
        let context = context.into();
        move |source| Error::OpenCv { context, source }
    }
}
