//! The gate mission: a plan of tags to pass and the switching law that flies it.
//!
//! ```text
//! Idle ─start─▶ Arming ─armed+offboard─▶ Takeoff ─altitude─▶ Search(0)
//! Search(k) ─tag k seen─▶ Track(k) ─converged─▶ Pass(k): Climb ▶ Forward ▶ Descend
//!   Pass(k) ─▶ Search(k+1) … ─after the last gate─▶ Land ─landed─▶ Done
//! Track(k) ─obstacle decided─▶ Avoid(k) (LOCKED) ─manoeuvre done (UNLOCK)─▶ Search(k)
//! Track(k) ─tag lost─▶ Search(k) toward the side it was last seen
//! Search(k): turn toward the hint (left/right/up/down), then a full turn, then failsafe
//! any ─abort─▶ Land;  any flying ─PX4 left OFFBOARD─▶ Stopped (never fights the pilot)
//! ```
//!
//! The mission is a pure state machine: the caller gives it `now`, the vehicle state, this
//! frame's tag observations and the newest obstacle report; it returns a setpoint and the
//! requests it wants the vehicle link to send.

use crate::avoidance::{
    AvoidanceCommand, AvoidancePolicy, DecisionParams, LockState, Manoeuvre, ManoeuvreParams, ObstacleReport,
};
use crate::frames::BodyVelocitySetpoint;
use crate::ibvs::{ConvergenceMonitor, Corners, DesiredFeatures, IbvsController, IbvsError, IbvsOutput, IbvsParams};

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
    /// Where the tag is expected when the search starts.
    #[serde(default)]
    pub search: SearchHint,
}

impl GatePlan {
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

/// What to do on a failsafe.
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
    /// Forward speed through a gate, m/s.
    pub pass_speed_m_s: f64,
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
            pass_speed_m_s: 0.5,
            search_yaw_rate_rad_s: 0.4,
            hint_turn_rad: std::f64::consts::FRAC_PI_2,
            hint_vertical_m: 0.5,
            search_timeout_s: 40.0,
            lost_target_s: 1.0,
            converge_threshold: 0.05,
            converge_hold_s: 1.0,
            arming_timeout_s: 10.0,
            avoid_beyond_tag_m: 1.6,
            failsafe: FailsafeAction::Land,
            gates: Vec::new(),
        }
    }
}

/// The vehicle as the autopilot reports it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleState {
    pub armed: bool,
    /// PX4 is in OFFBOARD mode.
    pub offboard: bool,
    /// On the ground (landed state from EXTENDED_SYS_STATE).
    pub landed: bool,
    /// Height above the takeoff point, metres (up positive).
    pub altitude_m: f64,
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
    Hinted(SearchHint),
    FullTurn,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum PassPhase {
    Climb,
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
    /// PX4 left OFFBOARD (pilot or autopilot failsafe); the mission stopped.
    Stopped(String),
    ArmingFailed(String),
    /// Force-disarmed by the operator.
    Killed,
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Outcome::Completed => f.write_str("completed"),
            Outcome::Aborted => f.write_str("aborted"),
            Outcome::LandedOnRequest => f.write_str("landed on request"),
            Outcome::Failsafe(r) => write!(f, "failsafe: {r}"),
            Outcome::Stopped(r) => write!(f, "stopped: {r}"),
            Outcome::ArmingFailed(r) => write!(f, "arming failed: {r}"),
            Outcome::Killed => f.write_str("killed (force disarm)"),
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

    fn is_flying_offboard(&self) -> bool {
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

/// Why a command was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct Refused(pub String);

/// The mission: plan, parameters, state.
#[derive(Debug, Clone)]
pub struct Mission {
    params: MissionParams,
    controllers: Vec<IbvsController>,
    avoidance: AvoidancePolicy,
    avoidance_enabled: bool,
    state: MissionState,
    converge: ConvergenceMonitor,
    last_step_s: Option<f64>,
    pending: MissionOutput,
    /// Where the target was last seen in the image (xg), for re-acquisition.
    last_xg: Option<f64>,
}

impl Mission {
    /// Builds the mission. Fails only if a gate's goal is degenerate (checked config never is).
    pub fn new(
        params: MissionParams,
        ibvs: IbvsParams,
        decision: DecisionParams,
        manoeuvre: ManoeuvreParams,
        avoidance_enabled: bool,
    ) -> Result<Mission, IbvsError> {
        let controllers =
            params.gates.iter().map(|g| IbvsController::new(ibvs, g.desired())).collect::<Result<Vec<_>, _>>()?;
        Ok(Mission {
            converge: ConvergenceMonitor::new(params.converge_threshold, params.converge_hold_s),
            params,
            controllers,
            avoidance: AvoidancePolicy::new(decision, manoeuvre),
            avoidance_enabled,
            state: MissionState::Idle,
            last_step_s: None,
            pending: MissionOutput::default(),
            last_xg: None,
        })
    }

    pub fn state(&self) -> &MissionState {
        &self.state
    }

    pub fn params(&self) -> &MissionParams {
        &self.params
    }

    pub fn lock_state(&self) -> LockState {
        self.avoidance.lock_state()
    }

    /// The tag id currently targeted.
    pub fn target_id(&self) -> Option<u32> {
        self.state.gate().map(|g| self.params.gates[g].tag_id)
    }

    /// The outcome once the mission is over.
    pub fn outcome(&self) -> Option<&Outcome> {
        match &self.state {
            MissionState::Done { outcome } => Some(outcome),
            _ => None,
        }
    }

    fn event(&mut self, now_s: f64, message: String) {
        self.pending.events.push(MissionEvent { time_s: now_s, message });
    }

    fn transition(&mut self, now_s: f64, to: MissionState) {
        let msg = match &to {
            MissionState::Search { gate, phase, .. } => {
                format!("search for tag {} ({:?})", self.params.gates[*gate].tag_id, phase)
            }
            MissionState::Track { gate, .. } => {
                format!("tracking tag {}", self.params.gates[*gate].tag_id)
            }
            MissionState::Avoid { manoeuvre, .. } => format!("avoidance LOCKED: {manoeuvre:?}"),
            MissionState::Pass { gate, phase, .. } => {
                format!("gate {}/{}: {:?}", gate + 1, self.params.gates.len(), phase)
            }
            MissionState::Land { outcome } => format!("landing ({outcome})"),
            MissionState::Done { outcome } => format!("mission over: {outcome}"),
            MissionState::Stopped { reason } | MissionState::Hold { reason } => {
                format!("{}: {reason}", to.name())
            }
            other => other.name().to_string(),
        };
        self.event(now_s, msg);
        if let MissionState::Land { .. } = to {
            self.pending.requests.push(VehicleRequest::Land);
        }
        self.state = to;
    }

    /// Applies an operator command. Abort is always accepted.
    pub fn command(&mut self, now_s: f64, cmd: OperatorCommand) -> Result<(), Refused> {
        match cmd {
            OperatorCommand::Arm => match self.state {
                MissionState::Idle | MissionState::Done { .. } | MissionState::Stopped { .. } => {
                    self.pending.requests.push(VehicleRequest::Arm);
                    self.event(now_s, "arm requested (on the ground; start flies the plan)".into());
                    Ok(())
                }
                _ => Err(Refused(format!("a mission is already running (state {})", self.state.name()))),
            },
            OperatorCommand::Kill => {
                self.avoidance.reset();
                self.transition(now_s, MissionState::Done { outcome: Outcome::Killed });
                Ok(())
            }
            OperatorCommand::Start => match self.state {
                MissionState::Idle | MissionState::Done { .. } | MissionState::Stopped { .. } => {
                    if self.params.gates.is_empty() {
                        return Err(Refused("the plan has no gates".into()));
                    }
                    self.pending.requests.extend([VehicleRequest::Arm, VehicleRequest::StartOffboard]);
                    self.transition(now_s, MissionState::Arming { since_s: now_s });
                    Ok(())
                }
                _ => Err(Refused(format!("a mission is already running (state {})", self.state.name()))),
            },
            OperatorCommand::Abort | OperatorCommand::Land => {
                let outcome = if cmd == OperatorCommand::Abort { Outcome::Aborted } else { Outcome::LandedOnRequest };
                match self.state {
                    MissionState::Land { .. } => Ok(()),
                    MissionState::Idle | MissionState::Done { .. } if cmd == OperatorCommand::Abort => Ok(()),
                    MissionState::Idle | MissionState::Done { .. } => Err(Refused("not flying".into())),
                    MissionState::Arming { .. } => {
                        // Not airborne yet: land is the safe request (PX4 disarms on the ground).
                        self.transition(now_s, MissionState::Land { outcome });
                        Ok(())
                    }
                    _ => {
                        self.avoidance.reset();
                        self.transition(now_s, MissionState::Land { outcome });
                        Ok(())
                    }
                }
            }
        }
    }

    /// A failsafe raised by the runtime (camera stalled, depth stalled, link lost…).
    pub fn failsafe(&mut self, now_s: f64, reason: &str) {
        if !self.state.is_flying_offboard() || matches!(self.state, MissionState::Hold { .. }) {
            return;
        }
        self.avoidance.reset();
        match self.params.failsafe {
            FailsafeAction::Land => {
                self.transition(now_s, MissionState::Land { outcome: Outcome::Failsafe(reason.into()) })
            }
            FailsafeAction::Hold => self.transition(now_s, MissionState::Hold { reason: reason.into() }),
        }
    }

    /// One control step at frame rate.
    pub fn step(&mut self, now_s: f64, input: &StepInput) -> MissionOutput {
        let dt = self.last_step_s.map_or(0.0, |t| (now_s - t).max(0.0));
        self.last_step_s = Some(now_s);
        let v = input.vehicle;

        if self.state.is_flying_offboard() && !v.offboard {
            self.avoidance.reset();
            let reason = "PX4 left OFFBOARD (pilot or autopilot took over)".to_string();
            self.transition(now_s, MissionState::Stopped { reason });
        }

        let setpoint = match self.state.clone() {
            MissionState::Idle | MissionState::Stopped { .. } | MissionState::Done { .. } => None,
            MissionState::Arming { since_s } => {
                if v.armed && v.offboard {
                    self.transition(now_s, MissionState::Takeoff);
                    Some(self.climb())
                } else if now_s - since_s > self.params.arming_timeout_s {
                    let why = if v.armed { "OFFBOARD not entered" } else { "vehicle did not arm" };
                    self.transition(now_s, MissionState::Done { outcome: Outcome::ArmingFailed(why.into()) });
                    None
                } else {
                    Some(BodyVelocitySetpoint::HOLD)
                }
            }
            MissionState::Takeoff => {
                if v.altitude_m >= self.params.takeoff_altitude_m - 0.05 {
                    self.start_search(now_s, 0);
                    Some(BodyVelocitySetpoint::HOLD)
                } else {
                    Some(self.climb())
                }
            }
            MissionState::Search { gate, phase, since_s, progress } => {
                Some(self.search(now_s, dt, input, gate, phase, since_s, progress))
            }
            MissionState::Track { gate, last_seen_s } => Some(self.track(now_s, input, gate, last_seen_s)),
            MissionState::Avoid { gate, .. } => {
                if let Some(report) = input.obstacle {
                    // Locked: the policy counts and ignores it.
                    self.avoidance.on_report(now_s, report);
                }
                Some(self.avoid(now_s, gate))
            }
            MissionState::Pass { gate, phase, since_s, start_altitude_m } => {
                Some(self.pass(now_s, v, gate, phase, since_s, start_altitude_m))
            }
            MissionState::Hold { .. } => Some(BodyVelocitySetpoint::HOLD),
            MissionState::Land { outcome } => {
                if v.landed || !v.armed {
                    self.transition(now_s, MissionState::Done { outcome });
                }
                None
            }
        };
        let mut out = std::mem::take(&mut self.pending);
        out.setpoint = setpoint;
        out
    }

    fn climb(&self) -> BodyVelocitySetpoint {
        BodyVelocitySetpoint { down_m_s: -self.params.vertical_speed_m_s, ..BodyVelocitySetpoint::HOLD }
    }

    fn start_search(&mut self, now_s: f64, gate: usize) {
        let hint = self.params.gates[gate].search;
        self.start_search_with(now_s, gate, hint);
    }

    fn start_search_with(&mut self, now_s: f64, gate: usize, hint: SearchHint) {
        let phase = if hint == SearchHint::Unknown { SearchPhase::FullTurn } else { SearchPhase::Hinted(hint) };
        self.converge.reset();
        self.transition(now_s, MissionState::Search { gate, phase, since_s: now_s, progress: 0.0 });
    }

    fn visible<'a>(&self, gate: usize, input: &StepInput<'a>) -> Option<&'a TagObservation> {
        let id = self.params.gates[gate].tag_id;
        input.tags.iter().find(|t| t.id == id)
    }

    #[allow(clippy::too_many_arguments)]
    fn search(
        &mut self,
        now_s: f64,
        dt: f64,
        input: &StepInput,
        gate: usize,
        phase: SearchPhase,
        since_s: f64,
        progress: f64,
    ) -> BodyVelocitySetpoint {
        if self.visible(gate, input).is_some() {
            self.transition(now_s, MissionState::Track { gate, last_seen_s: now_s });
            return self.track(now_s, input, gate, now_s);
        }
        if now_s - since_s > self.params.search_timeout_s {
            let reason = format!(
                "tag {} not found within {:.0} s",
                self.params.gates[gate].tag_id, self.params.search_timeout_s
            );
            self.failsafe(now_s, &reason);
            return BodyVelocitySetpoint::HOLD;
        }
        let p = &self.params;
        let (sp, step, limit) = match phase {
            SearchPhase::Hinted(SearchHint::Left) => {
                (yaw(-p.search_yaw_rate_rad_s), p.search_yaw_rate_rad_s * dt, p.hint_turn_rad)
            }
            SearchPhase::Hinted(SearchHint::Right) => {
                (yaw(p.search_yaw_rate_rad_s), p.search_yaw_rate_rad_s * dt, p.hint_turn_rad)
            }
            SearchPhase::Hinted(SearchHint::Up) => {
                (vertical(-p.vertical_speed_m_s), p.vertical_speed_m_s * dt, p.hint_vertical_m)
            }
            SearchPhase::Hinted(SearchHint::Down) => {
                (vertical(p.vertical_speed_m_s), p.vertical_speed_m_s * dt, p.hint_vertical_m)
            }
            SearchPhase::Hinted(SearchHint::Unknown) | SearchPhase::FullTurn => {
                // Keep turning the way the hint pointed, so the full turn continues it.
                let dir = if self.params.gates[gate].search == SearchHint::Left { -1.0 } else { 1.0 };
                (yaw(dir * p.search_yaw_rate_rad_s), p.search_yaw_rate_rad_s * dt, std::f64::consts::TAU)
            }
        };
        let progress = progress + step;
        if progress >= limit {
            if phase == SearchPhase::FullTurn {
                let reason = format!("tag {} not found after a full turn", self.params.gates[gate].tag_id);
                self.failsafe(now_s, &reason);
                return BodyVelocitySetpoint::HOLD;
            }
            self.transition(now_s, MissionState::Search { gate, phase: SearchPhase::FullTurn, since_s, progress: 0.0 });
        } else {
            self.state = MissionState::Search { gate, phase, since_s, progress };
        }
        sp
    }

    fn track(&mut self, now_s: f64, input: &StepInput, gate: usize, last_seen_s: f64) -> BodyVelocitySetpoint {
        let servo = self.visible(gate, input).and_then(|t| self.controllers[gate].step(&t.corners).ok());
        let Some(servo) = servo else {
            if now_s - last_seen_s > self.params.lost_target_s {
                let hint = match self.last_xg {
                    Some(x) if x < 0.0 => SearchHint::Left,
                    Some(_) => SearchHint::Right,
                    None => self.params.gates[gate].search,
                };
                self.event(now_s, format!("lost tag {}", self.params.gates[gate].tag_id));
                self.start_search_with(now_s, gate, hint);
            }
            return BodyVelocitySetpoint::HOLD;
        };
        self.last_xg = Some(servo.features.xg);
        self.state = MissionState::Track { gate, last_seen_s: now_s };
        self.pending.ibvs = Some(servo);

        // Avoidance first: a decided obstacle preempts the servo.
        let far_enough = servo.features.q[2] > self.params.avoid_beyond_tag_m;
        if self.avoidance_enabled
            && far_enough
            && let Some(report) = input.obstacle
            && let Some(manoeuvre) = self.avoidance.on_report(now_s, report)
        {
            self.event(now_s, format!("obstacle {}: {:?}", report.side, manoeuvre));
            self.transition(now_s, MissionState::Avoid { gate, manoeuvre });
            return self.avoid(now_s, gate);
        }

        if self.converge.update(now_s, servo.error_norm) {
            let start_altitude_m = input.vehicle.altitude_m;
            self.converge.reset();
            self.transition(
                now_s,
                MissionState::Pass { gate, phase: PassPhase::Climb, since_s: now_s, start_altitude_m },
            );
            return self.pass(now_s, input.vehicle, gate, PassPhase::Climb, now_s, start_altitude_m);
        }
        servo.twist.into()
    }

    fn avoid(&mut self, now_s: f64, gate: usize) -> BodyVelocitySetpoint {
        match self.avoidance.command(now_s) {
            AvoidanceCommand::Manoeuvre { setpoint, .. } => setpoint,
            AvoidanceCommand::Completed { manoeuvre } => {
                self.event(now_s, "avoidance UNLOCKED".into());
                // The tag is now on the side we turned away from.
                let hint = match manoeuvre {
                    Manoeuvre::TurnRightThenForward => SearchHint::Left,
                    Manoeuvre::TurnLeftThenForward => SearchHint::Right,
                    Manoeuvre::Hold => self.params.gates[gate].search,
                };
                self.start_search_with(now_s, gate, hint);
                BodyVelocitySetpoint::HOLD
            }
            AvoidanceCommand::Free => {
                self.start_search(now_s, gate);
                BodyVelocitySetpoint::HOLD
            }
        }
    }

    fn pass(
        &mut self,
        now_s: f64,
        v: VehicleState,
        gate: usize,
        phase: PassPhase,
        since_s: f64,
        start_altitude_m: f64,
    ) -> BodyVelocitySetpoint {
        let g = &self.params.gates[gate];
        let (climb, distance) = (g.climb_m, g.pass_distance_m);
        let p = &self.params;
        let elapsed = now_s - since_s;
        // Vertical legs end on altitude, with a time cap in case the estimate stalls.
        let vertical_cap_s = 3.0 * climb / p.vertical_speed_m_s + 1.0;
        let next = match phase {
            PassPhase::Climb
                if climb <= 0.0 || v.altitude_m >= start_altitude_m + climb || elapsed > vertical_cap_s =>
            {
                Some(PassPhase::Forward)
            }
            PassPhase::Forward if elapsed >= distance / p.pass_speed_m_s => Some(PassPhase::Descend),
            PassPhase::Descend if climb <= 0.0 || v.altitude_m <= start_altitude_m || elapsed > vertical_cap_s => {
                if gate + 1 < self.params.gates.len() {
                    self.start_search(now_s, gate + 1);
                } else {
                    self.transition(now_s, MissionState::Land { outcome: Outcome::Completed });
                }
                return BodyVelocitySetpoint::HOLD;
            }
            _ => None,
        };
        let phase = match next {
            Some(n) => {
                self.transition(now_s, MissionState::Pass { gate, phase: n, since_s: now_s, start_altitude_m });
                n
            }
            None => phase,
        };
        let p = &self.params;
        match phase {
            PassPhase::Climb => vertical(-p.vertical_speed_m_s),
            PassPhase::Forward => BodyVelocitySetpoint { forward_m_s: p.pass_speed_m_s, ..BodyVelocitySetpoint::HOLD },
            PassPhase::Descend => vertical(p.vertical_speed_m_s),
        }
    }
}

fn yaw(rate: f64) -> BodyVelocitySetpoint {
    BodyVelocitySetpoint { yaw_rate_rad_s: rate, ..BodyVelocitySetpoint::HOLD }
}

fn vertical(down_m_s: f64) -> BodyVelocitySetpoint {
    BodyVelocitySetpoint { down_m_s, ..BodyVelocitySetpoint::HOLD }
}

#[cfg(test)]
mod tests;
