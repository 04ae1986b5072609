//! Flying the simulated mission: the lockstep form (simulated time, deterministic), and
//! the summary both forms end with.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use serde::Serialize;

use common::camera::CameraIntrinsics;
use common::config::Config;
use common::frames::BodyVelocitySetpoint;
use common::mission::{MissionState, OperatorCommand, Outcome, VehicleRequest};
use sim::arena::Arena;
use sim::lockstep::{Frame, Lockstep, LockstepOptions, SimCamera};
use sim::vehicle::{Collision, GateCrossing, Vehicle};

use crate::control::{ControlLoop, GrayView};
use crate::detect::DetectorConfig;
use crate::obstacles::ObstacleDetector;
use crate::px4_link::{LinkParams, Px4Link};
use crate::runlog::RunLog;
use crate::sim_depth::{MidasLike, MidasLikeParams};

/// Options of a simulated flight.
#[derive(Debug, Clone)]
pub struct SimOptions {
    pub seed: u64,
    pub arena: Arena,
    pub config: Config,
    pub avoidance: bool,
    /// Give up after this much simulated time, s.
    pub max_time_s: f64,
    pub run_dir: Option<PathBuf>,
    pub intrinsics: CameraIntrinsics,
    pub detector: DetectorConfig,
    pub camera_rate_hz: f64,
    pub depth_rate_hz: f64,
    /// Time from a frame to its depth result, s (the network runs in parallel).
    pub depth_latency_s: f64,
    /// Time from a frame to its setpoint, s (detection, IBVS, transport). Longer than a
    /// frame period, the next frame is rendered while this one is processed.
    pub processing_latency_s: f64,
    /// When the operator starts the mission, s after boot.
    pub start_at_s: f64,
}

impl SimOptions {
    pub fn new(arena: Arena, config: Config, seed: u64) -> SimOptions {
        SimOptions {
            seed,
            arena,
            config,
            avoidance: true,
            max_time_s: 240.0,
            run_dir: None,
            intrinsics: CameraIntrinsics::d435i_640x480(),
            detector: DetectorConfig { decimation: 2.0, ..DetectorConfig::default() },
            camera_rate_hz: 30.0,
            depth_rate_hz: 10.0,
            depth_latency_s: 0.1,
            processing_latency_s: 0.04,
            start_at_s: 3.0,
        }
    }
}

/// How a flight ended, with the numbers a user wants to see.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// completed, collision, lost target, aborted, stopped, failsafe, arming failed, timeout.
    pub outcome: String,
    pub detail: String,
    /// Gates flown through their opening, by simulator ground truth.
    pub gates_passed: usize,
    pub gates_total: usize,
    pub gate_crossings: Vec<GateCrossing>,
    pub collisions: Vec<Collision>,
    pub min_obstacle_clearance_m: Option<f64>,
    pub flight_time_s: f64,
    pub latency_ms_p50: f64,
    pub latency_ms_p99: f64,
    pub depth_rate_hz: f64,
    pub frames: u64,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    pub real_time_factor: f64,
    pub mode: String,
    pub seed: u64,
    pub run_dir: Option<String>,
}

impl Summary {
    pub fn text(&self) -> String {
        let clearance = self.min_obstacle_clearance_m.map_or("n/a".to_string(), |c| format!("{c:.2} m"));
        format!(
            "outcome: {} ({})\ngates passed: {}/{}\ncollisions: {}\nminimum obstacle clearance: {clearance}\nflight time: {:.1} s\nframe-to-setpoint latency: p50 {:.1} ms, p99 {:.1} ms\ndepth rate: {:.1} Hz\n{} frames, {:.1} s simulated in {:.1} s wall ({:.2}x real time, {})",
            self.outcome,
            self.detail,
            self.gates_passed,
            self.gates_total,
            self.collisions.len(),
            self.flight_time_s,
            self.latency_ms_p50,
            self.latency_ms_p99,
            self.depth_rate_hz,
            self.frames,
            self.sim_time_s,
            self.wall_time_s,
            self.real_time_factor,
            self.mode
        )
    }
}

/// What a flight loop measured, before simulator ground truth is added.
#[derive(Debug, Clone)]
pub struct Measured<'a> {
    pub state: &'a MissionState,
    pub timed_out: bool,
    pub gates_total: usize,
    pub takeoff_s: Option<f64>,
    pub landed_s: Option<f64>,
    /// When the loop ended, on the same clock as takeoff and landing.
    pub end_s: f64,
    pub latencies_ms: &'a [f64],
    pub depth_results: u64,
    pub frames: u64,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    pub mode: &'a str,
    pub seed: u64,
    pub run_dir: Option<String>,
}

impl Summary {
    /// The summary of what was measured; no ground truth yet (see [`Summary::with_truth`]).
    pub fn measured(m: &Measured) -> Summary {
        let (outcome, detail) = classify(&[], m.state, m.timed_out);
        Summary {
            outcome,
            detail,
            gates_passed: 0,
            gates_total: m.gates_total,
            gate_crossings: Vec::new(),
            collisions: Vec::new(),
            min_obstacle_clearance_m: None,
            flight_time_s: match (m.takeoff_s, m.landed_s) {
                (Some(a), Some(b)) => b - a,
                (Some(a), None) => m.end_s - a,
                _ => 0.0,
            },
            latency_ms_p50: percentile(m.latencies_ms, 50.0),
            latency_ms_p99: percentile(m.latencies_ms, 99.0),
            depth_rate_hz: m.depth_results as f64 / m.sim_time_s.max(1e-9),
            frames: m.frames,
            sim_time_s: m.sim_time_s,
            wall_time_s: m.wall_time_s,
            real_time_factor: m.sim_time_s / m.wall_time_s.max(1e-9),
            mode: m.mode.to_string(),
            seed: m.seed,
            run_dir: m.run_dir.clone(),
        }
    }

    /// Adds the simulator's ground truth and re-derives the outcome from it.
    pub fn with_truth(
        mut self,
        crossings: &[GateCrossing],
        collisions: &[Collision],
        clearance_m: f64,
        state: &MissionState,
        timed_out: bool,
    ) -> Summary {
        (self.outcome, self.detail) = classify(collisions, state, timed_out);
        self.gates_passed = gates_passed(crossings, self.gates_total);
        self.gate_crossings = crossings.to_vec();
        self.collisions = collisions.to_vec();
        self.min_obstacle_clearance_m = clearance_m.is_finite().then_some(clearance_m);
        self
    }
}

/// p-th percentile (0..=100) of samples, nearest rank.
pub fn percentile(samples: &[f64], p: f64) -> f64 {
    if samples.is_empty() {
        return 0.0;
    }
    let mut s = samples.to_vec();
    s.sort_by(f64::total_cmp);
    let rank = ((p / 100.0) * s.len() as f64).ceil().max(1.0) as usize;
    s[rank.min(s.len()) - 1]
}

/// Gates passed through their openings, each counted once.
pub fn gates_passed(crossings: &[GateCrossing], n: usize) -> usize {
    (0..n).filter(|g| crossings.iter().any(|c| c.gate == *g && c.through_opening)).count()
}

/// Outcome words from what happened.
pub fn classify(collisions: &[Collision], state: &MissionState, timed_out: bool) -> (String, String) {
    if let Some(c) = collisions.first() {
        return ("collision".into(), format!("hit {} at {:.1} s", c.what, c.time_s));
    }
    match state {
        MissionState::Done { outcome } => match outcome {
            Outcome::Completed => ("completed".into(), "all gates flown, landed".into()),
            Outcome::Failsafe(r) if r.contains("not found") => ("lost target".into(), r.clone()),
            Outcome::Failsafe(r) => ("failsafe".into(), r.clone()),
            Outcome::Aborted => ("aborted".into(), "aborted by the operator".into()),
            Outcome::LandedOnRequest => ("aborted".into(), "landed on request".into()),
            Outcome::Stopped(r) => ("stopped".into(), r.clone()),
            Outcome::ArmingFailed(r) => ("arming failed".into(), r.clone()),
            Outcome::Killed => ("aborted".into(), "killed by the operator (force disarm)".into()),
        },
        _ if timed_out => ("timeout".into(), format!("mission still in `{}`", state.name())),
        other => ("stopped".into(), format!("mission in `{}`", other.name())),
    }
}

/// What the lockstep camera renders from: the body pose and rates at the frame's time.
struct CaptureJob {
    position: nalgebra::Vector3<f64>,
    rpy: [f64; 3],
    rates: nalgebra::Vector3<f64>,
    time_s: f64,
    sequence: u64,
}

impl CaptureJob {
    /// The frame the camera on `vehicle` takes at `time_s`.
    fn of(vehicle: &Vehicle, time_s: f64, sequence: u64) -> CaptureJob {
        let (roll, pitch, yaw) = vehicle.euler();
        CaptureJob {
            position: vehicle.body.position,
            rpy: [roll, pitch, yaw],
            rates: vehicle.body.rates,
            time_s,
            sequence,
        }
    }

    fn capture(self, camera: &mut SimCamera) -> Frame {
        camera.capture_at(self.position, self.rpy, self.rates, self.time_s, self.sequence)
    }
}

/// Flies the simulation from `t` to `t + period` in ten steps, handing each queued
/// setpoint and request to the link in the step that reaches its departure time.
fn fly_frame(
    ls: &mut Lockstep,
    link: &mut Px4Link,
    outbox: &mut VecDeque<(f64, Option<BodyVelocitySetpoint>, Vec<VehicleRequest>)>,
    t: f64,
    period: f64,
) {
    let chunks = 10;
    for j in 1..=chunks {
        let target = t + period * j as f64 / chunks as f64;
        while outbox.front().is_some_and(|(at, _, _)| *at <= target + 1e-12) {
            let Some((_, setpoint, requests)) = outbox.pop_front() else { break };
            match setpoint {
                Some(sp) => link.set_command(ls.now_s(), sp),
                None => link.stop_stream(),
            }
            for r in &requests {
                link.request(*r);
            }
        }
        for m in ls.advance(target - ls.now_s()) {
            link.on_message(ls.now_s(), 1, &m);
        }
        for m in link.poll(ls.now_s()) {
            ls.send(m);
        }
    }
}

/// Flies the mission in simulated time. `progress` receives human-readable lines.
pub fn run_lockstep(opts: &SimOptions, mut progress: impl FnMut(&str)) -> Result<Summary> {
    let wall = Instant::now();
    let mut ls = Lockstep::new(opts.arena.clone(), LockstepOptions { seed: opts.seed, ..LockstepOptions::default() });
    let mut camera = SimCamera::new(opts.intrinsics.clone(), &opts.arena, opts.config.camera.mount(), opts.seed ^ 0xCA);
    let mut midas = MidasLike::new(MidasLikeParams::default(), opts.seed ^ 0xDE);
    let obstacles = ObstacleDetector { mask: opts.config.avoidance.mask, decision: opts.config.avoidance.decision };
    let mut link = Px4Link::new(LinkParams::default());
    let mut control = ControlLoop::new(&opts.config, opts.detector.clone(), opts.intrinsics.clone(), opts.avoidance)?;
    let mut log = match &opts.run_dir {
        Some(d) => Some(RunLog::create(d, &opts.config.to_toml())?),
        None => None,
    };
    let gates_total = opts.config.mission.gates.len();
    let period = 1.0 / opts.camera_rate_hz;
    let depth_every = (opts.camera_rate_hz / opts.depth_rate_hz).round().max(1.0) as u64;
    let mut pending_depth: Vec<(f64, common::avoidance::ObstacleReport)> = Vec::new();
    let mut latencies_ms = Vec::new();
    let (mut depth_results, mut frames) = (0u64, 0u64);
    let mut started = false;
    let mut takeoff_s: Option<f64> = None;
    let mut landed_s: Option<f64> = None;
    let mut crash_s: Option<f64> = None;
    let mut next_status_s = 0.0;
    let mut timed_out = false;

    // When the setpoint of frame k leaves after frame k + 1 is taken (latency longer than
    // a frame period), frame k + 1 does not depend on frame k's control step, and the two
    // run at once: the renderer on one thread, detection and the mission on this one. The
    // data flow is the same either way, so a seed still replays bit for bit.
    let overlap = opts.processing_latency_s >= period - 1e-9;
    // Setpoints and requests waiting for their departure time.
    let mut outbox: VecDeque<(f64, Option<BodyVelocitySetpoint>, Vec<VehicleRequest>)> = VecDeque::new();
    // The run's threads, one per core (at most four): the control step and the renderer's
    // bands are tasks of this pool, so a thread done with one takes the other's work and
    // no third thread competes for the cores.
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(4);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("lockstep-{i}"))
        .build()
        .map_err(|e| anyhow::anyhow!("cannot start the lockstep threads: {e}"))?;
    let mut frame = pool.install(|| CaptureJob::of(&ls.px4.vehicle, 0.0, 0).capture(&mut camera));

    loop {
        let t = frames as f64 * period;
        if t > opts.max_time_s {
            timed_out = true;
            break;
        }
        if !started && t >= opts.start_at_s {
            started = true;
            let r = control.mission.command(t, OperatorCommand::Start);
            progress(&format!(
                "[{t:7.2} s] start: {}",
                r.map_or_else(|e| format!("refused: {e}"), |_| "accepted".into())
            ));
        }
        // What the autopilot has reported by the time of this frame.
        let (vehicle, tilt) = (link.vehicle_state(), link.tilt());
        // Depth runs beside the control loop (its result arrives after its latency), then
        // detection and the mission.
        let mut perceive = |frame: &Frame| {
            if frames % depth_every == 0 {
                pending_depth.push((t + opts.depth_latency_s, obstacles.report(&midas.map(&frame.depth), t)));
            }
            let ready = pending_depth.iter().rposition(|(at, _)| *at <= t + 1e-9);
            let obstacle = ready.map(|i| {
                let r = pending_depth[i].1;
                pending_depth.drain(..=i);
                depth_results += 1;
                r
            });
            let t0 = Instant::now();
            let view = GrayView { data: &frame.gray, width: frame.rgb.width, height: frame.rgb.height };
            let step = control.step(t, view, vehicle, tilt, obstacle.as_ref());
            (step, t0.elapsed().as_secs_f64() * 1000.0, obstacle)
        };
        let (step, next_frame) = if overlap {
            fly_frame(&mut ls, &mut link, &mut outbox, t, period);
            let job = CaptureJob::of(&ls.px4.vehicle, t + period, frames + 1);
            pool.join(|| perceive(&frame), || job.capture(&mut camera))
        } else {
            let step = perceive(&frame);
            outbox.push_back((t + opts.processing_latency_s, step.0.output.setpoint, step.0.output.requests.clone()));
            fly_frame(&mut ls, &mut link, &mut outbox, t, period);
            let job = CaptureJob::of(&ls.px4.vehicle, t + period, frames + 1);
            (step, pool.install(|| job.capture(&mut camera)))
        };
        let (step, latency_ms, obstacle) = step;
        latencies_ms.push(latency_ms);
        if overlap {
            outbox.push_back((t + opts.processing_latency_s, step.output.setpoint, step.output.requests.clone()));
        }
        frame = next_frame;
        for ev in link.take_events() {
            if let Some(l) = log.as_mut() {
                l.event(t, &format!("link: {ev:?}"))?;
            }
        }

        let m = &control.mission;
        for e in &step.output.events {
            let line = format!("[{:7.2} s] {}", e.time_s, e.message);
            progress(&line);
            if let Some(l) = log.as_mut() {
                l.event(e.time_s, &e.message)?;
            }
        }
        let v = &ls.px4.vehicle;
        let (_, _, yaw) = v.euler();
        if !v.landed && takeoff_s.is_none() {
            takeoff_s = Some(t);
        }
        if takeoff_s.is_some()
            && v.landed
            && landed_s.is_none()
            && !matches!(m.state(), MissionState::Takeoff | MissionState::Arming { .. })
        {
            landed_s = Some(t);
        }
        if let Some(l) = log.as_mut() {
            let mut row = step.row(t, m, obstacle.as_ref(), link.vehicle_state());
            row.truth = Some([v.body.position.x, v.body.position.y, v.body.position.z, yaw]);
            l.row(&row)?;
        }
        if t >= next_status_s {
            next_status_s = t + 2.0;
            progress(&step.status(t, m));
        }
        frames += 1;
        if v.crashed && crash_s.is_none() {
            crash_s = Some(t);
            progress(&format!("[{t:7.2} s] collision: {:?}", v.collisions.first().map(|c| &c.what)));
        }
        if crash_s.is_some_and(|c| t - c > 1.0) || m.outcome().is_some() {
            break;
        }
    }

    let v = &ls.px4.vehicle;
    let sim_time = ls.now_s();
    let summary = Summary::measured(&Measured {
        state: control.mission.state(),
        timed_out,
        gates_total,
        takeoff_s,
        landed_s,
        end_s: sim_time,
        latencies_ms: &latencies_ms,
        depth_results,
        frames,
        sim_time_s: sim_time,
        wall_time_s: wall.elapsed().as_secs_f64(),
        mode: "lockstep",
        seed: opts.seed,
        run_dir: opts.run_dir.as_ref().map(|d| d.display().to_string()),
    })
    .with_truth(&v.crossings, &v.collisions, v.min_obstacle_clearance_m, control.mission.state(), timed_out);
    if let Some(l) = log.as_mut() {
        l.write_summary(&serde_json::to_string_pretty(&summary)?)?;
    }
    Ok(summary)
}
