//! ftc's bottom layer: what more than one ftc process needs — the robot model and its dynamics,
//! the plant physics, the expression vocabulary of trajectories and faults, and the config.

pub mod alloc_count;
pub mod bridge_channel;
pub mod channel;
pub mod clock;
pub mod config;
pub mod control_channel;
pub mod control_config;
pub mod drive;
pub mod dynamics;
pub mod fault;
pub mod frames;
pub mod ipc;
pub mod notify;
pub mod plant;
pub mod plant_channel;
pub mod process;
pub mod robot;
pub mod rt;
pub mod signal;
pub mod stats;
pub mod trajectory;

/// Joints of the rig this build drives (the FARA-AT2 with joints 4–6 locked). The library code is
/// generic over the joint count; the services are built for this one.
pub const JOINTS: usize = 3;
