//! Monitoring: the deadline monitor (a pure state machine) and the trips the bridge checks, the
//! latency histograms and the bridge's deadline report.

pub mod deadline;
pub mod stats;
pub mod trips;
