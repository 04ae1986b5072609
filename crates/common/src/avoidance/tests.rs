//! Tests of the mask, the classification and the LOCK/UNLOCK policy.

use super::*;
use crate::frames::BodyVelocitySetpoint;

const W: usize = 64;
const H: usize = 48;

/// A synthetic inverse-depth map: background 1.0, a near blob of 5.0 over columns
/// `cols` and rows `rows`.
fn blob(cols: std::ops::Range<usize>, rows: std::ops::Range<usize>) -> Vec<f32> {
    let mut m = vec![1.0f32; W * H];
    for v in rows {
        for u in cols.clone() {
            m[v * W + u] = 5.0;
        }
    }
    m
}

fn normalized() -> MaskParams {
    MaskParams { threshold: Threshold::Normalized(0.7), ..MaskParams::default() }
}

fn side_of(map: &[f32]) -> ObstacleSide {
    classify(&analyze(map, W, H, &normalized()), &DecisionParams::default())
}

#[test]
fn classification_table() {
    let cases: &[(&str, Vec<f32>, ObstacleSide)] = &[
        ("empty", vec![1.0; W * H], ObstacleSide::Clear),
        ("tiny speck", blob(30..32, 10..12), ObstacleSide::Clear),
        ("left post", blob(4..16, 0..38), ObstacleSide::Left),
        ("right post", blob(48..60, 0..38), ObstacleSide::Right),
        ("centre post", blob(26..38, 0..38), ObstacleSide::Center),
        ("wall filling the view", blob(0..60, 0..38), ObstacleSide::Center),
        ("only in the ignored floor band", blob(0..64, 40..48), ObstacleSide::Clear),
    ];
    for (name, map, want) in cases {
        assert_eq!(side_of(map), *want, "{name}");
    }
}

#[test]
fn analysis_measures_fraction_centroid_and_thirds() {
    let map = blob(4..16, 0..38);
    let a = analyze(&map, W, H, &normalized());
    let analysed = (W * 39) as f64; // rows 0..ceil(0.8 * 48) = 39
    assert!((a.white_fraction - (12.0 * 38.0) / analysed).abs() < 1e-12);
    let (cu, cv) = a.centroid_px.expect("set");
    assert!((cu - 9.5).abs() < 1e-12 && (cv - 18.5).abs() < 1e-12);
    assert_eq!(a.thirds, [1.0, 0.0, 0.0]);
    // The one-pass analysis agrees with the explicit mask.
    let mask = obstacle_mask(&map, W, H, &normalized());
    assert_eq!(mask.iter().filter(|m| **m).count(), 12 * 38);
}

#[test]
fn raw_threshold_is_the_papers_tau() {
    let mut map = vec![500.0f32; W * H];
    for v in 0..30 {
        for u in 0..10 {
            map[v * W + u] = 950.0;
        }
    }
    let p = MaskParams::default();
    assert_eq!(p.threshold, Threshold::Raw(900.0), "the paper's tau is the default");
    let a = analyze(&map, W, H, &p);
    assert_eq!(classify(&a, &DecisionParams::default()), ObstacleSide::Left);
    map.iter_mut().for_each(|v| *v = v.min(899.0));
    assert_eq!(analyze(&map, W, H, &p).centroid_px, None);
}

#[test]
fn persistence_needs_consecutive_agreement() {
    let mut f = PersistenceFilter::new(3);
    let seq = [
        (ObstacleSide::Left, ObstacleSide::Clear),
        (ObstacleSide::Left, ObstacleSide::Clear),
        (ObstacleSide::Right, ObstacleSide::Clear),
        (ObstacleSide::Left, ObstacleSide::Clear),
        (ObstacleSide::Left, ObstacleSide::Clear),
        (ObstacleSide::Left, ObstacleSide::Left),
        (ObstacleSide::Clear, ObstacleSide::Left),
    ];
    for (i, (input, want)) in seq.iter().enumerate() {
        assert_eq!(f.update(*input), *want, "frame {i}");
    }
}

fn report(t: f64, side: ObstacleSide) -> ObstacleReport {
    ObstacleReport {
        frame_time_s: t,
        side,
        analysis: MaskAnalysis::default(),
        watch: Watch::default(),
        scan: Scan::default(),
        opening: None,
    }
}

#[test]
fn lock_holds_off_new_decisions_until_the_manoeuvre_ends() {
    let mp = ManoeuvreParams::default();
    let mut p = AvoidancePolicy::new(DecisionParams { persistence: 2, ..DecisionParams::default() }, mp);
    assert_eq!(p.on_report(0.0, &report(0.0, ObstacleSide::Left)), None, "one frame is not enough");
    assert_eq!(p.on_report(0.1, &report(0.1, ObstacleSide::Left)), Some(Manoeuvre::TurnRightThenForward));
    assert!(p.lock_state().is_locked());
    // Turning right first.
    match p.command(0.2) {
        AvoidanceCommand::Manoeuvre { setpoint, .. } => {
            assert!(setpoint.yaw_rate_rad_s > 0.0 && setpoint.forward_m_s == 0.0)
        }
        other => panic!("expected a manoeuvre, got {other:?}"),
    }
    // A RIGHT obstacle while locked is ignored, however persistent.
    for k in 0..10 {
        let t = 0.3 + 0.1 * k as f64;
        assert_eq!(p.on_report(t, &report(t, ObstacleSide::Right)), None);
    }
    assert_eq!(p.ignored_while_locked, 10);
    // Then forward.
    match p.command(0.1 + mp.turn_s + 0.5) {
        AvoidanceCommand::Manoeuvre { setpoint, .. } => {
            assert!(setpoint.forward_m_s > 0.0 && setpoint.yaw_rate_rad_s == 0.0)
        }
        other => panic!("expected a manoeuvre, got {other:?}"),
    }
    let end = 0.1 + mp.turn_s + mp.forward_s;
    assert_eq!(p.command(end), AvoidanceCommand::Completed { manoeuvre: Manoeuvre::TurnRightThenForward });
    assert_eq!(p.lock_state(), LockState::Unlocked);
    assert_eq!(p.command(end + 0.1), AvoidanceCommand::Free);
    // After UNLOCK a new decision needs its own persistence again.
    assert_eq!(p.on_report(end + 0.1, &report(end + 0.1, ObstacleSide::Right)), None);
    assert_eq!(p.on_report(end + 0.2, &report(end + 0.2, ObstacleSide::Right)), Some(Manoeuvre::TurnLeftThenForward));
}

#[test]
fn an_obstacle_ahead_of_the_forward_leg_stops_it() {
    let mp = ManoeuvreParams::default();
    let mut p = AvoidancePolicy::new(DecisionParams { persistence: 2, ..DecisionParams::default() }, mp);
    // A near obstacle fills much of the mask; a far one in the centre band does not stop the leg.
    let report = |t: f64, side: ObstacleSide| ObstacleReport {
        frame_time_s: t,
        side,
        analysis: MaskAnalysis { white_fraction: 0.4, ..MaskAnalysis::default() },
        watch: Watch::default(),
        scan: Scan::default(),
        opening: None,
    };
    let far = ObstacleReport {
        analysis: MaskAnalysis { white_fraction: 0.1, ..MaskAnalysis::default() },
        ..report(0.0, ObstacleSide::Center)
    };
    p.on_report(0.0, &report(0.0, ObstacleSide::Left));
    assert_eq!(p.on_report(0.1, &report(0.1, ObstacleSide::Left)), Some(Manoeuvre::TurnRightThenForward));
    // CENTER during the turn (the view sweeps) is ignored, as is a frame of the turn
    // reported in the leg and a single CENTER in the leg.
    assert_eq!(p.on_report(0.5, &report(0.5, ObstacleSide::Center)), None);
    assert_eq!(p.on_report(0.6, &report(0.6, ObstacleSide::Center)), None);
    let leg = 0.1 + mp.turn_s;
    assert_eq!(p.on_report(leg + 0.1, &report(leg - 0.1, ObstacleSide::Center)), None, "a frame of the turn");
    let far_in_leg = |t: f64| ObstacleReport { frame_time_s: t, ..far };
    assert_eq!(p.on_report(leg + 0.15, &far_in_leg(leg + 0.1)), None, "far");
    assert_eq!(p.on_report(leg + 0.2, &far_in_leg(leg + 0.15)), None, "far, twice");
    assert_eq!(p.on_report(leg + 0.3, &report(leg + 0.2, ObstacleSide::Center)), None, "one is not enough");
    assert_eq!(p.on_report(leg + 0.5, &report(leg + 0.4, ObstacleSide::Right)), None, "a side resets the count");
    // An obstacle on the right of the leg: the leg drifts left, until the right is clear.
    let drift = |p: &mut AvoidancePolicy, t: f64| match p.command(t) {
        AvoidanceCommand::Manoeuvre { setpoint, .. } => setpoint.right_m_s,
        other => panic!("{other:?}"),
    };
    assert_eq!(drift(&mut p, leg + 0.55), -mp.sidestep_m_s);
    assert_eq!(p.on_report(leg + 0.6, &report(leg + 0.55, ObstacleSide::Clear)), None);
    assert_eq!(drift(&mut p, leg + 0.62), 0.0);
    assert_eq!(p.on_report(leg + 0.7, &report(leg + 0.6, ObstacleSide::Center)), None);
    assert_eq!(p.legs_stopped, 0);
    // Twice in a row: the leg stops and the vehicle backs off along it, still LOCKED.
    let t = leg + 0.9;
    assert_eq!(p.on_report(t, &report(leg + 0.8, ObstacleSide::Center)), Some(Manoeuvre::BackOff));
    assert_eq!(p.legs_stopped, 1);
    assert_eq!(p.lock_state(), LockState::Locked { manoeuvre: Manoeuvre::BackOff, since_s: t });
    let back = BodyVelocitySetpoint { forward_m_s: -mp.forward_m_s, ..BodyVelocitySetpoint::HOLD };
    assert_eq!(p.command(t + 0.1), AvoidanceCommand::Manoeuvre { manoeuvre: Manoeuvre::BackOff, setpoint: back });
    // The back-off is not stopped again, and it runs to its end.
    assert_eq!(p.on_report(t + 0.3, &report(t + 0.2, ObstacleSide::Center)), None);
    assert_eq!(p.on_report(t + 0.5, &report(t + 0.4, ObstacleSide::Center)), None);
    assert_eq!(p.command(t + mp.hold_s), AvoidanceCommand::Completed { manoeuvre: Manoeuvre::BackOff });
}

#[test]
fn a_second_centre_in_a_row_turns_away_from_the_heavier_side() {
    let mp = ManoeuvreParams::default();
    let mut p = AvoidancePolicy::new(DecisionParams { persistence: 1, ..DecisionParams::default() }, mp);
    let centre = |t: f64, thirds: [f64; 3]| ObstacleReport {
        frame_time_s: t,
        side: ObstacleSide::Center,
        analysis: MaskAnalysis { thirds, ..MaskAnalysis::default() },
        watch: Watch::default(),
        scan: Scan::default(),
        opening: None,
    };
    assert_eq!(p.on_report(0.0, &centre(0.0, [0.3, 0.5, 0.2])), Some(Manoeuvre::Hold));
    assert_eq!(p.command(mp.hold_s), AvoidanceCommand::Completed { manoeuvre: Manoeuvre::Hold });
    // Still CENTER, more of it on the left: turn right.
    let t = mp.hold_s + 0.1;
    assert_eq!(p.on_report(t, &centre(t, [0.3, 0.5, 0.2])), Some(Manoeuvre::TurnRightThenForward));
    assert_eq!(p.centre_escapes, 1);
    let end = t + mp.turn_s + mp.forward_s;
    assert!(matches!(p.command(end), AvoidanceCommand::Completed { .. }));
    // After the turn a CENTER holds first again; a CLEAR between resets the count too.
    assert_eq!(p.on_report(end + 0.1, &centre(end + 0.1, [0.1, 0.5, 0.4])), Some(Manoeuvre::Hold));
    let t2 = end + 0.1 + mp.hold_s;
    assert!(matches!(p.command(t2), AvoidanceCommand::Completed { .. }));
    assert_eq!(p.on_report(t2 + 0.1, &report(t2 + 0.1, ObstacleSide::Clear)), None);
    assert_eq!(p.on_report(t2 + 0.2, &centre(t2 + 0.2, [0.1, 0.5, 0.4])), Some(Manoeuvre::Hold));
    let t3 = t2 + 0.2 + mp.hold_s;
    assert!(matches!(p.command(t3), AvoidanceCommand::Completed { .. }));
    // More on the right: turn left.
    assert_eq!(p.on_report(t3 + 0.1, &centre(t3 + 0.1, [0.1, 0.5, 0.4])), Some(Manoeuvre::TurnLeftThenForward));
}

#[test]
fn centre_holds_and_stale_reports_are_dropped() {
    let mp = ManoeuvreParams::default();
    let mut p = AvoidancePolicy::new(DecisionParams { persistence: 1, ..DecisionParams::default() }, mp);
    assert_eq!(p.on_report(5.0, &report(1.0, ObstacleSide::Center)), None, "4 s old");
    assert_eq!(p.stale_reports, 1);
    assert_eq!(p.on_report(5.0, &report(4.9, ObstacleSide::Center)), Some(Manoeuvre::Hold));
    assert_eq!(
        p.command(5.5),
        AvoidanceCommand::Manoeuvre { manoeuvre: Manoeuvre::Hold, setpoint: BodyVelocitySetpoint::HOLD }
    );
    assert_eq!(p.command(5.0 + mp.hold_s), AvoidanceCommand::Completed { manoeuvre: Manoeuvre::Hold });
}

/// A gate 1.5 m away (inverse depth 1000: tag and frame in one plane) with its tag in the
/// middle and its posts at the image's left and right, and a cylinder at `cylinder`'s
/// inverse depth over the columns 40..46 (none when 0).
fn gate_view(cylinder: f32) -> (Vec<f32>, Region) {
    let mut m = vec![100.0f32; W * H];
    for v in 0..H {
        for u in (0..6).chain(W - 6..W) {
            m[v * W + u] = 1000.0; // the posts
        }
        for u in 28..36 {
            if (18..26).contains(&v) {
                m[v * W + u] = 1000.0; // the tag's panel
            }
        }
        if cylinder > 0.0 {
            for u in 40..46 {
                m[v * W + u] = cylinder;
            }
        }
    }
    let tag = Region {
        u0: 28.0 / W as f64,
        v0: 18.0 / H as f64,
        u1: 36.0 / W as f64,
        v1: 26.0 / H as f64,
        inverse_depth_slope: 0.0,
        gate_columns: None,
    };
    (m, tag)
}

#[test]
fn the_gate_flown_to_is_not_an_obstacle() {
    let p = MaskParams { threshold: Threshold::Raw(900.0), ..MaskParams::default() };
    let (m, tag) = gate_view(0.0);
    assert!(analyze(&m, W, H, &p).white_fraction > 0.1, "without the tag, its posts are near");
    let a = analyze_toward(&m, W, H, &p, Some(tag));
    assert_eq!(a.white_fraction, 0.0, "in the gate's plane: not in the way");
    assert_eq!(classify(&a, &DecisionParams::default()), ObstacleSide::Clear);
}

#[test]
fn a_cylinder_short_of_the_gate_still_is() {
    let p = MaskParams { threshold: Threshold::Raw(900.0), ..MaskParams::default() };
    let (m, tag) = gate_view(2500.0);
    let a = analyze_toward(&m, W, H, &p, Some(tag));
    assert!(a.white_fraction > 0.05, "{a:?}");
    assert_eq!(classify(&a, &DecisionParams::default()), ObstacleSide::Right);
    // The mask pictured (the recording's) is the one measured: the cylinder's columns only.
    let mask = mask_toward(&m, W, H, &p, Some(tag));
    let set: Vec<usize> = (0..W * H).filter(|&i| mask[i]).collect();
    assert!(set.iter().all(|i| (40..46).contains(&(i % W))), "only the cylinder");
    assert!((set.len() as f64 / (W * 39) as f64 - a.white_fraction).abs() < 1e-12);
    // Beyond the gate (farther than the tag): not in the way either.
    let (m, tag) = gate_view(950.0);
    assert_eq!(analyze_toward(&m, W, H, &p, Some(tag)).white_fraction, 0.0);
    // Turned off, the posts count again.
    let off = MaskParams { gate_margin: -1.0, ..p };
    assert!(analyze_toward(&m, W, H, &off, Some(tag)).white_fraction > 0.1);
}

#[test]
fn the_gate_depth_is_the_median_of_the_tag_s_middle() {
    let (m, tag) = gate_view(0.0);
    assert_eq!(gate_inverse_depth(&m, W, H, tag), Some(1000.0));
    let off_map = Region { u0: 1.2, v0: 1.2, u1: 1.5, v1: 1.5, inverse_depth_slope: 0.0, gate_columns: None };
    assert_eq!(gate_inverse_depth(&m, W, H, off_map), None);
    let mut nan = m.clone();
    nan[22 * W + 32] = f32::NAN;
    assert_eq!(gate_inverse_depth(&nan, W, H, tag), None);
}

/// A square tag of edge `s` m, `d` m ahead and `x` m right of a pinhole camera (f = 300 px,
/// 640 x 480), its plane turned `phi` rad about the vertical (its right side farther for
/// phi > 0): the corners in pixels, around the quad, and the plane's inverse depth at
/// image column `u` (px).
fn oblique_tag(s: f64, d: f64, x: f64, phi: f64) -> ([[f64; 2]; 4], impl Fn(f64) -> f64) {
    let (f, cx, cy) = (300.0, 320.0, 240.0);
    let project = |p: [f64; 3]| [cx + f * p[0] / p[2], cy + f * p[1] / p[2]];
    let corner = |a: f64, b: f64| project([x + a * s / 2.0 * phi.cos(), b * s / 2.0, d + a * s / 2.0 * phi.sin()]);
    let corners = [corner(-1.0, -1.0), corner(1.0, -1.0), corner(1.0, 1.0), corner(-1.0, 1.0)];
    // n . X = n . C with n = (-sin phi, 0, cos phi): 1/z = n . (x, y, 1) / n . C.
    let nc = -phi.sin() * x + phi.cos() * d;
    let inverse_depth = move |u: f64| (-phi.sin() * (u - cx) / f + phi.cos()) / nc;
    (corners, inverse_depth)
}

#[test]
fn the_tag_s_edges_give_the_tilt_of_the_gate_plane() {
    for (d, x, phi) in [(1.7, 0.0, 0.8), (2.5, 0.4, -0.6), (1.6, -0.3, 1.0), (3.0, 0.0, 0.0)] {
        let (corners, truth) = oblique_tag(0.16, d, x, phi);
        let r = Region::of_tag(&corners, 640, 480);
        let mid_px = (r.u0 + r.u1) / 2.0 * 640.0;
        // At the gate's posts, half a metre either side of the tag.
        for post in [-0.53, 0.53] {
            let p = [x + post * phi.cos(), 0.0, d + post * phi.sin()];
            let u_px = 320.0 + 300.0 * p[0] / p[2];
            let want = truth(u_px) / truth(mid_px);
            let got = r.plane_ratio(u_px / 640.0);
            assert!((got - want).abs() < 0.03 * want, "d {d} phi {phi} post {post}: {got} vs {want}");
        }
        if phi == 0.0 {
            assert!(r.inverse_depth_slope.abs() < 1e-9, "square on: {r:?}");
        }
    }
    // A tag turned 45° in its plane has no vertical edges: no tilt is guessed.
    let diamond = [[100.0, 50.0], [150.0, 100.0], [100.0, 150.0], [50.0, 100.0]];
    assert_eq!(Region::of_tag(&diamond, 640, 480).inverse_depth_slope, 0.0);
}

/// The gate of [`gate_view`] turned so that its left side is nearer: inverse depth 1000
/// at the tag, rising by `slope` per unit of width to the left; the cylinder as there.
fn oblique_gate_view(slope: f64, cylinder: f32) -> (Vec<f32>, Region) {
    let (mut m, tag) = gate_view(cylinder);
    let mid = (tag.u0 + tag.u1) / 2.0;
    let plane = |u: usize| 1000.0 * (1.0 - slope * ((u as f64 + 0.5) / W as f64 - mid)) as f32;
    for v in 0..H {
        for u in (0..6).chain(W - 6..W) {
            m[v * W + u] = plane(u);
        }
    }
    (m, Region { inverse_depth_slope: -slope, ..tag })
}

#[test]
fn a_gate_seen_obliquely_is_not_an_obstacle_on_its_near_side() {
    let p = MaskParams { threshold: Threshold::Raw(900.0), ..MaskParams::default() };
    // The near post about 1.3 times the tag's inverse depth (a 50° view from 1.7 m).
    let (m, tag) = oblique_gate_view(0.6, 0.0);
    let square = Region { inverse_depth_slope: 0.0, ..tag };
    let flat = analyze_toward(&m, W, H, &p, Some(square));
    assert!(flat.white_fraction > 0.05, "taken square on, the near post is nearer than the tag: {flat:?}");
    assert_eq!(classify(&flat, &DecisionParams::default()), ObstacleSide::Left);
    let tilted = analyze_toward(&m, W, H, &p, Some(tag));
    assert_eq!(tilted.white_fraction, 0.0, "in the tilted plane: {tilted:?}");
    // A cylinder in front of the tilted plane still is an obstacle.
    let (m, tag) = oblique_gate_view(0.6, 2500.0);
    let a = analyze_toward(&m, W, H, &p, Some(tag));
    assert_eq!(classify(&a, &DecisionParams::default()), ObstacleSide::Right, "{a:?}");
    let mask = mask_toward(&m, W, H, &p, Some(tag));
    assert!((0..W * H).filter(|&i| mask[i]).all(|i| (40..46).contains(&(i % W))), "only the cylinder");
}

/// A scan with one band at `depth_m` (the default memory's units).
fn scan_at(band: usize, depth_m: f64) -> Scan {
    let mut scan = Scan::default();
    scan.bands[band] = Some((MemoryParams::default().inverse_depth_scale / depth_m) as f32);
    scan
}

fn remembering() -> AvoidancePolicy {
    AvoidancePolicy::new(DecisionParams { persistence: 2, ..DecisionParams::default() }, ManoeuvreParams::default())
        .with_memory(MemoryParams::first_map_counts())
}

#[test]
fn a_turn_into_something_remembered_turns_the_other_way() {
    let mut p = remembering();
    let origin = LocalPose::default();
    // Something 1 m out, 20° right: a right turn's leg would fly into it.
    let left = |t: f64| ObstacleReport { scan: scan_at(12, 1.0), ..report(t, ObstacleSide::Left) };
    for (k, t) in [0.0, 0.1].into_iter().enumerate() {
        p.track_pose(t, origin);
        p.remember(&left(t));
        let decided = p.on_report(t, &left(t));
        assert_eq!(decided, (k == 1).then_some(Manoeuvre::TurnLeftThenForward), "report {k}");
    }
    assert_eq!(p.memory_swaps, 1);
    assert!(p.take_memory_note().is_some_and(|n| n.contains("TurnRightThenForward's leg blocked")));
    // Without the memory the paper's rule turns right.
    let mut plain = AvoidancePolicy::new(
        DecisionParams { persistence: 2, ..DecisionParams::default() },
        ManoeuvreParams::default(),
    );
    plain.on_report(0.0, &left(0.0));
    assert_eq!(plain.on_report(0.1, &left(0.1)), Some(Manoeuvre::TurnRightThenForward));
}

#[test]
fn something_remembered_ahead_of_a_forward_leg_stops_it_and_the_back_off_ends_before_what_is_behind() {
    let mp = ManoeuvreParams::default();
    let mut p = remembering();
    let origin = LocalPose::default();
    p.track_pose(0.0, origin);
    p.on_report(0.0, &report(0.0, ObstacleSide::Left));
    assert_eq!(p.on_report(0.1, &report(0.1, ObstacleSide::Left)), Some(Manoeuvre::TurnRightThenForward));
    let in_leg = 0.1 + mp.turn_s + 0.2;
    p.track_pose(in_leg, origin);
    assert!(matches!(p.command(in_leg), AvoidanceCommand::Manoeuvre { setpoint, .. } if setpoint.forward_m_s > 0.0));
    // A post 0.5 m ahead, too near and too thin for the map's mask to stop the leg.
    p.remember(&ObstacleReport { scan: scan_at(8, 0.5), ..report(in_leg, ObstacleSide::Clear) });
    match p.command(in_leg + 0.05) {
        AvoidanceCommand::Manoeuvre { manoeuvre: Manoeuvre::BackOff, setpoint } => assert!(setpoint.forward_m_s < 0.0),
        other => panic!("expected a back-off, got {other:?}"),
    }
    assert_eq!((p.memory_stops, p.stopped_turn()), (1, Some(Manoeuvre::TurnRightThenForward)));
    // The gate just flown through, 0.4 m behind (seen facing back), ends the back-off.
    let back = LocalPose { yaw_rad: std::f64::consts::PI, ..origin };
    let t = in_leg + 0.1;
    p.track_pose(t, back);
    p.remember(&ObstacleReport { scan: scan_at(8, 0.4), ..report(t, ObstacleSide::Clear) });
    p.track_pose(t + 0.05, origin);
    assert_eq!(p.command(t + 0.05), AvoidanceCommand::Completed { manoeuvre: Manoeuvre::BackOff });
}

#[test]
fn a_sidestep_does_not_slide_into_something_remembered_beside() {
    let mp = ManoeuvreParams::default();
    let mut p = remembering();
    let origin = LocalPose::default();
    turn_right_at_origin(&mut p);
    let in_leg = 0.1 + mp.turn_s + 0.1;
    // The leg sees the obstacle on its left: it would slide right...
    p.on_report(in_leg, &report(in_leg, ObstacleSide::Left));
    let slide = |p: &mut AvoidancePolicy, t: f64| match p.command(t) {
        AvoidanceCommand::Manoeuvre { setpoint, .. } => setpoint.right_m_s,
        other => panic!("expected a manoeuvre, got {other:?}"),
    };
    assert!(slide(&mut p, in_leg + 0.01) > 0.0);
    // ...but for a cylinder 0.3 m to its right, seen before it turned (facing right).
    let right = LocalPose { yaw_rad: std::f64::consts::FRAC_PI_2, ..origin };
    p.track_pose(in_leg + 0.02, right);
    p.remember(&ObstacleReport { scan: scan_at(8, 0.3), ..report(in_leg + 0.02, ObstacleSide::Clear) });
    p.track_pose(in_leg + 0.03, origin);
    assert_eq!(slide(&mut p, in_leg + 0.03), 0.0);
}

#[test]
fn a_forward_leg_ends_once_what_it_turned_from_is_behind_it() {
    let leg_s = 0.1 + ManoeuvreParams::default().turn_s;
    let origin = LocalPose::default();
    // Turned right from something on the left; the turn leaves it 0.9 m ahead, on the
    // left of the leg's track. `north_m` is how far the leg has flown.
    let fly = |p: &mut AvoidancePolicy, t: f64, north_m: f64| {
        p.track_pose(t, LocalPose { north_m, ..origin });
        p.command(t)
    };
    let start = |params: ManoeuvreParams| {
        let mut p = AvoidancePolicy::new(DecisionParams { persistence: 2, ..DecisionParams::default() }, params)
            .with_memory(MemoryParams::first_map_counts());
        turn_right_at_origin(&mut p);
        p.track_pose(leg_s, origin);
        p.remember(&ObstacleReport { scan: scan_at(2, 0.9), ..report(leg_s, ObstacleSide::Clear) });
        let (x, y) = p.memory().body_points()[0];
        assert!(x > 0.8 && (-1.0..-0.2).contains(&y), "ahead on the left: ({x:.2}, {y:.2})");
        p
    };
    let mut p = start(ManoeuvreParams::default());
    // Beside it, and just past its beam: the leg flies on.
    for (k, north) in [0.1, 0.5, 0.9, 1.1].into_iter().enumerate() {
        let t = leg_s + 0.3 * (k + 1) as f64;
        assert!(matches!(fly(&mut p, t, north), AvoidanceCommand::Manoeuvre { .. }), "{north} m along");
    }
    // 0.3 m behind its beam, 1.2 s into a 4 s leg: the leg is over.
    let done = fly(&mut p, leg_s + 1.5, 1.3);
    assert_eq!(done, AvoidanceCommand::Completed { manoeuvre: Manoeuvre::TurnRightThenForward });
    assert_eq!(p.legs_past, 1);
    assert!(p.take_memory_note().is_some_and(|n| n.contains("past what it turned from")));
    // Off, the same leg runs its time.
    let mut off = start(ManoeuvreParams { leg_past_m: 0.0, ..ManoeuvreParams::default() });
    for (k, north) in [0.1, 0.5, 0.9, 1.1, 1.3].into_iter().enumerate() {
        assert!(matches!(fly(&mut off, leg_s + 0.3 * (k + 1) as f64, north), AvoidanceCommand::Manoeuvre { .. }));
    }
}

#[test]
fn a_forward_leg_with_nothing_remembered_beside_it_runs_its_time() {
    let mp = ManoeuvreParams::default();
    let mut p = remembering();
    let origin = LocalPose::default();
    turn_right_at_origin(&mut p);
    // Something 1.2 m to the left (seen looking left), outside the leg's band, falls
    // behind: not what the leg flies past.
    let leg_s = 0.1 + mp.turn_s;
    p.track_pose(leg_s - 0.05, LocalPose { yaw_rad: -std::f64::consts::FRAC_PI_2, ..origin });
    p.remember(&ObstacleReport { scan: scan_at(8, 1.2), ..report(leg_s - 0.05, ObstacleSide::Clear) });
    p.track_pose(leg_s, origin);
    let (x, y) = p.memory().body_points()[0];
    assert!(x.abs() < 0.2 && y < -1.0, "beside on the left, outside the band: ({x:.2}, {y:.2})");
    let end = leg_s + mp.forward_s;
    let mut t = leg_s;
    while t < end - 0.15 {
        t += 0.1;
        let north = mp.forward_m_s * (t - 0.1 - mp.turn_s);
        p.track_pose(t, LocalPose { north_m: north, ..origin });
        assert!(matches!(p.command(t), AvoidanceCommand::Manoeuvre { .. }), "at {t:.1} s");
    }
    assert_eq!(p.legs_past, 0);
}

/// Two LEFT reports at the origin at 0 and 0.1 s: the policy turns right.
fn turn_right_at_origin(p: &mut AvoidancePolicy) {
    p.track_pose(0.0, LocalPose::default());
    p.on_report(0.0, &report(0.0, ObstacleSide::Left));
    assert_eq!(p.on_report(0.1, &report(0.1, ObstacleSide::Left)), Some(Manoeuvre::TurnRightThenForward));
}
