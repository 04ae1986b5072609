//! The mission's vocabulary: the gate plan and its parameters, what the vehicle reports,
//! what the mission asks for, its states and outcomes, and what one step returns.

use crate::avoidance::{Manoeuvre, ObstacleReport};
use crate::frames::BodyVelocitySetpoint;
use crate::ibvs::{Corners, DesiredFeatures, IbvsOutput};

/// Where to look for a gate's tag first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SearchHint {
    Left,
    Right,
    Up,
    Down,
    #[default]
    Unknown,
}

/// One gate of the plan.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GatePlan {
    /// tag36h11 id of the gate's tag.
    pub tag_id: u32,
    /// Edge length of the tag's black square, metres.
    pub tag_size_m: f64,
    /// Distance from the tag plane at which to stop and pass, metres (z*).
    pub z_star_m: f64,
    /// Desired area in normalized units (a*); default: the tag faced squarely at z*.
    #[serde(default)]
    pub a_star: Option<f64>,
    /// Desired centroid in normalized units (default centred).
    #[serde(default)]
    pub xg_star: f64,
    #[serde(default)]
    pub yg_star: f64,
    /// Height to climb before flying through, metres (0 = fly straight through).
    pub climb_m: f64,
    /// Distance to fly forward through the gate, metres.
    pub pass_distance_m: f64,
    /// Width of the gate's opening between the posts' inner edges, metres: places the
    /// opening the depth maps show in the pass ([`crate::avoidance::OpeningView::centre_m`]).
    #[serde(default = "default_opening_width_m")]
    pub opening_width_m: f64,
    /// Where the tag is expected when the search starts.
    #[serde(default)]
    pub search: SearchHint,
}

/// The paper's gates: a 1 m opening.
fn default_opening_width_m() -> f64 {
    1.0
}

impl GatePlan {
    /// A gate of the paper's kind: stop 1.2 m in front of the tag, centred, then climb
    /// 0.75 m (from a tag centred 1.0 m up to the middle of an opening 1.35-2.15 m up, as in
    /// the paper's arena) and fly 2.2 m through.
    pub fn standard(tag_id: u32, tag_size_m: f64, search: SearchHint) -> GatePlan {
        GatePlan {
            tag_id,
            tag_size_m,
            z_star_m: 1.2,
            a_star: None,
            xg_star: 0.0,
            yg_star: 0.0,
            climb_m: 0.75,
            pass_distance_m: 2.2,
            opening_width_m: default_opening_width_m(),
            search,
        }
    }

    pub fn desired(&self) -> DesiredFeatures {
        let square = DesiredFeatures::facing(self.tag_size_m, self.z_star_m);
        DesiredFeatures {
            a_star: self.a_star.unwrap_or(square.a_star),
            xg_star: self.xg_star,
            yg_star: self.yg_star,
            ..square
        }
    }
}

/// What a failsafe does, mildest first: the derived order is the severity (the
/// supervisor's table, `supervisor::failsafe`, lets the most severe win).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum SafetyAction {
    /// Zero velocity in OFFBOARD (hover where it is).
    Hold,
    /// Land where it is (once through a gate whose opening it is passing).
    Land,
    /// Motors off at once (force disarm): for a vehicle that can no longer fly.
    Kill,
}

impl SafetyAction {
    pub fn name(self) -> &'static str {
        match self {
            SafetyAction::Hold => "hold",
            SafetyAction::Land => "land",
            SafetyAction::Kill => "kill",
        }
    }
}

/// What a stall failsafe (camera, depth) does; the other rows' actions are fixed by the
/// supervisor's table (`supervisor::failsafe`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailsafeAction {
    #[default]
    Land,
    /// Hover in OFFBOARD with zero velocity until the operator acts.
    Hold,
}

/// Timing and speeds of the switching law (`[mission]`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MissionParams {
    /// Altitude above the takeoff point to reach before searching, metres.
    pub takeoff_altitude_m: f64,
    /// Vertical speed for takeoff, climb and descent, m/s.
    pub vertical_speed_m_s: f64,
    /// Forward speed through a gate, m/s. The leg is blind (the tag is below the view), so
    /// the estimate's sideways drift grows with its duration: at 0.5 m/s, with PX4 on a
    /// modelled optical-flow estimate, 35 of 91 failed development arenas still hit a post,
    /// at 1.0 m/s 14 (docs/eval/README.md).
    pub pass_speed_m_s: f64,
    /// Climb speed of a gate pass, m/s: blind for most of the climb, so faster drifts less.
    pub pass_climb_speed_m_s: f64,
    /// Once the tag is below the view, hold the pass on the opening the depth maps show
    /// (`common::avoidance::opening_of`, placed with each gate's `opening_width_m`): the
    /// climb's end waits to centre on it and the forward leg steers toward it while the
    /// gate's plane is 1 m or more ahead (`docs/eval/opening-29000/`).
    pub pass_centre_on_opening: bool,
    /// Forward speed of the search's relocation leg, m/s (toward what the depth network
    /// has only just judged clear).
    pub relocate_speed_m_s: f64,
    /// Yaw rate while searching, rad/s.
    pub search_yaw_rate_rad_s: f64,
    /// How far to turn toward a left/right hint before a full turn, radians.
    pub hint_turn_rad: f64,
    /// How far to move toward an up/down hint before a full turn, metres.
    pub hint_vertical_m: f64,
    /// Give up a search after this long, seconds.
    pub search_timeout_s: f64,
    /// Tag unseen for this long while tracking: search again, seconds.
    pub lost_target_s: f64,
    /// IBVS error norm under which the tag counts as reached.
    pub converge_threshold: f64,
    /// How long the error must stay under the threshold, seconds.
    pub converge_hold_s: f64,
    /// Arming and OFFBOARD must succeed within this, seconds.
    pub arming_timeout_s: f64,
    /// Avoidance acts only while the tracked tag is farther than this, metres (nearer,
    /// the gate itself fills the view).
    pub avoid_beyond_tag_m: f64,
    /// A search that finds the tag keeps turning toward it until its centroid is within
    /// this of the image centre (normalized units; 0 tracks at first sight). Servoing on a
    /// tag first seen at the image edge slides the vehicle sideways, out of its own view.
    pub search_centre_xg: f64,
    /// With avoidance on and the tag farther than `avoid_beyond_tag_m`, the commanded
    /// horizontal motion stays within this angle of the camera's axis, radians, so that the
    /// depth network sees where the vehicle goes (π/2 leaves the servo's motion alone).
    pub motion_in_view_rad: f64,
    /// With avoidance on, an obstacle whose mask centroid was last seen within this
    /// fraction of the depth map's width from its left or right edge is taken to be still
    /// beside the vehicle, out of view: far servoing does not slide toward that side until
    /// the vehicle has flown `blind_side_m` forward (0 turns the rule off).
    pub blind_side_band: f64,
    /// How far forward the vehicle flies before an obstacle seen at the edge is behind it,
    /// metres.
    pub blind_side_m: f64,
    /// After a full turn that did not find the tag, fly this far forward (the turn ends
    /// facing the hinted side; the leg stops early at an obstacle ahead) and turn once more
    /// before giving up, metres (0: give up after one full turn).
    pub search_relocate_m: f64,
    /// How far the relocation leg turns away from an obstacle it meets before flying on,
    /// radians (at most two such turns; then the second full turn starts where it stands).
    pub search_sidestep_rad: f64,
    /// After a full turn that did not find the tag, with no square-on view of it to fly
    /// back to: when the obstacle memory holds something within its reach ahead of where
    /// the search began (up to 100° to the hinted side, 15° to the other; ±100° without a
    /// left or right hint), the nearest such thing may hide the tag, and the
    /// relocation leg flies this far square across the line to it instead (the side nearer
    /// the search's first heading, unless the memory holds something on that leg), and the
    /// second turn starts toward it, metres (0: the leg toward the hinted side always).
    pub search_look_around_m: f64,
    #[serde(default)]
    pub failsafe: FailsafeAction,
    /// The gates, in order.
    pub gates: Vec<GatePlan>,
}

impl Default for MissionParams {
    fn default() -> Self {
        MissionParams {
            takeoff_altitude_m: 1.0,
            vertical_speed_m_s: 0.4,
            pass_speed_m_s: 1.0,
            relocate_speed_m_s: 0.5,
            pass_climb_speed_m_s: 0.8,
            pass_centre_on_opening: true,
            search_yaw_rate_rad_s: 0.4,
            hint_turn_rad: std::f64::consts::FRAC_PI_2,
            hint_vertical_m: 0.5,
            search_timeout_s: 50.0,
            lost_target_s: 1.0,
            converge_threshold: 0.05,
            converge_hold_s: 1.0,
            arming_timeout_s: 10.0,
            avoid_beyond_tag_m: 1.6,
            search_centre_xg: 0.15,
            motion_in_view_rad: 0.35,
            blind_side_band: 0.2,
            blind_side_m: 1.5,
            search_relocate_m: 0.8,
            search_sidestep_rad: std::f64::consts::FRAC_PI_4,
            search_look_around_m: 1.2,
            failsafe: FailsafeAction::Land,
            gates: Vec::new(),
        }
    }
}

/// The vehicle as the autopilot reports it.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct VehicleState {
    pub armed: bool,
    /// PX4 is in OFFBOARD mode.
    pub offboard: bool,
    /// On the ground (landed state from EXTENDED_SYS_STATE).
    pub landed: bool,
    /// Height above the takeoff point, metres (up positive).
    pub altitude_m: f64,
    /// The estimated position and heading in the local frame, once PX4 reports them (the
    /// obstacle memory keeps its points there).
    #[serde(default)]
    pub pose: Option<crate::avoidance::LocalPose>,
}

/// One tag seen this frame, corners already normalized and de-rotated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagObservation {
    pub id: u32,
    pub corners: Corners,
}

/// What the mission asks of the vehicle link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum VehicleRequest {
    Arm,
    /// Switch to OFFBOARD (the link streams setpoints for more than 1 s first).
    StartOffboard,
    Land,
    /// Motors off at once (force disarm), whatever the vehicle is doing.
    Kill,
}

/// Operator commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OperatorCommand {
    /// Arm on the ground; the mission stays idle until `Start`.
    Arm,
    /// Arm, take off and fly the plan.
    Start,
    /// Stop the mission and land. Always accepted.
    Abort,
    /// Land now (same as abort, but the outcome says "landed on request").
    Land,
    /// The operator force-disarmed the vehicle (the runtime sends the disarm): the mission
    /// ends at once and commands nothing more. Always accepted.
    Kill,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum SearchPhase {
    /// Turning (or climbing, descending) toward the plan's hint.
    Hinted(SearchHint),
    /// A full turn in place (continuing the hinted turn, so it ends facing the hint).
    FullTurn,
    /// After a full turn without the tag, when the tag was seen nearly square on earlier in
    /// this approach: turning toward the point in front of it (`Mission::note_tag_fix`);
    /// the relocation leg then flies there. Without such a view, turning to the heading of
    /// the leg that looks past something near (`search_look_around_m`).
    TurnToFix,
    /// Flying for another view (an obstacle can hide the tag from where the first turn
    /// stood, or a manoeuvre carried the vehicle beside the gate, where its tag is seen
    /// edge on): back to where the tag was seen square on, up to 3 m, after `TurnToFix`; with
    /// no such view, `search_look_around_m` across the line to something near that may hide
    /// it (also after `TurnToFix`), or else `search_relocate_m` forward, toward the hinted
    /// side. With avoidance
    /// on, the leg flies only on depth maps captured since it began that decided nothing;
    /// an obstacle ahead turns it aside (`Sidestep`). `sidesteps`: the turns made so far.
    Relocate { sidesteps: u8 },
    /// The relocation leg met an obstacle: turning `search_sidestep_rad` away from it
    /// (`away` is `Left` or `Right`), then the leg starts again from there.
    Sidestep { away: SearchHint, sidesteps: u8 },
    /// The full turn again, from there.
    SecondTurn,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum PassPhase {
    Climb,
    /// At the pass altitude, in front of the opening (with avoidance on): centre on the
    /// opening the depth maps show, and, with the moving-obstacle rule, wait for it to be
    /// clear (see `[avoidance.motion] gate_wait_s`).
    Wait,
    Forward,
    Descend,
}

/// How a mission ended.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Outcome {
    Completed,
    Aborted,
    LandedOnRequest,
    Failsafe(String),
    /// The search gave up on a gate's tag (the mission's own failsafe).
    LostTarget(String),
    /// PX4 left OFFBOARD (pilot or autopilot failsafe); the mission stopped.
    Stopped(String),
    ArmingFailed(String),
    /// Force-disarmed by the operator.
    Killed,
    /// Something stood in a gate's opening for longer than the mission waits; it landed.
    GateBlocked(String),
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Outcome::Completed => f.write_str("completed"),
            Outcome::Aborted => f.write_str("aborted"),
            Outcome::LandedOnRequest => f.write_str("landed on request"),
            Outcome::Failsafe(r) | Outcome::LostTarget(r) => write!(f, "failsafe: {r}"),
            Outcome::Stopped(r) => write!(f, "stopped: {r}"),
            Outcome::ArmingFailed(r) => write!(f, "arming failed: {r}"),
            Outcome::Killed => f.write_str("killed (force disarm)"),
            Outcome::GateBlocked(r) => write!(f, "gate blocked: {r}"),
        }
    }
}

/// The state of the switching law.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum MissionState {
    Idle,
    Arming {
        since_s: f64,
    },
    Takeoff,
    Search {
        gate: usize,
        phase: SearchPhase,
        since_s: f64,
        progress: f64,
    },
    Track {
        gate: usize,
        last_seen_s: f64,
    },
    Avoid {
        gate: usize,
        manoeuvre: Manoeuvre,
    },
    Pass {
        gate: usize,
        phase: PassPhase,
        since_s: f64,
        start_altitude_m: f64,
    },
    /// Hovering after a failsafe with `FailsafeAction::Hold`.
    Hold {
        reason: String,
    },
    Land {
        outcome: Outcome,
    },
    /// PX4 left OFFBOARD: the mission sends nothing until restarted.
    Stopped {
        reason: String,
    },
    Done {
        outcome: Outcome,
    },
}

impl MissionState {
    /// Whether a step in this state reads the frame's tags: only searching and tracking do
    /// (every other leg flies on time, altitude or the avoidance manoeuvre), so a simulator
    /// may leave the other frames undrawn without changing the flight.
    pub fn reads_tags(&self) -> bool {
        matches!(self, MissionState::Search { .. } | MissionState::Track { .. })
    }

    /// A short name for displays and logs.
    pub fn name(&self) -> &'static str {
        match self {
            MissionState::Idle => "idle",
            MissionState::Arming { .. } => "arming",
            MissionState::Takeoff => "takeoff",
            MissionState::Search { .. } => "search",
            MissionState::Track { .. } => "track",
            MissionState::Avoid { .. } => "avoid",
            MissionState::Pass { phase: PassPhase::Climb, .. } => "pass-climb",
            MissionState::Pass { phase: PassPhase::Wait, .. } => "pass-wait",
            MissionState::Pass { phase: PassPhase::Forward, .. } => "pass-forward",
            MissionState::Pass { phase: PassPhase::Descend, .. } => "pass-descend",
            MissionState::Hold { .. } => "hold",
            MissionState::Land { .. } => "land",
            MissionState::Stopped { .. } => "stopped",
            MissionState::Done { .. } => "done",
        }
    }

    /// The gate being worked on, if any.
    pub fn gate(&self) -> Option<usize> {
        match self {
            MissionState::Search { gate, .. }
            | MissionState::Track { gate, .. }
            | MissionState::Avoid { gate, .. }
            | MissionState::Pass { gate, .. } => Some(*gate),
            _ => None,
        }
    }

    pub(crate) fn is_flying_offboard(&self) -> bool {
        matches!(
            self,
            MissionState::Takeoff
                | MissionState::Search { .. }
                | MissionState::Track { .. }
                | MissionState::Avoid { .. }
                | MissionState::Pass { .. }
                | MissionState::Hold { .. }
        )
    }
}

/// A line for the event log.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionEvent {
    pub time_s: f64,
    pub message: String,
}

/// What one step produced.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MissionOutput {
    /// The setpoint to stream; `None` when the mission does not command the vehicle.
    pub setpoint: Option<BodyVelocitySetpoint>,
    pub requests: Vec<VehicleRequest>,
    pub events: Vec<MissionEvent>,
    /// The servo step, when the target was tracked this frame.
    pub ibvs: Option<IbvsOutput>,
}

/// Inputs of one control step.
#[derive(Debug, Clone, Copy)]
pub struct StepInput<'a> {
    pub vehicle: VehicleState,
    /// Tags detected in this frame (any ids).
    pub tags: &'a [TagObservation],
    /// A depth result that arrived since the last step.
    pub obstacle: Option<&'a ObstacleReport>,
}
