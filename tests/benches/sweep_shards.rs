//! The paper map (config/sweeps/paper-joint2.toml: 101 points × 3 laws of the 20 s scenario) on
//! this machine, side by side in one run: `--jobs 1`, `--jobs 2`, four shards × 1 job as four
//! processes at once (no scheduler) and four shards × 1 job as a Slurm array on a one-node cluster
//! with the merge job after it. Points/s of each, and what the merge costs. Every route's
//! `sweep.csv` is checked equal to the `--jobs 1` one.
//!
//! `cargo bench -p ftc-tests --bench sweep_shards` (as root, for Slurm; ~5 min).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_tests::slurm::{have_slurm, Cluster};
use ftc_tests::{bin, config, scratch};
use std::path::Path;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

const POINTS: f64 = 101.0;

fn flags() -> Vec<String> {
    let (cfg, spec) = (config("paper-sim.toml"), config("sweeps/paper-joint2.toml"));
    ["--config", cfg.to_str().unwrap(), "--spec", spec.to_str().unwrap(), "--quiet"]
        .map(str::to_owned)
        .to_vec()
}

fn sweep(args: &[&str], out: &Path) -> Child {
    Command::new(bin("ftcctl")).arg("sweep").args(args).arg("--out").arg(out).args(flags()).spawn().unwrap()
}

fn finish(mut c: Child) {
    assert!(c.wait().unwrap().success(), "an ftcctl sweep failed");
}

fn merge(dir: &Path) -> Duration {
    let t0 = Instant::now();
    let shards: Vec<_> = (1..=4).map(|i| dir.join(format!("shard-{i}"))).collect();
    let status = Command::new(bin("ftcctl"))
        .args(["sweep", "merge"])
        .args(&shards)
        .arg("--out")
        .arg(dir.join("merged"))
        .status()
        .unwrap();
    assert!(status.success(), "merge failed");
    t0.elapsed()
}

fn same_csv(a: &Path, b: &Path) {
    let (a, b) = (std::fs::read(a.join("sweep.csv")).unwrap(), std::fs::read(b.join("sweep.csv")).unwrap());
    assert!(a == b, "sweep.csv differs between routes");
}

fn row(what: &str, took: Duration, merge: Option<Duration>, base: f64) {
    let rate = POINTS / took.as_secs_f64();
    let merge = merge.map_or(String::new(), |m| format!(", merge {:.2} s of it", m.as_secs_f64()));
    println!("  {what:<34} {:>6.1} s  {rate:>5.2} points/s  ×{:.2}{merge}", took.as_secs_f64(), rate / base);
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return; // `cargo bench -- --list` and `cargo test --benches` probe bench binaries.
    }
    let _ = bin("ftcctl"); // build before timing
    let dir = scratch("bench-sweep-shards");
    let time = |f: &dyn Fn()| {
        let t0 = Instant::now();
        f();
        t0.elapsed()
    };
    let one = time(&|| finish(sweep(&["--jobs", "1"], &dir.join("one"))));
    let two = time(&|| finish(sweep(&["--jobs", "2"], &dir.join("two"))));
    let local = dir.join("local");
    let shards = time(&|| {
        let shards: Vec<_> = (1..=4)
            .map(|i| sweep(&["--jobs", "1", "--shard", &format!("{i}/4")], &local.join(format!("shard-{i}"))))
            .collect();
        shards.into_iter().for_each(finish);
    });
    let local_merge = merge(&local);
    let four = shards + local_merge;
    same_csv(&dir.join("one"), &dir.join("two"));
    same_csv(&dir.join("one"), &local.join("merged"));
    let base = POINTS / one.as_secs_f64();
    println!("ftcctl sweep of the paper map, 101 points × 3 laws of 20 s, on this machine's 2 cores:");
    row("--jobs 1", one, None, base);
    row("--jobs 2", two, None, base);
    row("4 shards × 1 job, 4 processes", four, Some(local_merge), base);
    if !have_slurm() {
        println!("  (no Slurm here: run as root to install slurm-wlm and munge for the Slurm row)");
        return;
    }
    let cluster = Cluster::start(&dir.join("cluster"));
    let study = dir.join("slurm");
    let t0 = Instant::now();
    let (array, merge_job) = cluster.submit_sweep(&dir, &bin("ftcctl"), (4, &study, &flags()));
    cluster.wait_done(&format!("{array},{merge_job}"), Duration::from_secs(1800));
    let slurm = t0.elapsed();
    same_csv(&dir.join("one"), &study.join("merged"));
    row("4 shards × 1 job, Slurm array + merge", slurm, None, base);
}
