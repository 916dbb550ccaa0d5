//! When the next encoder frame is due, read from the frames themselves (real time). The bridge
//! latches at t_0 + k·T (DESIGN.md, "One cycle"), so each frame's `t_latch_ns − k·T` estimates the
//! rig's phase; the smallest seen is the latch's own offset without the bridge's wake-up jitter.
//! The controller sleeps until shortly before that instant and polls from there
//! (`[realtime.controller] poll_us`), so it is awake when the frame comes without spinning the
//! whole period on a CPU it shares with the plant.

/// The rig's phase as the frames show it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameClock {
    period_ns: u64,
    /// `t_latch − k·T` of the earliest frame of this clock, and the newest frame's k.
    phase: Option<(u64, u64)>,
}

impl FrameClock {
    pub fn new(period_ns: u64) -> Self {
        FrameClock { period_ns, phase: None }
    }

    /// Frame `k`, latched at `t_latch_ns`, came. A frame latched late (the bridge woke late)
    /// leaves the phase alone; a k that does not grow is another clock (a new run, a restarted
    /// bridge) and replaces it.
    pub fn observe(&mut self, k: u64, t_latch_ns: u64) {
        let offset = t_latch_ns.saturating_sub(k.saturating_mul(self.period_ns));
        self.phase = Some(match self.phase {
            Some((known, newest)) if k > newest => (known.min(offset), k),
            _ => (offset, k),
        });
    }

    /// The run ended: the next frame starts a clock of its own.
    pub fn forget(&mut self) {
        self.phase = None;
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// When the frame after the newest is due (CLOCK_MONOTONIC ns), once a frame has come.
    pub fn next_due_ns(&self) -> Option<u64> {
        self.phase.map(|(offset, k)| offset + (k + 1) * self.period_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: u64 = 2_000_000;

    #[test]
    fn the_next_frame_is_due_a_period_after_the_earliest_phase_seen() {
        let mut c = FrameClock::new(T);
        assert_eq!(c.next_due_ns(), None);
        let t0 = 5_000_000_000;
        c.observe(10, t0 + 10 * T + 40_000); // a late latch: 40 µs of the bridge's jitter
        assert_eq!(c.next_due_ns(), Some(t0 + 11 * T + 40_000));
        c.observe(11, t0 + 11 * T + 3_000); // the latch's own offset
        c.observe(12, t0 + 12 * T + 60_000);
        assert_eq!(c.next_due_ns(), Some(t0 + 13 * T + 3_000));
        // A latch 1.3 ms late (more than half a period) is the bridge's lateness, not a new clock:
        // the next frame is still due on the old phase.
        c.observe(13, t0 + 13 * T + 1_300_000);
        assert_eq!(c.next_due_ns(), Some(t0 + 14 * T + 3_000));
    }

    #[test]
    fn another_clock_replaces_the_known_one_and_an_end_forgets_it() {
        let mut c = FrameClock::new(T);
        c.observe(500, 9_000_000_000 + 500 * T + 2_000);
        // A new run: k restarts with a t_0 far from the old one.
        c.observe(0, 20_000_000_000 + 1_500);
        assert_eq!(c.next_due_ns(), Some(20_000_000_000 + T + 1_500));
        c.forget();
        assert_eq!(c.next_due_ns(), None);
    }
}
