//! Monitoring figures: latency histograms and the bridge's deadline report.

pub mod stats;
