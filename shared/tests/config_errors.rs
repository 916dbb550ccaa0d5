//! Each malformed config gives its own, specific error naming the file and the key.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_shared::config::{ConfigError, RigConfig};
use ftc_shared::model::robot::RobotModelError;
use std::path::{Path, PathBuf};

fn paper_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper-sim.toml")
}

fn paper_text() -> String {
    std::fs::read_to_string(paper_path()).unwrap()
}

/// Parses the paper config with `from` replaced by `to` (which must be present).
fn edited(from: &str, to: &str) -> Result<RigConfig, ConfigError> {
    let text = paper_text();
    assert!(text.contains(from), "test setup: `{from}` not in paper-sim.toml");
    RigConfig::parse(&text.replacen(from, to, 1), &paper_path())
}

fn invalid_key(err: ConfigError) -> String {
    match err {
        ConfigError::Invalid { key, file, .. } => {
            assert!(file.ends_with("paper-sim.toml"), "error names the file: {file}");
            key
        }
        other => panic!("expected an Invalid error, got {other}"),
    }
}

#[test]
fn the_paper_config_loads_and_evaluates() {
    let cfg = RigConfig::load(&paper_path()).unwrap();
    assert_eq!(cfg.cycles(), 10_000);
    let traj = cfg.trajectory().clone();
    let d = traj.at(0.0);
    assert_eq!(d.q, nalgebra::Vector3::zeros());
    let d = traj.at(std::f64::consts::PI);
    assert!((d.q[0] - (0.5 * (std::f64::consts::PI / 2.0).cos() - 0.5)).abs() < 1e-12);
    assert!((d.q[1] - (-0.6)).abs() < 1e-12);
    let faults = cfg.faults().clone();
    assert_eq!(faults.first_onset_s(), Some(5.0));
    assert!((faults.bias_nm::<3>(5.0)[1] + 80.0).abs() < 1e-9);
}

#[test]
fn table_of_malformed_configs() {
    // (edit from, edit to, key the error must name)
    let cases: &[(&str, &str, &str)] = &[
        ("rate_hz = 500.0", "rate_hz = 0.5", "rig.rate_hz"),
        ("rate_hz = 500.0", "rate_hz = 1e6", "rig.rate_hz"),
        ("duration_s = 20.0", "duration_s = -1.0", "rig.duration_s"),
        ("name = \"paper-sim\"", "name = \"a/b\"", "rig.name"),
        ("substep_s = 1e-4", "substep_s = 0.0", "plant.substep_s"),
        ("substep_s = 1e-4", "substep_s = nan", "plant.substep_s"),
        ("brake_damping_nm_s = 8000.0", "brake_damping_nm_s = 1e6", "plant.brake_damping_nm_s"),
        ("friction_coulomb_nm = 0.2", "friction_coulomb_nm = -0.2", "plant.friction_coulomb_nm[0]"),
        ("friction_viscous_nm_s = 0.3", "friction_viscous_nm_s = [0.3, 0.3]", "plant.friction_viscous_nm_s"),
        ("initial_q_rad = [0.0, 0.0, 0.0]", "initial_q_rad = [0.0, inf, 0.0]", "plant.initial_q_rad[1]"),
        ("joint = 2", "joint = 4", "plant.fault[0].joint"),
        ("joint = 2", "joint = 0", "plant.fault[0].joint"),
        ("onset_s = 5.0", "onset_s = -5.0", "plant.fault[0].onset_s"),
        ("amplitude = 0.4", "amplitude = 1.0", "plant.fault (joint 2)"),
        // The observer and the laws (MODEL.md, "Extended state observer", "Parameter sets").
        ("alpha = [8.0, 28.0, 7.0]", "alpha = [1.0, 2.0, 7.0]", "eso.alpha"),
        ("alpha = [8.0, 28.0, 7.0]", "alpha = [8.0, -28.0, 7.0]", "eso.alpha[1]"),
        ("epsilon = 0.01", "epsilon = 1.5", "eso.epsilon"),
        ("epsilon = 0.01", "epsilon = 0.0", "eso.epsilon"),
        ("lpf_v = 1.0 ", "lpf_v = 0.0 ", "eso.lpf_v"),
        ("lambda = 0.58", "lambda = 1.2", "law.baseline.lambda[0]"),
        ("lambda = 0.58", "lambda = 0.0", "law.baseline.lambda[0]"),
        ("u_s = 20.0\nlambda = 0.58", "u_s = -1.0\nlambda = 0.58", "law.baseline.u_s"),
        ("boundary_layer = 1.7", "boundary_layer = 0.0", "controller.boundary_layer"),
        ("fraction = 0.5", "fraction = 1.5", "deadline.fraction"),
        ("fifo_priority = 70", "fifo_priority = 120", "realtime.fifo_priority"),
    ];
    for (from, to, key) in cases {
        let err = edited(from, to).expect_err(&format!("`{to}` must be refused"));
        let msg = err.to_string();
        assert_eq!(invalid_key(err), *key, "for `{to}`: {msg}");
        assert!(msg.contains("is not allowed"), "{msg}");
    }
}

#[test]
fn an_unknown_law_in_the_config_is_refused_with_the_valid_names() {
    let err = edited("active = \"s-tsmc2\"", "active = \"pid\"").unwrap_err();
    let msg = err.to_string();
    assert!(
        matches!(err, ConfigError::Parse { .. }) && msg.contains("pid") && msg.contains("s-tsmc1"),
        "{msg}"
    );
}

#[test]
fn constant_loss_plus_bias_step_is_accepted_and_total_loss_refused() {
    let text = paper_text().replace(
        "rho = [{ kind = \"sin\", amplitude = 0.4, omega = \"pi\" }]",
        "rho = [{ kind = \"constant\", value = 0.3 }]",
    );
    let text = text.replace(
        "f_nm = [{ kind = \"sin\", amplitude = -80.0, omega = \"pi/2\" }]",
        "f_nm = [{ kind = \"step\", at_s = 8.0, value = 20.0 }]",
    );
    let cfg = RigConfig::parse(&text, &paper_path()).unwrap();
    let f = cfg.faults().clone();
    assert_eq!(f.rho::<3>(6.0)[1], 0.3);
    assert_eq!(f.bias_nm::<3>(7.0)[1], 0.0);
    assert_eq!(f.bias_nm::<3>(8.5)[1], 20.0);
    let total = text.replace("value = 0.3", "value = 1.0");
    assert!(RigConfig::parse(&total, &paper_path()).is_err());
}

#[test]
fn parse_errors_name_the_file_and_the_key() {
    let err = edited("rate_hz = 500.0", "rate_hz = 500.0\nrate_khz = 1").unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, ConfigError::Parse { .. }), "{msg}");
    assert!(msg.contains("paper-sim.toml") && msg.contains("rate_khz"), "{msg}");

    let err = edited("kind = \"sin\", amplitude = 0.4", "kind = \"square\", amplitude = 0.4").unwrap_err();
    assert!(err.to_string().contains("square"), "{err}");

    let err = edited("omega = \"pi\"", "omega = \"tau\"").unwrap_err();
    assert!(err.to_string().contains("tau"), "{err}");

    let err = edited("[rig]", "[rigg]").unwrap_err();
    assert!(matches!(err, ConfigError::Parse { .. }), "{err}");

    let err = edited(
        "[[trajectory.joint]]\nterms = [{ kind = \"cos\", amplitude = 0.5",
        "[[trajectory.joint]]\nterms = [{ kind = \"cos\", amplitud = 0.5",
    )
    .unwrap_err();
    assert!(err.to_string().contains("amplitud"), "{err}");
}

#[test]
fn a_missing_or_broken_urdf_is_named() {
    let err = edited("urdf = \"fara_at2_3dof.urdf\"", "urdf = \"nope.urdf\"").unwrap_err();
    assert!(matches!(err, ConfigError::Robot { source: RobotModelError::Read { .. }, .. }), "{err}");
    assert!(err.to_string().contains("nope.urdf"), "{err}");
}

#[test]
fn wrong_trajectory_count_is_refused() {
    let text = paper_text();
    let cut = text.replacen("[[trajectory.joint]]\nterms = [{ kind = \"cos\", amplitude = 0.5, omega = 0.5 }, { kind = \"constant\", value = -0.5 }]\n", "", 1);
    let err = RigConfig::parse(&cut, &paper_path()).unwrap_err();
    assert_eq!(invalid_key(err), "trajectory.joint");
}
