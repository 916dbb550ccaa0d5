//! The real three processes through real iceoryx2 shared memory, started by `ftcctl up`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_tests::{bin, config, scratch};
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn columns(csv: &str, prefixes: &[&str]) -> Vec<Vec<String>> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let keep: Vec<usize> = header
        .iter()
        .enumerate()
        .filter(|(_, h)| {
            prefixes.iter().any(|p| h.strip_prefix(p).is_some_and(|rest| rest.parse::<u32>().is_ok()))
        })
        .map(|(i, _)| i)
        .collect();
    assert!(!keep.is_empty());
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            keep.iter().map(|&i| f[i].to_owned()).collect()
        })
        .collect()
}

#[test]
fn up_trace_equals_sim_bit_for_bit() {
    let cfg = config("paper-sim.toml");
    let cfg = cfg.to_str().unwrap();
    let (up_dir, sim_dir) = (scratch("three-process-up"), scratch("three-process-sim"));
    let common = ["--config", cfg, "--controller", "s-tsmc1", "--duration", "8", "--quiet"];
    let up = Command::new(bin("ftcctl"))
        .arg("up")
        .args(common)
        .args(["--rig", "test-bitexact", "--out", up_dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(up.status.success(), "up failed: {}", String::from_utf8_lossy(&up.stderr));
    let stdout = String::from_utf8_lossy(&up.stdout);
    assert!(stdout.contains("telemetry gaps: 0"), "{stdout}");
    let sim = Command::new(bin("ftcctl"))
        .arg("sim")
        .args(common)
        .args(["--out", sim_dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));

    let a = std::fs::read_to_string(up_dir.join("trace.csv")).unwrap();
    let b = std::fs::read_to_string(sim_dir.join("trace.csv")).unwrap();
    assert_eq!(a.lines().count(), 4001, "8 s at 500 Hz plus the header");
    let (ea, eb) = (columns(&a, &["e_", "tau_"]), columns(&b, &["e_", "tau_"]));
    assert_eq!(ea.len(), eb.len());
    for (k, (x, y)) in ea.iter().zip(&eb).enumerate() {
        assert_eq!(x, y, "cycle {k}: error and torque columns differ");
    }
    assert_eq!(a, b, "the whole trace is the same, not only e and τ");
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(up_dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(rep["mode"], "lockstep");
    assert_eq!(rep["telemetry"]["gaps"], 0);
    assert_eq!(rep["cycles"], 4000);
}

fn alive(pid: u32) -> bool {
    // A reaped child's /proc entry is gone; a zombie would show state Z.
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => stat.split_whitespace().nth(2).is_none_or(|s| s != "Z"),
        Err(_) => false,
    }
}

#[test]
fn killing_a_child_fails_up_naming_it_and_leaves_no_process() {
    let cfg = config("paper-sim.toml");
    let out = scratch("three-process-kill");
    let mut up = Command::new(bin("ftcctl"))
        .args(["up", "--config", cfg.to_str().unwrap(), "--duration", "3000", "--rig", "test-kill"])
        .args(["--out", out.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stderr = BufReader::new(up.stderr.take().unwrap());
    let mut pids = std::collections::HashMap::new();
    let mut line = String::new();
    while pids.len() < 3 {
        line.clear();
        assert!(stderr.read_line(&mut line).unwrap() > 0, "up ended before its children were ready");
        if let Some((name, rest)) =
            line.trim().strip_prefix("ftcctl up: ").and_then(|l| l.split_once(" ready (pid "))
        {
            pids.insert(name.to_owned(), rest.trim_end_matches(')').parse::<u32>().unwrap());
        }
    }
    // Once the run is going (cycle 200), kill the controller as a crash would.
    ftc_tests::wait_for_cycle("test-kill", 200).expect("the lockstep run answers status");
    let victim = pids["controller-svc"];
    assert!(Command::new("kill").args(["-9", &victim.to_string()]).status().unwrap().success());
    let start = Instant::now();
    let status = loop {
        if let Some(s) = up.try_wait().unwrap() {
            break s;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "up did not notice the dead child");
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut stderr, &mut rest).unwrap();
    assert!(!status.success());
    assert!(
        rest.contains("controller-svc") && rest.contains("SIGKILL"),
        "up names the child and how it died: {rest}"
    );
    for (name, pid) in &pids {
        assert!(!alive(*pid), "{name} (pid {pid}) is still running");
    }
}

#[test]
fn a_second_controller_for_the_same_rig_is_refused() {
    let cfg = config("paper-sim.toml");
    let cfg = cfg.to_str().unwrap();
    let args = ["--config", cfg, "--rig", "test-second"];
    let mut first = Command::new(bin("controller-svc"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut ready = String::new();
    BufReader::new(first.stdout.take().unwrap()).read_line(&mut ready).unwrap();
    assert_eq!(ready.trim(), "ready");
    let second = Command::new(bin("controller-svc")).args(args).output().unwrap();
    let _ = Command::new("kill").arg(first.id().to_string()).status();
    let _ = first.wait();
    assert!(!second.status.success());
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(err.contains("ftc/test-second/torque") && err.contains("already has its publisher"), "{err}");
}
