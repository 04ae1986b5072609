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
    /// Smallest distance to any mover at each instant, m (infinite without movers).
    pub min_mover_clearance_m: f64,
    /// How long a mover was in the camera's view within 3 m before the closest approach, s.
    pub mover_in_view_s: f64,
    /// Gaps between the setpoints the simulated PX4 received in OFFBOARD, s.
    pub setpoint_gaps_s: Vec<f64>,
}

/// How a flight ended.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Summary {
    /// completed, collision, belief mismatch, lost target, aborted, stopped, failsafe,
    /// gate blocked (a mover stood in an opening longer than the mission waits; it
    /// landed), arming failed, timeout.
    pub outcome: String,
    pub detail: String,
    /// Gates flown through their opening, by simulator ground truth (any order).
    pub gates_passed: usize,
    pub gates_total: usize,
    /// Gates flown through their openings in the plan's order, by simulator ground truth:
    /// what a completed flight must show.
    #[serde(default)]
    pub gates_in_order: usize,
    /// Gates the flight software believes it flew through (each pass's forward leg run to
    /// its end).
    #[serde(default)]
    pub gates_believed: usize,
    /// Who judged the outcome: "truth" (a simulator watched the flight) or "flight
    /// software" (a real flight, where nothing else knows).
    #[serde(default)]
    pub judged_by: String,
    /// The flight software that flew it: commit, profile, target CPU ([`crate::BUILD`]).
    #[serde(default)]
    pub build: String,
    pub gate_crossings: Vec<GateCrossing>,
    pub collisions: Vec<Collision>,
    pub min_obstacle_clearance_m: Option<f64>,
    /// Smallest distance between the vehicle's collision sphere and a mover (a person or a
    /// moving cylinder) where it truly was at that instant, m; none without movers.
    #[serde(default)]
    pub min_mover_clearance_m: Option<f64>,
    /// How long a mover was in the forward camera's view, within 3 m, before the vehicle's
    /// closest approach to one, s (simulator's truth): under a second, no camera rule could
    /// have seen it coming.
    #[serde(default)]
    pub mover_in_view_s: Option<f64>,
    /// Time the mission spent yielding to a moving obstacle (held for it to pass, or
    /// waiting for a gate's opening to clear), s.
    #[serde(default)]
    pub yield_time_s: f64,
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
    /// What made the depth maps (a network and its file, or the simulator's source).
    #[serde(default)]
    pub depth_source: String,
    /// The depth network's inference time per map, median, ms (lockstep with a network).
    #[serde(default)]
    pub depth_inference_ms_p50: Option<f64>,
    /// Avoidance manoeuvres begun, and those begun with no cylinder near ahead by the
    /// simulator's truth (lockstep only).
    #[serde(default)]
    pub avoidance_manoeuvres: Option<u64>,
    #[serde(default)]
    pub false_manoeuvres: Option<u64>,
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
        let (outcome, detail) = classify(m, truth, f.gates_total);
        let crossings = truth.map_or(&[][..], |t| &t.crossings[..]);
        Summary {
            outcome,
            detail,
            gates_passed: gates_passed(crossings, f.gates_total),
            gates_total: f.gates_total,
            gates_in_order: gates_in_order(crossings, f.gates_total),
            gates_believed: m.gates_believed,
            judged_by: if truth.is_some() { "truth" } else { "flight software" }.into(),
            build: crate::BUILD.into(),
            gate_crossings: crossings.to_vec(),
            collisions: collisions.to_vec(),
            min_obstacle_clearance_m: truth.map(|t| t.min_obstacle_clearance_m).filter(|c| c.is_finite()),
            min_mover_clearance_m: truth.map(|t| t.min_mover_clearance_m).filter(|c| c.is_finite()),
            mover_in_view_s: truth.filter(|t| t.min_mover_clearance_m.is_finite()).map(|t| t.mover_in_view_s),
            yield_time_s: m.yield_time_s,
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
            depth_source: String::new(),
            depth_inference_ms_p50: None,
            avoidance_manoeuvres: None,
            false_manoeuvres: None,
        }
    }

    pub fn text(&self) -> String {
        let clearance = self.min_obstacle_clearance_m.map_or("n/a".to_string(), |c| format!("{c:.2} m"));
        let failsafes = if self.failsafes.is_empty() {
            String::new()
        } else {
            format!("\nfailsafes: {}", self.failsafes.join(", "))
        };
        let depth = match (self.depth_source.as_str(), self.depth_inference_ms_p50) {
            ("", _) => String::new(),
            (source, Some(ms)) => format!(" from {source}, inference p50 {ms:.1} ms"),
            (source, None) => format!(" from {source}"),
        };
        let gates = if self.judged_by == "truth" {
            format!(
                "gates passed: {}/{} in order through their openings (simulator's truth; the flight software believes {})",
                self.gates_in_order, self.gates_total, self.gates_believed
            )
        } else {
            format!(
                "gates flown: {}/{} (the flight software's belief: no simulator watched)",
                self.gates_believed, self.gates_total
            )
        };
        format!(
            "outcome: {} ({})\n{gates}\ncollisions: {}\nminimum obstacle clearance: {clearance}\nflight time: {:.1} s\nframe-to-setpoint latency: p50 {:.1} ms, p99 {:.1} ms\ndepth rate: {:.1} Hz{depth}{failsafes}\n{} frames, {:.1} s simulated in {:.1} s wall ({:.2}x real time, {})\nflown by: {}",
            self.outcome,
            self.detail,
            self.collisions.len(),
            self.flight_time_s,
            self.latency_ms_p50,
            self.latency_ms_p99,
            self.depth_rate_hz,
            self.frames,
            self.sim_time_s,
            self.wall_time_s,
            self.real_time_factor,
            self.mode,
            self.build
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

/// Outcome words from what happened. With a simulator watching, the referee is its truth:
/// a collision first, then the time limit, then any disagreement between the gates the
/// flight software believes it flew and those the simulator saw it fly through their
/// openings in order (`belief mismatch`: a completion claimed without the gates, or a gate
/// flown that the mission does not know of), then the mission's own outcome. A real flight
/// has only the mission's belief.
pub fn classify(m: &Measured, truth: Option<&Truth>, gates_total: usize) -> (String, String) {
    if let Some(c) = truth.and_then(|t| t.collisions.first()) {
        return ("collision".into(), format!("hit {} at {:.1} s", c.what, c.time_s));
    }
    let state = &m.state;
    if m.timed_out {
        return ("timeout".into(), format!("time limit reached; mission in `{}`", state.name()));
    }
    if let Some(t) = truth {
        let seen = gates_in_order(&t.crossings, gates_total);
        if seen != m.gates_believed {
            let claim = match state {
                MissionState::Done { outcome: Outcome::Completed } => "ended `completed`",
                _ => "ended",
            };
            return (
                "belief mismatch".into(),
                format!(
                    "the flight software {claim} believing it flew {} of {gates_total} gates; the simulator saw {seen} flown through their openings in order",
                    m.gates_believed
                ),
            );
        }
    }
    match state {
        MissionState::Done { outcome } => match outcome {
            Outcome::Completed => ("completed".into(), "all gates flown, landed".into()),
            Outcome::LostTarget(r) => ("lost target".into(), r.clone()),
            Outcome::Failsafe(r) => ("failsafe".into(), r.clone()),
            Outcome::Aborted => ("aborted".into(), "aborted by the operator".into()),
            Outcome::LandedOnRequest => ("aborted".into(), "landed on request".into()),
            Outcome::Stopped(r) => ("stopped".into(), r.clone()),
            Outcome::ArmingFailed(r) => ("arming failed".into(), r.clone()),
            Outcome::Killed => ("aborted".into(), "killed by the operator (force disarm)".into()),
            Outcome::GateBlocked(r) => ("gate blocked".into(), r.clone()),
        },
        MissionState::Land { outcome: Outcome::Failsafe(r) | Outcome::LostTarget(r) } => {
            ("failsafe".into(), format!("{r} (still landing)"))
        }
        other => ("stopped".into(), format!("mission in `{}`", other.name())),
    }
}

/// Gates flown through their openings in the plan's order: gate k counts once the vehicle
/// has gone through gate k's opening after gate k - 1's (going through a later gate first,
/// or around one, counts nothing for it).
pub fn gates_in_order(crossings: &[GateCrossing], n: usize) -> usize {
    let mut sorted: Vec<&GateCrossing> = crossings.iter().collect();
    sorted.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    let mut next = 0;
    for c in sorted {
        if next < n && c.gate == next && c.through_opening {
            next += 1;
        }
    }
    next
}

#[cfg(test)]
mod tests {
    use super::*;

    fn measured(state: MissionState, timed_out: bool, gates_believed: usize) -> Measured {
        Measured {
            state,
            timed_out,
            takeoff_s: None,
            landed_s: None,
            end_s: 0.0,
            frames: 0,
            depth_results: 0,
            failsafes: Vec::new(),
            gates_believed,
            yield_time_s: 0.0,
        }
    }

    fn through(gate: usize, time_s: f64, through_opening: bool) -> GateCrossing {
        GateCrossing { gate, time_s, through_opening, u_m: 0.0, height_m: 1.0 }
    }

    fn truth(crossings: Vec<GateCrossing>, collisions: Vec<Collision>) -> Truth {
        Truth { crossings, collisions, ..Truth::default() }
    }

    const DONE: MissionState = MissionState::Done { outcome: Outcome::Completed };

    #[test]
    fn percentile_is_nearest_rank() {
        assert_eq!(percentile(&[5.0, 1.0, 3.0, 2.0, 4.0], 50.0), 3.0);
    }

    #[test]
    fn a_collision_outranks_every_other_outcome() {
        let c = Collision { time_s: 1.0, what: "obstacle 0".into(), position_m: [0.0; 3] };
        let t = truth(vec![through(0, 1.0, true)], vec![c]);
        assert_eq!(classify(&measured(DONE, true, 1), Some(&t), 1).0, "collision");
    }

    #[test]
    fn the_time_limit_outranks_the_abort_it_caused() {
        let m = measured(MissionState::Done { outcome: Outcome::Aborted }, true, 0);
        assert_eq!(classify(&m, Some(&Truth::default()), 2).0, "timeout");
    }

    #[test]
    fn a_search_that_found_nothing_is_a_lost_target() {
        let s = MissionState::Done { outcome: Outcome::LostTarget("tag 1 not found after a full turn".into()) };
        let t = truth(vec![through(0, 3.0, true)], vec![]);
        assert_eq!(classify(&measured(s, false, 1), Some(&t), 2).0, "lost target");
    }

    #[test]
    fn completed_only_when_the_truth_saw_every_opening_in_order() {
        let both = truth(vec![through(0, 3.0, true), through(1, 9.0, true)], vec![]);
        assert_eq!(classify(&measured(DONE, false, 2), Some(&both), 2).0, "completed");
        // Around gate 2 instead of through it: the mission's completion is not believed.
        let around = truth(vec![through(0, 3.0, true), through(1, 9.0, false)], vec![]);
        let (outcome, detail) = classify(&measured(DONE, false, 2), Some(&around), 2);
        assert_eq!(outcome, "belief mismatch");
        assert!(
            detail.contains("ended `completed` believing it flew 2 of 2 gates") && detail.contains("saw 1"),
            "{detail}"
        );
        // Through gate 2 first, then gate 1: one in order.
        let backwards = truth(vec![through(1, 3.0, true), through(0, 9.0, true)], vec![]);
        assert_eq!(gates_in_order(&backwards.crossings, 2), 1);
        assert_eq!(classify(&measured(DONE, false, 2), Some(&backwards), 2).0, "belief mismatch");
        // A gate flown through that the mission does not know of is a mismatch too.
        let lost = MissionState::Done { outcome: Outcome::LostTarget("tag 1 not found".into()) };
        assert_eq!(classify(&measured(lost, false, 0), Some(&both), 2).0, "belief mismatch");
    }

    #[test]
    fn a_real_flight_has_only_the_missions_word() {
        assert_eq!(classify(&measured(DONE, false, 2), None, 2).0, "completed");
    }
}
