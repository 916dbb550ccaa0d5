//! The cycle path allocates nothing: encoder latch → control cycle (ESO, law, M and h) → DAC,
//! and the plant's integration step, counted by a global allocator.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use controller_svc::controller::{Controller, CycleInput};
use ftc_shared::config::RigConfig;
use ftc_shared::control_config::{Guard, LawName, VelocitySource};
use ftc_shared::plant::{DriveInput, Plant};
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn a_control_cycle_allocates_nothing() {
    let mut cfg =
        RigConfig::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper-sim.toml")).unwrap();
    for (guard, velocity) in [(Guard::Power, VelocitySource::Encoder), (Guard::Product, VelocitySource::Eso)]
    {
        let ctl = cfg.file.controller.as_mut().unwrap();
        (ctl.guard, ctl.velocity) = (guard, velocity);
        let chain = cfg.chain::<3>().unwrap();
        let (encoder, dac) = cfg.drive(&chain).unwrap();
        let mut plant = Plant::new(cfg.plant_params(&chain).unwrap(), cfg.initial_state().unwrap());
        let mut controller = Controller::<3>::from_config(&cfg).unwrap();
        for law in LawName::ALL {
            controller.set_active(law);
            let mut applied = nalgebra::Vector3::zeros();
            // 3000 cycles at 500 Hz span the fault onset at 5 s (cycle 2500).
            let mut allocations = 0;
            for k in 0..3000 {
                let start = ALLOCATIONS.load(Ordering::Relaxed);
                COUNTING.store(true, Ordering::Relaxed);
                let counts = encoder.latch(&plant.state().q);
                let out = controller.cycle(&CycleInput {
                    k,
                    encoder_counts: counts,
                    applied_prev_nm: applied,
                    integrate: true,
                });
                let dac_out = dac.write(&out.tau_nm);
                let drive = DriveInput { tau_nm: dac_out.applied_nm, brake: false };
                plant.step(&drive, cfg.period_s()).unwrap();
                COUNTING.store(false, Ordering::Relaxed);
                allocations += ALLOCATIONS.load(Ordering::Relaxed) - start;
                applied = dac_out.applied_nm;
                assert!(out.tau_nm.iter().all(|t| t.is_finite()));
            }
            assert_eq!(allocations, 0, "{law} with {guard:?}/{velocity:?} allocated");
        }
    }
    // The counter itself works: an allocation while counting is seen.
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    COUNTING.store(true, Ordering::Relaxed);
    let v = std::hint::black_box(vec![1u8; 64]);
    COUNTING.store(false, Ordering::Relaxed);
    drop(v);
    assert!(ALLOCATIONS.load(Ordering::Relaxed) > before);
}
