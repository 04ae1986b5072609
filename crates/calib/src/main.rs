//! `calib`: camera calibration from AprilTag captures and the desired IBVS features.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Calibrate a camera from AprilTag board captures, and compute the desired IBVS features
/// (z*, a*) from a capture at the goal pose.
#[derive(Debug, Parser)]
#[command(name = "calib", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Generate a printable AprilTag grid board and its board file.
    Board {
        #[arg(long, default_value_t = 6)]
        rows: u32,
        #[arg(long, default_value_t = 6)]
        cols: u32,
        /// Tag edge, metres (measure the print and correct the board file).
        #[arg(long, default_value_t = 0.04)]
        tag_size: f64,
        /// Gap between tags as a fraction of the tag edge.
        #[arg(long, default_value_t = 0.3)]
        spacing: f64,
        /// Output: .pdf, .png or .svg; the board file is written beside it.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
    },
    /// Capture calibration frames from a camera, with live coverage in the terminal.
    Capture {
        #[arg(long, default_value = "0")]
        device: String,
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// Calibrate intrinsics from a folder of captures; writes OpenCV and ROS YAML.
    Intrinsics {
        /// Board file (YAML).
        #[arg(long, value_name = "FILE")]
        board: PathBuf,
        /// Folder of captures.
        dir: PathBuf,
        #[arg(long, value_name = "FILE", default_value = "camera.yaml")]
        out: PathBuf,
    },
    /// Compute z*, a* and q* from a capture at the goal pose.
    Desired {
        #[arg(long, value_name = "FILE")]
        intrinsics: PathBuf,
        /// Tag edge, metres.
        #[arg(long)]
        tag_size: f64,
        image: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let what = match cli.command {
        Command::Board { .. } => "board",
        Command::Capture { .. } => "capture",
        Command::Intrinsics { .. } => "intrinsics",
        Command::Desired { .. } => "desired",
    };
    eprintln!("calib {what}: not built yet; it arrives with the calibration issue. Nothing was done.");
    ExitCode::from(3)
}
