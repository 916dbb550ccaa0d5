//! Helpers for ftc's integration tests (in `tests/tests/`): they start the real binaries.
//! Test support: a failed setup step should stop the test loudly, so `expect` is the right tool.
#![allow(clippy::expect_used, clippy::unwrap_used)]

pub mod hosts;
pub mod service;
pub mod slurm;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Every `.rs` file under `dir`, leaving out folders named in `skip`.
pub fn rust_sources(dir: &Path, skip: &[&str]) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut dirs = vec![dir.to_path_buf()];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).expect("a readable source folder") {
            let p = e.expect("a folder entry").path();
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            if p.is_dir() {
                if !skip.contains(&name.as_str()) {
                    dirs.push(p);
                }
            } else if name.ends_with(".rs") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// A config file from `config/`.
pub fn config(name: &str) -> PathBuf {
    root().join("config").join(name)
}

/// The path of a workspace binary, built (once per test process) in this test's profile, so a
/// test never runs a stale executable.
pub fn bin(name: &str) -> PathBuf {
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    let dir = BUILT.get_or_init(|| {
        // target/<profile>/deps/<test-exe> → target/<profile>
        let exe = std::env::current_exe().expect("test executable path");
        let dir = exe.parent().and_then(Path::parent).expect("target/<profile>").to_path_buf();
        let release = dir.file_name().is_some_and(|n| n == "release");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.args(["build", "--workspace", "--bins", "--quiet"]).current_dir(root());
        if release {
            cmd.arg("--release");
        }
        let status = cmd.status().expect("run cargo build");
        assert!(status.success(), "cargo build --bins failed");
        dir
    });
    dir.join(name)
}

/// A fresh, empty scratch folder under the target directory.
pub fn scratch(name: &str) -> PathBuf {
    let dir = root().join("target").join("ftc-test-scratch").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// The paper config for a real-time test rig, written into `dir` as `rt.toml`: auto recovery after
/// 25 good cycles (so the machine's own stalls cannot latch the rig) and a short floor
/// measurement; `edits` are further (from, to) replacements. Returns its path.
pub fn realtime_config(dir: &Path, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(config("paper-sim.toml"))
        .expect("paper config")
        .replace("recovery = \"manual\"", "recovery = \"auto\"")
        .replace("auto_good_cycles = 50", "auto_good_cycles = 25")
        .replace("floor_cycles = 1000", "floor_cycles = 200")
        .replace("urdf = \"fara_at2_3dof.urdf\"", &format!("urdf = {:?}", config("fara_at2_3dof.urdf")));
    for (from, to) in edits {
        assert!(text.contains(from), "the paper config has no `{from}`");
        text = text.replace(from, to);
    }
    let path = dir.join("rt.toml");
    std::fs::write(&path, text).expect("write rt.toml");
    path
}

/// Held while a real-time test runs: real-time tests run one at a time, never beside another on
/// the two cores (an exclusive `flock` on a file under the target directory, released on drop).
/// A test that keeps the CPUs busy without a clock of its own (a lockstep run) holds the slot
/// shared ([`busy_slot`]): such tests run beside each other, never beside a real-time one.
#[derive(Debug)]
pub struct RealtimeSlot(#[allow(dead_code)] std::fs::File);

/// Waits for the real-time slot, alone.
pub fn realtime_slot() -> RealtimeSlot {
    slot(libc::LOCK_EX)
}

/// Waits for the real-time slot, shared with other busy tests.
pub fn busy_slot() -> RealtimeSlot {
    slot(libc::LOCK_SH)
}

fn slot(mode: libc::c_int) -> RealtimeSlot {
    use std::os::fd::AsRawFd;
    let dir = root().join("target").join("ftc-test-scratch");
    std::fs::create_dir_all(&dir).expect("scratch dir");
    let file = std::fs::File::create(dir.join("realtime.lock")).expect("lock file");
    // SAFETY: flock on a file descriptor this File owns.
    let rc = unsafe { libc::flock(file.as_raw_fd(), mode) };
    assert_eq!(rc, 0, "flock: {}", std::io::Error::last_os_error());
    RealtimeSlot(file)
}

/// A run folder's trace as (header, rows of fields).
pub fn trace(dir: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(dir.join("trace.csv")).expect("trace.csv");
    let mut lines = text.lines();
    let header = lines.next().expect("header").split(',').map(str::to_owned).collect();
    let rows = lines.map(|l| l.split(',').map(str::to_owned).collect()).collect();
    (header, rows)
}

/// Runs `cmd` (an `ftcctl up` or `sim`), which must succeed; returns its stdout, also printed.
pub fn run_ok(cmd: &mut std::process::Command) -> String {
    let o = cmd.output().expect("the command starts");
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{cmd:?} failed: {}\n{stdout}", String::from_utf8_lossy(&o.stderr));
    println!("{stdout}");
    stdout
}

/// A run folder's report.json.
pub fn report(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).expect("report.json"))
        .expect("report.json is JSON")
}

/// The environment variable that lets a developer without root or a tool skip the tests that need
/// them, explicitly: `FTC_SKIP_ENV_TESTS=1 cargo test --workspace`.
pub const SKIP_ENV_TESTS: &str = "FTC_SKIP_ENV_TESTS";

/// A test needs `what` (root, a tool) and `have` says whether it is there. Without it the test
/// fails with a message naming what is missing, unless [`SKIP_ENV_TESTS`] is set: then it says it
/// skips, and returns false. Never a silent pass.
pub fn requires(what: &str, have: bool) -> bool {
    if have {
        return true;
    }
    if std::env::var_os(SKIP_ENV_TESTS).is_some() {
        println!("SKIPPED: this test needs {what}, and {SKIP_ENV_TESTS} is set");
        return false;
    }
    panic!("this test needs {what}; run it where that holds (CI runs as root with systemd-analyze), or skip it explicitly with {SKIP_ENV_TESTS}=1");
}

/// Whether `check` runs and succeeds; when it does not and the tests run as root (CI), Debian's
/// `packages` are installed first (after an `apt-get update` if the first try fails).
pub fn have_or_install(check: &[&str], packages: &[&str]) -> bool {
    let there = || Command::new(check[0]).args(&check[1..]).output().is_ok_and(|o| o.status.success());
    if !there() && is_root() {
        let apt = |args: &[&str]| {
            Command::new("apt-get")
                .args(args)
                .env("DEBIAN_FRONTEND", "noninteractive")
                .status()
                .is_ok_and(|s| s.success())
        };
        let install = |_: ()| apt(&[&["install", "-y", "-q"], packages].concat());
        if !install(()) {
            apt(&["update", "-q"]);
            install(());
        }
    }
    there()
}

/// True when the tests run as root.
pub fn is_root() -> bool {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() == 0 }
}

/// The bridge's `ftcctl status --json` for `rig`, if a bridge answers.
pub fn rig_status(rig: &str) -> Option<serde_json::Value> {
    let o = Command::new(bin("ftcctl"))
        .args(["status", "--rig", rig, "--json", "--timeout-ms", "500"])
        .output()
        .expect("run ftcctl status");
    serde_json::from_slice(&o.stdout).ok()
}

/// The bridge's current cycle.
pub fn rig_cycle(rig: &str) -> Option<u64> {
    rig_status(rig)?["cycle"].as_u64()
}

/// Waits until `rig`'s bridge has run cycle `k` (a state of the rig, not a time), for a test
/// that needs the rig to have gone on for some cycles; its status then. `None` when the bridge
/// stops answering after it answered (the run ended); fails when a minute passes without getting
/// there (a rig that never comes up among them).
pub fn wait_for_cycle(rig: &str, k: u64) -> Option<serde_json::Value> {
    let start = std::time::Instant::now();
    // Silence is the run's end only once the rig has answered: before, it is still starting.
    let (mut silent, mut answered) = (0, false);
    loop {
        match rig_status(rig) {
            Some(s) if s["cycle"].as_u64().is_some_and(|c| c >= k) => return Some(s),
            Some(_) => (silent, answered) = (0, true),
            None if answered && silent >= 20 => return None,
            None => silent += 1,
        }
        assert!(start.elapsed().as_secs() < 60, "rig {rig} never reached cycle {k}");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

/// A Python virtual environment with the independent readers of `tests/python/requirements.txt`
/// (MCAP's own library, the Prometheus client's text parser), pinned, made once under the target
/// directory.
pub fn python() -> PathBuf {
    let venv = root().join("target").join("py-readers");
    let py = venv.join("bin").join("python");
    if !py.exists() {
        let ok = Command::new("python3").args(["-m", "venv"]).arg(&venv).status().unwrap().success();
        assert!(ok, "python3 -m venv failed");
    }
    let req = root().join("tests/python/requirements.txt");
    let pip = Command::new(&py)
        .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check", "-r"])
        .arg(&req)
        .output()
        .unwrap();
    assert!(
        pip.status.success(),
        "pip install -r {}: {}",
        req.display(),
        String::from_utf8_lossy(&pip.stderr)
    );
    py
}

/// Runs a real-time test whose pass depends on this VM's timing, a second time when its first
/// attempt fails: a stall of the machine (seen here: 5–60 ms, a few times an hour) can land on the
/// cycles a test judges. The first failure is printed with its message, so a flake is seen; a
/// test that fails twice fails. Only for tests that judge timing (trips at given cycles, how many
/// cycles come unflagged), never for their logic.
pub fn twice_on_a_stall(name: &str, test: impl Fn()) {
    if std::panic::catch_unwind(std::panic::AssertUnwindSafe(&test)).is_err() {
        println!(
            "{name}: the first attempt failed (its message is above); the test judges real-time timing on a VM that stalls, so it runs once more"
        );
        test();
    }
}

/// The Foxglove test client's folder (`tests/foxglove`), its npm packages installed once from its
/// `package-lock.json` (`npm ci`): `@foxglove/ws-protocol`, `ws`, `protobufjs`, pinned.
pub fn foxglove_client() -> PathBuf {
    let dir = root().join("tests").join("foxglove");
    if !dir.join("node_modules").join(".package-lock.json").exists() {
        let o = Command::new("npm")
            .args(["ci", "--no-audit", "--no-fund", "--loglevel=error"])
            .current_dir(&dir)
            .output()
            .expect("run npm (Node.js 20 and npm come with the machine)");
        assert!(o.status.success(), "npm ci in {}: {}", dir.display(), String::from_utf8_lossy(&o.stderr));
    }
    dir
}
