//! The fault supervisor with the real binaries: thresholds calibrated from fault-free runs
//! (`ftcctl calibrate`), one escalation to the fault law within 10 cycles of the paper's fault,
//! `sim` and a lockstep `up` bit-identical, fixed-law runs as they were, bad policies refused
//! naming the key, `--controller all` with and without thresholds, and on a real-time rig an
//! operator's switch pinning the law until `ftcctl supervise auto` hands it back.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_tests::{bin, config, report, run_ok, scratch};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn ftcctl(args: &[&str]) -> Output {
    Command::new(bin("ftcctl")).args(args).output().unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `ftcctl calibrate` on the paper scenario (7 s): thresholds.toml and its plot.
fn calibrate(dir: &Path) -> PathBuf {
    let cal = dir.join("cal");
    let paper = config("paper-sim.toml");
    let out = run_ok(
        Command::new(bin("ftcctl"))
            .args(["calibrate", "--config", s(&paper), "--duration", "7"])
            .args(["--out", s(&cal)]),
    );
    assert!(out.contains("joint 2: φ̂ in ["), "{out}");
    assert!(cal.join("phi_hat.png").is_file() && cal.join("calibration.json").is_file());
    let text = std::fs::read_to_string(cal.join("thresholds.toml")).unwrap();
    let t: toml::Value = toml::from_str(&text).unwrap();
    let (lo, hi) = (t["eso"]["fault_lower"].as_array().unwrap(), t["eso"]["fault_upper"].as_array().unwrap());
    assert_eq!((lo.len(), hi.len()), (3, 3), "{text}");
    for (l, h) in lo.iter().zip(hi) {
        assert!(l.as_float().unwrap() < 0.0 && h.as_float().unwrap() > 0.0, "{text}");
    }
    assert!(text.contains("# joint 1: envelope ["), "the envelope is in the comments\n{text}");
    cal.join("thresholds.toml")
}

#[test]
fn the_supervisor_escalates_once_at_the_fault_and_sim_equals_up() {
    let _slot = ftc_tests::busy_slot();
    let dir = scratch("supervisor-paper");
    let th = calibrate(&dir);
    let paper = config("paper-sim.toml");
    let common = ["--config", s(&paper), "--duration", "7", "--thresholds", s(&th), "--quiet"];
    let sim = dir.join("sim");
    run_ok(Command::new(bin("ftcctl")).arg("sim").args(common).args([
        "--controller",
        "supervisor",
        "--out",
        s(&sim),
    ]));
    let rep = report(&sim);
    assert_eq!(rep["controller"], "supervisor");
    let switches = rep["supervisor"]["switches"].as_array().unwrap();
    assert_eq!(switches.len(), 1, "one automatic switch: {switches:?}");
    let w = &switches[0];
    assert_eq!(
        (w["from"].as_str(), w["to"].as_str(), w["reason"].as_str()),
        (Some("baseline"), Some("s-tsmc2"), Some("fault"))
    );
    let cycle = w["cycle"].as_u64().unwrap();
    assert!((2501..=2510).contains(&cycle), "the switch within 10 cycles of the onset (2500): {cycle}");
    assert!(w["state"].as_str().unwrap().contains("joint 2"), "{w}");
    assert!(w["phi_hat"][1].as_f64().unwrap() < 0.0, "the φ̂ that caused it: {w}");
    // The trace names the law applied each cycle and the supervisor's state.
    let (header, rows) = ftc_tests::trace(&sim);
    assert_eq!(header.last().unwrap(), "supervisor");
    let at = |k: u64| &rows[k as usize];
    assert_eq!((at(cycle - 1)[2].as_str(), at(cycle)[2].as_str()), ("baseline", "s-tsmc2"));
    assert_eq!(at(100).last().unwrap(), "nominal");
    assert!(at(cycle).last().unwrap().starts_with("fault on joint"), "{:?}", at(cycle).last());

    // The same run through the three processes, lockstep: byte for byte.
    let up = dir.join("up");
    run_ok(Command::new(bin("ftcctl")).arg("up").args(common).args([
        "--controller",
        "supervisor",
        "--out",
        s(&up),
        "--rig",
        "test-sup-up",
        "--no-mcap",
    ]));
    let (a, b) =
        (std::fs::read(sim.join("trace.csv")).unwrap(), std::fs::read(up.join("trace.csv")).unwrap());
    assert!(a == b, "sim and up differ");
    assert_eq!(report(&up)["supervisor"]["switches"], rep["supervisor"]["switches"]);

    // A fixed law with the same thresholds: no supervisor column, no automatic switch.
    let fixed = dir.join("fixed");
    run_ok(Command::new(bin("ftcctl")).arg("sim").args(common).args([
        "--controller",
        "baseline",
        "--out",
        s(&fixed),
    ]));
    let (header, _) = ftc_tests::trace(&fixed);
    assert_eq!(header.last().unwrap(), "flags");
    let rep = report(&fixed);
    assert_eq!(rep["supervisor"]["on"], false);
    assert_eq!(rep["supervisor"]["switches"].as_array().unwrap().len(), 0);
}

#[test]
fn a_transient_fault_on_another_joint_escalates_and_comes_back_once_cleared() {
    let _slot = ftc_tests::busy_slot();
    let dir = scratch("supervisor-transient");
    let th = calibrate(&dir);
    // A constant fault on joint 3 from 3 s to 4 s; the hold (default 3 s) then returns to nominal.
    let text = std::fs::read_to_string(config("paper-sim.toml")).unwrap().replace(
        "[[plant.fault]]\njoint = 2\nonset_s = 5.0\nrho = [{ kind = \"sin\", amplitude = 0.4, omega = \"pi\" }]\nf_nm = [{ kind = \"sin\", amplitude = -80.0, omega = \"pi/2\" }]",
        "[[plant.fault]]\njoint = 3\nonset_s = 3.0\nuntil_s = 4.0\nrho = [{ kind = \"constant\", value = 0.3 }]\nf_nm = [{ kind = \"constant\", value = 30.0 }]",
    )
    .replace("urdf = \"fara_at2_3dof.urdf\"", &format!("urdf = {:?}", config("fara_at2_3dof.urdf")));
    assert!(text.contains("until_s = 4.0"));
    let cfg = dir.join("transient.toml");
    std::fs::write(&cfg, text).unwrap();
    let out = dir.join("run");
    run_ok(
        Command::new(bin("ftcctl"))
            .args(["sim", "--config", s(&cfg), "--duration", "9", "--controller", "supervisor"])
            .args(["--thresholds", s(&th), "--out", s(&out), "--quiet"]),
    );
    let sw = report(&out)["supervisor"]["switches"].as_array().unwrap().clone();
    let reasons: Vec<&str> = sw.iter().map(|w| w["reason"].as_str().unwrap()).collect();
    assert_eq!(reasons, ["fault", "fault_cleared"], "{sw:?}");
    let (up, down) = (sw[0]["cycle"].as_u64().unwrap(), sw[1]["cycle"].as_u64().unwrap());
    assert!((1501..=1510).contains(&up), "escalation within 10 cycles of 3 s: {up}");
    assert!(sw[0]["state"].as_str().unwrap().contains("joint 3"), "{sw:?}");
    assert!(down >= 2000 + 1500, "back only after the fault ended and the 3 s hold: {down}");
    assert_eq!(sw[1]["to"], "baseline");
}

#[test]
fn bad_policies_exit_2_naming_the_key() {
    let dir = scratch("supervisor-bad");
    let th = dir.join("th.toml");
    std::fs::write(&th, "[eso]\nfault_lower = -2.0\nfault_upper = 2.0\n").unwrap();
    let paper = std::fs::read_to_string(config("paper-sim.toml"))
        .unwrap()
        .replace("urdf = \"fara_at2_3dof.urdf\"", &format!("urdf = {:?}", config("fara_at2_3dof.urdf")));
    let cases = [
        ("[supervisor]\non_fault = \"pid\"\n", true, "pid"),
        ("[supervisor]\nnominal = \"s-tsmc2\"\n", true, "supervisor.on_fault"),
        ("[supervisor]\nhold_s = -1.0\n", true, "supervisor.hold_s"),
        ("[supervisor]\nmax_late_share = 0.0\n", true, "supervisor.max_late_share"),
        ("", false, "eso.fault_lower"),
    ];
    for (i, (section, with_thresholds, key)) in cases.iter().enumerate() {
        let cfg = dir.join(format!("bad{i}.toml"));
        std::fs::write(&cfg, format!("{paper}\n{section}")).unwrap();
        let mut args = vec!["sim", "--config", s(&cfg), "--controller", "supervisor", "--duration", "1"];
        args.extend(["--out", s(&dir), "--quiet"]);
        if *with_thresholds {
            args.extend(["--thresholds", s(&th)]);
        }
        let o = ftcctl(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{section}: {err}");
        assert!(err.contains(key), "{section}: the error names {key}: {err}");
    }
    // A thresholds file that is no thresholds file.
    std::fs::write(&th, "[eso]\nfault_lower = -2.0\n").unwrap();
    let o =
        ftcctl(&["sim", "--config", s(&config("paper-sim.toml")), "--thresholds", s(&th), "--out", s(&dir)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("fault_upper"));
}

#[test]
fn all_adds_the_supervisor_only_with_thresholds() {
    let _slot = ftc_tests::busy_slot();
    let dir = scratch("supervisor-all");
    let paper = config("paper-sim.toml");
    // `sim --controller all` for `seconds`, into `out`, with `extra` flags.
    let all = |seconds: &str, out: &str, extra: &[&str]| {
        let base = ["sim", "--config", s(&paper), "--controller", "all", "--duration", seconds, "--no-mcap"];
        ftcctl(&[&base[..], &["--out", s(&dir.join(out))], extra].concat())
    };
    let o = all("2", "a", &[]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("the supervisor was left out"));
    assert!(!dir.join("a/supervisor").exists());
    let th = dir.join("th.toml");
    std::fs::write(&th, "[eso]\nfault_lower = [-1.2, -1.2, -2.0]\nfault_upper = [1.2, 1.2, 2.0]\n").unwrap();
    let o = all("6", "b", &["--thresholds", s(&th)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("supervisor"));
    let cmp = std::fs::read_to_string(dir.join("b/comparison.md")).unwrap();
    assert!(cmp.contains("| supervisor |"), "{cmp}");
    // The sweep's rows and map panel.
    let sw = dir.join("sweep");
    let o = ftcctl(&[
        "sweep",
        "--config",
        s(&paper),
        "--duration",
        "6",
        "--rho",
        "0.2",
        "--f-nm",
        "-60,60",
        "--thresholds",
        s(&th),
        "--out",
        s(&sw),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(sw.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().filter(|l| l.starts_with("supervisor,")).count(), 2, "{csv}");
}

/// The rig's controller status, as JSON.
fn status(rig: &str) -> serde_json::Value {
    let o = ftcctl(&["status", "--rig", rig, "--json"]);
    serde_json::from_slice(&o.stdout).unwrap_or(serde_json::Value::Null)
}

fn wait_for(rig: &str, what: &str, ok: impl Fn(&serde_json::Value) -> bool) -> serde_json::Value {
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(20) {
        let v = status(rig);
        if ok(&v) {
            return v;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    panic!("rig {rig}: {what} never came; last status {}", status(rig));
}

#[test]
fn an_operator_pins_the_law_and_hands_it_back() {
    let _slot = ftc_tests::realtime_slot();
    let dir = scratch("supervisor-operator");
    let cfg = ftc_tests::realtime_config(&dir, &[("active = \"s-tsmc2\"", "active = \"supervisor\"")]);
    let th = dir.join("th.toml");
    std::fs::write(&th, "[eso]\nfault_lower = [-50.0, -50.0, -50.0]\nfault_upper = [50.0, 50.0, 50.0]\n")
        .unwrap();
    let rig = "test-sup-operator";
    let mut up = Command::new(bin("ftcctl"))
        .args(["up", "--config", s(&cfg), "--mode", "realtime", "--quiet", "--duration", "14", "--rig", rig])
        .args(["--thresholds", s(&th), "--out", s(&dir.join("run"))])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let v = wait_for(rig, "the supervisor running nominal", |v| {
        v["controller"]["supervisor"]["state"] == "nominal" && v["controller"]["state"] == "running"
    });
    assert_eq!(v["controller"]["active"], "baseline");
    // An operator's switch pins the law; the supervisor says so.
    let o = ftcctl(&["switch", "s-tsmc1", "--rig", rig]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("supervisor is now manual"));
    let v = wait_for(rig, "manual", |v| v["controller"]["supervisor"]["state"] == "manual");
    assert_eq!(v["controller"]["active"], "s-tsmc1");
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(
        status(rig)["controller"]["active"],
        "s-tsmc1",
        "pinned: the supervisor does not take it back"
    );
    // Handed back: the supervisor returns to its nominal law by itself.
    let o = ftcctl(&["supervise", "auto", "--rig", rig]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = wait_for(rig, "nominal again", |v| {
        v["controller"]["active"] == "baseline" && v["controller"]["supervisor"]["state"] == "nominal"
    });
    assert_eq!(v["controller"]["supervisor"]["switches"]["handed_back"], 1, "{v}");
    let o = ftcctl(&["supervise", "bogus", "--rig", rig]);
    assert_eq!(o.status.code(), Some(2), "clap refuses an unknown mode");
    let _ = up.kill();
    let _ = up.wait();
}
