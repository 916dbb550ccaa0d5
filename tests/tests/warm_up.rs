//! The bridge's warm-up round trips on a lossy cycle path. Over UDP (`ftcctl gateway --cycle-udp`)
//! a frame may be lost on its way; a lost warm-up frame waited for in vain would end the run
//! before its clock started (a CI run: "controller-svc did not answer cycle 15 within 10 s"). Here
//! a controller of the test's own, on real iceoryx2 shared memory, drops the bridge's first and
//! fifth warm-up frames: the bridge sends them again and runs its cycles.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_shared::config::Mode;
use ftc_shared::ipc::frames::{status, torque_flags, EncoderFrame, TorqueFrame};
use ftc_shared::ipc::stream::{RigNode, Stream};
use ftc_tests::service::start;
use ftc_tests::{realtime_config, scratch};
use std::time::{Duration, Instant};

/// Answers the bridge's frames until its END frame, dropping warm-up frames number `dropped`
/// (0-based): warm-up frames with the warm-up flag, the cycles' with a torque that holds the arm
/// nowhere in particular (zero), each flagged as a real answer. Returns (warm-up frames seen,
/// cycles answered).
fn lossy_controller(rig: &str, dropped: &[u64]) -> (u64, u64) {
    let node = RigNode::new(rig, "lossy-controller", Mode::Realtime).unwrap();
    let encoder = node.inlet::<EncoderFrame>(Stream::Encoder).unwrap();
    let torque = node.outlet::<TorqueFrame>(Stream::Torque).unwrap();
    let (mut warm, mut answered, start) = (0u64, 0u64, Instant::now());
    while start.elapsed() < Duration::from_secs(60) {
        let Some(f) = encoder.recv_timeout(Duration::from_millis(100), Duration::ZERO).unwrap() else {
            continue;
        };
        if f.status & status::END != 0 {
            break;
        }
        let warm_up = f.is_warm_up();
        if warm_up {
            warm += 1;
            if dropped.contains(&(warm - 1)) {
                continue;
            }
        } else {
            answered += 1;
        }
        let flags = if warm_up { torque_flags::WARMUP } else { 0 };
        let answer = TorqueFrame { k: f.k, t_latch_ns: f.t_latch_ns, flags, ..bytemuck::Zeroable::zeroed() };
        torque.send(answer).unwrap();
    }
    (warm, answered)
}

#[test]
fn a_warm_up_frame_lost_on_the_way_is_sent_again_and_the_run_goes_on() {
    let _slot = ftc_tests::realtime_slot();
    let (rig, dir) = ("test-warm-up-loss", scratch("warm-up-loss"));
    let cfg = realtime_config(&dir, &[("duration_s = 20.0", "duration_s = 1.0\nmode = \"realtime\"")]);
    let _plant = start("plant-sim", &cfg, rig, &dir, &[], &[]);
    let controller = {
        let rig = rig.to_owned();
        std::thread::spawn(move || lossy_controller(&rig, &[0, 4]))
    };
    std::thread::sleep(Duration::from_millis(300)); // the controller's ports are up
    let mut bridge = start("hw-bridge", &cfg, rig, &dir, &[], &[]);
    let exit = bridge.child.wait().unwrap();
    let log = bridge.log();
    assert!(exit.success(), "the bridge failed: {log}");
    let resent: u64 = log
        .split("warm-up: ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next()?.parse().ok())
        .unwrap_or_else(|| panic!("the bridge did not say it sent warm-up frames again: {log}"));
    let (warm, answered) = controller.join().unwrap();
    // Two were dropped; an answer slower than 100 ms (a stall) is sent again too.
    assert!(resent >= 2, "{resent} sent again: {log}");
    assert_eq!(warm, 50 + resent, "50 round trips and the frames sent again");
    assert!(answered >= 400, "{answered} cycles of 500 answered");
}
