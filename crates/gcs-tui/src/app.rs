//! The ground station's state: what the link has told us, what the operator asked for, and
//! what the keys do. No terminal and no socket here, so every key and every message can be
//! tested directly; `now_s` is seconds on the caller's clock.

use std::collections::{HashMap, VecDeque};

use mavlink::dialects::common::{MavMessage, MavModeFlag, MavResult};

use groundlink::dialect::ibvs_drone::{
    IBVS_AVOIDANCE_DATA, IBVS_AVOIDANCE_MODE_DATA, IBVS_LINK_STATS_DATA, IBVS_MISSION_STATUS_DATA, MavMessage as Ibvs,
};
use groundlink::{AIR_COMPONENT, AUTOPILOT_COMPONENT, Counters, GroundCommand, GroundMessage, Rejection};

/// Data older than this is drawn as stale.
pub const STALE_AFTER_S: f64 = 1.5;
/// With nothing received for this long the link is "no link".
pub const LINK_LOST_AFTER_S: f64 = 3.0;
/// The IBVS chart's time window.
pub const HISTORY_S: f64 = 20.0;
/// A command without an ACK is sent again after this long, up to `COMMAND_TRIES` times.
pub const RETRY_AFTER_S: f64 = 1.0;
pub const COMMAND_TRIES: u8 = 3;
const EVENTS_KEPT: usize = 200;

/// What a key press can open on top of the main screen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Overlay {
    None,
    Help,
    /// Asks y/n before a dangerous command (arm, kill).
    Confirm(GroundCommand),
    /// Asks again before arming past a FAIL of `air doctor` (the line it failed on).
    ConfirmPastFail(GroundCommand),
}

/// The autopilot as relayed by `air`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Vehicle {
    pub heartbeat_s: Option<f64>,
    pub armed: bool,
    pub custom_mode: u32,
    pub battery_pct: Option<i8>,
    pub battery_v: Option<f64>,
    pub altitude_m: Option<f64>,
    pub landed: Option<bool>,
    pub roll_deg: f64,
    pub pitch_deg: f64,
    pub yaw_deg: f64,
    pub position_s: Option<f64>,
}

/// Packet loss from MAVLink sequence numbers, per sending component.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct SequenceTrack {
    last: Option<u8>,
    received: u64,
    lost: u64,
}

impl SequenceTrack {
    fn see(&mut self, seq: u8) {
        if let Some(last) = self.last {
            let gap = seq.wrapping_sub(last).wrapping_sub(1);
            // A big jump backwards is a restart, not 200 lost packets.
            if gap < 128 {
                self.lost += u64::from(gap);
            }
        }
        self.last = Some(seq);
        self.received += 1;
    }
}

/// A command sent and not yet answered.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pending {
    sent_s: f64,
    tries: u8,
}

/// One line of the event log.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub time_s: f64,
    pub text: String,
    pub warning: bool,
}

/// Everything the screen shows.
#[derive(Debug, Clone)]
pub struct App {
    /// Where the link points, as typed (`udp:HOST:PORT`).
    pub target: String,
    pub signed: bool,
    pub overlay: Overlay,
    pub quit: bool,
    pub last_rx_s: Option<f64>,
    pub air_heartbeat_s: Option<f64>,
    pub vehicle: Vehicle,
    pub status: Option<(f64, IBVS_MISSION_STATUS_DATA)>,
    pub avoidance: Option<(f64, IBVS_AVOIDANCE_DATA)>,
    /// Which avoidance rule acts (an older `air` sends none).
    pub avoidance_mode: Option<(f64, IBVS_AVOIDANCE_MODE_DATA)>,
    pub air_stats: Option<(f64, IBVS_LINK_STATS_DATA)>,
    /// (time, error xn yn an yaw, norm), newest last.
    pub history: VecDeque<(f64, [f64; 4], f64)>,
    pub events: VecDeque<Event>,
    /// This end's decode counters (what `air` sent that did not verify).
    pub rx: Counters,
    sequences: HashMap<u8, SequenceTrack>,
    pending: HashMap<&'static str, (GroundCommand, Pending)>,
    link_up: bool,
    /// The FAIL line of the pre-flight doctor `air` sent when this station connected
    /// (`doctor FAIL: ...`); arming past it asks twice.
    pub doctor_fail: Option<String>,
}

impl App {
    pub fn new(target: &str, signed: bool) -> App {
        App {
            target: target.to_string(),
            signed,
            overlay: Overlay::None,
            quit: false,
            last_rx_s: None,
            air_heartbeat_s: None,
            vehicle: Vehicle::default(),
            status: None,
            avoidance: None,
            avoidance_mode: None,
            air_stats: None,
            history: VecDeque::new(),
            events: VecDeque::new(),
            rx: Counters::default(),
            sequences: HashMap::new(),
            pending: HashMap::new(),
            link_up: false,
            doctor_fail: None,
        }
    }

    /// Adds a line to the event log.
    pub fn log(&mut self, now_s: f64, text: impl Into<String>, warning: bool) {
        self.events.push_back(Event { time_s: now_s, text: text.into(), warning });
        while self.events.len() > EVENTS_KEPT {
            self.events.pop_front();
        }
    }

    /// Whether anything arrived within [`LINK_LOST_AFTER_S`].
    pub fn linked(&self, now_s: f64) -> bool {
        self.last_rx_s.is_some_and(|t| now_s - t < LINK_LOST_AFTER_S)
    }

    /// Lost packets over received + lost, all components together, in [0, 1].
    pub fn loss(&self) -> f64 {
        let (rx, lost) = self.sequences.values().fold((0, 0), |(r, l), s| (r + s.received, l + s.lost));
        if rx + lost == 0 { 0.0 } else { lost as f64 / (rx + lost) as f64 }
    }

    /// Whether `t` (when a value arrived) is too old to trust.
    pub fn stale(t: f64, now_s: f64) -> bool {
        now_s - t > STALE_AFTER_S
    }

    /// A key press; returns the command to send, if any.
    pub fn on_key(&mut self, key: Key, now_s: f64) -> Option<GroundCommand> {
        if key == Key::CtrlC {
            self.quit = true;
            return None;
        }
        // Abort is never more than one key away, whatever is open.
        if matches!(key, Key::Char('x') | Key::Char(' ')) {
            if let Overlay::Confirm(c) = self.overlay {
                self.log(now_s, format!("{} cancelled", c.name()), false);
            }
            self.overlay = Overlay::None;
            return self.command(GroundCommand::Abort, now_s);
        }
        match self.overlay {
            Overlay::Confirm(c) | Overlay::ConfirmPastFail(c) => {
                let first = matches!(self.overlay, Overlay::Confirm(_));
                self.overlay = Overlay::None;
                if !matches!(key, Key::Char('y') | Key::Char('Y')) {
                    self.log(now_s, format!("{} cancelled", c.name()), false);
                    return None;
                }
                // Past a doctor FAIL, arming takes a second yes.
                if first && c == GroundCommand::Arm && self.doctor_fail.is_some() {
                    self.overlay = Overlay::ConfirmPastFail(c);
                    return None;
                }
                if !first {
                    self.log(now_s, format!("{} confirmed twice past the doctor's FAIL", c.name()), true);
                }
                self.command(c, now_s)
            }
            Overlay::Help => {
                if matches!(key, Key::Char('?') | Key::Esc | Key::Char('q')) {
                    self.overlay = Overlay::None;
                }
                None
            }
            Overlay::None => match key {
                Key::Char('?') => {
                    self.overlay = Overlay::Help;
                    None
                }
                Key::Char('q') => {
                    self.quit = true;
                    None
                }
                Key::Char('a') => {
                    self.overlay = Overlay::Confirm(GroundCommand::Arm);
                    None
                }
                Key::Char('K') => {
                    self.overlay = Overlay::Confirm(GroundCommand::Kill);
                    None
                }
                Key::Char('s') => self.command(GroundCommand::Start, now_s),
                Key::Char('l') => self.command(GroundCommand::Land, now_s),
                _ => None,
            },
        }
    }

    fn command(&mut self, c: GroundCommand, now_s: f64) -> Option<GroundCommand> {
        self.pending.insert(c.name(), (c, Pending { sent_s: now_s, tries: 1 }));
        self.log(now_s, format!("{} sent", c.name()), false);
        Some(c)
    }

    /// Commands to send again now, with their attempt number; gives up after
    /// [`COMMAND_TRIES`] and says so.
    pub fn due_retries(&mut self, now_s: f64) -> Vec<(GroundCommand, u8)> {
        let mut out = Vec::new();
        let mut gave_up = Vec::new();
        for (name, (c, p)) in self.pending.iter_mut() {
            if now_s - p.sent_s < RETRY_AFTER_S {
                continue;
            }
            if p.tries >= COMMAND_TRIES {
                gave_up.push(*name);
                continue;
            }
            out.push((*c, p.tries));
            p.tries += 1;
            p.sent_s = now_s;
        }
        for name in gave_up {
            self.pending.remove(name);
            self.log(now_s, format!("{name}: no answer from air after {COMMAND_TRIES} tries"), true);
        }
        out.sort_by_key(|(c, _)| c.name());
        out
    }

    /// Commands waiting for an ACK.
    pub fn pending(&self) -> Vec<GroundCommand> {
        let mut v: Vec<_> = self.pending.values().map(|(c, _)| *c).collect();
        v.sort_by_key(|c| c.name());
        v
    }

    /// A frame the codec refused.
    pub fn on_rejected(&mut self, r: Rejection, now_s: f64) {
        let first = self.rx.rx_rejected() == 0;
        if first {
            self.log(now_s, format!("rejected a packet from air: {r} (check --key)"), true);
        }
    }

    /// Time passes: notices a lost link.
    pub fn tick(&mut self, now_s: f64) {
        let linked = self.linked(now_s);
        if self.link_up && !linked {
            self.log(now_s, "link lost: nothing from air for 3 s (still trying)", true);
        }
        self.link_up = linked;
        while self.history.front().is_some_and(|(t, _, _)| now_s - t > HISTORY_S) {
            self.history.pop_front();
        }
    }

    /// A verified message from the vehicle.
    pub fn on_message(&mut self, now_s: f64, component: u8, sequence: u8, msg: &GroundMessage) {
        if !self.link_up {
            self.log(now_s, "link up", false);
            self.link_up = true;
        }
        self.last_rx_s = Some(self.last_rx_s.map_or(now_s, |t| t.max(now_s)));
        self.sequences.entry(component).or_default().see(sequence);
        match msg {
            GroundMessage::Ibvs(Ibvs::IBVS_MISSION_STATUS(s)) => {
                if s.error_norm.is_finite() {
                    let e = s.error.map(f64::from);
                    self.history.push_back((now_s, e, f64::from(s.error_norm)));
                }
                self.status = Some((now_s, s.clone()));
            }
            GroundMessage::Ibvs(Ibvs::IBVS_AVOIDANCE(a)) => self.avoidance = Some((now_s, a.clone())),
            GroundMessage::Ibvs(Ibvs::IBVS_AVOIDANCE_MODE(a)) => self.avoidance_mode = Some((now_s, a.clone())),
            GroundMessage::Ibvs(Ibvs::IBVS_LINK_STATS(l)) => self.air_stats = Some((now_s, l.clone())),
            GroundMessage::Std(m) => self.on_standard(now_s, component, m),
        }
    }

    fn on_standard(&mut self, now_s: f64, component: u8, m: &MavMessage) {
        let v = &mut self.vehicle;
        match m {
            MavMessage::HEARTBEAT(h) if component == AUTOPILOT_COMPONENT => {
                v.heartbeat_s = Some(now_s);
                v.armed = h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                v.custom_mode = h.custom_mode;
            }
            MavMessage::HEARTBEAT(_) if component == AIR_COMPONENT => self.air_heartbeat_s = Some(now_s),
            MavMessage::SYS_STATUS(s) => {
                v.battery_pct = (s.battery_remaining >= 0).then_some(s.battery_remaining);
                v.battery_v = (s.voltage_battery != u16::MAX).then(|| f64::from(s.voltage_battery) / 1000.0);
            }
            MavMessage::LOCAL_POSITION_NED(p) => {
                v.altitude_m = Some(-f64::from(p.z));
                v.position_s = Some(now_s);
            }
            MavMessage::ATTITUDE(a) => {
                v.roll_deg = f64::from(a.roll).to_degrees();
                v.pitch_deg = f64::from(a.pitch).to_degrees();
                v.yaw_deg = f64::from(a.yaw).to_degrees();
            }
            MavMessage::EXTENDED_SYS_STATE(e) => {
                v.landed = Some(e.landed_state == mavlink::dialects::common::MavLandedState::MAV_LANDED_STATE_ON_GROUND)
            }
            MavMessage::STATUSTEXT(t) => {
                let text = t.text.to_str().unwrap_or("(not UTF-8)").trim_end_matches('\0').to_string();
                let warning = (t.severity as u8) <= 4; // WARNING or worse
                // The pre-flight doctor's verdict, sent by air when this station connects.
                if let Some(rest) = text.strip_prefix("doctor ") {
                    self.doctor_fail = rest.starts_with("FAIL").then(|| text.clone());
                }
                self.log(now_s, text, warning);
            }
            MavMessage::COMMAND_ACK(a) => {
                let kill_asked = self.pending.contains_key(GroundCommand::Kill.name());
                if let Some(c) = GroundCommand::from_ack(a.command, kill_asked)
                    && self.pending.remove(c.name()).is_some()
                {
                    let accepted = a.result == MavResult::MAV_RESULT_ACCEPTED;
                    let text = if accepted {
                        format!("{}: accepted", c.name())
                    } else {
                        format!("{}: REFUSED ({:?})", c.name(), a.result)
                    };
                    self.log(now_s, text, !accepted);
                }
            }
            _ => {}
        }
    }
}

/// The keys the app understands, independent of the terminal library.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Key {
    Char(char),
    Esc,
    CtrlC,
    Other,
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{COMMAND_ACK_DATA, HEARTBEAT_DATA, MavSeverity};

    fn app() -> App {
        App::new("udp:127.0.0.1:14600", true)
    }

    #[test]
    fn every_key_in_the_main_screen() {
        let cases: [(Key, Option<GroundCommand>, Overlay, bool); 12] = [
            (Key::Char('?'), None, Overlay::Help, false),
            (Key::Char('q'), None, Overlay::None, true),
            (Key::CtrlC, None, Overlay::None, true),
            (Key::Char('a'), None, Overlay::Confirm(GroundCommand::Arm), false),
            (Key::Char('K'), None, Overlay::Confirm(GroundCommand::Kill), false),
            (Key::Char('k'), None, Overlay::None, false),
            (Key::Char('s'), Some(GroundCommand::Start), Overlay::None, false),
            (Key::Char('x'), Some(GroundCommand::Abort), Overlay::None, false),
            (Key::Char(' '), Some(GroundCommand::Abort), Overlay::None, false),
            (Key::Char('l'), Some(GroundCommand::Land), Overlay::None, false),
            (Key::Esc, None, Overlay::None, false),
            (Key::Other, None, Overlay::None, false),
        ];
        for (key, sends, overlay, quits) in cases {
            let mut a = app();
            assert_eq!(a.on_key(key, 1.0), sends, "{key:?}");
            assert_eq!(a.overlay, overlay, "{key:?}");
            assert_eq!(a.quit, quits, "{key:?}");
        }
    }

    fn text(severity: MavSeverity, text: &str) -> GroundMessage {
        MavMessage::STATUSTEXT(mavlink::dialects::common::STATUSTEXT_DATA { severity, text: text.into() }).into()
    }

    #[test]
    fn arming_past_a_doctor_fail_asks_twice() {
        let mut a = app();
        a.on_message(
            0.0,
            AIR_COMPONENT,
            1,
            &text(MavSeverity::MAV_SEVERITY_CRITICAL, "doctor FAIL: PX4 COM_OF_LOSS_T"),
        );
        assert!(a.doctor_fail.as_deref().is_some_and(|t| t.contains("COM_OF_LOSS_T")), "{:?}", a.doctor_fail);
        assert!(a.events.back().expect("logged").warning, "the FAIL is a warning line in the events panel");
        a.on_key(Key::Char('a'), 1.0);
        assert_eq!(a.on_key(Key::Char('y'), 1.1), None, "one yes is not enough past a FAIL");
        assert_eq!(a.overlay, Overlay::ConfirmPastFail(GroundCommand::Arm));
        assert_eq!(a.on_key(Key::Char('y'), 1.2), Some(GroundCommand::Arm));
        // A no at the second question cancels.
        a.on_key(Key::Char('a'), 2.0);
        a.on_key(Key::Char('y'), 2.1);
        assert_eq!(a.on_key(Key::Char('n'), 2.2), None);
        assert_eq!(a.overlay, Overlay::None);
        // Kill is never held back by the doctor.
        a.on_key(Key::Char('K'), 3.0);
        assert_eq!(a.on_key(Key::Char('y'), 3.1), Some(GroundCommand::Kill));
        // A later ok verdict (air restarted, fixed) clears it.
        a.on_message(4.0, AIR_COMPONENT, 2, &text(MavSeverity::MAV_SEVERITY_INFO, "doctor ok: 9 checks"));
        assert!(a.doctor_fail.is_none());
        a.on_key(Key::Char('a'), 4.1);
        assert_eq!(a.on_key(Key::Char('y'), 4.2), Some(GroundCommand::Arm));
    }

    #[test]
    fn confirm_prompt_sends_only_on_yes_and_abort_cuts_through() {
        for (cmd, open) in [(GroundCommand::Arm, 'a'), (GroundCommand::Kill, 'K')] {
            let mut a = app();
            a.on_key(Key::Char(open), 0.0);
            assert_eq!(a.on_key(Key::Char('y'), 0.1), Some(cmd));
            assert_eq!(a.overlay, Overlay::None);

            a.on_key(Key::Char(open), 0.2);
            assert_eq!(a.on_key(Key::Char('n'), 0.3), None);
            assert!(a.events.back().expect("logged").text.contains("cancelled"));
            a.on_key(Key::Char(open), 0.4);
            assert_eq!(a.on_key(Key::Esc, 0.5), None);
            a.on_key(Key::Char(open), 0.6);
            assert_eq!(a.on_key(Key::Char('s'), 0.7), None, "any other key cancels, it does not start");
            a.on_key(Key::Char(open), 0.8);
            assert_eq!(a.on_key(Key::Char('x'), 0.9), Some(GroundCommand::Abort));
            assert_eq!(a.overlay, Overlay::None);
        }
    }

    #[test]
    fn help_overlay_closes_and_keeps_abort_and_quit() {
        let mut a = app();
        a.on_key(Key::Char('?'), 0.0);
        assert_eq!(a.on_key(Key::Char('s'), 0.1), None, "keys under the overlay do nothing");
        assert_eq!(a.overlay, Overlay::Help);
        assert_eq!(a.on_key(Key::Char(' '), 0.2), Some(GroundCommand::Abort));
        a.on_key(Key::Char('?'), 0.3);
        a.on_key(Key::Char('q'), 0.4);
        assert_eq!((a.overlay, a.quit), (Overlay::None, false), "q closes the overlay first");
        a.on_key(Key::Char('?'), 0.5);
        a.on_key(Key::CtrlC, 0.6);
        assert!(a.quit);
    }

    #[test]
    fn commands_are_retried_then_given_up_and_acks_close_them() {
        let mut a = app();
        a.on_key(Key::Char('s'), 0.0);
        assert!(a.due_retries(0.5).is_empty());
        assert_eq!(a.due_retries(1.0), vec![(GroundCommand::Start, 1)]);
        assert_eq!(a.due_retries(2.0), vec![(GroundCommand::Start, 2)]);
        assert!(a.due_retries(3.0).is_empty());
        assert!(a.pending().is_empty());
        assert!(a.events.back().expect("logged").text.contains("no answer"));

        a.on_key(Key::Char('l'), 4.0);
        let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: mavlink::dialects::common::MavCmd::MAV_CMD_NAV_LAND,
            result: MavResult::MAV_RESULT_DENIED,
        });
        a.on_message(4.1, AIR_COMPONENT, 0, &ack.into());
        assert!(a.pending().is_empty());
        let last = a.events.back().expect("logged");
        assert!(last.text.contains("land: REFUSED") && last.warning, "{last:?}");
    }

    #[test]
    fn link_state_loss_and_staleness() {
        let mut a = app();
        assert!(!a.linked(0.0));
        let hb = GroundMessage::Std(MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
            custom_mode: groundlink::px4::custom_mode(6, 0),
            ..Default::default()
        }));
        for (i, seq) in [0u8, 1, 2, 5, 6].into_iter().enumerate() {
            a.on_message(i as f64 * 0.1, AUTOPILOT_COMPONENT, seq, &hb);
        }
        assert!(a.vehicle.armed);
        assert_eq!(groundlink::px4::mode_name(a.vehicle.custom_mode), "OFFBOARD");
        assert!((a.loss() - 2.0 / 7.0).abs() < 1e-9, "two of seven lost: {}", a.loss());
        assert!(a.linked(1.0));
        a.tick(4.0);
        assert!(!a.linked(4.0));
        assert!(a.events.back().expect("logged").text.contains("link lost"));
        assert!(App::stale(0.0, 2.0) && !App::stale(1.0, 2.0));
    }
}
