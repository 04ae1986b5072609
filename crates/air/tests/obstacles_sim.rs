//! In the simulator's default arena, the obstacle decision from MiDaS-like depth is LEFT,
//! RIGHT or CENTER for a cylinder placed left, right or ahead, and CLEAR with none in view.

use nalgebra::Vector3;

use common::avoidance::{DecisionParams, MaskParams, ObstacleSide};
use common::camera::CameraIntrinsics;
use common::frames::CameraMount;
use lab::sim::midas::{MidasLike, MidasLikeParams};
use sim::arena::{Arena, Cylinder};
use sim::render::{CameraPose, Effects, Renderer};
use vision::obstacles::ObstacleDetector;

fn decision(offset_right_m: Option<f64>, seed: u64) -> ObstacleSide {
    let mut arena = Arena::paper_default();
    // Standing past gate 1, looking north along the room's centre line.
    let eye = Vector3::new(4.2, 0.0, -1.0);
    arena.obstacles = offset_right_m
        .map(|dy| Cylinder {
            position_m: [eye.x + 1.2, eye.y + dy],
            radius_m: 0.15,
            height_m: 2.5,
            colour: [0.7, 0.3, 0.2],
        })
        .into_iter()
        .collect();
    // Keep the second gate out of this view: it is an obstacle of its own.
    arena.gates.truncate(1);
    let renderer = Renderer::new(CameraIntrinsics::d435i_640x480(), &arena);
    let pose = CameraPose::from_body(eye, 0.0, 0.0, 0.0, &CameraMount::default());
    let (_, depth) = renderer.render(&pose, &Effects { seed, ..Effects::default() });
    let mut midas = MidasLike::new(MidasLikeParams::default(), seed);
    let map = midas.map(&depth);
    let det = ObstacleDetector::new(MaskParams::default(), DecisionParams::default());
    let r = det.report(&map, 0.0).expect("a simulated map is all numbers");
    eprintln!(
        "offset {offset_right_m:?}: {} white {:.3} centroid {:?}",
        r.side, r.analysis.white_fraction, r.analysis.centroid_px
    );
    r.side
}

#[test]
fn cylinders_left_right_ahead_and_none() {
    for seed in 1..4 {
        assert_eq!(decision(Some(-0.35), seed), ObstacleSide::Left);
        assert_eq!(decision(Some(0.35), seed), ObstacleSide::Right);
        assert_eq!(decision(Some(0.0), seed), ObstacleSide::Center);
        assert_eq!(decision(None, seed), ObstacleSide::Clear);
    }
}
