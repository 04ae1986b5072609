//! `air sim`, `air eval`, `air report` and the simulated camera of `air run --camera sim`,
//! wired from plain option structs: the `air` binary turns its flags into these and prints
//! what they return.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use anyhow::{Context, Result};

use common::camera::CameraIntrinsics;
use common::config::Config;
use common::rng::Stream;
use flight::clock::{Clock, WallClock};
use flight::depth::DepthEngine;
use flight::ground::{GroundOptions, GroundSettings, Silence};
use flight::px4_link::Px4Link;
use flight::recording::RecordOptions;
use flight::runtime::{Realtime, TruthProbe};
use flight::summary::Summary;
use sim::faults::{Fault, FaultKind, FaultPlan};
use sim::lockstep::SimCamera;
use vision::camera::CameraSource;

use crate::eval::run::{Batch, Shard, run_batch};
use crate::sim::camera::SimCameraSource;
use crate::sim::live_faults::{FaultyDepth, LiveFaults};
use crate::sim::lockstep::{SimOptions, run_lockstep};
use crate::sim::midas::{MidasLike, MidasLikeParams};
use crate::sim::px4::{SimPx4, TruePose};

/// A TOML fault list (`faults = [...]`); errors name the file and the entry.
pub fn read_fault_list(path: &Path) -> Result<FaultPlan> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read fault list {}", path.display()))?;
    Ok(FaultPlan::from_toml_str(&text, &path.display().to_string())?)
}

/// The arena file at `path`; `None`: the built-in paper arena.
pub fn load_arena(path: Option<&Path>) -> Result<sim::arena::Arena> {
    match path {
        None => Ok(sim::arena::Arena::paper_default()),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read arena file {}", p.display()))?;
            Ok(sim::arena::Arena::from_toml_str(&text, &p.display().to_string())?)
        }
    }
}

/// The simulator's MiDaS-like depth source (`air depth-threshold --sim-depth`).
pub fn sim_depth(seed: u64) -> Box<dyn DepthEngine> {
    midas(seed)
}

/// The obstacle distances `air depth-threshold --render` views a cylinder from, m.
pub const THRESHOLD_DISTANCES_M: [f64; 6] = [0.8, 1.0, 1.5, 2.0, 3.0, 4.0];

/// One rendered threshold view: the obstacle's distance, the frame, and the box of the
/// map that holds the obstacle.
pub type ThresholdView = (f64, vision::camera::Frame, flight::threshold::Roi);

/// `air depth-threshold --render`: frames of one cylinder straight ahead in the default
/// room, its surface at each of [`THRESHOLD_DISTANCES_M`], seen by the configured camera at
/// `height_m`; each with the box of the map that holds the cylinder (the middle half of its
/// width, the middle fifth of the image's height).
pub fn threshold_views(config: &Config, intrinsics: &CameraIntrinsics, height_m: f64) -> Vec<ThresholdView> {
    let mut arena = sim::arena::Arena::paper_default();
    arena.gates.clear();
    let (cx, radius) = (7.0, 0.25);
    arena.obstacles = vec![sim::arena::Cylinder {
        position_m: [cx, 0.0],
        radius_m: radius,
        height_m: 2.5,
        colour: [0.55, 0.25, 0.2],
    }];
    let mut camera = SimCamera::new(intrinsics.clone(), &arena, config.camera.mount(), Stream::Camera.seed(1));
    THRESHOLD_DISTANCES_M
        .iter()
        .enumerate()
        .map(|(k, &d)| {
            let position = nalgebra::Vector3::new(cx - radius - d, 0.0, -height_m);
            threshold_view(&mut camera, intrinsics, position, 0.0, radius, d, k)
        })
        .collect()
}

/// `air depth-threshold --render --arenas N`: the cylinders of `arenas` evaluation arenas
/// (the default spec, from arena seed `seed` on; the trained texture families lab, wood
/// and brick in turn), each seen as the flight meets it: from the leg's start (the
/// takeoff or the previous gate), straight at it, its surface at each of
/// [`THRESHOLD_DISTANCES_M`], at `height_m`, with the gates, the other cylinders and the
/// room's texture behind it. Views that would stand in another cylinder, a gate or a wall
/// are left out. A network's map, calibrated on the floor, reads a cylinder in such a
/// scene differently from one alone in an empty room.
pub fn threshold_views_in_arenas(
    config: &Config,
    intrinsics: &CameraIntrinsics,
    height_m: f64,
    arenas: usize,
    seed: u64,
) -> Vec<ThresholdView> {
    use sim::arena::TextureFamily;
    let families = [TextureFamily::Lab, TextureFamily::Wood, TextureFamily::Brick];
    let spec = crate::eval::spec::Spec::default();
    let mut out = Vec::new();
    let (mut arena_seed, mut used) = (seed, 0);
    while used < arenas && arena_seed < seed + 100 * arenas as u64 {
        arena_seed += 1;
        let Ok(generated) = crate::eval::arenas::generate(&spec, arena_seed - 1) else { continue };
        let mut arena = generated.arena;
        if arena.obstacles.is_empty() {
            continue;
        }
        arena.look.family = families[used % families.len()];
        used += 1;
        let mut camera =
            SimCamera::new(intrinsics.clone(), &arena, config.camera.mount(), Stream::Camera.seed(arena_seed));
        camera.noise_sigma = generated.case.noise_sigma;
        for c in &arena.obstacles {
            let at = nalgebra::Vector2::new(c.position_m[0], c.position_m[1]);
            // The leg's start: the last gate (or the takeoff) before the cylinder along the course.
            let start = std::iter::once(arena.takeoff.position_m)
                .chain(arena.gates.iter().map(|g| g.position_m))
                .map(|p| nalgebra::Vector2::new(p[0], p[1]))
                .filter(|p| (p - at).norm() > c.radius_m + 1.0)
                .min_by(|a, b| (a - at).norm().total_cmp(&(b - at).norm()));
            let Some(start) = start else { continue };
            let Some(toward) = (at - start).try_normalize(1e-9) else { continue };
            for &d in &THRESHOLD_DISTANCES_M {
                let p = at - toward * (c.radius_m + d);
                if !crate::dataset::clear_point(&arena, p.x, p.y) || !clear_line_of_sight(&arena, p, at, c.radius_m) {
                    continue;
                }
                let position = nalgebra::Vector3::new(p.x, p.y, -height_m);
                let yaw = toward.y.atan2(toward.x);
                out.push(threshold_view(&mut camera, intrinsics, position, yaw, c.radius_m, d, out.len()));
            }
        }
    }
    out
}

/// Nothing stands between `from` and the cylinder at `to`: no gate within 0.7 m of the
/// line (its posts, bars and panel), no other cylinder within its radius and 0.1 m.
fn clear_line_of_sight(
    arena: &sim::arena::Arena,
    from: nalgebra::Vector2<f64>,
    to: nalgebra::Vector2<f64>,
    radius: f64,
) -> bool {
    let length = (to - from).norm() - radius;
    let along = (to - from) / (to - from).norm().max(1e-9);
    let off_line = |q: [f64; 2], margin: f64| {
        let v = nalgebra::Vector2::new(q[0], q[1]) - from;
        let t = v.dot(&along);
        t > -margin && t < length + margin && (v - along * t).norm() < margin
    };
    arena.gates.iter().all(|g| !off_line(g.position_m, 0.7))
        && arena
            .obstacles
            .iter()
            .filter(|o| (nalgebra::Vector2::new(o.position_m[0], o.position_m[1]) - to).norm() > 1e-6)
            .all(|o| !off_line(o.position_m, o.radius_m + 0.1))
}

/// The frame at `position` looking along `yaw`, level, with the box that holds a cylinder
/// of `radius` whose surface is `d` ahead.
fn threshold_view(
    camera: &mut SimCamera,
    intrinsics: &CameraIntrinsics,
    position: nalgebra::Vector3<f64>,
    yaw: f64,
    radius: f64,
    d: f64,
    k: usize,
) -> ThresholdView {
    let f = camera.capture_at(position, [0.0, 0.0, yaw], nalgebra::Vector3::zeros(), k as f64, k as u64);
    let c = f.canvas;
    let frame = vision::camera::Frame {
        sequence: k as u64,
        time_s: k as f64,
        width: c.rgb.width,
        height: c.rgb.height,
        rgb: c.rgb.data,
        luma: Some(c.luma),
        depth_m: Some(c.depth.data),
    };
    // The cylinder's half-width as a fraction of the image width.
    let half = (radius / (d + radius)).atan() * intrinsics.fx / f64::from(intrinsics.width);
    let roi = flight::threshold::Roi { x: 0.5 - half / 2.0, y: 0.4, w: half, h: 0.2 };
    (d, frame, roi)
}

/// A depth network through ONNX Runtime, as `air run` loads it.
#[cfg(feature = "onnx")]
fn network(model: &vision::depth::DepthConfig) -> Result<Box<dyn DepthEngine>> {
    Ok(Box::new(vision::onnx::DepthNet::load(model)?))
}

#[cfg(not(feature = "onnx"))]
fn network(model: &vision::depth::DepthConfig) -> Result<Box<dyn DepthEngine>> {
    anyhow::bail!("--depth-model {}: this build has no ONNX Runtime", model.model.display())
}

fn midas(seed: u64) -> Box<dyn DepthEngine> {
    Box::new(MidasLike::new(MidasLikeParams::default(), Stream::Depth.seed(seed)))
}

/// `air run --camera sim`: frames rendered from the true pose an external `sim px4` sends
/// in SIM_STATE (not the estimate it reports as its state), and the MiDaS-like depth that
/// goes with them. An autopilot that sends no SIM_STATE gets no frames (and the supervisor's
/// camera-stall row acts).
pub fn telemetry_camera(
    arena: Option<&Path>,
    config: &Config,
    intrinsics: &CameraIntrinsics,
    px4: &Arc<Mutex<Px4Link>>,
    clock: &Arc<dyn Clock>,
) -> Result<(Box<dyn CameraSource>, Box<dyn DepthEngine>)> {
    let arena = load_arena(arena)?;
    let link = Arc::clone(px4);
    let feed = Box::new(move || {
        let s = link.lock().map_or_else(|e| e.into_inner().autopilot, |l| l.autopilot);
        let t = s.sim_truth?;
        Some(TruePose {
            position: nalgebra::Vector3::from(t.position_ned),
            rpy: t.rpy_rad,
            rates: nalgebra::Vector3::from(t.rates_rad_s),
            movers: None,
        })
    });
    let camera = SimCamera::new(intrinsics.clone(), &arena, config.camera.mount(), Stream::Camera.seed(1));
    let source =
        SimCameraSource::new(camera, feed, Arc::clone(clock), config.runtime.camera_rate_hz).with_movers(&arena);
    Ok((Box::new(source), midas(1)))
}

/// What `air sim` flies.
#[derive(Debug, Clone)]
pub struct SimCommand {
    /// In simulated time, as fast as the machine allows (else in real time over UDP).
    pub lockstep: bool,
    pub seed: u64,
    /// The arena file (`None`: the built-in paper arena).
    pub arena: Option<PathBuf>,
    /// The mission file (`None`: the paper's two-gate mission).
    pub config: Option<PathBuf>,
    pub avoidance: bool,
    /// The autopilot flies on the arena's estimator (`false`: on the true state).
    pub estimator: bool,
    /// Real time only: nothing flies until the ground station starts the mission.
    pub wait_for_gcs: bool,
    pub run_dir: PathBuf,
    /// Abort and land after this much (simulated) time, s.
    pub max_time_s: f64,
    /// Faults to inject, and a TOML list of more.
    pub faults: Vec<Fault>,
    pub fault_list: Option<PathBuf>,
    pub ground: GroundSettings,
    /// The flight recording (`None`: none).
    pub record: Option<RecordOptions>,
    /// Write the replay tape.
    pub record_frames: bool,
    /// Fly on this depth network instead of the simulator's MiDaS-like source.
    pub depth_model: Option<vision::depth::DepthConfig>,
    /// The mask's raw threshold for it (`air depth-threshold`); `None`: the mission's.
    pub tau: Option<f32>,
    /// Avoid with the paper's static rule alone (`--static-rule`).
    pub static_rule: bool,
}

impl SimCommand {
    fn fault_plan(&self) -> Result<FaultPlan> {
        let mut plan = FaultPlan { faults: self.faults.clone() };
        if let Some(file) = &self.fault_list {
            plan.faults.extend(read_fault_list(file)?.faults);
        }
        Ok(plan)
    }

    fn check(&self) -> Result<()> {
        if !(self.max_time_s > 0.0 && self.max_time_s <= 3600.0) {
            anyhow::bail!("--max-time-s = {} must be in (0, 3600]", self.max_time_s);
        }
        if self.wait_for_gcs && self.ground.disabled {
            anyhow::bail!("--wait-for-gcs needs the ground link; drop --no-ground");
        }
        if self.wait_for_gcs && self.lockstep {
            anyhow::bail!("--wait-for-gcs flies in real time; drop --lockstep");
        }
        Ok(())
    }
}

/// `air sim`: one simulated flight, in lockstep or in real time; `progress` gets the
/// operator's lines, `interrupt` is Ctrl-C (real time: land, then stop).
pub fn sim(c: &SimCommand, interrupt: Arc<AtomicBool>, progress: impl FnMut(&str)) -> Result<Summary> {
    c.check()?;
    let mut config = flight::setup::load_config(c.config.as_deref())?;
    crate::eval::run::network_mask(&mut config, c.depth_model.is_some(), c.tau);
    config.avoidance.motion.enabled &= !c.static_rule;
    let arena = load_arena(c.arena.as_deref())?;
    if c.lockstep {
        let mut opts = SimOptions::new(arena, config, c.seed);
        opts.avoidance = c.avoidance;
        opts.estimator = c.estimator;
        opts.max_time_s = c.max_time_s;
        opts.run_dir = Some(c.run_dir.clone());
        opts.faults = c.fault_plan()?;
        opts.record = c.record.clone();
        opts.record_frames = c.record_frames;
        opts.depth_model = c.depth_model.clone();
        return run_lockstep(&opts, progress);
    }
    // Real time: the simulated PX4 on loopback, the whole stack against it over UDP.
    // The simulated camera draws its frames on rayon's global pool: name its threads.
    // (This fails only if the pool already exists, and then it is merely unnamed.)
    let _ = rayon::ThreadPoolBuilder::new().thread_name(|i| format!("render-{i}")).build_global();
    let clock: Arc<dyn Clock> = WallClock::new();
    let plan = c.fault_plan()?;
    let faults = (!plan.is_empty()).then(|| LiveFaults::new(plan, Arc::clone(&clock), c.seed));
    let px4 = SimPx4::spawn(arena.clone(), c.seed, c.estimator, faults.clone())?;
    println!("simulated PX4 on udp 127.0.0.1:{}; flying the mission in real time (Ctrl-C lands and stops)", px4.port());
    let intrinsics = CameraIntrinsics::d435i_640x480();
    let camera = SimCamera::new(intrinsics.clone(), &arena, config.camera.mount(), Stream::Camera.seed(c.seed));
    let truth = Arc::clone(&px4);
    let feed = Box::new(move || truth.pose());
    let mut source = SimCameraSource::new(camera, feed, Arc::clone(&clock), config.runtime.camera_rate_hz);
    source.faults = faults.clone();
    let maps = match &c.depth_model {
        Some(model) => network(model)?,
        None => midas(c.seed),
    };
    let depth: Box<dyn DepthEngine> = match &faults {
        Some(f) => Box::new(FaultyDepth { inner: maps, faults: Arc::clone(f) }),
        None => maps,
    };
    let mut ground = GroundOptions::open(&c.ground, true, !c.wait_for_gcs)?;
    if let (Some(g), Some(f)) = (ground.as_mut(), &faults) {
        let f = Arc::clone(f);
        g.silence = Some(Silence(Arc::new(move || f.is(FaultKind::GroundLink))));
    }
    let rt = Realtime {
        px4: Realtime::px4_link(&config),
        link: common::link::LinkAddress::UdpOut { host: "127.0.0.1".into(), port: px4.port() },
        clock,
        camera: Box::new(source),
        intrinsics,
        depth: Some(depth),
        avoidance: c.avoidance,
        run_dir: c.run_dir.clone(),
        max_time_s: c.max_time_s,
        autostart: !c.wait_for_gcs,
        ground,
        truth: Some(px4 as Arc<dyn TruthProbe>),
        mode: "real-time",
        seed: c.seed,
        record: c.record.clone(),
        scene: Some((crate::sim::sketch(&arena), arena.takeoff.position_m)),
        record_frames: c.record_frames,
        config,
    };
    if c.run_dir.join("telemetry.csv").exists() {
        anyhow::bail!("the run folder {} already holds a run; give another --run-dir", c.run_dir.display());
    }
    crate::sim::lockstep::write_arena(&c.run_dir, &arena)?;
    flight::runtime::run(rt, interrupt, progress)
}

/// `air report RUN_DIR ... --out DIR`: the figures written, by path, and one line per run
/// on how much its commands chatter while tracking the first tag.
pub fn report(runs: &[PathBuf], labels: &[String], out: &Path) -> Result<(Vec<PathBuf>, Vec<String>)> {
    if !labels.is_empty() && labels.len() != runs.len() {
        anyhow::bail!("--labels has {} names for {} run folders: give one per folder", labels.len(), runs.len());
    }
    let mut read = Vec::new();
    for (k, dir) in runs.iter().enumerate() {
        let mut run = crate::report::Run::read(dir)?;
        run.label = labels.get(k).cloned();
        read.push(run);
    }
    let lines = read
        .iter()
        .map(|r| match r.chatter() {
            Some(c) => format!("{}: {c}", r.dir.display()),
            None => format!("{}: never tracked gate 1's tag", r.dir.display()),
        })
        .collect();
    Ok((crate::report::write(&read, out)?, lines))
}

/// `air eval gen`: writes `count` arenas from `seed` on into `out`; returns what it wrote
/// (also in `out/generation.toml`).
pub fn eval_gen(spec: Option<&Path>, count: u64, seed: u64, out: &Path) -> Result<crate::eval::Generation> {
    let spec = match spec {
        None => crate::eval::spec::Spec::default(),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
            crate::eval::spec::Spec::from_toml_str(&text, &p.display().to_string())?
        }
    };
    crate::eval::generate_cases(&spec, count, seed, out)
}

/// What `air eval run` flies.
#[derive(Debug, Clone)]
pub struct EvalRunCommand {
    /// The folder `air eval gen` wrote.
    pub dir: PathBuf,
    pub shard: Shard,
    pub avoidance: bool,
    /// Fly on the arenas' estimators (`false`: on the true state).
    pub estimator: bool,
    /// The results file (JSON Lines, appended).
    pub out: PathBuf,
    /// Flights at once in this process.
    pub jobs: usize,
    /// Where the run folders go (`None`: runs/ beside the results file).
    pub runs: Option<PathBuf>,
    pub every_frame: bool,
    /// Keep each flight's replay/ folder (`air eval run --record-frames`).
    pub record_frames: bool,
    /// Fly every arena once per fault of this TOML list.
    pub fault_matrix: Option<PathBuf>,
    /// Fly on this depth network instead of the simulator's source.
    pub depth_model: Option<vision::depth::DepthConfig>,
    /// The mask's raw threshold for it; `None`: each mission's.
    pub tau: Option<f32>,
    /// Avoid with the paper's static rule alone (`--static-rule`).
    pub static_rule: bool,
}

/// `air eval run`: flies one shard; returns the flights flown and how many completed.
pub fn eval_run(c: &EvalRunCommand) -> Result<(usize, usize)> {
    let runs_dir = c.runs.clone().unwrap_or_else(|| {
        c.out.parent().filter(|p| !p.as_os_str().is_empty()).map_or_else(|| "runs".into(), |p| p.join("runs"))
    });
    let batch = Batch {
        dir: c.dir.clone(),
        shard: c.shard,
        avoidance: c.avoidance,
        estimator: c.estimator,
        out: c.out.clone(),
        jobs: c.jobs.max(1),
        runs_dir,
        every_frame: c.every_frame,
        record_frames: c.record_frames,
        scenarios: match &c.fault_matrix {
            None => vec![None],
            Some(file) => read_fault_list(file)?.faults.into_iter().map(Some).collect(),
        },
        depth_model: c.depth_model.clone(),
        tau: c.tau,
        static_rule: c.static_rule,
    };
    run_batch(&batch)
}

/// `air eval report`: the Markdown report of these results files (with `out`, its plots
/// are written there too).
pub fn eval_report(results: &[PathBuf], out: Option<&Path>) -> Result<String> {
    let mut lines = Vec::new();
    for p in results {
        lines.extend(crate::eval::report::read_results(p)?);
    }
    crate::eval::report::report(&lines, out)
}
