//! Invariants of the pure core, over generated inputs (proptest): the moments of any convex
//! polygon, the servo's saturation, and the switching law once a failsafe is raised.

use common::avoidance::{DecisionParams, ManoeuvreParams, MaskAnalysis, ObstacleReport, ObstacleSide};
use common::ibvs::{DesiredFeatures, Gain, IbvsController, IbvsParams, Saturation};
use common::mission::{
    FailsafeAction, GatePlan, Mission, MissionParams, MissionState, OperatorCommand, PassPhase, SafetyAction,
    SearchHint, StepInput, TagObservation, VehicleRequest, VehicleState,
};
use common::moments::Moments;
use proptest::prelude::*;

/// A convex polygon: points on an ellipse at sorted angles, rotated and moved.
fn convex_polygon() -> impl Strategy<Value = Vec<(f64, f64)>> {
    (prop::collection::vec(0.0..std::f64::consts::TAU, 3..12), 0.01..2.0, 0.01..2.0, -1.0..1.0, -1.0..1.0, 0.0..3.2)
        .prop_map(|(mut angles, a, b, cx, cy, rot)| {
            angles.sort_by(f64::total_cmp);
            angles.dedup_by(|x, y| (*x - *y).abs() < 1e-3);
            let (s, c) = f64::sin_cos(rot);
            angles
                .iter()
                .map(|t| {
                    let (x, y) = (a * t.cos(), b * t.sin());
                    (cx + c * x - s * y, cy + s * x + c * y)
                })
                .collect()
        })
        .prop_filter("at least three distinct vertices", |p: &Vec<(f64, f64)>| p.len() >= 3)
}

fn shoelace(p: &[(f64, f64)]) -> f64 {
    let n = p.len();
    (0..n).map(|i| p[i].0 * p[(i + 1) % n].1 - p[(i + 1) % n].0 * p[i].1).sum::<f64>().abs() / 2.0
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    /// Area is the shoelace area, the centroid lies inside the polygon's bounding box, the
    /// second central moments form a positive semi-definite matrix, and neither the vertex
    /// order, the starting vertex nor a translation changes what they should not.
    #[test]
    fn moments_of_a_convex_polygon(p in convex_polygon(), shift in 0..12usize, dx in -2.0..2.0f64, dy in -2.0..2.0f64) {
        let m = Moments::of_polygon(&p);
        let area = shoelace(&p);
        prop_assert!(m.m00 >= 0.0);
        prop_assert!((m.m00 - area).abs() <= 1e-9 * (1.0 + area));
        if area > 1e-9 {
            let (xg, yg) = (m.m10 / m.m00, m.m01 / m.m00);
            let (x0, x1) = p.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |b, v| (b.0.min(v.0), b.1.max(v.0)));
            let (y0, y1) = p.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |b, v| (b.0.min(v.1), b.1.max(v.1)));
            prop_assert!(xg >= x0 - 1e-9 && xg <= x1 + 1e-9 && yg >= y0 - 1e-9 && yg <= y1 + 1e-9);
            let mu20 = m.m20 - m.m10 * xg;
            let mu02 = m.m02 - m.m01 * yg;
            let mu11 = m.m11 - m.m10 * yg;
            let scale = m.m20.abs() + m.m02.abs() + 1e-12;
            prop_assert!(mu20 >= -1e-9 * scale && mu02 >= -1e-9 * scale);
            prop_assert!(mu20 * mu02 - mu11 * mu11 >= -1e-9 * scale * scale);
            // Reversed and rotated vertex order: the same moments.
            let mut q: Vec<(f64, f64)> = p.iter().rev().copied().collect();
            let n = q.len();
            q.rotate_left(shift % n);
            let r = Moments::of_polygon(&q);
            for (a, b) in [(m.m00, r.m00), (m.m10, r.m10), (m.m01, r.m01), (m.m20, r.m20), (m.m11, r.m11), (m.m02, r.m02)] {
                prop_assert!((a - b).abs() <= 1e-9 * (1.0 + a.abs()), "{a} vs {b}");
            }
            // Translation moves the centroid and keeps the area.
            let moved: Vec<(f64, f64)> = p.iter().map(|(x, y)| (x + dx, y + dy)).collect();
            let t = Moments::of_polygon(&moved);
            prop_assert!((t.m00 - m.m00).abs() <= 1e-9 * (1.0 + m.m00));
            prop_assert!((t.m10 / t.m00 - (xg + dx)).abs() <= 1e-6);
            prop_assert!((t.m01 / t.m00 - (yg + dy)).abs() <= 1e-6);
        }
    }

    /// Whatever the tag looks like and whatever the gain, no commanded axis exceeds its limit.
    #[test]
    fn the_servo_never_exceeds_its_saturation(
        p in convex_polygon().prop_filter("four corners", |p: &Vec<(f64, f64)>| p.len() >= 4),
        scale in 0.01..0.5f64,
        lambda in 0.01..20.0f64,
        limits in (0.01..3.0f64, 0.01..3.0f64, 0.01..3.0f64, 0.01..3.0f64),
    ) {
        let corners = [0, p.len() / 4, p.len() / 2, 3 * p.len() / 4].map(|i| (p[i].0 * scale, p[i].1 * scale));
        let saturation = Saturation { lateral_m_s: limits.0, vertical_m_s: limits.1, forward_m_s: limits.2, yaw_rate_rad_s: limits.3 };
        let params = IbvsParams { gain: Gain::Constant { lambda }, saturation, ..IbvsParams::default() };
        let ctl = IbvsController::new(params, DesiredFeatures::facing(0.16, 1.2)).expect("controller");
        if let Ok(out) = ctl.step(&corners) {
            let t = out.twist;
            prop_assert!(t.vx_m_s.abs() <= limits.0 && t.vy_m_s.abs() <= limits.1);
            prop_assert!(t.vz_m_s.abs() <= limits.2 && t.wy_rad_s.abs() <= limits.3);
            prop_assert!(t.vx_m_s.is_finite() && t.vy_m_s.is_finite() && t.vz_m_s.is_finite() && t.wy_rad_s.is_finite());
        }
    }
}

/// What the world does to the mission in one step, with no operator involved.
#[derive(Debug, Clone)]
enum Event {
    Step {
        armed: bool,
        offboard: bool,
        landed: bool,
        altitude_m: f64,
        tag: Option<u32>,
        obstacle: Option<ObstacleSide>,
    },
    Failsafe,
}

fn event() -> impl Strategy<Value = Event> {
    let side = prop_oneof![
        Just(ObstacleSide::Clear),
        Just(ObstacleSide::Left),
        Just(ObstacleSide::Right),
        Just(ObstacleSide::Center)
    ];
    prop_oneof![
        8 => (any::<bool>(), any::<bool>(), any::<bool>(), 0.0..3.0f64, prop::option::of(0..3u32), prop::option::of(side))
            .prop_map(|(armed, offboard, landed, altitude_m, tag, obstacle)| Event::Step { armed, offboard, landed, altitude_m, tag, obstacle }),
        1 => Just(Event::Failsafe),
    ]
}

fn plan(action: FailsafeAction) -> Mission {
    let gates = vec![GatePlan::standard(0, 0.16, SearchHint::Right), GatePlan::standard(1, 0.16, SearchHint::Left)];
    let p = MissionParams { gates, failsafe: action, ..MissionParams::default() };
    Mission::new(
        p,
        IbvsParams::default(),
        DecisionParams { persistence: 1, ..DecisionParams::default() },
        ManoeuvreParams::default(),
        true,
    )
    .expect("mission")
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Once a failsafe is raised, no event but an operator's brings the mission back to
    /// flying its plan: it lands (or holds), or stops when PX4 takes over, and it never asks
    /// to arm or to enter OFFBOARD again. In a pass's forward leg the landing may wait for
    /// the leg's end (the vehicle is in the gate), and nothing else.
    #[test]
    fn a_failsafe_state_is_left_only_by_an_operator(
        hold in any::<bool>(),
        before in 0..40usize,
        events in prop::collection::vec(event(), 1..120),
    ) {
        let action = if hold { FailsafeAction::Hold } else { FailsafeAction::Land };
        let mut m = plan(action);
        let fly = VehicleState { armed: true, offboard: true, landed: false, altitude_m: 1.0, pose: None };
        let tag = DesiredFeatures { a_star: 0.002, ..DesiredFeatures::facing(0.16, 1.2) };
        let seen = [TagObservation { id: 0, corners: tag.corners() }];
        m.command(0.0, OperatorCommand::Start).expect("start");
        let mut t = 0.0;
        for k in 0..before + 3 {
            t += 0.033;
            let tags = if k > 2 { &seen[..] } else { &[][..] };
            m.step(t, &StepInput { vehicle: fly, tags, obstacle: None });
        }
        prop_assume!(matches!(m.state(), MissionState::Search { .. } | MissionState::Track { .. } | MissionState::Pass { .. } | MissionState::Avoid { .. } | MissionState::Takeoff));
        prop_assert!(m.failsafe(t, SafetyAction::from(action), "test"));
        let allowed = |m: &Mission| {
            let put_off = m.landing_put_off().is_some()
                && matches!(m.state(), MissionState::Pass { phase: PassPhase::Forward, .. });
            put_off || matches!(m.state(), MissionState::Land { .. } | MissionState::Done { .. } | MissionState::Hold { .. } | MissionState::Stopped { .. })
        };
        prop_assert!(allowed(&m), "{:?}", m.state());
        for (k, e) in events.into_iter().enumerate() {
            t += 0.033;
            match e {
                Event::Failsafe => {
                    // Any action, the table's escalation or not: none leaves the failsafe.
                    m.failsafe(t, [SafetyAction::Hold, SafetyAction::Land, SafetyAction::Kill][k % 3], "again");
                }
                Event::Step { armed, offboard, landed, altitude_m, tag, obstacle } => {
                    let vehicle = VehicleState { armed, offboard, landed, altitude_m, pose: None };
                    let tags: Vec<TagObservation> = tag.map(|id| TagObservation { id, corners: seen[0].corners }).into_iter().collect();
                    let report = obstacle.map(|side| ObstacleReport { frame_time_s: t, side, analysis: MaskAnalysis::default(), watch: Default::default(), scan: Default::default(), opening: None });
                    let out = m.step(t, &StepInput { vehicle, tags: &tags, obstacle: report.as_ref() });
                    prop_assert!(
                        !out.requests.iter().any(|r| matches!(r, VehicleRequest::Arm | VehicleRequest::StartOffboard)),
                        "{:?}", out.requests
                    );
                }
            }
            prop_assert!(allowed(&m), "left the failsafe for {:?}", m.state());
        }
    }
}
