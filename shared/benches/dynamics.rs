//! M(q) + h(q, q̇) (what one control step needs), forward dynamics by the articulated-body
//! algorithm against CRBA + RNEA + Cholesky (side by side, the same states), and one plant RK4 step.
#![allow(clippy::expect_used)]

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use ftc_shared::config::RigConfig;
use ftc_shared::emulation::plant::{DriveInput, Plant};
use ftc_shared::model::dynamics::VecN;
use ftc_shared::model::robot::Chain;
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
    let tau = VecN::<3>::new(12.0, -180.0, -25.0);
    c.bench_function("forward_dynamics_crba_cholesky", |b| {
        b.iter(|| chain.forward_dynamics(black_box(&q), black_box(&qd), black_box(&tau)).expect("PD"))
    });
    c.bench_function("forward_dynamics_aba", |b| {
        b.iter(|| chain.forward_dynamics_aba(black_box(&q), black_box(&qd), black_box(&tau)).expect("PD"))
    });
    long_chain::<9>(c, &chain);
    let params = cfg.plant_params().clone();
    let mut plant = Plant::new(params, cfg.initial_state());
    let drive = DriveInput { tau_nm: chain.gravity_torque(&q), brake: false };
    // One RK4 sub-step of 0.1 ms: four forward-dynamics evaluations.
    c.bench_function("plant_rk4_substep", |b| {
        b.iter(|| plant.step(black_box(&drive), 1e-4).expect("finite"))
    });
}

/// The same pair on an `N`-joint arm of the FARA's three bodies repeated, axes turned by a
/// quarter turn each time: where O(N) begins to pay.
fn long_chain<const N: usize>(c: &mut Criterion, fara: &Chain<3>) {
    let turn = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::x_axis(), 1.2).into_inner();
    let bodies = std::array::from_fn(|i| {
        let mut b = fara.bodies[i % 3].clone();
        b.origin_rotation = turn * b.origin_rotation;
        b
    });
    let long = Chain::<N> { name: "long".into(), bodies, tool: None, gravity: fara.gravity };
    let (q, qd, tau) = (VecN::<N>::repeat(0.3), VecN::<N>::repeat(0.5), VecN::<N>::repeat(5.0));
    c.bench_function(&format!("forward_dynamics_crba_cholesky_{N}_joints"), |b| {
        b.iter(|| long.forward_dynamics(black_box(&q), black_box(&qd), black_box(&tau)).expect("PD"))
    });
    c.bench_function(&format!("forward_dynamics_aba_{N}_joints"), |b| {
        b.iter(|| long.forward_dynamics_aba(black_box(&q), black_box(&qd), black_box(&tau)).expect("PD"))
    });
}

criterion_group!(dynamics, benches);
criterion_main!(dynamics);
