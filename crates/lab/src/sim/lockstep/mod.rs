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

mod frames;
mod network;

use frames::{CaptureJob, Developing, DrawPlan};
use mavlink::dialects::common::MavMessage;
use network::{count_manoeuvres, load_network, network_map};

use common::avoidance::ObstacleReport;
use common::camera::CameraIntrinsics;
use common::config::Config;
use common::mission::MissionOutput;
use common::rng::{SplitMix64, Stream};
use common::supervisor::{Observed, Supervisor};
use sim::arena::Arena;
use sim::faults::{FaultKind, FaultPlan};
use sim::lockstep::{Frame, Lockstep, LockstepOptions, SimCamera};
use sim::px4::EstimatorChoice;
use vision::obstacles::ObstacleDetector;

use crate::sim::midas::{MidasLike, MidasLikeParams};
use flight::control::{self, GrayFrame, Perception};
use flight::loops::{Flight, LoopMeasured};
use flight::outputs::Outputs;
use flight::px4_link::Px4Link;
use flight::recording::{Item, RecordOptions, Recorder};
use flight::runlog::RunLog;
use flight::summary::{Summary, Truth};
use flight::tape::{Line, Tape, TapeStep, TapedDepth};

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
    /// The autopilot flies on, and reports, the estimate of the arena's `[estimator]`
    /// (`false`: on the truth, a kinder world kept for comparison).
    pub estimator: bool,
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
    /// Fly on this depth network (ONNX, through the same ort path as `air run`) on the
    /// rendered RGB frames, instead of the simulator's MiDaS-like source. Its maps arrive
    /// at `depth_rate_hz` after `depth_latency_s`, as the source's do; the inference time
    /// measured is in the summary, to check that the network keeps that rate.
    pub depth_model: Option<vision::depth::DepthConfig>,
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
            estimator: true,
            threads: 0,
            lazy_frames: false,
            replace_run_dir: false,
            record: None,
            record_frames: false,
            depth_model: None,
        }
    }
}

/// A decision waiting for its departure time.
type Queued = (f64, MissionOutput);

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
    /// The depth network flown on instead of `midas`, if any.
    net: Option<Box<dyn flight::depth::DepthEngine>>,
    /// Its inference time per map, ms.
    inference_ms: Vec<f64>,
    /// Avoidance manoeuvres begun, and those begun with no cylinder near ahead by the
    /// simulator's truth (see [`false_manoeuvre`]).
    manoeuvres: u64,
    false_manoeuvres: u64,
    was_locked: bool,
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
    fn new(opts: &SimOptions) -> Result<World> {
        let cfg = &opts.config;
        Ok(World {
            ls: Lockstep::new(
                opts.arena.clone(),
                LockstepOptions {
                    seed: opts.seed,
                    wind_mean_m_s: nalgebra::Vector3::new(opts.wind_mean_m_s[0], opts.wind_mean_m_s[1], 0.0),
                    gust_sigma_m_s: opts.gust_sigma_m_s,
                    px4: sim::px4::Px4Params {
                        estimator: if opts.estimator { EstimatorChoice::Arena } else { EstimatorChoice::Off },
                        estimator_seed: Stream::Estimator.seed(opts.seed),
                        ..Default::default()
                    },
                    ..LockstepOptions::default()
                },
            ),
            link: Px4Link::new(flight::px4_link::LinkParams::of(cfg)),
            midas: MidasLike::new(MidasLikeParams::default(), Stream::Depth.seed(opts.seed)),
            net: opts.depth_model.as_ref().map(load_network).transpose()?,
            inference_ms: Vec::new(),
            manoeuvres: 0,
            false_manoeuvres: 0,
            was_locked: false,
            obstacles: ObstacleDetector::for_avoidance(&cfg.avoidance, &opts.intrinsics),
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
        })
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

impl SimOptions {
    /// How this flight is flown, as both loops describe it.
    fn flight(&self) -> Flight<'_> {
        Flight {
            config: &self.config,
            intrinsics: &self.intrinsics,
            avoidance: self.avoidance,
            autostart: true,
            max_time_s: self.max_time_s,
            depth_expected: self.avoidance,
            mode: "lockstep",
            seed: self.seed,
            origin: Some(self.arena.takeoff.position_m),
        }
    }
}

/// The run folder (with the arena), the recording and the tape.
fn open_outputs<'p>(opts: &SimOptions, progress: impl FnMut(&str) + 'p) -> Result<Outputs<'p>> {
    let open = if opts.replace_run_dir { RunLog::replace } else { RunLog::create };
    let log = opts.run_dir.as_ref().map(|d| open(d, &opts.config.to_toml())).transpose()?;
    if let Some(d) = &opts.run_dir {
        write_arena(d, &opts.arena)?;
    }
    let recorder = opts.record.as_ref().map(|r| Recorder::start(r, "ibvs-drone")).transpose()?;
    let tape = match (&opts.run_dir, opts.record_frames) {
        // Simulated time loses nothing by waiting for the writer: the tape is whole.
        (Some(d), true) => Some(Tape::start(d)?.waiting()),
        (None, true) => anyhow::bail!("--record-frames needs a run folder"),
        (_, false) => None,
    };
    Ok(Outputs::new(progress, log, None).with_recorder(recorder).with_tape(tape))
}

/// The simulated camera of a flight, its depth frames at the network's input size.
fn camera_of(opts: &SimOptions, world: &World, pool: &Exec) -> SimCamera {
    let seed = Stream::Camera.seed(opts.seed);
    let mut camera = SimCamera::new(opts.intrinsics.clone(), &opts.arena, opts.config.camera.mount(), seed);
    camera.noise_sigma = opts.noise_sigma;
    let midas = &world.midas.params;
    camera.set_depth_size(midas.width as u32, midas.height as u32, &opts.arena);
    camera.set_parallel(pool.parallel());
    camera
}

/// Flies the mission in simulated time. `progress` receives human-readable lines.
pub fn run_lockstep(opts: &SimOptions, progress: impl FnMut(&str)) -> Result<Summary> {
    let wall = Instant::now();
    let flight = opts.flight();
    let period = 1.0 / opts.config.runtime.camera_rate_hz;
    let mut world = World::new(opts)?;
    let pool = Exec::new(opts.threads)?;
    let mut camera = camera_of(opts, &world, &pool);
    let mut perception = Perception::new(&opts.config, opts.intrinsics.clone())?;
    let mut sup = flight.supervisor(0.0)?;
    let mut out = open_outputs(opts, progress)?;
    out.tape(flight.tape_header(&sup));
    out.record(Item::Camera { intrinsics: opts.intrinsics.clone(), mount: opts.config.camera.mount() });
    out.record(Item::Scene(super::sketch(&opts.arena)));
    for f in &opts.faults.faults {
        out.event(0.0, &format!("fault planned: {f} (seconds after takeoff)"))?;
    }
    let (width, height) = (opts.intrinsics.width as usize, opts.intrinsics.height as usize);
    let plan = DrawPlan {
        lazy: opts.lazy_frames,
        width,
        height,
        depth_every: world.depth_every,
        depth_reads_rgb: world.net.is_some(),
    };
    let mut st = LoopState::default();
    let mut frame = CaptureJob::of(&world.ls.px4.vehicle, 0.0, 0).expose(&mut camera);
    let first = plan.of(0, &sup, &perception);
    pool.install(|| first.apply(&camera, &mut frame));
    let mut parts = Parts { world: &mut world, camera: &mut camera, perception: &mut perception, pool: &pool };
    loop {
        let t = st.frames as f64 * period;
        let next = fly_one_frame(opts, &flight, &plan, &mut parts, &mut sup, &mut st, &mut out, &mut frame, t)?;
        parts.camera.recycle(std::mem::replace(&mut frame, next));
        st.frames += 1;
        let over = sup.is_over(t, &observe(parts.world, &st));
        out.notes(sup.take_notes())?;
        if over {
            break;
        }
    }
    out.finish_recording(world.ls.now_s())?;
    out.finish_tape(world.ls.now_s())?;
    summarize(opts, &flight, &world, &sup, &st, wall, &mut out)
}

/// What a lockstep flight steps, besides the supervisor and the outputs.
struct Parts<'a> {
    world: &'a mut World,
    camera: &'a mut SimCamera,
    perception: &'a mut Perception,
    pool: &'a Exec,
}

/// One frame at `t`: the supervisor's turn, the frame's delivery and control step, the
/// world flown to the next frame (at once with the step when the setpoint leaves after the
/// next frame is taken), and the outputs. Returns the next frame, taken.
#[allow(clippy::too_many_arguments)]
fn fly_one_frame(
    opts: &SimOptions,
    flight: &Flight,
    plan: &DrawPlan,
    p: &mut Parts,
    sup: &mut Supervisor,
    st: &mut LoopState,
    out: &mut Outputs,
    frame: &mut Frame,
    t: f64,
) -> Result<Frame> {
    let period = 1.0 / opts.config.runtime.camera_rate_hz;
    let since_takeoff = sup.takeoff_s().map(|s| t - s);
    before_frame(p.world, p.camera, sup, st, out, t, since_takeoff, opts.processing_latency_s)?;
    // The step reads the frame if the mission reads tags now (it may have entered such a
    // state since the frame was taken), whether its pixels are drawn yet or not.
    let read = sup.mission().state().reads_tags();
    let delivered = deliver(p.world, p.camera, frame, since_takeoff);
    if delivered && out.wants_image(t) {
        p.pool.install(|| p.camera.develop(frame));
        let rgb = Arc::new(frame.canvas.rgb.data.clone());
        out.record(Item::Image { t, frame: frame.sequence, width: plan.width, height: plan.height, rgb });
    }
    let sequence = frame.sequence;
    // What the autopilot has reported by the time of this frame.
    let reported = (p.world.link.vehicle_state(), p.world.link.tilt());
    let ctx = Step { flight, t, reported, delivered, since_takeoff, read };
    // When the setpoint of frame k leaves after frame k + 1 is taken, the two run at once.
    let overlap = opts.processing_latency_s >= period - 1e-9;
    let (stepped, next) = if overlap {
        let draw = plan.of(st.frames + 1, sup, p.perception);
        fly_frame(p.world, t, period, since_takeoff);
        let mut next = CaptureJob::of(&p.world.ls.px4.vehicle, t + period, sequence + 1).expose(p.camera);
        let (world, perception, camera) = (&mut *p.world, &mut *p.perception, &*p.camera);
        let step = || perceive(world, sup, perception, st, Developing { camera, frame }, &ctx);
        let (stepped, ()) = p.pool.join(step, || draw.apply(camera, &mut next));
        if let Some(s) = &stepped {
            p.world.outbox.push_back((t + opts.processing_latency_s, s.output.clone()));
        }
        (stepped, next)
    } else {
        let (world, perception, camera) = (&mut *p.world, &mut *p.perception, &*p.camera);
        let stepped = p.pool.install(|| perceive(world, sup, perception, st, Developing { camera, frame }, &ctx));
        if let Some(s) = &stepped {
            p.world.outbox.push_back((t + opts.processing_latency_s, s.output.clone()));
        }
        fly_frame(p.world, t, period, since_takeoff);
        let mut next = CaptureJob::of(&p.world.ls.px4.vehicle, t + period, sequence + 1).expose(p.camera);
        // The step is done: the window is where this frame's detection puts it.
        let draw = plan.of(st.frames + 1, sup, p.perception);
        p.pool.install(|| draw.apply(p.camera, &mut next));
        (stepped, next)
    };
    if let Some(stepped) = stepped {
        let gray = read.then_some((&frame.canvas.luma[..], plan.width, plan.height));
        write_step(flight, p.world, sup, out, stepped, &ctx, sequence, gray)?;
    }
    count_manoeuvres(p.world, sup, &opts.arena);
    for item in p.world.recorded.drain(..) {
        out.record(item);
    }
    for (at, text) in std::mem::take(&mut p.world.events) {
        out.event(at, &text)?;
    }
    out.link_events(t, p.world.link.take_events())?;
    Ok(next)
}

/// The supervisor's turn before a frame: the world's faults, the time rules.
#[allow(clippy::too_many_arguments)]
fn before_frame(
    world: &mut World,
    camera: &mut SimCamera,
    sup: &mut Supervisor,
    st: &LoopState,
    out: &mut Outputs,
    t: f64,
    since_takeoff: Option<f64>,
    processing_latency_s: f64,
) -> Result<()> {
    if world.faults.is(since_takeoff, FaultKind::PilotTakeover) {
        world.ls.px4.pilot_takeover();
    }
    world.inject(camera, t, since_takeoff);
    let seen = observe(world, st);
    out.tape(Line::Tick { t, seen });
    if let Some(o) = sup.tick(t, &seen) {
        world.outbox.push_back((t + processing_latency_s, o));
    }
    out.notes(sup.take_notes())
}

/// A control step's tape line, telemetry row and recording.
#[allow(clippy::too_many_arguments)]
fn write_step(
    flight: &Flight,
    world: &World,
    sup: &Supervisor,
    out: &mut Outputs,
    stepped: Stepped,
    ctx: &Step,
    sequence: u64,
    gray: Option<(&[u8], usize, usize)>,
) -> Result<()> {
    let Stepped { mut row, output, detections, depth } = stepped;
    out.tape_step(TapeStep {
        t: ctx.t,
        frame: sequence,
        vehicle: ctx.reported.0,
        tilt: ctx.reported.1,
        gray,
        detections: &detections,
        depth,
        row: &row,
    });
    // The row's vehicle state and truth are those at the end of the frame.
    let (pose, velocity) = super::truth_of(&world.ls.px4.vehicle);
    (row.truth, row.truth_velocity) = (Some(pose), Some(velocity));
    let movers = &world.ls.px4.vehicle.movers;
    row.movers = if movers.is_empty() { Vec::new() } else { super::mover_sketch(&movers.poses(world.ls.now_s())) };
    row.measured = Some(control::measured(&world.link));
    row.estimate = Some(control::estimate(&world.link));
    let vs = world.link.vehicle_state();
    (row.armed, row.offboard, row.altitude_m) = (vs.armed, vs.offboard, vs.altitude_m);
    out.row(&row, sup.mission(), &output)?;
    if out.is_recording() {
        out.record(flight.step_item(sequence, detections, row, world.link.autopilot.position_ned));
    }
    Ok(())
}

/// The arena beside the run, for `air report`'s top view.
pub fn write_arena(run_dir: &std::path::Path, arena: &Arena) -> Result<()> {
    let path = run_dir.join("arena.toml");
    let text = toml::to_string(arena).map_err(|e| anyhow::anyhow!("cannot write the arena as TOML: {e}"))?;
    std::fs::create_dir_all(run_dir).map_err(|e| anyhow::anyhow!("cannot create {}: {e}", run_dir.display()))?;
    std::fs::write(&path, text).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))
}

/// The control step's context in one frame.
struct Step<'a> {
    flight: &'a Flight<'a>,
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
        let mut map = match network_map(world, &mut frame) {
            Some(map) => map,
            None => world.midas.map(frame.camera.develop_network_depth(frame.frame)),
        };
        if world.faults.is(ctx.since_takeoff, FaultKind::DepthGarbage) {
            spoil(&mut map.data);
        }
        let cam = perception.intrinsics();
        let gate = perception.gate_region(cam.width as usize, cam.height as usize);
        let floor = perception.floor_view(&ctx.reported.0, ctx.reported.1);
        match world.obstacles.report_calibrated(&mut map, t, gate, floor.as_ref()) {
            Ok(report) => {
                let map = Arc::new(map);
                let taped = world.taping.then(|| (frame.frame.sequence, t, Arc::clone(&map)));
                world.pending_depth.push(PendingDepth { at: t + world.depth_latency_s, report, map: taped });
                if world.recording {
                    world.recorded.push(ctx.flight.depth_item(t, frame.frame.sequence, map, gate, &report));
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
    row: flight::runlog::Row,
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
    flight: &Flight,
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
        min_mover_clearance_m: v.min_mover_clearance_m,
        mover_in_view_s: v.mover_in_view_s,
        setpoint_gaps_s: world.ls.px4.setpoint_gaps_s.clone(),
    };
    let measured = LoopMeasured {
        latencies_ms: &st.latencies_ms,
        run_time_s: sim_time_s,
        wall_time_s: wall.elapsed().as_secs_f64(),
        depth_maps_rejected: world.depth_rejected,
    };
    let figures = flight.figures(measured, opts.run_dir.as_ref().map(|d| d.display().to_string()));
    let mut summary = Summary::new(&sup.measured(sim_time_s), &figures, Some(&truth));
    summary.depth_source = match (&world.net, &opts.depth_model) {
        (Some(net), Some(m)) => format!("{} ({})", net.describe(), m.model.display()),
        _ => "the simulator's MiDaS-like source (an oracle)".into(),
    };
    summary.depth_inference_ms_p50 =
        (!world.inference_ms.is_empty()).then(|| flight::summary::percentile(&world.inference_ms, 50.0));
    summary.avoidance_manoeuvres = Some(world.manoeuvres);
    summary.false_manoeuvres = Some(world.false_manoeuvres);
    out.summary(&serde_json::to_string_pretty(&summary)?)?;
    Ok(summary)
}
