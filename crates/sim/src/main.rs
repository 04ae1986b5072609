//! `sim`: renders arena frames and runs a PX4-like simulated vehicle.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Simulator for the IBVS drone: renders camera frames of an arena (AprilTags, gates,
/// obstacles) and runs a quadrotor behind a MAVLink endpoint that behaves like PX4.
#[derive(Debug, Parser)]
#[command(name = "sim", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Render one camera frame (and optionally its depth) from a pose in the arena.
    Render {
        /// Arena file (TOML); default: the built-in paper arena.
        #[arg(long, value_name = "FILE")]
        arena: Option<PathBuf>,
        /// Camera pose in the arena's NED frame: x,y,z,roll,pitch,yaw (metres, radians).
        #[arg(long, value_name = "X,Y,Z,ROLL,PITCH,YAW", allow_hyphen_values = true)]
        pose: String,
        /// Output PNG.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
        /// Also write the depth buffer (16-bit PNG, millimetres).
        #[arg(long, value_name = "FILE")]
        depth_out: Option<PathBuf>,
    },
    /// Run the simulated vehicle in real time behind a PX4-like MAVLink endpoint.
    Px4 {
        /// MAVLink address to serve, e.g. udpin:0.0.0.0:14540.
        #[arg(long, default_value = "udpin:0.0.0.0:14540")]
        mavlink: String,
        /// Arena file (TOML); default: the built-in paper arena.
        #[arg(long, value_name = "FILE")]
        arena: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let what = match cli.command {
        Command::Render { .. } => "render",
        Command::Px4 { .. } => "px4",
    };
    eprintln!("sim {what}: not built yet; it arrives with the simulator issue. Nothing was done.");
    ExitCode::from(3)
}
