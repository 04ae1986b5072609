//! `sim`: renders arena frames and runs a PX4-like simulated vehicle.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use nalgebra::Vector3;

use common::camera::CameraIntrinsics;
use common::frames::CameraMount;
use sim::arena::Arena;
use sim::render::{CameraPose, Effects, Renderer};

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
        /// Arena file (TOML); default: the built-in paper arena (config/arena.default.toml).
        #[arg(long, value_name = "FILE")]
        arena: Option<PathBuf>,
        /// Body pose in the arena's NED frame: x,y,z,roll,pitch,yaw in metres and radians
        /// (z is down: -1.0 is 1 m above the floor). The camera looks along the body's x.
        #[arg(long, value_name = "X,Y,Z,ROLL,PITCH,YAW", allow_hyphen_values = true)]
        pose: String,
        /// Camera intrinsics (OpenCV or ROS YAML); default: a D435i-like 640x480 camera.
        #[arg(long, value_name = "FILE")]
        intrinsics: Option<PathBuf>,
        /// Output PNG.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
        /// Also write the depth buffer (16-bit PNG, millimetres).
        #[arg(long, value_name = "FILE")]
        depth_out: Option<PathBuf>,
        /// Sensor noise, standard deviation in grey levels.
        #[arg(long, default_value_t = 2.0)]
        noise: f64,
        /// Exposure multiplier (1 = nominal).
        #[arg(long, default_value_t = 1.0)]
        exposure: f64,
        /// Seed of the noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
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

/// Loads an arena file, or the built-in one.
fn load_arena(path: Option<&Path>) -> Result<Arena> {
    match path {
        None => Ok(Arena::paper_default()),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read arena file {}", p.display()))?;
            Ok(Arena::from_toml_str(&text, &p.display().to_string())?)
        }
    }
}

fn load_intrinsics(path: Option<&Path>) -> Result<CameraIntrinsics> {
    match path {
        None => Ok(CameraIntrinsics::d435i_640x480()),
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("cannot read intrinsics file {}", p.display()))?;
            CameraIntrinsics::from_yaml_str(&text).with_context(|| format!("{}", p.display()))
        }
    }
}

fn parse_pose(s: &str) -> Result<[f64; 6]> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 6 {
        bail!("--pose needs six comma-separated numbers x,y,z,roll,pitch,yaw; got {} in `{s}`", parts.len());
    }
    let mut out = [0.0; 6];
    for (i, (p, name)) in parts.iter().zip(["x", "y", "z", "roll", "pitch", "yaw"]).enumerate() {
        out[i] = p
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .with_context(|| format!("--pose: {name} = `{p}` is not a number"))?;
    }
    Ok(out)
}

#[allow(clippy::too_many_arguments)]
fn render(
    arena: Option<&Path>,
    pose: &str,
    intrinsics: Option<&Path>,
    out: &Path,
    depth_out: Option<&Path>,
    noise: f64,
    exposure: f64,
    seed: u64,
) -> Result<()> {
    let arena = load_arena(arena)?;
    let cam = load_intrinsics(intrinsics)?;
    let p = parse_pose(pose)?;
    if !(0.0..=50.0).contains(&noise) {
        bail!("--noise = {noise} must be in [0, 50] grey levels");
    }
    if !(exposure > 0.0 && exposure <= 10.0) {
        bail!("--exposure = {exposure} must be in (0, 10]");
    }
    let renderer = Renderer::new(cam, &arena);
    let pose = CameraPose::from_body(Vector3::new(p[0], p[1], p[2]), p[3], p[4], p[5], &CameraMount::default());
    let (rgb, depth) = renderer.render(&pose, &Effects { noise_sigma: noise, exposure, seed, ..Effects::default() });
    rgb.write_png(out)?;
    println!("wrote {} ({}x{})", out.display(), rgb.width, rgb.height);
    if let Some(d) = depth_out {
        depth.write_png_mm(d)?;
        println!("wrote {} (16-bit depth, millimetres)", d.display());
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Render { arena, pose, intrinsics, out, depth_out, noise, exposure, seed } => {
            render(arena.as_deref(), pose, intrinsics.as_deref(), out, depth_out.as_deref(), *noise, *exposure, *seed)
        }
        Command::Px4 { .. } => {
            eprintln!("sim px4: not built yet; it arrives with the simulator's MAVLink endpoint. Nothing was done.");
            return ExitCode::from(3);
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sim: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
