//! What the calibration tests share: the 6x6 board, temporary folders, and the camera
//! poses of a capture session around the board.

use std::path::PathBuf;

use nalgebra::{Matrix3, Vector3};

use common::rng::SplitMix64;
use vision::board::Board;

pub fn board() -> Board {
    Board { rows: 6, cols: 6, tag_size_m: 0.04, spacing: 0.3, first_id: 0 }
}

pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ibvs-calib-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).expect("tmp");
    d
}

/// A camera `dist` from the board centre, swung by (ax, ay), looking at a point offset
/// from the centre, rolled by `roll`.
pub fn pose(b: &Board, dist: f64, ax: f64, ay: f64, look: (f64, f64), roll: f64) -> (Matrix3<f64>, Vector3<f64>) {
    let (w, h) = b.extent_m();
    let c = Vector3::new(w / 2.0 - b.tag_size_m / 8.0, h / 2.0 - b.tag_size_m / 8.0, 0.0);
    let dir = Vector3::new(ax.sin() * ay.cos(), ay.sin(), -ax.cos() * ay.cos());
    let p = c + dir * dist;
    let target = c + Vector3::new(look.0, look.1, 0.0);
    let z = (target - p).normalize();
    let x = Vector3::new(0.0, 1.0, 0.0).cross(&z).normalize();
    let y = z.cross(&x);
    let r_board_cam =
        Matrix3::from_columns(&[x, y, z]) * nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), roll).into_inner();
    let r_cam_board = r_board_cam.transpose();
    (r_cam_board, -(r_cam_board * p))
}

/// `n` seeded camera poses (board to camera) of a capture session around `b`.
pub fn capture_poses(b: &Board, n: usize) -> Vec<(Matrix3<f64>, Vector3<f64>)> {
    let mut rng = SplitMix64::new(11);
    (0..n)
        .map(|_| {
            pose(
                b,
                rng.uniform(0.32, 0.55),
                rng.uniform(-0.6, 0.6),
                rng.uniform(-0.45, 0.45),
                (rng.uniform(-0.09, 0.09), rng.uniform(-0.07, 0.07)),
                rng.uniform(-0.3, 0.3),
            )
        })
        .collect()
}
