//! M(q) + h(q, q̇) (what one control step needs) and one plant RK4 step.
#![allow(clippy::expect_used)]

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use ftc_shared::config::RigConfig;
use ftc_shared::emulation::plant::{DriveInput, Plant};
use ftc_shared::model::dynamics::VecN;
use std::path::Path;

fn benches(c: &mut Criterion) {
    let cfg = RigConfig::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper-sim.toml"))
        .expect("paper config");
    let chain = cfg.chain().clone();
    let q = VecN::<3>::new(-0.2, -0.4, -0.3);
    let qd = VecN::<3>::new(0.1, -0.5, 0.3);
    c.bench_function("mass_matrix_plus_bias", |b| {
        b.iter(|| chain.mass_and_bias(black_box(&q), black_box(&qd)))
    });
    c.bench_function("mass_matrix_crba", |b| b.iter(|| chain.mass_matrix(black_box(&q))));
    c.bench_function("bias_rnea", |b| b.iter(|| chain.bias(black_box(&q), black_box(&qd))));
    let params = cfg.plant_params().clone();
    let mut plant = Plant::new(params, cfg.initial_state());
    let drive = DriveInput { tau_nm: chain.gravity_torque(&q), brake: false };
    // One RK4 sub-step of 0.1 ms: four forward-dynamics evaluations.
    c.bench_function("plant_rk4_substep", |b| {
        b.iter(|| plant.step(black_box(&drive), 1e-4).expect("finite"))
    });
}

criterion_group!(dynamics, benches);
criterion_main!(dynamics);
