//! Renders frames in a loop, for profiling the renderer:
//! `cargo run --release -p sim --example render_loop -- 100`.
use common::camera::CameraIntrinsics;
use common::frames::CameraMount;
use nalgebra::Vector3;
use sim::arena::Arena;
use sim::render::{CameraPose, Effects, Renderer};

fn time(r: &Renderer, pose: &CameraPose, n: usize) -> f64 {
    let t = std::time::Instant::now();
    for k in 0..n {
        let fx = Effects { noise_sigma: 2.0, seed: k as u64, ..Effects::default() };
        std::hint::black_box(r.render(pose, &fx));
    }
    t.elapsed().as_secs_f64() * 1000.0 / n as f64
}

fn main() {
    let n: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(50);
    let arena = Arena::paper_default();
    let pose = CameraPose::from_body(Vector3::new(1.8, 0.0, -1.0), 0.0, 0.0, 0.0, &CameraMount::default());
    let mut r = Renderer::new(CameraIntrinsics::d435i_640x480(), &arena);
    r.parallel = false;
    println!("paper arena, one core: {:.2} ms per frame", time(&r, &pose, n));
    r.supersample = 1;
    println!("  without tag supersampling: {:.2} ms", time(&r, &pose, n));
    let mut empty = arena.clone();
    empty.gates.clear();
    empty.obstacles.clear();
    let mut r = Renderer::new(CameraIntrinsics::d435i_640x480(), &empty);
    r.parallel = false;
    println!("  empty room: {:.2} ms", time(&r, &pose, n));
}
