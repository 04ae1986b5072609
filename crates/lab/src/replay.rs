//! `air replay`: a recorded flight's frames, depth maps and vehicle states fed back through
//! detection, avoidance's mask and decision, and the supervised mission, with the recorded
//! config or another one; it reports the frames whose decision differs from the recorded
//! one. A detector setting or an avoidance threshold can so be tried on a real flight's
//! images without flying.
//!
//! The flight loops write the tape (see [`flight::tape`]) when asked (`--record-frames`): every
//! supervisor input in order (operator commands, time ticks with what the loop observed,
//! control steps with the vehicle state and attitude PX4 had reported), the grey image of
//! every step that looked at its pixels, and each depth map a decision used. Replay calls
//! the same functions in the same order, so with the flight's own config it reproduces
//! every decision exactly; what it cannot replay is the world's answer: the vehicle states
//! are the recorded ones, so a changed decision is shown at the frame where it first
//! differs, and later frames are what the new settings would have decided on the old
//! flight's images.
//!
//! The depth maps are the network's recorded output; replay cuts them with the new
//! `[avoidance]` mask and decision settings and the gate plane of the replayed detections.
//! A depth map that a flight refused (NaN or infinite values) never reached a decision and
//! is not on the tape.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result, bail};

use common::avoidance::Region;
use common::config::Config;
use common::supervisor::SupervisorParams;
use vision::depth::DepthMap;
use vision::obstacles::ObstacleDetector;

use flight::control::{self, GrayView, Perception};
use flight::tape::{self, Decision, FrameLine, Line};

/// A frame whose decision changed.
#[derive(Debug, Clone, PartialEq)]
pub struct Difference {
    pub frame: u64,
    /// Seconds since the supervisor started.
    pub t: f64,
    pub recorded: Decision,
    pub replayed: Decision,
}

/// What a replay went through.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReplayReport {
    /// Control steps replayed.
    pub frames: u64,
    /// Steps whose image was dropped while recording (their recorded detections were used).
    pub images_missing: u64,
    /// Depth maps cut again.
    pub depth_maps: u64,
    /// Steps whose detections differ from the recorded ones (same ids and corners within
    /// 1e-6 px count as equal).
    pub detections_changed: u64,
    /// Lines the flight's tape dropped while its disk was behind (then the comparison is
    /// incomplete); `None` when the tape has no end line (the flight was cut short).
    pub lines_lost: Option<u64>,
    pub differences: Vec<Difference>,
}

/// Replays the tape of `run_dir` under `config`; `on_difference` sees each changed frame
/// as it is found.
pub fn replay(run_dir: &Path, config: &Config, mut on_difference: impl FnMut(&Difference)) -> Result<ReplayReport> {
    let (dir, lines) = tape::read_tape(run_dir)?;
    let Some(Line::Start(header)) = lines.first() else { bail!("{}: no start line", dir.display()) };
    let params = SupervisorParams {
        runtime: config.runtime.clone(),
        autostart: header.autostart,
        max_time_s: header.max_time_s,
        depth_expected: header.depth_expected,
    };
    let mut sup = control::supervised_mission(config, &header.intrinsics, params, header.avoidance, header.start_s)?;
    let mut perception = Perception::new(config, header.intrinsics.clone())?;
    let obstacles = ObstacleDetector::for_avoidance(&config.avoidance, &header.intrinsics);
    let (width, height) = (header.intrinsics.width as usize, header.intrinsics.height as usize);
    // Where the tracked tag was at each frame (the depth job's gate plane), and the depth
    // map the next step decides with.
    let mut gates: BTreeMap<u64, Option<Region>> = BTreeMap::new();
    let mut depth: Option<(u64, f64, DepthMap)> = None;
    let mut report = ReplayReport::default();
    for (k, line) in lines.iter().enumerate().skip(1) {
        let at = || format!("{}:{}", dir.join(tape::FILE).display(), k + 1);
        match line {
            Line::Start(_) => bail!("{}: a second start line", at()),
            Line::End { lines_dropped } => report.lines_lost = Some(*lines_dropped),
            Line::Command { t, command, heard } => {
                let cmd =
                    tape::command_of(command).with_context(|| format!("{}: unknown command {command:?}", at()))?;
                let _ = sup.command(*t, cmd, *heard);
            }
            Line::WorkerFailed { t, report: text, vehicle } => {
                let _ = sup.worker_failed(*t, text, *vehicle);
            }
            Line::Tick { t, seen } => {
                let _ = sup.tick(*t, seen);
            }
            Line::Depth { frame, t, file } => {
                let map = tape::read_npy_f32(&dir.join(file)).with_context(at)?;
                depth = Some((*frame, *t, map));
            }
            Line::Frame(f) => {
                // Taken as the loops take it: before the step, from the last one.
                gates.insert(f.frame, perception.gate_region(width, height));
                let obstacle = match (f.depth_frame, depth.take()) {
                    (None, _) => None,
                    (Some(want), Some((seq, t, map))) if want == seq => {
                        report.depth_maps += 1;
                        let gate = gates.get(&seq).copied().flatten();
                        // The tape holds maps as the mask saw them (already calibrated on
                        // the floor when the flight was).
                        obstacles.report_toward(&map, t, gate).ok()
                    }
                    (Some(want), _) => {
                        bail!("{}: frame {} decided with depth of frame {want}, not on the tape", at(), f.frame)
                    }
                };
                let (decision, changed_tags) =
                    step(&dir, f, &mut sup, &mut perception, obstacle.as_ref(), &mut report)?;
                report.frames += 1;
                report.detections_changed += u64::from(changed_tags);
                // Older gates are no longer asked for: depth results come within seconds.
                while gates.len() > 600 {
                    gates.pop_first();
                }
                if !decision.same_as(&f.decision) {
                    let d = Difference {
                        frame: f.frame,
                        t: f.t - header.start_s,
                        recorded: f.decision.clone(),
                        replayed: decision,
                    };
                    on_difference(&d);
                    report.differences.push(d);
                }
            }
        }
    }
    Ok(report)
}

/// One recorded control step, again: its decision, and whether the detections changed.
fn step(
    dir: &Path,
    f: &FrameLine,
    sup: &mut common::supervisor::Supervisor,
    perception: &mut Perception,
    obstacle: Option<&common::avoidance::ObstacleReport>,
    report: &mut ReplayReport,
) -> Result<(Decision, bool)> {
    let link = (f.vehicle, f.tilt());
    let recorded = f.tags.clone();
    let step = match (&f.image, f.read) {
        (_, false) => control::step(sup, perception, f.t, None, link, obstacle),
        (Some(name), true) => {
            let (pixels, width, height) = tape::read_gray(&dir.join(name))?;
            let mut view = GrayView { data: &pixels, width, height };
            control::step(sup, perception, f.t, Some(&mut view), link, obstacle)
        }
        (None, true) => {
            report.images_missing += 1;
            control::step_detected(sup, perception, f.t, recorded.clone(), link, obstacle)
        }
    };
    let changed = step.detections.len() != recorded.len()
        || step.detections.iter().zip(&recorded).any(|(a, b)| {
            a.id != b.id
                || a.corners_px.iter().flatten().zip(b.corners_px.iter().flatten()).any(|(x, y)| (x - y).abs() > 1e-6)
        });
    let row = step.row(f.t - sup.start_s(), sup.mission(), obstacle, f.vehicle);
    Ok((Decision::of(&row), changed))
}
