//! What every ftc service does around its work: start-up (signals, scheduling, node), readiness,
//! its part of the report, and systemd's sd_notify protocol.

pub mod notify;
pub mod process;
