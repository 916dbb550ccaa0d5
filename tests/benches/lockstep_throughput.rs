//! Lockstep throughput, measured side by side in one run:
//! 1. `ftcctl sim`'s loop in process (no IPC at all),
//! 2. `ftcctl up`: the three real processes through iceoryx2, with event-only waits
//!    (`poll_us = 0`) and with the paper config's polling waits (`poll_us`, default 200 µs),
//!    each recording `run.mcap` (the default); and what the recording costs the lockstep rig:
//!    `MCAP_PAIRS` pairs of polling runs with and without `--no-mcap`, back to back, each pair in
//!    the other order than the one before (a single run's rate varies by ±30 % on this VM, so the
//!    figure is the median of the pairs' ratios, with its quartiles, and ftcctl's own CPU time per
//!    cycle, which varies far less), and `sim` likewise,
//! 3. the floor: a bare iceoryx2 ping-pong with two peer processes doing the same four hops per
//!    cycle (bridge → controller → bridge → plant → bridge) with a frame as large as our largest
//!    (PlantFrame, 104 bytes) and each of the two waits, but no work.
//!
//! `cargo bench -p ftc-tests --bench lockstep_throughput`; the peers are this binary re-run with
//! `--peer`. `FTC_BENCH_REPEATS` (default 5) and `FTC_BENCH_MCAP_PAIRS` (default 15) make a
//! shorter run, e.g. for `tests/bench/old_vs_new.sh`, which repeats the whole bench itself.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use controller_svc::run::sim::simulate;
use ftc_shared::config::control::LawName;
use ftc_shared::config::{Mode, RigConfig};
use ftc_shared::ipc::stream::{RigNode, Stream};
use ftc_shared::service::process::{announce_ready, StopFlag};
use iceoryx2::prelude::*;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("ftc::bench::PingFrame/v1")]
struct PingFrame {
    k: u64,
    data: [f64; 12],
}

/// Runs of each figure (its median is printed).
const REPEATS: usize = 5;

/// Pairs of lockstep `up` runs with and without `run.mcap`.
const MCAP_PAIRS: usize = 15;

fn knob(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn leak(s: String) -> &'static str {
    Box::leak(s.into_boxed_str())
}

/// A peer: echo every ping on `ping-<id>` back on `pong-<id>`, polling for `poll` before it blocks.
fn peer(rig: &str, id: &str, poll: Duration) {
    let stop = StopFlag::install().unwrap();
    let node = RigNode::new(rig, &format!("peer-{id}"), Mode::Lockstep).unwrap();
    let ping = node.inlet::<PingFrame>(Stream::Named(leak(format!("ping-{id}")))).unwrap();
    let pong = node.outlet::<PingFrame>(Stream::Named(leak(format!("pong-{id}")))).unwrap();
    announce_ready();
    while !stop.is_set() {
        if let Some(f) = ping.recv_timeout(Duration::from_millis(100), poll).unwrap() {
            pong.send(f).unwrap();
        }
    }
}

fn ping_pong(cycles: u64, poll: Duration) -> f64 {
    let rig = format!("bench-{}-{}", std::process::id(), poll.as_micros());
    let me = std::env::current_exe().unwrap();
    let mut peers = Vec::new();
    for id in ["a", "b"] {
        let mut child = Command::new(&me)
            .args(["--peer", &rig, id, &poll.as_micros().to_string()])
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        assert_eq!(line.trim(), "ready");
        peers.push(child);
    }
    let node = RigNode::new(&rig, "master", Mode::Lockstep).unwrap();
    let ports: Vec<_> = ["a", "b"]
        .iter()
        .map(|id| {
            let out = node.outlet::<PingFrame>(Stream::Named(leak(format!("ping-{id}")))).unwrap();
            let inp = node.inlet::<PingFrame>(Stream::Named(leak(format!("pong-{id}")))).unwrap();
            while !inp.has_publisher() {
                std::thread::sleep(Duration::from_millis(5));
            }
            (out, inp)
        })
        .collect();
    let mut frame = PingFrame { k: 0, data: [0.5; 12] };
    let t0 = Instant::now();
    for k in 0..cycles {
        frame.k = k;
        for (out, inp) in &ports {
            out.send(frame).unwrap();
            let back = inp.recv_timeout(Duration::from_secs(5), poll).unwrap().expect("peer answered");
            assert_eq!(back.k, k);
        }
    }
    let rate = cycles as f64 / t0.elapsed().as_secs_f64();
    for mut p in peers {
        let _ = Command::new("kill").arg(p.id().to_string()).status();
        let _ = p.wait();
    }
    rate
}

fn in_process(cfg: &RigConfig, mcap: bool) -> f64 {
    let dir = ftc_tests::scratch("bench-sim-mcap");
    let info = controller_svc::recording::RunInfo::of(cfg, "s-tsmc2", "lockstep-in-process");
    let mut log =
        mcap.then(|| controller_svc::recording::McapLog::create(&dir.join("run.mcap"), &info).unwrap());
    let t0 = Instant::now();
    let rows = simulate(cfg, LawName::STsmc2, &[], &mut |_, _| {}, log.as_mut()).unwrap();
    if let Some(log) = log {
        log.finish(&[]).unwrap();
    }
    rows.len() as f64 / t0.elapsed().as_secs_f64()
}

/// The paper config's text and its `[realtime] poll_us` line.
fn paper_and_poll_line() -> (String, String) {
    let text = std::fs::read_to_string(ftc_tests::config("paper-sim.toml")).unwrap();
    let line = text.lines().find(|l| l.starts_with("poll_us = ")).expect("the paper config sets poll_us");
    let line = line.to_owned();
    (text, line)
}

/// The paper config with `[realtime] poll_us` set to `poll_us`, in `dir`.
fn config_with_poll(dir: &std::path::Path, poll_us: u64) -> std::path::PathBuf {
    let (text, line) = paper_and_poll_line();
    let text = text.replacen(&line, &format!("poll_us = {poll_us}"), 1).replace(
        "urdf = \"fara_at2_3dof.urdf\"",
        &format!("urdf = {:?}", ftc_tests::config("fara_at2_3dof.urdf")),
    );
    let path = dir.join(format!("poll-{poll_us}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// The paper config's own poll (µs).
fn default_poll_us() -> u64 {
    let (_, line) = paper_and_poll_line();
    line["poll_us = ".len()..].split_whitespace().next().unwrap().parse().unwrap()
}

/// One `ftcctl up` run: its cycles/s and ftcctl's own CPU time per cycle (µs: supervisor,
/// relays, recorder).
fn three_process(duration_s: &str, run: usize, poll_us: u64, mcap: bool) -> (f64, f64) {
    let out = ftc_tests::scratch(&format!("bench-up-{run}-{poll_us}-{mcap}"));
    let cfg = config_with_poll(&out, poll_us);
    let o = Command::new(ftc_tests::bin("ftcctl"))
        .args(["up", "--config", cfg.to_str().unwrap(), "--quiet"])
        .args(if mcap { &[][..] } else { &["--no-mcap"][..] })
        .args(["--duration", duration_s, "--rig", &format!("bench-up-{}", std::process::id())])
        .args(["--out", out.join("run").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    // "N cycles through three processes in S s (R cycles/s)"
    let line = stdout.lines().find(|l| l.contains("cycles/s")).expect("up prints its throughput");
    let rate = line.split('(').nth(1).and_then(|s| s.split_whitespace().next()).expect("rate");
    let rate: f64 = rate.parse().expect("a number");
    // "CPU share over the run (100 % = one CPU): …, ftcctl (supervisor, recorder) X %."
    let own = stdout.split("ftcctl (supervisor, recorder) ").nth(1).expect("up prints its own CPU share");
    let share: f64 = own.split_whitespace().next().and_then(|x| x.parse().ok()).expect("a share");
    (rate, share / 100.0 / rate * 1e6)
}

fn quartiles(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.25), at(0.5), at(0.75))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("--peer") {
        return peer(&args[2], &args[3], Duration::from_micros(args[4].parse().unwrap()));
    }
    if args.iter().any(|a| a == "--list") {
        return; // `cargo bench -- --list` and `cargo test --benches` probe bench binaries.
    }
    let duration = "40"; // 20 000 cycles at 500 Hz
    let cfg = RigConfig::load(&ftc_tests::config("paper-sim.toml"))
        .and_then(|c| c.edit(|f| f.rig.duration_s = duration.parse().unwrap()))
        .unwrap();
    let cycles = cfg.cycles();
    let _ = ftc_tests::bin("ftcctl"); // build before timing
    let poll_us = default_poll_us();
    let polled = Duration::from_micros(poll_us);
    let (mut sim, mut up_event, mut up_poll, mut floor_event, mut floor_poll) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut sim_mcap = Vec::new();
    let (repeats, mcap_pairs) =
        (knob("FTC_BENCH_REPEATS", REPEATS).max(1), knob("FTC_BENCH_MCAP_PAIRS", MCAP_PAIRS));
    for run in 0..repeats {
        sim.push(in_process(&cfg, false));
        sim_mcap.push(in_process(&cfg, true));
        up_event.push(three_process(duration, run, 0, true).0);
        up_poll.push(three_process(duration, run, poll_us, true).0);
        floor_event.push(ping_pong(cycles, Duration::ZERO));
        floor_poll.push(ping_pong(cycles, polled));
    }
    let (mut with, mut without, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    for pair in 0..mcap_pairs {
        let run = repeats + pair;
        let (a, b) = if pair % 2 == 0 {
            let a = three_process(duration, run, poll_us, true);
            (a, three_process(duration, run, poll_us, false))
        } else {
            let b = three_process(duration, run, poll_us, false);
            (three_process(duration, run, poll_us, true), b)
        };
        ratios.push(a.0 / b.0);
        with.push(a);
        without.push(b);
    }
    let (sim, sim_mcap) = (median(sim), median(sim_mcap));
    let (up_event, up_poll) = (median(up_event), median(up_poll));
    let (floor_event, floor_poll) = (median(floor_event), median(floor_poll));
    println!("lockstep throughput, {cycles} cycles, median of {repeats} (ftcctl up records run.mcap unless --no-mcap):");
    println!("  in-process ftcctl sim, --no-mcap      {sim:>9.0} cycles/s");
    println!(
        "  in-process ftcctl sim, run.mcap       {sim_mcap:>9.0} cycles/s   = {:.3} of --no-mcap",
        sim_mcap / sim
    );
    println!("  ftcctl up, event-only waits           {up_event:>9.0} cycles/s");
    println!(
        "  ftcctl up, poll {poll_us} µs then event    {up_poll:>9.0} cycles/s   = {:.1}× real time at 500 Hz",
        up_poll / 500.0
    );
    let rates = |v: &[(f64, f64)]| median(v.iter().map(|r| r.0).collect());
    let cpu = |v: &[(f64, f64)]| median(v.iter().map(|r| r.1).collect());
    if mcap_pairs > 0 {
        println!(
            "  ftcctl up, poll, run.mcap / --no-mcap  {:>9.0} / {:.0} cycles/s (medians of {mcap_pairs} pairs)",
            rates(&with),
            rates(&without)
        );
        let (q1, q2, q3) = quartiles(ratios);
        println!(
            "    run.mcap costs {:.1} % of the cycles/s (median pair ratio {q2:.3}, quartiles {q1:.3} … {q3:.3})",
            (1.0 - q2) * 100.0
        );
        println!(
            "    ftcctl's own CPU per cycle: {:.2} µs with run.mcap, {:.2} µs without (medians)",
            cpu(&with),
            cpu(&without)
        );
    }
    println!("  ping-pong floor, event-only           {floor_event:>9.0} cycles/s   (4 hops, 104-byte frames, no work)");
    println!("  ping-pong floor, poll {poll_us} µs           {floor_poll:>9.0} cycles/s");
    println!(
        "  ratios: up / sim = {:.3} polling, {:.3} event-only; polling / event-only = {:.2} (up), {:.2} (floor); up / floor = {:.2} polling, {:.2} event-only",
        up_poll / sim,
        up_event / sim,
        up_poll / up_event,
        floor_poll / floor_event,
        up_poll / floor_poll,
        up_event / floor_event
    );
}
