//! Per-cycle stamps of a cycle-path stream (`--stamps DIR`, a diagnostic): for each frame its k
//! and two CLOCK_MONOTONIC times, when this gateway took the frame and when it had passed it on
//! (an export: read → `put` returned; an import: zenoh's callback entered → published here). Kept
//! in memory reserved up front (no allocation per frame) and written as `k,t_in_ns,t_out_ns`
//! lines to `DIR/<in|out>-<stream>-<pid>.csv` when the gateway stops. `tests/bench/link_hops.py`
//! joins both gateways' files with the run's recording into the per-hop table.

use std::path::{Path, PathBuf};

/// 2^20 cycles: 35 minutes at 500 Hz, 24 MiB.
const CAPACITY: usize = 1 << 20;

#[derive(Debug)]
pub struct Stamps {
    dir: PathBuf,
    rows: Vec<(u64, u64, u64)>,
}

impl Stamps {
    pub fn new(dir: &Path) -> Self {
        Stamps { dir: dir.to_owned(), rows: Vec::with_capacity(CAPACITY) }
    }

    /// Frame `k`: taken at `t_in_ns`, passed on at `t_out_ns`. Past the capacity, dropped.
    pub fn record(&mut self, k: u64, t_in_ns: u64, t_out_ns: u64) {
        if self.rows.len() < self.rows.capacity() {
            self.rows.push((k, t_in_ns, t_out_ns));
        }
    }

    /// Writes the stamps of `what` (`in-encoder`, `out-torque`, …).
    pub fn write(&self, what: &str) {
        let path = self.dir.join(format!("{what}-{}.csv", std::process::id()));
        let text: String = self.rows.iter().map(|(k, a, b)| format!("{k},{a},{b}\n")).collect();
        match std::fs::write(&path, text) {
            Ok(()) => tracing::info!("{} stamps of {what} in {}", self.rows.len(), path.display()),
            Err(e) => tracing::warn!("{}: {e}", path.display()),
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn stamps_are_written_one_line_a_frame_and_none_past_the_capacity() {
        let dir = std::env::temp_dir().join(format!("ftc-stamps-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut s = Stamps::new(&dir);
        s.record(7, 100, 150);
        s.record(8, 2_100, 2_140);
        s.write("out-encoder");
        let text =
            std::fs::read_to_string(dir.join(format!("out-encoder-{}.csv", std::process::id()))).unwrap();
        assert_eq!(text, "7,100,150\n8,2100,2140\n");
        for k in 0..CAPACITY as u64 {
            s.record(k, 0, 0);
        }
        assert_eq!(s.rows.len(), CAPACITY);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
