//! `ftcctl sim` as a user runs it: the run folder, its report keys, and clear refusals.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_tests::{bin, config, scratch};
use std::process::Command;

fn ftcctl(args: &[&str]) -> std::process::Output {
    Command::new(bin("ftcctl")).args(args).output().unwrap()
}

#[test]
fn all_laws_write_their_folders_and_a_comparison() {
    let out = scratch("ftcctl-sim-all");
    let cfg = config("paper-sim.toml");
    let o = ftcctl(&[
        "sim",
        "--config",
        cfg.to_str().unwrap(),
        "--controller",
        "all",
        "--duration",
        "7",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("comparison.md"), "{stdout}");
    for law in ["baseline", "s-tsmc1", "s-tsmc2"] {
        let dir = out.join(law);
        for f in [
            "trace.csv",
            "report.json",
            "report.md",
            "config.toml",
            "fara_at2_3dof.urdf",
            "tracking_error.png",
            "fault_estimate.png",
            "sync_error.png",
            "torque.png",
        ] {
            assert!(dir.join(f).is_file(), "{law}/{f} missing");
        }
        let rep: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
        assert_eq!(rep["schema"], 1);
        assert_eq!(rep["controller"], law);
        assert_eq!(rep["rate_hz"], 500.0);
        assert_eq!(rep["cycles"], 3500);
        assert_eq!(rep["telemetry"]["gaps"], 0);
        assert_eq!(rep["tracking"]["max_abs_error_rad"].as_array().unwrap().len(), 3);
        let phases = rep["tracking"]["phases"].as_array().unwrap();
        assert_eq!(phases[0]["name"], "before_fault");
        assert_eq!(phases[0]["t_start"], 1.0);
        assert_eq!(phases[0]["t_end"], 5.0);
        assert_eq!(phases[1]["name"], "after_fault");
        assert!(phases[1]["max_sync_spread_rad"].as_f64().unwrap() > 0.0);
        let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
        let mut lines = trace.lines();
        assert!(lines.next().unwrap().starts_with("cycle,t,controller,q_des_1,q_des_2,q_des_3,q_1"));
        assert_eq!(lines.count(), 3500);
        // The run can be repeated from its folder.
        let again = scratch(&format!("ftcctl-sim-again-{law}"));
        let o = ftcctl(&[
            "sim",
            "--config",
            dir.join("config.toml").to_str().unwrap(),
            "--out",
            again.to_str().unwrap(),
            "--quiet",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(
            std::fs::read_to_string(again.join("trace.csv")).unwrap(),
            trace,
            "{law}: same config, same trace"
        );
    }
    let cmp: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("comparison.json")).unwrap()).unwrap();
    assert_eq!(cmp["laws"].as_array().unwrap().len(), 3);
    assert!(out.join("comparison_tracking_error.png").is_file());
}

#[test]
fn refusals_are_clear_and_exit_2() {
    let cfg = config("paper-sim.toml");
    let cfg = cfg.to_str().unwrap();
    let o = ftcctl(&["sim", "--config", cfg, "--controller", "pid"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("pid") && err.contains("s-tsmc2"), "{err}");

    let o = ftcctl(&["sim", "--config", cfg, "--rate", "300"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("ESO") && err.contains("335"), "the slow rate is refused by the ESO check: {err}");

    let o = ftcctl(&["sim", "--config", "/nonexistent.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent.toml"));
}
