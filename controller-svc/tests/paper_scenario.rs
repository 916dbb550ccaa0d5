//! The paper's Section 5 scenario, closed loop at 500 Hz, for all three laws.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use controller_svc::run::run_folder::{report, LawFigures};
use controller_svc::run::sim::simulate;
use ftc_shared::config::control::{Guard, LawName};
use ftc_shared::config::RigConfig;
use std::path::Path;

fn paper() -> RigConfig {
    RigConfig::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper-sim.toml")).unwrap()
}

fn figures(cfg: &RigConfig, law: LawName) -> LawFigures {
    let rows = simulate(cfg, law, &[], &mut |_, _| {}, None).unwrap();
    assert_eq!(rows.len() as u64, cfg.cycles());
    for r in &rows {
        assert!(
            r.tau_nm.iter().chain(r.e.iter()).chain(r.phi_hat.iter()).all(|v| v.is_finite()),
            "{law} at {}",
            r.t_s
        );
    }
    LawFigures::of(&report(cfg, law.into(), "test", &rows, rows.len() as u64).unwrap())
}

#[test]
fn all_laws_bounded_and_s_tsmc2_has_the_smallest_post_fault_peak() {
    let cfg = paper();
    let [b, s1, s2] = LawName::ALL.map(|law| figures(&cfg, law));
    for f in [&b, &s1, &s2] {
        // Bounded: well inside a degree of error, and torque within the drives' limits.
        assert!(f.post_fault_peak_rad < 0.02, "{:?}", f);
        assert!(f.max_abs_error_before_fault_rad.iter().all(|e| *e < 1e-3), "{:?}", f);
        assert!(f.max_abs_torque_nm.iter().zip([1500.0, 1500.0, 800.0]).all(|(t, lim)| *t < lim), "{:?}", f);
    }
    assert!(
        s2.post_fault_peak_rad < s1.post_fault_peak_rad,
        "s-tsmc2 {} vs s-tsmc1 {}",
        s2.post_fault_peak_rad,
        s1.post_fault_peak_rad
    );
    assert!(
        s2.post_fault_peak_rad < b.post_fault_peak_rad,
        "s-tsmc2 {} vs baseline {}",
        s2.post_fault_peak_rad,
        b.post_fault_peak_rad
    );
}

#[test]
fn the_product_guard_also_stays_finite() {
    let cfg = paper()
        .edit(|f| {
            f.controller.as_mut().unwrap().guard = Guard::Product;
            f.rig.duration_s = 8.0;
        })
        .unwrap();
    for law in LawName::ALL {
        let f = figures(&cfg, law);
        assert!(f.post_fault_peak_rad < 0.05, "{law}: {f:?}");
    }
}

#[test]
fn a_singular_sync_matrix_and_an_unstable_eso_rate_are_refused() {
    use controller_svc::control::controller::Controller;
    use ftc_shared::config::{ConfigError, PerJoint};
    let cfg = paper().edit(|f| f.law.as_mut().unwrap().s_tsmc2.psi = PerJoint::All(1.0)).unwrap();
    match Controller::<3>::from_config(&cfg).unwrap_err() {
        ConfigError::Invalid { key, allowed, .. } => {
            assert_eq!(key, "law.s-tsmc2.psi");
            assert!(allowed.contains("singular"), "{allowed}");
        }
        other => panic!("{other}"),
    }
    let cfg = paper().edit(|f| f.rig.rate_hz = 300.0).unwrap();
    assert!(
        matches!(Controller::<3>::from_config(&cfg).unwrap_err(), ConfigError::Invalid { key, .. } if key == "eso")
    );
}

#[test]
fn the_experiment_config_runs() {
    let cfg = RigConfig::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper-experiment.toml"))
        .and_then(|c| c.edit(|f| f.rig.duration_s = 6.0))
        .unwrap();
    let f = figures(&cfg, LawName::STsmc2);
    assert!(f.post_fault_peak_rad < 0.05, "{f:?}");
}
