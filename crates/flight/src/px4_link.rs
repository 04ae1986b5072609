//! The PX4 offboard link as a state machine: what to send when, and what PX4 said.
//!
//! It owns no socket and no clock: the real-time link thread and the lockstep harness call
//! [`Px4Link::on_message`] with what arrives and [`Px4Link::poll`] with `now`, and send
//! what `poll` returns. The rules it keeps (DESIGN.md, "PX4 offboard"):
//! - a companion HEARTBEAT at 1 Hz (type ONBOARD_CONTROLLER, autopilot INVALID, component
//!   191, the vehicle's system id);
//! - SET_POSITION_TARGET_LOCAL_NED in BODY_NED with type_mask 1479 (velocity and yaw rate),
//!   streamed at a fixed rate, re-sending the newest command; a command older than
//!   `runtime.setpoint_stale_s` becomes zero velocity (the failsafe table's "setpoints
//!   stale" row, kept here because only the link's own thread sees the control loop stop);
//! - OFFBOARD (DO_SET_MODE 1, 6) only after more than 1 s of streaming, and only when the
//!   mission asks: the link never re-enters OFFBOARD on its own;
//! - commands are retried until acknowledged (three tries), and refusals are reported;
//! - autopilot heartbeat lost is reported, on the failsafe table's "heartbeat lost" row
//!   (`runtime.heartbeat_timeout_s`), the same watchdog the supervisor lands on.

use mavlink::dialects::common::{
    COMMAND_LONG_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavFrame, MavLandedState, MavMessage, MavModeFlag,
    MavResult, MavState, MavType, SET_POSITION_TARGET_LOCAL_NED_DATA,
};

use common::avoidance::LocalPose;
use common::frames::{BodyVelocitySetpoint, Tilt};
use common::mission::{VehicleRequest, VehicleState};

use common::config::{Config, LinkSection};
use common::supervisor::failsafe::{Action, Condition, Row, Table};
pub use groundlink::px4::COMPANION_COMPONENT;
use groundlink::px4::{FORCE_DISARM, auto_mode, main_mode, main_of, sub_of, velocity_yaw_rate_mask};

/// What the link keeps to: the `[link]` section, and the two rows of the supervisor's
/// failsafe table that it applies itself.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkParams {
    pub link: LinkSection,
    pub heartbeat_lost: Row,
    pub setpoints_stale: Row,
}

impl LinkParams {
    pub fn of(config: &Config) -> LinkParams {
        let table = Table::new(&config.runtime, config.mission.failsafe);
        LinkParams {
            link: config.link.clone(),
            heartbeat_lost: table.row(Condition::HeartbeatLost).clone(),
            setpoints_stale: table.row(Condition::SetpointsStale).clone(),
        }
    }
}

impl Default for LinkParams {
    fn default() -> Self {
        LinkParams::of(&Config::default())
    }
}

/// The companion computer's HEARTBEAT (ONBOARD_CONTROLLER, autopilot INVALID), on the PX4
/// link and on the ground link alike.
pub fn companion_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// Something the link wants the runtime to know.
#[derive(Debug, Clone, PartialEq)]
pub enum LinkEvent {
    HeartbeatLost,
    HeartbeatRegained,
    CommandRefused { command: String, result: String },
    CommandTimedOut { command: String },
    LeftOffboard { main_mode: u8 },
    StatusText(String),
}

#[derive(Debug, Clone, PartialEq)]
struct PendingCommand {
    command: MavCmd,
    params: [f32; 7],
    sent_at: Option<f64>,
    tries: u32,
}

/// What PX4 last reported.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AutopilotState {
    pub heartbeat_s: Option<f64>,
    pub armed: bool,
    pub main_mode: u8,
    pub sub_mode: u8,
    pub landed: bool,
    /// Height above the local origin (the takeoff point), m.
    pub altitude_m: f64,
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub yaw_rad: f64,
    /// Local position (NED) and velocity, from LOCAL_POSITION_NED.
    pub position_ned: [f64; 3],
    pub velocity_ned: [f64; 3],
    /// A LOCAL_POSITION_NED has arrived (the position above means something).
    pub has_local_position: bool,
    /// Yaw rate, from ATTITUDE's yawspeed, rad/s.
    pub yaw_rate_rad_s: f64,
    pub battery_pct: i8,
    pub battery_v: f64,
    /// A simulator's ground truth, from SIM_STATE (only a simulated autopilot sends it):
    /// for a simulated camera, which must draw what is, not what PX4 believes. The flight
    /// software never flies on it.
    pub sim_truth: Option<SimTruth>,
}

/// The true pose SIM_STATE carries: position (NED, m) from latitude and longitude around
/// 0°, 0° on a flat earth (as `sim px4` encodes it), roll, pitch, yaw and body rates.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SimTruth {
    pub position_ned: [f64; 3],
    pub rpy_rad: [f64; 3],
    pub rates_rad_s: [f64; 3],
}

/// The offboard link's state.
#[derive(Debug, Clone)]
pub struct Px4Link {
    pub params: LinkParams,
    pub autopilot: AutopilotState,
    command: Option<(f64, BodyVelocitySetpoint)>,
    stream_since_s: Option<f64>,
    next_setpoint_s: f64,
    next_heartbeat_s: f64,
    offboard_wanted: bool,
    pending: Vec<PendingCommand>,
    events: Vec<LinkEvent>,
    heartbeat_lost: bool,
    was_offboard: bool,
    /// A land was asked for and PX4 has neither acknowledged it nor been seen landing or
    /// disarmed: when its heartbeat returns after a loss, the land is sent again (one asked
    /// for during a link outage would otherwise time out and leave the vehicle hovering).
    land_unconfirmed: bool,
    /// Setpoints sent (for rate checks and link statistics).
    pub setpoints_sent: u64,
}

impl Px4Link {
    pub fn new(params: LinkParams) -> Px4Link {
        Px4Link {
            params,
            autopilot: AutopilotState::default(),
            command: None,
            stream_since_s: None,
            next_setpoint_s: 0.0,
            next_heartbeat_s: 0.0,
            offboard_wanted: false,
            pending: Vec::new(),
            events: Vec::new(),
            heartbeat_lost: false,
            land_unconfirmed: false,
            was_offboard: false,
            setpoints_sent: 0,
        }
    }

    /// The vehicle as the mission sees it.
    pub fn vehicle_state(&self) -> VehicleState {
        VehicleState {
            armed: self.autopilot.armed,
            offboard: self.autopilot.main_mode == main_mode::OFFBOARD,
            landed: self.autopilot.landed,
            altitude_m: self.autopilot.altitude_m,
            pose: self.autopilot.has_local_position.then(|| LocalPose {
                north_m: self.autopilot.position_ned[0],
                east_m: self.autopilot.position_ned[1],
                yaw_rad: self.autopilot.yaw_rad,
            }),
        }
    }

    /// Roll and pitch for de-rotation.
    pub fn tilt(&self) -> Tilt {
        Tilt { roll_rad: self.autopilot.roll_rad, pitch_rad: self.autopilot.pitch_rad }
    }

    /// The newest command from the mission (re-sent until replaced or stale).
    pub fn set_command(&mut self, now_s: f64, sp: BodyVelocitySetpoint) {
        self.command = Some((now_s, sp));
        if self.stream_since_s.is_none() {
            self.stream_since_s = Some(now_s);
        }
    }

    /// Stops the setpoint stream (the mission no longer commands the vehicle).
    pub fn stop_stream(&mut self) {
        self.command = None;
        self.stream_since_s = None;
        self.offboard_wanted = false;
    }

    /// A request from the mission.
    pub fn request(&mut self, req: VehicleRequest) {
        match req {
            VehicleRequest::Arm => {
                self.queue(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
            }
            // Sent from `poll` once the stream has run long enough.
            VehicleRequest::StartOffboard => self.offboard_wanted = true,
            VehicleRequest::Land => {
                self.offboard_wanted = false;
                self.land_unconfirmed = true;
                self.queue(MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]);
            }
            VehicleRequest::Kill => self.kill(),
        }
    }

    /// Force disarm (kill), whatever the vehicle is doing.
    pub fn kill(&mut self) {
        self.queue(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0, FORCE_DISARM, 0.0, 0.0, 0.0, 0.0, 0.0]);
    }

    fn queue(&mut self, command: MavCmd, params: [f32; 7]) {
        self.pending.retain(|p| p.command != command);
        self.pending.push(PendingCommand { command, params, sent_at: None, tries: 0 });
    }

    /// Events since the last call.
    pub fn take_events(&mut self) -> Vec<LinkEvent> {
        std::mem::take(&mut self.events)
    }

    /// Whether OFFBOARD has been asked for and not yet confirmed.
    pub fn offboard_pending(&self) -> bool {
        self.offboard_wanted
    }

    /// Feeds a message from the autopilot.
    pub fn on_message(&mut self, now_s: f64, component: u8, msg: &MavMessage) {
        match msg {
            MavMessage::HEARTBEAT(hb) if hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID && component == 1 => {
                let a = &mut self.autopilot;
                a.heartbeat_s = Some(now_s);
                a.armed = hb.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                a.main_mode = main_of(hb.custom_mode);
                a.sub_mode = sub_of(hb.custom_mode);
                let offboard = a.main_mode == main_mode::OFFBOARD;
                if offboard {
                    // OFFBOARD confirmed: the request is done.
                    self.offboard_wanted = false;
                } else if self.was_offboard {
                    self.events.push(LinkEvent::LeftOffboard { main_mode: a.main_mode });
                }
                self.was_offboard = offboard;
                let landing = a.main_mode == main_mode::AUTO && a.sub_mode == auto_mode::LAND;
                let armed = a.armed;
                if landing || !armed {
                    self.land_unconfirmed = false;
                }
                if self.heartbeat_lost {
                    self.heartbeat_lost = false;
                    self.events.push(LinkEvent::HeartbeatRegained);
                    if self.land_unconfirmed && !self.pending.iter().any(|p| p.command == MavCmd::MAV_CMD_NAV_LAND) {
                        self.queue(MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]);
                    }
                }
            }
            MavMessage::ATTITUDE(a) => {
                self.autopilot.roll_rad = f64::from(a.roll);
                self.autopilot.pitch_rad = f64::from(a.pitch);
                self.autopilot.yaw_rad = f64::from(a.yaw);
                self.autopilot.yaw_rate_rad_s = f64::from(a.yawspeed);
            }
            MavMessage::LOCAL_POSITION_NED(p) => {
                self.autopilot.altitude_m = -f64::from(p.z);
                self.autopilot.position_ned = [f64::from(p.x), f64::from(p.y), f64::from(p.z)];
                self.autopilot.velocity_ned = [f64::from(p.vx), f64::from(p.vy), f64::from(p.vz)];
                self.autopilot.has_local_position = true;
            }
            MavMessage::SIM_STATE(s) => {
                let m_per_deg = groundlink::px4::SIM_STATE_M_PER_DEG;
                self.autopilot.sim_truth = Some(SimTruth {
                    position_ned: [f64::from(s.lat) * m_per_deg, f64::from(s.lon) * m_per_deg, -f64::from(s.alt)],
                    rpy_rad: [f64::from(s.roll), f64::from(s.pitch), f64::from(s.yaw)],
                    rates_rad_s: [f64::from(s.xgyro), f64::from(s.ygyro), f64::from(s.zgyro)],
                });
            }
            MavMessage::EXTENDED_SYS_STATE(e) => {
                self.autopilot.landed = e.landed_state == MavLandedState::MAV_LANDED_STATE_ON_GROUND;
            }
            MavMessage::SYS_STATUS(s) => {
                self.autopilot.battery_pct = s.battery_remaining;
                self.autopilot.battery_v = f64::from(s.voltage_battery) / 1000.0;
            }
            MavMessage::COMMAND_ACK(ack) => {
                if ack.command == MavCmd::MAV_CMD_NAV_LAND && ack.result == MavResult::MAV_RESULT_ACCEPTED {
                    self.land_unconfirmed = false;
                }
                if let Some(i) = self.pending.iter().position(|p| p.command == ack.command) {
                    let p = self.pending.remove(i);
                    if ack.result != MavResult::MAV_RESULT_ACCEPTED && ack.result != MavResult::MAV_RESULT_IN_PROGRESS {
                        if p.command == MavCmd::MAV_CMD_DO_SET_MODE {
                            // Keep asking while the mission wants OFFBOARD (PX4 may still be
                            // counting the stream); the retries below bound it.
                            self.events.push(LinkEvent::CommandRefused {
                                command: "OFFBOARD".into(),
                                result: format!("{:?}", ack.result),
                            });
                        } else {
                            self.events.push(LinkEvent::CommandRefused {
                                command: format!("{:?}", p.command),
                                result: format!("{:?}", ack.result),
                            });
                        }
                    }
                }
            }
            MavMessage::STATUSTEXT(t) => {
                let text = t.text.to_str().unwrap_or("").trim_end_matches('\0').to_string();
                self.events.push(LinkEvent::StatusText(text));
            }
            _ => {}
        }
    }

    // MAVLink marks BODY_NED deprecated for BODY_FRD; PX4's offboard uses frame 8.
    #[allow(deprecated)]
    fn setpoint(&self, time_boot_ms: u32, sp: &BodyVelocitySetpoint) -> MavMessage {
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms,
            x: 0.0,
            y: 0.0,
            z: 0.0,
            vx: sp.forward_m_s as f32,
            vy: sp.right_m_s as f32,
            vz: sp.down_m_s as f32,
            afx: 0.0,
            afy: 0.0,
            afz: 0.0,
            yaw: 0.0,
            yaw_rate: sp.yaw_rate_rad_s as f32,
            type_mask: velocity_yaw_rate_mask(),
            target_system: self.params.link.target_system,
            target_component: 1,
            coordinate_frame: MavFrame::MAV_FRAME_BODY_NED,
        })
    }

    fn command_long(&self, c: &PendingCommand) -> MavMessage {
        let p = c.params;
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command: c.command,
            target_system: self.params.link.target_system,
            target_component: 1,
            confirmation: c.tries.min(255) as u8,
        })
    }

    /// What to send now.
    pub fn poll(&mut self, now_s: f64) -> Vec<MavMessage> {
        let mut out = Vec::new();
        if now_s >= self.next_heartbeat_s {
            out.push(companion_heartbeat());
            self.next_heartbeat_s = now_s + 1.0;
        }
        // Autopilot heartbeat watchdog.
        let lost = self.autopilot.heartbeat_s.is_some_and(|t| self.params.heartbeat_lost.exceeded(now_s - t));
        if lost && !self.heartbeat_lost {
            self.heartbeat_lost = true;
            self.events.push(LinkEvent::HeartbeatLost);
        }
        // The setpoint stream, at a fixed rate, newest command, stale → zero.
        if let Some((t, sp)) = self.command
            && now_s >= self.next_setpoint_s
        {
            let stale = &self.params.setpoints_stale;
            let sp =
                if stale.exceeded(now_s - t) && stale.action == Action::Hold { BodyVelocitySetpoint::HOLD } else { sp };
            out.push(self.setpoint((now_s * 1000.0) as u32, &sp));
            self.setpoints_sent += 1;
            let period = 1.0 / self.params.link.setpoint_rate_hz;
            // Keep the phase, but never fall behind by more than one period.
            self.next_setpoint_s = (self.next_setpoint_s + period).max(now_s);
        }
        // OFFBOARD once the stream has run long enough, and only while wanted.
        let streamed = self.stream_since_s.is_some_and(|t| now_s - t > self.params.link.stream_before_offboard_s);
        if self.offboard_wanted && streamed && !self.pending.iter().any(|p| p.command == MavCmd::MAV_CMD_DO_SET_MODE) {
            self.pending.push(PendingCommand {
                command: MavCmd::MAV_CMD_DO_SET_MODE,
                params: [1.0, f32::from(main_mode::OFFBOARD), 0.0, 0.0, 0.0, 0.0, 0.0],
                sent_at: None,
                tries: 0,
            });
        }
        // Commands: send, retry, give up.
        let mut timed_out = Vec::new();
        for i in 0..self.pending.len() {
            let due = self.pending[i].sent_at.is_none_or(|t| now_s - t >= self.params.link.retry_after_s);
            if !due {
                continue;
            }
            if self.pending[i].tries >= self.params.link.retries {
                timed_out.push(i);
                continue;
            }
            out.push(self.command_long(&self.pending[i]));
            self.pending[i].sent_at = Some(now_s);
            self.pending[i].tries += 1;
        }
        for i in timed_out.into_iter().rev() {
            let p = self.pending.remove(i);
            if p.command == MavCmd::MAV_CMD_DO_SET_MODE {
                self.offboard_wanted = false;
            }
            self.events.push(LinkEvent::CommandTimedOut { command: format!("{:?}", p.command) });
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::COMMAND_ACK_DATA;

    fn setpoints(msgs: &[MavMessage]) -> usize {
        msgs.iter().filter(|m| matches!(m, MavMessage::SET_POSITION_TARGET_LOCAL_NED(_))).count()
    }

    #[test]
    fn heartbeat_is_a_companion_at_one_hertz() {
        let mut l = Px4Link::new(LinkParams::default());
        let mut beats = 0;
        for k in 0..300 {
            for m in l.poll(k as f64 * 0.01) {
                if let MavMessage::HEARTBEAT(hb) = m {
                    assert_eq!(hb.mavtype, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
                    assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_INVALID);
                    beats += 1;
                }
            }
        }
        assert_eq!(beats, 3, "t = 0, 1, 2 s");
    }

    #[test]
    fn stream_rate_frame_mask_and_staleness() {
        let mut l = Px4Link::new(LinkParams::default());
        let sp = BodyVelocitySetpoint { forward_m_s: 0.4, right_m_s: 0.0, down_m_s: 0.0, yaw_rate_rad_s: 0.1 };
        l.set_command(0.0, sp);
        let mut sent = vec![];
        for k in 0..=100 {
            sent.extend(l.poll(k as f64 * 0.01));
        }
        assert!((30..=31).contains(&setpoints(&sent)), "30 Hz over 1 s: {}", setpoints(&sent));
        let last = sent.iter().rev().find_map(|m| match m {
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(s) => Some(s.clone()),
            _ => None,
        });
        let s = last.expect("a setpoint");
        #[allow(deprecated)]
        let body_ned = MavFrame::MAV_FRAME_BODY_NED;
        assert_eq!(s.coordinate_frame, body_ned);
        assert_eq!(s.type_mask.bits(), 1479);
        assert_eq!(s.vx, 0.0, "the command from t = 0 is stale after 0.5 s: zero velocity");
    }

    #[test]
    fn offboard_is_asked_only_after_the_stream_and_only_once() {
        let mut l = Px4Link::new(LinkParams::default());
        l.request(VehicleRequest::StartOffboard);
        let mut first_mode = None;
        for k in 0..300 {
            let t = k as f64 * 0.01;
            l.set_command(t, BodyVelocitySetpoint::HOLD);
            for m in l.poll(t) {
                if let MavMessage::COMMAND_LONG(c) = m
                    && c.command == MavCmd::MAV_CMD_DO_SET_MODE
                {
                    first_mode.get_or_insert(t);
                    // PX4 accepts and reports OFFBOARD.
                    l.on_message(
                        t,
                        1,
                        &MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                            command: c.command,
                            result: MavResult::MAV_RESULT_ACCEPTED,
                        }),
                    );
                    let hb = HEARTBEAT_DATA {
                        custom_mode: 6 << 16,
                        mavtype: MavType::MAV_TYPE_QUADROTOR,
                        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
                        base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
                        system_status: MavState::MAV_STATE_ACTIVE,
                        mavlink_version: 3,
                    };
                    l.on_message(t, 1, &MavMessage::HEARTBEAT(hb));
                }
            }
        }
        let t = first_mode.expect("OFFBOARD requested");
        assert!(t > 1.0, "after more than 1 s of setpoints: {t}");
        // The pilot switches to POSCTL: the link reports it and does not ask again.
        let hb = HEARTBEAT_DATA {
            custom_mode: 3 << 16,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        };
        l.on_message(3.0, 1, &MavMessage::HEARTBEAT(hb));
        assert!(l.take_events().contains(&LinkEvent::LeftOffboard { main_mode: 3 }));
        for k in 0..300 {
            let t = 3.0 + k as f64 * 0.01;
            l.set_command(t, BodyVelocitySetpoint::HOLD);
            let again = l
                .poll(t)
                .iter()
                .any(|m| matches!(m, MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_SET_MODE));
            assert!(!again, "never re-enters OFFBOARD on its own");
        }
    }

    #[test]
    fn commands_retry_then_time_out_and_heartbeat_loss_is_reported() {
        let mut l = Px4Link::new(LinkParams::default());
        l.request(VehicleRequest::Arm);
        let mut arms = 0;
        l.on_message(0.0, 1, &Px4Link::new(LinkParams::default()).heartbeat_of_px4());
        for k in 0..400 {
            arms += l.poll(k as f64 * 0.01).iter().filter(|m| matches!(m, MavMessage::COMMAND_LONG(_))).count();
        }
        assert_eq!(arms, 3, "three tries");
        let ev = l.take_events();
        assert!(ev.iter().any(|e| matches!(e, LinkEvent::CommandTimedOut { .. })), "{ev:?}");
        assert!(ev.contains(&LinkEvent::HeartbeatLost), "{ev:?}");
    }

    #[test]
    fn a_land_lost_in_a_link_outage_is_sent_again_when_the_link_returns() {
        let mut l = Px4Link::new(LinkParams::default());
        let armed_hold = |l: &Px4Link| match l.heartbeat_of_px4() {
            MavMessage::HEARTBEAT(mut hb) => {
                hb.base_mode = MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
                hb.custom_mode = (u32::from(auto_mode::LOITER) << 24) | (u32::from(main_mode::AUTO) << 16);
                MavMessage::HEARTBEAT(hb)
            }
            m => m,
        };
        l.on_message(0.0, 1, &armed_hold(&l));
        l.request(VehicleRequest::Land);
        let lands = |msgs: Vec<MavMessage>| {
            msgs.iter()
                .filter(|m| matches!(m, MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_NAV_LAND))
                .count()
        };
        // The link is down: three tries, then it times out.
        let mut sent = 0;
        for k in 0..500 {
            sent += lands(l.poll(k as f64 * 0.01));
        }
        assert_eq!(sent, 3);
        // PX4 is heard again, still armed and hovering: the land goes out again.
        l.on_message(5.0, 1, &armed_hold(&l));
        assert_eq!(lands(l.poll(5.0)), 1, "sent again once the heartbeat is back");
        l.on_message(
            5.1,
            1,
            &MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command: MavCmd::MAV_CMD_NAV_LAND,
                result: MavResult::MAV_RESULT_ACCEPTED,
            }),
        );
        // Accepted: a later outage does not send it again.
        let mut later = 0;
        for k in 0..500 {
            later += lands(l.poll(5.2 + k as f64 * 0.01));
        }
        l.on_message(10.3, 1, &armed_hold(&l));
        later += lands(l.poll(10.3));
        assert_eq!(later, 0);
    }

    impl Px4Link {
        fn heartbeat_of_px4(&self) -> MavMessage {
            MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 3 << 16,
                mavtype: MavType::MAV_TYPE_QUADROTOR,
                autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
                base_mode: MavModeFlag::empty(),
                system_status: MavState::MAV_STATE_STANDBY,
                mavlink_version: 3,
            })
        }
    }
}
