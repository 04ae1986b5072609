//! The control step, once per camera frame: detect the tags, undistort, normalize and
//! de-rotate their corners, and step the supervised mission with the newest obstacle
//! report. The same functions run in real time and in lockstep; only the I/O around them
//! differs.

use anyhow::Result;

use common::avoidance::{MemoryParams, MotionParams, ObstacleReport, Region};
use common::camera::CameraIntrinsics;
use common::config::Config;
use common::frames::{CameraMount, Derotation, Tilt};
use common::mission::{Mission, MissionOutput, StepInput, TagObservation, VehicleState};
use common::supervisor::{Observed, Supervisor, SupervisorParams};
use vision::detect::{Detection, TagDetector, Window};

use crate::px4_link::Px4Link;
use crate::runlog::Row;

/// What one control step saw and decided.
#[derive(Debug, Clone)]
pub struct StepResult {
    pub detections: Vec<Detection>,
    pub output: MissionOutput,
}

impl StepResult {
    /// The telemetry row of this step (without simulator ground truth or PX4's
    /// measurements, which the loop adds).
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
        let mode = avoid_mode(mission);
        row.avoid_mode = groundlink::status::mode_name(mode).into();
        row.motion = groundlink::status::motion_name(groundlink::status::motion_code(mission.motion())).into();
        row
    }
}

/// Which avoidance rule acts now, as the dialect names it.
pub fn avoid_mode(mission: &Mission) -> groundlink::dialect::ibvs_drone::IbvsAvoidMode {
    use common::mission::{MissionState, PassPhase};
    // The paper's rule alone waits there only to centre on the opening: no gate check.
    let gate_wait =
        mission.motion_enabled() && matches!(mission.state(), MissionState::Pass { phase: PassPhase::Wait, .. });
    groundlink::status::mode_code(mission.motion_enabled(), mission.is_yielding() && !gate_wait, gate_wait)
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

/// A grey frame whose pixels are asked for before they are read: a camera's frame has
/// them all; a simulated one draws them when they are first asked for, so a detection in a
/// window costs the simulator only the window's pixels.
pub trait GrayFrame {
    fn size(&self) -> (usize, usize);
    /// The whole frame, row-major, with at least the pixels of `win` in place (others may
    /// be blank).
    fn window(&mut self, win: Window) -> &[u8];
}

impl GrayFrame for GrayView<'_> {
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    fn window(&mut self, _win: Window) -> &[u8] {
        self.data
    }
}

/// Rows of the windows of [`Perception`] start and end on multiples of this: the AprilTag
/// detector's threshold tiles (4 pixels of the decimated image) and the simulator's render
/// bands then fall where they do in the whole frame.
pub const WINDOW_ALIGN: usize = 16;

/// Detection and the geometry from pixels to the virtual camera.
pub struct Perception {
    detector: TagDetector,
    intrinsics: CameraIntrinsics,
    mount: CameraMount,
    plan_ids: Vec<u32>,
    /// Per gate of the plan: its tag's id, the tag's size and the opening's width, m (the
    /// columns of the gate's frame in [`Perception::gate_region`]).
    gates: Vec<(u32, f64, f64)>,
    /// The tracked tag's detection in the last frame that was looked at.
    last_target: Option<Detection>,
}

impl Perception {
    pub fn new(cfg: &Config, intrinsics: CameraIntrinsics) -> Result<Perception> {
        Ok(Perception {
            detector: TagDetector::new(cfg.detector.clone())?,
            intrinsics,
            mount: cfg.camera.mount(),
            plan_ids: cfg.mission.gates.iter().map(|g| g.tag_id).collect(),
            gates: cfg.mission.gates.iter().map(|g| (g.tag_id, g.tag_size_m, g.opening_width_m)).collect(),
            last_target: None,
        })
    }

    pub fn intrinsics(&self) -> &CameraIntrinsics {
        &self.intrinsics
    }

    /// Where the floor is in a frame taken at this height and attitude, for a depth map's
    /// floor calibration (`[avoidance.mask] floor_calibration`); the height is PX4's
    /// (the downward range sensor's, on a GPS-denied vehicle). `None` on the ground.
    pub fn floor_view(&self, vehicle: &VehicleState, tilt: Tilt) -> Option<common::avoidance::FloorView> {
        (vehicle.altitude_m > 0.05).then(|| common::avoidance::FloorView {
            intrinsics: self.intrinsics.clone(),
            r_level_cam: tilt.r_level_body() * self.mount.r_body_cam(),
            height_m: vehicle.altitude_m,
        })
    }

    /// Pixel corners → normalized, undistorted, de-rotated corners in the virtual camera.
    pub fn observe(&self, d: &Detection, tilt: Tilt) -> Option<TagObservation> {
        let derot = Derotation::new(&self.mount, tilt);
        let mut corners = [(0.0, 0.0); 4];
        for (k, c) in d.corners_px.iter().enumerate() {
            let (x, y) = self.intrinsics.pixel_to_normalized(c[0], c[1]);
            corners[k] = derot.apply(x, y)?;
        }
        // Upright in the level virtual camera, whichever way the tag was printed.
        let (corners, _) = common::ibvs::upright(&corners);
        Some(TagObservation { id: d.id, corners })
    }

    /// Where the tracked tag was last seen, as fractions of a `width` x `height` frame: the
    /// depth map's gate plane (`ObstacleDetector::report_toward`), with the columns of the
    /// gate's frame when the tag is one of the plan's; `None` while no tag is tracked.
    pub fn gate_region(&self, width: usize, height: usize) -> Option<Region> {
        let d = self.last_target.as_ref()?;
        let region = Region::of_tag(&d.corners_px, width, height);
        Some(match self.gates.iter().find(|g| g.0 == d.id) {
            Some(&(_, size, opening)) => region.with_gate(size, opening),
            None => region,
        })
    }

    /// Where tag `target` will be looked for first in the next `width` x `height` frame:
    /// around its last detection, grown by `detector.window_margin_px`; `None` for the
    /// whole frame (no window, or the tag not seen in the last frame looked at).
    pub fn window(&self, target: Option<u32>, width: usize, height: usize) -> Option<Window> {
        let margin = self.detector.config().window_margin_px;
        let last = self.last_target.as_ref().filter(|d| margin > 0 && Some(d.id) == target)?;
        let w = Window::around(last, f64::from(margin), WINDOW_ALIGN, width, height);
        (!w.is_whole(width, height)).then_some(w)
    }

    /// The plan's tags in a grey frame, as detections and as observations. While `target`
    /// is tracked it is looked for in [`Perception::window`] first, and the whole frame is
    /// searched only when the window misses it; the other tags are then reported only if
    /// they are in the window (the mission reads the target alone).
    pub fn perceive(
        &mut self,
        frame: &mut dyn GrayFrame,
        target: Option<u32>,
        tilt: Tilt,
    ) -> (Vec<Detection>, Vec<TagObservation>) {
        let (width, height) = frame.size();
        let mut detections = Vec::new();
        let mut found = false;
        if let Some(w) = self.window(target, width, height) {
            detections = self.detector.detect_in(frame.window(w), width, height, w, &self.plan_ids);
            found = detections.iter().any(|d| Some(d.id) == target);
        }
        if !found {
            detections =
                self.detector.detect(frame.window(Window::whole(width, height)), width, height, &self.plan_ids);
        }
        self.last_target = detections.iter().find(|d| Some(d.id) == target).cloned();
        let tags = detections.iter().filter_map(|d| self.observe(d, tilt)).collect();
        (detections, tags)
    }

    /// Detections found elsewhere (a replay's recorded ones), taken as [`Perception::perceive`]
    /// takes its own.
    pub fn accept(
        &mut self,
        detections: Vec<Detection>,
        target: Option<u32>,
        tilt: Tilt,
    ) -> (Vec<Detection>, Vec<TagObservation>) {
        self.last_target = detections.iter().find(|d| Some(d.id) == target).cloned();
        let tags = detections.iter().filter_map(|d| self.observe(d, tilt)).collect();
        (detections, tags)
    }

    /// Forgets the tracked tag's last position (a frame not looked at came between).
    pub fn lose_track(&mut self) {
        self.last_target = None;
    }
}

/// The mission of a config under a supervisor, started at `now_s`, for the camera of
/// `intrinsics` (the avoidance's field of view is the camera's).
pub fn supervised_mission(
    cfg: &Config,
    intrinsics: &CameraIntrinsics,
    params: SupervisorParams,
    avoidance: bool,
    now_s: f64,
) -> Result<Supervisor> {
    let hfov_rad = intrinsics.hfov_rad();
    let mission = Mission::new(
        cfg.mission.clone(),
        cfg.ibvs,
        cfg.avoidance.decision,
        cfg.avoidance.manoeuvre,
        avoidance && cfg.avoidance.enabled,
    )
    .map_err(|e| anyhow::anyhow!("mission: {e}"))?
    .with_motion(MotionParams { hfov_rad, ..cfg.avoidance.motion })
    .with_memory(MemoryParams { hfov_rad, ..cfg.avoidance.memory });
    Ok(Supervisor::new(params, mission, now_s))
}

/// One control step on a frame captured at `now_s` (`gray` is `None` when the frame's
/// pixels were not drawn because the mission does not read them in its state).
pub fn step(
    supervisor: &mut Supervisor,
    perception: &mut Perception,
    now_s: f64,
    gray: Option<&mut dyn GrayFrame>,
    link: (VehicleState, Tilt),
    obstacle: Option<&ObstacleReport>,
) -> StepResult {
    let (vehicle, tilt) = link;
    // No image: a frame whose pixels no decision reads (see `MissionState::reads_tags`).
    let target = supervisor.mission().target_id();
    let (detections, tags) = match gray {
        Some(g) => perception.perceive(g, target, tilt),
        None => {
            perception.lose_track();
            Default::default()
        }
    };
    decide(supervisor, now_s, (detections, tags), vehicle, obstacle)
}

/// [`step`] with the detections already made (a replay whose image was not kept).
pub fn step_detected(
    supervisor: &mut Supervisor,
    perception: &mut Perception,
    now_s: f64,
    detections: Vec<Detection>,
    link: (VehicleState, Tilt),
    obstacle: Option<&ObstacleReport>,
) -> StepResult {
    let target = supervisor.mission().target_id();
    let seen = perception.accept(detections, target, link.1);
    decide(supervisor, now_s, seen, link.0, obstacle)
}

fn decide(
    supervisor: &mut Supervisor,
    now_s: f64,
    (detections, tags): (Vec<Detection>, Vec<TagObservation>),
    vehicle: VehicleState,
    obstacle: Option<&ObstacleReport>,
) -> StepResult {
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

/// PX4's measured velocity (NED) and yaw rate, for the telemetry row.
pub fn measured(link: &Px4Link) -> [f64; 4] {
    let a = &link.autopilot;
    [a.velocity_ned[0], a.velocity_ned[1], a.velocity_ned[2], a.yaw_rate_rad_s]
}

/// What PX4 believes: local position (NED from the takeoff point) and heading, for the
/// telemetry's `est_*` columns.
pub fn estimate(link: &Px4Link) -> [f64; 4] {
    let a = &link.autopilot;
    [a.position_ned[0], a.position_ned[1], a.position_ned[2], a.yaw_rad]
}

/// What the supervisor needs from the PX4 link, plus what the loop knows.
pub fn observed(link: &Px4Link, last_frame_s: Option<f64>, last_depth_s: Option<f64>) -> Observed {
    Observed {
        vehicle: link.vehicle_state(),
        heartbeat_s: link.autopilot.heartbeat_s,
        last_frame_s,
        last_depth_s,
        tilt_rad: link.autopilot.roll_rad.abs().max(link.autopilot.pitch_rad.abs()),
        ..Observed::default()
    }
}
