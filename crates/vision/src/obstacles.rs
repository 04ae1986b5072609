//! Depth map → obstacle report: the avoidance rule of `common` applied to a map, stamped
//! with the capture time of the frame it came from.

use common::avoidance::{DecisionParams, MaskParams, ObstacleReport, analyze, classify};

use crate::depth::DepthMap;

/// The per-frame part of avoidance (the persistence filter and LOCK live in the mission).
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleDetector {
    pub mask: MaskParams,
    pub decision: DecisionParams,
}

impl ObstacleDetector {
    pub fn report(&self, map: &DepthMap, frame_time_s: f64) -> ObstacleReport {
        let analysis = analyze(&map.data, map.width, map.height, &self.mask);
        ObstacleReport { frame_time_s, side: classify(&analysis, &self.decision), analysis }
    }
}
