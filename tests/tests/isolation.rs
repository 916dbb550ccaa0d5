//! Isolation and access: two rigs with different names run side by side on one host without
//! interference, and another user cannot open a rig's services (iceoryx2's files are owner-only,
//! so the three services share one service user).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_tests::{bin, config, scratch};
use std::io::{BufRead, BufReader};
use std::os::unix::fs::PermissionsExt;
use std::process::{Command, Stdio};

#[test]
fn two_rigs_run_side_by_side_without_interference() {
    let cfg = config("paper-sim.toml");
    let runs: Vec<_> = ["test-iso-a", "test-iso-b"]
        .iter()
        .map(|rig| {
            let out = scratch(rig);
            let child = Command::new(bin("ftcctl"))
                .args(["up", "--config", cfg.to_str().unwrap(), "--duration", "4", "--quiet", "--rig", rig])
                .args(["--out", out.to_str().unwrap()])
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap();
            (child, out)
        })
        .collect();
    let mut traces = Vec::new();
    for (child, out) in runs {
        let o = child.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(String::from_utf8_lossy(&o.stdout).contains("telemetry gaps: 0"));
        traces.push(std::fs::read_to_string(out.join("trace.csv")).unwrap());
    }
    // Lockstep is deterministic: had a frame crossed from one rig to the other, the traces differ.
    assert_eq!(traces[0].lines().count(), 2001);
    assert!(traces[0] == traces[1], "the two rigs' traces differ");
}

#[test]
fn another_user_cannot_open_the_rigs_services() {
    if !ftc_tests::requires("root (to run ftcctl as another user)", ftc_tests::is_root()) {
        return;
    }
    let rig = "test-access";
    let dir = scratch("access");
    let mut controller = Command::new(bin("controller-svc"))
        .args(["--config", config("paper-sim.toml").to_str().unwrap(), "--rig", rig])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(controller.stdout.take().unwrap()).lines();
    // A failing assertion below must not leave the controller running.
    struct KillOnDrop(u32);
    impl Drop for KillOnDrop {
        fn drop(&mut self) {
            let _ = Command::new("kill").args(["-KILL", &self.0.to_string()]).status();
        }
    }
    let _guard = KillOnDrop(controller.id());
    assert_eq!(lines.next().unwrap().unwrap(), "ready");
    let own = Command::new(bin("ftcctl")).args(["list", "--rig", rig]).output().unwrap();
    assert!(own.status.success(), "the owner can: {}", String::from_utf8_lossy(&own.stderr));
    // The same tool, readable by anyone, run as `nobody`.
    let tool = dir.join("ftcctl");
    std::fs::copy(bin("ftcctl"), &tool).unwrap();
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).unwrap();
    std::fs::set_permissions(&tool, std::fs::Permissions::from_mode(0o755)).unwrap();
    let other = Command::new("runuser")
        .args(["-u", "nobody", "--", tool.to_str().unwrap(), "list", "--rig", rig])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&other.stderr);
    println!("as nobody: {err}");
    assert!(
        !other.status.success(),
        "another user opened the rig: {}",
        String::from_utf8_lossy(&other.stdout)
    );
    assert!(err.contains("ftc/test-access/control") && err.contains("owner-only"), "{err}");
    let _ = Command::new("kill").args(["-TERM", &controller.id().to_string()]).status();
    assert!(controller.wait().unwrap().success());
}
