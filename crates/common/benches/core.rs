//! Benchmarks of the pure core's hot paths: one IBVS step (features + interaction matrix +
//! law) per camera frame, and the analysis of one 256x256 depth mask per depth frame.
//!
//! Run with `cargo bench -p common --bench core`.

use std::hint::black_box;

use common::avoidance::{MaskParams, analyze};
use common::ibvs::{DesiredFeatures, IbvsController, IbvsParams, InteractionModel};
use common::kinematic::KinematicCamera;
use criterion::{Criterion, criterion_group, criterion_main};

fn ibvs_step(c: &mut Criterion) {
    let desired = DesiredFeatures::facing(0.16, 1.2);
    let corners = KinematicCamera::on_bearing(2.5, 0.4, 0.2, 0.05, 0.16).corners().expect("tag in front");
    let mut group = c.benchmark_group("ibvs_step");
    for model in [InteractionModel::Desired, InteractionModel::Current, InteractionModel::Mean] {
        let ctl =
            IbvsController::new(IbvsParams { interaction: model, ..IbvsParams::default() }, desired).expect("ctl");
        group.bench_function(format!("{model:?}").to_lowercase(), |b| b.iter(|| ctl.step(black_box(&corners))));
    }
    group.finish();
}

fn mask_analysis(c: &mut Criterion) {
    let (w, h) = (256usize, 256usize);
    // A smooth background with a near cylinder on the left, as MiDaS would see it.
    let map: Vec<f32> = (0..w * h)
        .map(|i| {
            let (u, v) = ((i % w) as f32, (i / w) as f32);
            let near = if (40.0..90.0).contains(&u) { 800.0 } else { 0.0 };
            200.0 + 0.5 * v + near
        })
        .collect();
    let mut group = c.benchmark_group("mask_analysis_256x256");
    let normalized = MaskParams { threshold: common::avoidance::Threshold::Normalized(0.7), ..MaskParams::default() };
    group.bench_function("normalized", |b| b.iter(|| analyze(black_box(&map), w, h, &normalized)));
    group.bench_function("raw_tau_900", |b| b.iter(|| analyze(black_box(&map), w, h, &MaskParams::default())));
    group.finish();
}

criterion_group!(benches, ibvs_step, mask_analysis);
criterion_main!(benches);
