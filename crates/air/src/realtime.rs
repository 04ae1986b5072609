//! The onboard runtime in real time: named threads for the camera, the depth network and
//! the PX4 link, with the control step (detection + IBVS + mission) on the calling thread
//! at frame rate. Between them are latest-value slots and a mutex held for microseconds;
//! nothing the logger or the depth network does can stall control.
//!
//! ```text
//! camera ──slot──▶ control ──slot──▶ depth ──slot──▶ control (next frame)
//!                     │ set_command / request
//!                     ▼
//!                 Px4Link ◀── px4-link thread ──UDP── PX4 (or `sim px4`)
//! ```
//!
//! `air run` uses a real camera and PX4; `air sim` starts the simulated PX4 on loopback on
//! its own thread and renders frames from the pose the autopilot reports (`--camera sim`),
//! so the same code path flies both.

use std::net::UdpSocket;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion};
use nalgebra::Vector3;

use common::avoidance::ObstacleReport;
use common::camera::CameraIntrinsics;
use common::config::Config;
use common::link::LinkAddress;
use common::mission::{Mission, MissionState, OperatorCommand, Refused};
use groundlink::GroundCommand;
use mavlink::dialects::common::MavSeverity;
use sim::arena::Arena;
use sim::lockstep::SimCamera;
use sim::vehicle::{Collision, GateCrossing};

use sim::endpoint::resolve;

use crate::camera::{CameraSource, CameraWorker, Frame, RawImage};
use crate::clock::{Clock, WallClock};
use crate::control::{ControlLoop, GrayView};
use crate::depth::{DepthConfig, DepthNet};
use crate::detect::DetectorConfig;
use crate::flight::{Measured, Summary};
use crate::ground::{GroundLink, GroundOptions, Outgoing, Snapshot};
use crate::obstacles::ObstacleDetector;
use crate::px4_link::{COMPANION_COMPONENT, LinkEvent, LinkParams, Px4Link};
use crate::runlog::RunLog;
use crate::sim_depth::{MidasLike, MidasLikeParams};
use crate::slot::LatestSlot;

/// Where frames come from.
pub enum CameraChoice {
    /// Render the arena from the pose the autopilot reports.
    Sim { arena: Arena, seed: u64 },
    /// A V4L2 device, video file, GStreamer pipeline or image folder.
    Source(Box<dyn CameraSource>),
}

/// Where obstacle reports come from.
#[derive(Debug, Clone)]
pub enum DepthChoice {
    /// The MiDaS-like source from the simulator's depth (needs `CameraChoice::Sim`).
    SimLike {
        seed: u64,
    },
    /// The real network.
    Model(DepthConfig),
    Off,
}

/// Options of a real-time flight.
pub struct RealtimeOptions {
    pub config: Config,
    pub link: LinkAddress,
    pub camera: CameraChoice,
    pub intrinsics: CameraIntrinsics,
    pub depth: DepthChoice,
    pub detector: DetectorConfig,
    pub avoidance: bool,
    pub run_dir: PathBuf,
    pub max_time_s: f64,
    /// Start the mission by itself once the autopilot has been heard for this long
    /// (`None`: wait for an operator command).
    pub autostart_after_s: Option<f64>,
    pub camera_stall_ms: f64,
    pub depth_stall_s: f64,
    pub camera_rate_hz: f64,
    /// The ground link to `gcs-tui` (`None`: closed).
    pub ground: Option<GroundOptions>,
}

/// Renders frames from the autopilot's reported pose, at a fixed rate.
struct SimCameraSource {
    camera: SimCamera,
    link: Arc<Mutex<Px4Link>>,
    origin: [f64; 2],
    clock: Arc<dyn Clock>,
    period_s: f64,
    next_s: f64,
    sequence: u64,
    stop: Arc<AtomicBool>,
}

impl CameraSource for SimCameraSource {
    fn describe(&self) -> String {
        "simulated camera (pose from autopilot telemetry)".into()
    }

    fn open(&mut self) -> Result<()> {
        Ok(())
    }

    fn grab(&mut self) -> Result<Option<RawImage>> {
        if self.stop.load(Ordering::Relaxed) {
            return Ok(None);
        }
        let now = self.clock.now_s();
        if self.next_s > now {
            std::thread::sleep(Duration::from_secs_f64(self.next_s - now));
        }
        self.next_s = self.next_s.max(now) + self.period_s;
        let a = lock(&self.link).autopilot;
        let p = Vector3::new(
            self.origin[0] + a.position_ned[0],
            self.origin[1] + a.position_ned[1],
            a.position_ned[2].min(-0.02),
        );
        let time_s = self.clock.now_s();
        let f =
            self.camera.capture_at(p, [a.roll_rad, a.pitch_rad, a.yaw_rad], Vector3::zeros(), time_s, self.sequence);
        self.sequence += 1;
        Ok(Some(RawImage {
            width: f.rgb.width,
            height: f.rgb.height,
            rgb: f.rgb.data,
            time_s: Some(time_s),
            luma: Some(f.gray),
            depth_m: Some(f.depth.data),
        }))
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The link thread: socket I/O around the shared [`Px4Link`].
fn spawn_link(
    address: &LinkAddress,
    link: Arc<Mutex<Px4Link>>,
    clock: Arc<dyn Clock>,
    stop: Arc<AtomicBool>,
) -> Result<std::thread::JoinHandle<()>> {
    let (socket, mut peer) = match address {
        LinkAddress::UdpOut { host, port } => {
            (UdpSocket::bind("0.0.0.0:0").context("opening a UDP socket")?, Some(resolve(host, *port)?))
        }
        LinkAddress::UdpIn { host, port } => {
            // Note: on udpin nothing is sent until the autopilot has sent something.
            (UdpSocket::bind(resolve(host, *port)?).with_context(|| format!("cannot listen on {address}"))?, None)
        }
        LinkAddress::Serial { .. } => {
            bail!("serial links are not supported by this build yet: use udpin:/udpout: (e.g. through mavlink-router)")
        }
    };
    socket.set_read_timeout(Some(Duration::from_millis(2)))?;
    let handle = std::thread::Builder::new().name("px4-link".into()).spawn(move || {
        let mut buf = [0u8; 2048];
        let mut seq = 0u8;
        while !stop.load(Ordering::Relaxed) {
            while let Ok((n, from)) = socket.recv_from(&mut buf) {
                if peer.is_none() {
                    peer = Some(from);
                }
                let mut reader = MavlinkReader::new(&buf[..n]);
                let now = clock.now_s();
                let mut l = lock(&link);
                while let Ok((h, msg)) = reader.read_message::<MavMessage>(MavlinkVersion::V2) {
                    l.on_message(now, h.component_id, &msg);
                }
            }
            let out = lock(&link).poll(clock.now_s());
            if let Some(p) = peer {
                for m in out {
                    let header = MavHeader { system_id: 1, component_id: COMPANION_COMPONENT, sequence: seq };
                    seq = seq.wrapping_add(1);
                    let mut bytes = Vec::with_capacity(280);
                    if mavlink::write_v2_msg(&mut bytes, header, &m).is_ok() {
                        let _ = socket.send_to(&bytes, p);
                    }
                }
            }
        }
    })?;
    Ok(handle)
}

/// The depth thread: newest frame in, newest report out.
fn spawn_depth(
    choice: DepthChoice,
    obstacles: ObstacleDetector,
    input: Arc<LatestSlot<Arc<Frame>>>,
    output: Arc<LatestSlot<ObstacleReport>>,
    errors: Arc<Mutex<Vec<String>>>,
) -> Result<Option<std::thread::JoinHandle<()>>> {
    enum Engine {
        Sim(MidasLike),
        Net(Box<DepthNet>),
    }
    let mut engine = match choice {
        DepthChoice::Off => return Ok(None),
        DepthChoice::SimLike { seed } => Engine::Sim(MidasLike::new(MidasLikeParams::default(), seed)),
        // Loaded here so that a bad model stops the program before it flies.
        DepthChoice::Model(cfg) => Engine::Net(Box::new(DepthNet::load(&cfg)?)),
    };
    let handle = std::thread::Builder::new().name("depth".into()).spawn(move || {
        let mut seen = 0;
        while !input.is_closed() {
            let Some((v, frame)) = input.wait_newer(seen, Duration::from_millis(200)) else { continue };
            seen = v;
            let map = match &mut engine {
                Engine::Sim(m) => match &frame.depth_m {
                    Some(d) => m.map_raw(d, frame.width, frame.height),
                    None => continue,
                },
                Engine::Net(n) => match n.infer(&frame.rgb, frame.width, frame.height) {
                    Ok(m) => m,
                    Err(e) => {
                        lock(&errors).push(format!("depth: {e:#}"));
                        continue;
                    }
                },
            };
            output.publish(obstacles.report(&map, frame.time_s));
        }
    })?;
    Ok(Some(handle))
}

/// What the simulator recorded: gate crossings, collisions, smallest obstacle clearance.
pub type TruthRecord = (Vec<GateCrossing>, Vec<Collision>, f64);

/// Ground truth the simulator thread shares (only for `air sim`).
#[derive(Debug, Default)]
pub struct SimTruth {
    pub crashed: AtomicBool,
    pub result: Mutex<Option<TruthRecord>>,
}

/// Starts the simulated PX4 on loopback; returns its address and the thread.
pub fn spawn_sim_px4(
    arena: Arena,
    seed: u64,
    stop: Arc<AtomicBool>,
    truth: Arc<SimTruth>,
) -> Result<(u16, std::thread::JoinHandle<()>)> {
    let address = LinkAddress::UdpIn { host: "127.0.0.1".into(), port: 0 };
    let mut endpoint = sim::endpoint::Endpoint::open(&address)?;
    let port = endpoint.local_addr()?.port();
    let handle = std::thread::Builder::new().name("sim-px4".into()).spawn(move || {
        let mut px4 = sim::px4::Px4Sim::new(arena, Default::default(), Default::default());
        px4.vehicle.wind = sim::vehicle::Wind::new(Vector3::zeros(), 0.15, 2.0, seed ^ 0x57_1D);
        endpoint.run(
            &mut px4,
            None,
            |p| {
                if p.vehicle.crashed {
                    truth.crashed.store(true, Ordering::Relaxed);
                }
                stop.load(Ordering::Relaxed)
            },
            |_| {},
        );
        let v = &px4.vehicle;
        *lock(&truth.result) = Some((v.crossings.clone(), v.collisions.clone(), v.min_obstacle_clearance_m));
    })?;
    Ok((port, handle))
}

/// Applies one operator command from the ground station.
fn ground_command(
    mission: &mut Mission,
    link: &Mutex<Px4Link>,
    cmd: GroundCommand,
    autopilot_heard: bool,
    now_s: f64,
) -> Result<(), Refused> {
    match cmd {
        GroundCommand::Arm | GroundCommand::Start if !autopilot_heard => {
            Err(Refused("the autopilot has not been heard yet".into()))
        }
        GroundCommand::Arm => mission.command(now_s, OperatorCommand::Arm),
        GroundCommand::Start => mission.command(now_s, OperatorCommand::Start),
        GroundCommand::Abort => mission.command(now_s, OperatorCommand::Abort),
        GroundCommand::Land => mission.command(now_s, OperatorCommand::Land),
        GroundCommand::Kill => {
            lock(link).kill();
            mission.command(now_s, OperatorCommand::Kill)
        }
    }
}

/// Camera, depth and setpoint rates over the last second, for the ground station.
struct Rates {
    window_start_s: f64,
    frames: u32,
    depth: u32,
    camera_hz: f64,
    depth_hz: f64,
    setpoints_at: (f64, u64),
    setpoint_hz: f64,
}

impl Rates {
    fn new(now_s: f64) -> Rates {
        Rates {
            window_start_s: now_s,
            frames: 0,
            depth: 0,
            camera_hz: 0.0,
            depth_hz: 0.0,
            setpoints_at: (now_s, 0),
            setpoint_hz: 0.0,
        }
    }

    fn frame(&mut self, now_s: f64, depth_result: bool) {
        self.frames += 1;
        self.depth += u32::from(depth_result);
        let dt = now_s - self.window_start_s;
        if dt >= 1.0 {
            self.camera_hz = f64::from(self.frames) / dt;
            self.depth_hz = f64::from(self.depth) / dt;
            (self.frames, self.depth, self.window_start_s) = (0, 0, now_s);
        }
    }

    fn setpoints(&mut self, now_s: f64, sent: u64) -> f64 {
        let (t0, n0) = self.setpoints_at;
        if now_s - t0 >= 1.0 {
            self.setpoint_hz = (sent - n0) as f64 / (now_s - t0);
            self.setpoints_at = (now_s, sent);
        }
        self.setpoint_hz
    }
}

/// How a real-time flight ended, before simulator ground truth is added.
pub struct RealtimeResult {
    pub summary: Summary,
    pub state: MissionState,
    pub timed_out: bool,
}

impl RealtimeResult {
    /// Adds the simulator's ground truth (after its thread has stopped) and re-derives the
    /// outcome from it.
    pub fn with_truth(self, truth: &SimTruth) -> Summary {
        match lock(&truth.result).as_ref() {
            Some((crossings, collisions, clearance)) => {
                self.summary.with_truth(crossings, collisions, *clearance, &self.state, self.timed_out)
            }
            None => self.summary,
        }
    }
}

/// Flies in real time until the mission ends, `max_time_s` passes, or `interrupt` is set
/// (then it lands first). `truth` lets a simulator report a crash as it happens.
pub fn run(
    opts: RealtimeOptions,
    interrupt: Arc<AtomicBool>,
    truth: Option<Arc<SimTruth>>,
    mut progress: impl FnMut(&str),
) -> Result<RealtimeResult> {
    let clock: Arc<dyn Clock> = WallClock::new();
    let stop = Arc::new(AtomicBool::new(false));
    let link = Arc::new(Mutex::new(Px4Link::new(LinkParams::default())));
    let link_thread = spawn_link(&opts.link, Arc::clone(&link), Arc::clone(&clock), Arc::clone(&stop))?;
    let origin = match &opts.camera {
        CameraChoice::Sim { arena, .. } => arena.takeoff.position_m,
        CameraChoice::Source(_) => [0.0, 0.0],
    };
    let source: Box<dyn CameraSource> = match opts.camera {
        CameraChoice::Sim { arena, seed } => Box::new(SimCameraSource {
            camera: SimCamera::new(opts.intrinsics.clone(), &arena, opts.config.camera.mount(), seed ^ 0xCA),
            link: Arc::clone(&link),
            origin,
            clock: Arc::clone(&clock),
            period_s: 1.0 / opts.camera_rate_hz,
            next_s: 0.0,
            sequence: 0,
            stop: Arc::clone(&stop),
        }),
        CameraChoice::Source(s) => s,
    };
    let mut camera = CameraWorker::spawn(source, Arc::clone(&clock), Duration::from_millis(500))?;
    let obstacles = ObstacleDetector { mask: opts.config.avoidance.mask, decision: opts.config.avoidance.decision };
    let depth_in: Arc<LatestSlot<Arc<Frame>>> = LatestSlot::new();
    let reports: Arc<LatestSlot<ObstacleReport>> = LatestSlot::new();
    let depth_errors = Arc::new(Mutex::new(Vec::new()));
    let depth_on = !matches!(opts.depth, DepthChoice::Off) && opts.avoidance;
    let depth_thread = if depth_on {
        spawn_depth(
            opts.depth.clone(),
            obstacles,
            Arc::clone(&depth_in),
            Arc::clone(&reports),
            Arc::clone(&depth_errors),
        )?
    } else {
        None
    };
    let ground = match &opts.ground {
        Some(g) => {
            let link = GroundLink::spawn(g, Arc::clone(&clock), Arc::clone(&stop))?;
            progress(&format!(
                "ground link on udp {} ({}); attach with: gcs-tui --connect udp:{}",
                link.local_addr(),
                if link.is_signed() { "signed" } else { "INSECURE: not signed" },
                link.local_addr()
            ));
            Some(link)
        }
        None => None,
    };
    let mut control = ControlLoop::new(&opts.config, opts.detector.clone(), opts.intrinsics.clone(), opts.avoidance)?;
    let mut log = RunLog::create(&opts.run_dir, &opts.config.to_toml())?;
    let gates_total = opts.config.mission.gates.len();

    let started_s = clock.now_s();
    let mut seen_frame = 0;
    let mut seen_report = 0;
    let mut latencies = Vec::new();
    let (mut frames, mut depth_results) = (0u64, 0u64);
    let mut last_report_s = started_s;
    let mut first_heartbeat_s: Option<f64> = None;
    let mut mission_started = false;
    let mut next_status_s = 0.0;
    let mut landing_for_exit = false;
    let mut crash_s: Option<f64> = None;
    let mut timed_out = false;
    let (mut takeoff_s, mut landed_s): (Option<f64>, Option<f64>) = (None, None);
    let mut ended_s: Option<f64> = None;
    let mut disarmed_s: Option<f64> = None;
    let mut mission_start_s: Option<f64> = None;
    let mut last_obstacle: Option<ObstacleReport> = None;
    let mut rates = Rates::new(clock.now_s());
    let mut next_rejection_note_s = 0.0;

    loop {
        let now = clock.now_s();
        // Ending: a finished mission, a crash, the time limit, or Ctrl-C (land first).
        // With a ground station attached, the links stay up until the vehicle has disarmed
        // and 2 s more (at most 15 s), so the operator sees the end (and a kill goes out).
        if control.mission.outcome().is_some() && ended_s.is_none() {
            ended_s = Some(now);
        }
        if lock(&link).autopilot.armed {
            disarmed_s = None;
        } else if disarmed_s.is_none() {
            disarmed_s = Some(now);
        }
        let watched = ground.as_ref().is_some_and(|g| g.peer().is_some());
        let over =
            ended_s.is_some_and(|e| !watched || now - e >= 15.0 || disarmed_s.is_some_and(|d| now - d.max(e) >= 2.0));
        if over || crash_s.is_some_and(|c| now - c > 1.0) {
            break;
        }
        if let Some(g) = &ground {
            while let Ok(cmd) = g.commands.try_recv() {
                let heard = lock(&link).autopilot.heartbeat_s.is_some();
                let r = ground_command(&mut control.mission, &link, cmd, heard, now);
                if r.is_ok() && cmd == GroundCommand::Start {
                    mission_started = true;
                    mission_start_s = Some(now);
                }
                let line = match &r {
                    Ok(()) => format!("ground: {} accepted", cmd.name()),
                    Err(e) => format!("ground: {} refused: {e}", cmd.name()),
                };
                g.send(Outgoing::Ack { command: cmd, accepted: r.is_ok() });
                if r.is_err() {
                    g.text(MavSeverity::MAV_SEVERITY_WARNING, &line["ground: ".len()..]);
                }
                progress(&format!("[{:7.2} s] {line}", now - started_s));
                log.event(now - started_s, &line)?;
            }
            if let Some((from, why)) = g.take_rejection()
                && now >= next_rejection_note_s
            {
                next_rejection_note_s = now + 5.0;
                let c = g.counters();
                let line = format!(
                    "ground: rejected a packet from {from}: {why} (rejected so far: {} unsigned, {} bad signature, {} malformed)",
                    c.rx_unsigned, c.rx_bad_signature, c.rx_malformed
                );
                progress(&format!("[{:7.2} s] {line}", now - started_s));
                log.event(now - started_s, &line)?;
            }
        }
        if interrupt.load(Ordering::Relaxed) && !landing_for_exit {
            landing_for_exit = true;
            progress(&format!("[{:7.2} s] interrupted: landing before exit", now - started_s));
            let _ = control.mission.command(now, OperatorCommand::Abort);
            if matches!(control.mission.state(), MissionState::Idle) {
                break;
            }
        }
        if now - started_s > opts.max_time_s && !timed_out {
            timed_out = true;
            progress(&format!("[{:7.2} s] time limit: landing", now - started_s));
            let _ = control.mission.command(now, OperatorCommand::Abort);
        }
        if timed_out && now - started_s > opts.max_time_s + 30.0 {
            break;
        }
        if truth.as_ref().is_some_and(|t| t.crashed.load(Ordering::Relaxed)) && crash_s.is_none() {
            crash_s = Some(now);
            progress(&format!("[{:7.2} s] collision (simulator ground truth)", now - started_s));
        }

        let Some((v, frame)) = camera.frames.wait_newer(seen_frame, Duration::from_millis(100)) else {
            if camera.stalled(clock.now_s(), started_s, opts.camera_stall_ms) {
                control.mission.failsafe(clock.now_s(), "camera stalled");
            }
            if camera.frames.is_closed() {
                progress("camera stream ended");
                break;
            }
            continue;
        };
        seen_frame = v;
        frames += 1;
        if depth_on {
            depth_in.publish(Arc::clone(&frame));
        }
        let obstacle = reports.take_newer(seen_report).map(|(v, r)| {
            seen_report = v;
            depth_results += 1;
            last_report_s = clock.now_s();
            *r
        });
        rates.frame(clock.now_s(), obstacle.is_some());
        if obstacle.is_some() {
            last_obstacle = obstacle;
        }
        if depth_on && clock.now_s() - last_report_s > opts.depth_stall_s && control.mission.state().gate().is_some() {
            control.mission.failsafe(clock.now_s(), "depth stalled");
        }

        let (vehicle, tilt, heard) = {
            let l = lock(&link);
            (l.vehicle_state(), l.tilt(), l.autopilot.heartbeat_s)
        };
        // Flight time: from the first report in the air to the landing after it.
        if vehicle.armed && !vehicle.landed && takeoff_s.is_none() {
            takeoff_s = Some(clock.now_s());
        }
        if takeoff_s.is_some() && vehicle.landed && landed_s.is_none() {
            landed_s = Some(clock.now_s());
        }
        if let (Some(_), None) = (heard, first_heartbeat_s) {
            first_heartbeat_s = Some(clock.now_s());
            progress(&format!("[{:7.2} s] autopilot heard", clock.now_s() - started_s));
        }
        if !mission_started
            && let (Some(after), Some(h)) = (opts.autostart_after_s, first_heartbeat_s)
            && clock.now_s() - h >= after
        {
            mission_started = true;
            let r = control.mission.command(clock.now_s(), OperatorCommand::Start);
            if r.is_ok() {
                mission_start_s = Some(clock.now_s());
            }
            progress(&format!(
                "[{:7.2} s] start: {}",
                clock.now_s() - started_s,
                r.map_or_else(|e| format!("refused: {e}"), |_| "accepted".into())
            ));
        }

        let gray = frame.gray();
        let view = GrayView { data: &gray, width: frame.width, height: frame.height };
        let step = control.step(frame.time_s, view, vehicle, tilt, obstacle.as_ref());
        {
            let mut l = lock(&link);
            match step.output.setpoint {
                Some(sp) => l.set_command(clock.now_s(), sp),
                None => l.stop_stream(),
            }
            for r in &step.output.requests {
                l.request(*r);
            }
            for ev in l.take_events() {
                match &ev {
                    LinkEvent::HeartbeatLost => {
                        control.mission.failsafe(clock.now_s(), "autopilot heartbeat lost for 3 s")
                    }
                    LinkEvent::StatusText(t) => {
                        progress(&format!("[{:7.2} s] PX4: {t}", clock.now_s() - started_s));
                        if let Some(g) = &ground {
                            g.text(MavSeverity::MAV_SEVERITY_INFO, &format!("PX4: {t}"));
                        }
                    }
                    other => progress(&format!("[{:7.2} s] link: {other:?}", clock.now_s() - started_s)),
                }
                log.event(clock.now_s() - started_s, &format!("link: {ev:?}"))?;
            }
        }
        latencies.push((clock.now_s() - frame.time_s) * 1000.0);

        let t = frame.time_s - started_s;
        let m = &control.mission;
        for e in &step.output.events {
            progress(&format!("[{:7.2} s] {}", e.time_s - started_s, e.message));
            log.event(e.time_s - started_s, &e.message)?;
            if let Some(g) = &ground {
                g.text(MavSeverity::MAV_SEVERITY_INFO, &e.message);
            }
        }
        if let Some(g) = &ground {
            // Copied out so the link's mutex is not held while the snapshot is built.
            let (autopilot, setpoints_sent) = {
                let l = lock(&link);
                (l.autopilot, l.setpoints_sent)
            };
            let now = clock.now_s();
            g.publish(Snapshot {
                status: crate::ground::mission_status(
                    m,
                    &step.output,
                    now - started_s,
                    mission_start_s.map(|s| now - s),
                    !mission_started && opts.autostart_after_s.is_none(),
                ),
                avoidance: crate::ground::avoidance_status(
                    now - started_s,
                    last_obstacle.as_ref(),
                    m.lock_state().is_locked(),
                    rates.depth_hz,
                    rates.camera_hz,
                ),
                autopilot,
                autopilot_heartbeat_age_s: autopilot.heartbeat_s.map(|h| now - h),
                frames_dropped: camera.frames.dropped(),
                setpoint_rate_hz: rates.setpoints(now, setpoints_sent),
            });
        }
        log.row(&step.row(t, m, obstacle.as_ref(), vehicle))?;
        if t >= next_status_s {
            next_status_s = t + 2.0;
            progress(&step.status(t, m));
        }
        for e in lock(&depth_errors).drain(..) {
            progress(&e);
        }
    }

    // Shutdown: stop the threads, flush the logs.
    stop.store(true, Ordering::Relaxed);
    depth_in.close();
    camera.stop();
    if let Some(h) = depth_thread {
        let _ = h.join();
    }
    let _ = link_thread.join();
    if let Some(g) = ground {
        g.join();
    }
    let elapsed = clock.now_s() - started_s;
    let summary = Summary::measured(&Measured {
        state: control.mission.state(),
        timed_out,
        gates_total,
        takeoff_s,
        landed_s,
        end_s: clock.now_s(),
        latencies_ms: &latencies,
        depth_results,
        frames,
        sim_time_s: elapsed,
        wall_time_s: elapsed,
        mode: "real-time",
        seed: 0,
        run_dir: Some(opts.run_dir.display().to_string()),
    });
    log.write_summary(&serde_json::to_string_pretty(&summary)?)?;
    Ok(RealtimeResult { summary, state: control.mission.state().clone(), timed_out })
}
