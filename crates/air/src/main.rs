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

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(_) => return not_built("run", "the onboard runtime issue (PX4 offboard link and runtime)"),
        Command::Sim(_) => return not_built("sim", "the simulator and runtime issues; try `air ibvs-demo` meanwhile"),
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
