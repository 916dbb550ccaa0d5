//! `ftcctl sweep` on 1 and 2 jobs side by side: points per second (a point is its three laws),
//! medians of five alternating runs of a 4 × 4 map of the paper scenario, and the speed-up.
//!
//! `cargo bench -p ftc-tests --bench sweep_jobs`
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;
use std::time::Instant;

const REPEATS: usize = 5;
const POINTS: f64 = 16.0;

fn sweep(jobs: &str, run: usize) -> f64 {
    let out = ftc_tests::scratch(&format!("bench-sweep-{jobs}-{run}"));
    let t0 = Instant::now();
    let o = Command::new(ftc_tests::bin("ftcctl"))
        .args(["sweep", "--config", ftc_tests::config("paper-sim.toml").to_str().unwrap()])
        .args([
            "--out",
            out.to_str().unwrap(),
            "--rho",
            "0:0.6:4",
            "--f-nm",
            "-90:90:4",
            "--jobs",
            jobs,
            "--quiet",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    POINTS / t0.elapsed().as_secs_f64()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return; // `cargo bench -- --list` and `cargo test --benches` probe bench binaries.
    }
    let _ = ftc_tests::bin("ftcctl"); // build before timing
    let (mut one, mut two) = (Vec::new(), Vec::new());
    for run in 0..REPEATS {
        one.push(sweep("1", run));
        two.push(sweep("2", run));
    }
    let (one, two) = (median(one), median(two));
    println!("ftcctl sweep, 4 × 4 points × 3 laws of the 20 s paper scenario, median of {REPEATS}:");
    println!("  --jobs 1   {one:>6.2} points/s  ({:.1} runs/s)", one * 3.0);
    println!("  --jobs 2   {two:>6.2} points/s  ({:.1} runs/s)", two * 3.0);
    println!("  speed-up   {:.2}×", two / one);
}
