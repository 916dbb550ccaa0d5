//! The cycle path allocates nothing: encoder latch → control cycle (ESO, law, M and h) → DAC,
//! and the plant's integration step, counted by a global allocator — with hot swaps handed over
//! from the control thread's end and blends in progress; and the shared lockstep cycle the bridge
//! and `ftcctl sim` run (`ftc_shared::drive::lockstep`), on the in-process drive.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use controller_svc::control::controller::{Controller, CycleInput};
use controller_svc::service::control_port::{self, Submitted};
use ftc_shared::config::control::{Guard, LawName, VelocitySource};
use ftc_shared::config::RigConfig;
use ftc_shared::drive::in_process::{InProcessDrive, InProcessError};
use ftc_shared::drive::lockstep::{ControlEnd, LockstepCycle};
use ftc_shared::emulation::plant::{DriveInput, Plant};
use ftc_shared::ipc::control::ControlRequest;
use ftc_shared::ipc::frames::EncoderFrame;
use ftc_shared::monitor::deadline::Torque;
use ftc_shared::test_support::alloc_count::{count, CountingAllocator};
use std::path::Path;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn a_control_cycle_allocates_nothing() {
    let paper =
        RigConfig::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper-sim.toml")).unwrap();
    for (guard, velocity) in [(Guard::Power, VelocitySource::Encoder), (Guard::Product, VelocitySource::Eso)]
    {
        let cfg = paper
            .edit(|f| {
                let ctl = f.controller.as_mut().unwrap();
                (ctl.guard, ctl.velocity) = (guard, velocity);
            })
            .unwrap();
        let (encoder, dac) = cfg.drive();
        let mut plant = Plant::new(cfg.plant_params().clone(), cfg.initial_state());
        let mut controller = Controller::<3>::from_config(&cfg).unwrap();
        let (mut end, mut side) = control_port::ring(&cfg, &controller);
        let mut switched = 0;
        for law in LawName::ALL {
            controller.set_active(law);
            let mut applied = nalgebra::Vector3::zeros();
            // 3000 cycles at 500 Hz span the fault onset at 5 s (cycle 2500); every 500th cycle
            // goes through the safe-stop standby as well.
            let mut allocations = 0;
            for k in 0..3000 {
                // Every 300 cycles the operator asks for the next law, bumpless or hard.
                if k % 300 == 150 {
                    let to = LawName::ALL[(k as usize / 300 + 1) % 3];
                    let sw = ControlRequest::switch(to.as_str(), k % 600 == 150, 0);
                    assert!(matches!(end.submit(&sw), Submitted::InFlight(_)));
                }
                // A reload (SIGHUP) takes over at a cycle boundary; the old laws go back to be dropped.
                if k == 1000 {
                    end.reload().unwrap();
                }
                let ((tau, dac_applied), n) = count(|| {
                    side.take_commands(&mut controller);
                    let counts = encoder.latch(&plant.state().q);
                    let input =
                        CycleInput { k, encoder_counts: counts, applied_prev_nm: applied, integrate: true };
                    let out =
                        if k % 500 == 499 { controller.standby(&input) } else { controller.cycle(&input) };
                    let dac_out = dac.write(&out.tau_nm);
                    let drive = DriveInput { tau_nm: dac_out.applied_nm, brake: false };
                    plant.step(&drive, cfg.period_s()).unwrap();
                    side.after_cycle(&mut controller, &out, out.switch.map(|_| 1), cfg.period_s());
                    (out.tau_nm, dac_out.applied_nm)
                });
                switched += end.outcomes().iter().filter(|(_, r)| r.code == 0).count();
                allocations += n;
                applied = dac_applied;
                assert!(tau.iter().all(|t| t.is_finite()));
            }
            assert_eq!(allocations, 0, "{law} with {guard:?}/{velocity:?} allocated");
        }
        assert!(switched >= 25, "the switches ran ({switched} of 30)");
    }
    // The counter itself works: an allocation while counting is seen.
    let (v, n) = count(|| std::hint::black_box(vec![1u8; 64]));
    drop(v);
    assert!(n > 0);
}

/// The controller as a controller end of the shared lockstep cycle, as `ftcctl sim` has it.
struct Local(Controller<3>);

impl ControlEnd for Local {
    type Error = InProcessError;
    type Answer = ();

    fn torque(&mut self, frame: &EncoderFrame) -> Result<(Torque, ()), InProcessError> {
        Ok((self.0.cycle(&CycleInput::of_frame(frame)).tau_nm.into(), ()))
    }

    fn end(&mut self, _frame: &EncoderFrame) -> Result<(), InProcessError> {
        Ok(())
    }
}

#[test]
fn a_lockstep_cycle_on_the_shared_cycle_allocates_nothing() {
    let cfg =
        RigConfig::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper-sim.toml")).unwrap();
    let (encoder, dac) = cfg.drive();
    let plant = Plant::new(cfg.plant_params().clone(), cfg.initial_state());
    let drive = InProcessDrive::new(plant, encoder, dac, cfg.period_s(), cfg.apply_delay_s());
    let mut cycle = LockstepCycle::new(drive, Local(Controller::<3>::from_config(&cfg).unwrap()));
    // Latch, encoder frame, the law, the monitor's decision, the DAC and the plant's period; the
    // fault at 5 s (cycle 2500) inside the 3000 cycles.
    let (steps, n) = count(|| (0..3000).map(|k| cycle.step(k).is_ok()).filter(|ok| *ok).count());
    assert_eq!(steps, 3000);
    assert_eq!(n, 0, "the lockstep cycle allocated");
}

#[test]
fn a_supervised_cycle_allocates_nothing() {
    let paper =
        RigConfig::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper-sim.toml")).unwrap();
    let cfg = paper
        .edit(|f| {
            f.controller.as_mut().unwrap().active = ftc_shared::config::control::ControlChoice::Supervisor;
            let eso = f.eso.as_mut().unwrap();
            eso.fault_lower = Some(ftc_shared::config::check::PerJoint::All(-1.5));
            eso.fault_upper = Some(ftc_shared::config::check::PerJoint::All(1.5));
            f.supervisor.max_apply_delay_us = 500.0;
        })
        .unwrap();
    let (encoder, dac) = cfg.drive();
    let mut plant = Plant::new(cfg.plant_params().clone(), cfg.initial_state());
    let mut controller = Controller::<3>::from_config(&cfg).unwrap();
    let (mut end, mut side) = control_port::ring(&cfg, &controller);
    let (mut applied, mut allocations, mut automatic) = ([0.0; 3], 0, 0);
    // The fault at 5 s (cycle 2500): the supervisor escalates; at 4000 it is pinned, at 4500 handed
    // back; every 700th frame is a stale one and the timing rule books it.
    for k in 0..5000u64 {
        match k {
            4000 => assert!(matches!(end.submit(&ControlRequest::supervise(false)), Submitted::Answer(_))),
            4500 => assert!(matches!(end.submit(&ControlRequest::supervise(true)), Submitted::Answer(_))),
            _ => {}
        }
        let (out, n) = count(|| {
            side.take_commands(&mut controller);
            let status = if k % 700 == 699 { ftc_shared::ipc::frames::status::STALE_STATE } else { 0 };
            let frame = EncoderFrame {
                k,
                t_latch_ns: 0,
                applied_nm: applied,
                counts: encoder.latch(&plant.state().q),
                status,
            };
            controller.note_apply_delay(100_000);
            let out = controller.answer(&frame);
            let dac_out = dac.write(&out.tau_nm);
            plant.step(&DriveInput { tau_nm: dac_out.applied_nm, brake: false }, cfg.period_s()).unwrap();
            side.after_cycle(&mut controller, &out, None, cfg.period_s());
            applied = dac_out.applied_nm.into();
            out
        });
        end.outcomes();
        allocations += n;
        automatic += usize::from(out.switch.is_some_and(|m| m.reason.is_some()));
        assert!(out.supervisor.is_some());
    }
    assert_eq!(allocations, 0, "the supervised cycle allocated");
    assert!(automatic >= 1, "the supervisor switched ({automatic})");
}

/// The recorder's JSON text: once each frame type's keys are built (its first message), a
/// message allocates nothing — numbers, non-finite values, law names and the supervisor's state
/// with its joints (written from its `Display`) included. Not the cycle path (the recorder is
/// another process), but a lockstep rig shares its two CPUs with it.
#[test]
fn the_recorders_json_messages_allocate_nothing_once_their_keys_are_built() {
    use bytemuck::Zeroable;
    use controller_svc::control::supervisor::Mode;
    use controller_svc::recording::codec::JsonWriter;
    use ftc_shared::ipc::frames::{DriveFrame, PlantFrame, TelemetryFrame, TorqueFrame};
    let mut w = JsonWriter::default();
    let (mut m, mut p) = (TelemetryFrame::zeroed(), PlantFrame::zeroed());
    let (t, d, e) = (TorqueFrame::zeroed(), DriveFrame::zeroed(), EncoderFrame::zeroed());
    m.supervisor = Mode::Fault { joints: 0b101 }.code();
    let mut longest = 0;
    for warm in [true, false] {
        let (_, n) = count(|| {
            for k in 0..200u64 {
                (m.k, p.k) = (k, k);
                m.e = [k as f64 * 1e-3, f64::NAN, -f64::INFINITY];
                p.q = [k as f64 / 7.0, -1e300, 5e-324];
                for len in [
                    w.message(&m, 0.0).len(),
                    w.message(&p, 0.0).len(),
                    w.message(&t, 0.0).len(),
                    w.message(&d, 0.0).len(),
                    w.message(&e, 0.0).len(),
                ] {
                    longest = longest.max(len);
                }
            }
        });
        if !warm {
            assert_eq!(n, 0, "a message allocated");
        }
    }
    let text = String::from_utf8(w.message(&m, 0.0).to_vec()).unwrap();
    assert!(text.contains(r#""supervisor":"fault on joint 1+3""#), "{text}");
    assert!(longest > 500, "the telemetry message is written whole ({longest} bytes)");
}
