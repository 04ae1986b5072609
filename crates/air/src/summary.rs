//! How a flight ended, with the numbers a user wants to see: the same fields, meaning the
//! same thing, for `air run`, `air sim` in real time and `air sim --lockstep`.
//!
//! - *flight time*: from the autopilot's first report of being armed in the air to its first
//!   report of being landed after that (or to the end of the run);
//! - *frame-to-setpoint latency*: wall time from a frame being in the control loop's hands
//!   (its capture stamp in real time, the renderer's hand-over in lockstep) to its setpoint
//!   being handed to the PX4 link.

use serde::{Deserialize, Serialize};

use common::mission::{MissionState, Outcome};
use common::supervisor::Measured;
use common::truth::{Collision, GateCrossing};

/// What a simulator recorded: gate crossings, collisions, smallest obstacle clearance.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Truth {
    pub crossings: Vec<GateCrossing>,
    pub collisions: Vec<Collision>,
    pub min_obstacle_clearance_m: f64,
    /// Gaps between the setpoints the simulated PX4 received in OFFBOARD, s.
    pub setpoint_gaps_s: Vec<f64>,
}

/// How a flight ended.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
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
    /// The failsafes the supervisor raised, in order.
    #[serde(default)]
    pub failsafes: Vec<String>,
    /// Depth maps refused whole for NaN or infinite values (no decision taken from them).
    #[serde(default)]
    pub depth_maps_rejected: u64,
    /// The setpoint stream as the simulated PX4 received it in OFFBOARD: gap p99 and
    /// largest gap, ms (simulation only).
    #[serde(default)]
    pub px4_setpoint_gap_ms_p99: Option<f64>,
    #[serde(default)]
    pub px4_setpoint_gap_ms_max: Option<f64>,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    pub real_time_factor: f64,
    pub mode: String,
    pub seed: u64,
    pub run_dir: Option<String>,
}

/// What the loop measured besides the supervisor's record.
#[derive(Debug, Clone)]
pub struct LoopFigures<'a> {
    pub gates_total: usize,
    pub latencies_ms: &'a [f64],
    /// Seconds the run covered on its own clock (simulated in lockstep).
    pub run_time_s: f64,
    pub wall_time_s: f64,
    pub mode: &'a str,
    pub seed: u64,
    pub run_dir: Option<String>,
    pub depth_maps_rejected: u64,
}

impl Summary {
    /// The summary of a run, with the simulator's ground truth when there is one.
    pub fn new(m: &Measured, f: &LoopFigures, truth: Option<&Truth>) -> Summary {
        let collisions = truth.map_or(&[][..], |t| &t.collisions[..]);
        let (outcome, detail) = classify(collisions, &m.state, m.timed_out);
        let crossings = truth.map_or(&[][..], |t| &t.crossings[..]);
        Summary {
            outcome,
            detail,
            gates_passed: gates_passed(crossings, f.gates_total),
            gates_total: f.gates_total,
            gate_crossings: crossings.to_vec(),
            collisions: collisions.to_vec(),
            min_obstacle_clearance_m: truth.map(|t| t.min_obstacle_clearance_m).filter(|c| c.is_finite()),
            flight_time_s: m.flight_time_s(),
            latency_ms_p50: percentile(f.latencies_ms, 50.0),
            latency_ms_p99: percentile(f.latencies_ms, 99.0),
            depth_rate_hz: m.depth_results as f64 / f.run_time_s.max(1e-9),
            frames: m.frames,
            failsafes: m.failsafes.iter().map(|x| format!("{x:?}")).collect(),
            depth_maps_rejected: f.depth_maps_rejected,
            px4_setpoint_gap_ms_p99: truth
                .filter(|t| !t.setpoint_gaps_s.is_empty())
                .map(|t| percentile(&t.setpoint_gaps_s.iter().map(|g| g * 1000.0).collect::<Vec<_>>(), 99.0)),
            px4_setpoint_gap_ms_max: truth
                .and_then(|t| t.setpoint_gaps_s.iter().copied().reduce(f64::max))
                .map(|g| g * 1000.0),
            sim_time_s: f.run_time_s,
            wall_time_s: f.wall_time_s,
            real_time_factor: f.run_time_s / f.wall_time_s.max(1e-9),
            mode: f.mode.to_string(),
            seed: f.seed,
            run_dir: f.run_dir.clone(),
        }
    }

    pub fn text(&self) -> String {
        let clearance = self.min_obstacle_clearance_m.map_or("n/a".to_string(), |c| format!("{c:.2} m"));
        let failsafes = if self.failsafes.is_empty() {
            String::new()
        } else {
            format!("\nfailsafes: {}", self.failsafes.join(", "))
        };
        format!(
            "outcome: {} ({})\ngates passed: {}/{}\ncollisions: {}\nminimum obstacle clearance: {clearance}\nflight time: {:.1} s\nframe-to-setpoint latency: p50 {:.1} ms, p99 {:.1} ms\ndepth rate: {:.1} Hz{failsafes}\n{} frames, {:.1} s simulated in {:.1} s wall ({:.2}x real time, {})",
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

/// Outcome words from what happened: a collision first, then the time limit, then the
/// mission's own outcome.
pub fn classify(collisions: &[Collision], state: &MissionState, timed_out: bool) -> (String, String) {
    if let Some(c) = collisions.first() {
        return ("collision".into(), format!("hit {} at {:.1} s", c.what, c.time_s));
    }
    if timed_out {
        return ("timeout".into(), format!("time limit reached; mission in `{}`", state.name()));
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
        MissionState::Land { outcome: Outcome::Failsafe(r) } => ("failsafe".into(), format!("{r} (still landing)")),
        other => ("stopped".into(), format!("mission in `{}`", other.name())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_is_nearest_rank() {
        assert_eq!(percentile(&[5.0, 1.0, 3.0, 2.0, 4.0], 50.0), 3.0);
    }

    #[test]
    fn a_collision_outranks_every_other_outcome() {
        let c = Collision { time_s: 1.0, what: "obstacle 0".into(), position_m: [0.0; 3] };
        let done = MissionState::Done { outcome: Outcome::Completed };
        assert_eq!(classify(&[c], &done, true).0, "collision");
    }

    #[test]
    fn the_time_limit_outranks_the_abort_it_caused() {
        assert_eq!(classify(&[], &MissionState::Done { outcome: Outcome::Aborted }, true).0, "timeout");
    }

    #[test]
    fn a_search_that_found_nothing_is_a_lost_target() {
        let s = MissionState::Done { outcome: Outcome::Failsafe("tag 1 not found after a full turn".into()) };
        assert_eq!(classify(&[], &s, false).0, "lost target");
    }
}
