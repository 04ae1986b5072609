//! The ground link server: `air`'s end of the signed MAVLink link to `gcs-tui`.
//!
//! A `ground-link` thread owns the UDP socket. It never touches the mission: operator
//! commands go to the control loop through a bounded channel, and what it sends comes from
//! a latest-value snapshot the control loop publishes each frame, plus a bounded queue of
//! acknowledgements and texts. A slow or absent ground station therefore drops messages
//! (counted) and never stalls control.
//!
//! Sent to the last ground station whose packet was accepted:
//! - 10 Hz: IBVS_MISSION_STATUS, IBVS_AVOIDANCE (dialect), ATTITUDE, LOCAL_POSITION_NED;
//! - 1 Hz: HEARTBEAT relayed from PX4 (component 1, while PX4 is heard), `air`'s own
//!   HEARTBEAT (component 191), SYS_STATUS (battery), EXTENDED_SYS_STATE, IBVS_LINK_STATS;
//! - at once: COMMAND_ACK for every command, STATUSTEXT for refusals, mission events and
//!   PX4's own texts.

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context, Result};
use mavlink::dialects::common::{
    ATTITUDE_DATA, EXTENDED_SYS_STATE_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, MavAutopilot, MavLandedState,
    MavMessage, MavModeFlag, MavResult, MavSeverity, MavState, MavSysStatusSensor, MavType, MavVtolState,
    STATUSTEXT_DATA, SYS_STATUS_DATA,
};

use groundlink::dialect::ibvs_drone::{
    IBVS_AVOIDANCE_DATA, IBVS_AVOIDANCE_MODE_DATA, IBVS_LINK_STATS_DATA, IBVS_MISSION_STATUS_DATA, MavMessage as Ibvs,
};
use groundlink::{AIR_COMPONENT, AUTOPILOT_COMPONENT, Codec, Counters, GroundCommand, GroundMessage, VEHICLE_SYSTEM};

use common::avoidance::ObstacleReport;
use common::mission::{Mission, MissionOutput};

use crate::clock::Clock;
use crate::px4_link::AutopilotState;
use crate::slot::LatestSlot;

/// How the ground link is opened.
#[derive(Debug, Clone)]
pub struct GroundOptions {
    /// Where to listen (loopback by default; another interface only when asked).
    pub listen: SocketAddr,
    /// The shared signing key; `None` is `--insecure`.
    pub key: Option<[u8; 32]>,
    /// While this says so, the link neither hears nor sends anything (the simulator's
    /// `ground-link` fault: a radio out of range).
    pub silence: Option<Silence>,
    /// STATUSTEXTs sent to each ground station when it first connects: the pre-flight
    /// doctor's verdict (`air run`).
    pub greeting: Vec<(MavSeverity, String)>,
}

/// A condition under which the ground link is silent.
#[derive(Clone)]
pub struct Silence(pub Arc<dyn Fn() -> bool + Send + Sync>);

impl std::fmt::Debug for Silence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Silence(..)")
    }
}

/// The ground link as a user asks for it (the command line's `--ground`, `--key`,
/// `--insecure`, `--no-ground`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GroundSettings {
    /// Where to listen, HOST:PORT.
    pub listen: String,
    /// The signing key file (`None`: the default path).
    pub key: Option<std::path::PathBuf>,
    /// No message signing.
    pub insecure: bool,
    /// No ground link at all.
    pub disabled: bool,
}

impl GroundOptions {
    /// From what the user asked for; `None` when disabled. With `create_key` (the simulator),
    /// a missing key at the default path is generated; otherwise it must exist. With
    /// `optional` (the simulator flying on its own), a port in use is a warning, not an error.
    pub fn open(a: &GroundSettings, create_key: bool, optional: bool) -> Result<Option<GroundOptions>> {
        if a.disabled {
            return Ok(None);
        }
        let listen = groundlink::parse_socket_addr(&a.listen).with_context(|| format!("--ground {}", a.listen))?;
        if optional && UdpSocket::bind(listen).is_err() {
            eprintln!(
                "air: warning: the ground link is not opened: udp {listen} is in use (pick another with --ground); flying without it"
            );
            return Ok(None);
        }
        let key = if a.insecure {
            None
        } else {
            let path = a.key.clone().unwrap_or_else(groundlink::key::default_key_path);
            if create_key && a.key.is_none() && !path.exists() {
                groundlink::key::write_key(&path, false)?;
                eprintln!("air: wrote a new ground-link key to {} (gcs-tui reads it from there)", path.display());
            }
            Some(groundlink::key::read_key(&path).map_err(|e| {
                anyhow::Error::new(e)
                    .context("the ground link needs a key: `air keygen`, or --insecure, or --no-ground")
            })?)
        };
        Ok(Some(GroundOptions { listen, key, silence: None, greeting: Vec::new() }))
    }
}

/// What the control loop publishes every frame.
#[derive(Debug, Clone, Default)]
pub struct Snapshot {
    pub status: IBVS_MISSION_STATUS_DATA,
    pub avoidance: IBVS_AVOIDANCE_DATA,
    pub avoidance_mode: IBVS_AVOIDANCE_MODE_DATA,
    pub autopilot: AutopilotState,
    /// Seconds since PX4's last heartbeat (`None`: never heard).
    pub autopilot_heartbeat_age_s: Option<f64>,
    /// PX4 heard within the failsafe table's heartbeat limit: its state is relayed as a
    /// live vehicle (the supervisor's own watchdog decides, not a second one here).
    pub autopilot_alive: bool,
    pub frames_dropped: u64,
    pub setpoint_rate_hz: f64,
}

/// Sent as soon as possible, in order.
#[derive(Debug, Clone, PartialEq)]
pub enum Outgoing {
    Ack { command: GroundCommand, accepted: bool },
    Text { severity: MavSeverity, text: String },
}

/// What the link thread shares with the runtime.
#[derive(Debug, Default)]
struct Shared {
    counters: Counters,
    tx_dropped: u64,
    peer: Option<SocketAddr>,
    last_rejection: Option<(SocketAddr, groundlink::Rejection)>,
    /// The ground station the greeting went to last.
    greeted: Option<SocketAddr>,
}

/// The runtime's handle on the ground link.
pub struct GroundLink {
    /// Operator commands, in arrival order.
    pub commands: Receiver<GroundCommand>,
    snapshot: Arc<LatestSlot<Snapshot>>,
    out: SyncSender<Outgoing>,
    shared: Arc<Mutex<Shared>>,
    local: SocketAddr,
    signed: bool,
    thread: crate::workers::Worker,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl GroundLink {
    /// Binds the socket and starts the `ground-link` thread; it stops when `stop` is set.
    pub fn spawn(opts: &GroundOptions, clock: Arc<dyn Clock>, stop: Arc<AtomicBool>) -> Result<GroundLink> {
        let socket = UdpSocket::bind(opts.listen).with_context(|| {
            format!("cannot open the ground link on udp {} (in use? pick another with --ground)", opts.listen)
        })?;
        socket.set_read_timeout(Some(Duration::from_millis(20)))?;
        let local = socket.local_addr()?;
        let codec = match opts.key {
            Some(k) => Codec::signed(k, 1, VEHICLE_SYSTEM, AIR_COMPONENT),
            None => Codec::insecure(VEHICLE_SYSTEM, AIR_COMPONENT),
        };
        let (cmd_tx, commands) = sync_channel(16);
        let (out, out_rx) = sync_channel(64);
        let snapshot = LatestSlot::new();
        let shared = Arc::new(Mutex::new(Shared::default()));
        let mut server = Server {
            socket,
            codec,
            clock,
            commands: cmd_tx,
            outgoing: out_rx,
            snapshot: Arc::clone(&snapshot),
            shared: Arc::clone(&shared),
            next_fast_s: 0.0,
            next_slow_s: 0.0,
            relayed: None,
            silence: opts.silence.clone(),
            greeting: opts.greeting.clone(),
        };
        let thread = crate::workers::Worker::spawn("ground-link", move || {
            while !stop.load(Ordering::Relaxed) {
                server.turn();
            }
        })?;
        Ok(GroundLink { commands, snapshot, out, shared, local, signed: opts.key.is_some(), thread })
    }

    /// The address actually bound (useful with port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    pub fn is_signed(&self) -> bool {
        self.signed
    }

    /// Replaces what the 10 Hz and 1 Hz messages report.
    pub fn publish(&self, s: Snapshot) {
        self.snapshot.publish(s);
    }

    /// Queues an ACK or a text; drops it (counted) when the queue is full.
    pub fn send(&self, o: Outgoing) {
        if let Err(TrySendError::Full(_)) = self.out.try_send(o) {
            lock(&self.shared).tx_dropped += 1;
        }
    }

    /// A STATUSTEXT.
    pub fn text(&self, severity: MavSeverity, text: &str) {
        self.send(Outgoing::Text { severity, text: text.to_string() });
    }

    /// Whether a ground station has been accepted.
    pub fn peer(&self) -> Option<SocketAddr> {
        lock(&self.shared).peer
    }

    /// Codec counters (accepted and rejected packets).
    pub fn counters(&self) -> Counters {
        lock(&self.shared).counters
    }

    /// The last rejected packet's sender and reason, taken once.
    pub fn take_rejection(&self) -> Option<(SocketAddr, groundlink::Rejection)> {
        lock(&self.shared).last_rejection.take()
    }

    /// If the link's thread has died of a panic, its report (once).
    pub fn failure(&mut self) -> Option<String> {
        self.thread.failure()
    }

    /// Waits for the thread (after `stop` was set); its panic report, if it panicked.
    pub fn join(self) -> Option<String> {
        self.thread.join()
    }
}

/// The thread's side.
struct Server {
    socket: UdpSocket,
    codec: Codec,
    clock: Arc<dyn Clock>,
    commands: SyncSender<GroundCommand>,
    outgoing: Receiver<Outgoing>,
    snapshot: Arc<LatestSlot<Snapshot>>,
    shared: Arc<Mutex<Shared>>,
    next_fast_s: f64,
    next_slow_s: f64,
    /// Armed, modes and landed state last relayed: a change goes out at once.
    relayed: Option<(bool, u8, u8, bool)>,
    silence: Option<Silence>,
    greeting: Vec<(MavSeverity, String)>,
}

impl Server {
    fn turn(&mut self) {
        let mut buf = [0u8; 2048];
        let silent = self.silence.as_ref().is_some_and(|s| (s.0)());
        // At most 64 datagrams a turn: a flood (say, from a wrong key) cannot starve what
        // air sends.
        for _ in 0..64 {
            let Ok((n, from)) = self.socket.recv_from(&mut buf) else { break };
            if !silent {
                self.receive(&buf[..n], from);
            }
        }
        if silent {
            // Out of range: what air would send is lost too.
            while self.outgoing.try_recv().is_ok() {}
            return;
        }
        let peer = lock(&self.shared).peer;
        let Some(peer) = peer else {
            // Nobody to talk to: keep the queue from filling with stale texts.
            while self.outgoing.try_recv().is_ok() {}
            return;
        };
        // A ground station that just connected hears the pre-flight verdict first.
        let new_peer = {
            let mut sh = lock(&self.shared);
            let new = sh.greeted != Some(peer);
            sh.greeted = Some(peer);
            new
        };
        if new_peer {
            for (severity, text) in self.greeting.clone() {
                self.send(peer, AIR_COMPONENT, status_text(severity, &text).into());
            }
        }
        while let Ok(o) = self.outgoing.try_recv() {
            let msg = match o {
                Outgoing::Ack { command, accepted } => command.ack(accepted),
                Outgoing::Text { severity, text } => status_text(severity, &text),
            };
            self.send(peer, AIR_COMPONENT, msg.into());
        }
        let now = self.clock.now_s();
        let snap = self.snapshot.latest().map(|(_, s)| s);
        let Some(snap) = snap else { return };
        if now >= self.next_fast_s {
            self.next_fast_s = now + 0.1;
            self.send(peer, AIR_COMPONENT, Ibvs::IBVS_MISSION_STATUS(snap.status.clone()).into());
            self.send(peer, AIR_COMPONENT, Ibvs::IBVS_AVOIDANCE(snap.avoidance.clone()).into());
            self.send(peer, AIR_COMPONENT, Ibvs::IBVS_AVOIDANCE_MODE(snap.avoidance_mode.clone()).into());
            let a = &snap.autopilot;
            if a.heartbeat_s.is_some() {
                self.send(peer, AUTOPILOT_COMPONENT, attitude(ms(now), a).into());
                self.send(peer, AUTOPILOT_COMPONENT, local_position(ms(now), a).into());
            }
        }
        let a = &snap.autopilot;
        let vehicle = Some((a.armed, a.main_mode, a.sub_mode, a.landed));
        if now >= self.next_slow_s || vehicle != self.relayed {
            self.next_slow_s = now + 1.0;
            self.relayed = vehicle;
            if snap.autopilot_alive {
                self.send(peer, AUTOPILOT_COMPONENT, px4_heartbeat(a).into());
                self.send(peer, AUTOPILOT_COMPONENT, sys_status(a).into());
                self.send(peer, AUTOPILOT_COMPONENT, extended_sys_state(a).into());
            }
            self.send(peer, AIR_COMPONENT, crate::px4_link::companion_heartbeat().into());
            let stats = {
                let s = lock(&self.shared);
                IBVS_LINK_STATS_DATA {
                    time_boot_ms: ms(now),
                    ground_rx_ok: s.counters.rx_ok,
                    ground_rx_unsigned: s.counters.rx_unsigned,
                    ground_rx_bad_signature: s.counters.rx_bad_signature,
                    ground_rx_malformed: s.counters.rx_malformed,
                    ground_tx_dropped: s.tx_dropped.min(u64::from(u32::MAX)) as u32,
                    autopilot_heartbeat_age_ms: snap
                        .autopilot_heartbeat_age_s
                        .map_or(u32::MAX, |a| (a * 1000.0).min(f64::from(u32::MAX - 1)) as u32),
                    frames_dropped: snap.frames_dropped.min(u64::from(u32::MAX)) as u32,
                    setpoint_rate_hz: snap.setpoint_rate_hz as f32,
                }
            };
            self.send(peer, AIR_COMPONENT, Ibvs::IBVS_LINK_STATS(stats).into());
        }
    }

    fn receive(&mut self, datagram: &[u8], from: SocketAddr) {
        let frames = self.codec.decode(datagram);
        let mut sh = lock(&self.shared);
        sh.counters = self.codec.counters;
        for f in frames {
            match f {
                Err(r) => sh.last_rejection = Some((from, r)),
                Ok((_, msg)) => {
                    sh.peer = Some(from);
                    if let GroundMessage::Std(MavMessage::COMMAND_LONG(c)) = msg {
                        if c.target_system != 0 && c.target_system != VEHICLE_SYSTEM {
                            continue;
                        }
                        match GroundCommand::from_command_long(&c) {
                            Ok(cmd) => {
                                if self.commands.try_send(cmd).is_err() {
                                    sh.tx_dropped += 1;
                                }
                            }
                            Err(other) => {
                                let ack = mavlink::dialects::common::COMMAND_ACK_DATA {
                                    command: other,
                                    result: MavResult::MAV_RESULT_UNSUPPORTED,
                                };
                                let bytes = self.codec.encode(&MavMessage::COMMAND_ACK(ack).into());
                                let _ = self.socket.send_to(&bytes, from);
                            }
                        }
                    }
                }
            }
        }
    }

    fn send(&mut self, peer: SocketAddr, component: u8, msg: GroundMessage) {
        let bytes = self.codec.encode_as(component, &msg);
        if self.socket.send_to(&bytes, peer).is_err() {
            lock(&self.shared).tx_dropped += 1;
        }
    }
}

/// IBVS_MISSION_STATUS from the mission after a step. Times in seconds since `air` started
/// (`elapsed_s`: since the mission started).
pub fn mission_status(
    mission: &Mission,
    output: &MissionOutput,
    time_s: f64,
    elapsed_s: Option<f64>,
    waiting_for_start: bool,
) -> IBVS_MISSION_STATUS_DATA {
    let (error, error_norm) = match &output.ibvs {
        Some(o) => ([o.error[0] as f32, o.error[1] as f32, o.error[2] as f32, o.error[3] as f32], o.error_norm as f32),
        None => ([f32::NAN; 4], f32::NAN),
    };
    let command = output.setpoint.map_or([0.0; 4], |sp| {
        [sp.forward_m_s as f32, sp.right_m_s as f32, sp.down_m_s as f32, sp.yaw_rate_rad_s as f32]
    });
    let state = mission.state();
    IBVS_MISSION_STATUS_DATA {
        time_boot_ms: ms(time_s),
        elapsed_ms: elapsed_s.map_or(0, ms),
        error,
        error_norm,
        command,
        target_id: mission.target_id().map_or(-1, |id| id.min(i16::MAX as u32) as i16),
        state: groundlink::status::state_code(state),
        gate: state.gate().map_or(0, |g| (g + 1).min(255) as u8),
        gate_count: mission.params().gates.len().min(255) as u8,
        tracking: u8::from(output.ibvs.is_some()),
        waiting_for_start: u8::from(waiting_for_start),
    }
}

/// IBVS_AVOIDANCE from the newest depth result; the centroid as fractions of the map.
pub fn avoidance_status(
    time_s: f64,
    report: Option<&ObstacleReport>,
    mission: &Mission,
    depth_rate_hz: f64,
    camera_rate_hz: f64,
) -> IBVS_AVOIDANCE_DATA {
    let (cx, cy, white) = match report {
        Some(r) => {
            let a = &r.analysis;
            match a.centroid_px {
                Some((u, v)) if a.width > 0 && a.height > 0 => {
                    ((u / a.width as f64) as f32, (v / a.height as f64) as f32, a.white_fraction as f32)
                }
                _ => (f32::NAN, f32::NAN, a.white_fraction as f32),
            }
        }
        None => (f32::NAN, f32::NAN, 0.0),
    };
    IBVS_AVOIDANCE_DATA {
        time_boot_ms: ms(time_s),
        centroid_x: cx,
        centroid_y: cy,
        white_fraction: white,
        depth_rate_hz: depth_rate_hz as f32,
        camera_rate_hz: camera_rate_hz as f32,
        decision: groundlink::status::decision_code(report.map(|r| r.side)),
        locked: u8::from(mission.lock_state().is_locked()),
    }
}

/// IBVS_AVOIDANCE_MODE: which avoidance rule acts and what the moving-obstacle watch sees.
pub fn avoidance_mode(time_s: f64, mission: &Mission) -> IBVS_AVOIDANCE_MODE_DATA {
    IBVS_AVOIDANCE_MODE_DATA {
        time_boot_ms: ms(time_s),
        yield_time_s: mission.yield_time_s() as f32,
        mode: crate::control::avoid_mode(mission),
        motion: groundlink::status::motion_code(mission.motion()),
    }
}

fn ms(s: f64) -> u32 {
    (s * 1000.0).clamp(0.0, f64::from(u32::MAX)) as u32
}

/// A STATUSTEXT, cut at 50 bytes on a character boundary (the field's size).
pub fn status_text(severity: MavSeverity, text: &str) -> MavMessage {
    let mut end = text.len().min(50);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    MavMessage::STATUSTEXT(STATUSTEXT_DATA { severity, text: text[..end].into() })
}

fn px4_heartbeat(a: &AutopilotState) -> MavMessage {
    let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if a.armed {
        base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: groundlink::px4::custom_mode(a.main_mode, a.sub_mode),
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode,
        system_status: if a.armed { MavState::MAV_STATE_ACTIVE } else { MavState::MAV_STATE_STANDBY },
        mavlink_version: 3,
    })
}

fn attitude(time_boot_ms: u32, a: &AutopilotState) -> MavMessage {
    MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms,
        roll: a.roll_rad as f32,
        pitch: a.pitch_rad as f32,
        yaw: a.yaw_rad as f32,
        ..Default::default()
    })
}

fn local_position(time_boot_ms: u32, a: &AutopilotState) -> MavMessage {
    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms,
        x: a.position_ned[0] as f32,
        y: a.position_ned[1] as f32,
        z: a.position_ned[2] as f32,
        vx: a.velocity_ned[0] as f32,
        vy: a.velocity_ned[1] as f32,
        vz: a.velocity_ned[2] as f32,
    })
}

fn sys_status(a: &AutopilotState) -> MavMessage {
    MavMessage::SYS_STATUS(SYS_STATUS_DATA {
        onboard_control_sensors_present: MavSysStatusSensor::empty(),
        onboard_control_sensors_enabled: MavSysStatusSensor::empty(),
        onboard_control_sensors_health: MavSysStatusSensor::empty(),
        voltage_battery: (a.battery_v * 1000.0).clamp(0.0, 65534.0) as u16,
        current_battery: -1,
        battery_remaining: a.battery_pct,
        ..Default::default()
    })
}

fn extended_sys_state(a: &AutopilotState) -> MavMessage {
    MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
        vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
        landed_state: if a.landed {
            MavLandedState::MAV_LANDED_STATE_ON_GROUND
        } else {
            MavLandedState::MAV_LANDED_STATE_IN_AIR
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_text_is_cut_on_a_character_boundary() {
        let MavMessage::STATUSTEXT(t) = status_text(MavSeverity::MAV_SEVERITY_INFO, &"é".repeat(40)) else {
            panic!("not a STATUSTEXT")
        };
        assert_eq!(t.text.to_str().expect("utf-8").trim_end_matches('\0').len(), 50);
    }
}
