//! The replay tape: what a flight loop fed the supervisor and the control step, in order,
//! written beside the run with `--record-frames` so `air replay` can feed it again.
//!
//! ```text
//! RUN_DIR/replay/tape.jsonl           one JSON object per line (see [`Line`])
//! RUN_DIR/replay/frames/00000042.png  the grey image the detector read at frame 42, lossless
//! RUN_DIR/replay/depth/00000040.npy   the depth map of frame 40 that a decision used
//!                                     (float32, rows x columns: numpy.load reads it)
//! ```
//!
//! The tape is written on a thread of its own behind a bounded queue, so a slow disk never
//! stalls control: an image is dropped (and counted, and its line says so) while more than
//! [`IMAGES_IN_FLIGHT`] wait, and replay then uses the detections the line recorded; a
//! line is dropped only when [`QUEUE`] items wait (the disk stalled for minutes), and the
//! tape's last line says how many were, so replay can say its comparison is incomplete.
//! A loop in simulated time (lockstep) waits for the writer instead of dropping images
//! ([`Tape::waiting`]): it loses nothing by waiting, and its tape is then whole however
//! loaded the machine is.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use common::camera::CameraIntrinsics;
use common::frames::Tilt;
use common::mission::{OperatorCommand, VehicleState};
use common::supervisor::Observed;
use vision::depth::DepthMap;
use vision::detect::Detection;

/// The tape's folder inside a run folder.
pub const DIR: &str = "replay";
/// The tape's lines inside [`DIR`].
pub const FILE: &str = "tape.jsonl";
/// Images waiting to be written at most; more are dropped.
pub const IMAGES_IN_FLIGHT: usize = 32;
/// Items waiting to be written at most (about nine minutes of lines at 30 Hz).
pub const QUEUE: usize = 65_536;

/// One line of the tape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Line {
    /// The first line: how the supervisor was set up.
    Start(Header),
    /// An operator command from the ground station, as the supervisor was given it.
    Command { t: f64, command: String, heard: bool },
    /// A worker thread died.
    WorkerFailed { t: f64, report: String, vehicle: VehicleState },
    /// The supervisor's time rules were applied to what the loop observed.
    Tick { t: f64, seen: Observed },
    /// The depth map of frame `frame` (captured at `t`) reached the control loop; the next
    /// [`Line::Frame`] decides with it. `file` is relative to [`DIR`].
    Depth { frame: u64, t: f64, file: String },
    /// One control step.
    Frame(FrameLine),
    /// The last line: how many lines (and depth maps) the queue dropped.
    End { lines_dropped: u64 },
}

/// How the supervisor was set up (its `[runtime]` limits come from the config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// `air`'s version that wrote the tape.
    pub version: String,
    /// "real-time" or "lockstep".
    pub mode: String,
    pub start_s: f64,
    pub intrinsics: CameraIntrinsics,
    pub avoidance: bool,
    pub autostart: bool,
    pub max_time_s: f64,
    pub depth_expected: bool,
}

/// What one control step decided: the part of its telemetry row that `air replay`
/// compares.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    pub state: String,
    pub gate: Option<usize>,
    pub target_id: Option<u32>,
    /// The avoidance side of the depth result used in this step ("" without one).
    pub side: String,
    pub locked: bool,
    /// forward, right, down m/s and yaw rate rad/s; `None`: no setpoint.
    pub command: Option<[f64; 4]>,
}

impl Decision {
    /// The decision of a telemetry row.
    pub fn of(row: &crate::runlog::Row) -> Decision {
        Decision {
            state: row.state.clone(),
            gate: row.gate,
            target_id: row.target_id,
            side: row.decision.clone(),
            locked: row.locked,
            command: row.command,
        }
    }

    /// Equal but for floating-point noise in the command (1e-9).
    pub fn same_as(&self, other: &Decision) -> bool {
        let close = match (self.command, other.command) {
            (Some(a), Some(b)) => a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-9),
            (a, b) => a.is_none() && b.is_none(),
        };
        close
            && self.state == other.state
            && self.gate == other.gate
            && self.target_id == other.target_id
            && self.side == other.side
            && self.locked == other.locked
    }
}

impl std::fmt::Display for Decision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.state)?;
        if let Some(g) = self.gate {
            write!(f, " gate {}", g + 1)?;
        }
        if !self.side.is_empty() {
            write!(f, ", depth {}", self.side)?;
        }
        write!(f, ", {}", if self.locked { "LOCK" } else { "UNLOCK" })?;
        match self.command {
            Some([x, y, z, r]) => write!(f, ", cmd ({x:+.3}, {y:+.3}, {z:+.3} m/s, {r:+.3} rad/s)"),
            None => write!(f, ", no setpoint"),
        }
    }
}

/// One control step: what it was given and what it decided.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameLine {
    /// Capture time on the loop's clock, s.
    pub t: f64,
    pub frame: u64,
    pub vehicle: VehicleState,
    /// Roll and pitch from PX4's attitude, rad.
    pub tilt: [f64; 2],
    /// Whether the step looked at the pixels (the mission reads tags in its state).
    pub read: bool,
    /// The grey image, relative to [`DIR`]; `None` when not read or dropped.
    pub image: Option<String>,
    /// What the detector found (used when the image was dropped).
    pub tags: Vec<Detection>,
    /// The frame whose depth map this step decided with (the last [`Line::Depth`]).
    pub depth_frame: Option<u64>,
    pub decision: Decision,
}

impl FrameLine {
    pub fn tilt(&self) -> Tilt {
        Tilt { roll_rad: self.tilt[0], pitch_rad: self.tilt[1] }
    }
}

/// An operator command's name on the tape.
pub fn command_name(c: OperatorCommand) -> &'static str {
    match c {
        OperatorCommand::Arm => "arm",
        OperatorCommand::Start => "start",
        OperatorCommand::Abort => "abort",
        OperatorCommand::Land => "land",
        OperatorCommand::Kill => "kill",
    }
}

/// [`command_name`] back.
pub fn command_of(name: &str) -> Option<OperatorCommand> {
    [OperatorCommand::Arm, OperatorCommand::Start, OperatorCommand::Abort, OperatorCommand::Land, OperatorCommand::Kill]
        .into_iter()
        .find(|c| command_name(*c) == name)
}

/// Name of frame `seq`'s image, relative to [`DIR`].
pub fn image_name(seq: u64) -> String {
    format!("frames/{seq:08}.{}", image_ext())
}

/// Name of frame `seq`'s depth map, relative to [`DIR`].
pub fn depth_name(seq: u64) -> String {
    format!("depth/{seq:08}.npy")
}

/// A depth map on the tape: its frame, capture time and values.
pub type TapedDepth = (u64, f64, Arc<DepthMap>);

/// One control step as a loop hands it to the tape.
pub struct TapeStep<'a> {
    pub t: f64,
    pub frame: u64,
    pub vehicle: VehicleState,
    pub tilt: Tilt,
    /// The grey pixels the step read (`None`: it did not look), width, height.
    pub gray: Option<(&'a [u8], usize, usize)>,
    pub detections: &'a [Detection],
    /// The depth map this step decided with: its frame, capture time and the map.
    pub depth: Option<TapedDepth>,
    pub row: &'a crate::runlog::Row,
}

impl TapeStep<'_> {
    /// The step's lines (and files) on `tape`.
    pub fn write(self, tape: &mut Tape) {
        let depth_frame = self.depth.map(|(seq, t, map)| {
            let file = tape.depth(seq, map);
            tape.line(Line::Depth { frame: seq, t, file });
            seq
        });
        let image = self.gray.and_then(|(px, w, h)| tape.gray(self.frame, w, h, px.to_vec()));
        tape.line(Line::Frame(FrameLine {
            t: self.t,
            frame: self.frame,
            vehicle: self.vehicle,
            tilt: [self.tilt.roll_rad, self.tilt.pitch_rad],
            read: self.gray.is_some(),
            image,
            tags: self.detections.to_vec(),
            depth_frame,
            decision: Decision::of(self.row),
        }));
    }
}

enum Job {
    Line(Box<Line>),
    Gray { name: String, width: usize, height: usize, pixels: Vec<u8> },
    Depth { name: String, map: Arc<DepthMap> },
}

/// What the tape holds, at its end.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TapeStats {
    pub lines: u64,
    pub lines_dropped: u64,
    pub images: u64,
    pub images_dropped: u64,
    pub depth_maps: u64,
    pub bytes: u64,
}

/// The tape's sending end: never blocks (but see [`Tape::waiting`]).
pub struct Tape {
    tx: Option<SyncSender<Job>>,
    images_queued: Arc<AtomicUsize>,
    /// Wait for the writer instead of dropping an image (a loop in simulated time).
    wait: bool,
    images_dropped: u64,
    lines_dropped: u64,
    thread: Option<JoinHandle<Result<TapeStats>>>,
}

impl Tape {
    /// Creates `run_dir/replay/` (refusing one that already holds a tape) and starts the
    /// writer thread.
    pub fn start(run_dir: &Path) -> Result<Tape> {
        let dir = run_dir.join(DIR);
        if dir.join(FILE).exists() {
            bail!("{} already holds a replay tape; give another run folder", dir.display());
        }
        for sub in ["frames", "depth"] {
            std::fs::create_dir_all(dir.join(sub))
                .with_context(|| format!("cannot create {}", dir.join(sub).display()))?;
        }
        let path = dir.join(FILE);
        let file = std::fs::File::create(&path).with_context(|| format!("cannot write {}", path.display()))?;
        let (tx, rx) = sync_channel(QUEUE);
        let images_queued = Arc::new(AtomicUsize::new(0));
        let queued = Arc::clone(&images_queued);
        let thread = std::thread::Builder::new()
            .name("tape".into())
            .spawn(move || write_all(&dir, BufWriter::new(file), &rx, &queued))
            .context("cannot start the tape thread")?;
        Ok(Tape { tx: Some(tx), images_queued, wait: false, images_dropped: 0, lines_dropped: 0, thread: Some(thread) })
    }

    /// The tape of a loop in simulated time, which loses nothing by waiting: an image
    /// waits for the writer to catch up instead of being dropped, so a loaded machine
    /// gives the same whole tape as an idle one.
    pub fn waiting(mut self) -> Tape {
        self.wait = true;
        self
    }

    /// Hands a job over without waiting; false (and counted) when the queue is full.
    fn offer(&mut self, job: Job) -> bool {
        let Some(tx) = &self.tx else { return false };
        match tx.try_send(job) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.lines_dropped += 1;
                false
            }
        }
    }

    /// Hands a line over.
    pub fn line(&mut self, line: Line) {
        self.offer(Job::Line(Box::new(line)));
    }

    /// Hands frame `seq`'s grey image over; its name, or `None` when dropped.
    pub fn gray(&mut self, seq: u64, width: usize, height: usize, pixels: Vec<u8>) -> Option<String> {
        self.tx.as_ref()?;
        while self.wait && self.images_queued.load(Ordering::Acquire) >= IMAGES_IN_FLIGHT {
            if self.thread.as_ref().is_none_or(JoinHandle::is_finished) {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        if self.images_queued.load(Ordering::Acquire) >= IMAGES_IN_FLIGHT {
            self.images_dropped += 1;
            return None;
        }
        self.images_queued.fetch_add(1, Ordering::AcqRel);
        let name = image_name(seq);
        let queued = self.tx.as_ref().map(|tx| tx.try_send(Job::Gray { name: name.clone(), width, height, pixels }));
        if !matches!(queued, Some(Ok(()))) {
            self.images_queued.fetch_sub(1, Ordering::AcqRel);
            self.images_dropped += 1;
            return None;
        }
        Some(name)
    }

    /// Hands frame `seq`'s depth map over; its name (dropped, and counted with the lines,
    /// only when the queue is full).
    pub fn depth(&mut self, seq: u64, map: Arc<DepthMap>) -> String {
        let name = depth_name(seq);
        self.offer(Job::Depth { name: name.clone(), map });
        name
    }

    /// Writes what is queued and says what the tape holds.
    pub fn finish(mut self) -> Result<TapeStats> {
        // The flight is over: the last line may wait for room.
        if let Some(tx) = self.tx.take() {
            let _ = tx.send(Job::Line(Box::new(Line::End { lines_dropped: self.lines_dropped })));
        }
        let mut stats = match self.thread.take().map(JoinHandle::join) {
            Some(Ok(r)) => r?,
            Some(Err(_)) => bail!("the tape thread panicked; the replay tape may be cut short"),
            None => TapeStats::default(),
        };
        (stats.images_dropped, stats.lines_dropped) = (self.images_dropped, self.lines_dropped);
        Ok(stats)
    }
}

impl Drop for Tape {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The writer thread: every job in order; the first error stops it (reported at the end).
fn write_all(
    dir: &Path,
    mut out: BufWriter<std::fs::File>,
    rx: &Receiver<Job>,
    queued: &AtomicUsize,
) -> Result<TapeStats> {
    let mut stats = TapeStats::default();
    let mut result = Ok(());
    for job in rx {
        if result.is_err() {
            if let Job::Gray { .. } = job {
                queued.fetch_sub(1, Ordering::AcqRel);
            }
            continue;
        }
        result = match job {
            Job::Line(line) => {
                stats.lines += 1;
                let text = serde_json::to_string(&line)?;
                stats.bytes += text.len() as u64 + 1;
                writeln!(out, "{text}").with_context(|| format!("writing {}", dir.join(FILE).display()))
            }
            Job::Gray { name, width, height, pixels } => {
                queued.fetch_sub(1, Ordering::AcqRel);
                stats.images += 1;
                encode_gray(&pixels, width, height).and_then(|bytes| write_file(dir, &name, &bytes, &mut stats))
            }
            Job::Depth { name, map } => {
                stats.depth_maps += 1;
                write_file(dir, &name, &npy_f32(&map), &mut stats)
            }
        };
        if stats.lines.is_multiple_of(256) {
            let _ = out.flush();
        }
    }
    out.flush().with_context(|| format!("writing {}", dir.join(FILE).display()))?;
    result.map(|()| stats)
}

fn write_file(dir: &Path, name: &str, bytes: &[u8], stats: &mut TapeStats) -> Result<()> {
    let path = dir.join(name);
    stats.bytes += bytes.len() as u64;
    std::fs::write(&path, bytes).with_context(|| format!("cannot write {}", path.display()))
}

#[cfg(feature = "opencv")]
fn image_ext() -> &'static str {
    "png"
}

#[cfg(not(feature = "opencv"))]
fn image_ext() -> &'static str {
    "pgm"
}

/// A grey image as PNG (through OpenCV) or, without OpenCV, as binary PGM.
fn encode_gray(pixels: &[u8], width: usize, height: usize) -> Result<Vec<u8>> {
    #[cfg(feature = "opencv")]
    return Ok(vision::capture::encode_png_gray8(pixels, width, height)?);
    #[cfg(not(feature = "opencv"))]
    {
        let mut out = format!("P5\n{width} {height}\n255\n").into_bytes();
        out.extend_from_slice(pixels);
        Ok(out)
    }
}

/// Reads a grey image the tape wrote: (pixels, width, height).
pub fn read_gray(path: &Path) -> Result<(Vec<u8>, usize, usize)> {
    #[cfg(feature = "opencv")]
    if path.extension().is_some_and(|e| e == "png") {
        return Ok(vision::capture::read_gray8(path)?);
    }
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    parse_pgm(&bytes).with_context(|| format!("{}: not an 8-bit binary PGM (P5) image", path.display()))
}

fn parse_pgm(bytes: &[u8]) -> Result<(Vec<u8>, usize, usize)> {
    let mut fields = Vec::new();
    let mut at = 0;
    while fields.len() < 4 {
        while bytes.get(at).is_some_and(u8::is_ascii_whitespace) {
            at += 1;
        }
        let start = at;
        while bytes.get(at).is_some_and(|b| !b.is_ascii_whitespace()) {
            at += 1;
        }
        if start == at {
            bail!("header cut short");
        }
        fields.push(std::str::from_utf8(&bytes[start..at])?.to_string());
    }
    let (w, h, max): (usize, usize, usize) = (fields[1].parse()?, fields[2].parse()?, fields[3].parse()?);
    if fields[0] != "P5" || max != 255 {
        bail!("magic {} and maximum {max} (want P5 and 255)", fields[0]);
    }
    let data = bytes.get(at + 1..at + 1 + w * h).context("pixels cut short")?;
    Ok((data.to_vec(), w, h))
}

/// A depth map as a NumPy `.npy` file: float32, little-endian, shape (rows, columns).
pub fn npy_f32(map: &DepthMap) -> Vec<u8> {
    let dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, {}), }}", map.height, map.width);
    // Magic (6), version (2), header length (2), then the header padded to 64 bytes.
    let unpadded = 10 + dict.len() + 1;
    let pad = unpadded.next_multiple_of(64) - unpadded;
    let header = format!("{dict}{}\n", " ".repeat(pad));
    let mut out = Vec::with_capacity(10 + header.len() + map.data.len() * 4);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in &map.data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// Reads a `.npy` file of 2-D little-endian float32 (what [`npy_f32`] writes, or numpy's
/// `np.save` of such an array).
pub fn read_npy_f32(path: &Path) -> Result<DepthMap> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    parse_npy(&bytes).with_context(|| format!("{}: not a 2-D little-endian float32 .npy file", path.display()))
}

fn parse_npy(bytes: &[u8]) -> Result<DepthMap> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        bail!("no NumPy magic");
    }
    let (len, start) = match bytes[6] {
        1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12),
        v => bail!("format version {v}"),
    };
    let header = std::str::from_utf8(bytes.get(start..start + len).context("header cut short")?)?;
    if !header.contains("'descr': '<f4'") || !header.contains("'fortran_order': False") {
        bail!("header {header:?} (want descr '<f4', fortran_order False)");
    }
    let shape = header.split("'shape': (").nth(1).and_then(|s| s.split(')').next()).context("no shape")?;
    let dims: Vec<usize> =
        shape.split(',').map(str::trim).filter(|s| !s.is_empty()).map(str::parse).collect::<Result<_, _>>()?;
    let [height, width] = dims[..] else { bail!("shape ({shape}) is not 2-D") };
    let data = bytes.get(start + len..).context("no data")?;
    if data.len() != width * height * 4 {
        bail!("{} data bytes for shape ({height}, {width})", data.len());
    }
    let data = data.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    Ok(DepthMap { width, height, data })
}

/// Reads a tape's lines; errors name the file and line.
pub fn read_tape(run_dir: &Path) -> Result<(PathBuf, Vec<Line>)> {
    let dir = run_dir.join(DIR);
    let path = dir.join(FILE);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}: was the flight recorded with --record-frames?", path.display()))?;
    let mut lines = Vec::new();
    for (k, l) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let line: Line =
            serde_json::from_str(l).with_context(|| format!("{}:{}: not a tape line", path.display(), k + 1))?;
        lines.push(line);
    }
    if !matches!(lines.first(), Some(Line::Start(_))) {
        bail!("{}: the first line is not the tape's start line", path.display());
    }
    Ok((dir, lines))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_round_trips_and_keeps_numpy_alignment() {
        let map = DepthMap { width: 3, height: 2, data: vec![0.0, 1.5, -2.0, f32::MAX, 1e-30, 7.0] };
        let bytes = npy_f32(&map);
        let header_len = usize::from(u16::from_le_bytes([bytes[8], bytes[9]]));
        assert_eq!((10 + header_len) % 64, 0, "numpy wants the data 64-byte aligned");
        assert_eq!(bytes[10 + header_len - 1], b'\n');
        assert_eq!(parse_npy(&bytes).expect("parse"), map);
    }

    #[test]
    fn npy_refuses_other_types_with_the_reason() {
        let mut bytes = npy_f32(&DepthMap { width: 1, height: 1, data: vec![1.0] });
        let at = bytes.windows(3).position(|w| w == b"<f4").expect("descr in the header");
        bytes[at + 2] = b'8';
        let e = parse_npy(&bytes).expect_err("f8 refused");
        assert!(e.to_string().contains("<f4"), "{e}");
        assert!(parse_npy(b"not numpy").is_err());
    }

    #[test]
    fn pgm_round_trips() {
        let mut bytes = b"P5\n3 2\n255\n".to_vec();
        bytes.extend_from_slice(&[1, 2, 3, 4, 5, 6]);
        assert_eq!(parse_pgm(&bytes).expect("parse"), (vec![1, 2, 3, 4, 5, 6], 3, 2));
        assert!(parse_pgm(b"P5\n3 2\n255\n\x01").is_err(), "cut short");
    }

    #[test]
    fn lines_round_trip_through_json() {
        let line = Line::Frame(FrameLine {
            t: 1.25,
            frame: 7,
            vehicle: VehicleState { armed: true, offboard: true, landed: false, altitude_m: 1.1, pose: None },
            tilt: [0.01, -0.02],
            read: true,
            image: Some(image_name(7)),
            tags: vec![Detection {
                id: 3,
                corners_px: [[1.0, 2.0]; 4],
                centre_px: [1.0, 2.0],
                decision_margin: 80.0,
                hamming: 0,
            }],
            depth_frame: Some(4),
            decision: Decision {
                state: "TRACK".into(),
                gate: Some(0),
                target_id: Some(3),
                side: "LEFT".into(),
                locked: true,
                command: Some([0.1, 0.2, 0.0, 0.3]),
            },
        });
        let text = serde_json::to_string(&line).expect("json");
        assert_eq!(serde_json::from_str::<Line>(&text).expect("back"), line);
        for c in [OperatorCommand::Arm, OperatorCommand::Kill] {
            assert_eq!(command_of(command_name(c)), Some(c));
        }
    }

    #[test]
    fn decisions_compare_commands_with_a_tolerance() {
        let a = Decision {
            state: "TRACK".into(),
            gate: Some(0),
            target_id: Some(3),
            side: "NONE".into(),
            locked: false,
            command: Some([0.1, 0.0, 0.0, 0.0]),
        };
        let mut b = a.clone();
        b.command = Some([0.1 + 1e-12, 0.0, 0.0, 0.0]);
        assert!(a.same_as(&b));
        b.side = "LEFT".into();
        assert!(!a.same_as(&b));
        assert!(a.to_string().contains("TRACK gate 1, depth NONE, UNLOCK, cmd (+0.100"), "{a}");
    }
}
