//! Latency statistics with HdrHistogram (fixed memory, O(1) recording, no allocation after
//! creation), and the deadline report the bridge writes and `ftcctl` merges into `report.json`.

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Percentiles in µs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub p99_9: f64,
    pub p99_99: f64,
    pub max: f64,
    /// The mean (means add up where percentiles do not: `monitor::link`'s hops).
    #[serde(default)]
    pub mean: f64,
}

/// A histogram of durations in ns, 1 ns to 100 s at 3 significant digits.
#[derive(Clone, Debug)]
pub struct Durations(Histogram<u64>);

impl Default for Durations {
    fn default() -> Self {
        Self::new()
    }
}

impl Durations {
    pub fn new() -> Self {
        // The bounds are valid constants; this cannot fail.
        match Histogram::new_with_bounds(1, 100_000_000_000, 3) {
            Ok(h) => Durations(h),
            Err(_) => unreachable!("valid histogram bounds"),
        }
    }

    /// Records a duration (ns), saturating at the upper bound.
    pub fn record(&mut self, ns: u64) {
        self.0.saturating_record(ns.max(1));
    }

    pub fn count(&self) -> u64 {
        self.0.len()
    }

    /// Recorded values at or below `ns`.
    pub fn count_at_or_below(&self, ns: u64) -> u64 {
        self.0.count_between(0, ns)
    }

    /// The sum of the recorded values in µs (from the mean: within the histogram's precision).
    pub fn sum_us(&self) -> f64 {
        self.0.mean() * self.0.len() as f64 / 1e3
    }

    pub fn reset(&mut self) {
        self.0.reset();
    }

    /// Adds `other`'s values to these (same bounds: cannot fail).
    pub fn add(&mut self, other: &Durations) {
        let _ = self.0.add(&other.0);
    }

    /// Share of recorded values above `ns`.
    pub fn share_above(&self, ns: u64) -> f64 {
        if self.0.is_empty() {
            return 0.0;
        }
        let at_or_below = self.0.count_between(0, ns);
        (self.0.len() - at_or_below) as f64 / self.0.len() as f64
    }

    /// p50 … max in µs (zeros when empty).
    pub fn percentiles_us(&self) -> Percentiles {
        if self.0.is_empty() {
            return Percentiles::default();
        }
        let q = |p: f64| self.0.value_at_quantile(p) as f64 / 1e3;
        Percentiles {
            p50: q(0.5),
            p90: q(0.9),
            p99: q(0.99),
            p99_9: q(0.999),
            p99_99: q(0.9999),
            max: self.0.max() as f64 / 1e3,
            mean: self.0.mean() / 1e3,
        }
    }

    /// (upper edge µs, count) of logarithmic buckets, for a histogram plot.
    pub fn buckets_us(&self) -> Vec<(f64, u64)> {
        if self.0.is_empty() {
            return Vec::new();
        }
        self.0
            .iter_log(1_000, 1.25)
            .map(|v| (v.value_iterated_to() as f64 / 1e3, v.count_since_last_iteration()))
            .collect()
    }
}

/// One safe stop.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SafeStopEvent {
    pub cycle: u64,
    pub t: f64,
    pub cause: String,
    /// The cause's code (`controller_missing`, `plant_lost`, …: `StopCause::CODES`).
    #[serde(default)]
    pub code: String,
    /// For a stop on missing answers: the first unanswered cycle of the streak.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_missed: Option<u64>,
    /// The cycle the drive left this safe stop (auto recovery or resume), if it did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recovered_at: Option<u64>,
}

/// Counts and percentiles of one law's cycles.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ControllerFigures {
    pub cycles: u64,
    pub on_time: u64,
    pub late: u64,
    pub missed: u64,
    pub latency_us: Percentiles,
    pub compute_us: Percentiles,
}

/// Stalls of the machine as the bridge saw them (`deadline.stalls`): it woke a period or more
/// late and skipped periods, or latched a plant state older than the tick, or the plant caught up
/// after one.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StallReport {
    pub count: u64,
    /// The longest stall (ms): the bridge's lateness, or the age of a stale plant state.
    pub longest_ms: f64,
    /// Periods skipped in stalls (also counted as `overruns`).
    pub skipped_periods: u64,
    /// Monitored cycles flagged `stall`: the first after each stall and the settling window behind
    /// it (20× the stall's length, at most `[deadline] stall_settle_s`).
    pub cycles_affected: u64,
    /// Cycles whose latched plant state was older than the tick.
    pub stale_latches: u64,
}

/// The bridge's deadline report (`report.json` → `deadline`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DeadlineReport {
    pub rate_hz: f64,
    pub deadline_us: f64,
    /// Monitored cycles (after the drive armed on the controller's first answer).
    pub cycles: u64,
    /// Cycles before the controller's first answer: brake on, not counted as misses.
    #[serde(default)]
    pub startup_cycles: u64,
    pub on_time: u64,
    pub late: u64,
    pub missed: u64,
    pub miss_ratio: f64,
    pub longest_miss_streak: u64,
    pub overruns: u64,
    pub hold_cycles: u64,
    pub stale_discarded: u64,
    /// Cycles after the controller's planned stop (not counted in `cycles`).
    #[serde(default)]
    pub planned_idle_cycles: u64,
    pub non_finite: u64,
    pub clamped_cycles: u64,
    pub safe_stops: u64,
    /// Every safe stop of the run counted by its cause's code (the events list only the first
    /// 1024).
    #[serde(default)]
    pub safe_stops_by_code: BTreeMap<String, u64>,
    pub safe_stop_events: Vec<SafeStopEvent>,
    pub floor_cycles: u64,
    /// The floor loop's share of wakes later than the deadline.
    pub floor_miss_ratio: f64,
    pub latency_us: Percentiles,
    pub wake_jitter_us: Percentiles,
    pub compute_us: Percentiles,
    pub floor_wake_jitter_us: Percentiles,
    pub per_controller: BTreeMap<String, ControllerFigures>,
    /// Real-time settings the OS refused.
    pub realtime_refused: Vec<String>,
    /// Encoder → torque latency distribution: (bucket upper edge µs, count).
    pub latency_histogram_us: Vec<(f64, u64)>,
    #[serde(default)]
    pub stalls: StallReport,
    /// Tick → the plant applying that cycle's torque, stamped by the plant.
    #[serde(default)]
    pub apply_delay_us: Percentiles,
    /// The latch error: tick time − the time of the plant state latched (0 when the plant's
    /// state at the tick was there).
    #[serde(default)]
    pub latch_age_us: Percentiles,
    /// The bridge process's CPU use over its run.
    #[serde(default)]
    pub cpu: crate::platform::cpu::CpuUse,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_and_shares() {
        let mut d = Durations::new();
        for v in 1..=1000u64 {
            d.record(v * 1000); // 1 µs … 1000 µs
        }
        let p = d.percentiles_us();
        assert!(
            (p.p50 - 500.0).abs() < 1.0 && (p.p99 - 990.0).abs() < 2.0 && (p.max - 1000.0).abs() < 1.0,
            "{p:?}"
        );
        assert!((d.share_above(900_000) - 0.1).abs() < 0.002);
        assert_eq!(d.buckets_us().iter().map(|b| b.1).sum::<u64>(), 1000);
        assert_eq!(Durations::new().percentiles_us(), Percentiles::default());
    }
}
