//! When the next encoder frame is due here, read from the frames themselves (real time). The
//! bridge latches at t_0 + k·T (DESIGN.md, "One cycle"), so each frame's arrival `t − k·T` (on
//! this host's clock, when the service took it) estimates the phase at which frames come; the
//! lower envelope of the arrivals is the path's own delay without the waits of a late take. On the
//! rig's host a frame comes a few µs after its latch; from another host (`--remote-controller`)
//! it comes a link's trip later, and the two hosts' clocks need not agree: the arrivals, read on
//! this clock alone, say when to be awake either way. The controller sleeps until shortly before
//! that instant and polls from there (`[realtime.controller] poll_us`), so it is awake when the
//! frame comes without spinning the whole period on a CPU it shares with the plant.

/// How far the known phase rises each frame that comes later than it: the lower envelope follows
/// a path that became slower, and a drift between the bridge's clock and this one (a few ppm,
/// ≪ 1 µs a frame), within a few hundred frames.
pub const RISE_NS: u64 = 1_000;

/// The phase of the frames' arrivals.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameClock {
    period_ns: u64,
    /// The lower envelope of `arrival − k·T`, and the newest frame's k.
    phase: Option<(u64, u64)>,
}

impl FrameClock {
    pub fn new(period_ns: u64) -> Self {
        FrameClock { period_ns, phase: None }
    }

    /// Frame `k` came at `arrived_ns` (this host's CLOCK_MONOTONIC). A frame taken late (the
    /// service was busy, or woken by an event) lifts the phase by [`RISE_NS`] a frame at most; a
    /// k that does not grow is another clock (a new run, a restarted bridge) and replaces it.
    pub fn observe(&mut self, k: u64, arrived_ns: u64) {
        let offset = arrived_ns.saturating_sub(k.saturating_mul(self.period_ns));
        self.phase = Some(match self.phase {
            Some((known, newest)) if k > newest => {
                (offset.min(known.saturating_add(RISE_NS.saturating_mul(k - newest))), k)
            }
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

    /// When the frame after the newest is due here (CLOCK_MONOTONIC ns), once a frame has come.
    pub fn next_due_ns(&self) -> Option<u64> {
        self.phase.map(|(offset, k)| offset + (k + 1) * self.period_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: u64 = 2_000_000;

    #[test]
    fn the_next_frame_is_due_a_period_after_the_lower_envelope_of_the_arrivals() {
        let mut c = FrameClock::new(T);
        assert_eq!(c.next_due_ns(), None);
        let t0 = 5_000_000_000;
        c.observe(10, t0 + 10 * T + 40_000); // taken late: 40 µs after an event's wake-up
        assert_eq!(c.next_due_ns(), Some(t0 + 11 * T + 40_000));
        c.observe(11, t0 + 11 * T + 3_000); // the path's own delay
        c.observe(12, t0 + 12 * T + 60_000);
        assert_eq!(c.next_due_ns(), Some(t0 + 13 * T + 3_000 + RISE_NS));
        // A frame 1.3 ms late (more than half a period) is lateness, not a new clock: the next
        // frame is still due on the old phase, risen a little.
        c.observe(13, t0 + 13 * T + 1_300_000);
        assert_eq!(c.next_due_ns(), Some(t0 + 14 * T + 3_000 + 2 * RISE_NS));
    }

    #[test]
    fn the_phase_follows_a_slower_path_and_a_drifting_clock() {
        let mut c = FrameClock::new(T);
        let t0 = 1_000_000_000;
        c.observe(0, t0 + 5_000);
        // The path got 150 µs slower (another host's link): within 150 frames the phase is there.
        for k in 1..=150 {
            c.observe(k, t0 + k * T + 155_000);
        }
        assert_eq!(c.next_due_ns(), Some(t0 + 151 * T + 155_000));
        // The bridge's clock runs 20 ppm slow against this one: 40 ns a frame, followed.
        for k in 151..=1150 {
            c.observe(k, t0 + k * T + 155_000 + (k - 150) * 40);
        }
        assert_eq!(c.next_due_ns(), Some(t0 + 1151 * T + 155_000 + 1000 * 40));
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
