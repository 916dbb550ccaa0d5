//! What the bridge latches at a tick — the plant's state at t_k, waited for briefly when the
//! emulated plant is behind (a real counter latch never lags) — and the stalls of the machine it
//! sees: the bridge waking a period or more late, a state older than the tick, a plant that caught
//! up. A stall flags the cycles of its settling window (`stall` in the trace).

use crate::error::BridgeError;
use ftc_shared::ipc::frames::{plant_flags, status, PlantFrame};
use ftc_shared::ipc::stream::Inlet;
use ftc_shared::monitor::stats::{Durations, StallReport};
use std::time::Duration;

/// The plant state the bridge latches at each tick, and how fresh it is.
#[derive(Debug, Default)]
pub struct Latch {
    pub newest: Option<PlantFrame>,
    pub stale_latches: u64,
    pub age: Durations,
    pub apply_delay: Durations,
}

impl Latch {
    /// Takes the plant frames that came; returns the state to latch at tick k, whether it is the
    /// state at t_k itself, and whether the plant reports a stall of its own.
    /// A state not there at the tick is waited for until `wait_until_ns` (the emulated plant
    /// catching up after a stall; a real latch never lags).
    pub fn at_tick(
        &mut self,
        plant_in: &Inlet<PlantFrame>,
        k: u64,
        t_k: f64,
        wait_until_ns: u64,
    ) -> Result<Option<(PlantFrame, bool, bool)>, BridgeError> {
        let mut came = false;
        let current = |f: &PlantFrame| f.k >= k || f.flags & plant_flags::UNCLOCKED != 0;
        let mut take = |latch: &mut Self, f: PlantFrame| {
            // Cycle k−1's torque was applied this long after its tick (stamped by the plant).
            if f.k == k && f.flags == 0 {
                latch.apply_delay.record(f.apply_delay_ns);
            }
            latch.newest = Some(f);
            came = true;
        };
        while let Some(f) = plant_in.try_recv()? {
            take(self, f);
        }
        while !self.newest.as_ref().is_some_and(current) {
            match plant_in.recv_until(wait_until_ns, Duration::ZERO, Duration::from_micros(10))? {
                Some(f) => take(self, f),
                None => break,
            }
        }
        let Some(p) = self.newest else { return Ok(None) };
        let unclocked = p.flags & plant_flags::UNCLOCKED != 0;
        let fresh = came && (p.k == k || unclocked);
        if !fresh {
            self.stale_latches += 1;
        }
        if !unclocked {
            self.age.record(((t_k - p.t_s).max(0.0) * 1e9) as u64);
        }
        Ok(Some((p, fresh, p.flags & plant_flags::STALL != 0)))
    }
}

/// Stalls of the machine: the bridge woke a period or more late and skipped periods, or the
/// plant's state at the tick was not there (it did not run in time, or it caught up after a stall).
#[derive(Debug, Default)]
pub struct Stalls {
    pub report: StallReport,
    /// Cycles before this one are flagged `stall` (the settling window of the last stall).
    until_k: u64,
}

/// The settling window after a stall, in multiples of its length (capped by `stall_settle_s`):
/// the arm coasted on the held torque for that long, and the loop needs a few times as long.
const SETTLE_PER_STALL: u64 = 20;

impl Stalls {
    /// A stall of `stall_ns` ended before cycle k; `skipped` periods were skipped.
    pub fn record(&mut self, k: u64, stall_ns: u64, skipped: u64, period_ns: u64, max_settle_cycles: u64) {
        // A stall inside the settling window of the last one lengthens it: one stall.
        if k >= self.until_k {
            self.report.count += 1;
        }
        self.report.longest_ms = self.report.longest_ms.max(stall_ns as f64 / 1e6);
        self.report.skipped_periods += skipped;
        let settle = (SETTLE_PER_STALL * stall_ns).div_ceil(period_ns).min(max_settle_cycles);
        self.until_k = self.until_k.max(k + 1 + settle);
    }

    pub fn flags(&mut self, k: u64, monitored: bool) -> u32 {
        if k < self.until_k {
            self.report.cycles_affected += u64::from(monitored);
            status::STALL
        } else {
            0
        }
    }
}
