//! Simulator benchmarks: rendered 640x480 frames per second (one core, with and without
//! adaptive sampling, and all cores; the depth buffer alone, at full size and at the depth
//! network's; a detection window), and
//! lockstep simulated seconds per wall second with rendering at 30 Hz.
//!
//! Run with `cargo bench -p sim --bench sim`. Frames per second = 1 / (time per frame);
//! lockstep speed = 1 s / (time per simulated second).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;

use common::camera::CameraIntrinsics;
use common::frames::CameraMount;
use sim::arena::Arena;
use sim::lockstep::{Lockstep, LockstepOptions, SimCamera};
use sim::px4::{body_velocity_setpoint, command_long};
use sim::render::{CameraPose, Canvas, Effects, Renderer};
use vision::detect::Window;

fn render(c: &mut Criterion) {
    let arena = Arena::paper_default();
    let mut r = Renderer::new(CameraIntrinsics::d435i_640x480(), &arena);
    // Hovering in front of gate 1, tag in view: the common case in a mission.
    let pose = CameraPose::from_body(Vector3::new(1.8, 0.0, -1.0), 0.0, 0.0, 0.0, &CameraMount::default());
    let fx = Effects { noise_sigma: 2.0, seed: 1, ..Effects::default() };
    let mut g = c.benchmark_group("render_640x480");
    g.sample_size(30);
    r.parallel = false;
    g.bench_function("one_core", |b| b.iter(|| r.render(black_box(&pose), &fx)));
    // The same without adaptive sampling (every pixel traced), for the ratio.
    r.adaptive = false;
    g.bench_function("one_core_every_pixel", |b| b.iter(|| r.render(black_box(&pose), &fx)));
    r.adaptive = true;
    // What a depth network's frame costs when no decision reads its pixels: the frame's
    // depth buffer alone, and the same at MiDaS small's input size (what lockstep draws);
    // and what tracking costs: a window around the tag.
    let depth_only = |r: &Renderer, b: &mut criterion::Bencher| {
        b.iter(|| {
            let mut canvas = Canvas::new(r.intrinsics(), false);
            r.draw_rows(black_box(&pose), &fx, 0, 0, true, &mut canvas);
            canvas
        })
    };
    g.bench_function("one_core_depth_only", |b| depth_only(&r, b));
    let mut small = Renderer::new(r.intrinsics().resized(256, 256), &arena);
    small.parallel = false;
    g.bench_function("one_core_depth_only_256x256", |b| depth_only(&small, b));
    g.bench_function("one_core_window_tag", |b| {
        b.iter(|| {
            let mut canvas = Canvas::new(r.intrinsics(), true);
            r.draw_window(black_box(&pose), &fx, Window { u0: 176, v0: 96, u1: 464, v1: 384 }, false, &mut canvas);
            canvas
        })
    });
    r.parallel = true;
    g.bench_function("all_cores", |b| b.iter(|| r.render(black_box(&pose), &fx)));
    g.finish();
}

fn lockstep(c: &mut Criterion) {
    let arena = Arena::paper_default();
    let mut g = c.benchmark_group("lockstep");
    g.sample_size(10);
    g.bench_function("one_sim_second_render_30hz", |b| {
        b.iter_batched(
            || {
                let mut ls = Lockstep::new(arena.clone(), LockstepOptions::default());
                let cam = SimCamera::new(CameraIntrinsics::d435i_640x480(), &arena, CameraMount::default(), 1);
                // Airborne before the measured second.
                for k in 0..150 {
                    ls.send(body_velocity_setpoint(1, 0.0, 0.0, -0.4, 0.0));
                    if k == 75 {
                        ls.send(command_long(
                            1,
                            mavlink::dialects::common::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                            [1.0, 0., 0., 0., 0., 0., 0.],
                        ));
                        ls.send(command_long(
                            1,
                            mavlink::dialects::common::MavCmd::MAV_CMD_DO_SET_MODE,
                            [1.0, 6.0, 0., 0., 0., 0., 0.],
                        ));
                    }
                    ls.advance(1.0 / 30.0);
                }
                (ls, cam)
            },
            |(mut ls, mut cam)| {
                for k in 0..30 {
                    let f = cam.capture(&ls.px4.vehicle, ls.now_s(), k);
                    black_box(&f);
                    ls.send(body_velocity_setpoint(1, 0.3, 0.0, 0.0, 0.1));
                    ls.advance(1.0 / 30.0);
                }
                ls
            },
            criterion::BatchSize::LargeInput,
        )
    });
    g.finish();
}

criterion_group!(benches, render, lockstep);
criterion_main!(benches);
