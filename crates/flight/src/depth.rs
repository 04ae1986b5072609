//! Depth engines: what the depth thread runs on the newest frame. The real one is MiDaS
//! through ONNX Runtime (`vision::onnx`, feature `onnx`); the simulator's MiDaS-like source
//! (`lab::sim::midas`) implements the same trait, so the runtime takes an engine as a value
//! and does not know which it has.

use vision::camera::Frame;
use vision::depth::DepthMap;
use vision::obstacles::RejectedMap;

/// Why a frame gave no obstacle report. The runtime counts rejections by variant, never by
/// the message's text.
#[derive(Debug, thiserror::Error)]
pub enum DepthError {
    /// The engine failed on this frame (ONNX Runtime's error is kept as the source).
    #[error("depth engine")]
    Engine(#[from] vision::Error),
    /// The map had values that are not numbers; no decision was taken from it.
    #[error(transparent)]
    Rejected(#[from] RejectedMap),
}

impl DepthError {
    /// The message with every underlying cause, "a: b: c", for one log line.
    pub fn report(&self) -> String {
        match self {
            DepthError::Engine(e) => e.report(),
            DepthError::Rejected(r) => r.to_string(),
        }
    }
}

/// Relative inverse depth from a camera frame.
pub trait DepthEngine: Send {
    /// For logs: "MiDaS (model.onnx)", "MiDaS-like (simulator)".
    fn describe(&self) -> String;
    /// The map of one frame; `Ok(None)` when this frame cannot be used (say, a simulated
    /// source given a frame without its depth buffer).
    fn infer(&mut self, frame: &Frame) -> Result<Option<DepthMap>, DepthError>;
}

#[cfg(feature = "onnx")]
impl DepthEngine for vision::onnx::DepthNet {
    fn describe(&self) -> String {
        format!("MiDaS through ONNX Runtime ({}x{})", self.signature.input_width, self.signature.input_height)
    }

    fn infer(&mut self, frame: &Frame) -> Result<Option<DepthMap>, DepthError> {
        Ok(Some(vision::onnx::DepthNet::infer(self, &frame.rgb, frame.width, frame.height)?))
    }
}
