//! The chaos campaign's short version (`tests/chaos/run.sh 90 29`): a real-time rig under a seeded
//! schedule with every kind of event at least once — kills, freezes, switches, faults and their
//! clears, good and bad reloads, CPU stress, the gateway killed and its link cut — and every
//! invariant of its table holding; then hw-bridge killed on a rig of its own, and a lockstep rig
//! under freezes, switches, faults and reloads, ended by a kill. The schedules printed for the
//! seed are the same on a second draw.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_tests::{bin, realtime_slot, scratch};
use std::process::Command;

const SECONDS: &str = "90";
const SEED: &str = "29";

fn run_sh(out: &std::path::Path, extra_env: &[(&str, &str)]) -> std::process::Output {
    let script = ftc_tests::root().join("tests/chaos/run.sh");
    let bindir = bin("ftcctl").parent().unwrap().to_path_buf();
    let mut cmd = Command::new(script);
    cmd.args([SECONDS, SEED]).env("FTC_CHAOS_BIN", bindir).env("FTC_CHAOS_OUT", out);
    for (k, v) in extra_env {
        cmd.env(k, v);
    }
    cmd.output().unwrap()
}

#[test]
fn a_seeded_chaos_campaign_keeps_every_invariant() {
    if !ftc_tests::requires("root (a network namespace for the link's cuts; stress-ng)", ftc_tests::is_root())
    {
        return;
    }
    assert!(ftc_tests::have_or_install(&["stress-ng", "--version"], &["stress-ng"]), "stress-ng");
    let _slot = realtime_slot();
    let out = scratch("chaos");
    let o = run_sh(&out, &[]);
    let text = String::from_utf8_lossy(&o.stdout);
    let table = std::fs::read_to_string(out.join("invariants.md")).unwrap_or_default();
    assert!(o.status.success(), "the campaign failed:\n{table}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(!table.contains("| NO |"), "{table}");
    let events: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(out.join("events.json")).unwrap()).unwrap();
    for kind in ["kill", "freeze", "switch", "fault", "clear", "reload", "stress", "gateway", "cut"] {
        assert!(
            events.iter().any(|e| e["kind"] == kind && e["done"] == true),
            "no `{kind}` event was carried out:\n{text}"
        );
    }
    // Then the bridge, the run's clock, killed on a rig of its own, and a lockstep rig under
    // its own events: each with its rows in the table.
    for row in [
        "a killed hw-bridge: up exits 1",
        "the plant coasts without drive frames",
        "lockstep: a killed controller-svc",
    ] {
        assert!(table.contains(row), "no row `{row}`:\n{table}");
    }
    let saved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("campaign.json")).unwrap()).unwrap();
    assert_eq!(saved["bridge"]["done"], true, "{}", saved["bridge"]);
    let lockstep = saved["lockstep"].as_array().unwrap();
    for kind in ["freeze", "switch", "fault", "reload", "kill"] {
        assert!(lockstep.iter().any(|e| e["kind"] == kind && e["done"] == true), "lockstep: no `{kind}`");
    }
    // The schedule is the seed's: drawn again, the same events at the same times.
    let again = scratch("chaos-schedule");
    let py = ftc_tests::python();
    let o = Command::new(py)
        .arg(ftc_tests::root().join("tests/chaos/campaign.py"))
        .args([
            "--bin",
            "x",
            "--config",
            "x",
            "--seconds",
            SECONDS,
            "--seed",
            SEED,
            "--schedule-only",
            "--out",
        ])
        .arg(&again)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let a = std::fs::read_to_string(out.join("schedule.json")).unwrap();
    let b = std::fs::read_to_string(again.join("schedule.json")).unwrap();
    assert_eq!(a, b, "the same seed draws the same schedule");
    let a = std::fs::read_to_string(out.join("lockstep-schedule.json")).unwrap();
    let b = std::fs::read_to_string(again.join("lockstep-schedule.json")).unwrap();
    assert_eq!(a, b, "and the same lockstep phase");
}
