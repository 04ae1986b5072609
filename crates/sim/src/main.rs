//! `sim`: renders arena frames and runs a PX4-like simulated vehicle.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use nalgebra::Vector3;

use common::camera::CameraIntrinsics;
use common::frames::CameraMount;
use common::link::LinkAddress;
use sim::arena::Arena;
use sim::endpoint::Endpoint;
use sim::px4::{EstimatorChoice, OffboardLossAction, Px4Params, Px4Sim};
use sim::render::{CameraPose, Effects, Renderer};
use sim::vehicle::VehicleParams;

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
    /// Run the simulated vehicle in real time behind a PX4-like MAVLink endpoint
    /// (HEARTBEAT, COMMAND_LONG arm/mode/takeoff/land with acks, offboard setpoints,
    /// COM_OF_LOSS_T failsafe, attitude/position/battery telemetry). It flies on, and
    /// reports, the estimate of a GPS-denied estimator (the arena's `[estimator]`); the
    /// truth goes out only in SIM_STATE, for a simulated camera.
    Px4(Px4Args),
}

#[derive(Debug, clap::Args)]
struct Px4Args {
    /// MAVLink address: udpin:HOST:PORT listens and answers every sender (like PX4
    /// SITL on 14540); udpout:HOST:PORT sends to one address; tcpin:HOST:PORT serves one
    /// TCP client at a time (for `air run --mavlink tcpout:...`); serial:DEVICE:BAUD is
    /// a serial port (one end of a null-modem cable or of a pty pair).
    #[arg(long, default_value = "udpin:127.0.0.1:14540")]
    mavlink: String,
    /// Arena file (TOML); default: the built-in paper arena.
    #[arg(long, value_name = "FILE")]
    arena: Option<PathBuf>,
    /// Set one of PX4's parameters, as its parameter protocol would (repeatable), for
    /// example `--param COM_OF_LOSS_T=10`; they are read and written over MAVLink with
    /// PX4's names, types and defaults (sim::px4::params lists them).
    #[arg(long = "param", value_name = "NAME=VALUE")]
    params: Vec<String>,
    /// Stop after this many seconds (default: run until killed).
    #[arg(long, value_name = "SECONDS")]
    duration_s: Option<f64>,
    /// What the offboard failsafe does when setpoints stop for COM_OF_LOSS_T.
    #[arg(long, value_enum, default_value_t = LossAction::Hold)]
    offboard_loss: LossAction,
    /// COM_OF_LOSS_T, seconds.
    #[arg(long, default_value_t = 1.0)]
    com_of_loss_t: f64,
    /// Seconds of setpoint stream before OFFBOARD is accepted. 0, as PX4: a live
    /// stream is enough (MAVSDK sets one setpoint, then starts offboard). More makes
    /// the simulated autopilot stricter than PX4.
    #[arg(long, default_value_t = 0.0, value_name = "SECONDS")]
    offboard_min_stream_s: f64,
    /// Fly on, and report, the true state instead of the estimate (a kinder world,
    /// for comparison).
    #[arg(long)]
    no_estimator: bool,
    /// Seed of the estimator's noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum LossAction {
    Hold,
    Land,
}

fn px4(a: &Px4Args) -> Result<()> {
    let (duration_s, com_of_loss_t, offboard_min_stream_s) = (a.duration_s, a.com_of_loss_t, a.offboard_min_stream_s);
    if !(0.0..=60.0).contains(&offboard_min_stream_s) {
        bail!("--offboard-min-stream-s = {offboard_min_stream_s} must lie in [0, 60] s (0 is PX4's rule)");
    }
    let address: LinkAddress = a.mavlink.parse()?;
    let arena = load_arena(a.arena.as_deref())?;
    if let Some(d) = duration_s
        && !(d > 0.0 && d.is_finite())
    {
        bail!("--duration-s = {d} must be a positive number of seconds");
    }
    if !(0.1..=60.0).contains(&com_of_loss_t) {
        bail!("--com-of-loss-t = {com_of_loss_t} must be in [0.1, 60] s");
    }
    let params = Px4Params {
        com_of_loss_t_s: com_of_loss_t,
        offboard_min_stream_s,
        offboard_loss_action: match a.offboard_loss {
            LossAction::Hold => OffboardLossAction::Hold,
            LossAction::Land => OffboardLossAction::Land,
        },
        estimator: if a.no_estimator { EstimatorChoice::Off } else { EstimatorChoice::Arena },
        estimator_seed: common::rng::Stream::Estimator.seed(a.seed),
        ..Px4Params::default()
    };
    let mut sim = Px4Sim::new(arena, VehicleParams::default(), params);
    for p in &a.params {
        sim.parameters.apply(p)?;
    }
    sim.follow_parameters();
    let mut endpoint = Endpoint::open(&address)?;
    match endpoint.local_addr() {
        Some(local) => eprintln!("sim px4: simulated PX4 (system 1) on {address} ({local}); Ctrl-C to stop"),
        None => eprintln!("sim px4: simulated PX4 (system 1) on {address}; Ctrl-C to stop"),
    }
    let mut last = (sim.armed, sim.mode);
    endpoint.run(
        &mut sim,
        duration_s.map(std::time::Duration::from_secs_f64),
        |s| {
            if (s.armed, s.mode) != last {
                last = (s.armed, s.mode);
                let p = s.vehicle.body.position;
                eprintln!(
                    "[{:7.2}] {} {:?}  at ({:.2}, {:.2}, {:.2})",
                    s.now_s(),
                    if s.armed { "ARMED" } else { "disarmed" },
                    s.mode,
                    p.x,
                    p.y,
                    p.z
                );
            }
            false
        },
        |text| eprintln!("[status] {text}"),
    );
    let s = &endpoint.stats;
    eprintln!("sim px4: done: {} messages in, {} out, {} bytes skipped", s.received, s.sent, s.skipped_bytes);
    Ok(())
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
        Command::Px4(a) => px4(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sim: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
