//! One full control step per law: encoder counts → decoder → ESO → law (with M and h) → τ.
#![allow(clippy::expect_used)]

use controller_svc::control::controller::{Controller, CycleInput};
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use ftc_shared::config::control::LawName;
use ftc_shared::config::RigConfig;
use ftc_shared::model::dynamics::VecN;
use std::path::Path;

fn benches(c: &mut Criterion) {
    let cfg = RigConfig::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper-sim.toml"))
        .expect("config");
    let (encoder, _) = cfg.drive();
    for law in LawName::ALL {
        let mut ctl = Controller::<3>::from_config(&cfg).expect("controller");
        ctl.set_active(law);
        let mut k = 0u64;
        let tau = VecN::<3>::new(0.0, -200.0, -30.0);
        c.bench_function(&format!("control_step_{law}"), |b| {
            b.iter(|| {
                // A moving measurement so the ESO and velocity are exercised, not a fixed point.
                let t = k as f64 * 0.002;
                let q = VecN::<3>::new(0.1 * t.sin(), -0.3 + 0.2 * t.cos(), -0.2 * t.sin());
                let counts = encoder.latch(&q);
                let out = ctl.cycle(black_box(&CycleInput {
                    k,
                    encoder_counts: counts,
                    applied_prev_nm: tau,
                    integrate: true,
                }));
                k += 1;
                black_box(out.tau_nm)
            })
        });
    }
}

criterion_group!(control, benches);
criterion_main!(control);
