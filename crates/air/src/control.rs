//! The control step, once per camera frame: detect the tags, undistort, normalize and
//! de-rotate their corners, and step the mission with the newest obstacle report.
//! The same code runs in real time and in lockstep.

use anyhow::Result;

use common::avoidance::ObstacleReport;
use common::camera::CameraIntrinsics;
use common::config::Config;
use common::frames::{CameraMount, Derotation, Tilt};
use common::mission::{Mission, MissionOutput, StepInput, TagObservation, VehicleState};

use crate::detect::{Detection, DetectorConfig, TagDetector};
use crate::runlog::Row;

/// What one control step saw and decided.
#[derive(Debug, Clone)]
pub struct StepResult {
    pub detections: Vec<Detection>,
    pub output: MissionOutput,
}

impl StepResult {
    /// The telemetry row of this step (without simulator ground truth).
    pub fn row(&self, t: f64, mission: &Mission, obstacle: Option<&ObstacleReport>, vehicle: VehicleState) -> Row {
        let s = mission.state();
        let mut row = Row::from_step(t, &self.output, s.name(), s.gate(), mission.target_id(), mission.lock_state());
        row.tags_seen = self.detections.len();
        if let Some(o) = obstacle {
            row.decision = o.side.to_string();
            row.white_fraction = o.analysis.white_fraction;
            row.centroid = o.analysis.centroid_px;
        }
        row.armed = vehicle.armed;
        row.offboard = vehicle.offboard;
        row.altitude_m = vehicle.altitude_m;
        row
    }

    /// A progress line: state, gate k/n, feature error.
    pub fn status(&self, t: f64, mission: &Mission) -> String {
        let err = self.output.ibvs.map_or(String::new(), |s| format!(" |e| {:.3}", s.error_norm));
        let n = mission.params().gates.len();
        let gate = mission.state().gate().map_or(String::new(), |g| format!(" gate {}/{n}", g + 1));
        format!("[{t:7.2} s] {}{gate}{err}", mission.state().name())
    }
}

/// A borrowed 8-bit grey image.
#[derive(Debug, Clone, Copy)]
pub struct GrayView<'a> {
    pub data: &'a [u8],
    pub width: usize,
    pub height: usize,
}

/// Detection + IBVS + mission.
pub struct ControlLoop {
    pub mission: Mission,
    detector: TagDetector,
    intrinsics: CameraIntrinsics,
    mount: CameraMount,
    plan_ids: Vec<u32>,
}

impl ControlLoop {
    pub fn new(
        cfg: &Config,
        detector: DetectorConfig,
        intrinsics: CameraIntrinsics,
        avoidance: bool,
    ) -> Result<ControlLoop> {
        let mission = Mission::new(
            cfg.mission.clone(),
            cfg.ibvs,
            cfg.avoidance.decision,
            cfg.avoidance.manoeuvre,
            avoidance && cfg.avoidance.enabled,
        )
        .map_err(|e| anyhow::anyhow!("mission: {e}"))?;
        Ok(ControlLoop {
            mission,
            detector: TagDetector::new(detector)?,
            intrinsics,
            mount: cfg.camera.mount(),
            plan_ids: cfg.mission.gates.iter().map(|g| g.tag_id).collect(),
        })
    }

    pub fn intrinsics(&self) -> &CameraIntrinsics {
        &self.intrinsics
    }

    /// Pixel corners → normalized, undistorted, de-rotated corners in the virtual camera.
    pub fn observe(&self, d: &Detection, tilt: Tilt) -> Option<TagObservation> {
        let derot = Derotation::new(&self.mount, tilt);
        let mut corners = [(0.0, 0.0); 4];
        for (k, c) in d.corners_px.iter().enumerate() {
            let (x, y) = self.intrinsics.pixel_to_normalized(c[0], c[1]);
            corners[k] = derot.apply(x, y)?;
        }
        Some(TagObservation { id: d.id, corners })
    }

    /// One step on a grey frame captured at `now_s`.
    pub fn step(
        &mut self,
        now_s: f64,
        gray: GrayView,
        vehicle: VehicleState,
        tilt: Tilt,
        obstacle: Option<&ObstacleReport>,
    ) -> StepResult {
        let detections = self.detector.detect(gray.data, gray.width, gray.height, &self.plan_ids);
        let tags: Vec<TagObservation> = detections.iter().filter_map(|d| self.observe(d, tilt)).collect();
        let output = self.mission.step(now_s, &StepInput { vehicle, tags: &tags, obstacle });
        StepResult { detections, output }
    }
}
