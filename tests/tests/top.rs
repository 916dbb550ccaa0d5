//! `ftcctl top`, the real binary in a real terminal (tmux) against a real rig (the three services
//! started on their own, in real time), read back with `tmux capture-pane`: the law, the miss
//! ratio and the joints appear; key `2` switches the rig to s-tsmc1; a killed bridge shows as gone
//! and a new one as back; `q` exits 0 and leaves the terminal sane (canonical mode and echo on).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_tests::service::{start, start_rig};
use std::process::Command;
use std::time::{Duration, Instant};

fn tmux(args: &[&str]) -> String {
    let o = Command::new("tmux").args(args).output().expect("tmux");
    assert!(o.status.success(), "tmux {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// tmux, installed from Debian's packages when it is missing and the tests run as root (CI).
fn have_tmux() -> bool {
    ftc_tests::have_or_install(&["tmux", "-V"], &["tmux"])
}

/// The pane, once it shows every one of `want` (fails after 20 s, showing the pane).
fn wait_pane(session: &str, want: &[&str]) -> String {
    let start = Instant::now();
    loop {
        let pane = tmux(&["capture-pane", "-p", "-t", session]);
        if want.iter().all(|w| pane.contains(w)) {
            return pane;
        }
        assert!(start.elapsed() < Duration::from_secs(20), "the pane never showed {want:?}:\n{pane}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

struct Session(String);

impl Drop for Session {
    fn drop(&mut self) {
        let _ = Command::new("tmux").args(["kill-session", "-t", &self.0]).status();
    }
}

#[test]
fn top_in_a_real_terminal_shows_the_rig_switches_it_and_quits_cleanly() {
    if !ftc_tests::requires(
        "tmux (Debian's tmux package; installed by this test when run as root)",
        have_tmux(),
    ) {
        return;
    }
    let _slot = ftc_tests::realtime_slot();
    let rig = "test-top";
    let dir = ftc_tests::scratch("top");
    let cfg =
        ftc_tests::realtime_config(&dir, &[("duration_s = 20.0", "duration_s = 600.0\nmode = \"realtime\"")]);
    let mut services = start_rig(&cfg, rig, &dir);
    ftc_tests::wait_for_cycle(rig, 50).expect("the rig runs");

    let session = Session(format!("ftc-top-{}", std::process::id()));
    let top = ftc_tests::bin("ftcctl");
    let command = format!("{} top --rig {rig}; echo top-exit=$?; stty -a; sleep 600", top.display());
    tmux(&["new-session", "-d", "-s", &session.0, "-x", "130", "-y", "36", &command]);

    let pane = wait_pane(
        &session.0,
        &["rig test-top", "running", "law s-tsmc2", "miss ratio", "q_d rad", "τ applied"],
    );
    for joint in ["│1 ", "│2 ", "│3 "] {
        assert!(pane.contains(joint), "joint row {joint:?} missing:\n{pane}");
    }
    println!("{pane}");

    tmux(&["send-keys", "-t", &session.0, "2"]);
    wait_pane(&session.0, &["law s-tsmc1", "switched"]);
    let status = ftc_tests::rig_status(rig).unwrap();
    assert_eq!(status["controller"]["active"], "s-tsmc1", "the key switched the rig itself: {status}");

    services.bridge.kill9();
    wait_pane(&session.0, &["rig test-top is gone"]);
    services.bridge = start("hw-bridge", &cfg, rig, &dir, &[], &[]);
    wait_pane(&session.0, &["(the rig is back)"]);

    tmux(&["send-keys", "-t", &session.0, "q"]);
    let after = wait_pane(&session.0, &["top-exit=", "speed"]);
    assert!(after.contains("top-exit=0"), "{after}");
    let modes: Vec<&str> = after.split_whitespace().collect();
    for flag in ["icanon", "echo", "isig"] {
        assert!(modes.contains(&flag), "the terminal is left with {flag} off:\n{after}");
    }
    assert!(!after.contains("ftc top · rig"), "the alternate screen is left:\n{after}");
}
