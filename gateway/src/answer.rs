//! The controller's host in real time: the encoder's import waits for its cycle's torque and puts
//! it on the link itself. A thread of its own, woken by the torque stream's event, cost every
//! remote cycle a wake-up (42–62 µs p50 here, `report.json` → `link`, hop "torque sent → gateway
//! B read it"); zenoh's callback has just handed the encoder frame to the controller, which answers
//! within tens of µs, so the callback polls for the answer instead (as the bridge does), up to half
//! a period (the default deadline), then looks every 20 µs until an eighth of a period before the
//! next frame. A torque that comes later still goes out, with the next encoder frame (the bridge
//! counts it late).

use crate::error::CarryError;
use crate::hops::{self, HandoverRing, Stamped};
use crate::keys;
use crate::publish;
use crate::status::{add, Counts};
use ftc_shared::config::Mode;
use ftc_shared::ipc::frames::TorqueFrame;
use ftc_shared::ipc::stream::{Inlet, RigNode, Stream};
use ftc_shared::ipc::IpcError;
use ftc_shared::monitor::link::Handovers;
use ftc_shared::platform::clock::monotonic_ns;
use std::sync::Arc;
use std::time::Duration;
use zenoh::pubsub::Publisher;
use zenoh::{Session, Wait};

/// The index of the torque stream in `status::STREAMS`.
const TORQUE: usize = 1;

/// Before the period is known, the longest wait for an answer.
const FIRST_WAIT_NS: u64 = 1_000_000;

/// The torque's way back from the encoder's import callback.
pub struct Answerer {
    inlet: Inlet<TorqueFrame>,
    publisher: Publisher<'static>,
    ring: Arc<HandoverRing>,
    counts: Arc<Counts>,
    latches: Latches,
}

/// The rig's period, from the encoder frames' latch times (the bridge latches at t_0 + k·T).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
struct Latches {
    /// The first frame's (k, latch time) of this run.
    first: Option<(u64, u64)>,
    period_ns: Option<u64>,
}

impl Latches {
    /// Frame `k` latched at `latch_ns`; a k below the first is a new run.
    fn observe(&mut self, k: u64, latch_ns: u64) {
        match self.first {
            Some((k0, t0)) if k > k0 => self.period_ns = Some(latch_ns.saturating_sub(t0) / (k - k0)),
            Some((k0, _)) if k == k0 => {}
            _ => *self = Latches { first: Some((k, latch_ns)), period_ns: None },
        }
    }
}

impl std::fmt::Debug for Answerer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Answerer").field("latches", &self.latches).finish_non_exhaustive()
    }
}

impl Answerer {
    pub fn new(
        node: &RigNode,
        session: &Session,
        rig: &str,
        ring: Arc<HandoverRing>,
        counts: Arc<Counts>,
    ) -> Result<Self, CarryError> {
        let inlet = node.inlet::<TorqueFrame>(Stream::Torque)?;
        let key = keys::stream(rig, Stream::Torque);
        let publisher = publish::publisher(session, &key, Mode::Realtime, true)?;
        Ok(Answerer { inlet, publisher, ring, counts, latches: Latches::default() })
    }

    /// Before encoder frame `k` latched at `latch_ns` is published: the answers that came since
    /// the last wait ended go out (late), and the period is learnt.
    pub fn before(&mut self, k: u64, latch_ns: u64) -> Result<(), IpcError> {
        self.latches.observe(k, latch_ns);
        while let Some(f) = self.inlet.try_recv()? {
            self.put(&f, monotonic_ns(), None);
        }
        Ok(())
    }

    /// After encoder frame `k` (its hand-overs `h`) is published: its answer, polled for.
    pub fn after(&mut self, k: u64, h: &Handovers) -> Result<(), IpcError> {
        let start = monotonic_ns();
        let (poll_ns, end_ns) = match self.latches.period_ns {
            Some(p) => (p / 2, start + p - p / 8),
            None => (FIRST_WAIT_NS, start + FIRST_WAIT_NS),
        };
        let poll = Duration::from_nanos(poll_ns);
        while let Some(f) = self.inlet.recv_until(end_ns, poll, Duration::from_micros(20))? {
            let read = monotonic_ns();
            self.put(&f, read, (f.k == k).then_some(h));
            if f.k >= k {
                break;
            }
        }
        Ok(())
    }

    /// Puts torque `f`, read at `read_ns`, on the link with its hand-overs (`h`: its encoder's).
    fn put(&self, f: &TorqueFrame, read_ns: u64, h: Option<&Handovers>) {
        let mut h = h.copied().unwrap_or_else(|| self.ring.get(f.k));
        f.stamp(&mut h);
        hops::exported(Stream::Torque, &mut h, read_ns, monotonic_ns());
        match self.publisher.put(hops::to_wire(f, Some(&h))).wait() {
            Ok(()) => {
                add(&self.counts.frames_out[TORQUE]);
            }
            Err(e) => tracing::warn!("torque to the link: {e}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_period_comes_from_the_latches_and_a_new_run_starts_over() {
        let mut l = Latches::default();
        l.observe(100, 7_000_000);
        assert_eq!(l.period_ns, None, "one frame says no period");
        l.observe(101, 9_000_030); // a late latch: the period over one frame is off by its jitter
        assert_eq!(l.period_ns, Some(2_000_030));
        l.observe(1100, 2_007_000_010);
        assert_eq!(l.period_ns, Some(2_000_000), "over a thousand frames the jitter averages out");
        l.observe(3, 99);
        assert_eq!((l.first, l.period_ns), (Some((3, 99)), None), "k went back: a new run");
    }
}
