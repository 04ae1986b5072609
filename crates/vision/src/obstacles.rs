//! Depth map → obstacle report: the avoidance rule of `common` applied to a map, stamped
//! with the capture time of the frame it came from.

use common::avoidance::{
    DecisionParams, FloorCalibrator, FloorError, FloorView, MaskParams, MemoryParams, ObstacleReport, Region,
    analyze_toward, classify, opening_of, scan_toward, watch_of,
};

use common::camera::CameraIntrinsics;

use crate::depth::DepthMap;

/// The per-frame part of avoidance (the persistence filter and LOCK live in the mission).
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleDetector {
    pub mask: MaskParams,
    pub decision: DecisionParams,
    /// The obstacle memory's reach and units (its scan, and a gate's opening).
    pub memory: MemoryParams,
    /// The recent floor fits (`[avoidance.mask] floor_fit_window_s`).
    pub calibrator: FloorCalibrator,
    /// The camera the maps are of (a map spans its whole frame): places a gate's posts
    /// at their bearings.
    pub camera: CameraIntrinsics,
}

/// A depth map no decision is taken from.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum RejectedMap {
    /// Values that are not numbers.
    #[error("depth map rejected: {non_finite} of {total} values are NaN or infinite")]
    NonFinite { non_finite: usize, total: usize },
    /// `[avoidance.mask] floor_calibration` is on and the floor could not be fitted.
    #[error("depth map not calibrated: {0}")]
    NoFloor(FloorError),
}

impl ObstacleDetector {
    /// A detector with the memory's default reach, for the D435i's colour camera at 640x480.
    pub fn new(mask: MaskParams, decision: DecisionParams) -> ObstacleDetector {
        ObstacleDetector {
            mask,
            decision,
            memory: MemoryParams::default(),
            calibrator: calibrator(&mask),
            camera: CameraIntrinsics::d435i_640x480(),
        }
    }

    /// The detector of a configuration's `[avoidance]` section.
    pub fn for_avoidance(a: &common::config::AvoidanceSection, camera: &CameraIntrinsics) -> ObstacleDetector {
        ObstacleDetector {
            mask: a.mask,
            decision: a.decision,
            memory: a.memory,
            calibrator: calibrator(&a.mask),
            camera: camera.clone(),
        }
    }

    /// The tangent of the bearing of the boundary `b` columns from the left edge of a map
    /// `width` columns wide (undistorted through the camera's lens, on its middle row).
    fn column_tangent(&self, b: f64, width: usize) -> f64 {
        let k = &self.camera;
        let x = b * f64::from(k.width) / width as f64 - 0.5;
        k.pixel_to_normalized(x, k.cy).0
    }

    /// The report of one map, or why it was rejected: a map with any NaN or infinite
    /// value comes from a broken network or input (an infinite inverse depth would read
    /// as a wall at the lens), so it is refused whole rather than thresholded.
    pub fn report(&self, map: &DepthMap, frame_time_s: f64) -> Result<ObstacleReport, RejectedMap> {
        self.report_toward(map, frame_time_s, None)
    }

    /// [`ObstacleDetector::report`] while flying to the gate whose tag was last seen in
    /// `tag` (fractions of the frame): only what is nearer than the gate is an obstacle
    /// (`common::avoidance::analyze_toward`).
    pub fn report_toward(
        &self,
        map: &DepthMap,
        frame_time_s: f64,
        tag: Option<Region>,
    ) -> Result<ObstacleReport, RejectedMap> {
        let non_finite = map.data.iter().filter(|v| !v.is_finite()).count();
        if non_finite > 0 {
            return Err(RejectedMap::NonFinite { non_finite, total: map.data.len() });
        }
        let analysis = analyze_toward(&map.data, map.width, map.height, &self.mask, tag);
        let watch = watch_of(&map.data, map.width, map.height, &self.mask);
        let scan = scan_toward(&map.data, map.width, map.height, &self.mask, self.memory.cut(), tag);
        let tangent = |b: f64| self.column_tangent(b, map.width);
        let opening = opening_of(&map.data, map.width, map.height, &tangent);
        let side = classify(&analysis, &self.decision);
        Ok(ObstacleReport { frame_time_s, side, analysis, watch, scan, opening })
    }

    /// [`ObstacleDetector::report_toward`], with the map first calibrated on the floor in
    /// place when `[avoidance.mask] floor_calibration` is on (`floor`: where the floor is
    /// in this frame; `None` when the vehicle's height is unknown). The fit applied is the
    /// calibrator's: the median of the recent frames' fits, this one's included.
    pub fn report_calibrated(
        &mut self,
        map: &mut DepthMap,
        frame_time_s: f64,
        tag: Option<Region>,
        floor: Option<&FloorView>,
    ) -> Result<ObstacleReport, RejectedMap> {
        if self.mask.floor_calibration {
            let non_finite = map.data.iter().filter(|v| !v.is_finite()).count();
            if non_finite > 0 {
                return Err(RejectedMap::NonFinite { non_finite, total: map.data.len() });
            }
            let total = map.data.len();
            let unknown = FloorError::TooLittleFloor { pixels: 0, total, height_m: f64::NAN };
            let own = floor.map_or(Err(unknown), |view| view.fit(&map.data, map.width, map.height));
            let fit = self.calibrator.calibrate(frame_time_s, own).map_err(RejectedMap::NoFloor)?;
            fit.apply(&mut map.data);
        }
        self.report_toward(map, frame_time_s, tag)
    }
}

fn calibrator(mask: &MaskParams) -> FloorCalibrator {
    FloorCalibrator::new(mask.floor_fit_window_s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::avoidance::ObstacleSide;

    fn detector() -> ObstacleDetector {
        ObstacleDetector::new(MaskParams::default(), DecisionParams::default())
    }

    #[test]
    fn a_map_with_nan_or_infinity_is_rejected_and_says_how_much() {
        let mut map = DepthMap { width: 4, height: 4, data: vec![100.0; 16] };
        assert_eq!(detector().report(&map, 1.0).expect("clean").side, ObstacleSide::Clear);
        map.data[3] = f32::NAN;
        map.data[5] = f32::INFINITY;
        map.data[6] = f32::NEG_INFINITY;
        let e = detector().report(&map, 1.0).expect_err("garbage");
        assert_eq!(e, RejectedMap::NonFinite { non_finite: 3, total: 16 });
        assert!(e.to_string().contains("3 of 16"), "{e}");
    }
}
