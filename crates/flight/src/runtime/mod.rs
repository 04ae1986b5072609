//! The onboard runtime in real time: named threads for the camera, the depth network, the
//! PX4 link and the ground link, with the control step (detection + supervised mission) on
//! the calling thread at frame rate. Between them are latest-value slots and a mutex held
//! for microseconds; nothing the logger, the ground station or the depth network does can
//! stall control.
//!
//! ```text
//! camera ──slot──▶ control ──slot──▶ depth ──slot──▶ control (next frame)
//!                     │ set_command / request
//!                     ▼
//!                 Px4Link ◀── px4-link thread ──UDP── PX4 (or `sim px4`)
//! ```
//!
//! The runtime takes what it drives as values: a clock, a camera source, a depth engine and,
//! in simulation, a ground-truth probe. It does not know whether they are real; `air run`
//! hands it OpenCV and ONNX Runtime, `air sim` the simulator's (feature `sim`).

mod threads;

/// The `px4-link` thread on any transport (`air doctor` runs one for a simulated camera).
pub use threads::spawn_link;

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::Result;
use mavlink::dialects::common::MavSeverity;

use common::avoidance::ObstacleReport;
use common::camera::CameraIntrinsics;
use common::config::Config;
use common::link::LinkAddress;
use common::mission::OperatorCommand;
use common::supervisor::failsafe::Condition;
use common::supervisor::{Observed, Supervisor};
use groundlink::GroundCommand;
use vision::camera::{CameraSource, Frame};
use vision::obstacles::ObstacleDetector;

use crate::camera::CameraWorker;
use crate::clock::Clock;
use crate::control::{self, GrayView, Perception};
use crate::depth::{DepthEngine, DepthError};
use crate::ground::{GroundLink, GroundOptions, Outgoing, Snapshot};
use crate::loops::{Flight, LoopMeasured};
use crate::outputs::Outputs;
use crate::px4_link::Px4Link;
use crate::recording::{Item, RecordOptions, Recorder, SceneSketch};
use crate::runlog::RunLog;
use crate::slot::LatestSlot;
use crate::summary::{Summary, Truth};
use crate::tape::{self, Line, Tape, TapeStep, TapedDepth};
use crate::workers::Worker;
pub use threads::lock;

/// What only a simulator knows, asked by the runtime while it flies and at the end.
pub trait TruthProbe: Send + Sync {
    /// The simulated vehicle has hit something.
    fn crashed(&self) -> bool;
    /// Stops the simulator and returns its record (gate crossings, collisions, clearance).
    fn finish(&self) -> Option<Truth>;
    /// What the simulator has to say for the run folder since last asked (faults that
    /// began or ended), stamped on the runtime's clock.
    fn take_events(&self) -> Vec<(f64, String)> {
        Vec::new()
    }
    /// The vehicle's true pose (x, y, z, yaw) and velocity (north, east, down, yaw rate)
    /// now, for the telemetry row and the recording's true trajectory.
    fn state(&self) -> Option<([f64; 4], [f64; 4])> {
        None
    }
    /// The moving obstacles now (x, y, radius, height), for the recording.
    fn movers(&self) -> Vec<[f64; 4]> {
        Vec::new()
    }
}

/// A real-time flight: what it flies with.
pub struct Realtime {
    pub config: Config,
    pub link: LinkAddress,
    /// The PX4 link's state machine, shared with whoever else reads the autopilot's
    /// reports (the simulated camera of `air run --camera sim`); see [`Realtime::px4_link`].
    pub px4: Arc<Mutex<Px4Link>>,
    pub clock: Arc<dyn Clock>,
    pub camera: Box<dyn CameraSource>,
    pub intrinsics: CameraIntrinsics,
    /// The depth engine (`None`: no depth, so no avoidance input).
    pub depth: Option<Box<dyn DepthEngine>>,
    pub avoidance: bool,
    pub run_dir: PathBuf,
    pub max_time_s: f64,
    /// Start by itself once the autopilot has been heard (`[runtime] autostart_after_s`).
    pub autostart: bool,
    /// The ground link to `gcs-tui` (`None`: closed).
    pub ground: Option<GroundOptions>,
    /// Ground truth, in simulation.
    pub truth: Option<Arc<dyn TruthProbe>>,
    /// "real-time" or "real-time (simulated)"; and the simulator's seed.
    pub mode: &'static str,
    pub seed: u64,
    /// The flight recording (`None`: none), and in simulation the world for its 3D view
    /// and where PX4's local frame starts in it.
    pub record: Option<RecordOptions>,
    pub scene: Option<(SceneSketch, [f64; 2])>,
    /// Write the replay tape (`--record-frames`): every frame the detector read, each depth
    /// map a decision used, and the supervisor's inputs, for `air replay`.
    pub record_frames: bool,
}

impl Realtime {
    /// How this flight is flown, as both loops describe it.
    fn flight(&self, depth_expected: bool) -> Flight<'_> {
        Flight {
            config: &self.config,
            intrinsics: &self.intrinsics,
            avoidance: self.avoidance,
            autostart: self.autostart,
            max_time_s: self.max_time_s,
            depth_expected,
            mode: self.mode,
            seed: self.seed,
            origin: self.scene.as_ref().map(|s| s.1),
        }
    }

    /// A PX4 link state machine for a config, to put in [`Realtime::px4`].
    pub fn px4_link(config: &Config) -> Arc<Mutex<Px4Link>> {
        Arc::new(Mutex::new(Px4Link::new(crate::px4_link::LinkParams::of(config))))
    }
}

/// The threads of a run and the slots between them.
struct Threads {
    stop: Arc<AtomicBool>,
    link: Arc<Mutex<Px4Link>>,
    link_worker: Option<Worker>,
    camera: CameraWorker,
    depth_in: Arc<LatestSlot<threads::DepthJob>>,
    reports: Arc<LatestSlot<threads::DepthResult>>,
    depth_errors: Arc<Mutex<Vec<DepthError>>>,
    depth_worker: Option<Worker>,
}

impl Threads {
    fn start(rt: &mut Realtime) -> Result<Threads> {
        let stop = Arc::new(AtomicBool::new(false));
        let link = Arc::clone(&rt.px4);
        let link_worker = threads::spawn_link(&rt.link, Arc::clone(&link), Arc::clone(&rt.clock), Arc::clone(&stop))?;
        let camera = std::mem::replace(&mut rt.camera, Box::new(NoCamera));
        let camera = CameraWorker::spawn(camera, Arc::clone(&rt.clock), Duration::from_millis(500))?;
        let obstacles = ObstacleDetector::for_avoidance(&rt.config.avoidance, &rt.intrinsics);
        let (depth_in, reports) = (LatestSlot::new(), LatestSlot::new());
        let depth_errors = Arc::new(Mutex::new(Vec::new()));
        let depth_worker = match rt.depth.take().filter(|_| rt.avoidance) {
            Some(engine) => Some(threads::spawn_depth(
                engine,
                obstacles,
                Arc::clone(&depth_in),
                Arc::clone(&reports),
                Arc::clone(&depth_errors),
            )?),
            None => None,
        };
        Ok(Threads {
            stop,
            link,
            link_worker: Some(link_worker),
            camera,
            depth_in,
            reports,
            depth_errors,
            depth_worker,
        })
    }

    /// Reports of threads that died since the last call.
    fn failures(&mut self, ground: Option<&mut GroundLink>) -> Vec<String> {
        let mut out: Vec<String> = [self.link_worker.as_mut(), self.depth_worker.as_mut()]
            .into_iter()
            .flatten()
            .filter_map(Worker::failure)
            .collect();
        out.extend(self.camera.failure());
        out.extend(ground.and_then(GroundLink::failure));
        out
    }

    /// Stops every thread; the panic reports of those that died.
    fn stop(mut self, ground: Option<GroundLink>) -> Vec<String> {
        self.stop.store(true, Ordering::Relaxed);
        self.depth_in.close();
        let mut reports: Vec<String> = self.camera.stop().into_iter().collect();
        for w in [self.depth_worker.take(), self.link_worker.take()].into_iter().flatten() {
            reports.extend(w.join());
        }
        reports.extend(ground.and_then(GroundLink::join));
        reports
    }
}

/// A placeholder left where the camera source was moved out.
struct NoCamera;

impl CameraSource for NoCamera {
    fn describe(&self) -> String {
        "no camera".into()
    }
    fn open(&mut self) -> vision::Result<()> {
        Err(vision::Error::Camera { camera: "none".into(), reason: "no source".into() })
    }
    fn grab(&mut self) -> vision::Result<Option<vision::camera::RawImage>> {
        Ok(None)
    }
}

/// What the control loop keeps between frames.
#[derive(Default)]
struct LoopState {
    seen_frame: u64,
    seen_report: u64,
    last_frame_s: Option<f64>,
    last_depth_s: Option<f64>,
    last_obstacle: Option<ObstacleReport>,
    latencies_ms: Vec<f64>,
    rates: Rates,
    next_rejection_note_s: f64,
    depth_rejected: u64,
}

/// Flies in real time until the supervisor ends the run (the mission's end, a crash, the
/// time limit, or `interrupt`, after landing). `progress` receives human-readable lines.
pub fn run(mut rt: Realtime, interrupt: Arc<AtomicBool>, progress: impl FnMut(&str)) -> Result<Summary> {
    let clock = Arc::clone(&rt.clock);
    let mut th = Threads::start(&mut rt)?;
    let mut out = open_outputs(&rt, &th, progress)?;
    let mut perception = Perception::new(&rt.config, rt.intrinsics.clone())?;
    let flight = rt.flight(th.depth_worker.is_some());
    let mut sup = flight.supervisor(clock.now_s())?;
    out.tape(flight.tape_header(&sup));
    let mut st = LoopState::default();
    loop {
        let now = clock.now_s();
        let seen = observe(&th, &st, &rt, &out, &interrupt);
        supervise(&mut sup, &mut th, &mut out, &seen, now, &mut st)?;
        for (at, text) in rt.truth.as_ref().map(|t| t.take_events()).unwrap_or_default() {
            out.event(at - sup.start_s(), &text)?;
        }
        if sup.is_over(now, &seen) {
            break;
        }
        let Some((v, frame)) = th.camera.frames.wait_newer(st.seen_frame, Duration::from_millis(100)) else {
            if th.camera.frames.is_closed() {
                out.say("camera stream ended");
                break;
            }
            continue;
        };
        st.seen_frame = v;
        let ctx = FrameContext { flight: &flight, truth: rt.truth.as_deref() };
        frame_step(&mut sup, &mut perception, &th, &mut st, &mut out, &frame, &*clock, &ctx)?;
    }
    finish(&rt, th, &sup, &st, out, &*clock)
}

/// The run folder, the recording, the tape and the ground link, as the operator sees them.
fn open_outputs<'p>(rt: &Realtime, th: &Threads, progress: impl FnMut(&str) + 'p) -> Result<Outputs<'p>> {
    let ground = match &rt.ground {
        Some(g) => Some(GroundLink::spawn(g, Arc::clone(&rt.clock), Arc::clone(&th.stop))?),
        None => None,
    };
    // The run folder first: the recording is written into it.
    let log = RunLog::create(&rt.run_dir, &rt.config.to_toml())?;
    let recorder = rt.record.as_ref().map(|r| Recorder::start(r, "ibvs-drone")).transpose()?;
    let tape = rt.record_frames.then(|| Tape::start(&rt.run_dir)).transpose()?;
    let mut out = Outputs::new(progress, Some(log), ground).with_recorder(recorder).with_tape(tape);
    out.record(Item::Camera { intrinsics: rt.intrinsics.clone(), mount: rt.config.camera.mount() });
    if let Some((scene, _)) = &rt.scene {
        out.record(Item::Scene(scene.clone()));
    }
    if let Some(g) = out.ground() {
        let (addr, signed) = (g.local_addr(), g.is_signed());
        out.say(&format!(
            "ground link on udp {addr} ({}); attach with: gcs-tui --connect udp:{addr}",
            if signed { "signed" } else { "INSECURE: not signed" }
        ));
    }
    Ok(out)
}

/// One turn of the supervisor between frames: the operator's commands, dead threads, the
/// time rules.
fn supervise(
    sup: &mut Supervisor,
    th: &mut Threads,
    out: &mut Outputs,
    seen: &Observed,
    now: f64,
    st: &mut LoopState,
) -> Result<()> {
    ground_commands(sup, &th.link, out, now, &mut st.next_rejection_note_s)?;
    for report in th.failures(out.ground_mut()) {
        out.tape(Line::WorkerFailed { t: now, report: report.clone(), vehicle: seen.vehicle });
        if let Some(o) = sup.worker_failed(now, &report, seen.vehicle) {
            control::apply(&mut lock(&th.link), now, &o);
        }
    }
    out.tape(Line::Tick { t: now, seen: *seen });
    if let Some(o) = sup.tick(now, seen) {
        control::apply(&mut lock(&th.link), now, &o);
    }
    out.notes(sup.take_notes())
}

/// What the supervisor is told this turn.
fn observe(th: &Threads, st: &LoopState, rt: &Realtime, out: &Outputs, interrupt: &AtomicBool) -> Observed {
    let mut seen = control::observed(&lock(&th.link), st.last_frame_s, st.last_depth_s);
    seen.crashed = rt.truth.as_ref().is_some_and(|t| t.crashed());
    seen.interrupted = interrupt.load(Ordering::Relaxed);
    seen.watched = out.ground().is_some_and(|g| g.peer().is_some());
    seen
}

/// What a frame's step reads besides the loop's state.
struct FrameContext<'a> {
    flight: &'a Flight<'a>,
    /// Ground truth, in simulation.
    truth: Option<&'a dyn TruthProbe>,
}

/// The newest depth result, if one came since the last frame: recorded, kept for the tape,
/// and remembered for the ground station.
fn take_depth(
    sup: &Supervisor,
    th: &Threads,
    st: &mut LoopState,
    out: &mut Outputs,
    clock: &dyn Clock,
    ctx: &FrameContext,
) -> (Option<ObstacleReport>, Option<TapedDepth>) {
    let Some((v, r)) = th.reports.take_newer(st.seen_report) else { return (None, None) };
    st.seen_report = v;
    let taped = out.is_taping().then(|| (r.frame_sequence, r.report.frame_time_s, Arc::clone(&r.map)));
    st.last_depth_s = Some(clock.now_s());
    if out.is_recording() {
        let t = r.report.frame_time_s - sup.start_s();
        out.record(ctx.flight.depth_item(t, r.frame_sequence, Arc::clone(&r.map), r.gate, &r.report));
    }
    st.last_obstacle = Some(r.report);
    (Some(r.report), taped)
}

/// One frame: depth hand-off, the control step, the setpoint, the logs.
#[allow(clippy::too_many_arguments)]
fn frame_step(
    sup: &mut Supervisor,
    perception: &mut Perception,
    th: &Threads,
    st: &mut LoopState,
    out: &mut Outputs,
    frame: &Arc<Frame>,
    clock: &dyn Clock,
    ctx: &FrameContext,
) -> Result<()> {
    st.last_frame_s = Some(frame.time_s);
    if th.depth_worker.is_some() {
        let gate = perception.gate_region(frame.width, frame.height);
        let floor = {
            let l = lock(&th.link);
            perception.floor_view(&l.vehicle_state(), l.tilt())
        };
        th.depth_in.publish(threads::DepthJob { frame: Arc::clone(frame), gate, floor });
    }
    let t = frame.time_s - sup.start_s();
    let (obstacle, taped_depth) = take_depth(sup, th, st, out, clock, ctx);
    if out.wants_image(t) {
        let rgb = Arc::new(frame.rgb.clone());
        out.record(Item::Image { t, frame: frame.sequence, width: frame.width, height: frame.height, rgb });
    }
    st.rates.frame(clock.now_s(), obstacle.is_some());
    let (vehicle, tilt, measured, position) = {
        let l = lock(&th.link);
        (l.vehicle_state(), l.tilt(), (control::measured(&l), control::estimate(&l)), l.autopilot.position_ned)
    };
    let gray = frame.gray();
    let mut view = GrayView { data: &gray, width: frame.width, height: frame.height };
    let step = control::step(sup, perception, frame.time_s, Some(&mut view), (vehicle, tilt), obstacle.as_ref());
    let events = {
        let mut l = lock(&th.link);
        control::apply(&mut l, clock.now_s(), &step.output);
        l.take_events()
    };
    st.latencies_ms.push((clock.now_s() - frame.time_s) * 1000.0);
    out.link_events(t, events)?;
    out.notes(sup.take_notes())?;
    publish_snapshot(sup, th, st, out, &step.output, clock);
    let mut row = step.row(t, sup.mission(), obstacle.as_ref(), vehicle);
    out.tape_step(TapeStep {
        t: frame.time_s,
        frame: frame.sequence,
        vehicle,
        tilt,
        gray: Some((&gray, frame.width, frame.height)),
        detections: &step.detections,
        depth: taped_depth,
        row: &row,
    });
    (row.measured, row.estimate) = (Some(measured.0), Some(measured.1));
    if let Some((pose, velocity)) = ctx.truth.and_then(TruthProbe::state) {
        (row.truth, row.truth_velocity) = (Some(pose), Some(velocity));
        row.movers = ctx.truth.map_or(Vec::new(), TruthProbe::movers);
    }
    out.row(&row, sup.mission(), &step.output)?;
    if out.is_recording() {
        out.record(ctx.flight.step_item(frame.sequence, step.detections, row, position));
    }
    for e in lock(&th.depth_errors).drain(..) {
        if matches!(e, DepthError::Rejected(_)) {
            st.depth_rejected += 1;
        }
        out.event(t, &format!("depth: {}", e.report()))?;
    }
    Ok(())
}

/// The ground station's latest view of the mission.
fn publish_snapshot(
    sup: &Supervisor,
    th: &Threads,
    st: &mut LoopState,
    out: &Outputs,
    output: &common::mission::MissionOutput,
    clock: &dyn Clock,
) {
    let Some(g) = out.ground() else { return };
    // Copied out so the link's mutex is not held while the snapshot is built.
    let (autopilot, setpoints_sent) = {
        let l = lock(&th.link);
        (l.autopilot, l.setpoints_sent)
    };
    let now = clock.now_s();
    let m = sup.mission();
    g.publish(Snapshot {
        status: crate::ground::mission_status(
            m,
            output,
            now - sup.start_s(),
            sup.mission_start_s().map(|s| now - s),
            sup.waiting_for_start(),
        ),
        avoidance: crate::ground::avoidance_status(
            now - sup.start_s(),
            st.last_obstacle.as_ref(),
            m,
            st.rates.depth_hz,
            st.rates.camera_hz,
        ),
        avoidance_mode: crate::ground::avoidance_mode(now - sup.start_s(), m),
        autopilot,
        autopilot_heartbeat_age_s: autopilot.heartbeat_s.map(|h| now - h),
        autopilot_alive: autopilot
            .heartbeat_s
            .is_some_and(|h| !sup.failsafe_table().exceeded(Condition::HeartbeatLost, now - h)),
        frames_dropped: th.camera.frames.dropped(),
        setpoint_rate_hz: st.rates.setpoints(now, setpoints_sent),
    });
}

/// Applies the ground station's commands, acknowledges each, and notes rejected packets.
fn ground_commands(
    sup: &mut Supervisor,
    link: &Mutex<Px4Link>,
    out: &mut Outputs,
    now: f64,
    next_rejection_note_s: &mut f64,
) -> Result<()> {
    let Some(g) = out.ground() else { return Ok(()) };
    let (mut lines, mut taped) = (Vec::new(), Vec::new());
    while let Ok(cmd) = g.commands.try_recv() {
        let heard = lock(link).autopilot.heartbeat_s.is_some();
        if cmd == GroundCommand::Kill {
            lock(link).kill();
        }
        taped.push(Line::Command { t: now, command: tape::command_name(operator_command(cmd)).into(), heard });
        let r = sup.command(now, operator_command(cmd), heard);
        let line = match &r {
            Ok(()) => format!("ground: {} accepted", cmd.name()),
            Err(e) => format!("ground: {} refused: {e}", cmd.name()),
        };
        g.send(Outgoing::Ack { command: cmd, accepted: r.is_ok() });
        if r.is_err() {
            g.text(MavSeverity::MAV_SEVERITY_WARNING, &line["ground: ".len()..]);
        }
        lines.push(line);
    }
    // At most one rejection line every 5 s: a flood must not flood the log.
    if let Some((from, why)) = g.take_rejection()
        && now >= *next_rejection_note_s
    {
        *next_rejection_note_s = now + 5.0;
        let c = g.counters();
        lines.push(format!(
            "ground: rejected a packet from {from}: {why} (rejected so far: {} unsigned, {} bad signature, {} malformed)",
            c.rx_unsigned, c.rx_bad_signature, c.rx_malformed
        ));
    }
    for line in taped {
        out.tape(line);
    }
    for line in lines {
        out.event(now - sup.start_s(), &line)?;
    }
    Ok(())
}

fn operator_command(cmd: GroundCommand) -> OperatorCommand {
    match cmd {
        GroundCommand::Arm => OperatorCommand::Arm,
        GroundCommand::Start => OperatorCommand::Start,
        GroundCommand::Abort => OperatorCommand::Abort,
        GroundCommand::Land => OperatorCommand::Land,
        GroundCommand::Kill => OperatorCommand::Kill,
    }
}

/// Stops the threads, takes the simulator's record, writes the summary.
fn finish(
    rt: &Realtime,
    th: Threads,
    sup: &Supervisor,
    st: &LoopState,
    mut out: Outputs,
    clock: &dyn Clock,
) -> Result<Summary> {
    let ground = out.take_ground();
    let end_s = clock.now_s();
    for report in th.stop(ground) {
        out.event(end_s - sup.start_s(), &report)?;
    }
    out.finish_recording(end_s - sup.start_s())?;
    out.finish_tape(end_s - sup.start_s())?;
    let truth = rt.truth.as_ref().and_then(|t| t.finish());
    let elapsed = end_s - sup.start_s();
    let measured = LoopMeasured {
        latencies_ms: &st.latencies_ms,
        run_time_s: elapsed,
        wall_time_s: elapsed,
        depth_maps_rejected: st.depth_rejected,
    };
    let depth_expected = sup.params().depth_expected;
    let figures = rt.flight(depth_expected).figures(measured, Some(rt.run_dir.display().to_string()));
    let summary = Summary::new(&sup.measured(end_s), &figures, truth.as_ref());
    out.summary(&serde_json::to_string_pretty(&summary)?)?;
    Ok(summary)
}

/// Camera, depth and setpoint rates over the last second, for the ground station.
#[derive(Default)]
struct Rates {
    window_start_s: Option<f64>,
    frames: u32,
    depth: u32,
    camera_hz: f64,
    depth_hz: f64,
    setpoints_at: Option<(f64, u64)>,
    setpoint_hz: f64,
}

impl Rates {
    fn frame(&mut self, now_s: f64, depth_result: bool) {
        self.frames += 1;
        self.depth += u32::from(depth_result);
        let start = *self.window_start_s.get_or_insert(now_s);
        let dt = now_s - start;
        if dt >= 1.0 {
            self.camera_hz = f64::from(self.frames) / dt;
            self.depth_hz = f64::from(self.depth) / dt;
            (self.frames, self.depth, self.window_start_s) = (0, 0, Some(now_s));
        }
    }

    fn setpoints(&mut self, now_s: f64, sent: u64) -> f64 {
        let (t0, n0) = *self.setpoints_at.get_or_insert((now_s, sent));
        if now_s - t0 >= 1.0 {
            self.setpoint_hz = (sent - n0) as f64 / (now_s - t0);
            self.setpoints_at = Some((now_s, sent));
        }
        self.setpoint_hz
    }
}
