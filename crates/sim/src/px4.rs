//! A PX4-like autopilot around the simulated vehicle: modes, arming, offboard control and
//! its failsafe, command acknowledgement, and the telemetry a companion computer reads.
//!
//! It speaks MAVLink messages (`mavlink::dialects::common::MavMessage`) but owns no transport: the
//! real-time UDP endpoint ([`crate::endpoint`]) and the in-process lockstep harness feed it
//! the same messages, so both behave identically.
//!
//! What it does, as PX4 does (the offboard subset):
//! - HEARTBEAT with `MAV_AUTOPILOT_PX4`, `MAV_TYPE_QUADROTOR`, and PX4's `custom_mode`
//!   encoding (main mode in bits 16–23, sub mode in bits 24–31).
//! - COMMAND_LONG: COMPONENT_ARM_DISARM (with the force-disarm magic 21196), DO_SET_MODE
//!   (POSCTL, AUTO.TAKEOFF, AUTO.LOITER, AUTO.LAND, OFFBOARD), NAV_TAKEOFF, NAV_LAND; every
//!   command is answered with a COMMAND_ACK.
//! - SET_POSITION_TARGET_LOCAL_NED in LOCAL_NED and BODY_NED (velocity rotated by yaw
//!   only), with type_mask selecting position, velocity, yaw or yaw rate.
//! - OFFBOARD is accepted as soon as setpoints arrive (a live stream: gaps under 0.5 s),
//!   as PX4's commander marks offboard available on the first setpoint and applies its
//!   hysteresis only to the loss. So a MAVSDK client that sets one setpoint and then calls
//!   `offboard.start()` gets in, as on PX4. `Px4Params::offboard_min_stream_s` (`sim px4
//!   --offboard-min-stream-s 1`) asks for a longer stream first, for tests that want to
//!   see a companion wait; the companion's own habit (1.2 s of setpoints before asking) is
//!   checked on its wire, not enforced here. In OFFBOARD, setpoints missing for
//!   `COM_OF_LOSS_T` trigger the failsafe (hold, or land).
//! - Arming is refused while the estimator warms up and in OFFBOARD without a stream;
//!   PX4 disarms on its own after landing and when armed on the ground without taking off.
//! - Everything it does with the vehicle's state (its position and velocity loops, hold
//!   and land, the body frame of a setpoint, the LOCAL_POSITION_NED and ATTITUDE it sends)
//!   uses the estimate of a GPS-denied estimator ([`crate::estimator`]), not the truth;
//!   the truth goes out only in SIM_STATE, for a simulated camera.

use mavlink::MavHeader;
use mavlink::dialects::common::{
    COMMAND_ACK_DATA, COMMAND_LONG_DATA, MavCmd, MavFrame, MavMessage, MavResult, MavSeverity,
    SET_POSITION_TARGET_LOCAL_NED_DATA, STATUSTEXT_DATA,
};
use nalgebra::Vector3;

use crate::arena::Arena;
use crate::estimator::{Estimator, EstimatorParams};
use crate::vehicle::{ControlTarget, Vehicle, VehicleParams, YawTarget};

pub use groundlink::px4::{FORCE_DISARM, auto_mode as auto_sub_mode, main_mode};

/// What the autopilot is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FlightMode {
    /// Position hold (POSCTL with centred sticks).
    Position,
    Offboard,
    Takeoff {
        altitude_m: f64,
    },
    Loiter,
    Land,
}

impl FlightMode {
    /// (main mode, sub mode) as PX4 encodes them.
    pub fn px4_mode(&self) -> (u8, u8) {
        match self {
            FlightMode::Position => (main_mode::POSCTL, 0),
            FlightMode::Offboard => (main_mode::OFFBOARD, 0),
            FlightMode::Takeoff { .. } => (main_mode::AUTO, auto_sub_mode::TAKEOFF),
            FlightMode::Loiter => (main_mode::AUTO, auto_sub_mode::LOITER),
            FlightMode::Land => (main_mode::AUTO, auto_sub_mode::LAND),
        }
    }

    /// HEARTBEAT.custom_mode.
    pub fn custom_mode(&self) -> u32 {
        let (main, sub) = self.px4_mode();
        groundlink::px4::custom_mode(main, sub)
    }
}

/// What PX4 does when the offboard stream stops.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OffboardLossAction {
    Hold,
    Land,
}

/// Autopilot parameters, named after PX4's where one exists.
#[derive(Debug, Clone, PartialEq)]
pub struct Px4Params {
    pub system_id: u8,
    pub component_id: u8,
    /// COM_OF_LOSS_T: offboard setpoints missing this long trigger the failsafe, s.
    pub com_of_loss_t_s: f64,
    /// How long a setpoint stream must have run before OFFBOARD is accepted, s: 0 as on
    /// PX4 (a live stream is enough); more to be stricter than PX4.
    pub offboard_min_stream_s: f64,
    /// Largest gap between setpoints that still counts as one stream, s.
    pub stream_gap_s: f64,
    pub offboard_loss_action: OffboardLossAction,
    /// Time after boot before the estimator is ready (arming refused before), s.
    pub estimator_warmup_s: f64,
    /// COM_DISARM_LAND: disarm after landing, s.
    pub disarm_land_s: f64,
    /// COM_DISARM_PRFLT: disarm when armed on the ground without taking off, s.
    pub disarm_preflight_s: f64,
    /// MIS_TAKEOFF_ALT, m.
    pub takeoff_altitude_m: f64,
    /// MPC_LAND_SPEED, m/s.
    pub land_speed_m_s: f64,
    /// The estimator's error model: the arena's `[estimator]` table, or none (the truth).
    pub estimator: EstimatorChoice,
    /// Seed of the estimator's noise.
    pub estimator_seed: u64,
}

/// Which estimator the autopilot flies on.
#[derive(Debug, Clone, PartialEq)]
pub enum EstimatorChoice {
    /// The arena's `[estimator]` table (its defaults where it has none).
    Arena,
    /// These parameters, whatever the arena says.
    Given(EstimatorParams),
    /// The truth: for comparison with a world that is kinder than the real one.
    Off,
}

impl Default for Px4Params {
    fn default() -> Self {
        Px4Params {
            system_id: 1,
            component_id: 1,
            com_of_loss_t_s: 1.0,
            offboard_min_stream_s: 0.0,
            stream_gap_s: 0.5,
            offboard_loss_action: OffboardLossAction::Hold,
            estimator_warmup_s: 2.0,
            disarm_land_s: 2.0,
            disarm_preflight_s: 10.0,
            takeoff_altitude_m: 2.5,
            land_speed_m_s: 0.7,
            estimator: EstimatorChoice::Arena,
            estimator_seed: 1,
        }
    }
}

/// The newest offboard setpoint, already in the local NED frame.
#[derive(Debug, Clone, Copy, PartialEq)]
struct OffboardSetpoint {
    position: Option<Vector3<f64>>,
    velocity: Vector3<f64>,
    yaw: Option<YawTarget>,
}

/// Telemetry streams and their rates, Hz (PX4's "onboard" MAVLink mode is similar).
pub const STREAMS: [(&str, f64); 8] = [
    ("HEARTBEAT", 1.0),
    ("ATTITUDE", 50.0),
    // The truth, for a simulated camera in another process (`air run --camera sim`);
    // the flight software does not read it.
    ("SIM_STATE", 50.0),
    ("ATTITUDE_QUATERNION", 50.0),
    ("LOCAL_POSITION_NED", 30.0),
    ("EXTENDED_SYS_STATE", 5.0),
    ("SYS_STATUS", 2.0),
    ("BATTERY_STATUS", 1.0),
];

/// The simulated autopilot and its vehicle.
#[derive(Debug, Clone)]
pub struct Px4Sim {
    pub params: Px4Params,
    pub vehicle: Vehicle,
    pub arena: Arena,
    pub armed: bool,
    pub mode: FlightMode,
    now_s: f64,
    hold_position: Vector3<f64>,
    hold_yaw: f64,
    setpoint: Option<OffboardSetpoint>,
    last_setpoint_s: Option<f64>,
    /// Time between consecutive setpoints received in OFFBOARD, s (how steady the
    /// companion's stream is, as PX4 sees it).
    pub setpoint_gaps_s: Vec<f64>,
    stream_since_s: Option<f64>,
    armed_at_s: f64,
    landed_since_s: Option<f64>,
    has_flown: bool,
    next_stream_s: [f64; STREAMS.len()],
    outbox: Vec<MavMessage>,
    used_mah: f64,
    /// Setpoints ignored because of an unsupported frame or mask.
    pub ignored_setpoints: u64,
    /// Times the offboard failsafe fired.
    pub offboard_failsafes: u64,
    /// PX4's parameters over MAVLink ([`params`]); COM_OF_LOSS_T and COM_OBL_RC_ACT
    /// written there change `params` too.
    pub parameters: params::Params,
}

impl Px4Sim {
    pub fn new(arena: Arena, vehicle_params: VehicleParams, params: Px4Params) -> Px4Sim {
        let mut vehicle = Vehicle::on_ground(vehicle_params, arena.takeoff.position_m, arena.takeoff.yaw_rad, &arena);
        let estimator = match &params.estimator {
            EstimatorChoice::Arena => arena.estimator.clone(),
            EstimatorChoice::Given(p) => p.clone(),
            EstimatorChoice::Off => EstimatorParams::off(),
        };
        vehicle.estimator = Estimator::new(estimator, params.estimator_seed);
        let hold_position = vehicle.body.position;
        let hold_yaw = arena.takeoff.yaw_rad;
        let parameters = params::Params::of(&params);
        Px4Sim {
            parameters,
            params,
            vehicle,
            arena,
            armed: false,
            mode: FlightMode::Position,
            now_s: 0.0,
            hold_position,
            hold_yaw,
            setpoint: None,
            last_setpoint_s: None,
            setpoint_gaps_s: Vec::new(),
            stream_since_s: None,
            armed_at_s: 0.0,
            landed_since_s: None,
            has_flown: false,
            next_stream_s: [0.0; STREAMS.len()],
            outbox: Vec::new(),
            used_mah: 0.0,
            ignored_setpoints: 0,
            offboard_failsafes: 0,
        }
    }

    /// Simulated time since boot, s.
    pub fn now_s(&self) -> f64 {
        self.now_s
    }

    fn header(&self) -> MavHeader {
        MavHeader { system_id: u32::from(self.params.system_id), component_id: self.params.component_id, sequence: 0 }
    }

    fn status_text(&mut self, severity: MavSeverity, text: &str) {
        self.outbox.push(MavMessage::STATUSTEXT(STATUSTEXT_DATA { severity, text: text.into() }));
    }

    fn enter_mode(&mut self, mode: FlightMode) {
        if matches!(mode, FlightMode::Position | FlightMode::Loiter | FlightMode::Land | FlightMode::Takeoff { .. }) {
            let nav = self.vehicle.nav();
            self.hold_position = nav.position;
            self.hold_yaw = nav.euler().2;
        }
        self.mode = mode;
    }

    /// A pilot flips the mode switch to POSCTL (position hold), as on a real radio: the
    /// autopilot leaves OFFBOARD, or whatever it was doing, at once.
    pub fn pilot_takeover(&mut self) {
        if self.mode != FlightMode::Position {
            self.status_text(MavSeverity::MAV_SEVERITY_WARNING, "Pilot took over: POSCTL");
            self.enter_mode(FlightMode::Position);
        }
    }

    /// The battery at PX4's critical level (BAT_CRIT_THR, 7 %) and its failsafe with
    /// COM_LOW_BAT_ACT = Land: a warning, then AUTO.LAND where the vehicle is. Flying only;
    /// once.
    pub fn battery_critical(&mut self) {
        if self.used_mah < 0.93 * BATTERY_MAH {
            self.used_mah = 0.93 * BATTERY_MAH;
            if self.armed && !self.vehicle.landed {
                self.status_text(MavSeverity::MAV_SEVERITY_CRITICAL, "Critical battery level! Landing");
                self.enter_mode(FlightMode::Land);
            }
        }
    }

    fn stream_alive(&self) -> bool {
        self.last_setpoint_s.is_some_and(|t| self.now_s - t <= self.params.stream_gap_s)
    }

    fn stream_ready_for_offboard(&self) -> bool {
        self.stream_alive() && self.stream_since_s.is_some_and(|t| self.now_s - t >= self.params.offboard_min_stream_s)
    }

    /// Handles one incoming message; replies (acks, status texts) are queued for
    /// [`Px4Sim::drain_outbox`].
    pub fn handle(&mut self, _from: &MavHeader, msg: &MavMessage) {
        match msg {
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) => self.on_setpoint(sp),
            MavMessage::COMMAND_LONG(cmd) => {
                if cmd.target_system != 0 && cmd.target_system != self.params.system_id {
                    return;
                }
                let result = self.on_command(cmd);
                self.outbox.push(MavMessage::COMMAND_ACK(COMMAND_ACK_DATA { command: cmd.command, result }));
                if result == MavResult::MAV_RESULT_ACCEPTED && params::asks_for_version(cmd) {
                    self.outbox.push(params::autopilot_version());
                }
            }
            other => self.on_param_message(other),
        }
    }

    // MAVLink marks BODY_NED (8) deprecated in favour of BODY_FRD, but PX4 interprets
    // offboard velocity in frame 8 (rotated by yaw only), which is what a companion sends.
    #[allow(deprecated)]
    fn on_setpoint(&mut self, sp: &SET_POSITION_TARGET_LOCAL_NED_DATA) {
        if sp.target_system != 0 && sp.target_system != self.params.system_id {
            return;
        }
        let mask = sp.type_mask.bits();
        let use_pos = mask & 0b111 == 0;
        let use_vel = mask & 0b111000 == 0;
        let yaw = if mask & 1024 == 0 {
            Some(YawTarget::Angle(f64::from(sp.yaw)))
        } else if mask & 2048 == 0 {
            Some(YawTarget::Rate(f64::from(sp.yaw_rate)))
        } else {
            None
        };
        let nav = self.vehicle.nav();
        let (_, _, yaw_now) = nav.euler();
        let (c, s) = (yaw_now.cos(), yaw_now.sin());
        let rot = |v: Vector3<f64>| Vector3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z);
        let pos = Vector3::new(f64::from(sp.x), f64::from(sp.y), f64::from(sp.z));
        let vel = Vector3::new(f64::from(sp.vx), f64::from(sp.vy), f64::from(sp.vz));
        let converted = match sp.coordinate_frame {
            MavFrame::MAV_FRAME_LOCAL_NED => {
                Some((use_pos.then_some(pos), if use_vel { vel } else { Vector3::zeros() }))
            }
            MavFrame::MAV_FRAME_BODY_NED | MavFrame::MAV_FRAME_BODY_OFFSET_NED => {
                Some((use_pos.then(|| nav.position + rot(pos)), if use_vel { rot(vel) } else { Vector3::zeros() }))
            }
            MavFrame::MAV_FRAME_LOCAL_OFFSET_NED => {
                Some((use_pos.then(|| nav.position + pos), if use_vel { vel } else { Vector3::zeros() }))
            }
            _ => None,
        };
        let finite = pos.iter().chain(vel.iter()).all(|v| v.is_finite() || !(use_pos || use_vel));
        match converted {
            Some((position, velocity)) if (use_pos || use_vel) && finite => {
                self.setpoint = Some(OffboardSetpoint { position, velocity, yaw });
                if !self.stream_alive() {
                    self.stream_since_s = Some(self.now_s);
                }
                if self.mode == FlightMode::Offboard
                    && let Some(t) = self.last_setpoint_s
                {
                    self.setpoint_gaps_s.push(self.now_s - t);
                }
                self.last_setpoint_s = Some(self.now_s);
            }
            _ => self.ignored_setpoints += 1,
        }
    }

    fn on_command(&mut self, cmd: &COMMAND_LONG_DATA) -> MavResult {
        match cmd.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                if cmd.param1 >= 0.5 {
                    self.try_arm()
                } else if self.vehicle.landed || cmd.param2 == FORCE_DISARM {
                    self.disarm(if self.vehicle.landed { "Disarmed by command" } else { "Force disarmed (kill)" });
                    MavResult::MAV_RESULT_ACCEPTED
                } else {
                    self.status_text(MavSeverity::MAV_SEVERITY_CRITICAL, "Disarming denied: not landed");
                    MavResult::MAV_RESULT_DENIED
                }
            }
            MavCmd::MAV_CMD_DO_SET_MODE => {
                if (cmd.param1 as u32) & 1 == 0 {
                    return MavResult::MAV_RESULT_UNSUPPORTED;
                }
                let main = cmd.param2 as u8;
                let sub = cmd.param3 as u8;
                match (main, sub) {
                    (main_mode::OFFBOARD, _) => {
                        if self.stream_ready_for_offboard() {
                            self.enter_mode(FlightMode::Offboard);
                            MavResult::MAV_RESULT_ACCEPTED
                        } else {
                            self.status_text(
                                MavSeverity::MAV_SEVERITY_CRITICAL,
                                "Switching to Offboard is currently not available",
                            );
                            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
                        }
                    }
                    (main_mode::POSCTL | main_mode::ALTCTL | main_mode::MANUAL, _) => {
                        self.enter_mode(FlightMode::Position);
                        MavResult::MAV_RESULT_ACCEPTED
                    }
                    (main_mode::AUTO, auto_sub_mode::LAND) => {
                        self.enter_mode(FlightMode::Land);
                        MavResult::MAV_RESULT_ACCEPTED
                    }
                    (main_mode::AUTO, auto_sub_mode::LOITER) => {
                        self.enter_mode(FlightMode::Loiter);
                        MavResult::MAV_RESULT_ACCEPTED
                    }
                    (main_mode::AUTO, auto_sub_mode::TAKEOFF) => self.takeoff(f64::NAN),
                    _ => MavResult::MAV_RESULT_UNSUPPORTED,
                }
            }
            MavCmd::MAV_CMD_NAV_TAKEOFF => self.takeoff(f64::from(cmd.param7)),
            MavCmd::MAV_CMD_NAV_LAND => {
                self.enter_mode(FlightMode::Land);
                MavResult::MAV_RESULT_ACCEPTED
            }
            _ if params::asks_for_version(cmd) => MavResult::MAV_RESULT_ACCEPTED,
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        }
    }

    fn takeoff(&mut self, altitude_m: f64) -> MavResult {
        if !self.armed {
            self.status_text(MavSeverity::MAV_SEVERITY_CRITICAL, "Takeoff denied: disarmed");
            return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
        }
        let alt = if altitude_m.is_finite() && altitude_m > 0.2 { altitude_m } else { self.params.takeoff_altitude_m };
        self.enter_mode(FlightMode::Takeoff { altitude_m: alt });
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// Why arming would be refused now, if it would (PX4's pre-arm checks, the subset
    /// simulated); also the PREARM_CHECK health bit of SYS_STATUS.
    pub fn arming_refusal(&self) -> Option<&'static str> {
        if self.vehicle.crashed {
            Some("Arming denied: vehicle crashed")
        } else if self.now_s < self.params.estimator_warmup_s {
            Some("Arming denied: estimator not ready")
        } else if !self.vehicle.landed {
            Some("Arming denied: not landed")
        } else if self.mode == FlightMode::Offboard && !self.stream_alive() {
            Some("Arming denied: offboard signal lost")
        } else if self.mode == FlightMode::Land {
            Some("Arming denied: switch out of Land first")
        } else {
            None
        }
    }

    fn try_arm(&mut self) -> MavResult {
        if self.armed {
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        let refusal = self.arming_refusal();
        if let Some(why) = refusal {
            self.status_text(MavSeverity::MAV_SEVERITY_CRITICAL, why);
            return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
        }
        self.armed = true;
        self.armed_at_s = self.now_s;
        self.has_flown = false;
        self.landed_since_s = None;
        let nav = self.vehicle.nav();
        self.hold_position = nav.position;
        self.hold_yaw = nav.euler().2;
        self.status_text(MavSeverity::MAV_SEVERITY_INFO, "Armed by external command");
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn disarm(&mut self, why: &str) {
        if self.armed {
            self.armed = false;
            self.status_text(MavSeverity::MAV_SEVERITY_INFO, why);
        }
        if self.mode == FlightMode::Offboard || matches!(self.mode, FlightMode::Takeoff { .. } | FlightMode::Land) {
            self.enter_mode(FlightMode::Position);
        }
    }

    /// The cascade's target for the current mode.
    fn control_target(&self) -> ControlTarget {
        if !self.armed {
            return ControlTarget::OFF;
        }
        let nav = self.vehicle.nav();
        let hold = ControlTarget {
            position: Some(self.hold_position),
            velocity: Vector3::zeros(),
            yaw: YawTarget::Angle(self.hold_yaw),
            motors_off: false,
        };
        let target = match self.mode {
            FlightMode::Position | FlightMode::Loiter => hold,
            FlightMode::Takeoff { altitude_m } => {
                let mut p = self.hold_position;
                p.z = -altitude_m;
                ControlTarget { position: Some(p), ..hold }
            }
            FlightMode::Land => {
                let mut p = self.hold_position;
                p.z = nav.position.z;
                ControlTarget {
                    position: Some(p),
                    velocity: Vector3::new(0.0, 0.0, self.params.land_speed_m_s),
                    ..hold
                }
            }
            FlightMode::Offboard => match self.setpoint {
                Some(sp) => ControlTarget {
                    position: sp.position,
                    velocity: sp.velocity,
                    yaw: sp.yaw.unwrap_or(YawTarget::Rate(0.0)),
                    motors_off: false,
                },
                None => hold,
            },
        };
        // On the ground, spin up only when asked to climb.
        let wants_up = target.velocity.z < -0.05 || target.position.is_some_and(|p| p.z < nav.position.z - 0.05);
        if self.vehicle.landed && !wants_up {
            return ControlTarget { motors_off: true, ..target };
        }
        target
    }

    /// Advances by `dt` (physics step, a few milliseconds).
    pub fn step(&mut self, dt: f64) {
        self.now_s += dt;
        let now = self.now_s;
        // Offboard loss failsafe.
        if self.mode == FlightMode::Offboard
            && self.last_setpoint_s.is_none_or(|t| now - t > self.params.com_of_loss_t_s)
        {
            self.offboard_failsafes += 1;
            self.status_text(MavSeverity::MAV_SEVERITY_CRITICAL, "Failsafe activated: offboard signal lost");
            match self.params.offboard_loss_action {
                OffboardLossAction::Hold => self.enter_mode(FlightMode::Loiter),
                OffboardLossAction::Land => self.enter_mode(FlightMode::Land),
            }
        }
        if let FlightMode::Takeoff { altitude_m } = self.mode
            && self.vehicle.nav().altitude_m() > altitude_m - 0.1
        {
            self.enter_mode(FlightMode::Loiter);
        }
        let target = self.control_target();
        self.vehicle.step(now, &target, &self.arena, dt);
        if self.vehicle.crashed && self.armed {
            self.status_text(MavSeverity::MAV_SEVERITY_EMERGENCY, "Crash detected: motors stopped");
            self.disarm("Disarmed: crash");
        }
        // Auto-disarm after landing, and when armed on the ground without taking off.
        if self.armed {
            if !self.vehicle.landed {
                self.has_flown = true;
                self.landed_since_s = None;
            } else {
                let since = *self.landed_since_s.get_or_insert(now);
                if self.has_flown && now - since > self.params.disarm_land_s {
                    self.disarm("Landing detected, disarmed");
                } else if !self.has_flown && now - self.armed_at_s > self.params.disarm_preflight_s {
                    self.disarm("Disarmed: no takeoff");
                }
            }
        }
        // Battery: idle draw when armed, hover draw when flying.
        let amps = if !self.armed {
            0.5
        } else if self.vehicle.landed {
            2.0
        } else {
            16.0
        };
        self.used_mah += amps * dt / 3.6;
    }

    /// Replies waiting to be sent (acks, status texts).
    pub fn drain_outbox(&mut self) -> Vec<MavMessage> {
        std::mem::take(&mut self.outbox)
    }
}

/// The simulated battery's capacity, mAh.
pub(crate) const BATTERY_MAH: f64 = 5000.0;

pub mod params;
mod telemetry;

pub use telemetry::{body_velocity_setpoint, command_long};

#[cfg(test)]
mod tests;
