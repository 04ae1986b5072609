//! The decision half of avoidance: the manoeuvres and the LOCK/UNLOCK rule that runs each
//! to completion (with the forward leg's look ahead and the escape from CENTER).

use super::{
    DecisionParams, LocalPose, MemoryParams, Motion, MotionParams, MotionWatch, ObstacleMemory, ObstacleReport,
    ObstacleSide, PersistenceFilter,
};
use crate::frames::BodyVelocitySetpoint;

/// How far either side of a forward leg's track a remembered point is what the leg flies
/// past, m (the turn puts the obstacle beside the track, up to about a metre off it).
pub const LEG_BAND_M: f64 = 1.0;

/// Manoeuvre parameters (`[avoidance.manoeuvre]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ManoeuvreParams {
    /// Yaw rate of the turn away from the obstacle, rad/s (> 0).
    pub turn_rate_rad_s: f64,
    /// Duration of the turn, s.
    pub turn_s: f64,
    /// Forward speed after the turn, m/s.
    pub forward_m_s: f64,
    /// Duration of the forward leg, s.
    pub forward_s: f64,
    /// Duration of the hold for CENTER (and of a back-off), s.
    pub hold_s: f64,
    /// Sideways speed of a forward leg away from an obstacle reported beside it, m/s (0:
    /// the leg flies straight whatever it sees).
    pub sidestep_m_s: f64,
    /// A CENTER report stops a forward leg only when its mask is at least this white
    /// fraction: the obstacle is near (a far one in the centre band is what the leg flies
    /// past), [0, 1].
    pub leg_stop_white_fraction: f64,
    /// A turn's forward leg ends early once everything the memory holds beside its track
    /// (within [`LEG_BAND_M`] across it) is at least this far behind the vehicle's beam, m:
    /// the leg is past what it turned away from (0: off, the leg runs `forward_s`). A leg
    /// whose memory never held anything there runs `forward_s`.
    pub leg_past_m: f64,
}

impl Default for ManoeuvreParams {
    fn default() -> Self {
        ManoeuvreParams {
            turn_rate_rad_s: 0.5,
            turn_s: 1.0,
            forward_m_s: 0.4,
            forward_s: 4.0,
            hold_s: 1.5,
            sidestep_m_s: 0.2,
            leg_stop_white_fraction: 0.3,
            leg_past_m: 0.3,
        }
    }
}

/// The avoidance manoeuvres.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Manoeuvre {
    /// Obstacle on the left: turn right, then fly forward.
    TurnRightThenForward,
    /// Obstacle on the right: turn left, then fly forward.
    TurnLeftThenForward,
    /// Obstacle ahead or too close: hold position.
    Hold,
    /// Obstacle ahead of a turn's forward leg: back along the leg (the way just flown,
    /// known to be clear) for the CENTER hold's time, at the leg's speed.
    BackOff,
    /// Something moves toward the line of flight, or comes at the vehicle (see
    /// [`MotionWatch`]): hold position (or retreat from what comes at it) and let it pass.
    /// It ends when the maps show nothing moving toward the line, not after a set time.
    Yield,
}

impl Manoeuvre {
    pub fn for_side(side: ObstacleSide) -> Option<Manoeuvre> {
        match side {
            ObstacleSide::Clear => None,
            ObstacleSide::Left => Some(Manoeuvre::TurnRightThenForward),
            ObstacleSide::Right => Some(Manoeuvre::TurnLeftThenForward),
            ObstacleSide::Center => Some(Manoeuvre::Hold),
        }
    }

    pub fn duration_s(&self, p: &ManoeuvreParams) -> f64 {
        match self {
            Manoeuvre::Hold | Manoeuvre::BackOff => p.hold_s,
            // Ended by the watch ([`AvoidancePolicy::command`]) or its own time limit.
            Manoeuvre::Yield => f64::INFINITY,
            _ => p.turn_s + p.forward_s,
        }
    }

    /// The setpoint `elapsed_s` into the manoeuvre.
    pub fn setpoint(&self, elapsed_s: f64, p: &ManoeuvreParams) -> BodyVelocitySetpoint {
        let turn_sign = match self {
            Manoeuvre::TurnRightThenForward => 1.0,
            Manoeuvre::TurnLeftThenForward => -1.0,
            Manoeuvre::Hold | Manoeuvre::Yield => return BodyVelocitySetpoint::HOLD,
            Manoeuvre::BackOff => {
                return BodyVelocitySetpoint { forward_m_s: -p.forward_m_s, ..BodyVelocitySetpoint::HOLD };
            }
        };
        if elapsed_s < p.turn_s {
            BodyVelocitySetpoint { yaw_rate_rad_s: turn_sign * p.turn_rate_rad_s, ..BodyVelocitySetpoint::HOLD }
        } else {
            BodyVelocitySetpoint { forward_m_s: p.forward_m_s, ..BodyVelocitySetpoint::HOLD }
        }
    }
}

/// LOCKED while a manoeuvre runs; UNLOCKED otherwise.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum LockState {
    Unlocked,
    Locked { manoeuvre: Manoeuvre, since_s: f64 },
}

impl LockState {
    pub fn is_locked(&self) -> bool {
        matches!(self, LockState::Locked { .. })
    }
}

/// What the policy wants this control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AvoidanceCommand {
    /// No manoeuvre: the mission flies.
    Free,
    /// A manoeuvre is running: fly this.
    Manoeuvre { manoeuvre: Manoeuvre, setpoint: BodyVelocitySetpoint },
    /// The manoeuvre ended this step: UNLOCKED, the mission resumes.
    Completed { manoeuvre: Manoeuvre },
}

/// The LOCK/UNLOCK rule: a filtered decision starts a manoeuvre, and no decision is taken
/// until it has run to completion. One guard rides on the lock: a turn's forward leg flies
/// where the camera looks, so an obstacle reported in the CENTER there (as many times in a
/// row as a decision needs, with at least `leg_stop_white_fraction` of the mask) is
/// straight ahead of it and near; the leg then stops and the
/// vehicle backs off along it (the way it came) before the mission decides afresh: a hold
/// where it stopped would leave it beside an obstacle the next turn takes out of view.
/// A side report in the leg decides nothing either: the leg only drifts sideways away from
/// it (`sidestep_m_s`) until a report shows that side clear.
#[derive(Debug, Clone, PartialEq)]
pub struct AvoidancePolicy {
    decision: DecisionParams,
    manoeuvre: ManoeuvreParams,
    filter: PersistenceFilter,
    lock: LockState,
    /// Reports that arrived while locked (and were ignored).
    pub ignored_while_locked: u64,
    /// Reports dropped because they were too old.
    pub stale_reports: u64,
    /// CENTER reports in a row during the current forward leg.
    ahead_in_leg: u32,
    /// Forward legs stopped by an obstacle ahead.
    pub legs_stopped: u64,
    /// The turn whose forward leg the current back-off stopped.
    stopped_turn: Option<Manoeuvre>,
    /// The side of the obstacle the current forward leg last saw beside it.
    leg_side: Option<ObstacleSide>,
    /// Whether the memory held something beside the current forward leg's track, not yet
    /// behind it (see `ManoeuvreParams::leg_past_m`).
    leg_has_beside: bool,
    /// Forward legs that ended early, past what they turned away from.
    pub legs_past: u64,
    /// CENTER holds since the last turn or CLEAR view: a second CENTER in a row turns
    /// away instead of holding again (an obstacle between the vehicle and the tag stays
    /// there however long the vehicle holds).
    centre_holds: u32,
    /// CENTER decisions turned into an escape turn.
    pub centre_escapes: u64,
    /// The moving-obstacle watch, and the vehicle's own forward speed and yaw rate it
    /// takes out of the image motion.
    motion: MotionWatch,
    own_motion: (f64, f64),
    /// Reports in a row, during a yield, that showed nothing moving toward the line.
    yield_clear: u32,
    /// The current yield retreats (something comes at the vehicle) instead of holding.
    yield_retreat: bool,
    /// Yields begun.
    pub yields: u64,
    /// The manoeuvre a yield interrupted and how far it had run, s: it resumes from there
    /// once the yield ends (its view of what stands still is still good).
    preempted: Option<(Manoeuvre, f64)>,
    /// What the maps showed, in the local frame (off unless set).
    memory: ObstacleMemory,
    /// Turns the memory changed to the other side.
    pub memory_swaps: u64,
    /// Forward legs the memory stopped.
    pub memory_stops: u64,
    /// What the memory changed last, for the mission's event log (taken once).
    memory_note: Option<String>,
}

impl AvoidancePolicy {
    pub fn new(decision: DecisionParams, manoeuvre: ManoeuvreParams) -> AvoidancePolicy {
        AvoidancePolicy {
            filter: PersistenceFilter::new(decision.persistence),
            decision,
            manoeuvre,
            lock: LockState::Unlocked,
            ignored_while_locked: 0,
            stale_reports: 0,
            ahead_in_leg: 0,
            legs_stopped: 0,
            stopped_turn: None,
            leg_side: None,
            leg_has_beside: false,
            legs_past: 0,
            centre_holds: 0,
            centre_escapes: 0,
            motion: MotionWatch::new(MotionParams { enabled: false, ..MotionParams::default() }),
            own_motion: (0.0, 0.0),
            yield_clear: 0,
            yield_retreat: false,
            yields: 0,
            preempted: None,
            memory: ObstacleMemory::new(MemoryParams { enabled: false, ..MemoryParams::default() }),
            memory_swaps: 0,
            memory_stops: 0,
            memory_note: None,
        }
    }

    /// Remembers what the maps show with `params` (off unless set).
    pub fn with_memory(mut self, params: MemoryParams) -> AvoidancePolicy {
        self.memory = ObstacleMemory::new(params);
        self
    }

    pub fn memory(&self) -> &ObstacleMemory {
        &self.memory
    }

    /// The estimated pose this control step (the memory keeps its points in that frame).
    pub fn track_pose(&mut self, now_s: f64, pose: LocalPose) {
        self.memory.track_pose(now_s, pose);
    }

    /// Takes a depth result into the memory, in any state of the mission.
    pub fn remember(&mut self, report: &ObstacleReport) {
        self.memory.remember(report.frame_time_s, &report.scan);
    }

    /// What the memory changed since last asked, to log.
    pub fn take_memory_note(&mut self) -> Option<String> {
        self.memory_note.take()
    }

    /// A turn whose forward leg flies into something remembered becomes the turn to the
    /// other side, unless that leg is blocked nearer.
    fn checked_turn(&mut self, turn: Manoeuvre) -> Manoeuvre {
        let p = self.manoeuvre;
        let leg_m = p.forward_m_s * p.forward_s;
        let heading = |m: Manoeuvre| match m {
            Manoeuvre::TurnRightThenForward => p.turn_rate_rad_s * p.turn_s,
            _ => -p.turn_rate_rad_s * p.turn_s,
        };
        let other = match turn {
            Manoeuvre::TurnRightThenForward => Manoeuvre::TurnLeftThenForward,
            Manoeuvre::TurnLeftThenForward => Manoeuvre::TurnRightThenForward,
            m => return m,
        };
        let Some(blocked) = self.memory.blocked_within(heading(turn), leg_m) else { return turn };
        // Both blocked: the leg that gets farther (the memory stops it in time).
        let chosen = match self.memory.blocked_within(heading(other), leg_m) {
            Some(d) if d <= blocked => return turn,
            _ => other,
        };
        self.memory_swaps += 1;
        self.memory_note = Some(format!("memory: {turn:?}'s leg blocked {blocked:.1} m out: {chosen:?} instead"));
        chosen
    }

    /// Watches for moving obstacles with `params` (off unless set: the paper's rule alone).
    pub fn with_motion(mut self, params: MotionParams) -> AvoidancePolicy {
        self.motion = MotionWatch::new(params);
        self
    }

    pub fn motion_params(&self) -> &MotionParams {
        self.motion.params()
    }

    /// The watch's verdict on the last report.
    pub fn motion(&self) -> Motion {
        self.motion.last()
    }

    /// What the vehicle itself is flying (forward speed, m/s; yaw rate, rad/s), to take out
    /// of the image motion.
    pub fn set_own_motion(&mut self, forward_m_s: f64, yaw_rate_rad_s: f64) {
        self.own_motion = (forward_m_s, yaw_rate_rad_s);
    }

    /// The moving-obstacle half of a report: `Some(started)` when it decided the report
    /// (a yield started, or one running took it in), `None` when the static rule decides.
    fn watch_motion(&mut self, now_s: f64, report: &ObstacleReport) -> Option<Option<Manoeuvre>> {
        let fresh = now_s - report.frame_time_s <= self.decision.max_age_s;
        let (forward, yaw_rate) = self.own_motion;
        let motion = if fresh {
            self.motion.update(report.frame_time_s, &report.watch, forward, yaw_rate)
        } else {
            self.motion.last()
        };
        if let LockState::Locked { manoeuvre: Manoeuvre::Yield, .. } = self.lock {
            if fresh {
                if motion.is_mover() {
                    self.yield_clear = 0;
                    self.yield_retreat = matches!(motion, Motion::Approaching { .. });
                } else {
                    self.yield_clear += 1;
                }
            }
            self.ignored_while_locked += 1;
            return Some(None);
        }
        if !(fresh && motion.is_mover()) {
            return None;
        }
        // A mover preempts whatever runs: a turn toward the side it walks into is the
        // paper's rule's failure.
        self.preempted = match self.lock {
            LockState::Locked { manoeuvre, since_s } => Some((manoeuvre, now_s - since_s)),
            LockState::Unlocked => None,
        };
        self.lock = LockState::Locked { manoeuvre: Manoeuvre::Yield, since_s: now_s };
        self.yield_clear = 0;
        self.yield_retreat = matches!(motion, Motion::Approaching { .. });
        self.yields += 1;
        self.filter.reset();
        self.ahead_in_leg = 0;
        self.leg_side = None;
        Some(Some(Manoeuvre::Yield))
    }

    /// Feeds one depth result to the moving-obstacle watch and returns its verdict, taking
    /// no decision (a gate's wait asks whether something moves toward the line).
    pub fn observe(&mut self, now_s: f64, report: &ObstacleReport) -> Motion {
        if now_s - report.frame_time_s <= self.decision.max_age_s {
            let (forward, yaw_rate) = self.own_motion;
            return self.motion.update(report.frame_time_s, &report.watch, forward, yaw_rate);
        }
        self.motion.last()
    }

    /// Feeds one depth result to the moving-obstacle watch alone (the static rule does
    /// not act here, for example near the gate); returns the yield it started, if any.
    pub fn on_report_motion(&mut self, now_s: f64, report: &ObstacleReport) -> Option<Manoeuvre> {
        self.watch_motion(now_s, report).flatten()
    }

    pub fn lock_state(&self) -> LockState {
        self.lock
    }

    /// The turn whose forward leg the last back-off stopped (the way the vehicle faces
    /// after it, with the tag on the other side).
    pub fn stopped_turn(&self) -> Option<Manoeuvre> {
        self.stopped_turn
    }

    /// Feeds one depth result. Returns the manoeuvre it locked, if any (a back-off when
    /// it stopped a forward leg).
    pub fn on_report(&mut self, now_s: f64, report: &ObstacleReport) -> Option<Manoeuvre> {
        if let Some(decided) = self.watch_motion(now_s, report) {
            return decided;
        }
        let fresh = now_s - report.frame_time_s <= self.decision.max_age_s;
        if let LockState::Locked { manoeuvre, since_s } = self.lock {
            let turning = matches!(manoeuvre, Manoeuvre::TurnLeftThenForward | Manoeuvre::TurnRightThenForward);
            let in_leg = turning && now_s - since_s >= self.manoeuvre.turn_s;
            // Only frames taken in the leg show what is ahead of it.
            let of_leg = report.frame_time_s >= since_s + self.manoeuvre.turn_s;
            if in_leg && of_leg && fresh {
                self.leg_side = matches!(report.side, ObstacleSide::Left | ObstacleSide::Right).then_some(report.side);
            }
            let near = report.analysis.white_fraction >= self.manoeuvre.leg_stop_white_fraction;
            if in_leg && of_leg && fresh && report.side == ObstacleSide::Center && near {
                self.ahead_in_leg += 1;
                if self.ahead_in_leg >= self.decision.persistence.max(1) {
                    self.legs_stopped += 1;
                    self.ahead_in_leg = 0;
                    self.lock = LockState::Locked { manoeuvre: Manoeuvre::BackOff, since_s: now_s };
                    self.stopped_turn = Some(manoeuvre);
                    return Some(Manoeuvre::BackOff);
                }
            } else {
                self.ahead_in_leg = 0;
            }
            self.ignored_while_locked += 1;
            return None;
        }
        if !fresh {
            self.stale_reports += 1;
            return None;
        }
        // A view seen CLEAR ends the run of CENTER holds (the filter's own CLEAR only means
        // it has not decided yet).
        if report.side == ObstacleSide::Clear {
            self.centre_holds = 0;
        }
        let decided = self.filter.update(report.side);
        let mut manoeuvre = Manoeuvre::for_side(decided)?;
        match manoeuvre {
            Manoeuvre::Hold if self.centre_holds >= 1 => {
                // The escape from CENTER: turn away from the side that holds more of the
                // obstacle (the mask's left and right thirds).
                let [left, _, right] = report.analysis.thirds;
                manoeuvre = if left > right { Manoeuvre::TurnRightThenForward } else { Manoeuvre::TurnLeftThenForward };
                self.centre_escapes += 1;
                self.centre_holds = 0;
            }
            Manoeuvre::Hold => self.centre_holds += 1,
            _ => self.centre_holds = 0,
        }
        let manoeuvre = self.checked_turn(manoeuvre);
        self.lock = LockState::Locked { manoeuvre, since_s: now_s };
        self.ahead_in_leg = 0;
        self.leg_side = None;
        self.leg_has_beside = false;
        Some(manoeuvre)
    }

    /// The command for this control step; unlocks when the manoeuvre has finished.
    pub fn command(&mut self, now_s: f64) -> AvoidanceCommand {
        let LockState::Locked { manoeuvre, since_s } = self.lock else {
            return AvoidanceCommand::Free;
        };
        let elapsed = now_s - since_s;
        if manoeuvre == Manoeuvre::Yield {
            let p = self.motion.params();
            if self.yield_clear >= p.clear_reports.max(1) || elapsed >= p.max_yield_s {
                self.filter.reset();
                self.motion.reset();
                if let Some((resumed, ran_s)) = self.preempted.take() {
                    self.lock = LockState::Locked { manoeuvre: resumed, since_s: now_s - ran_s };
                    return self.command(now_s);
                }
                self.lock = LockState::Unlocked;
                return AvoidanceCommand::Completed { manoeuvre };
            }
            let room_behind = self.memory.blocked_within(std::f64::consts::PI, self.memory.params().stop_m).is_none();
            let back = if self.yield_retreat && room_behind { -p.retreat_m_s } else { 0.0 };
            let setpoint = BodyVelocitySetpoint { forward_m_s: back, ..BodyVelocitySetpoint::HOLD };
            return AvoidanceCommand::Manoeuvre { manoeuvre, setpoint };
        }
        let turning = matches!(manoeuvre, Manoeuvre::TurnLeftThenForward | Manoeuvre::TurnRightThenForward);
        if turning
            && elapsed >= self.manoeuvre.turn_s
            && let Some(d) = self.memory.blocked_within(0.0, self.memory.params().stop_m)
        {
            self.memory_stops += 1;
            self.legs_stopped += 1;
            self.memory_note = Some(format!("memory: something {d:.1} m ahead of the forward leg: BackOff"));
            self.lock = LockState::Locked { manoeuvre: Manoeuvre::BackOff, since_s: now_s };
            self.stopped_turn = Some(manoeuvre);
            self.ahead_in_leg = 0;
            return self.command(now_s);
        }
        if turning && elapsed >= self.manoeuvre.turn_s && self.leg_is_past() {
            self.legs_past += 1;
            self.memory_note = Some("memory: the forward leg is past what it turned from: it ends here".into());
            self.lock = LockState::Unlocked;
            self.filter.reset();
            return AvoidanceCommand::Completed { manoeuvre };
        }
        // A back-off flies blind, the way the vehicle came: it ends early at what the
        // memory holds behind (the gate just flown through).
        let behind = manoeuvre == Manoeuvre::BackOff
            && self.memory.blocked_within(std::f64::consts::PI, self.memory.params().stop_m).is_some();
        if behind {
            self.memory_note = Some("memory: something behind the back-off: it ends here".into());
        }
        if behind || elapsed >= manoeuvre.duration_s(&self.manoeuvre) {
            self.lock = LockState::Unlocked;
            // Decisions seen before and during the manoeuvre describe a view that is gone.
            self.filter.reset();
            AvoidanceCommand::Completed { manoeuvre }
        } else {
            let mut setpoint = manoeuvre.setpoint(elapsed, &self.manoeuvre);
            let in_leg = setpoint.forward_m_s > 0.0;
            // A sidestep away from what the map shows must not slide into what it no
            // longer shows.
            let room = self.memory.params().half_width_m + self.manoeuvre.sidestep_m_s;
            match self.leg_side {
                Some(ObstacleSide::Left) if in_leg && !self.memory.beside(true, room) => {
                    setpoint.right_m_s = self.manoeuvre.sidestep_m_s
                }
                Some(ObstacleSide::Right) if in_leg && !self.memory.beside(false, room) => {
                    setpoint.right_m_s = -self.manoeuvre.sidestep_m_s
                }
                _ => {}
            }
            AvoidanceCommand::Manoeuvre { manoeuvre, setpoint }
        }
    }

    /// Whether the forward leg in progress is past what the memory held beside its track:
    /// something was there (not yet `leg_past_m` behind the beam), nothing is now, and
    /// something is behind (it was flown past, not forgotten).
    fn leg_is_past(&mut self) -> bool {
        let past_m = self.manoeuvre.leg_past_m;
        if past_m <= 0.0 {
            return false;
        }
        let band: Vec<f64> =
            self.memory.body_points().iter().filter(|(_, y)| y.abs() < LEG_BAND_M).map(|&(x, _)| x).collect();
        let beside = band.iter().any(|&x| x > -past_m);
        let was = std::mem::replace(&mut self.leg_has_beside, beside);
        was && !beside && !band.is_empty()
    }

    /// Drops any manoeuvre and history (used when the mission leaves a state that avoids).
    pub fn reset(&mut self) {
        self.lock = LockState::Unlocked;
        self.filter.reset();
        self.ahead_in_leg = 0;
        self.leg_side = None;
        self.leg_has_beside = false;
        self.centre_holds = 0;
        self.motion.reset();
        self.yield_clear = 0;
        self.preempted = None;
    }
}
