//! The mission's state and the avoidance decision as the dialect's enums carry them, and
//! back to the names the rest of the project uses (`MissionState::name`).

use common::avoidance::ObstacleSide;
use common::mission::{MissionState, PassPhase};

use crate::dialect::ibvs_drone::{IbvsAvoidDecision as D, IbvsAvoidMode, IbvsAvoidMotion, IbvsMissionState as S};
use common::avoidance::Motion;

/// The dialect's code for a mission state.
pub fn state_code(s: &MissionState) -> S {
    match s {
        MissionState::Idle => S::IBVS_MISSION_STATE_IDLE,
        MissionState::Arming { .. } => S::IBVS_MISSION_STATE_ARMING,
        MissionState::Takeoff => S::IBVS_MISSION_STATE_TAKEOFF,
        MissionState::Search { .. } => S::IBVS_MISSION_STATE_SEARCH,
        MissionState::Track { .. } => S::IBVS_MISSION_STATE_TRACK,
        MissionState::Avoid { .. } => S::IBVS_MISSION_STATE_AVOID,
        MissionState::Pass { phase: PassPhase::Climb, .. } => S::IBVS_MISSION_STATE_PASS_CLIMB,
        MissionState::Pass { phase: PassPhase::Wait, .. } => S::IBVS_MISSION_STATE_PASS_WAIT,
        MissionState::Pass { phase: PassPhase::Forward, .. } => S::IBVS_MISSION_STATE_PASS_FORWARD,
        MissionState::Pass { phase: PassPhase::Descend, .. } => S::IBVS_MISSION_STATE_PASS_DESCEND,
        MissionState::Hold { .. } => S::IBVS_MISSION_STATE_HOLD,
        MissionState::Land { .. } => S::IBVS_MISSION_STATE_LAND,
        MissionState::Stopped { .. } => S::IBVS_MISSION_STATE_STOPPED,
        MissionState::Done { .. } => S::IBVS_MISSION_STATE_DONE,
    }
}

/// The name `MissionState::name` gives the same state.
pub fn state_name(s: S) -> &'static str {
    match s {
        S::IBVS_MISSION_STATE_IDLE => "idle",
        S::IBVS_MISSION_STATE_ARMING => "arming",
        S::IBVS_MISSION_STATE_TAKEOFF => "takeoff",
        S::IBVS_MISSION_STATE_SEARCH => "search",
        S::IBVS_MISSION_STATE_TRACK => "track",
        S::IBVS_MISSION_STATE_AVOID => "avoid",
        S::IBVS_MISSION_STATE_PASS_CLIMB => "pass-climb",
        S::IBVS_MISSION_STATE_PASS_WAIT => "pass-wait",
        S::IBVS_MISSION_STATE_PASS_FORWARD => "pass-forward",
        S::IBVS_MISSION_STATE_PASS_DESCEND => "pass-descend",
        S::IBVS_MISSION_STATE_HOLD => "hold",
        S::IBVS_MISSION_STATE_LAND => "land",
        S::IBVS_MISSION_STATE_STOPPED => "stopped",
        S::IBVS_MISSION_STATE_DONE => "done",
    }
}

/// Which avoidance rule acts, as the dialect carries it.
pub fn mode_code(watching: bool, yielding: bool, gate_wait: bool) -> IbvsAvoidMode {
    match (watching, yielding, gate_wait) {
        (_, _, true) => IbvsAvoidMode::IBVS_AVOID_MODE_GATE_WAIT,
        (_, true, _) => IbvsAvoidMode::IBVS_AVOID_MODE_YIELD,
        (true, ..) => IbvsAvoidMode::IBVS_AVOID_MODE_STATIC,
        _ => IbvsAvoidMode::IBVS_AVOID_MODE_STATIC_ONLY,
    }
}

/// "static", "YIELD", "GATE WAIT", "static only".
pub fn mode_name(m: IbvsAvoidMode) -> &'static str {
    match m {
        IbvsAvoidMode::IBVS_AVOID_MODE_STATIC => "static",
        IbvsAvoidMode::IBVS_AVOID_MODE_YIELD => "YIELD",
        IbvsAvoidMode::IBVS_AVOID_MODE_GATE_WAIT => "GATE WAIT",
        IbvsAvoidMode::IBVS_AVOID_MODE_STATIC_ONLY => "static only",
    }
}

/// The watch's verdict as the dialect carries it.
pub fn motion_code(m: Motion) -> IbvsAvoidMotion {
    match m {
        Motion::Unknown => IbvsAvoidMotion::IBVS_AVOID_MOTION_UNKNOWN,
        Motion::Still => IbvsAvoidMotion::IBVS_AVOID_MOTION_STILL,
        Motion::Crossing { .. } => IbvsAvoidMotion::IBVS_AVOID_MOTION_CROSSING,
        Motion::Approaching { .. } => IbvsAvoidMotion::IBVS_AVOID_MOTION_APPROACHING,
    }
}

/// "-", "still", "crossing", "approaching".
pub fn motion_name(m: IbvsAvoidMotion) -> &'static str {
    match m {
        IbvsAvoidMotion::IBVS_AVOID_MOTION_UNKNOWN => "-",
        IbvsAvoidMotion::IBVS_AVOID_MOTION_STILL => "still",
        IbvsAvoidMotion::IBVS_AVOID_MOTION_CROSSING => "crossing",
        IbvsAvoidMotion::IBVS_AVOID_MOTION_APPROACHING => "approaching",
    }
}

/// The dialect's code for a decision (`None`: no depth result yet).
pub fn decision_code(side: Option<ObstacleSide>) -> D {
    match side {
        None => D::IBVS_AVOID_DECISION_NONE,
        Some(ObstacleSide::Clear) => D::IBVS_AVOID_DECISION_CLEAR,
        Some(ObstacleSide::Left) => D::IBVS_AVOID_DECISION_LEFT,
        Some(ObstacleSide::Right) => D::IBVS_AVOID_DECISION_RIGHT,
        Some(ObstacleSide::Center) => D::IBVS_AVOID_DECISION_CENTER,
    }
}

/// "CLEAR", "LEFT", ... ("-" when none).
pub fn decision_name(d: D) -> &'static str {
    match d {
        D::IBVS_AVOID_DECISION_NONE => "-",
        D::IBVS_AVOID_DECISION_CLEAR => "CLEAR",
        D::IBVS_AVOID_DECISION_LEFT => "LEFT",
        D::IBVS_AVOID_DECISION_RIGHT => "RIGHT",
        D::IBVS_AVOID_DECISION_CENTER => "CENTER",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::mission::{Outcome, SearchHint, SearchPhase};

    #[test]
    fn names_match_the_mission_names() {
        let states = [
            MissionState::Idle,
            MissionState::Arming { since_s: 0.0 },
            MissionState::Takeoff,
            MissionState::Search { gate: 0, phase: SearchPhase::Hinted(SearchHint::Left), since_s: 0.0, progress: 0.0 },
            MissionState::Track { gate: 0, last_seen_s: 0.0 },
            MissionState::Pass { gate: 0, phase: PassPhase::Climb, since_s: 0.0, start_altitude_m: 0.0 },
            MissionState::Pass { gate: 0, phase: PassPhase::Wait, since_s: 0.0, start_altitude_m: 0.0 },
            MissionState::Pass { gate: 0, phase: PassPhase::Forward, since_s: 0.0, start_altitude_m: 0.0 },
            MissionState::Pass { gate: 0, phase: PassPhase::Descend, since_s: 0.0, start_altitude_m: 0.0 },
            MissionState::Hold { reason: "x".into() },
            MissionState::Land { outcome: Outcome::Aborted },
            MissionState::Stopped { reason: "x".into() },
            MissionState::Done { outcome: Outcome::Completed },
        ];
        for s in &states {
            assert_eq!(state_name(state_code(s)), s.name());
        }
        assert_eq!(decision_name(decision_code(Some(ObstacleSide::Left))), "LEFT");
        assert_eq!(decision_name(decision_code(None)), "-");
    }
}
