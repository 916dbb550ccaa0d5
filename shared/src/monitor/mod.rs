//! Monitoring: the deadline monitor (a pure state machine) and the trips the bridge checks, the
//! latency histograms and the bridge's deadline report, and where a remote cycle's time goes.

pub mod deadline;
pub mod link;
pub mod stats;
pub mod trips;
