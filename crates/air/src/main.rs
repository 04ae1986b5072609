//! `air`: the onboard stack's command line. Parsing and dispatch only.

use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Parser;

use air::cli::{Cli, Command};
use common::config::Config;

/// Exit code of a subcommand that exists in the interface but is not built yet.
const NOT_BUILT: u8 = 3;

fn not_built(what: &str, issue: &str) -> ExitCode {
    eprintln!("air {what}: not built yet; it arrives with {issue}. Nothing was done.");
    ExitCode::from(NOT_BUILT)
}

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
    if !a.lockstep {
        anyhow::bail!("real-time `air sim` is not built yet: use `air sim --lockstep`");
    }
    let headless = a.headless;
    let summary = air::flight::run_lockstep(&opts, |line| {
        if !headless {
            println!("{line}");
        }
    })?;
    println!("{}", summary.text());
    println!("run folder: {}", run_dir.display());
    if let Some(p) = &a.summary_json {
        std::fs::write(p, serde_json::to_string_pretty(&summary)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(_) => return not_built("run", "the onboard runtime issue (PX4 offboard link and runtime)"),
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
        Command::Keygen(_) => return not_built("keygen", "the ground link issue (MAVLink 2 signing)"),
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
