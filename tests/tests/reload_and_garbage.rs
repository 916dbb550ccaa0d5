//! A running controller-svc and bad input: SIGHUP reloads the law parameters from its config,
//! an invalid file is refused and logged and the running parameters stay; garbage on the
//! control channel gets an answer naming what is wrong, and the service keeps running.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_shared::ipc::control::{self as control_channel, code, ControlRequest};
use ftc_tests::{bin, config, scratch};
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn list(rig: &str) -> String {
    let o = Command::new(bin("ftcctl")).args(["list", "--rig", rig]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn wait_for(what: &str, mut f: impl FnMut() -> bool) {
    let start = Instant::now();
    while !f() {
        assert!(start.elapsed() < Duration::from_secs(10), "never: {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn sighup_reloads_valid_laws_and_refuses_an_invalid_file() {
    let rig = "test-hup";
    let dir = scratch("reload");
    let paper = std::fs::read_to_string(config("paper-sim.toml"))
        .unwrap()
        .replace("urdf = \"fara_at2_3dof.urdf\"", &format!("urdf = {:?}", config("fara_at2_3dof.urdf")));
    let cfg = dir.join("rig.toml");
    std::fs::write(&cfg, &paper).unwrap();
    let log = dir.join("controller.log");
    let mut child = Command::new(bin("controller-svc"))
        .args(["--config", cfg.to_str().unwrap(), "--rig", rig])
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    assert_eq!(lines.next().unwrap().unwrap(), "ready");
    let pid = child.id().to_string();
    let hup = || assert!(Command::new("kill").args(["-HUP", &pid]).status().unwrap().success());
    let logged = || std::fs::read_to_string(&log).unwrap();
    wait_for("the control channel", || {
        Command::new(bin("ftcctl")).args(["list", "--rig", rig]).output().unwrap().status.success()
    });
    assert!(list(rig).contains("baseline: c 7 "), "{}", list(rig));

    // An invalid file: refused, logged with the key, the running parameters stay.
    std::fs::write(&cfg, paper.replace("lambda = 0.58", "lambda = 1.5")).unwrap();
    hup();
    wait_for("the refusal in the log", || logged().contains("reload refused"));
    assert!(logged().contains("law.baseline.lambda"), "{}", logged());
    assert!(list(rig).contains("Λ 0.58"), "the running parameters stay: {}", list(rig));
    // Not TOML at all.
    std::fs::write(&cfg, "[law.baseline\nc = ").unwrap();
    hup();
    wait_for("the second refusal", || logged().matches("reload refused").count() >= 2);
    assert!(child.try_wait().unwrap().is_none(), "the service keeps running");

    // A valid file: the new gains are in force.
    std::fs::write(
        &cfg,
        paper.replace(
            "[law.baseline]                # \"[23]+ESO\", Eq. 35-36\nc = 7.0",
            "[law.baseline]                # \"[23]+ESO\", Eq. 35-36\nc = 9.0",
        ),
    )
    .unwrap();
    hup();
    wait_for("the new c", || list(rig).contains("baseline: c 9 "));
    assert!(logged().contains("SIGHUP: reloaded law parameters"), "{}", logged());

    // Garbage on the control channel: each gets a reason, nothing changes, the service runs on.
    let t = Duration::from_secs(2);
    let r = control_channel::call(rig, ControlRequest::new(99), t).unwrap();
    assert_eq!(r.code, code::UNKNOWN_REQUEST, "{}", r.message());
    let mut bad = ControlRequest::switch("s-tsmc1", false, 0);
    bad.law = [0xff; control_channel::LAW_BYTES];
    let r = control_channel::call(rig, bad, t).unwrap();
    assert_eq!(r.code, code::MALFORMED, "{}", r.message());
    let mut bad = ControlRequest::switch("s-tsmc1", false, 0);
    bad.transfer = 7;
    let r = control_channel::call(rig, bad, t).unwrap();
    assert_eq!(r.code, code::MALFORMED, "{}", r.message());
    let r = control_channel::call(rig, ControlRequest::switch("pid", false, 0), t).unwrap();
    assert_eq!(r.code, code::REFUSED);
    assert!(r.message().contains("baseline, s-tsmc1, s-tsmc2"), "{}", r.message());
    let r = control_channel::call(rig, ControlRequest::switch("baseline", false, 999_999), t).unwrap();
    assert_eq!(r.code, code::REFUSED, "{}", r.message());
    assert!(r.message().contains("blend"), "{}", r.message());
    assert!(list(rig).contains("s-tsmc2 (active)"), "nothing changed: {}", list(rig));
    assert!(child.try_wait().unwrap().is_none(), "the service keeps running");

    let _ = Command::new("kill").args(["-TERM", &pid]).status();
    let status = child.wait().unwrap();
    assert!(status.success(), "stops cleanly on SIGTERM: {status:?}\n{}", logged());
    assert!(!logged().contains("panicked"), "{}", logged());
}
