//! Depth engines: what the depth thread runs on the newest frame. The real one is MiDaS
//! through ONNX Runtime (`vision::onnx`, feature `onnx`); the simulator's MiDaS-like source
//! (`crate::sim::midas`, feature `sim`) implements the same trait, so the runtime takes an
//! engine as a value and does not know which it has.

use anyhow::Result;

use vision::camera::Frame;
use vision::depth::DepthMap;

/// Relative inverse depth from a camera frame.
pub trait DepthEngine: Send {
    /// For logs: "MiDaS (model.onnx)", "MiDaS-like (simulator)".
    fn describe(&self) -> String;
    /// The map of one frame; `Ok(None)` when this frame cannot be used (say, a simulated
    /// source given a frame without its depth buffer).
    fn infer(&mut self, frame: &Frame) -> Result<Option<DepthMap>>;
}

#[cfg(feature = "onnx")]
impl DepthEngine for vision::onnx::DepthNet {
    fn describe(&self) -> String {
        format!("MiDaS through ONNX Runtime ({}x{})", self.signature.input_width, self.signature.input_height)
    }

    fn infer(&mut self, frame: &Frame) -> Result<Option<DepthMap>> {
        Ok(Some(vision::onnx::DepthNet::infer(self, &frame.rgb, frame.width, frame.height)?))
    }
}
