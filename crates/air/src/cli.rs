//! The command line of `air` (clap), and its conversion into the libraries' plain option
//! structs: no library module sees a clap type.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

/// The onboard stack of a GPS-denied quadrotor that flies through AprilTag gates by
/// image-based visual servoing, avoiding obstacles with monocular depth (MiDaS).
#[derive(Debug, Parser)]
#[command(name = "air", version, about, long_about = None, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Fly a real PX4 vehicle: camera, detector, IBVS mission, avoidance, PX4 and ground links.
    Run(RunArgs),
    /// Fly the paper's mission in the simulator (the main job): simulated PX4 on loopback,
    /// rendered camera, the whole stack, and a summary at the end.
    #[cfg(feature = "sim")]
    Sim(SimArgs),
    /// Detect AprilTags in images or a camera and print id, corners, centre, margin.
    Detect(DetectArgs),
    /// Run the MiDaS depth network on an image and write a coloured depth map and mask.
    Depth(DepthArgs),
    /// Find the raw depth threshold (the paper's tau) that marks an obstacle nearer than a
    /// wanted distance, for a given model: from images of an obstacle at known distances
    /// (captures from the drone's camera, or rendered), print the config line.
    DepthThreshold(DepthThresholdArgs),
    /// Render a depth network's training or test set from the evaluation's seeded arenas:
    /// RGB at the network's input size and true depth, along the course as it is flown
    /// (NumPy files, see models/depth/README.md).
    #[cfg(feature = "sim")]
    DepthDataset(DepthDatasetArgs),
    /// Write a new 32-byte MAVLink signing key for the ground link (mode 0600).
    Keygen(KeygenArgs),
    /// Closed-loop IBVS on an ideal camera that moves exactly as commanded: prints the
    /// feature error decaying from one start pose. The first thing to run.
    IbvsDemo(IbvsDemoArgs),
    /// Check, before a flight, everything that is not the algorithm: the config, the camera
    /// (size against the intrinsics, rate, exposure, a tag in view), the intrinsics, the
    /// depth model and ONNX Runtime, PX4 heard and its parameters read over MAVLink. One
    /// line each, ok / warn / FAIL with the fix; exit status 1 on any FAIL.
    Doctor(DoctorArgs),
    /// Check a mission file and print it with every default filled in.
    CheckConfig(CheckConfigArgs),
    /// Feed a recorded flight (--record-frames) back through detection, avoidance and the
    /// mission, with its own config or another, and print the frames whose decision changes.
    #[cfg(feature = "sim")]
    Replay(ReplayArgs),
    /// Evaluate the mission over many seeded arenas, in lockstep: generate them, fly them
    /// (sharded for a batch engine), and report the rates.
    #[cfg(feature = "sim")]
    #[command(subcommand)]
    Eval(EvalCommand),
    /// Draw a run's figures (PNG and SVG): top view of the trajectories with the arena
    /// (several runs overlaid), commanded against measured velocity and yaw rate with the
    /// mission's phases shaded, the IBVS error, the avoidance decisions.
    #[cfg(feature = "sim")]
    Report(ReportArgs),
}

#[cfg(feature = "sim")]
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// Run folders (each with its telemetry.csv; arena.toml, written by `air sim`, adds
    /// the gates and cylinders to the top view).
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// Where the figures go.
    #[arg(long, default_value = "report")]
    pub out: PathBuf,
    /// Legend names, one per run folder, comma-separated (default: the folders' names).
    #[arg(long, value_delimiter = ',')]
    pub labels: Vec<String>,
}

#[cfg(feature = "sim")]
#[derive(Debug, Subcommand)]
pub enum EvalCommand {
    /// Generate seeded, flyable arenas with their mission files, one folder per arena.
    Gen(EvalGenArgs),
    /// Fly one shard of a folder of arenas and append one JSON line per flight.
    Run(EvalRunArgs),
    /// Turn results into a Markdown report with rates, causes and plots.
    Report(EvalReportArgs),
}

#[cfg(feature = "sim")]
#[derive(Debug, Args)]
pub struct EvalGenArgs {
    /// The distribution (TOML; see docs/eval/spec.toml); default: the built-in one.
    #[arg(long, value_name = "FILE")]
    pub spec: Option<PathBuf>,
    /// How many arenas.
    #[arg(long, default_value_t = 200)]
    pub count: u64,
    /// The first arena's seed; arena k has seed SEED + k. Keep one range to tune on and
    /// another you only measure.
    #[arg(long, default_value_t = 1000)]
    pub seed: u64,
    /// Where the arena folders go.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

#[cfg(feature = "sim")]
#[derive(Debug, Args)]
pub struct EvalRunArgs {
    /// The folder `air eval gen` wrote.
    pub dir: PathBuf,
    /// Fly shard i of n (cases k with k % n == i, in name order). Default: from
    /// SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT or JOB_COMPLETION_INDEX, else all.
    #[arg(long, value_name = "i/n")]
    pub shard: Option<lab::eval::run::Shard>,
    /// The number of shards, when the index comes from the environment (a Kubernetes
    /// indexed Job's JOB_COMPLETION_INDEX).
    #[arg(long, value_name = "N", conflicts_with = "shard")]
    pub shards: Option<usize>,
    /// Fly IBVS alone, without obstacle avoidance.
    #[arg(long)]
    pub no_avoidance: bool,
    /// Avoid with the paper's static rule alone: no moving-obstacle watch, no yield, no
    /// wait at a blocked gate (`[avoidance.motion] enabled = false`), for comparison.
    #[arg(long, conflicts_with = "no_avoidance")]
    pub static_rule: bool,
    /// The simulated autopilot flies on the true state instead of its GPS-denied estimate
    /// (a kinder world, for comparison); each results line says which.
    #[arg(long)]
    pub no_estimator: bool,
    /// The results file; lines are appended, and cases already in it are skipped.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Flights at once in this process (the cores are shared among them).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Where the run folders go (default: runs/ beside the results file).
    #[arg(long, value_name = "DIR")]
    pub runs: Option<PathBuf>,
    /// Draw every camera frame. By default a frame is drawn only when something reads its
    /// pixels (the search, the tracking, the depth network): the flights are the same,
    /// about twice as fast, and the telemetry lacks the detections no decision used.
    #[arg(long)]
    pub every_frame: bool,
    /// Keep what `air replay` needs in each run folder's replay/ (every frame read, each
    /// depth map a decision used, the supervisor's inputs), as `air sim --record-frames`
    /// does: about 3.7 MB per second of flight, so for a few arenas, not a batch.
    #[arg(long)]
    pub record_frames: bool,
    /// The fault matrix: fly every arena once per fault of this TOML list
    /// (`faults = ["px4-heartbeat@10+5", "gust=1@15+2"]`, each entry KIND@T[+D] as for
    /// `air sim --fault`); each result line names its fault, and the report gets a section
    /// of rates by fault kind and onset.
    #[arg(long, value_name = "FILE")]
    pub fault_matrix: Option<PathBuf>,
    #[command(flatten)]
    pub depth: DepthModelArgs,
}

#[cfg(feature = "sim")]
#[derive(Debug, Args)]
pub struct EvalReportArgs {
    /// Results files (JSON Lines from `air eval run`).
    #[arg(required = true)]
    pub results: Vec<PathBuf>,
    /// Write README.md and the plots into this folder (default: print the Markdown).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct RunArgs {
    /// Mission file (TOML); see config/mission.example.toml.
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// Camera source: a V4L2 device (/dev/video0), a video file, a GStreamer pipeline, a
    /// folder of images, or `sim` to render frames from the pose the autopilot reports
    /// (builds with the `sim` feature).
    #[arg(long, value_name = "SOURCE")]
    pub camera: Option<String>,
    /// Arena for `--camera sim` (TOML); default: the built-in paper arena.
    #[arg(long, value_name = "FILE")]
    pub arena: Option<PathBuf>,
    /// PX4 link: udpin:HOST:PORT (listen; nothing is sent until PX4 has spoken),
    /// udpout:HOST:PORT (send to), or serial:DEVICE:BAUD (a UART to PX4's TELEM2, e.g.
    /// serial:/dev/ttyTHS1:921600 on a Jetson).
    #[arg(long, value_name = "ADDRESS", default_value = "udpin:0.0.0.0:14540")]
    pub mavlink: String,
    /// MiDaS model for obstacle avoidance (default: midas_v21_small_256.onnx in the
    /// working folder; with `--camera sim` and no model, the simulator's MiDaS-like depth
    /// is used; with --no-avoidance and no model, no depth network runs).
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// ONNX Runtime execution providers for the model, most wanted first, comma-separated:
    /// cpu, cuda, tensorrt (the GPU ones need `--features cuda` and ONNX Runtime's GPU
    /// build, as on a Jetson); CPU is always the fallback.
    #[arg(long, value_name = "LIST", value_delimiter = ',', default_value = "cpu")]
    pub providers: Vec<vision::depth::Provider>,
    /// Fly IBVS alone, without obstacle avoidance (the paper's baseline): needs no model.
    #[arg(long)]
    pub no_avoidance: bool,
    /// Start the mission by itself 3 s after the autopilot is heard, instead of waiting for
    /// the ground station's start.
    #[arg(long)]
    pub start: bool,
    /// Where to write the run folder (default: runs/run-<time>).
    #[arg(long, value_name = "DIR")]
    pub run_dir: Option<PathBuf>,
    /// Land and stop after this many seconds.
    #[arg(long, default_value_t = 600.0)]
    pub max_time_s: f64,
    #[command(flatten)]
    pub ground: GroundArgs,
    #[command(flatten)]
    pub record: RecordArgs,
}

/// The flight recording (`recording.rrd` in the run folder, for the Rerun viewer).
#[derive(Debug, Args)]
pub struct RecordArgs {
    /// Write no recording.
    #[arg(long, conflicts_with = "record_to")]
    pub no_record: bool,
    /// Also stream the recording to a Rerun viewer, e.g. rerun+http://192.168.1.10:9876/proxy
    /// (start one on the ground computer with `rerun`).
    #[arg(long, value_name = "URL")]
    pub record_to: Option<String>,
    /// Camera images per second in the recording (0: none; the rest is recorded at frame rate).
    #[arg(long, value_name = "HZ", default_value_t = 5.0)]
    pub record_image_hz: f64,
    /// Shrink recorded images by this factor per side (1: full size).
    #[arg(long, value_name = "N", default_value_t = 2)]
    pub record_image_shrink: usize,
    /// Keep what `air replay` needs in RUN_DIR/replay/: every frame the detector read, full
    /// resolution and lossless (PNG), each depth map a decision used (.npy), and the
    /// supervisor's inputs (tape.jsonl). In `air sim`: 12 MB per second of flight (30 frames
    /// and about 28 depth maps a second), 3.7 MB/s in lockstep (10 Hz depth).
    #[arg(long)]
    pub record_frames: bool,
}

impl RecordArgs {
    /// What to record for a run in `run_dir` (`None` with `--no-record`); refuses bad rates.
    pub fn options(&self, run_dir: &std::path::Path) -> anyhow::Result<Option<flight::recording::RecordOptions>> {
        if !(self.record_image_hz.is_finite() && (0.0..=120.0).contains(&self.record_image_hz)) {
            anyhow::bail!("--record-image-hz = {} must be in [0, 120]", self.record_image_hz);
        }
        if !(1..=16).contains(&self.record_image_shrink) {
            anyhow::bail!("--record-image-shrink = {} must be in 1..=16", self.record_image_shrink);
        }
        if self.no_record {
            return Ok(None);
        }
        Ok(Some(flight::recording::RecordOptions {
            file: Some(run_dir.join(flight::recording::FILE_NAME)),
            stream_to: self.record_to.clone(),
            image_hz: self.record_image_hz,
            image_shrink: self.record_image_shrink,
            ..flight::recording::RecordOptions::default()
        }))
    }
}

impl GroundArgs {
    pub fn settings(&self) -> flight::ground::GroundSettings {
        flight::ground::GroundSettings {
            listen: self.ground.clone(),
            key: self.key.clone(),
            insecure: self.insecure,
            disabled: self.no_ground,
        }
    }
}

/// Hold an obstacle (a box, a person, a cylinder) in the middle of the camera's view at a
/// few measured distances, say 0.8, 1.5 and 3 m from the lens to its nearest surface, save
/// one image at each, and pass them as FILE=METRES; the fit `raw = a / z + b` over the
/// obstacle's pixels gives the threshold for `--distance-m`.
#[derive(Debug, Args)]
pub struct DepthThresholdArgs {
    /// Images with the obstacle's distance, FILE=METRES (two distances or more).
    #[arg(value_name = "FILE=METRES")]
    pub captures: Vec<String>,
    /// The distance an obstacle must be nearer than to be marked, m.
    #[arg(long, value_name = "METRES", default_value_t = 1.5)]
    pub distance_m: f64,
    /// The MiDaS-like ONNX model the threshold is for.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Where the obstacle is in each capture: X,Y,W,H as fractions of the image (default: a
    /// small box in the middle).
    #[arg(long, value_name = "X,Y,W,H")]
    pub roi: Option<flight::threshold::Roi>,
    /// Instead of captures: render a cylinder at 0.8 to 4 m with the simulator's camera.
    #[cfg(feature = "sim")]
    #[arg(long, conflicts_with = "captures")]
    pub render: bool,
    /// With --render: the simulator's MiDaS-like depth source instead of a model.
    #[cfg(feature = "sim")]
    #[arg(long, requires = "render", conflicts_with = "model")]
    pub sim_depth: bool,
    /// With --render: view the cylinders of this many evaluation arenas as the flight
    /// meets them (gates, other cylinders and the room's textures behind them; the trained
    /// families lab, wood and brick in turn) instead of one cylinder in an empty room. A
    /// network reads a cylinder differently in front of a busy scene: this is the
    /// threshold to fly the simulator's arenas with.
    #[cfg(feature = "sim")]
    #[arg(long, value_name = "N", requires = "render")]
    pub arenas: Option<usize>,
    /// With --arenas: the first arena seed (the default spec's generator; keep it away
    /// from the seeds an evaluation flies).
    #[cfg(feature = "sim")]
    #[arg(long, value_name = "SEED", default_value_t = 90_000, requires = "arenas")]
    pub arena_seed: u64,
    /// Mission file whose camera (intrinsics, tilt) renders the views (default: built-in).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// ONNX Runtime execution providers, as `air run --providers`.
    #[arg(long, value_name = "LIST", value_delimiter = ',', default_value = "cpu")]
    pub providers: Vec<vision::depth::Provider>,
    /// Calibrate each map on the floor first, as `[avoidance.mask] floor_calibration` does
    /// in flight: the threshold is then in calibrated units (1350 / z for an exact map).
    /// Captures need the camera's height (--height-m) and a level camera.
    #[arg(long)]
    pub floor_calibration: bool,
    /// With --floor-calibration: the camera's height above the floor in the images, m
    /// (rendered views are taken at this height, 1 m if not given).
    #[arg(long, value_name = "METRES", requires = "floor_calibration")]
    pub height_m: Option<f64>,
}

#[cfg(feature = "sim")]
#[derive(Debug, Args)]
pub struct DepthDatasetArgs {
    /// Output folder (rgb.npy, depth.npy, samples.csv, recipe.json).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Number of samples.
    #[arg(long, default_value_t = 4000)]
    pub count: usize,
    /// First arena seed (the evaluation's generator; arena k has seed SEED + k).
    #[arg(long, default_value_t = 50_000)]
    pub seed: u64,
    /// Samples per arena.
    #[arg(long, default_value_t = 20)]
    pub per_arena: usize,
    /// Texture families, one per arena in turn (lab, wood, brick, camo).
    #[arg(long, value_name = "LIST", value_delimiter = ',', default_value = "lab,wood,brick")]
    pub families: Vec<sim::arena::TextureFamily>,
    /// The network's input size, pixels (square; the depth is written at half of it).
    #[arg(long, default_value_t = 256)]
    pub size: usize,
    /// Mission file whose camera (intrinsics, tilt) renders the views (default: built-in).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

/// A depth network to fly the simulator on (`air sim`, `air eval run`).
#[cfg(feature = "sim")]
#[derive(Debug, Clone, Args)]
pub struct DepthModelArgs {
    /// Fly on this depth network (ONNX, MiDaS's conventions) on the rendered RGB frames,
    /// through ONNX Runtime as `air run` does, instead of the simulator's MiDaS-like source
    /// (an oracle made from the exact depth buffer). E.g. models/depth/tiny-depth.onnx.
    /// Its maps are calibrated on the floor (`[avoidance.mask] floor_calibration`), as a
    /// network's scale and shift change from frame to frame.
    #[arg(long, value_name = "FILE")]
    pub depth_model: Option<PathBuf>,
    /// ONNX Runtime threads for the network (per flight).
    #[arg(long, value_name = "N", default_value_t = 1, requires = "depth_model")]
    pub depth_threads: usize,
    /// The mask's threshold, as `air depth-threshold` prints it (overrides the mission's
    /// `[avoidance.mask] threshold`; with --depth-model, in floor-calibrated units, from
    /// `air depth-threshold --floor-calibration`; the model card gives it).
    #[arg(long, value_name = "RAW")]
    pub tau: Option<f32>,
}

#[cfg(feature = "sim")]
impl DepthModelArgs {
    pub fn config(&self) -> Option<vision::depth::DepthConfig> {
        self.depth_model.as_ref().map(|model| vision::depth::DepthConfig {
            model: model.clone(),
            threads: self.depth_threads,
            ..vision::depth::DepthConfig::default()
        })
    }
}

#[derive(Debug, Args)]
pub struct DoctorArgs {
    /// Mission file (TOML), as `air run --config`.
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// The camera to check, as `air run --camera` (a device, a video file, a GStreamer
    /// pipeline, a folder, or `sim` for the simulated camera of a `sim px4`). Without it
    /// the camera lines are warnings.
    #[arg(long, value_name = "SOURCE")]
    pub camera: Option<String>,
    /// Arena file for `--camera sim` (default: the built-in arena).
    #[arg(long, value_name = "FILE")]
    pub arena: Option<PathBuf>,
    /// MiDaS ONNX model, as `air run --model`.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// ONNX Runtime execution providers, most wanted first, as `air run --providers`.
    #[arg(long, value_name = "LIST", value_delimiter = ',', default_value = "cpu")]
    pub providers: Vec<vision::depth::Provider>,
    /// The flight will be IBVS alone (`air run --no-avoidance`): no model is needed.
    #[arg(long)]
    pub no_avoidance: bool,
    /// MAVLink address of PX4, as `air run --mavlink`.
    #[arg(long, value_name = "ADDRESS", default_value = "udpin:0.0.0.0:14540")]
    pub mavlink: String,
    /// How long to listen for PX4's heartbeat before the PX4 line fails, s.
    #[arg(long, value_name = "SECONDS", default_value_t = 5.0)]
    pub px4_timeout_s: f64,
    /// How long to look at the camera, s.
    #[arg(long, value_name = "SECONDS", default_value_t = 2.0)]
    pub camera_s: f64,
    /// One JSON object instead of the lines (for scripts).
    #[arg(long)]
    pub json: bool,
}

/// The ground link to `gcs-tui`.
#[derive(Debug, Args)]
pub struct GroundArgs {
    /// Where the ground link listens, HOST:PORT. Loopback by default; use the address of
    /// another interface (e.g. 0.0.0.0:14600) to let a ground station on the network in.
    #[arg(long, value_name = "HOST:PORT", default_value = groundlink::DEFAULT_LISTEN)]
    pub ground: String,
    /// Signing key shared with the ground station (`air keygen` writes one)
    /// [default: ~/.config/ibvs-drone/ground.key].
    #[arg(long, value_name = "FILE")]
    pub key: Option<PathBuf>,
    /// Run the ground link without message signing (anyone on the network can command the
    /// vehicle; the ground station shows it in red).
    #[arg(long)]
    pub insecure: bool,
    /// Do not open the ground link at all.
    #[arg(long, conflicts_with_all = ["insecure", "key"])]
    pub no_ground: bool,
}

#[cfg(feature = "sim")]
#[derive(Debug, Args)]
pub struct SimArgs {
    /// Run in simulated time, as fast as the machine allows.
    #[arg(long)]
    pub lockstep: bool,
    /// No live progress display.
    #[arg(long)]
    pub headless: bool,
    /// Seed of every random quantity (noise, gusts); the same seed replays bit for bit.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Arena file (TOML); default: the built-in paper arena.
    #[arg(long, value_name = "FILE")]
    pub arena: Option<PathBuf>,
    /// Fly IBVS alone, without obstacle avoidance.
    #[arg(long)]
    pub no_avoidance: bool,
    /// Avoid with the paper's static rule alone: no moving-obstacle watch, no yield, no
    /// wait at a blocked gate (`[avoidance.motion] enabled = false`), for comparison.
    #[arg(long, conflicts_with = "no_avoidance")]
    pub static_rule: bool,
    /// The simulated autopilot flies on, and reports, the true state instead of the
    /// estimate of the arena's `[estimator]` (a kinder world, for comparison).
    #[arg(long)]
    pub no_estimator: bool,
    /// Write the end-of-mission summary as JSON.
    #[arg(long, value_name = "FILE")]
    pub summary_json: Option<PathBuf>,
    /// Fly nothing until the ground station (gcs-tui) starts the mission. Real time only.
    #[arg(long, conflicts_with = "lockstep")]
    pub wait_for_gcs: bool,
    /// Mission file (TOML); default: the paper's two-gate mission.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Where to write the run folder (default: runs/sim-<seed>-<time>).
    #[arg(long, value_name = "DIR")]
    pub run_dir: Option<PathBuf>,
    /// Abort and land after this much (simulated) time, seconds.
    #[arg(long, default_value_t = 240.0)]
    pub max_time_s: f64,
    /// Inject a fault, KIND@T[+D]: at T seconds after takeoff, for D seconds (default: to
    /// the end). Repeatable. Kinds: px4-link, px4-heartbeat, camera-stall, frame-drop=P,
    /// camera-black, depth-stall, depth-garbage, tag-occlusion=ID, pilot-takeover, gust=N,
    /// battery-low, ground-link (the README's fault table). In lockstep and in real time.
    #[arg(long, value_name = "KIND@T[+D]")]
    pub fault: Vec<sim::faults::Fault>,
    /// Faults from a TOML list, `faults = ["KIND@T[+D]", ...]`, all in this flight (with
    /// any --fault).
    #[arg(long, value_name = "FILE")]
    pub faults: Option<PathBuf>,
    #[command(flatten)]
    pub depth: DepthModelArgs,
    #[command(flatten)]
    pub ground: GroundArgs,
    #[command(flatten)]
    pub record: RecordArgs,
}

/// Corners are printed in the detector's order: bottom-left, bottom-right, top-right,
/// top-left of an upright tag, in OpenCV pixel coordinates (pixel centres at integers).
#[derive(Debug, Args)]
pub struct DetectArgs {
    /// Image files, folders of images, video files (a recorded clip: .mp4, .avi, .mkv,
    /// ...), or cameras (0, /dev/video0, a GStreamer pipeline).
    #[arg(required = true, value_name = "IMAGE_VIDEO_OR_DEVICE")]
    pub inputs: Vec<String>,
    /// Print one JSON object per image (JSON Lines) instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Camera intrinsics (OpenCV or ROS YAML); with --tag-size-m, also print the tag pose.
    #[arg(long, value_name = "FILE")]
    pub intrinsics: Option<PathBuf>,
    /// Edge of the tag's black square, metres (measure the print).
    #[arg(long, value_name = "METRES")]
    pub tag_size_m: Option<f64>,
    /// Keep only these ids (comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub ids: Vec<u32>,
    /// Quad decimation (1 = full resolution; 2 is faster and still refines corners).
    #[arg(long, default_value_t = 1.0)]
    pub decimation: f32,
    /// Drop detections with a lower decision margin.
    #[arg(long, default_value_t = 20.0)]
    pub min_margin: f32,
    /// Frames to grab from a camera, or at most from a video file (each is a row, named
    /// INPUT#k).
    #[arg(long, default_value_t = 10)]
    pub frames: usize,
}

#[derive(Debug, Args)]
pub struct DepthArgs {
    /// Input image.
    pub image: PathBuf,
    /// MiDaS ONNX model (midas_v21_small_256.onnx; see the README for where to get it).
    #[arg(long, value_name = "FILE")]
    pub model: PathBuf,
    /// Output PNG of the coloured depth map, aligned with the image.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Output PNG of the obstacle mask (default: <out>_mask.png beside it).
    #[arg(long, value_name = "FILE")]
    pub mask_out: Option<PathBuf>,
    /// Raw threshold on the network's output (the paper's tau; default 900).
    #[arg(long, value_name = "TAU")]
    pub threshold_raw: Option<f32>,
    /// Threshold on the min-max normalized map instead, in [0, 1].
    #[arg(long, value_name = "LEVEL")]
    pub threshold_normalized: Option<f32>,
    /// libonnxruntime.so (default: ORT_DYLIB_PATH, then the copy from scripts/setup.sh).
    #[arg(long, value_name = "FILE")]
    pub library: Option<PathBuf>,
    /// ONNX Runtime threads.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
}

/// The key is 64 hex digits in a file of mode 0600; copy it to the ground station over a
/// trusted channel (scp), never through the radio link.
#[derive(Debug, Args)]
pub struct KeygenArgs {
    /// Where to write the key.
    /// [default: ~/.config/ibvs-drone/ground.key, where `air` and `gcs-tui` look]
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Replace an existing key file.
    #[arg(long)]
    pub force: bool,
}

/// Which interaction-matrix estimate the demo uses.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum InteractionArg {
    Current,
    Desired,
    Mean,
}

impl IbvsDemoArgs {
    pub fn options(&self) -> flight::demo::DemoOptions {
        use common::ibvs::InteractionModel;
        flight::demo::DemoOptions {
            distance_m: self.distance_m,
            bearing_deg: self.bearing_deg,
            height_m: self.height_m,
            heading_error_deg: self.heading_error_deg,
            tag_size_m: self.tag_size_m,
            z_star_m: self.z_star_m,
            gain: self.gain,
            interaction: match self.interaction {
                InteractionArg::Current => InteractionModel::Current,
                InteractionArg::Desired => InteractionModel::Desired,
                InteractionArg::Mean => InteractionModel::Mean,
            },
            rate_hz: self.rate_hz,
            every_s: self.every_s,
            max_s: self.max_s,
        }
    }
}

impl DetectArgs {
    pub fn options(&self) -> flight::commands::DetectOptions {
        flight::commands::DetectOptions {
            inputs: self.inputs.clone(),
            json: self.json,
            intrinsics: self.intrinsics.clone(),
            tag_size_m: self.tag_size_m,
            ids: self.ids.clone(),
            decimation: self.decimation,
            min_margin: self.min_margin,
            frames: self.frames,
        }
    }
}

impl DepthArgs {
    pub fn options(&self) -> flight::commands::DepthOptions {
        flight::commands::DepthOptions {
            image: self.image.clone(),
            model: self.model.clone(),
            out: self.out.clone(),
            mask_out: self.mask_out.clone(),
            threshold_raw: self.threshold_raw,
            threshold_normalized: self.threshold_normalized,
            library: self.library.clone(),
            threads: self.threads,
        }
    }
}

#[derive(Debug, Args)]
pub struct IbvsDemoArgs {
    /// Start distance from the tag, metres.
    #[arg(long, default_value_t = 3.0)]
    pub distance_m: f64,
    /// Start bearing off the tag's normal, degrees (positive: to the tag's right).
    #[arg(long, default_value_t = 30.0, allow_hyphen_values = true)]
    pub bearing_deg: f64,
    /// Start height below the tag centre, metres (positive: below).
    #[arg(long, default_value_t = 0.2, allow_hyphen_values = true)]
    pub height_m: f64,
    /// Heading error added to looking straight at the tag, degrees.
    #[arg(long, default_value_t = 5.0, allow_hyphen_values = true)]
    pub heading_error_deg: f64,
    /// Tag edge, metres.
    #[arg(long, default_value_t = 0.16)]
    pub tag_size_m: f64,
    /// Desired distance z*, metres.
    #[arg(long, default_value_t = 1.2)]
    pub z_star_m: f64,
    /// Servo gain lambda, 1/s.
    #[arg(long, default_value_t = 0.6)]
    pub gain: f64,
    /// Interaction-matrix estimate.
    #[arg(long, value_enum, default_value_t = InteractionArg::Mean)]
    pub interaction: InteractionArg,
    /// Control rate, Hz.
    #[arg(long, default_value_t = 30.0)]
    pub rate_hz: f64,
    /// Print a row every this many seconds.
    #[arg(long, default_value_t = 0.5)]
    pub every_s: f64,
    /// Give up after this long, seconds.
    #[arg(long, default_value_t = 60.0)]
    pub max_s: f64,
}

/// Prints one line per frame whose decision changed (frame, time, recorded, replayed),
/// then a summary; exits 0 either way (1 with --fail-on-difference and a difference).
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// A run folder flown with --record-frames (air run or air sim).
    pub run_dir: PathBuf,
    /// Mission file to replay with (default: the run's own config.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Exit with status 1 when any decision changed.
    #[arg(long)]
    pub fail_on_difference: bool,
    /// Print at most this many changed frames (all are counted).
    #[arg(long, value_name = "N", default_value_t = 50)]
    pub max_lines: usize,
}

#[derive(Debug, Args)]
pub struct CheckConfigArgs {
    /// Mission file (TOML).
    pub config: PathBuf,
}
