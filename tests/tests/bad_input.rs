//! Bad input to the real binaries: each malformed or out-of-range config, a missing or broken
//! URDF, NaN parameters, an unknown law, a rate out of range — every service refuses to start
//! with exit status 2 and a message naming what is wrong, and none panics.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_tests::{bin, config, scratch};
use std::process::Command;

/// (case, replace this in the paper config, with this, the message must contain).
const CASES: &[(&str, &str, &str, &str)] = &[
    ("malformed TOML", "[rig]", "[rig", "expected"),
    ("unknown key in [rig]", "rate_hz = 500.0 ", "rate_hz = 500.0\nspeed = 2 ", "unknown field `speed`"),
    ("rate out of range", "rate_hz = 500.0 ", "rate_hz = 5.0e6 ", "rig.rate_hz"),
    ("negative duration", "duration_s = 20.0", "duration_s = -1.0", "rig.duration_s"),
    ("unknown mode", "duration_s = 20.0", "duration_s = 20.0\nmode = \"fast\"", "unknown variant `fast`"),
    ("trajectory term", "kind = \"cos\", amplitude = 0.5", "kind = \"coss\", amplitude = 0.5", "coss"),
    ("plant sub-step", "substep_s = 1e-4", "substep_s = 0.0", "plant.substep_s"),
    ("fault on joint 9", "joint = 2", "joint = 9", "plant.fault[0].joint"),
    ("total loss of effectiveness", "amplitude = 0.4", "amplitude = 1.4", "ρ(t) < 1"),
    ("encoder lines", "encoder_lines = 2048", "encoder_lines = 0", "drive.encoder_lines"),
    ("deadline fraction", "fraction = 0.5", "fraction = 1.5", "deadline.fraction"),
    (
        "plant-lost threshold",
        "fraction = 0.5",
        "fraction = 0.5\nplant_lost_cycles = 1",
        "deadline.plant_lost_cycles",
    ),
    (
        "drive watchdog",
        "encoder_lines = 2048",
        "encoder_lines = 2048\nwatchdog_cycles = 0",
        "drive.watchdog_cycles",
    ),
    ("unknown recovery", "recovery = \"auto\"", "recovery = \"maybe\"", "unknown variant `maybe`"),
    ("FIFO priority", "fifo_priority = 70 ", "fifo_priority = 120 ", "realtime.fifo_priority"),
    ("CPU beyond CPU_SETSIZE", "spin_us = 100", "spin_us = 100\ncpus = [0, 1024]", "realtime.cpus"),
    (
        "per-process priority",
        "[realtime.plant]\nfifo_priority = 70",
        "[realtime.plant]\nfifo_priority = 150",
        "realtime.plant.fifo_priority",
    ),
    (
        "per-process CPUs",
        "[realtime.controller]\nfifo_priority = 80\ncpus = [1]",
        "[realtime.controller]\nfifo_priority = 80\ncpus = [5000]",
        "realtime.controller.cpus",
    ),
    (
        "unknown key in a per-process section",
        "[realtime.bridge]\nfifo_priority = 80",
        "[realtime.bridge]\nfifo_priority = 80\nspin_us = 5",
        "unknown field `spin_us`",
    ),
    ("poll beyond a period", "poll_us = 200 ", "poll_us = 2500 ", "realtime.poll_us"),
    ("negative poll", "poll_us = 200 ", "poll_us = -5 ", "poll_us = -5"),
    ("NaN poll", "poll_us = 200 ", "poll_us = nan ", "poll_us = nan"),
    (
        "per-process poll beyond a period",
        "[realtime.bridge]\nfifo_priority = 80",
        "[realtime.bridge]\nfifo_priority = 80\npoll_us = 2001",
        "realtime.bridge.poll_us",
    ),
    (
        "apply delay of a whole period",
        "volts_full_scale = 10.0",
        "volts_full_scale = 10.0\napply_delay_us = 2000",
        "drive.apply_delay_us",
    ),
    ("unknown law", "active = \"s-tsmc2\"", "active = \"pid\"", "unknown variant `pid`"),
    ("NaN ESO parameter", "epsilon = 0.01", "epsilon = nan", "eso.epsilon"),
    ("non-Hurwitz ESO", "alpha = [8.0, 28.0, 7.0]", "alpha = [1.0, 1.0, 7.0]", "eso.alpha"),
    ("NaN gain", "k1 = [80.0, 80.0, 110.0]", "k1 = [nan, 80.0, 110.0]", "law.baseline.k1"),
    ("exponent out of range", "lambda = 0.58", "lambda = 1.5", "law.baseline.lambda"),
    ("blend length", "rejoin_s", "blend_cycles = 0\nrejoin_s", "controller.blend_cycles"),
    ("missing URDF", "urdf = \"fara_at2_3dof.urdf\"", "urdf = \"missing.urdf\"", "cannot read URDF"),
    ("broken URDF", "urdf = \"fara_at2_3dof.urdf\"", "urdf = \"broken.urdf\"", "broken.urdf"),
];

#[test]
fn every_service_refuses_bad_input_with_a_clear_message() {
    let dir = scratch("bad-input");
    std::fs::write(dir.join("broken.urdf"), "<robot name=\"x\"><link name=\"a\"").unwrap();
    std::fs::copy(config("fara_at2_3dof.urdf"), dir.join("fara_at2_3dof.urdf")).unwrap();
    let paper = std::fs::read_to_string(config("paper-sim.toml")).unwrap();
    let mut failures = Vec::new();
    for (case, from, to, want) in CASES {
        // rejoin_s is not in the paper config: the blend case adds a key to [controller].
        let text = if *from == "rejoin_s" {
            paper.replacen(
                "model_mass_scale = 1.0",
                &format!("model_mass_scale = 1.0\n{}", to.replace("\nrejoin_s", "")),
                1,
            )
        } else {
            assert!(paper.contains(from), "{case}: `{from}` is not in the paper config");
            paper.replacen(from, to, 1)
        };
        let path = dir.join("rig.toml");
        std::fs::write(&path, text).unwrap();
        for binary in ["controller-svc", "hw-bridge", "plant-sim"] {
            let o = Command::new(bin(binary))
                .args(["--config", path.to_str().unwrap(), "--rig", "test-bad"])
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            let ok = o.status.code() == Some(2) && err.contains(want) && !err.contains("panicked");
            if !ok {
                failures.push(format!("{case} / {binary}: exit {:?}, stderr: {err}", o.status.code()));
            }
        }
    }
    // The command line too: an unknown law for the controller.
    let o = Command::new(bin("controller-svc"))
        .args(["--config", config("paper-sim.toml").to_str().unwrap(), "--controller", "pid"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    if o.status.code() != Some(2) || !err.contains("baseline, s-tsmc1, s-tsmc2") {
        failures.push(format!("--controller pid: exit {:?}, {err}", o.status.code()));
    }
    // A restart the mode cannot honour: a lockstep bridge waits for the dead child's answer.
    let o = Command::new(bin("ftcctl"))
        .args(["up", "--config", config("paper-sim.toml").to_str().unwrap(), "--mode", "lockstep"])
        .args(["--restart", "on-failure", "--duration", "1", "--rig", "test-bad-restart"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    if o.status.code() != Some(2) || !err.contains("--restart on-failure needs --mode realtime") {
        failures.push(format!("up --mode lockstep --restart on-failure: exit {:?}, {err}", o.status.code()));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn the_gateway_names_what_is_wrong_and_exits_by_its_kind() {
    let dir = scratch("bad-gateway");
    let zenoh_config = dir.join("zenoh.json5");
    std::fs::write(&zenoh_config, "{ mode: ").unwrap();
    // A config it cannot read: what the operator gave is wrong, exit 2, naming the file.
    let o = Command::new(bin("ftcctl"))
        .args(["gateway", "--rig", "test-bad-gw", "--zenoh-config", zenoh_config.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("zenoh config") && err.contains("zenoh.json5"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    // No such rig on this host: the world failed it, exit 1, saying how long it waited.
    let o = Command::new(bin("ftcctl"))
        .args(["gateway", "--rig", "test-bad-gw-absent", "--listen", "tcp/127.0.0.1:0", "--wait-s", "0.3"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("rig test-bad-gw-absent did not appear on this host within 0.3 s"), "{err}");
}
