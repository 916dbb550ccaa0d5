//! The hand-over times of a remote cycle (`monitor::link`), as the gateways stamp and carry them.
//! A cycle-path frame crosses the link with its [`Handovers`] behind it; each gateway stamps the
//! time it took the frame and the time it handed it on, on its own host's clock. The controller's
//! host keeps the encoder's stamps in a [`HandoverRing`] until the torque of that cycle goes back;
//! the rig's host publishes the whole cycle as a `LinkFrame` for the recorder.

use ftc_shared::ipc::frames::{DriveFrame, EncoderFrame, PlantFrame, TelemetryFrame, TorqueFrame};
use ftc_shared::ipc::stream::Stream;
use ftc_shared::monitor::link::Handovers;
use std::sync::atomic::{fence, AtomicU64, Ordering};

/// What a frame itself says of its cycle's hand-overs.
pub trait Stamped {
    fn stamp(&self, _h: &mut Handovers) {}
    /// The frame was latched on the run's clock (t_0 + k·T): not before it, not after it.
    fn on_the_clock(&self) -> bool {
        true
    }
}

impl Stamped for EncoderFrame {
    fn stamp(&self, h: &mut Handovers) {
        h.a_latch_ns = self.t_latch_ns;
    }
    fn on_the_clock(&self) -> bool {
        self.is_a_cycle()
    }
}

impl Stamped for TorqueFrame {
    fn stamp(&self, h: &mut Handovers) {
        h.a_latch_ns = self.t_latch_ns;
        h.b_compute_start_ns = self.t_sent_ns.saturating_sub(self.compute_ns);
        h.b_torque_sent_ns = self.t_sent_ns;
    }
    /// A warm-up answer echoes a frame latched before the run's clock started (k = 0).
    fn on_the_clock(&self) -> bool {
        !self.is_warm_up()
    }
}

/// A stream's frame: its cycle, and what it says of its hand-overs.
pub trait Frame: std::fmt::Debug + Copy + iceoryx2::prelude::ZeroCopySend + bytemuck::Pod + Stamped {
    fn k(&self) -> u64;
}

macro_rules! frames {
    ($($t:ty),*) => { $(impl Frame for $t { fn k(&self) -> u64 { self.k } })* };
}
frames!(EncoderFrame, TorqueFrame, DriveFrame, PlantFrame, TelemetryFrame);
impl Stamped for DriveFrame {}
impl Stamped for PlantFrame {}
impl Stamped for TelemetryFrame {}

/// An export of `stream` read its frame at `read_ns` and hands it to zenoh at `to_link_ns`.
pub fn exported(stream: Stream, h: &mut Handovers, read_ns: u64, to_link_ns: u64) {
    match stream {
        Stream::Encoder => (h.a_encoder_read_ns, h.a_encoder_to_link_ns) = (read_ns, to_link_ns),
        Stream::Torque => (h.b_torque_read_ns, h.b_torque_to_link_ns) = (read_ns, to_link_ns),
        _ => {}
    }
}

/// An import of `stream` took its frame at `in_ns` and publishes it at `published_ns`.
pub fn imported(stream: Stream, h: &mut Handovers, in_ns: u64, published_ns: u64) {
    match stream {
        Stream::Encoder => (h.b_encoder_in_ns, h.b_encoder_published_ns) = (in_ns, published_ns),
        Stream::Torque => (h.a_torque_in_ns, h.a_torque_published_ns) = (in_ns, published_ns),
        _ => {}
    }
}

/// A frame's bytes on the link, with its hand-overs behind it on the cycle path.
pub fn to_wire<T: bytemuck::Pod>(frame: &T, handovers: Option<&Handovers>) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(std::mem::size_of::<T>() + std::mem::size_of::<Handovers>());
    bytes.extend_from_slice(bytemuck::bytes_of(frame));
    if let Some(h) = handovers {
        bytes.extend_from_slice(bytemuck::bytes_of(h));
    }
    bytes
}

/// The bytes a stream's frame takes on the link.
pub fn wire_size<T>(cycle_path: bool) -> usize {
    std::mem::size_of::<T>() + if cycle_path { std::mem::size_of::<Handovers>() } else { 0 }
}

/// A frame from the link and its hand-overs (zero off the cycle path); `None` for a wrong size.
pub fn from_wire<T: bytemuck::Pod>(bytes: &[u8], cycle_path: bool) -> Option<(T, Handovers)> {
    if bytes.len() != wire_size::<T>(cycle_path) {
        return None;
    }
    let (frame, rest) = bytes.split_at(std::mem::size_of::<T>());
    let h = if cycle_path { bytemuck::pod_read_unaligned(rest) } else { Handovers::default() };
    Some((bytemuck::pod_read_unaligned(frame), h))
}

/// The rig's period, from the encoder frames' latch times (the bridge latches at t_0 + k·T).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Latches {
    /// The first frame's (k, latch time) of this run.
    first: Option<(u64, u64)>,
    pub period_ns: Option<u64>,
}

impl Latches {
    /// Frame `k` latched at `latch_ns` on the run's clock; a k below the first is a new run. Only
    /// frames on the clock count ([`Stamped::on_the_clock`]): the bridge's warm-up frames, all
    /// k = 0, come before its floor is measured (a thousand cycles), and counted the floor's
    /// cycles into the period (0.5 s: a 1.3 ms period at 2 kHz after 600 frames).
    pub fn observe(&mut self, k: u64, latch_ns: u64) {
        match self.first {
            Some((k0, t0)) if k > k0 => self.period_ns = Some(latch_ns.saturating_sub(t0) / (k - k0)),
            Some((k0, _)) if k == k0 => {}
            _ => *self = Latches { first: Some((k, latch_ns)), period_ns: None },
        }
    }

    /// When the frame after one latched at `latch_ns` is latched, once the period is known: a
    /// period after it (the bridge spins onto each tick; the first frame of a run may be late).
    pub fn next_latch_ns(&self, latch_ns: u64) -> Option<u64> {
        Some(latch_ns + self.period_ns?)
    }
}

const SLOTS: usize = 64;
const EMPTY: u64 = u64::MAX;

/// The controller's host: the encoder stamps of the last cycles, from the encoder's import to
/// the torque's export (one writer, one reader, no lock: a sequence check per slot).
#[derive(Debug)]
pub struct HandoverRing {
    slots: [Slot; SLOTS],
}

#[derive(Debug)]
struct Slot {
    k: AtomicU64,
    /// a_encoder_read, a_encoder_to_link, b_encoder_in, b_encoder_published.
    t: [AtomicU64; 4],
}

impl Default for HandoverRing {
    fn default() -> Self {
        HandoverRing {
            slots: std::array::from_fn(|_| Slot { k: AtomicU64::new(EMPTY), t: Default::default() }),
        }
    }
}

impl HandoverRing {
    /// Keeps the encoder stamps of cycle `k`.
    pub fn put(&self, k: u64, h: &Handovers) {
        let slot = &self.slots[k as usize % SLOTS];
        slot.k.store(EMPTY, Ordering::Relaxed);
        fence(Ordering::Release);
        let t = [h.a_encoder_read_ns, h.a_encoder_to_link_ns, h.b_encoder_in_ns, h.b_encoder_published_ns];
        for (a, v) in slot.t.iter().zip(t) {
            a.store(v, Ordering::Relaxed);
        }
        slot.k.store(k, Ordering::Release);
    }

    /// Cycle `k`'s encoder stamps (zero when they are gone or being written).
    pub fn get(&self, k: u64) -> Handovers {
        let slot = &self.slots[k as usize % SLOTS];
        let before = slot.k.load(Ordering::Acquire);
        let t: [u64; 4] = std::array::from_fn(|i| slot.t[i].load(Ordering::Relaxed));
        fence(Ordering::Acquire);
        if before != k || slot.k.load(Ordering::Relaxed) != k {
            return Handovers::default();
        }
        Handovers {
            a_encoder_read_ns: t[0],
            a_encoder_to_link_ns: t[1],
            b_encoder_in_ns: t[2],
            b_encoder_published_ns: t[3],
            ..Handovers::default()
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use ftc_shared::ipc::frames::status;

    #[test]
    fn a_warm_up_answer_is_not_on_the_runs_clock() {
        // Its latch is from before the run: counted into a period from the latches, it made the
        // torque of a tried datagram poller (docs/two-hosts.md) due 3-21 ms late.
        let warm_up = TorqueFrame {
            flags: ftc_shared::ipc::frames::torque_flags::WARMUP,
            ..bytemuck::Zeroable::zeroed()
        };
        assert!(!warm_up.on_the_clock());
        assert!(TorqueFrame { k: 3, ..bytemuck::Zeroable::zeroed() }.on_the_clock());
    }

    #[test]
    fn a_frame_crosses_the_link_with_its_handovers_and_a_wrong_size_is_refused() {
        let f = TorqueFrame {
            k: 9,
            t_latch_ns: 100,
            t_sent_ns: 700,
            compute_ns: 50,
            ..bytemuck::Zeroable::zeroed()
        };
        let mut h = Handovers { b_encoder_in_ns: 300, ..Handovers::default() };
        f.stamp(&mut h);
        exported(Stream::Torque, &mut h, 800, 810);
        let bytes = to_wire(&f, Some(&h));
        assert_eq!(bytes.len(), wire_size::<TorqueFrame>(true));
        let (g, back) = from_wire::<TorqueFrame>(&bytes, true).unwrap();
        assert_eq!(g, f);
        assert_eq!((back.a_latch_ns, back.b_compute_start_ns, back.b_torque_sent_ns), (100, 650, 700));
        assert_eq!((back.b_encoder_in_ns, back.b_torque_read_ns, back.b_torque_to_link_ns), (300, 800, 810));
        assert!(from_wire::<TorqueFrame>(&bytes, false).is_none(), "a trailer off the cycle path");
        assert!(from_wire::<TorqueFrame>(&bytes[..bytes.len() - 1], true).is_none());
        let plain = to_wire(&f, None);
        assert_eq!(from_wire::<TorqueFrame>(&plain, false).unwrap().1, Handovers::default());
    }

    #[test]
    fn the_period_comes_from_the_latches_and_a_new_run_starts_over() {
        let mut l = Latches::default();
        l.observe(100, 7_000_000);
        assert_eq!(l.period_ns, None, "one frame says no period");
        l.observe(101, 9_000_030); // a late latch: the period over one frame is off by its jitter
        assert_eq!(l.period_ns, Some(2_000_030));
        l.observe(1100, 2_007_000_010);
        assert_eq!(l.period_ns, Some(2_000_000), "over a thousand frames the jitter averages out");
        assert_eq!(l.next_latch_ns(2_007_000_010), Some(2_009_000_010));
        let warm_up = EncoderFrame { status: status::WARMUP, ..bytemuck::Zeroable::zeroed() };
        let run = EncoderFrame { status: status::HOLD, ..warm_up };
        assert!(!warm_up.on_the_clock() && run.on_the_clock(), "a warm-up frame is off the run's clock");
        l.observe(3, 99);
        assert_eq!((l.first, l.period_ns), (Some((3, 99)), None), "k went back: a new run");
        assert_eq!(l.next_latch_ns(3), None, "no period yet");
    }

    #[test]
    fn the_ring_gives_back_a_cycle_until_a_later_one_takes_its_slot() {
        let ring = HandoverRing::default();
        let mut h = Handovers::default();
        exported(Stream::Encoder, &mut h, 10, 11);
        imported(Stream::Encoder, &mut h, 20, 21);
        ring.put(5, &h);
        let got = ring.get(5);
        assert_eq!((got.a_encoder_read_ns, got.a_encoder_to_link_ns), (10, 11));
        assert_eq!((got.b_encoder_in_ns, got.b_encoder_published_ns), (20, 21));
        assert_eq!(ring.get(4), Handovers::default(), "never put");
        ring.put(5 + SLOTS as u64, &h);
        assert_eq!(ring.get(5), Handovers::default(), "overwritten");
    }
}
