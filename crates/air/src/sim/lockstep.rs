//! The mission in simulated time (`air sim --lockstep`): deterministic, as fast as the
//! machine allows, with the same supervisor, control step, PX4 link state machine and
//! outputs as the real-time stack. Only the I/O differs: the simulated PX4 and camera are
//! stepped in process, and faults are injected between them and the companion.
//!
//! It models the parallelism of the real-time stack: depth results arrive
//! `depth_latency_s` after their frame at `depth_rate_hz`, and each setpoint leaves
//! `processing_latency_s` after its frame while the vehicle flies on. When that latency is
//! longer than a frame period, frame k + 1 does not depend on frame k's control step, so
//! the two run at once on the run's thread pool; the data flow is the same either way, so
//! a seed replays byte for byte.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Result;

use super::exec::Exec;
use mavlink::dialects::common::MavMessage;

use common::avoidance::ObstacleReport;
use common::camera::CameraIntrinsics;
use common::config::Config;
use common::mission::MissionOutput;
use common::rng::{SplitMix64, Stream};
use common::supervisor::{Observed, Supervisor, SupervisorParams};
use sim::arena::Arena;
use sim::faults::{FaultKind, FaultPlan};
use sim::lockstep::{Frame, Lockstep, LockstepOptions, SimCamera};
use sim::vehicle::Vehicle;
use vision::detect::Window;
use vision::obstacles::ObstacleDetector;

use crate::control::{self, GrayFrame, Perception};
use crate::outputs::Outputs;
use crate::px4_link::Px4Link;
use crate::recording::{Item, RecordOptions, Recorder, desired_square};
use crate::replay::tape::{self, Line, Tape, TapeStep};
use crate::runlog::RunLog;
use crate::sim::midas::{MidasLike, MidasLikeParams};
use crate::summary::{LoopFigures, Summary, Truth};

/// Options of a simulated flight.
#[derive(Debug, Clone)]
pub struct SimOptions {
    pub seed: u64,
    pub arena: Arena,
    pub config: Config,
    pub avoidance: bool,
    /// Abort and land after this much simulated time, s.
    pub max_time_s: f64,
    pub run_dir: Option<PathBuf>,
    pub intrinsics: CameraIntrinsics,
    pub depth_rate_hz: f64,
    /// Time from a frame to its depth result, s (the network runs in parallel).
    pub depth_latency_s: f64,
    /// Time from a frame to its setpoint, s (detection, IBVS, transport).
    pub processing_latency_s: f64,
    /// Faults to inject, timed from takeoff.
    pub faults: FaultPlan,
    /// Mean wind, north and east, m/s, and its gusts' standard deviation, m/s.
    pub wind_mean_m_s: [f64; 2],
    pub gust_sigma_m_s: f64,
    /// Camera sensor noise, grey levels (standard deviation).
    pub noise_sigma: f64,
    /// Threads of the run's pool (0: one per core, at most four).
    pub threads: usize,
    /// Draw a frame only when something reads its pixels: the mission's search and
    /// tracking (the only states whose decisions read tags) and the depth network's
    /// frames. The flight is the same as with every frame drawn (a test flies both); only
    /// the telemetry's detections of frames no one looked at are missing. For batches.
    pub lazy_frames: bool,
    /// Replace an older run in `run_dir` (an evaluation case's folder) instead of refusing.
    pub replace_run_dir: bool,
    /// Record the flight for the Rerun viewer (`None`: no recording, as in batches).
    pub record: Option<RecordOptions>,
    /// Write the replay tape for `air replay` (`--record-frames`; needs `run_dir`).
    pub record_frames: bool,
}

impl SimOptions {
    pub fn new(arena: Arena, config: Config, seed: u64) -> SimOptions {
        SimOptions {
            seed,
            arena,
            config,
            avoidance: true,
            max_time_s: 240.0,
            run_dir: None,
            intrinsics: CameraIntrinsics::d435i_640x480(),
            depth_rate_hz: 10.0,
            depth_latency_s: 0.1,
            processing_latency_s: 0.04,
            faults: FaultPlan::default(),
            wind_mean_m_s: [0.0, 0.0],
            gust_sigma_m_s: LockstepOptions::default().gust_sigma_m_s,
            noise_sigma: 2.0,
            threads: 0,
            lazy_frames: false,
            replace_run_dir: false,
            record: None,
            record_frames: false,
        }
    }
}

/// A decision waiting for its departure time.
type Queued = (f64, MissionOutput);

/// A depth map's frame, capture time and values, kept for the replay tape.
type TapedDepth = (u64, f64, Arc<vision::depth::DepthMap>);

/// A depth result waiting for its arrival time.
struct PendingDepth {
    at: f64,
    report: ObstacleReport,
    /// For the replay tape, when one is written.
    map: Option<TapedDepth>,
}

/// The simulated autopilot and the companion's view of it (the camera is apart, so that
/// it can render on one thread while this is used on another).
struct World {
    ls: Lockstep,
    link: Px4Link,
    midas: MidasLike,
    obstacles: ObstacleDetector,
    outbox: VecDeque<Queued>,
    pending_depth: Vec<PendingDepth>,
    faults: FaultPlan,
    fault_rng: SplitMix64,
    depth_every: u64,
    depth_latency_s: f64,
    /// Depth maps refused for NaN or infinite values.
    depth_rejected: u64,
    /// Events of the control step, for the run folder once the step is done.
    events: Vec<(f64, String)>,
    /// The mean wind without any gust fault, and the gust's direction once it began.
    wind_mean_m_s: nalgebra::Vector3<f64>,
    gust_direction: Option<nalgebra::Vector3<f64>>,
    /// Which faults of the plan are active.
    faults_on: Vec<bool>,
    /// Whether the flight is recorded, and the depth items for the recording.
    recording: bool,
    recorded: Vec<Item>,
    /// Whether the replay tape is written (depth maps are then kept until they are used).
    taping: bool,
}

impl World {
    /// The faults that act on the world rather than on the companion's inputs: PX4's
    /// battery failsafe, a gust, tags that are covered.
    fn inject(&mut self, camera: &mut SimCamera, t: f64, since_takeoff: Option<f64>) {
        // The run folder says when each fault began and ended.
        for (k, fault) in self.faults.faults.iter().enumerate() {
            let on = fault.active(since_takeoff);
            if on != self.faults_on.get(k).copied().unwrap_or(false) {
                self.faults_on.resize(self.faults.faults.len(), false);
                self.faults_on[k] = on;
                let what = if on { "begins" } else { "ends" };
                let note = match fault.kind {
                    FaultKind::GroundLink => " (lockstep flies without a ground station: the mission goes on)",
                    _ => "",
                };
                self.events.push((t, format!("fault {what}: {fault}{note}")));
            }
        }
        let f = &self.faults;
        if f.is(since_takeoff, FaultKind::BatteryLow) {
            self.ls.px4.battery_critical();
        }
        let gust = f.active(since_takeoff, |k| matches!(k, FaultKind::Gust { .. }));
        let vehicle = &mut self.ls.px4.vehicle;
        vehicle.wind.mean_m_s = match gust {
            Some(FaultKind::Gust { speed_m_s }) => {
                // Across the heading at the gust's onset, from the left.
                let yaw = vehicle.euler().2;
                let dir = *self.gust_direction.get_or_insert(nalgebra::Vector3::new(-yaw.sin(), yaw.cos(), 0.0));
                self.wind_mean_m_s + dir * speed_m_s
            }
            _ => {
                self.gust_direction = None;
                self.wind_mean_m_s
            }
        };
        for fault in &f.faults {
            if let FaultKind::TagOcclusion { id } = fault.kind {
                let covered = f.faults.iter().any(|g| g.kind == fault.kind && g.active(since_takeoff));
                camera.show_tag(id, !covered);
            }
        }
    }
}

impl World {
    fn new(opts: &SimOptions) -> World {
        let cfg = &opts.config;
        World {
            ls: Lockstep::new(
                opts.arena.clone(),
                LockstepOptions {
                    seed: opts.seed,
                    wind_mean_m_s: nalgebra::Vector3::new(opts.wind_mean_m_s[0], opts.wind_mean_m_s[1], 0.0),
                    gust_sigma_m_s: opts.gust_sigma_m_s,
                    ..LockstepOptions::default()
                },
            ),
            link: Px4Link::new(cfg.link.clone()),
            midas: MidasLike::new(MidasLikeParams::default(), Stream::Depth.seed(opts.seed)),
            obstacles: ObstacleDetector { mask: cfg.avoidance.mask, decision: cfg.avoidance.decision },
            outbox: VecDeque::new(),
            pending_depth: Vec::new(),
            faults: opts.faults.clone(),
            fault_rng: SplitMix64::new(Stream::Faults.seed(opts.seed)),
            depth_every: (cfg.runtime.camera_rate_hz / opts.depth_rate_hz).round().max(1.0) as u64,
            depth_latency_s: opts.depth_latency_s,
            depth_rejected: 0,
            events: Vec::new(),
            wind_mean_m_s: nalgebra::Vector3::new(opts.wind_mean_m_s[0], opts.wind_mean_m_s[1], 0.0),
            gust_direction: None,
            faults_on: Vec::new(),
            recording: opts.record.is_some(),
            recorded: Vec::new(),
            taping: opts.record_frames,
        }
    }
}

/// What the loop keeps between frames.
#[derive(Default)]
struct LoopState {
    frames: u64,
    last_frame_s: Option<f64>,
    last_depth_s: Option<f64>,
    latencies_ms: Vec<f64>,
}

/// What the lockstep camera renders from: the body pose and rates at the frame's time.
struct CaptureJob {
    position: nalgebra::Vector3<f64>,
    rpy: [f64; 3],
    rates: nalgebra::Vector3<f64>,
    time_s: f64,
    sequence: u64,
}

impl CaptureJob {
    /// The frame the camera on `vehicle` takes at `time_s`.
    fn of(vehicle: &Vehicle, time_s: f64, sequence: u64) -> CaptureJob {
        let (roll, pitch, yaw) = vehicle.euler();
        CaptureJob {
            position: vehicle.body.position,
            rpy: [roll, pitch, yaw],
            rates: vehicle.body.rates,
            time_s,
            sequence,
        }
    }

    /// The frame, latent (see [`Draw`] for drawing it).
    fn expose(self, camera: &mut SimCamera) -> Frame {
        camera.expose_at(self.position, self.rpy, self.rates, self.time_s, self.sequence)
    }
}

/// How much of a frame to draw before its control step asks for its pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Draw {
    /// Nothing: no decision will read it, as far as is known now.
    Latent,
    /// The window its detection will look in first.
    Window(Window),
    /// The depth network's depth buffer, and this window of the image (maybe empty).
    Depth(Window),
    /// All of it: tags are looked for in the whole frame, or every frame is drawn.
    Whole,
}

impl Draw {
    fn apply(self, camera: &SimCamera, frame: &mut Frame) {
        match self {
            Draw::Latent => {}
            Draw::Window(w) => camera.develop_window(frame, w),
            Draw::Depth(w) => camera.develop_depth(frame, w),
            Draw::Whole => camera.develop(frame),
        }
    }
}

/// A simulated frame as the control step reads it: rows are drawn when first asked for.
struct Developing<'a> {
    camera: &'a SimCamera,
    frame: &'a mut Frame,
}

impl GrayFrame for Developing<'_> {
    fn size(&self) -> (usize, usize) {
        let k = self.camera.renderer.intrinsics();
        (k.width as usize, k.height as usize)
    }

    fn window(&mut self, win: Window) -> &[u8] {
        self.camera.develop_window(self.frame, win);
        &self.frame.canvas.luma
    }
}

/// Flies the mission in simulated time. `progress` receives human-readable lines.
pub fn run_lockstep(opts: &SimOptions, progress: impl FnMut(&str)) -> Result<Summary> {
    let wall = Instant::now();
    let cfg = &opts.config;
    let period = 1.0 / cfg.runtime.camera_rate_hz;
    let mut world = World::new(opts);
    let mut camera =
        SimCamera::new(opts.intrinsics.clone(), &opts.arena, cfg.camera.mount(), Stream::Camera.seed(opts.seed));
    camera.noise_sigma = opts.noise_sigma;
    // The depth network's frames are drawn at its input size.
    let midas = &world.midas.params;
    camera.set_depth_size(midas.width as u32, midas.height as u32, &opts.arena);
    let mut perception = Perception::new(cfg, opts.intrinsics.clone())?;
    let params = SupervisorParams {
        runtime: cfg.runtime.clone(),
        autostart: true,
        max_time_s: opts.max_time_s,
        depth_expected: opts.avoidance,
    };
    let mut sup = control::supervised_mission(cfg, params, opts.avoidance, 0.0)?;
    let open = if opts.replace_run_dir { RunLog::replace } else { RunLog::create };
    let log = opts.run_dir.as_ref().map(|d| open(d, &cfg.to_toml())).transpose()?;
    if let Some(d) = &opts.run_dir {
        write_arena(d, &opts.arena)?;
    }
    let recorder = opts.record.as_ref().map(|r| Recorder::start(r, "ibvs-drone")).transpose()?;
    let tape = match (&opts.run_dir, opts.record_frames) {
        (Some(d), true) => Some(Tape::start(d)?),
        (None, true) => anyhow::bail!("--record-frames needs a run folder"),
        (_, false) => None,
    };
    let mut out = Outputs::new(progress, log, None).with_recorder(recorder).with_tape(tape);
    out.tape(Line::Start(tape::Header {
        version: env!("CARGO_PKG_VERSION").into(),
        mode: "lockstep".into(),
        start_s: sup.start_s(),
        intrinsics: opts.intrinsics.clone(),
        avoidance: opts.avoidance,
        autostart: sup.params().autostart,
        max_time_s: opts.max_time_s,
        depth_expected: sup.params().depth_expected,
    }));
    out.record(Item::Camera { intrinsics: opts.intrinsics.clone(), mount: cfg.camera.mount() });
    out.record(Item::Scene(super::sketch(&opts.arena)));
    let origin = opts.arena.takeoff.position_m;
    for f in &opts.faults.faults {
        out.event(0.0, &format!("fault planned: {f} (seconds after takeoff)"))?;
    }
    // When the setpoint of frame k leaves after frame k + 1 is taken, the two run at once.
    let overlap = opts.processing_latency_s >= period - 1e-9;
    let pool = Exec::new(opts.threads)?;
    camera.set_parallel(pool.parallel());
    let mut st = LoopState::default();
    // How much of frame k to draw before its step, as far as is known before that: the
    // depth network's frames whole, while tags are read the window detection will look in
    // (a miss draws the rest), otherwise nothing.
    let depth_every = world.depth_every;
    let (width, height) = (opts.intrinsics.width as usize, opts.intrinsics.height as usize);
    let to_draw = |k: u64, sup: &Supervisor, perception: &Perception| {
        let win = sup.mission().state().reads_tags().then(|| {
            perception.window(sup.mission().target_id(), width, height).unwrap_or_else(|| Window::whole(width, height))
        });
        let nothing = Window { u0: 0, v0: 0, u1: 0, v1: 0 };
        match (win, k.is_multiple_of(depth_every)) {
            _ if !opts.lazy_frames => Draw::Whole,
            (Some(w), _) if w.is_whole(width, height) => Draw::Whole,
            (Some(w), true) => Draw::Depth(w),
            (Some(w), false) => Draw::Window(w),
            (None, true) => Draw::Depth(nothing),
            (None, false) => Draw::Latent,
        }
    };
    let mut frame = CaptureJob::of(&world.ls.px4.vehicle, 0.0, 0).expose(&mut camera);
    let first = to_draw(0, &sup, &perception);
    pool.install(|| first.apply(&camera, &mut frame));
    loop {
        let t = st.frames as f64 * period;
        let since_takeoff = sup.takeoff_s().map(|s| t - s);
        if world.faults.is(since_takeoff, FaultKind::PilotTakeover) {
            world.ls.px4.pilot_takeover();
        }
        world.inject(&mut camera, t, since_takeoff);
        let seen = observe(&world, &st);
        out.tape(Line::Tick { t, seen });
        if let Some(o) = sup.tick(t, &seen) {
            world.outbox.push_back((t + opts.processing_latency_s, o));
        }
        out.notes(sup.take_notes())?;
        // The step reads the frame if the mission reads tags now (it may have entered such
        // a state since the frame was taken), whether its pixels are drawn yet or not.
        let read = sup.mission().state().reads_tags();
        let delivered = deliver(&mut world, &camera, &mut frame, since_takeoff);
        if delivered && out.wants_image(t) {
            pool.install(|| camera.develop(&mut frame));
            let (w, h) = (width, height);
            out.record(Item::Image {
                t,
                frame: frame.sequence,
                width: w,
                height: h,
                rgb: Arc::new(frame.canvas.rgb.data.clone()),
            });
        }
        let sequence = frame.sequence;
        // What the autopilot has reported by the time of this frame.
        let reported = (world.link.vehicle_state(), world.link.tilt());
        let draw = to_draw(st.frames + 1, &sup, &perception);
        let mut step = |world: &mut World, frame: &mut Frame, perception: &mut Perception, camera: &SimCamera| {
            let ctx = Step { t, reported, delivered, since_takeoff, read };
            perceive(world, &mut sup, perception, &mut st, Developing { camera, frame }, &ctx)
        };
        let (output, next_frame) = if overlap {
            fly_frame(&mut world, t, period, since_takeoff);
            let mut next = CaptureJob::of(&world.ls.px4.vehicle, t + period, frame.sequence + 1).expose(&mut camera);
            let camera = &camera;
            let (output, ()) =
                pool.join(|| step(&mut world, &mut frame, &mut perception, camera), || draw.apply(camera, &mut next));
            (output, next)
        } else {
            let output = pool.install(|| step(&mut world, &mut frame, &mut perception, &camera));
            if let Some(s) = &output {
                world.outbox.push_back((t + opts.processing_latency_s, s.output.clone()));
            }
            fly_frame(&mut world, t, period, since_takeoff);
            let mut next = CaptureJob::of(&world.ls.px4.vehicle, t + period, frame.sequence + 1).expose(&mut camera);
            // The step is done: the window is where this frame's detection puts it.
            let draw = to_draw(st.frames + 1, &sup, &perception);
            pool.install(|| draw.apply(&camera, &mut next));
            (output, next)
        };
        if let Some(Stepped { mut row, output: o, detections, depth }) = output {
            if overlap {
                world.outbox.push_back((t + opts.processing_latency_s, o.clone()));
            }
            out.tape_step(TapeStep {
                t,
                frame: sequence,
                vehicle: reported.0,
                tilt: reported.1,
                gray: read.then_some((&frame.canvas.luma[..], width, height)),
                detections: &detections,
                depth,
                row: &row,
            });
            // The row's vehicle state and truth are those at the end of the frame.
            let (pose, velocity) = super::truth_of(&world.ls.px4.vehicle);
            (row.truth, row.truth_velocity) = (Some(pose), Some(velocity));
            row.measured = Some(control::measured(&world.link));
            let vs = world.link.vehicle_state();
            (row.armed, row.offboard, row.altitude_m) = (vs.armed, vs.offboard, vs.altitude_m);
            out.row(&row, sup.mission(), &o)?;
            if out.is_recording() {
                let p = world.link.autopilot.position_ned;
                let desired = row
                    .gate
                    .filter(|_| row.q.is_some())
                    .and_then(|g| cfg.mission.gates.get(g))
                    .map(|g| desired_square(g, &opts.intrinsics));
                let position_ned = Some([origin[0] + p[0], origin[1] + p[1], p[2]]);
                out.record(Item::Step { frame: sequence, detections, desired, row: Box::new(row), position_ned });
            }
        }
        for item in world.recorded.drain(..) {
            out.record(item);
        }
        camera.recycle(std::mem::replace(&mut frame, next_frame));
        for (at, text) in std::mem::take(&mut world.events) {
            out.event(at, &text)?;
        }
        out.link_events(t, world.link.take_events())?;
        st.frames += 1;
        let over = sup.is_over(t, &observe(&world, &st));
        out.notes(sup.take_notes())?;
        if over {
            break;
        }
    }
    out.finish_recording(world.ls.now_s())?;
    out.finish_tape(world.ls.now_s())?;
    summarize(opts, &world, &sup, &st, wall, &mut out)
}

/// The arena beside the run, for `air report`'s top view.
pub fn write_arena(run_dir: &std::path::Path, arena: &Arena) -> Result<()> {
    let path = run_dir.join("arena.toml");
    let text = toml::to_string(arena).map_err(|e| anyhow::anyhow!("cannot write the arena as TOML: {e}"))?;
    std::fs::create_dir_all(run_dir).map_err(|e| anyhow::anyhow!("cannot create {}: {e}", run_dir.display()))?;
    std::fs::write(&path, text).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))
}

/// The control step's context in one frame.
struct Step {
    t: f64,
    reported: (common::mission::VehicleState, common::frames::Tilt),
    delivered: bool,
    since_takeoff: Option<f64>,
    /// Whether the step looks at the frame's pixels.
    read: bool,
}

/// Depth beside the control loop (its result arrives after its latency), then detection
/// and the mission; `None` when the frame did not reach the control loop.
fn perceive(
    world: &mut World,
    sup: &mut Supervisor,
    perception: &mut Perception,
    st: &mut LoopState,
    mut frame: Developing,
    ctx: &Step,
) -> Option<Stepped> {
    let t = ctx.t;
    if !ctx.delivered {
        return None;
    }
    st.last_frame_s = Some(t);
    let depth_stalled = world.faults.is(ctx.since_takeoff, FaultKind::DepthStall);
    if st.frames.is_multiple_of(world.depth_every) && !depth_stalled {
        let mut map = world.midas.map(frame.camera.develop_network_depth(frame.frame));
        if world.faults.is(ctx.since_takeoff, FaultKind::DepthGarbage) {
            spoil(&mut map.data);
        }
        let cam = perception.intrinsics();
        let gate = perception.gate_region(cam.width as usize, cam.height as usize);
        match world.obstacles.report_toward(&map, t, gate) {
            Ok(report) => {
                let map = Arc::new(map);
                let taped = world.taping.then(|| (frame.frame.sequence, t, Arc::clone(&map)));
                world.pending_depth.push(PendingDepth { at: t + world.depth_latency_s, report, map: taped });
                if world.recording {
                    world.recorded.push(Item::Depth {
                        t,
                        frame: frame.frame.sequence,
                        map,
                        params: world.obstacles.mask,
                        gate,
                        centroid: report.analysis.centroid_px,
                        side: report.side.to_string(),
                    });
                }
            }
            Err(rejected) => {
                world.depth_rejected += 1;
                if world.depth_rejected == 1 || world.depth_rejected.is_multiple_of(50) {
                    world.events.push((t, format!("{rejected} ({} so far)", world.depth_rejected)));
                }
            }
        }
    }
    let ready = world.pending_depth.iter().rposition(|p| p.at <= t + 1e-9);
    let (obstacle, depth) = match ready {
        Some(i) => {
            let p = world.pending_depth.drain(..=i).next_back()?;
            st.last_depth_s = Some(t);
            (Some(p.report), p.map)
        }
        None => (None, None),
    };
    let t0 = Instant::now();
    let view: Option<&mut dyn GrayFrame> = ctx.read.then_some(&mut frame);
    let step = control::step(sup, perception, t, view, ctx.reported, obstacle.as_ref());
    st.latencies_ms.push(t0.elapsed().as_secs_f64() * 1000.0);
    let row = step.row(t, sup.mission(), obstacle.as_ref(), ctx.reported.0);
    Some(Stepped { row, output: step.output, detections: step.detections, depth })
}

/// What a control step in lockstep gives back.
struct Stepped {
    row: crate::runlog::Row,
    output: MissionOutput,
    detections: Vec<vision::detect::Detection>,
    /// The depth map it decided with, for the replay tape.
    depth: Option<TapedDepth>,
}

/// What a broken network gives: NaN, +inf and -inf scattered through the map.
pub(crate) fn spoil(map: &mut [f32]) {
    for (i, v) in map.iter_mut().enumerate() {
        match i % 97 {
            0 => *v = f32::NAN,
            31 => *v = f32::INFINITY,
            62 => *v = f32::NEG_INFINITY,
            _ => {}
        }
    }
}

/// What the supervisor is told at a frame.
fn observe(world: &World, st: &LoopState) -> Observed {
    let mut seen = control::observed(&world.link, st.last_frame_s, st.last_depth_s);
    seen.crashed = world.ls.px4.vehicle.crashed;
    seen
}

/// Whether this frame reaches the control loop, and what it looks like when it does.
fn deliver(world: &mut World, camera: &SimCamera, frame: &mut Frame, since_takeoff: Option<f64>) -> bool {
    let f = &world.faults;
    if f.is(since_takeoff, FaultKind::CameraStall) {
        return false;
    }
    if let Some(FaultKind::FrameDrop { probability }) =
        f.active(since_takeoff, |k| matches!(k, FaultKind::FrameDrop { .. }))
        && world.fault_rng.next_f64() < probability
    {
        return false;
    }
    if f.is(since_takeoff, FaultKind::CameraBlack) {
        // A black frame shows MiDaS nothing near: a flat, far map.
        frame.fill(camera, 0, f32::INFINITY);
    }
    true
}

/// Flies the simulation from `t` to `t + period` in ten steps, handing each queued
/// decision to the link in the step that reaches its departure time, and passing messages
/// both ways unless a fault stops them.
fn fly_frame(world: &mut World, t: f64, period: f64, since_takeoff: Option<f64>) {
    let link_down = world.faults.is(since_takeoff, FaultKind::Px4Link);
    let no_heartbeat = world.faults.is(since_takeoff, FaultKind::Px4Heartbeat);
    let chunks = 10;
    for j in 1..=chunks {
        let target = t + period * f64::from(j) / f64::from(chunks);
        while world.outbox.front().is_some_and(|(at, _)| *at <= target + 1e-12) {
            let Some((_, output)) = world.outbox.pop_front() else { break };
            control::apply(&mut world.link, world.ls.now_s(), &output);
        }
        let now = target - world.ls.now_s();
        for m in world.ls.advance(now) {
            let dropped = link_down || (no_heartbeat && matches!(m, MavMessage::HEARTBEAT(_)));
            if !dropped {
                world.link.on_message(world.ls.now_s(), groundlink::px4::AUTOPILOT_COMPONENT, &m);
            }
        }
        for m in world.link.poll(world.ls.now_s()) {
            if !link_down {
                world.ls.send(m);
            }
        }
    }
}

/// The summary of the run, written into its folder.
fn summarize(
    opts: &SimOptions,
    world: &World,
    sup: &Supervisor,
    st: &LoopState,
    wall: Instant,
    out: &mut Outputs,
) -> Result<Summary> {
    let sim_time_s = world.ls.now_s();
    let v = &world.ls.px4.vehicle;
    let truth = Truth {
        crossings: v.crossings.clone(),
        collisions: v.collisions.clone(),
        min_obstacle_clearance_m: v.min_obstacle_clearance_m,
        setpoint_gaps_s: world.ls.px4.setpoint_gaps_s.clone(),
    };
    let figures = LoopFigures {
        gates_total: opts.config.mission.gates.len(),
        latencies_ms: &st.latencies_ms,
        run_time_s: sim_time_s,
        wall_time_s: wall.elapsed().as_secs_f64(),
        mode: "lockstep",
        seed: opts.seed,
        run_dir: opts.run_dir.as_ref().map(|d| d.display().to_string()),
        depth_maps_rejected: world.depth_rejected,
    };
    let summary = Summary::new(&sup.measured(sim_time_s), &figures, Some(&truth));
    out.summary(&serde_json::to_string_pretty(&summary)?)?;
    Ok(summary)
}
