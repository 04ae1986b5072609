//! The supervisor: every rule around the mission that the real-time stack and the lockstep
//! simulation share. It is pure: the loops tell it what they saw, with the time, and apply
//! what it decides. Nothing here reads a clock, a socket or a thread.
//!
//! | rule | condition | action |
//! |---|---|---|
//! | autostart | autostart on, `runtime.autostart_after_s` after the start and the autopilot heard | start the mission once |
//! | operator commands | from the ground station | arm and start refused while the autopilot is unheard |
//! | failsafes | the rows of [`failsafe::Table`]: heartbeat lost, camera stalled, depth stalled or late, a worker failed, the vehicle flipped (setpoints stale is the PX4 link's row) | the most severe active row's action (hold < land < kill); blind steps while the camera is stalled |
//! | time limit | `max_time_s` after the start | abort (land); the run ends `runtime.land_grace_s` later at the latest |
//! | crash | the simulator reports a collision | the run ends `runtime.end_after_crash_s` later |
//! | interrupt | Ctrl-C | abort (land); ends at once when nothing flies |
//! | end | the mission has an outcome | ends at once, or, with a ground station watching, after the vehicle has disarmed for 2 s (at most 15 s) |
//! | stopped | PX4 left OFFBOARD (a pilot, or PX4's own failsafe) and no ground station watches | the run ends 5 s later, or once disarmed; nothing is sent to take control back |
//! | takeoff and landing | the autopilot reports armed and in the air, then landed | the flight time between them |
//!
//! A failsafe, once taken, stays taken until an operator's command; a more severe one
//! overrides it (a hold becomes a landing when the heartbeat is then lost), a milder one
//! never softens it ([`failsafe`]). The mission never re-enters OFFBOARD on its own.

pub mod failsafe;

use failsafe::{Action, Active, Condition, Failsafes, Table};

use crate::config::RuntimeSection;
use crate::mission::{Mission, MissionOutput, MissionState, OperatorCommand, Refused, StepInput, VehicleState};

/// How long after its outcome a watched mission keeps the links up, s.
const WATCHED_LINGER_MAX_S: f64 = 15.0;
/// How long after disarming a watched mission keeps the links up, s.
const WATCHED_AFTER_DISARM_S: f64 = 2.0;
/// How long a stopped mission with no one watching keeps running (the pilot or PX4 has
/// the vehicle; nothing is left for the companion to do), s.
const STOPPED_LINGER_S: f64 = 5.0;

/// What the supervisor is asked to do, besides the `[runtime]` limits.
#[derive(Debug, Clone, PartialEq)]
pub struct SupervisorParams {
    pub runtime: RuntimeSection,
    /// Start the mission by itself once the autopilot has been heard (no operator).
    pub autostart: bool,
    /// Abort and land this long after the supervisor started, s.
    pub max_time_s: f64,
    /// A depth source runs, so its stall is a failsafe.
    pub depth_expected: bool,
}

/// What a loop observed, all on the loop's clock.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Observed {
    /// The vehicle as the autopilot last reported it.
    pub vehicle: VehicleState,
    /// When the autopilot's last HEARTBEAT arrived (`None`: never).
    pub heartbeat_s: Option<f64>,
    /// Capture time of the newest frame (`None`: none yet).
    pub last_frame_s: Option<f64>,
    /// When the newest depth result arrived (`None`: none yet).
    pub last_depth_s: Option<f64>,
    /// The simulator's ground truth reports a collision.
    pub crashed: bool,
    /// The operator asked the program to stop (Ctrl-C).
    pub interrupted: bool,
    /// A ground station is attached and watching.
    pub watched: bool,
    /// The vehicle's tilt from level (the larger of |roll| and |pitch|) as the autopilot
    /// last reported it, rad.
    #[serde(default)]
    pub tilt_rad: f64,
}

/// Who wrote a note.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoteSource {
    /// The mission's own events (states, gates, avoidance).
    Mission,
    /// The supervisor's rules (start, failsafes, limits).
    Supervisor,
}

/// One line for the operator, the event log and the ground station.
#[derive(Debug, Clone, PartialEq)]
pub struct Note {
    /// Seconds since the supervisor started.
    pub time_s: f64,
    pub source: NoteSource,
    pub text: String,
}

/// A failsafe the supervisor took: the table's condition that asked for it.
pub type Failsafe = Condition;

/// What the supervisor measured over a run (the loop adds what only it can measure).
#[derive(Debug, Clone, PartialEq)]
pub struct Measured {
    pub state: MissionState,
    pub timed_out: bool,
    /// Seconds since the supervisor started.
    pub takeoff_s: Option<f64>,
    pub landed_s: Option<f64>,
    pub end_s: f64,
    /// Camera frames stepped and depth results received.
    pub frames: u64,
    pub depth_results: u64,
    pub failsafes: Vec<Failsafe>,
    /// Gates the mission believes it flew through ([`Mission::gates_flown`]).
    pub gates_believed: usize,
    /// Time the mission spent yielding to movers ([`Mission::yield_time_s`]), s.
    pub yield_time_s: f64,
}

impl Measured {
    /// From takeoff to landing (or to the end, if it never landed), s.
    pub fn flight_time_s(&self) -> f64 {
        match (self.takeoff_s, self.landed_s) {
            (Some(a), Some(b)) => b - a,
            (Some(a), None) => self.end_s - a,
            _ => 0.0,
        }
    }
}

/// The supervisor: the mission and the rules around it.
#[derive(Debug, Clone)]
pub struct Supervisor {
    params: SupervisorParams,
    mission: Mission,
    start_s: f64,
    first_heartbeat_s: Option<f64>,
    start_tried: bool,
    mission_start_s: Option<f64>,
    takeoff_s: Option<f64>,
    landed_s: Option<f64>,
    crash_s: Option<f64>,
    timed_out: bool,
    interrupt_handled: bool,
    stop_now: bool,
    ended_s: Option<f64>,
    disarmed_s: Option<f64>,
    raised: Vec<Failsafe>,
    table: Table,
    failsafes: Failsafes,
    camera_stalled: bool,
    /// When the newest depth result arrived, as the last tick saw it.
    last_depth_s: Option<f64>,
    depth_holding: bool,
    stopped_s: Option<f64>,
    frames: u64,
    depth_results: u64,
    notes: Vec<Note>,
}

impl Supervisor {
    pub fn new(params: SupervisorParams, mission: Mission, now_s: f64) -> Supervisor {
        let table = Table::new(&params.runtime, mission.params().failsafe);
        Supervisor {
            table,
            failsafes: Failsafes::default(),
            params,
            mission,
            start_s: now_s,
            first_heartbeat_s: None,
            start_tried: false,
            mission_start_s: None,
            takeoff_s: None,
            landed_s: None,
            crash_s: None,
            timed_out: false,
            interrupt_handled: false,
            stop_now: false,
            ended_s: None,
            disarmed_s: None,
            raised: Vec::new(),
            camera_stalled: false,
            last_depth_s: None,
            depth_holding: false,
            stopped_s: None,
            frames: 0,
            depth_results: 0,
            notes: Vec::new(),
        }
    }

    pub fn mission(&self) -> &Mission {
        &self.mission
    }

    pub fn params(&self) -> &SupervisorParams {
        &self.params
    }

    /// When the supervisor started, on the loop's clock.
    pub fn start_s(&self) -> f64 {
        self.start_s
    }

    /// When the mission was started (accepted), on the loop's clock.
    pub fn mission_start_s(&self) -> Option<f64> {
        self.mission_start_s
    }

    /// When the autopilot first reported the vehicle armed in the air, s since the start.
    pub fn takeoff_s(&self) -> Option<f64> {
        self.takeoff_s
    }

    /// No mission started yet, and none will start without an operator.
    pub fn waiting_for_start(&self) -> bool {
        self.mission_start_s.is_none() && !self.params.autostart
    }

    /// The failsafes taken so far, in order.
    pub fn failsafes(&self) -> &[Failsafe] {
        &self.raised
    }

    /// The failsafe table this mission flies with.
    pub fn failsafe_table(&self) -> &Table {
        &self.table
    }

    fn note(&mut self, now_s: f64, source: NoteSource, text: impl Into<String>) {
        self.notes.push(Note { time_s: now_s - self.start_s, source, text: text.into() });
    }

    /// The notes since the last call, oldest first.
    pub fn take_notes(&mut self) -> Vec<Note> {
        std::mem::take(&mut self.notes)
    }

    /// An operator command (from the ground station). Arm and start are refused while the
    /// autopilot has not been heard.
    pub fn command(&mut self, now_s: f64, cmd: OperatorCommand, autopilot_heard: bool) -> Result<(), Refused> {
        if matches!(cmd, OperatorCommand::Arm | OperatorCommand::Start) && !autopilot_heard {
            return Err(Refused("the autopilot has not been heard yet".into()));
        }
        let r = self.mission.command(now_s, cmd);
        if r.is_ok() && cmd != OperatorCommand::Arm {
            // An operator's command is the only way back from a latched failsafe.
            self.failsafes.operator_command();
        }
        if r.is_ok() && cmd == OperatorCommand::Start {
            self.mission_start_s = Some(now_s);
        }
        r
    }

    /// Applies the time rules to what the loop observed. Returns a mission output to apply
    /// now when there is no frame to step with: after a failsafe, and at every tick while
    /// the camera is stalled (the mission steps blind, so it can still land and end).
    pub fn tick(&mut self, now_s: f64, seen: &Observed) -> Option<MissionOutput> {
        self.track_autopilot(now_s, seen);
        self.last_depth_s = seen.last_depth_s;
        self.autostart(now_s);
        self.limits(now_s, seen);
        let raised = self.failsafe_rules(now_s, seen);
        if self.mission.outcome().is_some() && self.ended_s.is_none() {
            self.ended_s = Some(now_s);
        }
        if raised || self.camera_stalled {
            let out = self.mission.step(now_s, &StepInput { vehicle: seen.vehicle, tags: &[], obstacle: None });
            self.fan_out(&out);
            return Some(out);
        }
        None
    }

    /// One control step on a frame. `depth_result` says whether `input.obstacle` is a new
    /// depth result.
    pub fn step(&mut self, now_s: f64, input: &StepInput, depth_result: bool) -> MissionOutput {
        self.frames += 1;
        self.depth_results += u64::from(depth_result);
        let mut out = self.mission.step(now_s, input);
        self.fan_out(&out);
        self.depth_hold(now_s, depth_result, &mut out);
        if matches!(self.mission.state(), MissionState::Stopped { .. }) {
            self.stopped_s.get_or_insert(now_s);
        } else {
            self.stopped_s = None;
        }
        if self.mission.outcome().is_some() && self.ended_s.is_none() {
            self.ended_s = Some(now_s);
        }
        out
    }

    /// While tracking with depth expected and none for `depth_hold_s`, the setpoint is
    /// zero: the servo would fly toward what the depth network can no longer judge.
    fn depth_hold(&mut self, now_s: f64, depth_result: bool, out: &mut MissionOutput) {
        let late = !depth_result
            && self.params.depth_expected
            && matches!(self.mission.state(), MissionState::Track { .. })
            && self.table.exceeded(Condition::DepthLate, now_s - self.last_depth_s.unwrap_or(self.start_s));
        if late != self.depth_holding {
            self.depth_holding = late;
            let text = if late {
                self.table.row(Condition::DepthLate).reason()
            } else {
                "depth back: tracking resumes".into()
            };
            self.note(now_s, NoteSource::Supervisor, text);
        }
        let active = Active::default().with(Condition::DepthLate, late);
        if self.failsafes.decide(&self.table, active).action == Some(Action::Hold) && out.setpoint.is_some() {
            out.setpoint = Some(crate::frames::BodyVelocitySetpoint::HOLD);
        }
    }

    fn fan_out(&mut self, out: &MissionOutput) {
        for e in &out.events {
            self.notes.push(Note {
                time_s: e.time_s - self.start_s,
                source: NoteSource::Mission,
                text: e.message.clone(),
            });
        }
    }

    fn track_autopilot(&mut self, now_s: f64, seen: &Observed) {
        if seen.heartbeat_s.is_some() && self.first_heartbeat_s.is_none() {
            self.first_heartbeat_s = Some(now_s);
            self.note(now_s, NoteSource::Supervisor, "autopilot heard");
        }
        let v = seen.vehicle;
        if v.armed && !v.landed && self.takeoff_s.is_none() {
            self.takeoff_s = Some(now_s - self.start_s);
        }
        if self.takeoff_s.is_some() && v.landed && self.landed_s.is_none() {
            self.landed_s = Some(now_s - self.start_s);
        }
        if v.armed {
            self.disarmed_s = None;
        } else if self.disarmed_s.is_none() {
            self.disarmed_s = Some(now_s);
        }
    }

    fn autostart(&mut self, now_s: f64) {
        let after = self.params.runtime.autostart_after_s;
        let due = self.first_heartbeat_s.is_some() && now_s - self.start_s >= after - 1e-9;
        if !self.params.autostart || self.start_tried || !due {
            return;
        }
        self.start_tried = true;
        let r = self.command(now_s, OperatorCommand::Start, true);
        let text = r.map_or_else(|e| format!("start: refused: {e}"), |()| "start: accepted".into());
        self.note(now_s, NoteSource::Supervisor, text);
    }

    fn limits(&mut self, now_s: f64, seen: &Observed) {
        self.note_crash(now_s, seen);
        if now_s - self.start_s > self.params.max_time_s && !self.timed_out {
            self.timed_out = true;
            self.note(now_s, NoteSource::Supervisor, "time limit: landing");
            let _ = self.mission.command(now_s, OperatorCommand::Abort);
        }
        if seen.interrupted && !self.interrupt_handled {
            self.interrupt_handled = true;
            self.note(now_s, NoteSource::Supervisor, "interrupted: landing before exit");
            let _ = self.mission.command(now_s, OperatorCommand::Abort);
            self.stop_now = matches!(self.mission.state(), MissionState::Idle);
        }
    }

    /// Evaluates the table's rows on what the loop observed and takes the most severe
    /// action they ask for; true if the mission's state changed.
    fn failsafe_rules(&mut self, now_s: f64, seen: &Observed) -> bool {
        let t = &self.table;
        let heartbeat_lost = seen.heartbeat_s.is_some_and(|h| t.exceeded(Condition::HeartbeatLost, now_s - h));
        let camera_stalled = t.exceeded(Condition::CameraStalled, now_s - seen.last_frame_s.unwrap_or(self.start_s));
        let depth_stalled = self.params.depth_expected
            && self.mission.state().gate().is_some()
            && t.exceeded(Condition::DepthStalled, now_s - seen.last_depth_s.unwrap_or(self.start_s));
        let flipped = t.exceeded(Condition::Flipped, seen.tilt_rad.abs().to_degrees());
        if camera_stalled != self.camera_stalled && self.mission_start_s.is_some() {
            let text = if camera_stalled { "camera stalled" } else { "camera frames again" };
            self.note(now_s, NoteSource::Supervisor, text);
        }
        self.camera_stalled = camera_stalled && self.mission_start_s.is_some();
        let active = Active::default()
            .with(Condition::HeartbeatLost, heartbeat_lost)
            .with(Condition::CameraStalled, camera_stalled)
            .with(Condition::DepthStalled, depth_stalled)
            .with(Condition::Flipped, flipped);
        self.escalate(now_s, active, None)
    }

    /// Takes the action the table asks for on `active`, if it is more severe than the one
    /// taken; `reason` replaces the row's own. True if the mission took it.
    fn escalate(&mut self, now_s: f64, active: Active, reason: Option<&str>) -> bool {
        let Some((action, condition)) = self.failsafes.decide(&self.table, active).escalate else { return false };
        let reason = reason.map_or_else(|| self.table.row(condition).reason(), str::to_string);
        let taken = self.mission.failsafe(now_s, action, &reason);
        if taken {
            self.failsafes.latch(action, condition);
            self.raised.push(condition);
            self.note(now_s, NoteSource::Supervisor, format!("failsafe: {reason}"));
        }
        taken
    }

    /// A worker thread died (`report` says which and why): noted always, and the failsafe
    /// raised when flying. Returns the output to apply now, as [`Supervisor::tick`] does.
    pub fn worker_failed(&mut self, now_s: f64, report: &str, vehicle: VehicleState) -> Option<MissionOutput> {
        self.note(now_s, NoteSource::Supervisor, report.to_string());
        if !self.escalate(now_s, Active::default().with(Condition::WorkerFailed, true), Some(report)) {
            return None;
        }
        let out = self.mission.step(now_s, &StepInput { vehicle, tags: &[], obstacle: None });
        self.fan_out(&out);
        Some(out)
    }

    fn note_crash(&mut self, now_s: f64, seen: &Observed) {
        if seen.crashed && self.crash_s.is_none() {
            self.crash_s = Some(now_s);
            self.note(now_s, NoteSource::Supervisor, "collision (simulator ground truth)");
        }
    }

    /// The run is over: the loop should stop its threads and write the summary. (A crash
    /// seen here is noted, so a loop that asks at the end of a frame ends on time.)
    pub fn is_over(&mut self, now_s: f64, seen: &Observed) -> bool {
        self.note_crash(now_s, seen);
        let r = &self.params.runtime;
        if self.stop_now || self.crash_s.is_some_and(|c| now_s - c > r.end_after_crash_s) {
            return true;
        }
        if self.timed_out && now_s - self.start_s > self.params.max_time_s + r.land_grace_s {
            return true;
        }
        let stopped_done = self.disarmed_s.is_some() || self.stopped_s.is_some_and(|t| now_s - t >= STOPPED_LINGER_S);
        // (A crash has its own rule above: PX4 disarms on impact, which also stops the mission.)
        if self.stopped_s.is_some() && !seen.watched && stopped_done && self.crash_s.is_none() {
            return true;
        }
        self.ended_s.is_some_and(|e| {
            !seen.watched
                || now_s - e >= WATCHED_LINGER_MAX_S
                || self.disarmed_s.is_some_and(|d| now_s - d.max(e) >= WATCHED_AFTER_DISARM_S)
        })
    }

    /// What was measured, at the end of the run.
    pub fn measured(&self, now_s: f64) -> Measured {
        Measured {
            state: self.mission.state().clone(),
            timed_out: self.timed_out,
            takeoff_s: self.takeoff_s,
            landed_s: self.landed_s,
            end_s: now_s - self.start_s,
            frames: self.frames,
            depth_results: self.depth_results,
            failsafes: self.raised.clone(),
            gates_believed: self.mission.gates_flown(),
            yield_time_s: self.mission.yield_time_s(),
        }
    }
}

#[cfg(test)]
mod tests;
