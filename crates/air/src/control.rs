//! The control step, once per camera frame: detect the tags, undistort, normalize and
//! de-rotate their corners, and step the supervised mission with the newest obstacle
//! report. The same functions run in real time and in lockstep; only the I/O around them
//! differs.

use anyhow::Result;

use common::avoidance::ObstacleReport;
use common::camera::CameraIntrinsics;
use common::config::Config;
use common::frames::{CameraMount, Derotation, Tilt};
use common::mission::{Mission, MissionOutput, StepInput, TagObservation, VehicleState};
use common::supervisor::{Observed, Supervisor, SupervisorParams};
use vision::detect::{Detection, TagDetector};

use crate::px4_link::Px4Link;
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
}

/// A progress line: state, gate k/n, feature error.
pub fn status_line(t: f64, mission: &Mission, output: &MissionOutput) -> String {
    let err = output.ibvs.map_or(String::new(), |s| format!(" |e| {:.3}", s.error_norm));
    let n = mission.params().gates.len();
    let gate = mission.state().gate().map_or(String::new(), |g| format!(" gate {}/{n}", g + 1));
    format!("[{t:7.2} s] {}{gate}{err}", mission.state().name())
}

/// A borrowed 8-bit grey image.
#[derive(Debug, Clone, Copy)]
pub struct GrayView<'a> {
    pub data: &'a [u8],
    pub width: usize,
    pub height: usize,
}

/// Detection and the geometry from pixels to the virtual camera.
pub struct Perception {
    detector: TagDetector,
    intrinsics: CameraIntrinsics,
    mount: CameraMount,
    plan_ids: Vec<u32>,
}

impl Perception {
    pub fn new(cfg: &Config, intrinsics: CameraIntrinsics) -> Result<Perception> {
        Ok(Perception {
            detector: TagDetector::new(cfg.detector.clone())?,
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

    /// The plan's tags in a grey frame, as detections and as observations.
    pub fn perceive(&mut self, gray: GrayView, tilt: Tilt) -> (Vec<Detection>, Vec<TagObservation>) {
        let detections = self.detector.detect(gray.data, gray.width, gray.height, &self.plan_ids);
        let tags = detections.iter().filter_map(|d| self.observe(d, tilt)).collect();
        (detections, tags)
    }
}

/// The mission of a config under a supervisor, started at `now_s`.
pub fn supervised_mission(cfg: &Config, params: SupervisorParams, avoidance: bool, now_s: f64) -> Result<Supervisor> {
    let mission = Mission::new(
        cfg.mission.clone(),
        cfg.ibvs,
        cfg.avoidance.decision,
        cfg.avoidance.manoeuvre,
        avoidance && cfg.avoidance.enabled,
    )
    .map_err(|e| anyhow::anyhow!("mission: {e}"))?;
    Ok(Supervisor::new(params, mission, now_s))
}

/// One control step on a frame captured at `now_s` (`gray` is `None` when the frame's
/// pixels were not drawn because the mission does not read them in its state).
pub fn step(
    supervisor: &mut Supervisor,
    perception: &mut Perception,
    now_s: f64,
    gray: Option<GrayView>,
    link: (VehicleState, Tilt),
    obstacle: Option<&ObstacleReport>,
) -> StepResult {
    let (vehicle, tilt) = link;
    // No image: a frame whose pixels no decision reads (see `MissionState::reads_tags`).
    let (detections, tags) = gray.map_or_else(Default::default, |g| perception.perceive(g, tilt));
    let input = StepInput { vehicle, tags: &tags, obstacle };
    let output = supervisor.step(now_s, &input, obstacle.is_some());
    StepResult { detections, output }
}

/// Hands a mission output to the PX4 link: the setpoint to stream (or the end of the
/// stream) and the requests.
pub fn apply(link: &mut Px4Link, now_s: f64, output: &MissionOutput) {
    match output.setpoint {
        Some(sp) => link.set_command(now_s, sp),
        None => link.stop_stream(),
    }
    for r in &output.requests {
        link.request(*r);
    }
}

/// What the supervisor needs from the PX4 link, plus what the loop knows.
pub fn observed(link: &Px4Link, last_frame_s: Option<f64>, last_depth_s: Option<f64>) -> Observed {
    Observed {
        vehicle: link.vehicle_state(),
        heartbeat_s: link.autopilot.heartbeat_s,
        last_frame_s,
        last_depth_s,
        ..Observed::default()
    }
}
