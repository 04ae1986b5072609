//! `air`: the onboard stack's command line. Parsing, conversion into the libraries' option
//! structs, and printing only: what flies is the `flight` crate, the simulator's wiring,
//! evaluation, figures and replay are the `lab` crate (feature `sim`).

mod cli;
mod doctor;
mod threshold;

use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};
use clap::Parser;

use cli::{Cli, Command};
use common::config::Config;
use flight::clock::{Clock, WallClock};
use flight::depth::DepthEngine;
use flight::runtime::Realtime;
use flight::setup::{intrinsics_of, load_config, new_run_dir};
use flight::summary::Summary;
use vision::camera::CameraSource;

/// A camera source, and the depth engine that belongs to it (the simulated camera's).
type CameraAndDepth = (Box<dyn CameraSource>, Option<Box<dyn DepthEngine>>);

fn check_config(path: &Path) -> Result<()> {
    let cfg = load_config(Some(path))?;
    println!("# {}: valid. Resolved, with every default filled in:", path.display());
    print!("{}", cfg.to_toml());
    Ok(())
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

/// `--camera sim` (an external `sim px4`): the simulated camera and its depth source.
#[cfg(feature = "sim")]
fn sim_camera(
    a: &cli::RunArgs,
    config: &Config,
    intrinsics: &common::camera::CameraIntrinsics,
    px4: &Arc<std::sync::Mutex<flight::px4_link::Px4Link>>,
    clock: &Arc<dyn Clock>,
) -> Result<CameraAndDepth> {
    let (camera, depth) = lab::commands::telemetry_camera(a.arena.as_deref(), config, intrinsics, px4, clock)?;
    Ok((camera, Some(depth)))
}

/// Without the simulator, `--camera sim` says how to get it.
#[cfg(not(feature = "sim"))]
fn sim_camera(
    _: &cli::RunArgs,
    _: &Config,
    _: &common::camera::CameraIntrinsics,
    _: &Arc<std::sync::Mutex<flight::px4_link::Px4Link>>,
    _: &Arc<dyn Clock>,
) -> Result<CameraAndDepth> {
    anyhow::bail!("--camera sim needs the simulator: this is the flight build (built without the `sim` feature)")
}

/// A real camera source from `--camera`: a folder of images, or whatever OpenCV opens (a
/// device, a video file, a GStreamer pipeline).
fn real_camera(spec: &str) -> Box<dyn CameraSource> {
    if Path::new(spec).is_dir() {
        Box::new(vision::capture::FolderSource::new(Path::new(spec)))
    } else {
        Box::new(vision::capture::VideoCaptureSource::new(spec))
    }
}

fn run(a: &cli::RunArgs) -> Result<()> {
    let config = load_config(Some(&a.config))?;
    let link: common::link::LinkAddress = a.mavlink.parse()?;
    let intrinsics = intrinsics_of(&config, &a.config)?;
    let clock: Arc<dyn Clock> = WallClock::new();
    let px4 = Realtime::px4_link(&config);
    let (camera, depth) = match a.camera.as_deref() {
        None => anyhow::bail!(
            "--camera is required: a device (/dev/video0 or 0), a video file, a GStreamer pipeline, a folder, or `sim`"
        ),
        Some("sim") => sim_camera(a, &config, &intrinsics, &px4, &clock)?,
        Some(spec) => (real_camera(spec), None),
    };
    let depth = match (depth, &a.model) {
        (Some(d), None) => Some(d),
        // IBVS alone (the paper's baseline) needs no depth network; one given still runs,
        // for the recording.
        (None, None) if a.no_avoidance => None,
        (_, model) => {
            let cfg = vision::depth::DepthConfig {
                model: model.clone().unwrap_or_else(|| vision::depth::DepthConfig::default().model),
                providers: a.providers.clone(),
                ..Default::default()
            };
            // Loaded here so that a bad model stops the program before it flies.
            Some(Box::new(vision::onnx::DepthNet::load(&cfg)?) as Box<dyn DepthEngine>)
        }
    };
    let run_dir = a.run_dir.clone().unwrap_or_else(|| new_run_dir("run"));
    let mut ground = flight::ground::GroundOptions::open(&a.ground.settings(), false, false)?;
    if !a.start && ground.is_none() {
        anyhow::bail!("nothing could start the mission: without the ground link (--no-ground), pass --start");
    }
    // The pre-flight doctor (PX4 and its parameters); its verdict goes to the ground station.
    let preflight = doctor::preflight(&a.config, &link, &config);
    eprint!("{}", preflight.text());
    if let Some(g) = ground.as_mut() {
        g.greeting = preflight.greeting();
    }
    let rt = Realtime {
        config,
        link,
        px4,
        clock,
        camera,
        intrinsics,
        depth,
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
    let summary = flight::runtime::run(rt, interrupt_flag(), |line| println!("{line}"))?;
    finish(&summary, &run_dir, None)
}

#[cfg(feature = "sim")]
fn sim(a: &cli::SimArgs) -> Result<()> {
    let run_dir = a.run_dir.clone().unwrap_or_else(|| new_run_dir(&format!("sim-{}", a.seed)));
    let command = lab::commands::SimCommand {
        lockstep: a.lockstep,
        seed: a.seed,
        arena: a.arena.clone(),
        config: a.config.clone(),
        avoidance: !a.no_avoidance,
        estimator: !a.no_estimator,
        wait_for_gcs: a.wait_for_gcs,
        run_dir: run_dir.clone(),
        max_time_s: a.max_time_s,
        faults: a.fault.clone(),
        fault_list: a.faults.clone(),
        ground: a.ground.settings(),
        record: a.record.options(&run_dir)?,
        record_frames: a.record.record_frames,
        depth_model: a.depth.config(),
        tau: a.depth.tau,
        static_rule: a.static_rule,
    };
    let headless = a.headless;
    let progress = |line: &str| {
        if !headless {
            println!("{line}");
        }
    };
    let summary = lab::commands::sim(&command, interrupt_flag(), progress)?;
    finish(&summary, &run_dir, a.summary_json.as_deref())
}

/// `air replay RUN_DIR [--config FILE]`.
#[cfg(feature = "sim")]
fn replay(a: &cli::ReplayArgs) -> Result<ExitCode> {
    let what_it_is = "a run folder is what `air run` and `air sim` write (config.toml, telemetry.csv, events.log, summary.json); replay reads the frame tape a flight with --record-frames adds (replay/tape.jsonl): fly, for example, `air sim --record-frames --run-dir runs/r1`, then `air replay runs/r1`";
    let tape = a.run_dir.join(flight::tape::DIR).join(flight::tape::FILE);
    if !a.run_dir.is_dir() {
        anyhow::bail!("{} is not a folder: {what_it_is}", a.run_dir.display());
    }
    if !a.run_dir.join("config.toml").exists() && !tape.exists() {
        anyhow::bail!(
            "{} is not a run folder (no config.toml, no {}): {what_it_is}",
            a.run_dir.display(),
            tape.display()
        );
    }
    if !tape.exists() {
        anyhow::bail!(
            "{} is a run folder without a frame tape ({} is missing): the flight was not recorded with --record-frames; {what_it_is}",
            a.run_dir.display(),
            tape.display()
        );
    }
    let own = a.run_dir.join("config.toml");
    let path = a.config.clone().unwrap_or(own);
    let config = load_config(Some(&path))?;
    println!("replaying {} with {}", a.run_dir.display(), path.display());
    let mut shown = 0;
    let report = lab::replay::replay(&a.run_dir, &config, |d| {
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

/// `air eval gen | run | report`.
#[cfg(feature = "sim")]
fn eval(cmd: &cli::EvalCommand) -> Result<()> {
    match cmd {
        cli::EvalCommand::Gen(a) => {
            let g = lab::commands::eval_gen(a.spec.as_deref(), a.count, a.seed, &a.out)?;
            for why in &g.infeasible {
                eprintln!("air eval gen: warning: {why}");
            }
            let rejected: u64 = g.rejected.values().sum();
            println!(
                "wrote {} arenas (seeds {}..{}) to {}: {} within the paper's assumptions, {} beyond; {} layouts infeasible; {rejected} of {} placements rejected ({:.0} %), reasons in {}",
                g.written,
                a.seed,
                a.seed + a.count,
                a.out.display(),
                g.within_assumptions,
                g.written - g.within_assumptions,
                g.infeasible.len(),
                g.placements_tried,
                100.0 * rejected as f64 / g.placements_tried.max(1) as f64,
                a.out.join(lab::eval::GENERATION_FILE).display()
            );
        }
        cli::EvalCommand::Run(a) => {
            let shard = lab::eval::run::Shard::resolve(a.shard, a.shards, |k| std::env::var(k).ok())?;
            let command = lab::commands::EvalRunCommand {
                dir: a.dir.clone(),
                shard,
                avoidance: !a.no_avoidance,
                estimator: !a.no_estimator,
                out: a.out.clone(),
                jobs: a.jobs,
                runs: a.runs.clone(),
                every_frame: a.every_frame,
                record_frames: a.record_frames,
                fault_matrix: a.fault_matrix.clone(),
                depth_model: a.depth.config(),
                tau: a.depth.tau,
                static_rule: a.static_rule,
            };
            let started = std::time::Instant::now();
            let (flown, ok) = lab::commands::eval_run(&command)?;
            let hours = started.elapsed().as_secs_f64() / 3600.0;
            println!(
                "shard {}/{}: flew {flown}, {ok} completed; {:.0} missions an hour; results in {}",
                shard.index,
                shard.count,
                flown as f64 / hours.max(1e-9),
                a.out.display()
            );
        }
        cli::EvalCommand::Report(a) => {
            let md = lab::commands::eval_report(&a.results, a.out.as_deref())?;
            match &a.out {
                Some(dir) => {
                    let p = dir.join("README.md");
                    std::fs::write(&p, &md).with_context(|| format!("cannot write {}", p.display()))?;
                    println!("wrote {}", p.display());
                }
                None => print!("{md}"),
            }
        }
    }
    Ok(())
}

fn detect(a: &cli::DetectArgs) -> Result<ExitCode> {
    let mut errors = Vec::new();
    let result = flight::commands::detect(&a.options(), &mut errors);
    if let Ok(text) = &result {
        print!("{text}");
    }
    for e in &errors {
        eprintln!("air detect: {e}");
    }
    result?;
    Ok(if errors.is_empty() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

/// `air depth-dataset`.
#[cfg(feature = "sim")]
fn depth_dataset(a: &cli::DepthDatasetArgs) -> Result<()> {
    let config = flight::setup::load_config(a.config.as_deref())?;
    let intrinsics =
        flight::setup::intrinsics_of(&config, a.config.as_deref().unwrap_or(std::path::Path::new("(built-in)")))?;
    let cmd = lab::dataset::DatasetCommand {
        out: a.out.clone(),
        count: a.count,
        seed: a.seed,
        per_arena: a.per_arena,
        families: a.families.clone(),
        size: a.size,
        intrinsics,
        mount: config.camera.mount(),
    };
    let summary = lab::dataset::render_dataset(&cmd, |line| eprintln!("{line}"))?;
    let families: Vec<String> = summary.by_family.iter().map(|(f, n)| format!("{f} {n}")).collect();
    println!(
        "wrote {} samples from {} arenas ({}) to {}",
        summary.samples,
        summary.arenas,
        families.join(", "),
        a.out.display()
    );
    Ok(())
}

fn keygen(a: &cli::KeygenArgs) -> Result<()> {
    let out = a.out.clone().unwrap_or_else(groundlink::key::default_key_path);
    groundlink::key::write_key(&out, a.force)?;
    println!("wrote a new 32-byte signing key to {} (mode 0600); give the ground station a copy", out.display());
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let ok = |r: Result<()>| r.map(|()| ExitCode::SUCCESS);
    let result = match cli.command {
        Command::Run(a) => ok(run(&a)),
        #[cfg(feature = "sim")]
        Command::Sim(a) => ok(sim(&a)),
        Command::Detect(a) => detect(&a),
        Command::Depth(a) => ok(flight::commands::depth(&a.options()).map(|text| print!("{text}"))),
        Command::DepthThreshold(a) => ok(threshold::depth_threshold(&a).map(|text| print!("{text}"))),
        #[cfg(feature = "sim")]
        Command::DepthDataset(a) => ok(depth_dataset(&a)),
        Command::Keygen(a) => ok(keygen(&a)),
        Command::IbvsDemo(a) => ok(flight::demo::run(&a.options()).map(|text| print!("{text}"))),
        #[cfg(feature = "sim")]
        Command::Eval(e) => ok(eval(&e)),
        #[cfg(feature = "sim")]
        Command::Report(a) => ok(lab::commands::report(&a.runs, &a.labels, &a.out).map(|(paths, lines)| {
            for path in paths {
                println!("wrote {}", path.display());
            }
            for line in lines {
                println!("{line}");
            }
        })),
        Command::Doctor(a) => doctor::doctor(&a).map(|report| {
            if a.json {
                println!("{}", serde_json::json!({ "worst": report.worst(), "lines": report.lines }));
            } else {
                print!("{}", report.text());
            }
            if report.worst() == flight::doctor::Verdict::Fail { ExitCode::FAILURE } else { ExitCode::SUCCESS }
        }),
        Command::CheckConfig(a) => ok(check_config(&a.config)),
        #[cfg(feature = "sim")]
        Command::Replay(a) => replay(&a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("air: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
