//! ftc's bottom layer: what more than one ftc process needs — the robot model and its dynamics,
//! the plant physics, the expression vocabulary of trajectories and faults, and the config.

pub mod dynamics;
pub mod robot;
pub mod signal;
