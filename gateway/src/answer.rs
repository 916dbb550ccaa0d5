//! The controller's host in real time: the encoder's import waits for its cycle's torque and puts
//! it on the link itself. A thread of its own, woken by the torque stream's event, cost every
//! remote cycle a wake-up (42–62 µs p50 here, `report.json` → `link`, hop "torque sent → gateway
//! B read it"); zenoh's callback has just handed the encoder frame to the controller, which answers
//! within tens of µs, so the callback polls for the answer instead (as the bridge does), up to half
//! a period (the default deadline), then looks every 20 µs until an eighth of a period before the
//! next frame. A torque that comes later still goes out, with the next encoder frame (the bridge
//! counts it late).

use crate::cycle_udp::{CycleUdp, Kind};
use crate::error::CarryError;
use crate::hops::{self, HandoverRing, Latches, Stamped};
use crate::keys;
use crate::publish::Outbound;
use crate::status::{add, Counts, TORQUE};
use ftc_shared::config::Mode;
use ftc_shared::ipc::frames::TorqueFrame;
use ftc_shared::ipc::stream::{Inlet, RigNode, Stream};
use ftc_shared::ipc::IpcError;
use ftc_shared::monitor::link::Handovers;
use ftc_shared::platform::clock::monotonic_ns;
use std::sync::Arc;
use std::time::Duration;
use zenoh::Session;

/// Before the period is known, the longest wait for an answer.
const FIRST_WAIT_NS: u64 = 1_000_000;
/// After its polling stretch, how often a wait for an answer looks again.
pub const LOOK_EVERY_NS: u64 = 20_000;

/// A wait for an answer that starts at `start_ns`: until when it polls (half a period, the default
/// deadline) and when it gives up (an eighth of a period before the next frame); before the period
/// is known, it polls for up to a millisecond.
pub fn wait_window(start_ns: u64, period_ns: Option<u64>) -> (u64, u64) {
    match period_ns {
        Some(p) => (start_ns + p / 2, start_ns + p - p / 8),
        None => (start_ns + FIRST_WAIT_NS, start_ns + FIRST_WAIT_NS),
    }
}

/// The torque's way back from the encoder's import callback.
pub struct Answerer {
    inlet: Inlet<TorqueFrame>,
    out: Outbound,
    ring: Arc<HandoverRing>,
    counts: Arc<Counts>,
    latches: Latches,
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
        (ring, udp): (Arc<HandoverRing>, Option<&CycleUdp>),
        counts: Arc<Counts>,
    ) -> Result<Self, CarryError> {
        let inlet = node.inlet::<TorqueFrame>(Stream::Torque)?;
        let key = keys::stream(rig, Stream::Torque);
        let udp = udp.map(|link| (link, Kind::Torque));
        let out = Outbound::new(session, &key, (Mode::Realtime, true), udp, Arc::clone(&counts))?;
        Ok(Answerer { inlet, out, ring, counts, latches: Latches::default() })
    }

    /// Before encoder frame `k` is published (`latch_ns`: its latch, if on the run's clock): the
    /// answers that came since the last wait ended go out (late), and the period is learnt.
    pub fn before(&mut self, k: u64, latch_ns: Option<u64>) -> Result<(), IpcError> {
        if let Some(latch_ns) = latch_ns {
            self.latches.observe(k, latch_ns);
        }
        while let Some(f) = self.inlet.try_recv()? {
            self.put(&f, monotonic_ns(), None);
        }
        Ok(())
    }

    /// After encoder frame `k` (its hand-overs `h`) is published: its answer, polled for.
    pub fn after(&mut self, k: u64, h: &Handovers) -> Result<(), IpcError> {
        let start = monotonic_ns();
        let (poll_until, end_ns) = wait_window(start, self.latches.period_ns);
        let (poll, every) = (Duration::from_nanos(poll_until - start), Duration::from_nanos(LOOK_EVERY_NS));
        while let Some(f) = self.inlet.recv_until(end_ns, poll, every)? {
            let read = monotonic_ns();
            self.put(&f, read, (f.k == k).then_some(h));
            if f.k >= k {
                break;
            }
        }
        Ok(())
    }

    /// Puts torque `f`, read at `read_ns`, on the link with its hand-overs (`h`: its encoder's).
    fn put(&mut self, f: &TorqueFrame, read_ns: u64, h: Option<&Handovers>) {
        let mut h = h.copied().unwrap_or_else(|| self.ring.get(f.k));
        f.stamp(&mut h);
        hops::exported(Stream::Torque, &mut h, read_ns, monotonic_ns());
        if self.out.put(f, Some(&h)) {
            add(&self.counts.frames_out[TORQUE]);
        }
    }
}
