//! Flying a folder of cases (`air eval run`): one shard of it, in lockstep, one JSON line
//! per flight appended to the results file.
//!
//! A line holds only what the flight decided (no wall-clock figures), so the lines of any
//! sharding, sorted, are the lines of one unsharded run, byte for byte. The shard comes
//! from `--shard i/n`, or from the batch engine's environment with `--shards n` (or
//! nothing, under Slurm): `SLURM_ARRAY_TASK_ID` (minus `SLURM_ARRAY_TASK_MIN`) and
//! `SLURM_ARRAY_TASK_COUNT`, or `JOB_COMPLETION_INDEX` (a Kubernetes indexed Job).

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use common::config::Config;
use sim::arena::Arena;
use sim::faults::{Fault, FaultPlan};

use crate::eval::arenas::Case;
use crate::sim::lockstep::{SimOptions, run_lockstep};
use flight::summary::Summary;

/// Which part of the cases this process flies: those whose index `k` in name order has
/// `k % count == index`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> Result<Shard, String> {
        let bad = || format!("--shard `{s}`: expected i/n with 0 <= i < n, e.g. 0/4");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl Shard {
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// The shard from the flags and the batch engine's environment (`env` reads a
    /// variable), in that order of precedence.
    pub fn resolve(shard: Option<Shard>, shards: Option<usize>, env: impl Fn(&str) -> Option<String>) -> Result<Shard> {
        if let Some(s) = shard {
            return Ok(s);
        }
        let num = |name: &str| -> Result<Option<usize>> {
            env(name)
                .map(|v| v.trim().parse::<usize>().with_context(|| format!("{name} = `{v}` is not a number")))
                .transpose()
        };
        let index = match (num("SLURM_ARRAY_TASK_ID")?, num("JOB_COMPLETION_INDEX")?) {
            (Some(id), _) => Some(
                id.checked_sub(num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0))
                    .context("SLURM_ARRAY_TASK_ID below SLURM_ARRAY_TASK_MIN")?,
            ),
            (None, Some(k)) => Some(k),
            (None, None) => None,
        };
        let count = shards.or(num("SLURM_ARRAY_TASK_COUNT")?);
        match (index, count) {
            (None, None) => Ok(Shard::ALL),
            (Some(index), Some(count)) if index < count => Ok(Shard { index, count }),
            (Some(index), Some(count)) => {
                bail!("shard index {index} from the environment is not below the count {count}")
            }
            (Some(_), None) => bail!("the batch engine gives the shard index; give the count with --shards N"),
            (None, Some(_)) => bail!(
                "--shards N needs the index from SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX (or use --shard i/n)"
            ),
        }
    }
}

/// One flight, as a results line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResultLine {
    pub arena: String,
    pub seed: u64,
    /// "avoidance" or "ibvs-only".
    pub variant: String,
    /// The autopilot flew on its simulated GPS-denied estimate (`false`: on the true
    /// state; lines written before the estimator existed have none and were).
    #[serde(default)]
    pub estimator: bool,
    pub within_assumptions: bool,
    pub gates: usize,
    pub obstacles: usize,
    pub max_bearing_deg: f64,
    pub max_distance_m: f64,
    pub depth_rate_hz: f64,
    pub outcome: String,
    pub detail: String,
    /// Why it failed, in kind (empty when it completed).
    pub failure_cause: String,
    pub gates_passed: usize,
    pub gates_total: usize,
    /// Through their openings in the plan's order, by the simulator's truth.
    #[serde(default)]
    pub gates_in_order: usize,
    /// What the flight software believes it flew.
    #[serde(default)]
    pub gates_believed: usize,
    pub collisions: usize,
    pub min_obstacle_clearance_m: Option<f64>,
    pub flight_time_s: f64,
    pub sim_time_s: f64,
    pub frames: u64,
    pub failsafes: Vec<String>,
    pub run_dir: String,
    /// The fault injected (`KIND@T[+D]`, from `--fault-matrix`); absent without one.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub fault: String,
    /// The flight software that flew it (commit, profile, target CPU; `flight::BUILD`);
    /// empty in results written before it was recorded.
    #[serde(default)]
    pub build: String,
    /// The cases folder it was flown from (where `generation.toml` says how it was drawn).
    #[serde(default)]
    pub cases_dir: String,
    /// What made the depth maps: `oracle` (the simulator's MiDaS-like source) or the
    /// network's file name; empty in lines written before networks flew.
    #[serde(default)]
    pub depth: String,
    /// The network file's SHA-256 (hex, as `sha256sum` prints it), so that two models of
    /// the same name are told apart; absent for the oracle and in older lines.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub depth_sha256: String,
    /// The arena's texture family.
    #[serde(default)]
    pub texture: String,
    /// Avoidance manoeuvres begun, and those begun with no cylinder within 2 m ahead
    /// (simulator's truth).
    #[serde(default)]
    pub avoidance_manoeuvres: u64,
    #[serde(default)]
    pub false_manoeuvres: u64,
    /// The network's inference time per map, median, ms (none for the oracle).
    #[serde(default)]
    pub depth_inference_ms_p50: Option<f64>,
    /// The arena's moving obstacle (kind, speed, path), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mover: Option<crate::eval::movers::MoverCase>,
    /// Smallest distance to the mover at each instant (simulator's truth), m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_mover_clearance_m: Option<f64>,
    /// Time held for movers and blocked gates, s.
    #[serde(default)]
    pub yield_time_s: f64,
    /// How long the mover was in the camera's view within 3 m before the closest approach.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mover_in_view_s: Option<f64>,
}

impl ResultLine {
    /// Completed by the simulator's truth: every gate's opening flown in order, no
    /// collision, and the mission ended `completed` (the summary's outcome says all three).
    pub fn completed(&self) -> bool {
        self.outcome == "completed" && self.collisions == 0
    }
}

/// The cases of a folder made by `air eval gen`, in name order.
pub fn cases(dir: &Path) -> Result<Vec<(PathBuf, Case)>> {
    let mut out = Vec::new();
    let entries = std::fs::read_dir(dir).with_context(|| format!("cannot read the cases folder {}", dir.display()))?;
    for e in entries {
        let p = e?.path();
        let file = p.join("case.toml");
        if !file.exists() {
            continue;
        }
        let text = std::fs::read_to_string(&file).with_context(|| format!("cannot read {}", file.display()))?;
        let case: Case = toml::from_str(&text).with_context(|| format!("{}: not a case file", file.display()))?;
        out.push((p, case));
    }
    out.sort_by(|a, b| a.1.name.cmp(&b.1.name));
    if out.is_empty() {
        bail!("{}: no cases (make some with `air eval gen --out {}`)", dir.display(), dir.display());
    }
    Ok(out)
}

/// What a flight failed of, in kind, from its summary and its event log.
pub fn failure_cause(s: &Summary, events: &str) -> String {
    if s.outcome == "completed" && s.collisions.is_empty() {
        return String::new();
    }
    if let Some(c) = s.collisions.first() {
        let what = if c.what.starts_with("obstacle") {
            "a cylinder"
        } else if c.what.starts_with("mover") {
            if c.what.contains("person") { "a person (mover)" } else { "a moving cylinder" }
        } else if c.what.contains("gate") {
            "a gate's frame"
        } else {
            c.what.as_str()
        };
        return format!("collision with {what} {}", phase_at(events, c.time_s));
    }
    match s.outcome.as_str() {
        "lost target" if s.detail.contains("full turn") => {
            format!("tag not found by the search ({})", gate_of(events))
        }
        "lost target" => format!("search timed out ({})", gate_of(events)),
        "timeout" => format!("timeout ({})", gate_of(events)),
        "belief mismatch" => format!("belief mismatch: {}", s.detail),
        other => format!("{other}: {}", s.detail),
    }
}

/// The mission's phase at time `t_s`, from the events before it.
fn phase_at(events: &str, t_s: f64) -> &'static str {
    let mut phase = "before the first gate";
    for line in events.lines() {
        let mut parts = line.trim_start().splitn(2, char::is_whitespace);
        let (Some(t), Some(text)) = (parts.next().and_then(|t| t.parse::<f64>().ok()), parts.next()) else { continue };
        if t > t_s + 1e-6 {
            break;
        }
        let text = text.trim();
        phase = if text.starts_with("avoidance LOCKED") {
            "during an avoidance manoeuvre"
        } else if text.starts_with("avoidance UNLOCKED") || text.starts_with("search for") {
            "while searching"
        } else if text.starts_with("tracking") {
            "while servoing to a tag"
        } else if text.contains(": Climb") || text.contains(": Forward") || text.contains(": Descend") {
            "while passing a gate"
        } else {
            phase
        };
    }
    phase
}

/// "gate k" of the last search or track event.
fn gate_of(events: &str) -> String {
    events
        .lines()
        .rev()
        .find_map(|l| l.split_once("gate ").map(|(_, rest)| rest.split(':').next().unwrap_or("").to_string()))
        .map_or_else(|| "before the first gate".into(), |g| format!("gate {g}"))
}

/// How [`fly`] flies a case.
#[derive(Debug, Clone, Copy)]
pub struct FlyOptions<'a> {
    pub avoidance: bool,
    /// Avoid with the paper's static rule alone (the moving-obstacle rule off).
    pub static_rule: bool,
    /// Threads of the flight's pool.
    pub threads: usize,
    /// Draw the frames no decision reads too (see [`SimOptions::lazy_frames`]; the flight
    /// is the same).
    pub every_frame: bool,
    /// Keep the flight's replay/ folder (`SimOptions::record_frames`).
    pub record_frames: bool,
    /// Fly on the arena's estimator (`false`: on the true state).
    pub estimator: bool,
    /// A fault to inject.
    pub fault: Option<&'a Fault>,
    /// Fly on this depth network instead of the simulator's source.
    pub depth_model: Option<&'a vision::depth::DepthConfig>,
    /// The mask's raw threshold for it (`air depth-threshold`); `None`: the mission's.
    pub tau: Option<f32>,
    /// The network file's SHA-256 ([`model_sha256`]; empty for the oracle).
    pub depth_sha256: &'a str,
}

/// A model file's SHA-256 in hex, as `sha256sum` prints it.
pub fn model_sha256(path: &Path) -> Result<String> {
    use sha2::Digest;
    let bytes = std::fs::read(path).with_context(|| format!("cannot read the depth model {}", path.display()))?;
    Ok(sha2::Sha256::digest(&bytes).iter().map(|b| format!("{b:02x}")).collect())
}

/// Flies one case; `out_dir` gets its run folder.
pub fn fly(case_dir: &Path, case: &Case, how: FlyOptions, out_dir: &Path) -> Result<ResultLine> {
    let avoidance = how.avoidance;
    let read = |name: &str| {
        let p = case_dir.join(name);
        std::fs::read_to_string(&p).with_context(|| format!("cannot read {}", p.display())).map(|t| (t, p))
    };
    let (arena_text, arena_path) = read("arena.toml")?;
    let arena = Arena::from_toml_str(&arena_text, &arena_path.display().to_string())?;
    let (mission_text, mission_path) = read("mission.toml")?;
    let mut config = Config::from_toml_str(&mission_text, &mission_path.display().to_string())?;
    network_mask(&mut config, how.depth_model.is_some(), how.tau);
    config.avoidance.motion.enabled &= !how.static_rule;
    let variant = variant_name(avoidance, how.static_rule);
    let state = match (how.estimator, how.depth_model) {
        (true, None) => "",
        (false, None) => "-true-state",
        (true, Some(_)) => "-net",
        (false, Some(_)) => "-true-state-net",
    };
    let fault = how.fault.map(|f| f.to_string()).unwrap_or_default();
    let slug: String = fault.chars().map(|c| if c.is_ascii_alphanumeric() || c == '.' { c } else { '-' }).collect();
    let run_dir = out_dir.join(if slug.is_empty() {
        format!("{}-{variant}{state}", case.name)
    } else {
        format!("{}-{variant}{state}-{slug}", case.name)
    });
    let mut opts = SimOptions::new(arena, config, case.seed);
    opts.avoidance = avoidance;
    opts.max_time_s = 60.0 + 45.0 * case.gates as f64;
    opts.run_dir = Some(run_dir.clone());
    opts.depth_rate_hz = case.depth_rate_hz;
    opts.depth_latency_s = case.depth_latency_s;
    opts.wind_mean_m_s = case.wind_m_s;
    opts.gust_sigma_m_s = case.gust_sigma_m_s;
    opts.noise_sigma = case.noise_sigma;
    opts.estimator = how.estimator;
    opts.threads = how.threads;
    opts.lazy_frames = !how.every_frame;
    opts.record_frames = how.record_frames;
    opts.replace_run_dir = true;
    opts.faults = FaultPlan { faults: how.fault.into_iter().copied().collect() };
    opts.depth_model = how.depth_model.cloned();
    let texture = opts.arena.look.family.to_string();
    let s = run_lockstep(&opts, |_| {})?;
    let events = std::fs::read_to_string(run_dir.join("events.log")).unwrap_or_default();
    Ok(ResultLine {
        arena: case.name.clone(),
        seed: case.seed,
        variant: variant.into(),
        estimator: how.estimator,
        within_assumptions: case.within_assumptions,
        gates: case.gates,
        obstacles: case.obstacles,
        max_bearing_deg: case.max_bearing_deg,
        max_distance_m: case.max_distance_m,
        depth_rate_hz: case.depth_rate_hz,
        failure_cause: failure_cause(&s, &events),
        outcome: s.outcome,
        detail: s.detail,
        gates_passed: s.gates_passed,
        gates_total: s.gates_total,
        gates_in_order: s.gates_in_order,
        gates_believed: s.gates_believed,
        collisions: s.collisions.len(),
        min_obstacle_clearance_m: s.min_obstacle_clearance_m,
        flight_time_s: s.flight_time_s,
        sim_time_s: s.sim_time_s,
        frames: s.frames,
        failsafes: s.failsafes,
        run_dir: run_dir.display().to_string(),
        fault,
        build: s.build,
        cases_dir: case_dir.parent().map(|p| p.display().to_string()).unwrap_or_default(),
        depth: depth_name(how.depth_model),
        depth_sha256: how.depth_sha256.to_string(),
        texture,
        avoidance_manoeuvres: s.avoidance_manoeuvres.unwrap_or(0),
        false_manoeuvres: s.false_manoeuvres.unwrap_or(0),
        depth_inference_ms_p50: s.depth_inference_ms_p50,
        mover: case.mover.clone(),
        min_mover_clearance_m: s.min_mover_clearance_m,
        yield_time_s: s.yield_time_s,
        mover_in_view_s: s.mover_in_view_s,
    })
}

/// The mask for a flight on a network: calibrated on the floor (a network's scale and
/// shift change from frame to frame); `tau`, if given, is the threshold (in calibrated
/// units on a network).
pub fn network_mask(config: &mut Config, network: bool, tau: Option<f32>) {
    if network {
        config.avoidance.mask.floor_calibration = true;
    }
    if let Some(tau) = tau {
        config.avoidance.mask.threshold = common::avoidance::Threshold::Raw(tau);
    }
}

/// A results line's `depth`: `oracle`, or the network's file name.
pub fn depth_name(model: Option<&vision::depth::DepthConfig>) -> String {
    match model {
        None => "oracle".into(),
        Some(m) => m.model.file_name().map_or_else(|| m.model.display().to_string(), |n| n.to_string_lossy().into()),
    }
}

/// How a shard is flown.
#[derive(Debug, Clone)]
pub struct Batch {
    pub dir: PathBuf,
    pub shard: Shard,
    pub avoidance: bool,
    /// Fly on the arenas' estimators (`false`: on the true state).
    pub estimator: bool,
    pub out: PathBuf,
    /// Flights at once in this process.
    pub jobs: usize,
    /// Where the run folders go.
    pub runs_dir: PathBuf,
    /// Draw every frame, also those no decision reads.
    pub every_frame: bool,
    /// Keep each flight's replay/ folder.
    pub record_frames: bool,
    /// Each case is flown once per entry: `None` without a fault (the default, `[None]`),
    /// or with that fault (the fault matrix).
    pub scenarios: Vec<Option<Fault>>,
    /// Fly on this depth network instead of the simulator's source.
    pub depth_model: Option<vision::depth::DepthConfig>,
    /// The mask's raw threshold for it; `None`: each mission's.
    pub tau: Option<f32>,
    /// Avoid with the paper's static rule alone.
    pub static_rule: bool,
}

/// The results' name of what avoids: `avoidance` (the paper's rule and the moving-obstacle
/// rule), `static-rule` (the paper's alone), `ibvs-only`.
pub fn variant_name(avoidance: bool, static_rule: bool) -> &'static str {
    match (avoidance, static_rule) {
        (false, _) => "ibvs-only",
        (true, true) => "static-rule",
        (true, false) => "avoidance",
    }
}

/// The (arena, variant, estimator, fault, depth) flights already in a results file, so a rerun
/// resumes; a network is named by its file name and hash (a line without a hash is taken
/// for the file of that name).
fn done_in(out: &Path, sha256: &str) -> Vec<(String, String, bool, String, String)> {
    let text = std::fs::read_to_string(out).unwrap_or_default();
    text.lines()
        .filter_map(|l| serde_json::from_str::<ResultLine>(l).ok())
        .filter(|r| r.depth_sha256.is_empty() || r.depth_sha256 == sha256)
        .map(|r| (r.arena, r.variant, r.estimator, r.fault, if r.depth.is_empty() { "oracle".into() } else { r.depth }))
        .collect()
}

/// Flies the shard; returns (flown, completed). Progress on a terminal only.
pub fn run_batch(b: &Batch) -> Result<(usize, usize)> {
    let all = cases(&b.dir)?;
    let variant = variant_name(b.avoidance, b.static_rule);
    let sha256 = match &b.depth_model {
        Some(m) => model_sha256(&m.model)?,
        None => String::new(),
    };
    let done = done_in(&b.out, &sha256);
    let key = |c: &Case, f: &Option<Fault>| {
        let fault = f.map(|f| f.to_string()).unwrap_or_default();
        (c.name.clone(), variant.to_string(), b.estimator, fault, depth_name(b.depth_model.as_ref()))
    };
    let mine: Vec<(&(PathBuf, Case), Option<Fault>)> = all
        .iter()
        .enumerate()
        .filter(|(k, _)| k % b.shard.count == b.shard.index)
        .flat_map(|(_, c)| b.scenarios.iter().map(move |f| (c, *f)))
        .filter(|(c, f)| !done.contains(&key(&c.1, f)))
        .collect();
    if let Some(parent) = b.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| format!("cannot create {}", parent.display()))?;
    }
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&b.out)
        .with_context(|| format!("cannot open {} to append results", b.out.display()))?;
    let sink = Mutex::new(file);
    let (next, ok, finished) = (AtomicUsize::new(0), AtomicUsize::new(0), AtomicUsize::new(0));
    let errors = Mutex::new(Vec::new());
    let progress = Progress::new(mine.len());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = (cores / b.jobs.max(1)).max(1);
    std::thread::scope(|scope| {
        for j in 0..b.jobs.max(1) {
            let (mine, sink, next, ok, finished, errors, progress, sha256) =
                (&mine, &sink, &next, &ok, &finished, &errors, &progress, &sha256);
            let spawned = std::thread::Builder::new().name(format!("eval-{j}")).spawn_scoped(scope, move || {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(((dir, case), fault)) = mine.get(k) else { break };
                    let how = FlyOptions {
                        avoidance: b.avoidance,
                        static_rule: b.static_rule,
                        threads,
                        every_frame: b.every_frame,
                        record_frames: b.record_frames,
                        estimator: b.estimator,
                        fault: fault.as_ref(),
                        depth_model: b.depth_model.as_ref(),
                        tau: b.tau,
                        depth_sha256: sha256,
                    };
                    match fly(dir, case, how, &b.runs_dir) {
                        Ok(line) => {
                            if line.completed() {
                                ok.fetch_add(1, Ordering::Relaxed);
                            }
                            let text = serde_json::to_string(&line).unwrap_or_default();
                            let mut f = sink.lock().unwrap_or_else(|e| e.into_inner());
                            if let Err(e) = writeln!(f, "{text}").and_then(|()| f.flush()) {
                                errors
                                    .lock()
                                    .unwrap_or_else(|e| e.into_inner())
                                    .push(format!("{}: {e}", b.out.display()));
                            }
                        }
                        Err(e) => {
                            errors.lock().unwrap_or_else(|e| e.into_inner()).push(format!("{}: {e:#}", case.name))
                        }
                    }
                    let n = finished.fetch_add(1, Ordering::Relaxed) + 1;
                    progress.show(n, ok.load(Ordering::Relaxed));
                }
            });
            if let Err(e) = spawned {
                errors.lock().unwrap_or_else(|e| e.into_inner()).push(format!("cannot start eval-{j}: {e}"));
            }
        }
    });
    progress.end();
    let errors = errors.into_inner().unwrap_or_else(|e| e.into_inner());
    if !errors.is_empty() {
        bail!("{} flights failed to run:\n  {}", errors.len(), errors.join("\n  "));
    }
    Ok((mine.len(), ok.into_inner()))
}

/// A one-line progress display on a terminal (stderr), nothing when piped.
struct Progress {
    total: usize,
    start: Instant,
    on: bool,
}

impl Progress {
    fn new(total: usize) -> Progress {
        Progress { total, start: Instant::now(), on: std::io::stderr().is_terminal() }
    }

    fn show(&self, done: usize, ok: usize) {
        if !self.on {
            return;
        }
        let elapsed = self.start.elapsed().as_secs_f64();
        let eta = elapsed / done.max(1) as f64 * (self.total - done.min(self.total)) as f64;
        let width = 30;
        let filled = width * done / self.total.max(1);
        eprint!(
            "\r[{}{}] {done}/{} arenas, {ok} completed ({:.0} %), ETA {:.0} s  ",
            "#".repeat(filled),
            "-".repeat(width - filled),
            self.total,
            100.0 * ok as f64 / done.max(1) as f64,
            eta
        );
    }

    fn end(&self) {
        if self.on {
            eprintln!();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| vars.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string())
    }

    #[test]
    fn a_shard_parses() {
        assert_eq!("1/4".parse::<Shard>(), Ok(Shard { index: 1, count: 4 }));
    }

    #[test]
    fn a_shard_past_its_count_is_refused() {
        assert!("4/4".parse::<Shard>().is_err());
    }

    #[test]
    fn the_flag_wins_over_the_environment() {
        let s = Shard::resolve(Some(Shard { index: 2, count: 3 }), None, env(&[("SLURM_ARRAY_TASK_ID", "0")]));
        assert_eq!(s.expect("resolves"), Shard { index: 2, count: 3 });
    }

    #[test]
    fn a_slurm_array_gives_index_and_count() {
        let vars = [("SLURM_ARRAY_TASK_ID", "3"), ("SLURM_ARRAY_TASK_MIN", "1"), ("SLURM_ARRAY_TASK_COUNT", "4")];
        assert_eq!(Shard::resolve(None, None, env(&vars)).expect("resolves"), Shard { index: 2, count: 4 });
    }

    #[test]
    fn a_kubernetes_indexed_job_gives_the_index() {
        let s = Shard::resolve(None, Some(4), env(&[("JOB_COMPLETION_INDEX", "3")]));
        assert_eq!(s.expect("resolves"), Shard { index: 3, count: 4 });
    }

    #[test]
    fn an_index_without_a_count_says_how_to_give_it() {
        let e = Shard::resolve(None, None, env(&[("JOB_COMPLETION_INDEX", "3")])).expect_err("no count");
        assert!(e.to_string().contains("--shards N"), "{e}");
    }

    #[test]
    fn no_engine_means_all_cases() {
        assert_eq!(Shard::resolve(None, None, env(&[])).expect("resolves"), Shard::ALL);
    }

    #[test]
    fn collisions_are_told_apart_by_phase() {
        let events = "   10.000  tracking tag 4\n   12.000  avoidance LOCKED: TurnLeftThenForward\n";
        assert_eq!(phase_at(events, 13.0), "during an avoidance manoeuvre");
    }
}
