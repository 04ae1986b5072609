//! The search's relocation leg: a failed search moves toward the hint for another view,
//! turning away from what it meets.

use super::*;
use crate::avoidance::MemoryParams;

/// Steps a mission every 0.1 s from `t` to `until` with nothing in view (and `obstacle`
/// reported at every step); the time reached and the outputs.
fn search_blind(m: &mut Mission, mut t: f64, until: f64, obstacle: Option<ObstacleSide>) -> (f64, Vec<MissionOutput>) {
    let vehicle = VehicleState { armed: true, offboard: true, landed: false, altitude_m: 1.0, pose: None };
    let mut outs = vec![];
    while t < until - 1e-9 {
        t += 0.1;
        let report = obstacle.map(|side| ObstacleReport {
            frame_time_s: t,
            side,
            analysis: MaskAnalysis::default(),
            watch: Watch::default(),
            scan: Scan::default(),
            opening: None,
        });
        outs.push(m.step(t, &StepInput { vehicle, tags: &[], obstacle: report.as_ref() }));
    }
    (t, outs)
}

fn phase(m: &Mission) -> Option<SearchPhase> {
    match m.state() {
        MissionState::Search { phase, .. } => Some(*phase),
        _ => None,
    }
}

/// One step at `t` with nothing in view and `report` (if any) as the new depth result.
fn step_with(m: &mut Mission, t: f64, report: Option<ObstacleReport>) -> BodyVelocitySetpoint {
    let vehicle = VehicleState { armed: true, offboard: true, landed: false, altitude_m: 1.0, pose: None };
    m.step(t, &StepInput { vehicle, tags: &[], obstacle: report.as_ref() }).setpoint.expect("flying")
}

fn report_at(frame_time_s: f64, side: ObstacleSide, centroid_x: Option<f64>) -> ObstacleReport {
    let analysis = MaskAnalysis {
        centroid_px: centroid_x.map(|x| (x, 100.0)),
        width: 256,
        height: 256,
        ..MaskAnalysis::default()
    };
    ObstacleReport { frame_time_s, side, analysis, watch: Watch::default(), scan: Scan::default(), opening: None }
}

#[test]
fn a_search_that_fails_moves_toward_the_hint_for_another_view_and_turns_again() {
    let (mut m, _) = run(mission_with(params(), true), &to_search());
    // Hinted quarter turn (3.9 s) and the full turn (15.7 s): then the relocation leg.
    let (t, _) = search_blind(&mut m, 2.0, 21.8, None);
    assert_eq!(phase(&m), Some(SearchPhase::Relocate { sidesteps: 0 }), "{:?}", m.state());
    let (t, outs) = search_blind(&mut m, t, t + 0.5, Some(ObstacleSide::Clear));
    let sp = outs.last().and_then(|o| o.setpoint).expect("sp");
    assert!(sp.forward_m_s > 0.0 && sp.yaw_rate_rad_s == 0.0 && sp.right_m_s == 0.0, "straight ahead: {sp:?}");
    // 0.8 m at 0.5 m/s: 1.6 s, then the second full turn.
    let (t, _) = search_blind(&mut m, t, t + 1.3, Some(ObstacleSide::Clear));
    assert_eq!(phase(&m), Some(SearchPhase::SecondTurn), "{:?}", m.state());
    let (t, outs) = search_blind(&mut m, t, t + 0.3, None);
    assert!(outs.last().and_then(|o| o.setpoint).expect("sp").yaw_rate_rad_s > 0.0, "turns the hint's way");
    let (_, _) = search_blind(&mut m, t, t + 16.0, None);
    assert!(
        matches!(m.state(), MissionState::Land { outcome: Outcome::LostTarget(r) } if r.contains("two full turns")),
        "{:?}",
        m.state()
    );
}

#[test]
fn the_relocation_leg_turns_away_from_what_it_meets_and_flies_on() {
    let (mut m, _) = run(mission_with(params(), true), &to_search());
    let (mut t, _) = search_blind(&mut m, 2.0, 21.8, None);
    assert_eq!(phase(&m), Some(SearchPhase::Relocate { sidesteps: 0 }));
    // A map captured before the leg began judged another heading: the leg waits.
    t += 0.1;
    assert_eq!(step_with(&mut m, t, Some(report_at(t - 1.0, ObstacleSide::Clear, None))), BodyVelocitySetpoint::HOLD);
    // An obstacle on the left: turn right by search_sidestep_rad (π/4 at 0.4 rad/s, 2 s).
    t += 0.1;
    assert_eq!(step_with(&mut m, t, Some(report_at(t, ObstacleSide::Left, Some(40.0)))), BodyVelocitySetpoint::HOLD);
    assert_eq!(phase(&m), Some(SearchPhase::Sidestep { away: SearchHint::Right, sidesteps: 1 }));
    let mut turned = 0.0;
    while phase(&m) != Some(SearchPhase::Relocate { sidesteps: 1 }) {
        t += 0.1;
        let sp = step_with(&mut m, t, None);
        assert!(sp.yaw_rate_rad_s > 0.0 && sp.forward_m_s == 0.0, "turns in place: {sp:?}");
        turned += sp.yaw_rate_rad_s * 0.1;
        assert!(t < 27.0, "the sidestep ends");
    }
    assert!((turned - std::f64::consts::FRAC_PI_4).abs() < 0.05, "turned {turned}");
    // The leg starts again: it flies once a map captured since decided nothing.
    t += 0.1;
    assert_eq!(step_with(&mut m, t, None), BodyVelocitySetpoint::HOLD, "no map yet");
    t += 0.1;
    assert!(step_with(&mut m, t, Some(report_at(t, ObstacleSide::Clear, None))).forward_m_s > 0.0);
    t += 0.1;
    assert!(step_with(&mut m, t, None).forward_m_s > 0.0, "flies between maps");
    // One ahead, its mask right of centre: turn left.
    t += 0.1;
    step_with(&mut m, t, Some(report_at(t, ObstacleSide::Center, Some(200.0))));
    assert_eq!(phase(&m), Some(SearchPhase::Sidestep { away: SearchHint::Left, sidesteps: 2 }));
    while phase(&m) != Some(SearchPhase::Relocate { sidesteps: 2 }) {
        t += 0.1;
        assert!(step_with(&mut m, t, None).yaw_rate_rad_s < 0.0);
    }
    // A third obstacle: no more turning aside; the second full turn starts where it stands,
    // and a tag it finds is tracked.
    t += 0.1;
    assert_eq!(step_with(&mut m, t, Some(report_at(t, ObstacleSide::Right, None))), BodyVelocitySetpoint::HOLD);
    assert_eq!(phase(&m), Some(SearchPhase::SecondTurn), "{:?}", m.state());
    let rows = [(t + 0.1, step(FLY, 1.0, View::FarLeft(0)), "track")];
    let (m, _) = run(m, &rows);
    assert!(matches!(m.state(), MissionState::Track { gate: 0, .. }));
}

#[test]
fn without_a_depth_map_the_relocation_leg_turns_where_it_stands_and_without_avoidance_it_flies_blind() {
    let (mut m, _) = run(mission_with(params(), true), &to_search());
    let (t, _) = search_blind(&mut m, 2.0, 21.8, None);
    assert_eq!(phase(&m), Some(SearchPhase::Relocate { sidesteps: 0 }));
    let (t, outs) = search_blind(&mut m, t, t + 1.0, None);
    assert!(outs.iter().all(|o| o.setpoint == Some(BodyVelocitySetpoint::HOLD)), "no flying without depth");
    search_blind(&mut m, t, t + 0.2, None);
    assert_eq!(phase(&m), Some(SearchPhase::SecondTurn), "{:?}", m.state());

    let (mut m, _) = run(mission_with(params(), false), &to_search());
    let (t, _) = search_blind(&mut m, 2.0, 21.8, None);
    let (_, outs) = search_blind(&mut m, t, t + 0.5, Some(ObstacleSide::Center));
    assert!(outs.iter().skip(1).all(|o| o.setpoint.is_some_and(|s| s.forward_m_s > 0.0)), "IBVS alone: no depth");
    assert_eq!(phase(&m), Some(SearchPhase::Relocate { sidesteps: 0 }));
}

#[test]
fn a_failed_search_flies_back_to_where_the_tag_was_seen_square_on() {
    use crate::avoidance::LocalPose;
    let (mut m, _) = run(mission_with(params(), true), &to_search());
    let mut t = 2.0;
    let fly = |m: &mut Mission, t: f64, east_m: f64, view: View, side: Option<ObstacleSide>| {
        let pose = Some(LocalPose { north_m: 0.0, east_m, yaw_rad: 0.0 });
        let vehicle = VehicleState { armed: true, offboard: true, landed: false, altitude_m: 1.0, pose };
        let tags = view.tags();
        let report = side.map(|side| report_at(t, side, None));
        m.step(t, &StepInput { vehicle, tags: &tags, obstacle: report.as_ref() })
    };
    // Tag 0 seen square on, 3 m ahead and 0.3 m left: its fix is z* = 1 m out on its axis,
    // 2 m ahead, 0.3 m left.
    t += 0.1;
    fly(&mut m, t, 0.0, View::FarLeft(0), None);
    assert_eq!(m.state().name(), "track");
    // Carried 1.5 m right (a manoeuvre, a drift), the tag gone: the search starts.
    let mut said = vec![];
    while !matches!(m.state(), MissionState::Search { phase: SearchPhase::TurnToFix, .. }) {
        t += 0.1;
        said.extend(fly(&mut m, t, 1.5, View::Nothing, None).events.into_iter().map(|e| e.message));
        assert!(t < 30.0, "the full turn ends: {:?}", m.state());
    }
    let back = said.iter().find(|s| s.contains("square on")).expect("said where it flies");
    assert!(back.contains("flying 2.7 m at -42°"), "{back}");
    // It turns left toward the fix, 2 m ahead and 1.8 m left (42° at 0.4 rad/s: 1.8 s), then
    // flies the 2.7 m to it (5.4 s at 0.5 m/s, on clear maps), not the 0.8 m of a blind
    // relocation.
    let (mut turned, mut flown) = (0.0, 0.0);
    while !matches!(m.state(), MissionState::Search { phase: SearchPhase::SecondTurn, .. }) {
        t += 0.1;
        let sp = fly(&mut m, t, 1.5, View::Nothing, Some(ObstacleSide::Clear)).setpoint.expect("flying");
        turned += sp.yaw_rate_rad_s * 0.1;
        flown += sp.forward_m_s * 0.1;
        assert!(t < 50.0, "the leg ends: {:?}", m.state());
    }
    assert!((turned + 42f64.to_radians()).abs() < 0.05, "turned {turned} rad");
    assert!((flown - 2.69).abs() < 0.1, "flew {flown} m");
}

#[test]
fn a_view_of_the_tag_far_from_square_on_gives_no_fix() {
    use crate::avoidance::LocalPose;
    let mut m = mission_with(params(), true);
    let pose = Some(LocalPose::default());
    m.pose = pose;
    let goal = crate::ibvs::DesiredFeatures::facing(0.16, 1.0);
    let square = crate::ibvs::features(&goal.corners(), &goal).expect("features");
    m.note_tag_fix(0, &square);
    assert!(m.tag_fix.is_some(), "square on: a fix");
    m.tag_fix = None;
    let mut turned = square;
    turned.q[3] = 0.5;
    m.note_tag_fix(0, &turned);
    assert_eq!(m.tag_fix, None, "30° off square: none");
    m.pose = None;
    m.note_tag_fix(0, &square);
    assert_eq!(m.tag_fix, None, "no pose from the link: none");
}

#[test]
fn a_failed_search_looks_past_the_nearest_thing_ahead_then_turns_back_toward_it() {
    use crate::avoidance::LocalPose;
    let (mut m, _) = run(mission_with(params(), true).with_memory(MemoryParams::first_map_counts()), &to_search());
    m.search_heading = Some(0.0);
    let pose = Some(LocalPose::default());
    let vehicle = VehicleState { armed: true, offboard: true, landed: false, altitude_m: 1.0, pose };
    let fly = |m: &mut Mission, t: f64, report: Option<ObstacleReport>| {
        m.step(t, &StepInput { vehicle, tags: &[], obstacle: report.as_ref() })
    };
    // Near the full turn's end, one map shows something 23° right of where the search
    // began, on the hint's side (band 14 of 16 across the camera's 55°; 1350 / 900 = 1.5 m
    // deep, 1.6 m away).
    let mut scan = Scan::default();
    scan.bands[14] = Some(900.0);
    let (mut t, mut said) = (2.0, vec![]);
    while !matches!(m.state(), MissionState::Search { phase: SearchPhase::TurnToFix, .. }) {
        t += 0.1;
        let report =
            (t > 20.95 && t < 21.05).then(|| ObstacleReport { scan, ..report_at(t, ObstacleSide::Clear, None) });
        said.extend(fly(&mut m, t, report).events.into_iter().map(|e| e.message));
        assert!(t < 30.0, "the full turn ends: {:?}", m.state());
    }
    let why = said.iter().find(|s| s.contains("may hide it")).expect("said why it flies");
    assert!(why.contains("1.6 m away at 23° may hide it: flying 1.2 m at -67°"), "{why}");
    // Square across the line to it, on the side nearer the first heading: 67° left, then
    // 1.2 m (not the blind relocation's 0.8 m).
    let (mut turned, mut flown) = (0.0, 0.0);
    while !matches!(m.state(), MissionState::Search { phase: SearchPhase::SecondTurn, .. }) {
        t += 0.1;
        let sp = fly(&mut m, t, Some(report_at(t, ObstacleSide::Clear, None))).setpoint.expect("flying");
        turned += sp.yaw_rate_rad_s * 0.1;
        flown += sp.forward_m_s * 0.1;
        assert!(t < 40.0, "the leg ends: {:?}", m.state());
    }
    assert!((turned + 67.08f64.to_radians()).abs() < 0.05, "turned {turned} rad");
    assert!((flown - 1.2).abs() < 0.06, "flew {flown} m");
    // The thing is now on the right: the second turn starts that way.
    let sp = fly(&mut m, t + 0.1, None).setpoint.expect("flying");
    assert!(sp.yaw_rate_rad_s > 0.0, "turns back toward it: {sp:?}");
}

#[test]
fn with_nothing_near_on_the_hints_side_or_the_look_off_the_relocation_leg_goes_toward_the_hint() {
    use crate::avoidance::LocalPose;
    // Off-hint (gate 0's is right): band 1, 23° left; on the hint's side, band 14.
    for (look_m, band) in [(1.2, None), (1.2, Some(1)), (0.0, Some(14))] {
        let p = MissionParams { search_look_around_m: look_m, ..params() };
        let (mut m, _) = run(mission_with(p, true).with_memory(MemoryParams::first_map_counts()), &to_search());
        m.search_heading = Some(0.0);
        let vehicle = VehicleState { pose: Some(LocalPose::default()), ..to_search_vehicle() };
        let mut scan = Scan::default();
        if let Some(k) = band {
            scan.bands[k] = Some(900.0);
        }
        let mut t = 2.0;
        while t < 21.8 {
            t += 0.1;
            let report =
                (t > 20.95 && t < 21.05).then(|| ObstacleReport { scan, ..report_at(t, ObstacleSide::Clear, None) });
            m.step(t, &StepInput { vehicle, tags: &[], obstacle: report.as_ref() });
        }
        assert_eq!(phase(&m), Some(SearchPhase::Relocate { sidesteps: 0 }), "look {look_m} m: {:?}", m.state());
    }
}

fn to_search_vehicle() -> VehicleState {
    VehicleState { armed: true, offboard: true, landed: false, altitude_m: 1.0, pose: None }
}

#[test]
fn the_relocation_leg_passes_what_the_map_shows_beside_it_and_turns_from_what_is_on_it() {
    use crate::avoidance::LocalPose;
    let vehicle = VehicleState { pose: Some(LocalPose::default()), ..to_search_vehicle() };
    // Left of the view (band 1, 23° left) 1 m deep: 0.42 m beside the leg. Band 7, just
    // left of the axis: on it.
    for (band, flies) in [(1, true), (7, false)] {
        let (mut m, _) = run(mission_with(params(), true).with_memory(MemoryParams::first_map_counts()), &to_search());
        let mut t = 2.0;
        while phase(&m) != Some(SearchPhase::Relocate { sidesteps: 0 }) {
            t += 0.1;
            m.step(t, &StepInput { vehicle, tags: &[], obstacle: None });
            assert!(t < 25.0, "the full turn ends: {:?}", m.state());
        }
        let mut scan = Scan::default();
        scan.bands[band] = Some(1350.0);
        t += 0.1;
        let report = ObstacleReport { scan, ..report_at(t, ObstacleSide::Left, Some(40.0)) };
        let sp = m.step(t, &StepInput { vehicle, tags: &[], obstacle: Some(&report) }).setpoint.expect("flying");
        if flies {
            assert!(sp.forward_m_s > 0.0, "beside the leg: it flies on ({sp:?})");
            assert_eq!(phase(&m), Some(SearchPhase::Relocate { sidesteps: 0 }));
        } else {
            assert_eq!(sp, BodyVelocitySetpoint::HOLD);
            assert_eq!(phase(&m), Some(SearchPhase::Sidestep { away: SearchHint::Right, sidesteps: 1 }));
        }
    }
}

#[test]
fn a_sidestep_turns_wider_or_the_other_way_where_the_memory_holds_the_first_heading_blocked() {
    use crate::avoidance::LocalPose;
    let ahead = Scan { bands: std::array::from_fn(|k| (k == 7 || k == 8).then_some(1350.0 / 0.7)) };
    // Something 0.7 m out 45° right of the leg (and, second, also 90° right): seen near the
    // full turn's end, facing it (the memory keeps a point 15 s). The look is off, so the relocation leg follows.
    for (right_of_leg_deg, expect) in
        [(vec![45.0], (SearchHint::Right, 90.0)), (vec![45.0, 90.0], (SearchHint::Left, 45.0))]
    {
        let p = MissionParams { search_look_around_m: 0.0, ..params() };
        let (mut m, _) = run(mission_with(p, true).with_memory(MemoryParams::first_map_counts()), &to_search());
        let vehicle = VehicleState { pose: Some(LocalPose::default()), ..to_search_vehicle() };
        let mut t = 2.0;
        while t < 20.0 {
            t += 0.1;
            m.step(t, &StepInput { vehicle, tags: &[], obstacle: None });
        }
        for deg in &right_of_leg_deg {
            t += 0.1;
            let pose = Some(LocalPose { yaw_rad: f64::to_radians(*deg), ..LocalPose::default() });
            let report = ObstacleReport { scan: ahead, ..report_at(t, ObstacleSide::Clear, None) };
            let vehicle = VehicleState { pose, ..to_search_vehicle() };
            m.step(t, &StepInput { vehicle, tags: &[], obstacle: Some(&report) });
        }
        while phase(&m) != Some(SearchPhase::Relocate { sidesteps: 0 }) {
            t += 0.1;
            m.step(t, &StepInput { vehicle, tags: &[], obstacle: None });
            assert!(t < 25.0, "the full turn ends: {:?}", m.state());
        }
        // The map shows something ahead, left of centre: the plain sidestep turns 45° right,
        // onto the remembered point.
        t += 0.1;
        let report = report_at(t, ObstacleSide::Center, Some(40.0));
        let out = m.step(t, &StepInput { vehicle, tags: &[], obstacle: Some(&report) });
        let (away, deg) = expect;
        assert_eq!(phase(&m), Some(SearchPhase::Sidestep { away, sidesteps: 1 }), "{right_of_leg_deg:?}");
        let said = format!("relocation leg: turning {deg:.0}° {away:?}");
        assert!(out.events.iter().any(|e| e.message == said), "{said}: {:?}", out.events);
        let mut turned = 0.0;
        while phase(&m) != Some(SearchPhase::Relocate { sidesteps: 1 }) {
            t += 0.1;
            turned +=
                m.step(t, &StepInput { vehicle, tags: &[], obstacle: None }).setpoint.expect("sp").yaw_rate_rad_s * 0.1;
            assert!(t < 40.0, "the sidestep ends");
        }
        let want = if away == SearchHint::Left { -deg } else { deg };
        assert!((turned - f64::to_radians(want)).abs() < 0.05, "turned {turned} rad, {want}°");
    }
}
