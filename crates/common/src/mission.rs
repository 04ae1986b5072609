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
    AvoidancePolicy, DecisionParams, LockState, ManoeuvreParams, MemoryParams, Motion, MotionParams, ObstacleReport,
};
use crate::frames::BodyVelocitySetpoint;
use crate::ibvs::{ConvergenceMonitor, IbvsController, IbvsError, IbvsParams, YawFilter};

pub use types::*;

/// Why a command was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct Refused(pub String);

/// The mission: plan, parameters, state.
#[derive(Debug, Clone)]
pub struct Mission {
    params: MissionParams,
    controllers: Vec<IbvsController>,
    /// Smooths the tracked tag's yaw feature (restarts by itself between sightings).
    yaw_filter: YawFilter,
    avoidance: AvoidancePolicy,
    avoidance_enabled: bool,
    state: MissionState,
    converge: ConvergenceMonitor,
    last_step_s: Option<f64>,
    pending: MissionOutput,
    /// Where the target was last seen in the image (xg), for re-acquisition.
    last_xg: Option<f64>,
    /// A landing asked for during a pass's forward leg, put off until the leg has carried
    /// the vehicle through the gate: landing in the opening would put it on the gate's
    /// panel.
    land_after_pass: Option<Outcome>,
    /// Obstacles last seen at an edge of the depth map, dead-reckoned (at most one a side).
    blind_sides: Vec<BlindSide>,
    /// The last step's setpoint (what the vehicle flies until the next).
    last_setpoint: Option<BodyVelocitySetpoint>,
    /// The search's relocation leg in progress (`SearchPhase::Relocate`).
    relocation: RelocationLeg,
    /// Which way the search in progress turns: -1 left, +1 right (its hint's way, so the
    /// full turn continues the hinted one).
    search_dir: f64,
    /// The estimated heading when the search in progress began, rad: the course goes on
    /// roughly that way, and a look past something near goes to the side nearer it.
    search_heading: Option<f64>,
    /// The turn the relocation leg makes first toward where the tag was last seen square on
    /// (`tag_fix`), or to the heading that looks past something near: `Left` or `Right`, rad.
    turn_to_fix: (SearchHint, f64),
    /// The turn a sidestep of the relocation leg makes, rad (`search_sidestep_rad`, or more
    /// where the memory shows that heading's leg blocked and a wider one clear).
    sidestep_rad: f64,
    /// The length of the next relocation leg, m.
    relocate_m: f64,
    /// The point in front of a tracked tag, on its axis at `z*`, from the last view of it
    /// taken nearly square on (local frame): a failed search flies back there.
    tag_fix: Option<TagFix>,
    /// The estimated pose of the last step (`VehicleState::pose`), when the link gives one.
    pose: Option<crate::avoidance::LocalPose>,
    /// Gates the mission believes it flew through: each pass whose forward leg ran to its
    /// end (the switching law's own belief; the simulator's truth may disagree).
    gates_flown: usize,
    /// Time spent yielding to movers and waiting for a gate's opening to clear, s.
    yield_time_s: f64,
    /// The last map the gate check read (its frame time) and how many clear maps in a row
    /// it has seen.
    opening_seen: Option<(f64, u32)>,
    /// How far ahead the gate check last saw something, m (the waiting vehicle keeps its
    /// distance from it: hovering on the estimate drifts).
    opening_ahead_m: Option<f64>,
    /// The last gate opening a depth map showed in a pass.
    last_opening: Option<legs::OpeningFix>,
    /// Where the pass's climb began (its start time, and the estimated pose then): the
    /// distance to the gate's plane is z* less what has been flown since.
    pass_origin: Option<(f64, Option<crate::avoidance::LocalPose>)>,
    /// Whether the near guard changed the last setpoint (its event is said once a spell).
    guarding: bool,
    /// When the takeoff ended: maps captured before it are not remembered (low over the
    /// floor, the floor just ahead reads as an obstacle a few decimetres away).
    airborne_since_s: Option<f64>,
}

/// A relocation leg: when it began, and whether a depth map captured since then has
/// decided nothing ahead (with avoidance on, the leg flies only then: a map from before a
/// turn judged another direction).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct RelocationLeg {
    since_s: f64,
    clear_ahead: bool,
    /// How far it flies, m.
    length_m: f64,
}

/// An obstacle last seen at the left or right edge of the depth map: as the vehicle flies
/// on it passes beside it, out of the camera's (and the network's) view, where a servo
/// sliding sideways would meet it. Its bearing and the distance still to fly are
/// dead-reckoned from the setpoints.
#[derive(Debug, Clone, Copy, PartialEq)]
struct BlindSide {
    /// Bearing from the camera's axis, rad (negative: left), as last seen, less the turns since.
    bearing_rad: f64,
    /// Forward flight still needed before it is behind, m.
    forward_left_m: f64,
    seen_s: f64,
}

/// Set pixels (share of the analysed map) that count as a sighting at the edge.
const BLIND_SIDE_MIN_WHITE: f64 = 0.01;
/// A blind side is forgotten after this long whatever was flown, s (a servo that barely
/// moves forward must not be held off its lateral error for ever).
const BLIND_SIDE_MAX_S: f64 = 10.0;
/// A servo does not slide toward something remembered this much beyond the corridor's half
/// width beside it, m.
const MEMORY_SIDE_MARGIN_M: f64 = 0.2;
/// Past this bearing an obstacle is behind the vehicle, rad.
const BLIND_SIDE_BEHIND_RAD: f64 = 2.0;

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
            yaw_filter: YawFilter::new(ibvs.yaw_filter_s),
            avoidance: AvoidancePolicy::new(decision, manoeuvre),
            avoidance_enabled,
            state: MissionState::Idle,
            last_step_s: None,
            pending: MissionOutput::default(),
            last_xg: None,
            land_after_pass: None,
            blind_sides: Vec::new(),
            last_setpoint: None,
            relocation: RelocationLeg::default(),
            search_dir: 1.0,
            search_heading: None,
            turn_to_fix: (SearchHint::Unknown, 0.0),
            sidestep_rad: 0.0,
            relocate_m: 0.0,
            tag_fix: None,
            pose: None,
            gates_flown: 0,
            yield_time_s: 0.0,
            opening_seen: None,
            opening_ahead_m: None,
            last_opening: None,
            pass_origin: None,
            guarding: false,
            airborne_since_s: None,
        })
    }

    /// Watches for moving obstacles with `params` (`[avoidance.motion]`; without it, the
    /// paper's static rule alone).
    pub fn with_motion(mut self, params: MotionParams) -> Mission {
        self.avoidance = self.avoidance.with_motion(params);
        self
    }

    /// Remembers what the depth maps showed (`[avoidance.memory]`), so that manoeuvres and
    /// servos do not move into what has left the view.
    pub fn with_memory(mut self, params: MemoryParams) -> Mission {
        self.avoidance = self.avoidance.with_memory(params);
        self
    }

    /// The moving-obstacle rule is on (avoidance on, and `[avoidance.motion] enabled`).
    pub fn motion_enabled(&self) -> bool {
        self.avoidance_enabled && self.avoidance.motion_params().enabled
    }

    /// The moving-obstacle watch's verdict on the last depth report.
    pub fn motion(&self) -> Motion {
        self.avoidance.motion()
    }

    /// Time spent yielding to movers and waiting for a gate's opening to clear, s.
    pub fn yield_time_s(&self) -> f64 {
        self.yield_time_s
    }

    /// Whether the mission is yielding now (to a mover, or at a blocked gate).
    pub fn is_yielding(&self) -> bool {
        matches!(
            self.state,
            MissionState::Avoid { manoeuvre: crate::avoidance::Manoeuvre::Yield, .. }
                | MissionState::Pass { phase: PassPhase::Wait, .. }
        )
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
        if !matches!(to, MissionState::Pass { .. }) {
            self.land_after_pass = None;
        }
        self.state = to;
    }

    /// Lands now, or, in a pass's forward leg or descent, once the descent is over (the
    /// vehicle is then past the gate's panel and at rest). True unless a landing was
    /// already put off.
    fn land_clear_of_gates(&mut self, now_s: f64, outcome: Outcome) -> bool {
        if let MissionState::Pass { phase: phase @ (PassPhase::Forward | PassPhase::Descend), since_s, gate, .. } =
            self.state
        {
            if self.land_after_pass.is_some() {
                return false;
            }
            let g = &self.params.gates[gate];
            let when = match phase {
                PassPhase::Forward => {
                    let left = (g.pass_distance_m / self.params.pass_speed_m_s - (now_s - since_s)).max(0.0);
                    format!("the forward leg ends in {left:.1} s, then the descent")
                }
                _ => "after the descent".to_string(),
            };
            self.event(now_s, format!("{outcome}: landing once through gate {} ({when})", gate + 1));
            self.land_after_pass = Some(outcome);
            return true;
        }
        self.transition(now_s, MissionState::Land { outcome });
        true
    }

    /// Gates the mission believes it flew through (each pass's forward leg run to its end).
    pub fn gates_flown(&self) -> usize {
        self.gates_flown
    }

    /// The landing put off by [`Mission::land_clear_of_gates`], if any.
    pub fn landing_put_off(&self) -> Option<&Outcome> {
        self.land_after_pass.as_ref()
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
                    self.gates_flown = 0;
                    self.airborne_since_s = None;
                    self.transition(now_s, MissionState::Arming { since_s: now_s });
                    Ok(())
                }
                _ => Err(Refused(format!("a mission is already running (state {})", self.state.name()))),
            },
            OperatorCommand::Abort | OperatorCommand::Land => {
                let outcome = if cmd == OperatorCommand::Abort { Outcome::Aborted } else { Outcome::LandedOnRequest };
                match self.state {
                    MissionState::Land { .. } => Ok(()),
                    // The pilot (or PX4's own failsafe) has the vehicle: nothing is sent.
                    MissionState::Stopped { .. } => {
                        self.transition(now_s, MissionState::Done { outcome });
                        Ok(())
                    }
                    MissionState::Idle | MissionState::Done { .. } if cmd == OperatorCommand::Abort => Ok(()),
                    MissionState::Idle | MissionState::Done { .. } => Err(Refused("not flying".into())),
                    MissionState::Arming { .. } => {
                        // Not airborne yet: land is the safe request (PX4 disarms on the ground).
                        self.transition(now_s, MissionState::Land { outcome });
                        Ok(())
                    }
                    _ => {
                        self.avoidance.reset();
                        self.land_clear_of_gates(now_s, outcome);
                        Ok(())
                    }
                }
            }
        }
    }

    /// A failsafe the supervisor's table decided (camera stalled, heartbeat lost, …). True
    /// if the mission took it: it was flying and now holds, lands (or lands once through
    /// the gate it is passing), or is killed. A hold is taken only from flight, never from
    /// a hold; a landing also from a hold; a kill from anything armed.
    pub fn failsafe(&mut self, now_s: f64, action: SafetyAction, reason: &str) -> bool {
        self.failsafe_because(now_s, action, reason, Outcome::Failsafe(reason.into()))
    }

    fn failsafe_because(&mut self, now_s: f64, action: SafetyAction, reason: &str, outcome: Outcome) -> bool {
        use SafetyAction as Action;
        let holding = matches!(self.state, MissionState::Hold { .. });
        let flying = self.state.is_flying_offboard();
        match action {
            Action::Hold if flying && !holding => {
                self.avoidance.reset();
                self.transition(now_s, MissionState::Hold { reason: reason.into() });
                true
            }
            Action::Land if flying => {
                self.avoidance.reset();
                self.land_clear_of_gates(now_s, outcome)
            }
            Action::Kill if flying || matches!(self.state, MissionState::Land { .. }) => {
                self.avoidance.reset();
                self.pending.requests.push(VehicleRequest::Kill);
                self.transition(now_s, MissionState::Done { outcome });
                true
            }
            _ => false,
        }
    }

    /// The search gave up on a tag: the mission's own failsafe, `mission.failsafe`'s action.
    fn lost_tag(&mut self, now_s: f64, reason: &str) {
        self.failsafe_because(now_s, self.params.failsafe.into(), reason, Outcome::LostTarget(reason.into()));
    }

    /// One control step at frame rate.
    pub fn step(&mut self, now_s: f64, input: &StepInput) -> MissionOutput {
        let dt = self.last_step_s.map_or(0.0, |t| (now_s - t).max(0.0));
        self.last_step_s = Some(now_s);
        let v = input.vehicle;
        self.watch_blind_sides(now_s, dt, input.obstacle);
        if let Some(pose) = v.pose {
            self.avoidance.track_pose(now_s, pose);
        }
        self.pose = v.pose;
        let airborne = self.airborne_since_s;
        if let Some(report) =
            input.obstacle.filter(|r| self.avoidance_enabled && airborne.is_some_and(|t| r.frame_time_s >= t))
        {
            self.avoidance.remember(report);
        }
        if self.is_yielding() {
            self.yield_time_s += dt;
        }
        let own = self.last_setpoint.unwrap_or(BodyVelocitySetpoint::HOLD);
        self.avoidance.set_own_motion(own.forward_m_s, own.yaw_rate_rad_s);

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
                    self.airborne_since_s = Some(now_s);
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
                // Locked: the policy counts and ignores a report, unless it shows an
                // obstacle ahead of a forward leg, which then stops.
                if let Some(report) = input.obstacle
                    && let Some(manoeuvre) = self.avoidance.on_report(now_s, report)
                {
                    let why = match manoeuvre {
                        crate::avoidance::Manoeuvre::Yield => format!("a mover ({:?})", self.avoidance.motion()),
                        _ => format!("obstacle {} ahead of the forward leg", report.side),
                    };
                    self.event(now_s, format!("{why}: {manoeuvre:?}"));
                    self.transition(now_s, MissionState::Avoid { gate, manoeuvre });
                }
                Some(self.avoid(now_s, gate))
            }
            MissionState::Pass { gate, phase, since_s, start_altitude_m } => {
                Some(self.pass(now_s, input, gate, phase, since_s, start_altitude_m))
            }
            MissionState::Hold { .. } => Some(BodyVelocitySetpoint::HOLD),
            MissionState::Land { outcome } => {
                if v.landed || !v.armed {
                    self.transition(now_s, MissionState::Done { outcome });
                }
                None
            }
        };
        if let Some(note) = self.avoidance.take_memory_note() {
            self.event(now_s, note);
        }
        let setpoint = setpoint.map(|sp| self.guard_near(now_s, sp));
        let mut out = std::mem::take(&mut self.pending);
        out.setpoint = setpoint;
        self.last_setpoint = setpoint;
        out
    }

    /// Moves the blind sides by the last setpoint, forgets those behind, and notes an
    /// obstacle now seen at an edge of the depth map.
    fn watch_blind_sides(&mut self, now_s: f64, dt: f64, obstacle: Option<&ObstacleReport>) {
        let sp = self.last_setpoint.unwrap_or(BodyVelocitySetpoint::HOLD);
        for b in &mut self.blind_sides {
            b.forward_left_m -= sp.forward_m_s.max(0.0) * dt;
            b.bearing_rad -= sp.yaw_rate_rad_s * dt;
        }
        self.blind_sides.retain(|b| {
            b.forward_left_m > 0.0 && b.bearing_rad.abs() < BLIND_SIDE_BEHIND_RAD && now_s - b.seen_s < BLIND_SIDE_MAX_S
        });
        let (band, distance) = (self.params.blind_side_band, self.params.blind_side_m);
        let Some(a) = obstacle.filter(|_| self.avoidance_enabled && band > 0.0 && distance > 0.0).map(|r| &r.analysis)
        else {
            return;
        };
        let Some((u, _)) = a.centroid_px.filter(|_| a.width > 0 && a.white_fraction >= BLIND_SIDE_MIN_WHITE) else {
            return;
        };
        let f = u / a.width as f64;
        if f >= band && f <= 1.0 - band {
            return;
        }
        let b = BlindSide {
            bearing_rad: self.avoidance.memory().params().bearing_of(f),
            forward_left_m: distance,
            seen_s: now_s,
        };
        let left = b.bearing_rad < 0.0;
        match self.blind_sides.iter_mut().find(|o| (o.bearing_rad < 0.0) == left) {
            Some(old) => *old = b,
            None => {
                let side = if left { "left" } else { "right" };
                self.event(now_s, format!("obstacle at the {side} edge: no sliding {side} for {distance:.1} m"));
                self.blind_sides.push(b);
            }
        }
    }

    /// The near guard ([`crate::avoidance::ObstacleMemory::guard`]) on the setpoint of a
    /// search, a servo or a manoeuvre: flown on the estimate, each drifts, and a post just
    /// out of view is where the drift ends. A gate's pass is left alone: it flies between
    /// the posts of the frame on purpose.
    fn guard_near(&mut self, now_s: f64, sp: BodyVelocitySetpoint) -> BodyVelocitySetpoint {
        let guarded =
            matches!(self.state, MissionState::Search { .. } | MissionState::Track { .. } | MissionState::Avoid { .. });
        let near = if self.avoidance_enabled && guarded {
            let (forward_m_s, right_m_s, near) = self.avoidance.memory().guard(sp.forward_m_s, sp.right_m_s);
            near.map(|n| (n, BodyVelocitySetpoint { forward_m_s, right_m_s, ..sp }))
        } else {
            None
        };
        let Some(((d, bearing), out)) = near else {
            self.guarding = false;
            return sp;
        };
        if !self.guarding {
            let deg = bearing.to_degrees();
            self.event(now_s, format!("guard: something {d:.2} m away at {deg:.0}°: not closing on it"));
        }
        self.guarding = true;
        out
    }

    /// Keeps a servo setpoint from sliding toward an obstacle beside the vehicle.
    /// Remembered obstacles beside it count too ([`crate::avoidance::ObstacleMemory`]).
    fn guard_blind_sides(&self, sp: &mut BodyVelocitySetpoint) {
        for b in &self.blind_sides {
            sp.right_m_s = if b.bearing_rad < 0.0 { sp.right_m_s.max(0.0) } else { sp.right_m_s.min(0.0) };
        }
        let memory = self.avoidance.memory();
        let room = memory.params().half_width_m + MEMORY_SIDE_MARGIN_M;
        if memory.beside(true, room) {
            sp.right_m_s = sp.right_m_s.min(0.0);
        }
        if memory.beside(false, room) {
            sp.right_m_s = sp.right_m_s.max(0.0);
        }
    }
}

mod legs;
mod search;
use search::TagFix;
mod types;

#[cfg(test)]
mod tests;
