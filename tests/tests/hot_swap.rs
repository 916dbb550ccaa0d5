//! Hot swap with the real processes. Lockstep: scripted switches baseline → s-tsmc1 → s-tsmc2 (the
//! second after the fault) show in the trace from their cycle, bumpless transfer adds no torque
//! step, the same script with hard switches does, tracking stays bounded, and `up` equals `sim`.
//! Real time: `ftcctl switch` takes effect within two cycles of its arrival, an unknown law is
//! refused naming the valid ones and changes nothing, and two clients at once both get answers.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_tests::{bin, config, scratch};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// (cycle, controller, τ per joint, max |e|) of each trace row.
struct Row {
    cycle: u64,
    law: String,
    tau: [f64; 3],
    max_e: f64,
}

fn trace(path: &Path) -> Vec<Row> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (tau, e) = ([col("tau_1"), col("tau_2"), col("tau_3")], [col("e_1"), col("e_2"), col("e_3")]);
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let num = |i: usize| f[i].parse::<f64>().unwrap();
            Row {
                cycle: f[0].parse().unwrap(),
                law: f[2].to_owned(),
                tau: tau.map(num),
                max_e: e.iter().map(|&i| num(i).abs()).fold(0.0, f64::max),
            }
        })
        .collect()
}

/// Largest max_i |τ_k − τ_(k−1)| for lo ≤ k < hi.
fn max_step(rows: &[Row], lo: u64, hi: u64) -> f64 {
    rows.windows(2)
        .filter(|w| w[1].cycle >= lo && w[1].cycle < hi && w[1].cycle == w[0].cycle + 1)
        .map(|w| (0..3).map(|i| (w[1].tau[i] - w[0].tau[i]).abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max)
}

fn run(verb: &str, args: &[&str]) -> Output {
    Command::new(bin("ftcctl")).arg(verb).args(args).output().unwrap()
}

#[test]
fn scripted_switches_in_lockstep_are_exact_and_bumpless() {
    let _slot = ftc_tests::busy_slot();
    let cfg = config("paper-sim.toml");
    let cfg = cfg.to_str().unwrap();
    // 1500 = 3 s, before the fault at 5 s; 3500 = 7 s, after it.
    let switches = [(1500u64, "s-tsmc1"), (3500, "s-tsmc2")];
    let mut steps = Vec::new();
    for hard in [false, true] {
        let suffix = if hard { ":hard" } else { "" };
        let script: Vec<String> = switches.iter().map(|(c, l)| format!("{c}:{l}{suffix}")).collect();
        let mut args = vec!["--config", cfg, "--controller", "baseline", "--duration", "10", "--quiet"];
        for s in &script {
            args.extend(["--switch-at", s.as_str()]);
        }
        let up_dir = scratch(if hard { "hot-swap-up-hard" } else { "hot-swap-up" });
        let up = run(
            "up",
            &[args.as_slice(), &["--rig", "test-swap", "--out", up_dir.to_str().unwrap()]].concat(),
        );
        assert!(up.status.success(), "{}", String::from_utf8_lossy(&up.stderr));
        let rows = trace(&up_dir.join("trace.csv"));
        assert_eq!(rows.len(), 5000);
        // Each law from its cycle on, exactly.
        for r in &rows {
            let want = match r.cycle {
                k if k < 1500 => "baseline",
                k if k < 3500 => "s-tsmc1",
                _ => "s-tsmc2",
            };
            assert_eq!(r.law, want, "cycle {}", r.cycle);
        }
        // Bounded tracking throughout (after the 1 s start-up the paper's errors are mrad).
        let worst = rows.iter().skip(500).map(|r| r.max_e).fold(0.0, f64::max);
        assert!(worst < 5e-3, "max |e| {worst} rad");
        // The report's record of each switch agrees with the trace.
        let rep: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(up_dir.join("report.json")).unwrap()).unwrap();
        let recs = rep["switches"].as_array().unwrap();
        assert_eq!(recs.len(), 2, "{recs:?}");
        for (rec, (c, to)) in recs.iter().zip(switches) {
            assert_eq!((rec["cycle"].as_u64(), rec["to"].as_str()), (Some(c), Some(to)));
            assert_eq!(rec["transfer"], if hard { "hard" } else { "bumpless" });
            let window = max_step(&rows, c, c + 25);
            assert!((rec["max_torque_step"].as_f64().unwrap() - window).abs() < 1e-9);
            let prior = max_step(&rows, c - 500, c);
            println!(
                "{}: switch at {c} to {to}: window step {window:.2} N·m, second before {prior:.2}",
                rec["transfer"]
            );
            steps.push((hard, c, window, prior));
        }
        // Deterministic: `sim` with the same script writes the same trace, bit for bit.
        if !hard {
            let sim_dir = scratch("hot-swap-sim");
            let sim = run("sim", &[args.as_slice(), &["--out", sim_dir.to_str().unwrap()]].concat());
            assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));
            let a = std::fs::read_to_string(up_dir.join("trace.csv")).unwrap();
            let b = std::fs::read_to_string(sim_dir.join("trace.csv")).unwrap();
            assert!(a == b, "up and sim traces differ with the same switch script");
        }
    }
    for &(c, _) in &switches {
        let find = |h: bool| steps.iter().find(|s| s.0 == h && s.1 == c).unwrap();
        let (b, h) = (find(false), find(true));
        // Bumpless: no step beyond the law's own (twice the second before, plus 5 N·m).
        assert!(b.2 <= 2.0 * b.3 + 5.0, "bumpless step {:.2} at {c} vs prior {:.2}", b.2, b.3);
        // Hard: a larger step in the same window.
        assert!(h.2 > b.2, "hard {:.2} vs bumpless {:.2} at {c}", h.2, b.2);
    }
}

/// A real-time rig for `seconds`, with auto recovery so the machine's own stalls do not latch it.
fn realtime_rig(rig: &str, seconds: u32) -> (std::process::Child, std::path::PathBuf) {
    let out = scratch(&format!("hot-swap-{rig}"));
    let cfg = ftc_tests::realtime_config(&out, &[]);
    let child = Command::new(bin("ftcctl"))
        .args(["up", "--config", cfg.to_str().unwrap(), "--mode", "realtime", "--quiet"])
        .args(["--duration", &seconds.to_string(), "--rig", rig, "--out", out.join("run").to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    (child, out)
}

fn json(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!("{e}: {} / {}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
    })
}

/// The controller's status, once the rig answers and runs.
fn wait_running(rig: &str) -> serde_json::Value {
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(30) {
        let o = run("status", &["--rig", rig, "--json"]);
        if o.status.success() {
            let v = json(&o);
            if v["controller"]["state"] == "running" || v["controller"]["state"] == "blending" {
                return v;
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    panic!("rig {rig} never ran");
}

#[test]
fn ftcctl_switches_a_real_time_rig_within_two_cycles() {
    let _slot = ftc_tests::realtime_slot();
    let rig = "test-swap-rt";
    let (up, out) = realtime_rig(rig, 14);
    let before = wait_running(rig);

    // An unknown law: refused, named, nothing changes.
    let o = run("switch", &["no-such-law", "--rig", rig]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("baseline, s-tsmc1, s-tsmc2"), "{err}");
    let after = wait_running(rig);
    assert_eq!(after["controller"]["active"], before["controller"]["active"]);

    // Switches through the control channel: each takes effect within two cycles of arriving.
    // (A switch that meets the machine's own safe stop is refused and retried; one that meets
    // a stall of this VM is reported, and the majority must be within two cycles.)
    let mut laws = ["s-tsmc1", "baseline", "s-tsmc2"].iter().cycle();
    let (mut applied, mut within_two, mut answers) = (Vec::new(), 0, 0);
    let mut to = laws.next().unwrap();
    let start = Instant::now();
    while applied.len() < 6 && start.elapsed() < Duration::from_secs(8) {
        let o = run("switch", &[to, "--rig", rig, "--json"]);
        let v = json(&o);
        answers += 1;
        let c = &v["controller"];
        if o.status.success() && c["message"].as_str().unwrap().starts_with("switched") {
            let (cycle, received) = (c["cycle"].as_u64().unwrap(), c["received_cycle"].as_u64().unwrap());
            println!(
                "switch to {to}: received at cycle {received}, first cycle {cycle}, latency {} µs",
                c["latency_us"]
            );
            assert_eq!(c["active"], *to);
            within_two += usize::from(cycle <= received + 2);
            applied.push((cycle, *to));
            to = laws.next().unwrap();
        } else {
            println!("switch to {to} refused: {}", c["message"]);
        }
        // The next switch once this one's 25-cycle blend is over: 75 cycles on.
        let now = ftc_tests::rig_cycle(rig).expect("the rig answers status");
        ftc_tests::wait_for_cycle(rig, now + 75).expect("the rig runs on");
    }
    assert!(applied.len() >= 3, "only {} of {answers} switches took effect", applied.len());
    assert!(within_two * 2 > applied.len(), "{within_two} of {} within two cycles", applied.len());

    // A live fault on the plant's channel: injected, listed, a bad one refused, cleared.
    let o = run("fault", &["inject", "--joint", "3", "--f-nm", "-30", "--rig", rig]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let answer = String::from_utf8_lossy(&o.stdout).into_owned();
    let injected_s: f64 = answer
        .split("from t = ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("the answer says when: {answer}"));
    let listed = String::from_utf8_lossy(&run("fault", &["list", "--rig", rig]).stdout).into_owned();
    assert!(listed.contains("joint 3 from") && listed.contains("-30"), "{listed}");
    let o = run("fault", &["inject", "--joint", "2", "--rho", "1.5", "--rig", rig]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("ρ(t) < 1"));
    let o = run("fault", &["clear", "--joint", "3", "--rig", rig]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("cleared 1 faults on joint 3"));

    // Two clients at once: both get an answer (one switch, or refusals with a reason).
    wait_running(rig);
    let client = |law: &str| {
        Command::new(bin("ftcctl"))
            .args(["switch", law, "--rig", rig, "--json"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (client("s-tsmc1"), client("baseline"));
    for o in [a.wait_with_output().unwrap(), b.wait_with_output().unwrap()] {
        let v = json(&o);
        assert!(v["controller"]["message"].as_str().is_some_and(|m| !m.is_empty()), "{v}");
    }

    let o = up.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The trace names the new law from each switch's cycle; the report lists the switches.
    let rows = trace(&out.join("run/trace.csv"));
    for (cycle, law) in &applied {
        if let Some(r) = rows.iter().find(|r| r.cycle == *cycle) {
            assert_eq!(r.law, *law, "cycle {cycle}");
        }
    }
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run/report.json")).unwrap()).unwrap();
    let recorded: Vec<u64> =
        rep["switches"].as_array().unwrap().iter().map(|s| s["cycle"].as_u64().unwrap()).collect();
    for (cycle, _) in &applied {
        assert!(recorded.contains(cycle), "switch at {cycle} missing from the report: {recorded:?}");
    }
    assert!(rep["switches"].as_array().unwrap().iter().all(|s| s["latency_us"].as_f64().is_some()));
    faults_show_in_the_recording(&out.join("run/run.mcap"), injected_s);
}

/// The plant's frames in `run.mcap` carry the faults acting: the config's (the paper's Eq. 34 on
/// joint 2 from 5 s) and the live one on joint 3, none up to its injection (the answer's time,
/// printed to the ms), then one, none at the end (cleared).
fn faults_show_in_the_recording(path: &Path, injected_s: f64) {
    let rec = controller_svc::recording::Recording::open(path).unwrap();
    let plant = rec.frames::<ftc_shared::ipc::frames::PlantFrame>().unwrap();
    assert!(plant
        .iter()
        .all(|p| p.actuator_faults[1] == u8::from(p.t_s >= 5.0) && p.actuator_faults[0] == 0));
    let at = plant.iter().position(|p| p.actuator_faults[2] != 0).expect("the live fault is recorded");
    assert_eq!(plant[at].actuator_faults[2], 1);
    // The frame before it was sent before the injection (a frame the recorder missed is no gap).
    let (before, first) = (plant[at.saturating_sub(1)].t_s, plant[at].t_s);
    assert!(
        at > 0 && before <= injected_s + 1e-3,
        "fault first at {first} s, after {before} s; injected at {injected_s} s"
    );
    assert!(first > injected_s - 1e-3, "fault first at {first} s, injected at {injected_s} s");
    assert_eq!(plant.last().unwrap().actuator_faults[2], 0, "cleared by the end");
}
