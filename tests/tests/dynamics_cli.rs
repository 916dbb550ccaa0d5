//! `plant-sim dynamics` prints the model's M, h and G as JSON, negative numbers in both spellings;
//! its q̈ (the plant's path and the articulated-body algorithm) agrees with Pinocchio's.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_tests::{bin, config};
use std::process::Command;

fn run(args: &[&str]) -> (bool, serde_json::Value, String) {
    let out = Command::new(bin("plant-sim")).arg("dynamics").args(args).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let json = serde_json::from_str(&stdout).unwrap_or(serde_json::Value::Null);
    (out.status.success(), json, String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn prints_mass_matrix_bias_and_gravity() {
    let urdf = config("fara_at2_3dof.urdf");
    let urdf = urdf.to_str().unwrap();
    let (ok, a, err) = run(&["--urdf", urdf, "--q", "-0.5,0.1,0", "--qd", "1,-1,0.5"]);
    assert!(ok, "{err}");
    let (ok, b, err) = run(&["--urdf", urdf, "--q=-0.5,0.1,0", "--qd=1,-1,0.5"]);
    assert!(ok, "{err}");
    assert_eq!(a, b, "both spellings give the same answer");
    let m = a["mass_matrix"].as_array().unwrap();
    assert_eq!(m.len(), 3);
    assert_eq!(m[1][2], m[2][1]);
    assert_eq!(a["bias"].as_array().unwrap().len(), 3);
    // At q = 0, G matches MODEL.md's check value.
    let (ok, z, _) = run(&["--urdf", urdf, "--q", "0,0,0"]);
    assert!(ok);
    assert!((z["gravity"][1].as_f64().unwrap() + 213.15).abs() < 5e-3);
    assert_eq!(z["gravity"], z["bias"], "with q̇ = 0 the bias is gravity");
}

#[test]
fn refuses_wrong_counts_and_missing_files_with_a_message() {
    let urdf = config("fara_at2_3dof.urdf");
    let (ok, _, err) = run(&["--urdf", urdf.to_str().unwrap(), "--q", "0,0"]);
    assert!(!ok && err.contains("3 joints"), "{err}");
    let (ok, _, err) = run(&["--urdf", "/nonexistent.urdf", "--q", "0,0,0"]);
    assert!(!ok && err.contains("/nonexistent.urdf"), "{err}");
}

#[test]
fn forward_dynamics_agree_with_pinocchio_over_random_states() {
    let script = ftc_tests::root().join("tests/python/aba_pinocchio.py");
    let urdf = config("fara_at2_3dof.urdf");
    let o = Command::new(ftc_tests::python())
        .arg(script)
        .arg(bin("plant-sim"))
        .arg(&urdf)
        .args(["2000", "30"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    println!("{report}");
    assert_eq!(report["states"], 2000);
    for path in ["qdd", "qdd_aba"] {
        let worst = report["worst_relative"][path].as_f64().unwrap();
        assert!(worst <= 1e-12, "{path}: worst relative difference from Pinocchio {worst}");
    }
}
