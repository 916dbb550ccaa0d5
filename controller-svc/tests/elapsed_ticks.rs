//! Time across skipped periods (the real-time rig skips periods in a stall, or the controller
//! takes only the newest of several frames): the backward difference divides by the elapsed
//! ticks, and the ESO bridges the gap in steps of one period.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use controller_svc::control::controller::{Controller, CycleInput};
use ftc_shared::config::RigConfig;
use ftc_shared::model::dynamics::VecN;
use std::path::Path;

fn cfg() -> RigConfig {
    RigConfig::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper-sim.toml")).unwrap()
}

#[test]
fn velocity_divides_by_the_elapsed_ticks() {
    let cfg = cfg();
    let (encoder, _) = cfg.drive();
    let mut c = Controller::<3>::from_config(&cfg).unwrap();
    // The arm moves at 0.2 rad/s on every joint; frames come at cycles 0, 1, then 6 (5 skipped).
    let speed = 0.2;
    let dt = cfg.period_s();
    let input = |k: u64| CycleInput {
        k,
        encoder_counts: encoder.latch(&VecN::<3>::repeat(speed * k as f64 * dt)),
        applied_prev_nm: VecN::zeros(),
        integrate: true,
    };
    c.cycle(&input(0));
    let one = c.cycle(&input(1));
    let six = c.cycle(&input(6));
    for (out, dk) in [(one, 1), (six, 5)] {
        assert_eq!(out.elapsed_cycles, dk);
        for i in 0..3 {
            // Within one encoder count over the elapsed time.
            let count_rad = 2.0 * std::f64::consts::PI / (8192.0 * [120.0, 120.0, 100.0][i]);
            let tol = count_rad / (dk as f64 * dt);
            assert!(
                (out.qd[i] - speed).abs() <= tol,
                "Δk = {dk}, joint {i}: q̇ {} against {speed}",
                out.qd[i]
            );
        }
    }
}

#[test]
fn the_eso_bridges_a_gap_close_to_the_frame_by_frame_run() {
    use ftc_shared::emulation::plant::{DriveInput, Plant};
    let cfg = cfg();
    let (encoder, dac) = cfg.drive();
    let mut plant = Plant::new(cfg.plant_params().clone(), cfg.initial_state());
    let mut all = Controller::<3>::from_config(&cfg).unwrap();
    let mut gap = Controller::<3>::from_config(&cfg).unwrap();
    let mut applied = VecN::<3>::zeros();
    let frame = |k: u64, plant: &Plant<3>, applied: VecN<3>| CycleInput {
        k,
        encoder_counts: encoder.latch(&plant.state().q),
        applied_prev_nm: applied,
        integrate: true,
    };
    // Closed loop to cycle 1000 with both controllers seeing every frame.
    let mut counts_1000 = [0i32; 3];
    for k in 0..=1000u64 {
        let input = frame(k, &plant, applied);
        counts_1000 = input.encoder_counts;
        let out = all.cycle(&input);
        gap.cycle(&input);
        applied = dac.write(&out.tau_nm).applied_nm;
        plant.step(&DriveInput { tau_nm: applied, brake: false }, cfg.period_s()).unwrap();
    }
    let q1000 = encoder.angle(&counts_1000.map(i64::from));
    // A stall: the drive holds cycle 1000's torque through cycles 1001–1009. One controller sees
    // those frames (their answers are not applied), the other sees none; both see 1010.
    for k in 1001..1010u64 {
        all.cycle(&frame(k, &plant, applied));
        plant.step(&DriveInput { tau_nm: applied, brake: false }, cfg.period_s()).unwrap();
    }
    let last = frame(1010, &plant, applied);
    let a = all.cycle(&last);
    let g = gap.cycle(&last);
    assert_eq!((a.elapsed_cycles, g.elapsed_cycles), (1, 10));
    // φ̂ after the 10-tick step stays with the frame-by-frame observer's, within its own chatter of
    // ±0.3 (interpolating the missing measurements was 3.6 off; a single Euler step of
    // 10 periods would not: its error dynamics are unstable at 50 Hz).
    let scale = a.phi_hat.abs().max().max(1.0);
    assert!((a.phi_hat - g.phi_hat).abs().max() < 0.5 * scale, "φ̂ {} against {}", g.phi_hat, a.phi_hat);
    // The velocity is the 10-tick difference of the encoder angles, exactly.
    let q1010 = encoder.angle(&last.encoder_counts.map(i64::from));
    let expected = (q1010 - q1000) / (10.0 * cfg.period_s());
    assert!((g.qd - expected).abs().max() < 1e-9, "q̇ {} against {expected}", g.qd);
}
