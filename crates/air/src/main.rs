//! `air`: the onboard stack's command line. Parsing, wiring and dispatch only.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};
use clap::Parser;

use air::cli::{Cli, Command};
use air::clock::{Clock, WallClock};
use air::runtime::Realtime;
use air::summary::Summary;
use common::config::Config;
use vision::camera::CameraSource;

/// A camera source, and the depth engine that belongs to it (the simulated camera's).
type CameraAndDepth = (Box<dyn CameraSource>, Option<Box<dyn air::depth::DepthEngine>>);

fn check_config(path: &Path) -> Result<()> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let cfg = Config::from_toml_str(&text, &path.display().to_string())?;
    println!("# {}: valid. Resolved, with every default filled in:", path.display());
    print!("{}", cfg.to_toml());
    Ok(())
}

fn load_config(path: Option<&Path>) -> Result<Config> {
    match path {
        None => Ok(Config::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
            Ok(Config::from_toml_str(&text, &p.display().to_string())?)
        }
    }
}

/// A new run folder under `runs/` that no earlier run used.
fn new_run_dir(prefix: &str) -> PathBuf {
    let stamp = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let base = PathBuf::from(format!("runs/{prefix}-{stamp}"));
    (1..)
        .map(|k| if k == 1 { base.clone() } else { PathBuf::from(format!("{}-{k}", base.display())) })
        .find(|p| !p.exists())
        .unwrap_or(base)
}

fn finish(summary: &Summary, run_dir: &Path, json: Option<&Path>) -> Result<()> {
    println!("{}", summary.text());
    println!("run folder: {}", run_dir.display());
    #[cfg(feature = "sim")]
    println!("figures: air report {} --out {}", run_dir.display(), run_dir.join("report").display());
    if let Some(p) = json {
        std::fs::write(p, serde_json::to_string_pretty(summary)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

/// Ctrl-C sets the flag (the runtime lands, then stops); a second Ctrl-C exits at once.
fn interrupt_flag() -> Arc<AtomicBool> {
    use std::sync::atomic::Ordering;
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    let _ = ctrlc::set_handler(move || {
        if f.swap(true, Ordering::Relaxed) {
            eprintln!("air: second interrupt, exiting now");
            std::process::exit(130);
        }
        eprintln!("air: interrupt: landing first (Ctrl-C again to exit at once)");
    });
    flag
}

fn intrinsics_of(config: &Config, file: &Path) -> Result<common::camera::CameraIntrinsics> {
    if config.camera.intrinsics.is_empty() {
        return Ok(common::camera::CameraIntrinsics::d435i_640x480());
    }
    vision::intrinsics::load_intrinsics(Path::new(&config.camera.intrinsics))
        .with_context(|| format!("camera.intrinsics in {}", file.display()))
}

fn run(a: &air::cli::RunArgs) -> Result<()> {
    let config = load_config(Some(&a.config))?;
    let link: common::link::LinkAddress = a.mavlink.parse()?;
    let intrinsics = intrinsics_of(&config, &a.config)?;
    let clock: Arc<dyn Clock> = WallClock::new();
    let px4 = Realtime::px4_link(&config);
    let (camera, depth) = match a.camera.as_deref() {
        None => anyhow::bail!(
            "--camera is required: a device (/dev/video0 or 0), a video file, a GStreamer pipeline, a folder, or `sim`"
        ),
        Some("sim") => sim_wiring::telemetry_camera(a, &config, &intrinsics, &px4, &clock)?,
        Some(dir) if Path::new(dir).is_dir() => {
            (Box::new(vision::capture::FolderSource::new(Path::new(dir))) as Box<dyn CameraSource>, None)
        }
        Some(spec) => (Box::new(vision::capture::VideoCaptureSource::new(spec)) as Box<dyn CameraSource>, None),
    };
    let depth = match (depth, &a.model) {
        (Some(d), None) => d,
        (_, model) => {
            let cfg = vision::depth::DepthConfig {
                model: model.clone().unwrap_or_else(|| vision::depth::DepthConfig::default().model),
                ..Default::default()
            };
            // Loaded here so that a bad model stops the program before it flies.
            Box::new(vision::onnx::DepthNet::load(&cfg)?) as Box<dyn air::depth::DepthEngine>
        }
    };
    let run_dir = a.run_dir.clone().unwrap_or_else(|| new_run_dir("run"));
    let ground = air::ground::GroundOptions::from_args(&a.ground, false, false)?;
    if !a.start && ground.is_none() {
        anyhow::bail!("nothing could start the mission: without the ground link (--no-ground), pass --start");
    }
    let rt = Realtime {
        config,
        link,
        px4,
        clock,
        camera,
        intrinsics,
        depth: Some(depth),
        avoidance: !a.no_avoidance,
        run_dir: run_dir.clone(),
        max_time_s: a.max_time_s,
        autostart: a.start,
        ground,
        truth: None,
        mode: "real-time",
        seed: 0,
        record: a.record.options(&run_dir)?,
        scene: None,
        record_frames: a.record.record_frames,
    };
    let summary = air::runtime::run(rt, interrupt_flag(), |line| println!("{line}"))?;
    finish(&summary, &run_dir, None)
}

/// The simulator's parts, wired as values into the runtime (feature `sim`).
#[cfg(feature = "sim")]
mod sim_wiring {
    use super::*;
    use air::sim::camera::SimCameraSource;
    use air::sim::live_faults::{FaultyDepth, LiveFaults};
    use air::sim::lockstep::{SimOptions, run_lockstep};
    use air::sim::midas::{MidasLike, MidasLikeParams};
    use air::sim::px4::{SimPx4, TruePose};
    use common::rng::Stream;
    use sim::faults::FaultPlan;
    use sim::lockstep::SimCamera;

    /// A TOML fault list (`faults = [...]`); errors name the file and the entry.
    pub fn read_fault_list(path: &Path) -> Result<FaultPlan> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("cannot read fault list {}", path.display()))?;
        Ok(FaultPlan::from_toml_str(&text, &path.display().to_string())?)
    }

    pub fn load_arena(path: Option<&Path>) -> Result<sim::arena::Arena> {
        match path {
            None => Ok(sim::arena::Arena::paper_default()),
            Some(p) => {
                let text =
                    std::fs::read_to_string(p).with_context(|| format!("cannot read arena file {}", p.display()))?;
                Ok(sim::arena::Arena::from_toml_str(&text, &p.display().to_string())?)
            }
        }
    }

    fn midas(seed: u64) -> Box<dyn air::depth::DepthEngine> {
        Box::new(MidasLike::new(MidasLikeParams::default(), Stream::Depth.seed(seed)))
    }

    /// `air run --camera sim`: frames rendered from the pose the autopilot reports (an
    /// external `sim px4`), with MiDaS-like depth unless a model is given.
    pub fn telemetry_camera(
        a: &air::cli::RunArgs,
        config: &Config,
        intrinsics: &common::camera::CameraIntrinsics,
        px4: &Arc<std::sync::Mutex<air::px4_link::Px4Link>>,
        clock: &Arc<dyn Clock>,
    ) -> Result<CameraAndDepth> {
        let arena = load_arena(a.arena.as_deref())?;
        let origin = arena.takeoff.position_m;
        let link = Arc::clone(px4);
        let feed = Box::new(move || {
            let s = link.lock().map_or_else(|e| e.into_inner().autopilot, |l| l.autopilot);
            s.heartbeat_s?;
            let p = s.position_ned;
            Some(TruePose {
                position: nalgebra::Vector3::new(origin[0] + p[0], origin[1] + p[1], p[2]),
                rpy: [s.roll_rad, s.pitch_rad, s.yaw_rad],
                rates: nalgebra::Vector3::zeros(),
            })
        });
        let camera = SimCamera::new(intrinsics.clone(), &arena, config.camera.mount(), Stream::Camera.seed(1));
        let source = SimCameraSource::new(camera, feed, Arc::clone(clock), config.runtime.camera_rate_hz);
        Ok((Box::new(source), Some(midas(1))))
    }

    pub fn sim(a: &air::cli::SimArgs) -> Result<()> {
        let config = load_config(a.config.as_deref())?;
        let arena = load_arena(a.arena.as_deref())?;
        if !(a.max_time_s > 0.0 && a.max_time_s <= 3600.0) {
            anyhow::bail!("--max-time-s = {} must be in (0, 3600]", a.max_time_s);
        }
        if a.wait_for_gcs && a.ground.no_ground {
            anyhow::bail!("--wait-for-gcs needs the ground link; drop --no-ground");
        }
        let run_dir = a.run_dir.clone().unwrap_or_else(|| new_run_dir(&format!("sim-{}", a.seed)));
        let headless = a.headless;
        let progress = |line: &str| {
            if !headless {
                println!("{line}");
            }
        };
        if a.lockstep {
            let mut opts = SimOptions::new(arena, config, a.seed);
            opts.avoidance = !a.no_avoidance;
            opts.max_time_s = a.max_time_s;
            opts.run_dir = Some(run_dir.clone());
            opts.faults = FaultPlan { faults: a.fault.clone() };
            if let Some(file) = &a.faults {
                opts.faults.faults.extend(read_fault_list(file)?.faults);
            }
            opts.record = a.record.options(&run_dir)?;
            opts.record_frames = a.record.record_frames;
            let summary = run_lockstep(&opts, progress)?;
            return finish(&summary, &run_dir, a.summary_json.as_deref());
        }
        // Real time: the simulated PX4 on loopback, the whole stack against it over UDP.
        // The simulated camera draws its frames on rayon's global pool: name its threads.
        // (This fails only if the pool already exists, and then it is merely unnamed.)
        let _ = rayon::ThreadPoolBuilder::new().thread_name(|i| format!("render-{i}")).build_global();
        let clock: Arc<dyn Clock> = WallClock::new();
        let mut plan = FaultPlan { faults: a.fault.clone() };
        if let Some(file) = &a.faults {
            plan.faults.extend(read_fault_list(file)?.faults);
        }
        let faults = (!plan.is_empty()).then(|| LiveFaults::new(plan, Arc::clone(&clock), a.seed));
        let px4 = SimPx4::spawn(arena.clone(), a.seed, faults.clone())?;
        println!(
            "simulated PX4 on udp 127.0.0.1:{}; flying the mission in real time (Ctrl-C lands and stops)",
            px4.port()
        );
        let intrinsics = common::camera::CameraIntrinsics::d435i_640x480();
        let camera = SimCamera::new(intrinsics.clone(), &arena, config.camera.mount(), Stream::Camera.seed(a.seed));
        let truth = Arc::clone(&px4);
        let feed = Box::new(move || truth.pose());
        let mut source = SimCameraSource::new(camera, feed, Arc::clone(&clock), config.runtime.camera_rate_hz);
        source.faults = faults.clone();
        let depth: Box<dyn air::depth::DepthEngine> = match &faults {
            Some(f) => Box::new(FaultyDepth { inner: midas(a.seed), faults: Arc::clone(f) }),
            None => midas(a.seed),
        };
        let mut ground = air::ground::GroundOptions::from_args(&a.ground, true, !a.wait_for_gcs)?;
        if let (Some(g), Some(f)) = (ground.as_mut(), &faults) {
            let f = Arc::clone(f);
            g.silence = Some(air::ground::Silence(Arc::new(move || f.is(sim::faults::FaultKind::GroundLink))));
        }
        let rt = Realtime {
            px4: Realtime::px4_link(&config),
            link: common::link::LinkAddress::UdpOut { host: "127.0.0.1".into(), port: px4.port() },
            clock,
            camera: Box::new(source),
            intrinsics,
            depth: Some(depth),
            avoidance: !a.no_avoidance,
            run_dir: run_dir.clone(),
            max_time_s: a.max_time_s,
            autostart: !a.wait_for_gcs,
            ground,
            truth: Some(px4 as Arc<dyn air::runtime::TruthProbe>),
            mode: "real-time",
            seed: a.seed,
            record: a.record.options(&run_dir)?,
            scene: Some((air::sim::sketch(&arena), arena.takeoff.position_m)),
            record_frames: a.record.record_frames,
            config,
        };
        if run_dir.join("telemetry.csv").exists() {
            anyhow::bail!("the run folder {} already holds a run; give another --run-dir", run_dir.display());
        }
        air::sim::lockstep::write_arena(&run_dir, &arena)?;
        let summary = air::runtime::run(rt, interrupt_flag(), progress)?;
        finish(&summary, &run_dir, a.summary_json.as_deref())
    }
}

/// `air replay RUN_DIR [--config FILE]`.
fn replay(a: &air::cli::ReplayArgs) -> Result<ExitCode> {
    let own = a.run_dir.join("config.toml");
    let path = a.config.clone().unwrap_or(own);
    let config = load_config(Some(&path))?;
    println!("replaying {} with {}", a.run_dir.display(), path.display());
    let mut shown = 0;
    let report = air::replay::replay(&a.run_dir, &config, |d| {
        shown += 1;
        if shown <= a.max_lines {
            println!("frame {} at {:.2} s\n  recorded: {}\n  replayed: {}", d.frame, d.t, d.recorded, d.replayed);
        } else if shown == a.max_lines + 1 {
            println!("(more changed frames are counted, not shown: --max-lines)");
        }
    })?;
    let first = report.differences.first().map_or(String::new(), |d| format!(", the first at frame {}", d.frame));
    println!(
        "{} frames replayed ({} depth maps cut again, {} frames with other detections, {} images missing from the tape): {}",
        report.frames,
        report.depth_maps,
        report.detections_changed,
        report.images_missing,
        if report.differences.is_empty() {
            "no decision differs".to_string()
        } else {
            format!("{} decisions differ{first}", report.differences.len())
        }
    );
    match report.lines_lost {
        Some(0) => {}
        Some(n) => println!(
            "warning: the flight's tape lost {n} lines while its disk was behind; the comparison is incomplete"
        ),
        None => println!("warning: the tape has no end line (the flight was cut short); replayed what it holds"),
    }
    Ok(if a.fail_on_difference && !report.differences.is_empty() { ExitCode::FAILURE } else { ExitCode::SUCCESS })
}

/// `air report RUN_DIR ... --out DIR`.
#[cfg(feature = "sim")]
fn report(a: &air::cli::ReportArgs) -> Result<()> {
    if !a.labels.is_empty() && a.labels.len() != a.runs.len() {
        anyhow::bail!("--labels has {} names for {} run folders: give one per folder", a.labels.len(), a.runs.len());
    }
    let mut runs = Vec::new();
    for (k, dir) in a.runs.iter().enumerate() {
        let mut run = air::report::Run::read(dir)?;
        run.label = a.labels.get(k).cloned();
        runs.push(run);
    }
    for path in air::report::write(&runs, &a.out)? {
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// `air eval gen | run | report`.
#[cfg(feature = "sim")]
mod eval_wiring {
    use super::*;
    use air::cli::EvalCommand;
    use air::eval::run::{Batch, Shard, run_batch};

    pub fn eval(cmd: &EvalCommand) -> Result<()> {
        match cmd {
            EvalCommand::Gen(a) => {
                let spec = match &a.spec {
                    None => air::eval::spec::Spec::default(),
                    Some(p) => {
                        let text =
                            std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
                        air::eval::spec::Spec::from_toml_str(&text, &p.display().to_string())?
                    }
                };
                let within = air::eval::generate_cases(&spec, a.count, a.seed, &a.out)?;
                println!(
                    "wrote {} arenas (seeds {}..{}) to {}: {within} within the paper's assumptions, {} beyond",
                    a.count,
                    a.seed,
                    a.seed + a.count,
                    a.out.display(),
                    a.count as usize - within
                );
                Ok(())
            }
            EvalCommand::Run(a) => {
                let shard = Shard::resolve(a.shard, a.shards, |k| std::env::var(k).ok())?;
                let runs = a.runs.clone().unwrap_or_else(|| {
                    a.out
                        .parent()
                        .filter(|p| !p.as_os_str().is_empty())
                        .map_or_else(|| "runs".into(), |p| p.join("runs"))
                });
                let batch = Batch {
                    dir: a.dir.clone(),
                    shard,
                    avoidance: !a.no_avoidance,
                    out: a.out.clone(),
                    jobs: a.jobs.max(1),
                    runs_dir: runs,
                    every_frame: a.every_frame,
                    scenarios: match &a.fault_matrix {
                        None => vec![None],
                        Some(file) => crate::sim_wiring::read_fault_list(file)?.faults.into_iter().map(Some).collect(),
                    },
                };
                let started = std::time::Instant::now();
                let (flown, ok) = run_batch(&batch)?;
                let hours = started.elapsed().as_secs_f64() / 3600.0;
                println!(
                    "shard {}/{}: flew {flown}, {ok} completed; {:.0} missions an hour; results in {}",
                    shard.index,
                    shard.count,
                    flown as f64 / hours.max(1e-9),
                    a.out.display()
                );
                Ok(())
            }
            EvalCommand::Report(a) => {
                let mut results = Vec::new();
                for p in &a.results {
                    results.extend(air::eval::report::read_results(p)?);
                }
                let md = air::eval::report::report(&results, a.out.as_deref())?;
                match &a.out {
                    Some(dir) => {
                        let p = dir.join("README.md");
                        std::fs::write(&p, &md).with_context(|| format!("cannot write {}", p.display()))?;
                        println!("wrote {}", p.display());
                    }
                    None => print!("{md}"),
                }
                Ok(())
            }
        }
    }
}

/// Without the simulator, `--camera sim` says how to get it.
#[cfg(not(feature = "sim"))]
mod sim_wiring {
    use super::*;

    pub fn telemetry_camera(
        _: &air::cli::RunArgs,
        _: &Config,
        _: &common::camera::CameraIntrinsics,
        _: &Arc<std::sync::Mutex<air::px4_link::Px4Link>>,
        _: &Arc<dyn Clock>,
    ) -> Result<CameraAndDepth> {
        anyhow::bail!("--camera sim needs the simulator: this is the flight build (built without the `sim` feature)")
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(a) => run(&a),
        #[cfg(feature = "sim")]
        Command::Sim(a) => sim_wiring::sim(&a),
        Command::Detect(a) => {
            let mut errors = Vec::new();
            let result = air::commands::detect(&a, &mut errors).map(|text| print!("{text}"));
            for e in &errors {
                eprintln!("air detect: {e}");
            }
            match result {
                Ok(()) if errors.is_empty() => Ok(()),
                Ok(()) => return ExitCode::FAILURE,
                Err(e) => Err(e),
            }
        }
        Command::Depth(a) => air::commands::depth(&a).map(|text| print!("{text}")),
        Command::Keygen(a) => {
            let out = a.out.clone().unwrap_or_else(groundlink::key::default_key_path);
            groundlink::key::write_key(&out, a.force).map_err(anyhow::Error::from).map(|()| {
                println!(
                    "wrote a new 32-byte signing key to {} (mode 0600); give the ground station a copy",
                    out.display()
                )
            })
        }
        Command::IbvsDemo(a) => air::demo::run(&a).map(|text| print!("{text}")),
        #[cfg(feature = "sim")]
        Command::Eval(e) => eval_wiring::eval(&e),
        #[cfg(feature = "sim")]
        Command::Report(a) => report(&a),
        Command::CheckConfig(a) => check_config(&a.config),
        Command::Replay(a) => match replay(&a) {
            Ok(code) => return code,
            Err(e) => Err(e),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("air: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
