//! Flight recordings for the Rerun viewer: `recording.rrd` in the run folder, and
//! optionally a live stream to a viewer on the ground computer.
//!
//! The flight loops hand [`Item`]s to a [`Recorder`]; a thread of its own turns them into
//! Rerun entities (JPEG encoding included) behind a bounded queue. When the thread falls
//! behind, images are dropped and counted; nothing else waits on it, so recording never
//! blocks control. Every entity is logged on the timelines `capture_time` (seconds of the
//! flight clock) and `frame` (camera sequence).
//!
//! | entity | what |
//! |---|---|
//! | `world/camera/image` | the camera image, subsampled in time and size, JPEG (Pinhole at `world/camera`) |
//! | `world/camera/image/detections` | every tag found: 2D boxes with ids |
//! | `world/camera/image/tracked` | the tracked tag's corners, as a closed strip |
//! | `world/camera/image/desired` | where IBVS drives the tag (the level camera's square) |
//! | `depth/map`, `depth/mask`, `depth/centroid` | the depth network's map, the obstacle mask and its centroid |
//! | `avoidance/decision`, `avoidance/lock` | the side decided (text) and LOCK (1) / UNLOCK (0) |
//! | `ibvs/feature/*`, `ibvs/error/*` | the image-moment features and their error |
//! | `velocity/command/*`, `velocity/measured/*`, `velocity/true/*` | forward/right/down or NED, and yaw rate |
//! | `mission/state`, `events` | the mission state and every event line |
//! | `world/scene/*` | in simulation: room, gate frames, tags, cylinders |
//! | `world/movers` | in simulation: the moving obstacles where they are at each step |
//! | `world/trajectory/true`, `world/trajectory/estimated` | the true path (simulation) and PX4's estimate |

/// The Rerun SDK under the name its users know: what the `rerun` crate re-exports with its
/// `sdk` feature, taken from `re_sdk` and `re_sdk_types` directly (see Cargo.toml).
mod rerun {
    pub use re_sdk::*;
    pub use re_sdk_types::archetypes::*;
    pub use re_sdk_types::components::{Color, FillMode, MediaType};
    pub use re_sdk_types::datatypes::Quaternion;
}

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

use anyhow::{Context, Result};

use common::avoidance::{MaskParams, Region};
use common::camera::CameraIntrinsics;
use common::frames::CameraMount;
use common::mission::GatePlan;
use vision::depth::DepthMap;
use vision::detect::Detection;

use crate::runlog::Row;

/// The recording's file name in a run folder.
pub const FILE_NAME: &str = "recording.rrd";

/// Items the queue holds; beyond it the loops' items are dropped (and counted).
const QUEUE: usize = 4096;
/// Images waiting in the queue at most; beyond it images are dropped (and counted).
const IMAGES_IN_FLIGHT: usize = 4;

/// What to record and where.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordOptions {
    /// The file to write (`recording.rrd` in the run folder); `None`: no file.
    pub file: Option<PathBuf>,
    /// A viewer to stream to as well, e.g. `rerun+http://192.168.1.10:9876/proxy`.
    pub stream_to: Option<String>,
    /// Camera images per second in the recording (0: none).
    pub image_hz: f64,
    /// Each recorded image shrunk by this factor per side (1: full size).
    pub image_shrink: usize,
    /// JPEG quality, 1-100.
    pub jpeg_quality: u8,
    /// Depth maps and masks per second in the recording, at most (the decisions are
    /// recorded with every frame).
    pub depth_hz: f64,
}

impl Default for RecordOptions {
    fn default() -> Self {
        RecordOptions { file: None, stream_to: None, image_hz: 5.0, image_shrink: 2, jpeg_quality: 60, depth_hz: 2.0 }
    }
}

/// A sketch of a simulated world for the 3D view (the simulator fills it in; a real flight
/// has none). NED metres.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SceneSketch {
    /// The room's floor-level corner and its far upper corner.
    pub room: ([f64; 3], [f64; 3]),
    /// Boxes of the gate frames: centre, half sizes along the box's axes, yaw about down.
    pub boxes: Vec<([f64; 3], [f64; 3], f64)>,
    /// Tags: id and the black square's corners.
    pub tags: Vec<(u32, [[f64; 3]; 4])>,
    /// Cylinders standing on the floor: base centre (x, y), radius, height.
    pub cylinders: Vec<([f64; 2], f64, f64)>,
}

/// One thing for the recording.
#[derive(Debug, Clone)]
pub enum Item {
    /// The camera: its intrinsics and how it is mounted on the body.
    Camera { intrinsics: CameraIntrinsics, mount: CameraMount },
    /// The simulated world, once.
    Scene(SceneSketch),
    /// A camera image (RGB, row-major) at capture time `t`.
    Image { t: f64, frame: u64, width: usize, height: usize, rgb: Arc<Vec<u8>> },
    /// A control step's detections and telemetry row; `desired` is the square IBVS drives
    /// the tracked tag to (centre and side, pixels), `position_ned` PX4's estimate.
    Step {
        frame: u64,
        detections: Vec<Detection>,
        desired: Option<([f64; 2], f64)>,
        row: Box<Row>,
        position_ned: Option<[f64; 3]>,
    },
    /// A depth map, with what the mask is cut with (the recorder cuts it again, off the
    /// control path) and the decision taken on it; `t` is its frame's capture time.
    Depth {
        t: f64,
        frame: u64,
        map: Arc<DepthMap>,
        params: MaskParams,
        gate: Option<Region>,
        centroid: Option<(f64, f64)>,
        side: String,
    },
    /// An event line.
    Event { t: f64, text: String },
}

/// Where IBVS drives the tag of `gate` in the image: its desired square (centre and side,
/// pixels) in the level camera, drawn on the real one (equal when the camera is level).
pub fn desired_square(gate: &GatePlan, k: &CameraIntrinsics) -> ([f64; 2], f64) {
    let d = gate.desired();
    let centre = k.normalized_to_pixel(d.xg_star, d.yg_star);
    ([centre.0, centre.1], d.a_star.sqrt() * k.fx)
}

/// What the recorder did, for the run's summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct RecordStats {
    pub images_recorded: u64,
    /// Images left out because the recorder was behind.
    pub images_dropped: u64,
    /// Other items left out because the queue was full.
    pub items_dropped: u64,
}

/// The recording's sending end: cheap, never blocks.
pub struct Recorder {
    tx: Option<SyncSender<Item>>,
    images_queued: Arc<AtomicUsize>,
    images_dropped: Arc<AtomicU64>,
    items_dropped: Arc<AtomicU64>,
    image_period_s: f64,
    last_image_s: Option<f64>,
    thread: Option<JoinHandle<Result<u64>>>,
}

impl Recorder {
    /// Opens the recording's sinks and starts its thread. Fails with the path or address
    /// when a sink cannot be opened.
    pub fn start(opts: &RecordOptions, app: &'static str) -> Result<Recorder> {
        let rec = open_stream(opts, app)?;
        let (tx, rx) = sync_channel(QUEUE);
        let images_queued = Arc::new(AtomicUsize::new(0));
        let queued = images_queued.clone();
        let (shrink, quality) = (opts.image_shrink.max(1), opts.jpeg_quality.clamp(1, 100));
        let depth_period_s = if opts.depth_hz > 0.0 { 1.0 / opts.depth_hz - 1e-6 } else { f64::INFINITY };
        let thread = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || write_all(&rec, &rx, &queued, (shrink, quality), depth_period_s))
            .context("cannot start the recorder thread")?;
        Ok(Recorder {
            tx: Some(tx),
            images_queued,
            images_dropped: Arc::default(),
            items_dropped: Arc::default(),
            image_period_s: if opts.image_hz > 0.0 { 1.0 / opts.image_hz } else { f64::INFINITY },
            last_image_s: None,
            thread: Some(thread),
        })
    }

    /// Whether an image captured at `t` is due (the recording's image rate).
    pub fn wants_image(&self, t: f64) -> bool {
        self.image_period_s.is_finite() && self.last_image_s.is_none_or(|last| t - last >= self.image_period_s - 1e-6)
    }

    /// Hands an item over; dropped and counted when the recorder is behind.
    pub fn send(&mut self, item: Item) {
        let Some(tx) = &self.tx else { return };
        if let Item::Image { t, .. } = &item {
            if !self.wants_image(*t) {
                return;
            }
            self.last_image_s = Some(*t);
            if self.images_queued.load(Ordering::Acquire) >= IMAGES_IN_FLIGHT {
                self.images_dropped.fetch_add(1, Ordering::Relaxed);
                return;
            }
            self.images_queued.fetch_add(1, Ordering::AcqRel);
        }
        let image = matches!(item, Item::Image { .. });
        match tx.try_send(item) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                if image {
                    self.images_queued.fetch_sub(1, Ordering::AcqRel);
                    self.images_dropped.fetch_add(1, Ordering::Relaxed);
                } else {
                    self.items_dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }

    /// Writes what is queued, closes the sinks and says what was recorded.
    pub fn finish(mut self) -> Result<RecordStats> {
        self.tx = None;
        let images_recorded = match self.thread.take().map(JoinHandle::join) {
            Some(Ok(r)) => r?,
            Some(Err(_)) => anyhow::bail!("the recorder thread panicked; recording.rrd may be cut short"),
            None => 0,
        };
        Ok(RecordStats {
            images_recorded,
            images_dropped: self.images_dropped.load(Ordering::Relaxed),
            items_dropped: self.items_dropped.load(Ordering::Relaxed),
        })
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn open_stream(opts: &RecordOptions, app: &'static str) -> Result<rerun::RecordingStream> {
    let mut sinks: Vec<Box<dyn rerun::sink::LogSink>> = Vec::new();
    if let Some(path) = &opts.file {
        let sink = rerun::sink::FileSink::new(path.clone())
            .with_context(|| format!("cannot write the recording {}", path.display()))?;
        sinks.push(Box::new(sink));
    }
    if let Some(url) = &opts.stream_to {
        let uri = url.parse().map_err(|e| {
            anyhow::anyhow!(
                "--record-to {url}: not a Rerun viewer address ({e}); e.g. rerun+http://127.0.0.1:9876/proxy"
            )
        })?;
        sinks.push(Box::new(rerun::sink::GrpcSink::new(uri)));
    }
    // Rows gathered into chunks for a second (a fifth with a viewer watching): each chunk
    // carries its schema, so flushing every few milliseconds would double the file.
    let tick = if opts.stream_to.is_some() { 0.2 } else { 1.0 };
    let batching = rerun::log::ChunkBatcherConfig {
        flush_tick: std::time::Duration::from_secs_f64(tick),
        ..rerun::log::ChunkBatcherConfig::DEFAULT
    };
    rerun::RecordingStreamBuilder::new(app)
        .batcher_config(batching)
        .set_sinks(sinks)
        .context("cannot start the Rerun recording")
}

/// The recorder thread: every item to entities, until the loops hang up.
fn write_all(
    rec: &rerun::RecordingStream,
    rx: &Receiver<Item>,
    images_queued: &AtomicUsize,
    (shrink, quality): (usize, u8),
    depth_period_s: f64,
) -> Result<u64> {
    let mut images = 0;
    let mut true_path: Vec<[f32; 3]> = Vec::new();
    let mut estimated_path: Vec<[f32; 3]> = Vec::new();
    let mut mount: Option<CameraMount> = None;
    // The depth maps at `depth_hz` at most, and the trajectories redrawn once a second
    // (each is logged whole), so that a long flight stays small.
    let mut next_depth_s = f64::NEG_INFINITY;
    let mut next_path_s = f64::NEG_INFINITY;
    for item in rx {
        match item {
            Item::Camera { intrinsics: k, mount: m } => {
                log_camera(rec, &k, shrink)?;
                mount = Some(m);
            }
            Item::Scene(s) => log_scene(rec, &s)?,
            Item::Image { t, frame, width, height, rgb } => {
                images_queued.fetch_sub(1, Ordering::AcqRel);
                at(rec, t, frame);
                let (w, h, small) = shrink_rgb(&rgb, width, height, shrink);
                match encode_jpeg(&small, w, h, quality) {
                    Some(jpeg) => {
                        rec.log("world/camera/image", &rerun::EncodedImage::from_file_contents(jpeg))?;
                    }
                    None => rec.log("world/camera/image", &rerun::Image::from_rgb24(small, [w as u32, h as u32]))?,
                }
                images += 1;
            }
            Item::Step { frame, detections, desired, row, position_ned } => {
                at(rec, row.time_s, frame);
                let s = 1.0 / shrink as f32;
                log_detections(rec, &detections, row.target_id, desired, s)?;
                log_row(rec, &row)?;
                log_movers(rec, &row.movers)?;
                if let Some([x, y, z, _]) = row.truth {
                    true_path.push([x as f32, y as f32, z as f32]);
                    if let (Some(m), Some(truth)) = (&mount, row.truth) {
                        log_camera_pose(rec, m, truth)?;
                    }
                }
                if let Some([x, y, z]) = position_ned {
                    estimated_path.push([x as f32, y as f32, z as f32]);
                }
                if row.time_s >= next_path_s {
                    next_path_s = row.time_s + 1.0;
                    log_paths(rec, &true_path, &estimated_path)?;
                }
            }
            Item::Depth { t, frame, map, params, gate, centroid, side } => {
                if t < next_depth_s || depth_period_s.is_infinite() {
                    continue;
                }
                next_depth_s = t + depth_period_s;
                at(rec, t, frame);
                let mask = common::avoidance::mask_toward(&map.data, map.width, map.height, &params, gate);
                log_depth(rec, &map, &mask, centroid, &side, shrink)?;
            }
            Item::Event { t, text } => {
                rec.set_duration_secs("capture_time", t);
                rec.log("events", &rerun::TextLog::new(text))?;
            }
        }
    }
    log_paths(rec, &true_path, &estimated_path)?;
    rec.flush_blocking().map_err(|e| anyhow::anyhow!("cannot finish the recording: {e}"))?;
    Ok(images)
}

fn log_paths(rec: &rerun::RecordingStream, true_path: &[[f32; 3]], estimated: &[[f32; 3]]) -> Result<()> {
    for (path, points) in [("world/trajectory/true", true_path), ("world/trajectory/estimated", estimated)] {
        if !points.is_empty() {
            rec.log(path, &rerun::LineStrips3D::new([points.to_vec()]))?;
        }
    }
    Ok(())
}

fn at(rec: &rerun::RecordingStream, t: f64, frame: u64) {
    rec.set_duration_secs("capture_time", t);
    rec.set_time_sequence("frame", frame as i64);
}

fn log_camera(rec: &rerun::RecordingStream, k: &CameraIntrinsics, shrink: usize) -> Result<()> {
    let s = 1.0 / shrink as f32;
    let (w, h) = ((k.width as usize / shrink) as f32, (k.height as usize / shrink) as f32);
    let pinhole = rerun::Pinhole::from_focal_length_and_resolution([k.fx as f32 * s, k.fy as f32 * s], [w, h])
        .with_principal_point([(k.cx as f32 + 0.5) * s - 0.5, (k.cy as f32 + 0.5) * s - 0.5]);
    rec.log_static("world/camera/image", &pinhole)?;
    rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_DOWN())?;
    Ok(())
}

/// The camera's pose from the true position and heading (level, as mounted).
fn log_camera_pose(rec: &rerun::RecordingStream, mount: &CameraMount, truth: [f64; 4]) -> Result<()> {
    let [x, y, z, yaw] = truth;
    let r_world_body = nalgebra::Rotation3::from_euler_angles(0.0, 0.0, yaw);
    let r = nalgebra::Rotation3::from_matrix_unchecked(r_world_body.matrix() * mount.r_body_cam());
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(&r).coords;
    let t = rerun::Transform3D::from_translation_rotation(
        [x as f32, y as f32, z as f32],
        rerun::Quaternion::from_xyzw([q.x as f32, q.y as f32, q.z as f32, q.w as f32]),
    );
    rec.log("world/camera", &t)?;
    Ok(())
}

fn log_scene(rec: &rerun::RecordingStream, s: &SceneSketch) -> Result<()> {
    let (lo, hi) = s.room;
    let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, (lo[2] + hi[2]) / 2.0].map(|v| v as f32);
    let half = [(hi[0] - lo[0]) / 2.0, (hi[1] - lo[1]) / 2.0, (hi[2] - lo[2]).abs() / 2.0].map(|v| v.abs() as f32);
    rec.log_static("world/scene/room", &rerun::Boxes3D::from_centers_and_half_sizes([centre], [half]))?;
    let boxes = rerun::Boxes3D::from_centers_and_half_sizes(
        s.boxes.iter().map(|b| b.0.map(|v| v as f32)),
        s.boxes.iter().map(|b| b.1.map(|v| v as f32)),
    )
    .with_quaternions(s.boxes.iter().map(|b| {
        let q = nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, b.2).coords;
        rerun::Quaternion::from_xyzw([q.x as f32, q.y as f32, q.z as f32, q.w as f32])
    }))
    .with_fill_mode(rerun::FillMode::Solid)
    .with_colors([rerun::Color::from_rgb(200, 200, 200)]);
    rec.log_static("world/scene/gates", &boxes)?;
    let strips = s.tags.iter().map(|(_, c)| {
        let mut p: Vec<[f32; 3]> = c.iter().map(|v| v.map(|x| x as f32)).collect();
        p.push(p[0]);
        p
    });
    let tags = rerun::LineStrips3D::new(strips)
        .with_labels(s.tags.iter().map(|(id, _)| format!("tag {id}")))
        .with_colors([rerun::Color::from_rgb(20, 20, 20)]);
    rec.log_static("world/scene/tags", &tags)?;
    if !s.cylinders.is_empty() {
        let cyl = rerun::Cylinders3D::from_lengths_and_radii(
            s.cylinders.iter().map(|c| c.2 as f32),
            s.cylinders.iter().map(|c| c.1 as f32),
        )
        .with_centers(s.cylinders.iter().map(|c| [c.0[0] as f32, c.0[1] as f32, -(c.2 / 2.0) as f32]))
        .with_colors([rerun::Color::from_rgb(190, 90, 40)]);
        rec.log_static("world/scene/cylinders", &cyl)?;
    } else {
        rec.log_static("world/scene/cylinders", &rerun::Clear::flat())?;
    }
    Ok(())
}

/// The movers where they are at this step (people and moving cylinders as upright
/// cylinders), logged only while there are any.
fn log_movers(rec: &rerun::RecordingStream, movers: &[[f64; 4]]) -> Result<()> {
    if movers.is_empty() {
        return Ok(());
    }
    let cyl = rerun::Cylinders3D::from_lengths_and_radii(
        movers.iter().map(|m| m[3] as f32),
        movers.iter().map(|m| m[2] as f32),
    )
    .with_centers(movers.iter().map(|m| [m[0] as f32, m[1] as f32, -(m[3] / 2.0) as f32]))
    .with_colors([rerun::Color::from_rgb(180, 60, 80)]);
    rec.log("world/movers", &cyl)?;
    Ok(())
}

fn log_detections(
    rec: &rerun::RecordingStream,
    detections: &[Detection],
    target: Option<u32>,
    desired: Option<([f64; 2], f64)>,
    s: f32,
) -> Result<()> {
    let bounds = |d: &Detection| {
        let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for c in &d.corners_px {
            for k in 0..2 {
                lo[k] = lo[k].min(c[k] as f32 * s);
                hi[k] = hi[k].max(c[k] as f32 * s);
            }
        }
        (lo, [hi[0] - lo[0], hi[1] - lo[1]])
    };
    let b: Vec<_> = detections.iter().map(bounds).collect();
    rec.log(
        "world/camera/image/detections",
        &rerun::Boxes2D::from_mins_and_sizes(b.iter().map(|x| x.0), b.iter().map(|x| x.1))
            .with_labels(detections.iter().map(|d| format!("tag {}", d.id))),
    )?;
    match detections.iter().find(|d| Some(d.id) == target) {
        Some(d) => {
            let mut p: Vec<[f32; 2]> = d.corners_px.iter().map(|c| [c[0] as f32 * s, c[1] as f32 * s]).collect();
            p.push(p[0]);
            rec.log("world/camera/image/tracked", &rerun::LineStrips2D::new([p]))?;
        }
        None => rec.log("world/camera/image/tracked", &rerun::Clear::flat())?,
    }
    if let Some((c, side)) = desired {
        let (c, half) = ([c[0] as f32 * s, c[1] as f32 * s], side as f32 * s / 2.0);
        rec.log(
            "world/camera/image/desired",
            &rerun::Boxes2D::from_centers_and_half_sizes([c], [[half, half]])
                .with_labels(["desired"])
                .with_colors([rerun::Color::from_rgb(0, 200, 0)]),
        )?;
    }
    Ok(())
}

fn scalar(rec: &rerun::RecordingStream, path: &str, v: f64) -> Result<()> {
    rec.log(path, &rerun::Scalars::single(v))?;
    Ok(())
}

fn log_row(rec: &rerun::RecordingStream, row: &Row) -> Result<()> {
    rec.log("mission/state", &rerun::TextLog::new(row.state.clone()))?;
    rec.log("avoidance/decision", &rerun::TextLog::new(row.decision.clone()))?;
    scalar(rec, "avoidance/lock", f64::from(u8::from(row.locked)))?;
    if !row.avoid_mode.is_empty() {
        rec.log("avoidance/mode", &rerun::TextLog::new(format!("{} ({})", row.avoid_mode, row.motion)))?;
    }
    let names = ["xn", "yn", "an", "yaw"];
    for (group, values) in [("ibvs/feature", row.q), ("ibvs/error", row.error)] {
        for (name, v) in names.iter().zip(values.into_iter().flatten()) {
            scalar(rec, &format!("{group}/{name}"), v)?;
        }
    }
    if let Some(n) = row.error_norm {
        scalar(rec, "ibvs/error/norm", n)?;
    }
    let body = ["forward", "right", "down", "yaw_rate"];
    let ned = ["north", "east", "down", "yaw_rate"];
    for (group, names, values) in [
        ("velocity/command", body, row.command),
        ("velocity/measured", ned, row.measured),
        ("velocity/true", ned, row.truth_velocity),
    ] {
        for (name, v) in names.iter().zip(values.into_iter().flatten()) {
            scalar(rec, &format!("{group}/{name}"), v)?;
        }
    }
    Ok(())
}

fn log_depth(
    rec: &rerun::RecordingStream,
    map: &DepthMap,
    mask: &[bool],
    centroid: Option<(f64, f64)>,
    side: &str,
    shrink: usize,
) -> Result<()> {
    // Shrunk like the camera image, 16-bit (MiDaS's relative units, rounded) and PNG.
    let (w, h, small) = shrink_gray(&map.data, map.width, map.height, shrink);
    let depth: Vec<u16> = small.iter().map(|v| v.round().clamp(0.0, 65535.0) as u16).collect();
    match encode_png(&depth, w, h) {
        Some(png) => {
            rec.log("depth/map", &rerun::EncodedDepthImage::new(png).with_media_type(rerun::MediaType::PNG))?
        }
        None => {
            let bytes: Vec<u8> = depth.iter().flat_map(|v| v.to_le_bytes()).collect();
            rec.log("depth/map", &rerun::DepthImage::from_gray16(bytes, [w as u32, h as u32]))?
        }
    }
    let m: Vec<f32> = mask.iter().map(|&on| if on { 255.0 } else { 0.0 }).collect();
    let (_, _, m) = shrink_gray(&m, map.width, map.height, shrink);
    let m: Vec<u8> = m.iter().map(|v| if *v >= 127.5 { 255 } else { 0 }).collect();
    match encode_png(&m, w, h) {
        Some(png) => rec.log("depth/mask", &rerun::EncodedImage::from_file_contents(png))?,
        None => rec.log("depth/mask", &rerun::Image::from_l8(m, [w as u32, h as u32]))?,
    }
    let s = 1.0 / shrink as f32;
    match centroid {
        Some((u, v)) => rec.log(
            "depth/mask/centroid",
            &rerun::Points2D::new([[(u as f32 + 0.5) * s - 0.5, (v as f32 + 0.5) * s - 0.5]])
                .with_labels([side.to_string()])
                .with_radii([3.0]),
        )?,
        None => rec.log("depth/mask/centroid", &rerun::Clear::flat())?,
    }
    Ok(())
}

/// A one-channel image shrunk by `k` per side (box filter), and its size.
fn shrink_gray(px: &[f32], w: usize, h: usize, k: usize) -> (usize, usize, Vec<f32>) {
    if k <= 1 || w < k || h < k {
        return (w, h, px.to_vec());
    }
    let (sw, sh) = (w / k, h / k);
    let mut out = vec![0f32; sw * sh];
    for y in 0..sh {
        for x in 0..sw {
            let sum: f32 = (0..k)
                .flat_map(|dy| (0..k).map(move |dx| (dy, dx)))
                .map(|(dy, dx)| px[(y * k + dy) * w + x * k + dx])
                .sum();
            out[y * sw + x] = sum / (k * k) as f32;
        }
    }
    (sw, sh, out)
}

/// An RGB image shrunk by `k` per side (box filter), and its size.
fn shrink_rgb(rgb: &[u8], w: usize, h: usize, k: usize) -> (usize, usize, Vec<u8>) {
    if k <= 1 || w < k || h < k {
        return (w, h, rgb.to_vec());
    }
    let (sw, sh) = (w / k, h / k);
    let mut out = vec![0u8; sw * sh * 3];
    let n = (k * k) as u32;
    for y in 0..sh {
        for x in 0..sw {
            for c in 0..3 {
                let mut sum = 0u32;
                for dy in 0..k {
                    for dx in 0..k {
                        sum += u32::from(rgb[((y * k + dy) * w + x * k + dx) * 3 + c]);
                    }
                }
                out[(y * sw + x) * 3 + c] = ((sum + n / 2) / n) as u8;
            }
        }
    }
    (sw, sh, out)
}

/// JPEG through OpenCV's encoder; `None` without OpenCV (the raw image is logged).
#[cfg(feature = "opencv")]
fn encode_jpeg(rgb: &[u8], w: usize, h: usize, quality: u8) -> Option<Vec<u8>> {
    vision::capture::encode_jpeg(rgb, w, h, quality).ok()
}

#[cfg(not(feature = "opencv"))]
fn encode_jpeg(_rgb: &[u8], _w: usize, _h: usize, _quality: u8) -> Option<Vec<u8>> {
    None
}

/// One-channel PNG (8 or 16 bits) through OpenCV; `None` without it.
trait Png: Sized {
    fn png(px: &[Self], w: usize, h: usize) -> Option<Vec<u8>>;
}

impl Png for u8 {
    fn png(px: &[u8], w: usize, h: usize) -> Option<Vec<u8>> {
        #[cfg(feature = "opencv")]
        return vision::capture::encode_png_gray8(px, w, h).ok();
        #[cfg(not(feature = "opencv"))]
        return None.filter(|_: &Vec<u8>| px.len() == w * h);
    }
}

impl Png for u16 {
    fn png(px: &[u16], w: usize, h: usize) -> Option<Vec<u8>> {
        #[cfg(feature = "opencv")]
        return vision::capture::encode_png_gray16(px, w, h).ok();
        #[cfg(not(feature = "opencv"))]
        return None.filter(|_: &Vec<u8>| px.len() == w * h);
    }
}

fn encode_png<T: Png>(px: &[T], w: usize, h: usize) -> Option<Vec<u8>> {
    T::png(px, w, h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shrinking_averages_each_block() {
        let rgb: Vec<u8> = (0..4 * 2 * 3).map(|i| (i * 10) as u8).collect();
        let (w, h, out) = shrink_rgb(&rgb, 4, 2, 2);
        assert_eq!((w, h), (2, 1));
        // Pixel 0 averages pixels (0,0), (1,0), (0,1), (1,1): red channel 0, 30, 120, 150.
        assert_eq!(out[0], 75);
        assert_eq!(shrink_rgb(&rgb, 4, 2, 1).2, rgb);
    }

    #[test]
    fn images_follow_the_rate_and_the_rest_is_kept() {
        let dir = std::env::temp_dir().join(format!("air-rec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let opts = RecordOptions { file: Some(dir.join(FILE_NAME)), image_hz: 10.0, ..RecordOptions::default() };
        let mut r = Recorder::start(&opts, "test").expect("recorder");
        let rgb = Arc::new(vec![128u8; 64 * 48 * 3]);
        for k in 0..30u64 {
            let t = k as f64 / 30.0;
            r.send(Item::Image { t, frame: k, width: 64, height: 48, rgb: rgb.clone() });
            r.send(Item::Event { t, text: format!("frame {k}") });
        }
        let stats = r.finish().expect("finish");
        // One second at 30 Hz, recorded at 10 Hz: 10 images, whether recorded or dropped.
        assert_eq!(stats.images_recorded + stats.images_dropped, 10, "{stats:?}");
        assert_eq!(stats.items_dropped, 0);
        assert!(std::fs::metadata(dir.join(FILE_NAME)).expect("file").len() > 0);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
