//! `air`: the onboard stack's command line. Parsing and dispatch only.

use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Parser;

use air::cli::{Cli, Command};
use common::config::Config;

fn check_config(path: &std::path::Path) -> Result<()> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let cfg = Config::from_toml_str(&text, &path.display().to_string())?;
    println!("# {}: valid. Resolved, with every default filled in:", path.display());
    print!("{}", cfg.to_toml());
    Ok(())
}

fn load_config(path: Option<&std::path::Path>) -> Result<Config> {
    match path {
        None => Ok(Config::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
            Ok(Config::from_toml_str(&text, &p.display().to_string())?)
        }
    }
}

fn load_arena(path: Option<&std::path::Path>) -> Result<sim::arena::Arena> {
    match path {
        None => Ok(sim::arena::Arena::paper_default()),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read arena file {}", p.display()))?;
            Ok(sim::arena::Arena::from_toml_str(&text, &p.display().to_string())?)
        }
    }
}

fn sim(a: &air::cli::SimArgs) -> Result<()> {
    let config = load_config(a.config.as_deref())?;
    let arena = load_arena(a.arena.as_deref())?;
    if !(a.max_time_s > 0.0 && a.max_time_s <= 3600.0) {
        anyhow::bail!("--max-time-s = {} must be in (0, 3600]", a.max_time_s);
    }
    let run_dir = a.run_dir.clone().unwrap_or_else(|| {
        let stamp = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
        std::path::PathBuf::from(format!("runs/sim-{}-{stamp}", a.seed))
    });
    let mut opts = air::flight::SimOptions::new(arena, config, a.seed);
    opts.avoidance = !a.no_avoidance;
    opts.max_time_s = a.max_time_s;
    opts.run_dir = Some(run_dir.clone());
    if a.wait_for_gcs && a.ground.no_ground {
        anyhow::bail!("--wait-for-gcs needs the ground link; drop --no-ground");
    }
    let headless = a.headless;
    if !a.lockstep {
        // Real time: the simulated PX4 on loopback, the whole stack against it over UDP.
        // The simulated camera draws its frames on rayon's global pool: name its threads.
        // (This fails only if the pool already exists, and then it is merely unnamed.)
        let _ = rayon::ThreadPoolBuilder::new().thread_name(|i| format!("render-{i}")).build_global();
        let truth = std::sync::Arc::new(air::realtime::SimTruth::default());
        let sim_stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (port, sim_thread) =
            air::realtime::spawn_sim_px4(opts.arena.clone(), a.seed, sim_stop.clone(), truth.clone())?;
        println!("simulated PX4 on udp 127.0.0.1:{port}; flying the mission in real time (Ctrl-C lands and stops)");
        let rt = air::realtime::RealtimeOptions {
            config: opts.config.clone(),
            link: common::link::LinkAddress::UdpOut { host: "127.0.0.1".into(), port },
            camera: air::realtime::CameraChoice::Sim { arena: opts.arena.clone(), seed: a.seed },
            intrinsics: opts.intrinsics.clone(),
            depth: air::realtime::DepthChoice::SimLike { seed: a.seed },
            detector: opts.detector.clone(),
            avoidance: opts.avoidance,
            run_dir: run_dir.clone(),
            max_time_s: opts.max_time_s,
            autostart_after_s: if a.wait_for_gcs { None } else { Some(3.0) },
            camera_stall_ms: 500.0,
            depth_stall_s: 3.0,
            camera_rate_hz: 30.0,
            ground: air::ground::GroundOptions::from_args(&a.ground, true, !a.wait_for_gcs)?,
        };
        let result = air::realtime::run(rt, interrupt_flag(), Some(truth.clone()), |line| {
            if !headless {
                println!("{line}");
            }
        });
        sim_stop.store(true, std::sync::atomic::Ordering::Relaxed);
        let _ = sim_thread.join();
        let summary = result?.with_truth(&truth);
        return finish(&summary, &run_dir, a.summary_json.as_deref());
    }
    let summary = air::flight::run_lockstep(&opts, |line| {
        if !headless {
            println!("{line}");
        }
    })?;
    finish(&summary, &run_dir, a.summary_json.as_deref())
}

fn finish(summary: &air::flight::Summary, run_dir: &std::path::Path, json: Option<&std::path::Path>) -> Result<()> {
    println!("{}", summary.text());
    println!("run folder: {}", run_dir.display());
    let text = serde_json::to_string_pretty(summary)?;
    std::fs::write(run_dir.join("summary.json"), &text)
        .with_context(|| format!("writing {}/summary.json", run_dir.display()))?;
    if let Some(p) = json {
        std::fs::write(p, text).with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

/// Ctrl-C sets the flag (the runtime lands, then stops); a second Ctrl-C exits at once.
fn interrupt_flag() -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    use std::sync::atomic::Ordering;
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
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

fn run(a: &air::cli::RunArgs) -> Result<()> {
    let config = load_config(Some(&a.config))?;
    let link: common::link::LinkAddress = a.mavlink.parse()?;
    let intrinsics = if config.camera.intrinsics.is_empty() {
        common::camera::CameraIntrinsics::d435i_640x480()
    } else {
        air::commands::load_intrinsics(std::path::Path::new(&config.camera.intrinsics))
            .with_context(|| format!("camera.intrinsics in {}", a.config.display()))?
    };
    let sim_camera = a.camera.as_deref() == Some("sim");
    let camera = match a.camera.as_deref() {
        Some("sim") => air::realtime::CameraChoice::Sim { arena: load_arena(a.arena.as_deref())?, seed: 1 },
        Some(dir) if std::path::Path::new(dir).is_dir() => {
            air::realtime::CameraChoice::Source(Box::new(air::camera::FolderSource::new(std::path::Path::new(dir))))
        }
        Some(spec) => air::realtime::CameraChoice::Source(Box::new(air::camera::VideoCaptureSource::new(spec))),
        None => anyhow::bail!(
            "--camera is required: a device (/dev/video0 or 0), a video file, a GStreamer pipeline, a folder, or `sim`"
        ),
    };
    let depth = match (&a.model, sim_camera) {
        (Some(m), _) => {
            air::realtime::DepthChoice::Model(air::depth::DepthConfig { model: m.clone(), ..Default::default() })
        }
        (None, true) => air::realtime::DepthChoice::SimLike { seed: 1 },
        (None, false) => air::realtime::DepthChoice::Model(air::depth::DepthConfig::default()),
    };
    let run_dir = a.run_dir.clone().unwrap_or_else(|| {
        let stamp = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
        std::path::PathBuf::from(format!("runs/run-{stamp}"))
    });
    let rt = air::realtime::RealtimeOptions {
        config,
        link,
        camera,
        intrinsics,
        depth,
        detector: air::detect::DetectorConfig { decimation: 2.0, ..Default::default() },
        avoidance: !a.no_avoidance,
        run_dir: run_dir.clone(),
        max_time_s: a.max_time_s,
        autostart_after_s: a.start.then_some(3.0),
        camera_stall_ms: 500.0,
        depth_stall_s: 3.0,
        camera_rate_hz: 30.0,
        ground: air::ground::GroundOptions::from_args(&a.ground, false, false)?,
    };
    if !a.start && rt.ground.is_none() {
        anyhow::bail!("nothing could start the mission: without the ground link (--no-ground), pass --start");
    }
    let summary = air::realtime::run(rt, interrupt_flag(), None, |line| println!("{line}"))?.summary;
    finish(&summary, &run_dir, None)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(a) => run(&a),
        Command::Sim(a) => sim(&a),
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
            groundlink::key::write_key(&out, a.force).map(|()| {
                println!(
                    "wrote a new 32-byte signing key to {} (mode 0600); give the ground station a copy",
                    out.display()
                )
            })
        }
        Command::IbvsDemo(a) => air::demo::run(&a).map(|text| print!("{text}")),
        Command::CheckConfig(a) => check_config(&a.config),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("air: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
