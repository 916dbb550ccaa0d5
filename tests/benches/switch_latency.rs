//! Switch latency in real time: 100 switches through `ftc/<rig>/control` against a running
//! 500 Hz rig, each from the request's send to the first torque under the new law, plus how
//! many cycles after its arrival each took effect. Laws alternate, and so do bumpless and hard
//! transfers, whose torque steps the run's report lists side by side.
//!
//! `cargo bench -p ftc-tests --bench switch_latency`
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_shared::ipc::control::{self as control_channel, code, ControlRequest};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const SWITCHES: usize = 100;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    let rig = "bench-switch";
    let out = ftc_tests::scratch("bench-switch-latency");
    let text = std::fs::read_to_string(ftc_tests::config("paper-sim.toml"))
        .unwrap()
        .replace("recovery = \"manual\"", "recovery = \"auto\"")
        .replace(
            "urdf = \"fara_at2_3dof.urdf\"",
            &format!("urdf = {:?}", ftc_tests::config("fara_at2_3dof.urdf")),
        );
    let cfg = out.join("rt.toml");
    std::fs::write(&cfg, text).unwrap();
    let mut up = Command::new(ftc_tests::bin("ftcctl"))
        .args(["up", "--config", cfg.to_str().unwrap(), "--mode", "realtime", "--quiet", "--duration", "90"])
        .args(["--rig", rig, "--out", out.join("run").to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let status = ControlRequest::new(control_channel::request::STATUS);
    let start = Instant::now();
    while control_channel::call(rig, status, Duration::from_millis(500))
        .map_or(true, |r| r.state != control_channel::state::RUNNING)
    {
        assert!(start.elapsed() < Duration::from_secs(30), "the rig never ran");
        std::thread::sleep(Duration::from_millis(100));
    }
    let laws = ["s-tsmc1", "baseline", "s-tsmc2"];
    let (mut latency_us, mut after, mut refused) = (Vec::new(), Vec::new(), 0);
    let mut i = 0;
    while latency_us.len() < SWITCHES && start.elapsed() < Duration::from_secs(80) {
        let law = laws[i % 3];
        let r =
            control_channel::call(rig, ControlRequest::switch(law, i % 2 == 1, 0), Duration::from_secs(2))
                .unwrap();
        if r.code == code::OK {
            latency_us.push(r.latency_ns as f64 / 1e3);
            after.push(r.cycle - r.received_cycle);
            i += 1;
        } else {
            refused += 1; // the machine's own safe stops; retried
        }
        std::thread::sleep(Duration::from_millis(120));
    }
    let _ = Command::new("kill").args(["-INT", &up.id().to_string()]).status();
    let _ = up.wait();
    latency_us.sort_by(f64::total_cmp);
    after.sort();
    let n = latency_us.len();
    println!("{n} switches ({refused} refused by a safe stop of this machine and retried)");
    println!(
        "switch latency, request sent → first torque under the new law (µs): p50 {:.0} · p90 {:.0} · p99 {:.0} · max {:.0}",
        percentile(&latency_us, 0.5),
        percentile(&latency_us, 0.9),
        percentile(&latency_us, 0.99),
        latency_us[n - 1]
    );
    let count = |c: u64| after.iter().filter(|a| **a == c).count();
    println!(
        "cycles from arrival to effect: 1 → {} · 2 → {} · more → {}",
        count(1),
        count(2),
        after.iter().filter(|a| **a > 2).count()
    );
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run/report.json")).unwrap_or_default())
            .unwrap_or_default();
    if let Some(sw) = rep["switches"].as_array() {
        for t in ["bumpless", "hard"] {
            let mut steps: Vec<f64> = sw
                .iter()
                .filter(|s| s["transfer"] == t)
                .filter_map(|s| s["max_torque_step"].as_f64())
                .collect();
            steps.sort_by(f64::total_cmp);
            if !steps.is_empty() {
                println!(
                    "{t}: {} switches, torque step in the window p50 {:.1} N·m, max {:.1} N·m",
                    steps.len(),
                    percentile(&steps, 0.5),
                    steps[steps.len() - 1]
                );
            }
        }
    }
}
