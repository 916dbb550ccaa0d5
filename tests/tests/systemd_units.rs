//! The systemd units in `config/systemd/`: what each must say (notify, watchdog, the service
//! user, real-time limits, restart policy, the start order plant → bridge → controller, reload by
//! SIGHUP), and — where systemd-analyze is installed — that systemd itself accepts them, with
//! ExecStart pointed at the binaries just built.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_tests::{bin, root, scratch};
use std::collections::BTreeMap;
use std::process::Command;

/// `[Section] Key=value` lines of a unit, as (section.key → values).
fn unit(name: &str) -> BTreeMap<String, Vec<String>> {
    let text = std::fs::read_to_string(root().join("config/systemd").join(name)).unwrap();
    let (mut section, mut keys) = (String::new(), BTreeMap::<String, Vec<String>>::new());
    for line in text.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#')) {
        if let Some(s) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            section = s.to_owned();
        } else if let Some((k, v)) = line.split_once('=') {
            keys.entry(format!("{section}.{k}")).or_default().push(v.to_owned());
        }
    }
    keys
}

fn one<'a>(u: &'a BTreeMap<String, Vec<String>>, key: &str) -> &'a str {
    u.get(key).and_then(|v| v.first()).map(String::as_str).unwrap_or_else(|| panic!("no {key}"))
}

#[test]
fn the_units_say_what_the_rig_needs() {
    for (file, binary) in [
        ("ftc-plant@.service", "plant-sim"),
        ("ftc-bridge@.service", "hw-bridge"),
        ("ftc-controller@.service", "controller-svc"),
    ] {
        let u = unit(file);
        assert_eq!(one(&u, "Service.Type"), "notify", "{file}");
        assert_eq!(one(&u, "Service.User"), "ftc", "{file}: one service user for the three");
        assert_eq!(one(&u, "Service.Restart"), "on-failure", "{file}");
        assert!(one(&u, "Service.WatchdogSec").parse::<u32>().unwrap() >= 5, "{file}");
        assert_eq!(one(&u, "Service.LimitMEMLOCK"), "infinity", "{file}");
        assert_eq!(one(&u, "Service.LimitRTPRIO"), "99", "{file}");
        assert_eq!(one(&u, "Service.StateDirectory"), "ftc/%i", "{file}");
        assert_eq!(
            one(&u, "Service.ExecStart"),
            format!("/usr/local/bin/{binary} --config /etc/ftc/%i.toml --rig %i"),
            "{file}"
        );
        assert_eq!(one(&u, "Unit.PartOf"), "ftc@%i.target", "{file}");
    }
    let (plant, bridge, ctl) =
        (unit("ftc-plant@.service"), unit("ftc-bridge@.service"), unit("ftc-controller@.service"));
    // Started plant → bridge → controller; systemd stops in reverse, so the controller first.
    assert_eq!(one(&plant, "Unit.Before"), "ftc-bridge@%i.service");
    assert_eq!(one(&bridge, "Unit.After"), "ftc-plant@%i.service");
    assert_eq!(one(&bridge, "Unit.Before"), "ftc-controller@%i.service");
    assert_eq!(one(&ctl, "Unit.After"), "ftc-bridge@%i.service");
    assert_eq!(one(&ctl, "Service.ExecReload"), "/bin/kill -HUP $MAINPID");
    let target = unit("ftc@.target");
    assert_eq!(
        one(&target, "Unit.Wants"),
        "ftc-plant@%i.service ftc-bridge@%i.service ftc-controller@%i.service"
    );
    let users = std::fs::read_to_string(root().join("config/systemd/ftc.sysusers.conf")).unwrap();
    assert!(users.lines().any(|l| l.starts_with("u ftc ")), "{users}");
}

#[test]
fn systemd_accepts_the_units() {
    let have = Command::new("systemd-analyze").arg("--version").output().is_ok_and(|o| o.status.success());
    if !ftc_tests::requires("systemd-analyze (Debian's systemd package)", have) {
        return;
    }
    let dir = scratch("systemd-units");
    for file in [
        "ftc-plant@.service",
        "ftc-bridge@.service",
        "ftc-controller@.service",
        "ftc-metrics@.service",
        "ftc-gateway@.service",
        "ftc@.target",
    ] {
        let mut text = std::fs::read_to_string(root().join("config/systemd").join(file)).unwrap();
        for b in ["plant-sim", "hw-bridge", "controller-svc", "ftcctl", "ftc-gateway"] {
            text = text.replace(&format!("/usr/local/bin/{b}"), bin(b).to_str().unwrap());
        }
        std::fs::write(dir.join(file), text).unwrap();
    }
    let o = Command::new("systemd-analyze")
        .current_dir(&dir)
        .args(["verify", "--man=no"])
        .args([
            "ftc-plant@rig.service",
            "ftc-bridge@rig.service",
            "ftc-controller@rig.service",
            "ftc-metrics@rig.service",
            "ftc-gateway@rig.service",
            "ftc@rig.target",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && err.trim().is_empty(), "systemd-analyze verify: {err}");
}

#[test]
fn the_services_speak_sd_notify_on_a_real_socket_and_leave_their_report_part() {
    use std::os::unix::net::UnixDatagram;
    use std::time::Duration;
    let dir = scratch("sd-notify");
    for (binary, rig) in [("plant-sim", "test-notify-p"), ("controller-svc", "test-notify-c")] {
        let path = dir.join(format!("{binary}.sock"));
        let _ = std::fs::remove_file(&path);
        let socket = UnixDatagram::bind(&path).unwrap();
        socket.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
        let cfg = ftc_tests::config("paper-sim.toml");
        let mut child = Command::new(bin(binary))
            .args(["--config", cfg.to_str().unwrap(), "--rig", rig])
            .env("NOTIFY_SOCKET", &path)
            .env("WATCHDOG_USEC", "400000")
            .env("STATE_DIRECTORY", &dir)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        // READY=1 first, then watchdog pings: wait for three of them by count (each datagram waited
        // for up to 20 s, a guard against a hang, never a timing assertion).
        let mut buf = [0u8; 256];
        let mut got: Vec<String> = Vec::new();
        while got.iter().filter(|m| m.contains("WATCHDOG=1")).count() < 3 {
            let n =
                socket.recv(&mut buf).unwrap_or_else(|e| panic!("{binary}: no datagram after {got:?}: {e}"));
            got.push(String::from_utf8_lossy(&buf[..n]).into_owned());
            assert!(got.len() < 100, "{binary}: 100 datagrams and not three pings: {got:?}");
        }
        let _ = Command::new("kill").args(["-TERM", &child.id().to_string()]).status();
        assert!(child.wait().unwrap().success(), "{binary} stops cleanly");
        assert!(got.first().is_some_and(|m| m.starts_with("READY=1")), "{binary}: {got:?}");
        assert!(got.iter().any(|m| m.contains(&format!("STATUS={binary}: cycle"))), "{binary}: {got:?}");
        // Its part of the report, in the state directory, written on exit.
        let part = if binary == "plant-sim" { "plant.json" } else { "controller.json" };
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join(part)).unwrap()).unwrap();
        assert_eq!(v["rig"], rig, "{v}");
    }
}
