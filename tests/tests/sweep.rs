//! `ftcctl sweep`: a 2 × 2 map gives its rows, the same whatever `--jobs`; a point repeated with
//! `ftcctl sim` gives the same trace byte for byte; bad input exits 2 before any run.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_tests::{bin, config, scratch};
use std::path::Path;
use std::process::{Command, Output};

fn ftcctl(args: &[&str]) -> Output {
    Command::new(bin("ftcctl")).args(args).output().unwrap()
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A 2 × 2 sweep of the paper scenario cut to 6 s (the fault at 5 s), into `out`.
fn small_sweep(out: &Path, jobs: &str, extra: &[&str]) -> Output {
    let cfg = config("paper-sim.toml");
    let mut args = vec!["sweep", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()];
    args.extend(["--rho", "0,0.5", "--f-nm", "-40,40", "--duration", "6", "--jobs", jobs, "--quiet"]);
    args.extend(extra);
    ftcctl(&args)
}

#[test]
fn a_two_by_two_sweep_gives_four_rows_per_law_whatever_the_jobs() {
    let _slot = ftc_tests::busy_slot();
    let (one, two) = (scratch("sweep-jobs1"), scratch("sweep-jobs2"));
    ok(&small_sweep(&one, "1", &[]));
    ok(&small_sweep(&two, "2", &[]));
    let a = std::fs::read_to_string(one.join("sweep.csv")).unwrap();
    let b = std::fs::read_to_string(two.join("sweep.csv")).unwrap();
    assert!(a == b, "--jobs 1 and --jobs 2 wrote different sweep.csv");
    let header: Vec<&str> = a.lines().next().unwrap().split(',').collect();
    for col in [
        "controller",
        "joint",
        "rho",
        "f_nm",
        "onset_s",
        "rate_hz",
        "guard",
        "post_fault_peak_rad_1",
        "settle_s_3",
        "max_sync_spread_rad",
        "lost",
    ] {
        assert!(header.contains(&col), "no column {col}: {header:?}");
    }
    let rows: Vec<Vec<&str>> = a.lines().skip(1).map(|l| l.split(',').collect()).collect();
    for law in ["baseline", "s-tsmc1", "s-tsmc2"] {
        let mine: Vec<&Vec<&str>> = rows.iter().filter(|r| r[0] == law).collect();
        assert_eq!(mine.len(), 4, "{law}");
        let cells: Vec<(&str, &str)> = mine.iter().map(|r| (r[2], r[3])).collect();
        assert_eq!(cells, [("0", "-40"), ("0", "40"), ("0.5", "-40"), ("0.5", "40")], "{law}");
    }
    // A larger fault, a larger peak: ρ = 0.5 with f = 40 is worse than no ρ, for every law.
    let peak = |r: &Vec<&str>| -> f64 { r[11].parse().unwrap() };
    for law in ["baseline", "s-tsmc1", "s-tsmc2"] {
        let mine: Vec<&Vec<&str>> = rows.iter().filter(|r| r[0] == law).collect();
        assert!(peak(mine[3]) > peak(mine[1]), "{law}: {} vs {}", peak(mine[3]), peak(mine[1]));
    }
    for f in
        ["sweep.json", "sweep.md", "heatmap_j2_onset5_500hz_power.png", "boundary_j2_onset5_500hz_power.png"]
    {
        assert!(one.join(f).is_file(), "no {f}");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(one.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(json["rows"].as_array().unwrap().len(), 12);
}

#[test]
fn a_point_is_a_sim_run_of_the_same_fault_byte_for_byte() {
    let _slot = ftc_tests::busy_slot();
    let out = scratch("sweep-vs-sim");
    let cfg = config("paper-sim.toml");
    ok(&ftcctl(&[
        "sweep",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.join("sweep").to_str().unwrap(),
        "--controller",
        "s-tsmc2",
        "--joint",
        "2",
        "--rho",
        "0.3",
        "--f-nm",
        "-40",
        "--onset",
        "5",
        "--duration",
        "6",
        "--keep-traces",
        "--quiet",
    ]));
    // The same fault written into the config by hand, run by `sim`.
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace("urdf = \"fara_at2_3dof.urdf\"", &format!("urdf = {:?}", config("fara_at2_3dof.urdf")))
        .replace("duration_s = 20.0", "duration_s = 6.0")
        .replace(
            "rho = [{ kind = \"sin\", amplitude = 0.4, omega = \"pi\" }]",
            "rho = [{ kind = \"constant\", value = 0.3 }]",
        )
        .replace(
            "f_nm = [{ kind = \"sin\", amplitude = -80.0, omega = \"pi/2\" }]",
            "f_nm = [{ kind = \"constant\", value = -40.0 }]",
        );
    assert!(
        text.contains("value = 0.3") && text.contains("value = -40.0"),
        "the paper's fault lines changed"
    );
    let by_hand = out.join("constant-fault.toml");
    std::fs::write(&by_hand, text).unwrap();
    ok(&ftcctl(&[
        "sim",
        "--config",
        by_hand.to_str().unwrap(),
        "--controller",
        "s-tsmc2",
        "--quiet",
        "--out",
        out.join("sim").to_str().unwrap(),
    ]));
    let sweep = std::fs::read(out.join("sweep/traces/p00000-s-tsmc2/trace.csv")).unwrap();
    let sim = std::fs::read(out.join("sim/trace.csv")).unwrap();
    assert_eq!(sweep.len(), sim.len());
    assert!(sweep == sim, "the sweep's trace differs from sim's for the same fault");
}

#[test]
fn bad_input_exits_2_before_any_run() {
    let cfg = config("paper-sim.toml");
    let cfg = cfg.to_str().unwrap();
    let base = scratch("sweep-bad");
    let full = scratch("sweep-bad-full");
    std::fs::write(full.join("something"), "x").unwrap();
    let cases: Vec<(&str, Vec<&str>, &str)> = vec![
        ("an empty list", vec!["--rho", ""], "empty"),
        ("a malformed list", vec!["--f-nm", "a,b"], "--f-nm"),
        ("a malformed range", vec!["--f-nm", "-100:100"], "start:stop:n"),
        ("ρ reaching 1", vec!["--rho", "0.5,1.0"], "ρ(t) < 1"),
        ("a joint out of range", vec!["--joint", "4"], "joint"),
        ("a rate the ESO refuses", vec!["--rate", "300"], "ESO"),
        ("too many points", vec!["--rho", "0:0.5:101", "--f-nm", "-100:100:100"], "--yes"),
        ("an unknown guard", vec!["--guard", "pid"], "power, product"),
        ("an onset after the end", vec!["--onset", "30"], "before the run's end"),
        ("tolerance above lost", vec!["--tolerance-rad", "0.5", "--lost-rad", "0.1"], "tolerance"),
    ];
    for (what, extra, says) in cases {
        let mut args = vec!["sweep", "--config", cfg, "--out", base.to_str().unwrap(), "--quiet"];
        args.extend(extra);
        let o = ftcctl(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: {err}");
        assert!(err.contains(says), "{what}: the message should say `{says}`: {err}");
        assert!(!base.join("sweep.csv").exists(), "{what}: a run happened");
    }
    // A sweep file's joints are checked as the command line's.
    let spec = base.join("half-joint.toml");
    std::fs::write(&spec, "joint = [1.5]\nrho = [0.1]\n").unwrap();
    let o = ftcctl(&[
        "sweep",
        "--config",
        cfg,
        "--out",
        base.join("out").to_str().unwrap(),
        "--spec",
        spec.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("whole numbers"), "{err}");
    let o = ftcctl(&["sweep", "--config", cfg, "--out", full.to_str().unwrap(), "--rho", "0", "--quiet"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--force"), "{err}");
}

#[test]
fn ctrl_c_keeps_the_finished_runs_and_writes_them() {
    let _slot = ftc_tests::busy_slot();
    let out = scratch("sweep-interrupt");
    let cfg = config("paper-sim.toml");
    let mut child = Command::new(bin("ftcctl"))
        .args(["sweep", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .args(["--rho", "0:0.9:10", "--f-nm", "-100:100:5", "--quiet"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // SIGINT once the sweep is under way (its progress is internal: give it two seconds).
    std::thread::sleep(std::time::Duration::from_secs(2));
    // SAFETY: kill with our own child's pid and a valid signal.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    let finished = json["finished"].as_u64().unwrap();
    assert!(json["interrupted"].as_bool().unwrap());
    assert!(finished < 150, "{finished} of 150 runs: the signal came after the end");
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count() as u64, finished + 1, "one row per finished run");
    assert!(std::fs::read_to_string(out.join("sweep.md")).unwrap().contains("interrupted"));
}

/// `ftcctl sweep merge DIRS --out OUT`.
fn merge(dirs: &[&Path], out: &Path) -> Output {
    let mut c = Command::new(bin("ftcctl"));
    c.args(["sweep", "merge"]).args(dirs).arg("--out").arg(out).arg("--quiet");
    c.output().unwrap()
}

fn same_files(a: &Path, b: &Path) {
    let mut n = 0;
    for f in std::fs::read_dir(a).unwrap() {
        let name = f.unwrap().file_name();
        let (x, y) =
            (std::fs::read(a.join(&name)).unwrap(), std::fs::read(b.join(&name)).unwrap_or_default());
        assert!(x == y, "{name:?} differs between {} and {}", a.display(), b.display());
        n += 1;
    }
    assert_eq!(n, 5, "sweep.csv, sweep.json, sweep.md and two maps");
}

/// Copies a shard folder and edits its manifest.
fn altered(from: &Path, to: &Path, edit: impl Fn(&mut serde_json::Value)) {
    std::fs::create_dir_all(to).unwrap();
    for f in ["shard.json", "runs.jsonl", "shard.csv"] {
        std::fs::copy(from.join(f), to.join(f)).unwrap();
    }
    let mut m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(to.join("shard.json")).unwrap()).unwrap();
    edit(&mut m);
    std::fs::write(to.join("shard.json"), serde_json::to_string(&m).unwrap()).unwrap();
}

#[test]
fn two_shards_merge_to_the_one_machine_bytes_resume_from_their_journal_and_a_bad_set_is_refused_by_name() {
    let _slot = ftc_tests::busy_slot();
    let base = scratch("sweep-shards");
    let (whole, s1, s2) = (base.join("whole"), base.join("s1"), base.join("s2"));
    ok(&small_sweep(&whole, "2", &[]));
    ok(&small_sweep(&s1, "1", &["--shard", "1/2"]));
    ok(&small_sweep(&s2, "2", &["--shard", "2/2"]));
    // Points 0 and 2 are shard 1's, 1 and 3 shard 2's: six runs each.
    let rows = |d: &Path| std::fs::read_to_string(d.join("shard.csv")).unwrap().lines().count() - 1;
    assert_eq!((rows(&s1), rows(&s2)), (6, 6));
    ok(&merge(&[&s2, &s1], &base.join("merged")));
    same_files(&whole, &base.join("merged"));

    // A complete shard run again does nothing; a partial one does only what is missing.
    let again = small_sweep(&s1, "1", &["--shard", "1/2"]);
    ok(&again);
    assert!(
        String::from_utf8_lossy(&again.stdout).contains("nothing to run"),
        "{}",
        String::from_utf8_lossy(&again.stdout)
    );
    let partial = base.join("s2-partial");
    altered(&s2, &partial, |m| m["complete"] = false.into());
    let journal = std::fs::read_to_string(partial.join("runs.jsonl")).unwrap();
    let first: Vec<&str> = journal.lines().take(2).collect();
    let torn = &journal.lines().nth(2).unwrap()[..20];
    // Two whole runs, a line that is not text (a disk's garbage) and a run cut by a kill.
    let mut bytes = format!("{}\n", first.join("\n")).into_bytes();
    bytes.extend_from_slice(b"\xff\xfe{\"run\": 1\x80}\n");
    bytes.extend_from_slice(torn.as_bytes());
    std::fs::write(partial.join("runs.jsonl"), bytes).unwrap();
    let resumed = small_sweep(&partial, "1", &["--shard", "2/2"]);
    ok(&resumed);
    let said = String::from_utf8_lossy(&resumed.stdout);
    assert!(said.contains("shard 2/2: 2 of its 6 runs from an earlier attempt"), "{said}");
    ok(&merge(&[&s1, &partial], &base.join("merged-resumed")));
    same_files(&whole, &base.join("merged-resumed"));

    // Each bad set exits 2 naming what is wrong, and writes nothing.
    let foreign = base.join("foreign");
    ok(&small_sweep(&foreign, "2", &["--shard", "2/2", "--lost-rad", "0.2"]));
    let (twice, build, unfinished, empty) =
        (base.join("twice"), base.join("build"), base.join("unfinished"), base.join("empty"));
    altered(&s1, &twice, |_| {});
    altered(&s2, &build, |m| m["build"] = "0.1.0 0123456789abcdef".into());
    altered(&s2, &unfinished, |m| m["complete"] = false.into());
    std::fs::create_dir_all(&empty).unwrap();
    let cases: [(&str, Vec<&Path>, String); 6] = [
        ("missing", vec![&s1], "shards missing: 2, of 2".to_owned()),
        (
            "twice",
            vec![&s1, &twice, &s2],
            format!("shard 1/2 is given twice: {} and {}", s1.display(), twice.display()),
        ),
        (
            "foreign",
            vec![&s1, &foreign],
            format!("{} is shard 2/2 of another sweep than {}", foreign.display(), s1.display()),
        ),
        (
            "build",
            vec![&s1, &build],
            format!("{} was run by another build (0.1.0 0123456789abcdef)", build.display()),
        ),
        (
            "unfinished",
            vec![&s1, &unfinished],
            format!("{}: shard 2/2 is not complete", unfinished.display()),
        ),
        ("empty", vec![&s1, &empty], format!("{}: no shard.json", empty.display())),
    ];
    for (what, dirs, want) in cases {
        let out = base.join(format!("merged-{what}"));
        let o = merge(&dirs, &out);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: {err}");
        assert!(err.contains(&want), "{what}: wanted `{want}` in: {err}");
        assert!(!out.join("sweep.csv").exists(), "{what}: a merge was written");
    }
    // A shard folder of another sweep is not overwritten without --force.
    let o = small_sweep(&foreign, "1", &["--shard", "2/2"]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("of another sweep or build"));
}
