//! Hostile input at the doors, as property tests (issue 29, first part): arbitrary bytes and
//! arbitrary `Pod` values (NaN, ±∞, huge counts and cycles, any status bits) into what reads
//! another process's or host's bytes. Each is refused with a reason or handled by its documented
//! rule; none panics, and a non-finite torque never reaches the drive.
//!
//! Seeded: `FTC_PROPTEST_SEED` (default 29) and `FTC_PROPTEST_CASES` (per property; default in
//! each test) make a longer run: `FTC_PROPTEST_CASES=20000 cargo test -p ftc-tests --test
//! hostile_input` (docs/benchmarks.md, "Longer runs").
#![allow(clippy::unwrap_used, clippy::expect_used)]

use controller_svc::control::controller::Controller;
use controller_svc::recording::{codec, McapLog, Recording, RunInfo};
use ftc_shared::config::RigConfig;
use ftc_shared::ipc::control::ControlRequest;
use ftc_shared::ipc::frames::{EncoderFrame, TorqueFrame};
use ftc_shared::ipc::plant::{inject, PlantRequest};
use ftc_shared::monitor::deadline::{Action, Arrival, DeadlineMonitor, Policy, Recovery};
use ftc_shared::JOINTS;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

/// A runner with the suite's fixed seed and `cases` cases (unless the environment says more).
fn runner(cases: u32) -> TestRunner {
    let env = |name: &str| std::env::var(name).ok().and_then(|v| v.parse::<u64>().ok());
    let cases = env("FTC_PROPTEST_CASES").map_or(cases, |c| c as u32);
    let seed = env("FTC_PROPTEST_SEED").unwrap_or(29);
    let mut bytes = [0u8; 32];
    bytes[..8].copy_from_slice(&seed.to_le_bytes());
    let config = Config { cases, failure_persistence: None, ..Config::default() };
    TestRunner::new_with_rng(config, TestRng::from_seed(RngAlgorithm::ChaCha, &bytes))
}

/// Any f64, with the hostile ones (NaN, ±∞, ±0, huge, tiny) drawn often.
fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -1e3..1e3f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(-0.0),
        1 => Just(f64::MAX),
        1 => Just(f64::MIN_POSITIVE),
        1 => any::<u64>().prop_map(f64::from_bits),
    ]
}

fn paper() -> RigConfig {
    RigConfig::load(&ftc_tests::config("paper-sim.toml")).unwrap()
}

#[test]
fn any_arrival_sequence_never_applies_a_non_finite_torque_and_the_counts_add_up() {
    let arrival = prop_oneof![
        3 => prop::array::uniform3(any_f64()).prop_map(Arrival::OnTime),
        1 => Just(Arrival::NotYet),
    ];
    let event = (arrival, any::<bool>(), 0u64..4);
    let policy = (
        0u32..4,
        prop_oneof![Just(Recovery::Manual), (0u32..5).prop_map(|g| Recovery::Auto { good_cycles: g })],
    );
    let strategy = (policy, prop::collection::vec(event, 1..200));
    runner(2000)
        .run(&strategy, |((hold, recovery), events)| {
            let mut m = DeadlineMonitor::new(Policy { max_hold_cycles: hold, recovery });
            for (k, (arrival, old, back)) in events.into_iter().enumerate() {
                let k = k as u64;
                if let Action::Apply(tau) = m.on_deadline(k, arrival) {
                    prop_assert!(tau.iter().all(|t| t.is_finite()), "cycle {k} applies {tau:?}");
                }
                if old && k > back {
                    m.on_old_frame(k - back, k + 1);
                }
            }
            let c = m.counts();
            prop_assert_eq!(c.cycles, c.on_time + c.missed + c.late + c.non_finite);
            Ok(())
        })
        .unwrap();
}

#[test]
fn the_controller_answers_any_encoder_frame_without_panicking() {
    let cfg = paper();
    let frame = (
        prop_oneof![0u64..10, any::<u64>()],
        prop::array::uniform3(any_f64()),
        prop::array::uniform3(prop_oneof![-5000i32..5000, any::<i32>()]),
        any::<u32>(),
    );
    let strategy = prop::collection::vec(frame, 1..40);
    runner(500)
        .run(&strategy, |frames| {
            let mut c = Controller::from_config(&cfg).unwrap();
            for (k, applied_nm, counts, status) in frames {
                let f = EncoderFrame { k, t_latch_ns: 0, applied_nm, counts, status };
                // A torque that cannot be finite is the bridge's to trip on (the test above).
                prop_assert_eq!(c.answer(&f).k, k);
            }
            Ok(())
        })
        .unwrap();
}

#[test]
fn any_control_request_bytes_read_a_law_name_or_refuse_it() {
    let strategy = prop::collection::vec(any::<u8>(), size_of::<ControlRequest>());
    runner(5000)
        .run(&strategy, |bytes| {
            let r: ControlRequest = bytemuck::pod_read_unaligned(&bytes);
            if let Some(name) = r.law() {
                prop_assert!(name.len() <= 16 && !name.contains('\0'), "{name:?}");
            }
            Ok(())
        })
        .unwrap();
}

#[test]
fn any_fault_request_is_a_schedule_or_a_reason() {
    let cfg = paper();
    let text = prop_oneof![
        any::<[u8; 64]>().prop_map(|b| b.to_vec()),
        "(rho|f_nm) = (\"?[-0-9.e+*/()a-z ]{0,20}\"?|\\[[-0-9., a-z\"]{0,20}\\])"
            .prop_map(String::into_bytes),
    ];
    let strategy = (any::<u32>(), prop_oneof![0u32..5, any::<u32>()], text, any_f64());
    runner(3000)
        .run(&strategy, |(kind, joint, text, now)| {
            let mut req = PlantRequest::new(kind, joint, "");
            let n = text.len().min(req.text.len());
            req.text[..n].copy_from_slice(&text[..n]);
            if let Ok(schedule) = inject(&cfg, &Default::default(), &req, now) {
                prop_assert!((1..=JOINTS as u32).contains(&joint), "joint {joint} accepted");
                prop_assert!(!schedule.faults.is_empty());
            }
            Ok(())
        })
        .unwrap();
}

#[test]
fn a_mutated_config_loads_or_names_its_error() {
    let path = ftc_tests::config("paper-sim.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let edit = (0..text.len(), 0usize..8, "[ -~]{0,6}");
    let strategy = prop::collection::vec(edit, 1..4);
    runner(1500)
        .run(&strategy, |edits| {
            let mut t = text.clone().into_bytes();
            for (at, cut, with) in edits {
                let at = at.min(t.len());
                let end = (at + cut).min(t.len());
                t.splice(at..end, with.into_bytes());
            }
            let t = String::from_utf8_lossy(&t);
            if let Err(e) = RigConfig::parse(&t, &path) {
                prop_assert!(!e.to_string().is_empty());
            }
            Ok(())
        })
        .unwrap();
}

/// A short real recording, its bytes.
fn recording(dir: &std::path::Path) -> Vec<u8> {
    let info = RunInfo {
        rig: "p".into(),
        mode: "lockstep".into(),
        law: "s-tsmc2".into(),
        rate_hz: 500.0,
        cycles: 20,
        start_wall_ns: 0,
        arm: Default::default(),
    };
    let mut log = McapLog::create(&dir.join("run.mcap"), &info).unwrap();
    for k in 0..20 {
        let f =
            EncoderFrame { k, t_latch_ns: k * 2_000_000, applied_nm: [1.0; 3], counts: [7; 3], status: 0 };
        log.record(&f, 0).unwrap();
        log.record(&TorqueFrame { k, ..bytemuck::Zeroable::zeroed() }, 0).unwrap();
    }
    std::fs::read(log.finish(&[]).unwrap()).unwrap()
}

#[test]
fn any_recording_bytes_are_read_or_refused_with_a_reason() {
    let dir = ftc_tests::scratch("hostile-mcap");
    let good = recording(&dir);
    let n = good.len();
    let mutation = prop_oneof![
        (0..n, any::<u8>()).prop_map(|(at, b)| (at, 1, vec![b])),
        (0..n).prop_map(move |at| (at, n, Vec::new())),
        (0..n, 1usize..64, prop::collection::vec(any::<u8>(), 0..64)),
    ];
    let strategy = prop_oneof![
        1 => prop::collection::vec(any::<u8>(), 0..512).prop_map(|b| vec![(0, usize::MAX, b)]),
        4 => prop::collection::vec(mutation, 1..4),
    ];
    let file = dir.join("hostile.mcap");
    runner(1500)
        .run(&strategy, |edits| {
            let mut bytes = good.clone();
            for (at, cut, with) in edits {
                let at = at.min(bytes.len());
                let end = at.saturating_add(cut).min(bytes.len());
                bytes.splice(at..end, with);
            }
            std::fs::write(&file, &bytes).unwrap();
            if let Ok(r) = Recording::open(&file) {
                let _ = r.check_ftc();
                let _ = r.metadata();
                let _ = r.messages();
                if let Ok(frames) = r.frames::<EncoderFrame>() {
                    prop_assert!(frames.len() <= 1000);
                }
            }
            Ok(())
        })
        .unwrap();
}

#[test]
fn a_frame_of_the_wrong_length_is_refused() {
    let strategy = prop::collection::vec(any::<u8>(), 0..200);
    runner(5000)
        .run(&strategy, |bytes| {
            let f = codec::from_raw::<EncoderFrame>(&bytes);
            prop_assert_eq!(f.is_some(), bytes.len() == size_of::<EncoderFrame>());
            Ok(())
        })
        .unwrap();
}

/// Found by the property above: a recording whose statistics claim 2⁶² messages made `frames`
/// reserve room for them all (an abort, not an error). The count is now a bounded hint.
#[test]
fn a_recording_whose_statistics_claim_huge_counts_reads_its_real_frames() {
    let dir = ftc_tests::scratch("hostile-mcap-stats");
    let mut bytes = recording(&dir);
    let n = bytes.len();
    let u64_at = |b: &[u8], at: usize| u64::from_le_bytes(b[at..at + 8].try_into().unwrap());
    // Footer: opcode, length, summary_start, summary_offset_start, summary_crc; then the magic.
    let footer = n - 8 - (1 + 8 + 8 + 8 + 4);
    let mut at = u64_at(&bytes, footer + 9) as usize;
    bytes[footer + 25..footer + 29].copy_from_slice(&0u32.to_le_bytes()); // summary CRC: unchecked
    let mut patched = 0;
    while at < footer {
        let (op, len) = (bytes[at], u64_at(&bytes, at + 1) as usize);
        if op == 0x0b {
            let body = at + 9;
            bytes[body..body + 8].copy_from_slice(&(1u64 << 62).to_le_bytes());
            let entries = u32::from_le_bytes(bytes[body + 42..body + 46].try_into().unwrap()) as usize / 10;
            for e in 0..entries {
                let count = body + 46 + e * 10 + 2;
                bytes[count..count + 8].copy_from_slice(&(1u64 << 62).to_le_bytes());
                patched += 1;
            }
        }
        at += 9 + len;
    }
    assert!(patched > 0, "the recording has a statistics record with channel counts");
    let file = dir.join("huge-counts.mcap");
    std::fs::write(&file, &bytes).unwrap();
    let r = Recording::open(&file).unwrap();
    assert_eq!(r.channels().unwrap()[0].messages, 1 << 62, "the file says so");
    assert_eq!(r.frames::<EncoderFrame>().unwrap().len(), 20, "and holds 20");
}
