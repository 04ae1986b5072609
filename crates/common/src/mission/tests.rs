//! Table-driven tests of every transition of the switching law.

use super::SafetyAction as Action;
use super::*;
use crate::avoidance::{MaskAnalysis, ObstacleReport, ObstacleSide, Scan, Watch};
use crate::ibvs::DesiredFeatures;

mod guard;
mod movers;
mod opening;
mod pass;
mod relocation;

fn gate(tag_id: u32, search: SearchHint) -> GatePlan {
    GatePlan {
        tag_id,
        tag_size_m: 0.16,
        z_star_m: 1.0,
        a_star: None,
        xg_star: 0.0,
        yg_star: 0.0,
        climb_m: 0.5,
        pass_distance_m: 1.0,
        opening_width_m: 1.0,
        search,
    }
}

fn params() -> MissionParams {
    MissionParams { gates: vec![gate(0, SearchHint::Right), gate(1, SearchHint::Left)], ..MissionParams::default() }
}

fn mission_with(p: MissionParams, avoidance: bool) -> Mission {
    let decision = DecisionParams { persistence: 2, ..DecisionParams::default() };
    Mission::new(p, IbvsParams::default(), decision, ManoeuvreParams::default(), avoidance).expect("mission")
}

/// What the camera sees in a step of a scenario.
#[derive(Clone, Copy, Debug)]
enum View {
    Nothing,
    /// Tag `id` exactly at its goal (converged).
    AtGoal(u32),
    /// Tag `id` small and a little left of centre: far away, not converged.
    FarLeft(u32),
    /// Tag `id` small, at the image's left edge.
    AtLeftEdge(u32),
}

impl View {
    fn tags(self) -> Vec<TagObservation> {
        let goal = DesiredFeatures::facing(0.16, 1.0);
        match self {
            View::Nothing => vec![],
            View::AtGoal(id) => vec![TagObservation { id, corners: goal.corners() }],
            View::FarLeft(id) => {
                let far = DesiredFeatures { a_star: goal.a_star / 9.0, xg_star: -0.1, ..goal };
                vec![TagObservation { id, corners: far.corners() }]
            }
            View::AtLeftEdge(id) => {
                let far = DesiredFeatures { a_star: goal.a_star / 9.0, xg_star: -0.5, ..goal };
                vec![TagObservation { id, corners: far.corners() }]
            }
        }
    }
}

#[derive(Clone, Copy, Debug)]
enum Ev {
    Cmd(OperatorCommand),
    Step { armed: bool, offboard: bool, landed: bool, alt: f64, view: View, obstacle: Option<ObstacleSide> },
}

const FLY: (bool, bool, bool) = (true, true, false);

fn step(v: (bool, bool, bool), alt: f64, view: View) -> Ev {
    Ev::Step { armed: v.0, offboard: v.1, landed: v.2, alt, view, obstacle: None }
}

fn step_obs(alt: f64, view: View, side: ObstacleSide) -> Ev {
    Ev::Step { armed: true, offboard: true, landed: false, alt, view, obstacle: Some(side) }
}

/// Runs `(time, event, expected state name after it)` rows; returns the mission and every
/// output for further checks.
fn run(mut m: Mission, rows: &[(f64, Ev, &str)]) -> (Mission, Vec<MissionOutput>) {
    let mut outs = vec![];
    for (i, (t, ev, want)) in rows.iter().enumerate() {
        match *ev {
            Ev::Cmd(c) => {
                let _ = m.command(*t, c);
            }
            Ev::Step { armed, offboard, landed, alt, view, obstacle } => {
                let tags = view.tags();
                let report = obstacle.map(|side| ObstacleReport {
                    frame_time_s: *t,
                    side,
                    analysis: MaskAnalysis::default(),
                    watch: Watch::default(),
                    scan: Scan::default(),
                    opening: None,
                });
                let input = StepInput {
                    vehicle: VehicleState { armed, offboard, landed, altitude_m: alt, pose: None },
                    tags: &tags,
                    obstacle: report.as_ref(),
                };
                outs.push(m.step(*t, &input));
            }
        }
        assert_eq!(m.state().name(), *want, "row {i} ({ev:?}) at t={t}: state {:?}", m.state());
    }
    (m, outs)
}

const IDLE: (bool, bool, bool) = (false, false, true);

/// Rows that bring a fresh mission to Search(0) at t = 2.
fn to_search() -> Vec<(f64, Ev, &'static str)> {
    vec![
        (0.0, Ev::Cmd(OperatorCommand::Start), "arming"),
        (0.1, step(IDLE, 0.0, View::Nothing), "arming"),
        (0.5, step(FLY, 0.0, View::Nothing), "takeoff"),
        (1.0, step(FLY, 0.5, View::Nothing), "takeoff"),
        (2.0, step(FLY, 1.0, View::Nothing), "search"),
    ]
}

#[test]
fn start_arms_and_requests_offboard_then_takes_off() {
    let (m, outs) = run(mission_with(params(), true), &to_search());
    assert_eq!(outs[0].requests, vec![VehicleRequest::Arm, VehicleRequest::StartOffboard]);
    assert_eq!(outs[0].setpoint, Some(BodyVelocitySetpoint::HOLD), "stream while arming");
    assert!(outs[1].setpoint.expect("climb").down_m_s < 0.0, "takeoff climbs");
    assert_eq!(
        m.state(),
        &MissionState::Search { gate: 0, phase: SearchPhase::Hinted(SearchHint::Right), since_s: 2.0, progress: 0.0 }
    );
    assert_eq!(m.target_id(), Some(0));
}

#[test]
fn arming_timeout_ends_the_mission() {
    let (m, _) = run(
        mission_with(params(), true),
        &[
            (0.0, Ev::Cmd(OperatorCommand::Start), "arming"),
            (5.0, step(IDLE, 0.0, View::Nothing), "arming"),
            (10.5, step(IDLE, 0.0, View::Nothing), "done"),
        ],
    );
    assert_eq!(m.outcome(), Some(&Outcome::ArmingFailed("vehicle did not arm".into())));
}

#[test]
fn start_is_refused_while_running_and_with_no_gates() {
    let mut m = mission_with(params(), true);
    m.command(0.0, OperatorCommand::Start).expect("start");
    assert!(m.command(0.1, OperatorCommand::Start).is_err());
    let mut empty = mission_with(MissionParams::default(), true);
    assert_eq!(empty.command(0.0, OperatorCommand::Start), Err(Refused("the plan has no gates".into())));
    assert_eq!(empty.command(0.0, OperatorCommand::Land), Err(Refused("not flying".into())));
    assert_eq!(empty.command(0.0, OperatorCommand::Abort), Ok(()), "abort is always accepted");
}

#[test]
fn search_turns_toward_the_hint_then_a_full_turn_then_fails_safe() {
    let mut rows = to_search();
    // Right hint at 0.4 rad/s: pi/2 takes 3.93 s, then the full turn 15.7 s.
    rows.push((3.0, step(FLY, 1.0, View::Nothing), "search"));
    let p = MissionParams { search_relocate_m: 0.0, ..params() };
    let (m, outs) = run(mission_with(p, true), &rows);
    assert!(outs.last().and_then(|o| o.setpoint).expect("sp").yaw_rate_rad_s > 0.0, "turns right");
    let mut rows2 = vec![];
    let mut t = 3.0;
    while t < 6.2 {
        t += 0.1;
        rows2.push((t, step(FLY, 1.0, View::Nothing), "search"));
    }
    let (m, _) = run(m, &rows2);
    assert!(matches!(m.state(), MissionState::Search { phase: SearchPhase::FullTurn, .. }), "{:?}", m.state());
    let mut rows3 = vec![];
    while t < 21.5 {
        t += 0.1;
        rows3.push((t, step(FLY, 1.0, View::Nothing), "search"));
    }
    rows3.push((t + 0.5, step(FLY, 1.0, View::Nothing), "land"));
    let (m, outs) = run(m, &rows3);
    assert_eq!(outs.last().expect("out").requests, vec![VehicleRequest::Land]);
    let (m, _) = run(m, &[(t + 5.0, step((true, false, true), 0.0, View::Nothing), "done")]);
    assert!(matches!(m.outcome(), Some(Outcome::LostTarget(r)) if r.contains("full turn")));
}

#[test]
fn search_left_and_vertical_hints_command_the_right_axis() {
    for (hint, check) in [
        (SearchHint::Left, (|s: BodyVelocitySetpoint| s.yaw_rate_rad_s < 0.0) as fn(BodyVelocitySetpoint) -> bool),
        (SearchHint::Up, |s: BodyVelocitySetpoint| s.down_m_s < 0.0 && s.yaw_rate_rad_s == 0.0),
        (SearchHint::Down, |s: BodyVelocitySetpoint| s.down_m_s > 0.0),
        (SearchHint::Unknown, |s: BodyVelocitySetpoint| s.yaw_rate_rad_s > 0.0),
    ] {
        let mut p = params();
        p.gates[0].search = hint;
        let mut rows = to_search();
        rows.push((2.5, step(FLY, 1.0, View::Nothing), "search"));
        let (_, outs) = run(mission_with(p, true), &rows);
        let sp = outs.last().and_then(|o| o.setpoint).expect("sp");
        assert!(check(sp), "{hint:?}: {sp:?}");
    }
}

#[test]
fn search_times_out() {
    let mut p = params();
    p.search_timeout_s = 3.0;
    p.failsafe = FailsafeAction::Hold;
    let mut rows = to_search();
    rows.push((4.0, step(FLY, 1.0, View::Nothing), "search"));
    rows.push((5.5, step(FLY, 1.0, View::Nothing), "hold"));
    rows.push((6.0, step(FLY, 1.0, View::Nothing), "hold"));
    let (_, outs) = run(mission_with(p, true), &rows);
    assert_eq!(outs.last().and_then(|o| o.setpoint), Some(BodyVelocitySetpoint::HOLD));
}

#[test]
fn full_mission_through_two_gates() {
    let mut rows = to_search();
    rows.extend([
        // Gate 0: acquire, servo toward it, converge, pass.
        (2.1, step(FLY, 1.0, View::FarLeft(0)), "track"),
        (2.2, step(FLY, 1.0, View::AtGoal(0)), "track"),
        (2.8, step(FLY, 1.0, View::AtGoal(0)), "track"),
        (3.3, step(FLY, 1.0, View::AtGoal(0)), "pass-climb"),
        (3.5, step(FLY, 1.2, View::Nothing), "pass-climb"),
        // The climb's end waits to centre on the opening; no map shows it, so not long.
        (4.6, step(FLY, 1.5, View::Nothing), "pass-wait"),
        (5.3, step(FLY, 1.5, View::Nothing), "pass-forward"),
        (7.4, step(FLY, 1.5, View::Nothing), "pass-descend"),
        (7.7, step(FLY, 1.2, View::Nothing), "pass-descend"),
        (8.7, step(FLY, 1.0, View::Nothing), "search"),
        // Wrong tag does not count.
        (8.8, step(FLY, 1.0, View::AtGoal(0)), "search"),
        (8.9, step(FLY, 1.0, View::AtGoal(1)), "track"),
        (10.0, step(FLY, 1.0, View::AtGoal(1)), "pass-climb"),
        (11.3, step(FLY, 1.5, View::Nothing), "pass-wait"),
        (12.0, step(FLY, 1.5, View::Nothing), "pass-forward"),
        (14.1, step(FLY, 1.5, View::Nothing), "pass-descend"),
        (15.4, step(FLY, 1.0, View::Nothing), "land"),
        (16.4, step(FLY, 0.5, View::Nothing), "land"),
        (18.4, step((true, false, true), 0.0, View::Nothing), "done"),
    ]);
    let (m, outs) = run(mission_with(params(), true), &rows);
    assert_eq!(m.outcome(), Some(&Outcome::Completed));
    // Tracking outputs a servo step and a setpoint from it.
    let far = &outs[4];
    let servo = far.ibvs.expect("servo step while tracking");
    assert!(servo.error_norm > 0.1);
    let sp = far.setpoint.expect("sp");
    assert!(sp.forward_m_s > 0.0, "a small tag means fly closer: {sp:?}");
    assert!(sp.right_m_s < 0.0, "tag on the left means go left: {sp:?}");
    assert!(outs.iter().any(|o| o.requests.contains(&VehicleRequest::Land)));
    // Climb, forward and descent command the right axes.
    assert!(outs[8].setpoint.expect("sp").down_m_s < 0.0);
    assert!(outs[10].setpoint.expect("sp").forward_m_s > 0.0);
    assert!(outs[12].setpoint.expect("sp").down_m_s > 0.0);
    // The forward leg holds the pass altitude: at it, no vertical command.
    assert_eq!(outs[10].setpoint.expect("sp").down_m_s, 0.0);
    // No setpoint once landing is requested.
    assert_eq!(outs.last().expect("out").setpoint, None);
}

#[test]
fn lost_tag_searches_toward_where_it_was_seen() {
    let mut rows = to_search();
    rows.extend([
        (2.1, step(FLY, 1.0, View::FarLeft(0)), "track"),
        (2.5, step(FLY, 1.0, View::Nothing), "track"),
        (3.0, step(FLY, 1.0, View::Nothing), "track"),
        (3.2, step(FLY, 1.0, View::Nothing), "search"),
    ]);
    let (m, outs) = run(mission_with(params(), true), &rows);
    assert!(matches!(m.state(), MissionState::Search { phase: SearchPhase::Hinted(SearchHint::Left), .. }));
    assert_eq!(outs[6].setpoint, Some(BodyVelocitySetpoint::HOLD), "hold while briefly lost");
}

#[test]
fn obstacle_locks_a_manoeuvre_then_reacquires() {
    let mut rows = to_search();
    let mp = ManoeuvreParams::default();
    let end = 2.3 + mp.turn_s + mp.forward_s;
    rows.extend([
        (2.1, step(FLY, 1.0, View::FarLeft(0)), "track"),
        (2.2, step_obs(1.0, View::FarLeft(0), ObstacleSide::Left), "track"),
        (2.3, step_obs(1.0, View::FarLeft(0), ObstacleSide::Left), "avoid"),
        (2.5, step_obs(1.0, View::FarLeft(0), ObstacleSide::Right), "avoid"),
        (3.5, step_obs(1.0, View::Nothing, ObstacleSide::Right), "avoid"),
        (end - 0.2, step(FLY, 1.0, View::Nothing), "avoid"),
        (end + 0.05, step(FLY, 1.0, View::Nothing), "search"),
        (end + 0.15, step(FLY, 1.0, View::FarLeft(0)), "track"),
    ]);
    let (m, outs) = run(mission_with(params(), true), &rows);
    let turning = outs[6].setpoint.expect("sp");
    assert!(turning.yaw_rate_rad_s > 0.0, "obstacle on the left: turn right");
    assert_eq!(m.lock_state(), LockState::Unlocked);
    let forward = outs[8].setpoint.expect("sp");
    assert!(forward.forward_m_s > 0.0 && forward.yaw_rate_rad_s == 0.0, "then forward");
    assert!(outs.iter().flat_map(|o| &o.events).any(|e| e.message.contains("UNLOCKED")));
    assert!(m.avoidance.ignored_while_locked >= 2, "reports during the LOCK are counted and ignored");
}

#[test]
fn avoidance_is_off_when_disabled_or_close_to_the_gate() {
    for (enabled, view) in [(false, View::FarLeft(0)), (true, View::AtGoal(0))] {
        let mut rows = to_search();
        rows.extend([
            (2.1, step(FLY, 1.0, view), "track"),
            (2.2, step_obs(1.0, view, ObstacleSide::Left), "track"),
            (2.3, step_obs(1.0, view, ObstacleSide::Left), "track"),
            (2.4, step_obs(1.0, view, ObstacleSide::Left), "track"),
        ]);
        run(mission_with(params(), enabled), &rows);
    }
}

#[test]
fn leaving_offboard_stops_the_mission_and_never_reenters() {
    let mut rows = to_search();
    rows.extend([
        (2.1, step(FLY, 1.0, View::FarLeft(0)), "track"),
        (2.2, step((true, false, false), 1.0, View::FarLeft(0)), "stopped"),
        (2.3, step((true, false, false), 1.0, View::FarLeft(0)), "stopped"),
        (2.4, step(FLY, 1.0, View::FarLeft(0)), "stopped"),
    ]);
    let (_, outs) = run(mission_with(params(), true), &rows);
    for o in &outs[5..] {
        assert_eq!(o.setpoint, None);
        assert!(!o.requests.contains(&VehicleRequest::StartOffboard));
    }
    assert!(outs[5].events.iter().any(|e| e.message.contains("left OFFBOARD")));
}

#[test]
fn abort_lands_from_every_state() {
    type Rows = Vec<(f64, Ev, &'static str)>;
    let prefixes: Vec<(&str, Rows)> = vec![
        ("arming", to_search()[..2].to_vec()),
        ("takeoff", to_search()[..4].to_vec()),
        ("search", to_search()),
        ("track", [to_search(), vec![(2.1, step(FLY, 1.0, View::FarLeft(0)), "track")]].concat()),
        (
            "avoid",
            [
                to_search(),
                vec![
                    (2.1, step(FLY, 1.0, View::FarLeft(0)), "track"),
                    (2.2, step_obs(1.0, View::FarLeft(0), ObstacleSide::Right), "track"),
                    (2.3, step_obs(1.0, View::FarLeft(0), ObstacleSide::Right), "avoid"),
                ],
            ]
            .concat(),
        ),
        (
            "pass",
            [
                to_search(),
                vec![
                    (2.1, step(FLY, 1.0, View::AtGoal(0)), "track"),
                    (3.2, step(FLY, 1.0, View::AtGoal(0)), "pass-climb"),
                ],
            ]
            .concat(),
        ),
    ];
    for (name, mut rows) in prefixes {
        rows.push((30.0, Ev::Cmd(OperatorCommand::Abort), "land"));
        rows.push((30.1, Ev::Cmd(OperatorCommand::Abort), "land"));
        rows.push((30.2, step(FLY, 1.0, View::Nothing), "land"));
        rows.push((40.0, step((false, false, true), 0.0, View::Nothing), "done"));
        let (m, outs) = run(mission_with(params(), true), &rows);
        assert_eq!(m.outcome(), Some(&Outcome::Aborted), "{name}");
        let lands = outs.iter().flat_map(|o| &o.requests).filter(|r| **r == VehicleRequest::Land).count();
        assert_eq!(lands, 1, "{name}: abort is idempotent");
        assert_eq!(m.lock_state(), LockState::Unlocked, "{name}");
    }
}

#[test]
fn runtime_failsafe_holds_lands_or_kills() {
    let (mut m, _) = run(mission_with(params(), true), &to_search());
    assert!(m.failsafe(2.5, Action::Land, "camera stalled"));
    assert!(matches!(m.state(), MissionState::Land { outcome: Outcome::Failsafe(r) } if r == "camera stalled"));
    let (mut m, _) = run(mission_with(params(), true), &to_search());
    assert!(m.failsafe(2.5, Action::Hold, "depth stalled"));
    assert_eq!(m.state().name(), "hold");
    assert!(!m.failsafe(2.6, Action::Hold, "camera stalled"), "a hold is not taken twice");
    assert!(m.failsafe(2.7, Action::Land, "autopilot heartbeat lost"), "a hold becomes a landing");
    assert_eq!(m.state().name(), "land");
    assert!(!m.failsafe(2.8, Action::Hold, "camera stalled"), "a landing is never softened");
    assert!(m.failsafe(2.9, Action::Kill, "vehicle flipped"), "a landing can still be killed");
    assert_eq!(m.state().name(), "done");
    // Idle missions ignore failsafes.
    let mut idle = mission_with(params(), true);
    for action in [Action::Hold, Action::Land, Action::Kill] {
        assert!(!idle.failsafe(0.0, action, "camera stalled"));
    }
    assert_eq!(idle.state(), &MissionState::Idle);
}

/// A landing asked for in a pass's forward leg or descent (by a failsafe or the operator)
/// waits for the descent's end: the vehicle is then through the gate instead of over its
/// panel, and at rest instead of coasting, so PX4's land mode does not hold it against
/// the frame. A kill does not wait.
#[test]
fn a_landing_in_the_forward_leg_waits_until_the_vehicle_is_through() {
    let through = |ask: Ev| {
        let mut rows = to_search();
        rows.extend([
            (2.1, step(FLY, 1.0, View::AtGoal(0)), "track"),
            (3.3, step(FLY, 1.0, View::AtGoal(0)), "pass-climb"),
            (4.6, step(FLY, 1.5, View::Nothing), "pass-wait"),
            (5.3, step(FLY, 1.5, View::Nothing), "pass-forward"),
        ]);
        let (mut m, _) = run(mission_with(params(), true), &rows);
        match ask {
            Ev::Cmd(c) => m.command(5.4, c).expect("accepted"),
            _ => assert!(m.failsafe(5.4, Action::Land, "PX4 heartbeat lost"), "taken"),
        }
        assert!(m.landing_put_off().is_some());
        assert!(!m.failsafe(5.5, Action::Land, "PX4 heartbeat lost"), "already put off");
        let rows = [
            (6.2, step(FLY, 1.5, View::Nothing), "pass-forward"),
            // The leg's end: the vehicle descends (and comes to rest) beyond the gate first.
            (7.4, step(FLY, 1.5, View::Nothing), "pass-descend"),
            (7.7, step(FLY, 1.0, View::Nothing), "land"),
            (8.0, step(FLY, 0.8, View::Nothing), "land"),
        ];
        let (m, outs) = run(m, &rows);
        assert!(outs[0].setpoint.expect("sp").forward_m_s > 0.0, "the leg flies on");
        assert_eq!(outs[1].setpoint.expect("sp").forward_m_s, 0.0, "then stops");
        assert_eq!(outs.iter().flat_map(|o| &o.requests).filter(|r| **r == VehicleRequest::Land).count(), 1);
        m
    };
    let m = through(Ev::Cmd(OperatorCommand::Abort));
    assert!(matches!(m.state(), MissionState::Land { outcome: Outcome::Aborted }));
    let m = through(step(FLY, 0.0, View::Nothing));
    assert!(matches!(m.state(), MissionState::Land { outcome: Outcome::Failsafe(r) } if r == "PX4 heartbeat lost"));
    // Asked for in the descent (the vehicle still coasting behind the gate): after it.
    let mut rows = to_search();
    rows.extend([
        (2.1, step(FLY, 1.0, View::AtGoal(0)), "track"),
        (3.3, step(FLY, 1.0, View::AtGoal(0)), "pass-climb"),
        (4.6, step(FLY, 1.5, View::Nothing), "pass-wait"),
        (5.3, step(FLY, 1.5, View::Nothing), "pass-forward"),
        (7.4, step(FLY, 1.5, View::Nothing), "pass-descend"),
    ]);
    let (mut m, _) = run(mission_with(params(), true), &rows);
    m.command(7.5, OperatorCommand::Abort).expect("accepted");
    let (m, _) =
        run(m, &[(7.6, step(FLY, 1.3, View::Nothing), "pass-descend"), (7.9, step(FLY, 1.0, View::Nothing), "land")]);
    assert!(matches!(m.state(), MissionState::Land { outcome: Outcome::Aborted }));
    // Kill is at once.
    let mut rows = to_search();
    rows.extend([
        (2.1, step(FLY, 1.0, View::AtGoal(0)), "track"),
        (3.3, step(FLY, 1.0, View::AtGoal(0)), "pass-climb"),
        (4.6, step(FLY, 1.5, View::Nothing), "pass-wait"),
        (5.0, Ev::Cmd(OperatorCommand::Kill), "done"),
    ]);
    run(mission_with(params(), true), &rows);
}

#[test]
fn arm_on_the_ground_then_start_and_kill_from_the_air() {
    let mut m = mission_with(params(), true);
    assert!(m.command(0.0, OperatorCommand::Arm).is_ok());
    assert_eq!(m.state().name(), "idle", "arming alone does not fly");
    let out = m.step(0.1, &StepInput { vehicle: VehicleState::default(), tags: &[], obstacle: None });
    assert_eq!(out.requests, vec![VehicleRequest::Arm]);
    assert!(out.setpoint.is_none());

    let (mut m, _) = run(mission_with(params(), true), &to_search());
    let refused = m.command(2.1, OperatorCommand::Arm).expect_err("flying");
    assert!(refused.0.contains("already running"), "{refused}");
    assert!(m.command(2.2, OperatorCommand::Kill).is_ok());
    assert_eq!(m.outcome(), Some(&Outcome::Killed));
    let out = m.step(2.3, &StepInput { vehicle: VehicleState::default(), tags: &[], obstacle: None });
    assert!(out.setpoint.is_none() && out.requests.is_empty(), "a killed mission commands nothing");
    assert!(m.command(2.4, OperatorCommand::Kill).is_ok(), "kill is idempotent");
}

#[test]
fn a_tag_found_at_the_edge_is_turned_to_before_servoing() {
    let mut rows = to_search();
    rows.extend([
        (2.1, step(FLY, 1.0, View::AtLeftEdge(0)), "search"),
        (2.2, step(FLY, 1.0, View::AtLeftEdge(0)), "search"),
        (2.3, step(FLY, 1.0, View::FarLeft(0)), "track"),
    ]);
    let (_, outs) = run(mission_with(params(), true), &rows);
    let turn = outs[4].setpoint.expect("setpoint");
    assert!(turn.yaw_rate_rad_s < 0.0, "the tag is left: turn left, {turn:?}");
    assert_eq!((turn.forward_m_s, turn.right_m_s, turn.down_m_s), (0.0, 0.0, 0.0), "turn in place");
    assert!(turn.yaw_rate_rad_s.abs() <= MissionParams::default().search_yaw_rate_rad_s + 1e-12);

    // Past the search's time limit, a tag still off-centre is servoed on as it is.
    let late = 2.0 + MissionParams::default().search_timeout_s + 0.5;
    let mut rows = to_search();
    rows.extend([
        (2.1, step(FLY, 1.0, View::AtLeftEdge(0)), "search"),
        (late, step(FLY, 1.0, View::AtLeftEdge(0)), "track"),
    ]);
    run(mission_with(params(), true), &rows);

    // With centring off, the first sight tracks.
    let p = MissionParams { search_centre_xg: 0.0, ..params() };
    let mut rows = to_search();
    rows.push((2.1, step(FLY, 1.0, View::AtLeftEdge(0)), "track"));
    run(mission_with(p, true), &rows);
}

#[test]
fn with_avoidance_far_servoing_moves_where_the_camera_looks() {
    let mut rows = to_search();
    let view = View::AtLeftEdge(0);
    rows.extend([(2.1, step(FLY, 1.0, view), "track"), (2.2, step(FLY, 1.0, view), "track")]);
    let cone = MissionParams::default().motion_in_view_rad;
    let p = MissionParams { search_centre_xg: 0.0, ..params() };
    let (_, with) = run(mission_with(p.clone(), true), &rows);
    let (_, without) = run(mission_with(p, false), &rows);
    let (a, b) =
        (with.last().and_then(|o| o.setpoint).expect("sp"), without.last().and_then(|o| o.setpoint).expect("sp"));
    assert!(a.forward_m_s > 0.0, "{a:?}");
    assert!(a.right_m_s.abs() <= cone.tan() * a.forward_m_s + 1e-12, "inside the view: {a:?}");
    assert!(b.right_m_s.abs() > cone.tan() * b.forward_m_s, "IBVS alone slides freely: {b:?}");
    assert_eq!((a.forward_m_s, a.yaw_rate_rad_s), (b.forward_m_s, b.yaw_rate_rad_s));
}

/// A depth result with its mask centroid at `u_frac` of a 256-wide map.
fn edge_report(t: f64, u_frac: f64) -> ObstacleReport {
    let analysis = MaskAnalysis {
        white_fraction: 0.05,
        centroid_px: Some((u_frac * 256.0, 100.0)),
        thirds: [1.0, 0.0, 0.0],
        width: 256,
        height: 256,
    };
    ObstacleReport {
        frame_time_s: t,
        side: ObstacleSide::Clear,
        analysis,
        watch: Watch::default(),
        scan: Scan::default(),
        opening: None,
    }
}

/// Tracks a tag at the left edge (the servo slides sideways) from t = 2.1, with an
/// obstacle report at `u_frac` at t = 2.1 (none: no report), stepping every 0.1 s until
/// `until`; the lateral setpoints.
fn slide_with_edge_obstacle(u_frac: Option<f64>, until: f64) -> Vec<(f64, f64)> {
    let p = MissionParams { search_centre_xg: 0.0, ..params() };
    let (mut m, _) = run(mission_with(p, true), &to_search());
    let tags = View::AtLeftEdge(0).tags();
    let vehicle = VehicleState { armed: true, offboard: true, landed: false, altitude_m: 1.0, pose: None };
    let mut out = Vec::new();
    let mut t = 2.1;
    while t <= until + 1e-9 {
        let report = u_frac.filter(|_| (t - 2.1).abs() < 1e-9).map(|u| edge_report(t, u));
        let o = m.step(t, &StepInput { vehicle, tags: &tags, obstacle: report.as_ref() });
        assert_eq!(m.state().name(), "track", "t={t}");
        out.push((t, o.setpoint.expect("servo").right_m_s));
        t += 0.1;
    }
    out
}

#[test]
fn an_obstacle_last_seen_at_an_edge_stops_the_servo_sliding_toward_it_until_flown_past() {
    let free = slide_with_edge_obstacle(None, 2.5);
    let slide = free[1].1;
    assert!(slide.abs() > 0.01, "the servo slides sideways: {free:?}");
    // Seen at the edge the servo slides toward (the tag's side: left): no sliding there.
    let toward = if slide < 0.0 { 0.02 } else { 0.98 };
    let guarded = slide_with_edge_obstacle(Some(toward), 2.5);
    assert!(guarded.iter().all(|(_, r)| r.abs() < 1e-12), "{guarded:?}");
    // Seen at the other edge: the slide is the servo's own.
    let other = slide_with_edge_obstacle(Some(1.0 - toward), 2.5);
    assert_eq!(other, free);
    // In the middle of the map it is the depth decision's business, not this rule's.
    assert_eq!(slide_with_edge_obstacle(Some(0.5), 2.5), free);
    // Once the vehicle has flown blind_side_m forward (or at the latest 10 s on) the
    // obstacle is behind it, and the servo slides again.
    let long = slide_with_edge_obstacle(Some(toward), 14.0);
    let (t_free, _) = long.iter().find(|(_, r)| r.abs() > 1e-6).copied().expect("the guard ends");
    assert!(t_free > 2.5 && t_free <= 12.2, "guard ended at {t_free}: {long:?}");
}

#[test]
fn the_blind_side_rule_is_off_without_avoidance_or_with_a_zero_band() {
    let p = MissionParams { search_centre_xg: 0.0, blind_side_band: 0.0, ..params() };
    let (mut m, _) = run(mission_with(p, true), &to_search());
    let tags = View::AtLeftEdge(0).tags();
    let vehicle = VehicleState { armed: true, offboard: true, landed: false, altitude_m: 1.0, pose: None };
    let r = edge_report(2.1, 0.02);
    let a = m.step(2.1, &StepInput { vehicle, tags: &tags, obstacle: Some(&r) });
    let b = m.step(2.2, &StepInput { vehicle, tags: &tags, obstacle: None });
    let free = slide_with_edge_obstacle(None, 2.2);
    assert_eq!(a.setpoint.map(|s| s.right_m_s), Some(free[0].1));
    assert_eq!(b.setpoint.map(|s| s.right_m_s), Some(free[1].1));
    assert!(a.events.iter().all(|e| !e.message.contains("edge")), "{:?}", a.events);
}
