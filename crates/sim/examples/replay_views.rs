//! Renders the views of a recorded flight, for profiling the renderer on what a mission
//! sees: `cargo run --release -p sim --example replay_views -- runs/<run>/telemetry.csv`.
//! Uses the `truth_*` columns (position and yaw; roll and pitch taken as level), every
//! tenth row.
use common::camera::CameraIntrinsics;
use common::frames::CameraMount;
use nalgebra::Vector3;
use sim::arena::Arena;
use sim::render::{CameraPose, Effects, Renderer};

fn main() -> Result<(), String> {
    let path = std::env::args().nth(1).ok_or("usage: replay_views TELEMETRY_CSV")?;
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{path}: {e}"))?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().ok_or(format!("{path}: empty"))?.split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).ok_or(format!("{path}: no column {n}"));
    let cols = [col("truth_x_m")?, col("truth_y_m")?, col("truth_z_m")?, col("truth_yaw_rad")?];
    let mut poses = Vec::new();
    for (i, l) in lines.step_by(10).enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        let v: Vec<f64> = cols.iter().filter_map(|&c| f.get(c).and_then(|s| s.parse().ok())).collect();
        let [x, y, z, yaw] = v[..] else {
            return Err(format!("{path}: row {}: a truth column is not a number", 10 * i + 2));
        };
        // On the ground the camera would sit in the floor: lift it to 20 cm.
        poses.push(CameraPose::from_body(Vector3::new(x, y, z.min(-0.2)), 0.0, 0.0, yaw, &CameraMount::default()));
    }
    let arena = Arena::paper_default();
    let mut r = Renderer::new(CameraIntrinsics::d435i_640x480(), &arena);
    r.parallel = false;
    let fx = Effects { noise_sigma: 2.0, seed: 1, ..Effects::default() };
    let t = std::time::Instant::now();
    for p in &poses {
        std::hint::black_box(r.render(p, &fx));
    }
    let ms = t.elapsed().as_secs_f64() * 1000.0 / poses.len().max(1) as f64;
    println!("{} views, one core: {ms:.2} ms per frame", poses.len());
    Ok(())
}
