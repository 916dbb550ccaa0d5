//! ftc's shared layers: what more than one ftc process needs. Bottom to top — a layer imports
//! only from the layers below it (checked by `tests/tests/module_layers.rs`):
//!
//! - `platform`: the OS — the monotonic clock, real-time scheduling, the stop flag of signals;
//! - `model`: the robot from its URDF and its dynamics, the expression vocabulary of trajectories
//!   and faults, the trajectory, the fault schedule;
//! - `emulation`: the "true" plant and the emulated FPGA drive (encoder registers, DAC);
//! - `monitor`: latency statistics and the deadline report;
//! - `config`: the rig's TOML, parsed and checked, building the model and emulation from it;
//! - `ipc`: the rig's iceoryx2 services — frames, publish-subscribe streams, request-response
//!   channels;
//! - `drive`: the drive interface (latch the encoders, write the DAC, brake) as a trait, the
//!   in-process drive, and the lockstep cycle over any drive (it speaks `ipc`'s frames);
//! - `service`: what every ftc process does around its work — start, readiness, sd_notify.
//!
//! `test_support` (feature `test-support`) holds the counting allocator of the no-allocation tests.

pub mod config;
pub mod drive;
pub mod emulation;
pub mod ipc;
pub mod model;
pub mod monitor;
pub mod platform;
pub mod service;
#[cfg(feature = "test-support")]
pub mod test_support;

/// Joints of the rig this build drives (the FARA-AT2 with joints 4–6 locked). The library code is
/// generic over the joint count; the services are built for this one.
pub const JOINTS: usize = 3;
