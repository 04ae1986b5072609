//! `gcs-tui`: the terminal ground station.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;

/// Terminal ground station for the IBVS drone, usable over SSH: arm, start, abort and land
/// missions, and watch the link, the vehicle, the mission, the IBVS error and the obstacle
/// avoidance (decision, LOCK state, obstacle centroid).
///
/// Keys: ? help, q quit, a arm (confirm), s start, x or space abort, l land, K kill (confirm).
#[derive(Debug, Parser)]
#[command(name = "gcs-tui", version, about, long_about)]
struct Cli {
    /// Address of the drone's ground link, udp:HOST:PORT.
    #[arg(long, default_value = "udp:127.0.0.1:14600")]
    connect: String,
    /// Shared 32-byte MAVLink 2 signing key (written by `air keygen`).
    #[arg(long, value_name = "FILE")]
    key: Option<PathBuf>,
    /// Talk without message signing (shown in red).
    #[arg(long)]
    insecure: bool,
}

fn main() -> ExitCode {
    let _cli = Cli::parse();
    eprintln!("gcs-tui: not built yet; it arrives with the ground link issue. Nothing was done.");
    ExitCode::from(3)
}
