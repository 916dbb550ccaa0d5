//! Crashes in real time, with the three services started on their own (as systemd would) and
//! killed with SIGKILL by pid:
//! - controller-svc dies → the bridge holds, then safe-stops `max_hold_cycles` (2) cycles after
//!   the first unanswered one; the drive applies zero torque with the brake; a new controller
//!   (started on the dead one's stale shared memory) brings the rig back by auto recovery;
//! - plant-sim dies → the bridge sees no fresh plant frames and holds the safe state;
//! - hw-bridge dies → plant-sim's drive watchdog brakes and controller-svc reports the lost
//!   bridge; a new bridge starts on the stale files. Under `ftcctl up`, which does not restart
//!   the run's clock, the run ends with the partial run written and the braked arm recorded.
//!
//! States and the cycles they happen at are asserted, with the tolerance this VM's stalls need;
//! never a time. Nothing is left behind: every process is reaped, and no node of the rig remains.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_shared::config::Mode;
use ftc_shared::ipc::frames::{plant_flags, DriveFrame, PlantFrame};
use ftc_shared::ipc::stream::{RigNode, Stream};
use ftc_shared::monitor::deadline::StopCause;
use ftc_tests::service::start;
use ftc_tests::{bin, scratch};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Waits until the bridge's state satisfies `want`; returns the status.
fn wait_state(rig: &str, what: &str, want: impl Fn(&serde_json::Value) -> bool) -> serde_json::Value {
    let start = Instant::now();
    loop {
        if let Some(s) = ftc_tests::rig_status(rig) {
            if want(&s) {
                return s;
            }
        }
        assert!(start.elapsed() < Duration::from_secs(20), "rig {rig} never reached: {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn running(s: &serde_json::Value) -> bool {
    s["state"] == "running"
}

fn safe_stop(s: &serde_json::Value) -> bool {
    s["state"] == "safe stop"
}

#[test]
fn each_crash_gets_its_defined_reaction_and_the_rig_comes_back() {
    ftc_tests::twice_on_a_stall(
        "each_crash_gets_its_defined_reaction_and_the_rig_comes_back",
        each_crash_gets_its_defined_reaction_and_the_rig_comes_back_once,
    );
}

fn each_crash_gets_its_defined_reaction_and_the_rig_comes_back_once() {
    let _slot = ftc_tests::realtime_slot();
    let rig = "test-crash";
    let dir = scratch("crash");
    let cfg =
        ftc_tests::realtime_config(&dir, &[("duration_s = 20.0", "duration_s = 600.0\nmode = \"realtime\"")]);
    let report = dir.join("deadline.json");
    let mut plant = start("plant-sim", &cfg, rig, &dir, &[], &[]);
    let mut controller = start("controller-svc", &cfg, rig, &dir, &[], &[]);
    let node = RigNode::new(rig, "crash-test", Mode::Realtime).unwrap();
    let drive = node.inlet::<DriveFrame>(Stream::Drive).unwrap();
    let mut bridge = start("hw-bridge", &cfg, rig, &dir, &["--report", report.to_str().unwrap()], &[]);
    wait_state(rig, "running", running);

    // 1. controller-svc killed.
    let before = ftc_tests::rig_status(rig).unwrap()["cycle"].as_u64().unwrap();
    controller.kill9();
    let stopped = wait_state(rig, "safe stop after the controller died", |s| {
        safe_stop(s) && s["message"].as_str().is_some_and(|m| m.contains("controller answers missing"))
    });
    let message = stopped["message"].as_str().unwrap().to_owned();
    // "safe stop since cycle S: controller answers missing since cycle F"
    let nums: Vec<u64> =
        message.split(|c: char| !c.is_ascii_digit()).filter_map(|t| t.parse().ok()).collect();
    let (since, first) = (nums[0], nums[1]);
    println!("controller killed after cycle {before}: {message}");
    assert!(first >= before, "the first miss comes after the kill");
    // Held max_hold_cycles (2), stopped at the next: since = first + 2, unless the bridge itself
    // skipped periods in a stall of this VM, which only delays the stop.
    assert!(since >= first + 2 && since <= first + 2 + 50, "{message}");
    // From the stop on, the drive applies zero torque with the brake.
    // (The next 20 drive frames after the stop, as they come: the frames go on in safe stop.)
    let mut seen = 0;
    while seen < 20 {
        let f = drive.recv_timeout(Duration::from_secs(5), Duration::ZERO).unwrap();
        let f = f.unwrap_or_else(|| panic!("the drive frames stopped after {seen} in safe stop"));
        if f.k > since {
            seen += 1;
            assert!(f.brake != 0 && f.applied_nm == [0.0; 3], "cycle {}: {f:?}", f.k);
            // The drive frame says why (what the recording's and the Foxglove view's log show).
            assert_eq!(f.stop_cause, StopCause::Missed { first }.wire(), "cycle {}", f.k);
            assert_eq!(StopCause::wire_text(f.stop_cause).unwrap(), "controller answers missing");
        }
    }
    // A new controller on the dead one's stale shared memory: auto recovery brings the rig back.
    controller = start("controller-svc", &cfg, rig, &dir, &[], &[]);
    let back = wait_state(rig, "running after a new controller came", running);
    println!("a new controller: running again at cycle {}", back["cycle"]);

    // 2. plant-sim killed: no fresh plant frames, the safe state holds while it is gone. The
    // stop's cause is the lost plant, or, when a stall of this VM stopped the rig first, the status
    // names the lost plant as what holds the stop now.
    plant.kill9();
    let lost = wait_state(rig, "plant lost", |s| {
        safe_stop(s)
            && s["message"].as_str().is_some_and(|m| {
                m.contains(": plant lost: no fresh plant frame") || m.contains("held now by plant lost")
            })
    });
    println!("plant killed: {}", lost["message"]);
    // 150 cycles on (six times the 25 good cycles auto recovery needs), still stopped.
    let later = ftc_tests::wait_for_cycle(rig, lost["cycle"].as_u64().unwrap() + 150).unwrap();
    assert!(safe_stop(&later), "no auto recovery while the plant is gone: {later}");
    plant = start("plant-sim", &cfg, rig, &dir, &[], &[]);
    wait_state(rig, "running after a new plant came", running);

    // 3. hw-bridge killed: the plant brakes by itself, the controller reports the lost bridge.
    bridge.kill9();
    let start_wait = Instant::now();
    while !(plant.log().contains("drive watchdog") && controller.log().contains("lost the bridge")) {
        assert!(
            start_wait.elapsed() < Duration::from_secs(10),
            "plant:\n{}\ncontroller:\n{}",
            plant.log(),
            controller.log()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(ftc_tests::rig_status(rig).is_none(), "no bridge answers");
    bridge = start("hw-bridge", &cfg, rig, &dir, &["--report", report.to_str().unwrap()], &[]);
    wait_state(rig, "running with a new bridge", running);
    assert!(plant.log().contains("drive frames again"), "{}", plant.log());

    // Stop in the order systemd would (controller, bridge, plant): a planned stop, then the
    // bridge's report on exit.
    controller.terminate();
    // The safe state; its cause is "planned" unless this VM's stall had the rig stopped already.
    let planned = wait_state(rig, "safe stop after the planned stop", safe_stop);
    println!("controller stopped in order: {}", planned["message"]);
    let missed_before = planned["deadline"]["missed"].as_u64().unwrap();
    // 150 cycles without a controller.
    let later = ftc_tests::wait_for_cycle(rig, planned["cycle"].as_u64().unwrap() + 150).unwrap();
    assert_eq!(
        later["deadline"]["missed"].as_u64().unwrap(),
        missed_before,
        "a planned stop counts no misses"
    );
    // SIGTERM to the bridge: its last drive frame is the safe state, marked as the end.
    while drive.try_recv().unwrap().is_some() {}
    bridge.terminate();
    let mut last = None;
    while let Some(f) = drive.try_recv().unwrap() {
        last = Some(f);
    }
    let last = last.expect("the bridge's last drive frame");
    assert!(last.brake != 0 && last.applied_nm == [0.0; 3], "{last:?}");
    assert!(last.status & ftc_shared::ipc::frames::status::END != 0, "{last:?}");
    for s in [&mut bridge, &mut plant] {
        s.terminate();
        assert!(s.child.try_wait().unwrap().is_some(), "{} is gone", s.name);
    }
    let rep: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let causes: Vec<&str> =
        rep["safe_stop_events"].as_array().unwrap().iter().filter_map(|e| e["cause"].as_str()).collect();
    println!("safe stops: {causes:?}");
    assert!(
        rep["planned_idle_cycles"].as_u64().unwrap() > 0,
        "the cycles after the planned stop are counted as such"
    );
    drop(drive);
    drop(node);

    // Nothing of the rig is left: every node is gone (dead ones cleaned by this listing's node).
    let _cleaner = NodeBuilder::new().config(&Config::default()).create::<ipc::Service>().unwrap();
    let mut left = Vec::new();
    Node::<ipc::Service>::list(&Config::default(), |n| {
        let details = match &n {
            NodeState::Alive(v) => v.details().clone(),
            NodeState::Dead(v) => v.details().clone(),
            _ => None,
        };
        if let Some(name) = details.map(|d| d.name().as_str().to_owned()).filter(|n| n.contains(rig)) {
            left.push(name);
        }
        CallbackProgression::Continue
    })
    .unwrap();
    assert!(left.is_empty(), "nodes left behind: {left:?}");
}

/// `ftcctl up --restart on-failure` on a real-time rig for `seconds`, into scratch `name`/run.
fn up_on_failure(rig: &str, name: &str, seconds: u32) -> (std::path::PathBuf, std::process::Child) {
    let dir = scratch(name);
    let cfg = ftc_tests::realtime_config(&dir, &[]);
    let out = dir.join("run");
    let up = Command::new(bin("ftcctl"))
        .args(["up", "--config", cfg.to_str().unwrap(), "--mode", "realtime", "--quiet"])
        .args(["--duration", &seconds.to_string(), "--rig", rig, "--out", out.to_str().unwrap()])
        .args(["--restart", "on-failure"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    (out, up)
}

#[test]
fn up_restarts_a_crashed_controller_on_failure_and_the_run_completes() {
    let _slot = ftc_tests::realtime_slot();
    let rig = "test-restart";
    let (out, up) = up_on_failure(rig, "restart", 10);
    wait_state(rig, "running", running);
    let pattern = format!("controller-svc --config {}", out.join("config.toml").display());
    let pids = Command::new("pgrep").args(["-f", &pattern]).output().unwrap();
    let pid = String::from_utf8_lossy(&pids.stdout).lines().next().expect("the controller's pid").to_owned();
    assert!(Command::new("kill").args(["-KILL", &pid]).status().unwrap().success());
    let stopped = wait_state(rig, "safe stop", |s| {
        safe_stop(s) && s["message"].as_str().is_some_and(|m| m.contains("controller answers missing"))
    });
    println!("after the kill: {}", stopped["message"]);
    let back = wait_state(rig, "running with the restarted controller", running);
    println!("running again at cycle {}", back["cycle"]);
    let o = up.wait_with_output().unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("controller-svc failed: killed by SIGKILL; restarting it (1 of at most 5)"),
        "{stderr}"
    );
    assert!(stdout.contains("restarted 1 crashed children"), "{stdout}");
    let left = Command::new("pgrep").args(["-f", &pattern]).output().unwrap();
    assert!(left.stdout.is_empty(), "no controller left: {}", String::from_utf8_lossy(&left.stdout));
}

#[test]
fn up_writes_the_partial_run_when_its_bridge_dies_and_the_recording_ends_with_the_arm_braked() {
    let _slot = ftc_tests::realtime_slot();
    let rig = "test-bridge-dies";
    let (out, up) = up_on_failure(rig, "bridge-dies", 20);
    let at = wait_state(rig, "running", |s| running(s) && s["cycle"].as_u64().unwrap_or(0) > 500)["cycle"]
        .as_u64()
        .unwrap();
    let pattern = format!("hw-bridge --config {}", out.join("config.toml").display());
    let pids = Command::new("pgrep").args(["-f", &pattern]).output().unwrap();
    let pid = String::from_utf8_lossy(&pids.stdout).lines().next().expect("the bridge's pid").to_owned();
    assert!(Command::new("kill").args(["-KILL", &pid]).status().unwrap().success());
    let o = up.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    // The run's clock is not restarted: the run ends, named, with what was recorded written.
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("hw-bridge") && stderr.contains("killed by SIGKILL"), "{stderr}");
    assert!(stderr.contains("partial run written to"), "{stderr}");
    assert!(!stderr.contains("restarting it"), "{stderr}");
    assert!(out.join("trace.csv").exists() && out.join("report.json").exists());
    let rec = controller_svc::recording::Recording::open(&out.join("run.mcap")).unwrap();
    assert!(!rec.is_truncated(), "run.mcap is finished");
    let drive: Vec<DriveFrame> = rec.frames().unwrap();
    let plant: Vec<PlantFrame> = rec.frames().unwrap();
    let last = drive.last().expect("drive frames").k;
    assert!(last + 500 >= at, "the recording reaches the kill: last drive frame {last}, status {at}");
    // After the bridge's last drive frame the plant coasts on its own clock, then its drive
    // watchdog brakes: the recording ends in the drives' safe state.
    let after: Vec<&PlantFrame> = plant.iter().filter(|p| p.k > last + 1).collect();
    assert!(after.len() > 50, "{} plant frames after the last drive frame", after.len());
    assert!(after.iter().all(|p| p.flags & plant_flags::NO_DRIVE != 0));
    assert!(after.last().unwrap().locked != 0, "the arm is held by its brake at the end");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("plant.json")).unwrap()).unwrap();
    assert_eq!(report["drive_watchdog_trips"], 1, "{report}");
}

/// `ftcctl up --remote-controller` with no controller on any host (a peer that never comes):
/// after `--wait-controller-s` it gives up with exit status 1, naming what to start on the other
/// host, and its plant is stopped, not left running.
#[test]
fn up_gives_up_on_a_remote_controller_that_never_answers_and_stops_its_plant() {
    let _slot = ftc_tests::realtime_slot();
    let rig = "test-remote-never";
    let dir = scratch("remote-never");
    let cfg = ftc_tests::realtime_config(&dir, &[]);
    let out = dir.join("run");
    let wait = ["--remote-controller", "--wait-controller-s", "2"];
    let mut up = Command::new(bin("ftcctl"))
        .args(["up", "--config", cfg.to_str().unwrap(), "--mode", "realtime", "--quiet"])
        .args(["--rig", rig, "--out", out.to_str().unwrap()])
        .args(wait)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // One that waited for ever would hang the suite: past a minute it is killed, and fails.
    let until = Instant::now() + Duration::from_secs(60);
    while up.try_wait().unwrap().is_none() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = up.kill();
    let o = up.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("waiting for a controller of rig test-remote-never"), "{stderr}");
    assert!(stderr.contains("no controller of rig test-remote-never answered within 2 s"), "{stderr}");
    let pattern = format!("plant-sim --config {}", out.join("config.toml").display());
    let left = Command::new("pgrep").args(["-f", &pattern]).output().unwrap();
    assert!(left.stdout.is_empty(), "no plant left: {}", String::from_utf8_lossy(&left.stdout));
}
