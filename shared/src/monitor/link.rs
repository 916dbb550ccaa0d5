//! Where a remote cycle's time goes (a controller on another host, `ftcctl up
//! --remote-controller`). Each cycle-path frame crosses the link with its [`Handovers`]: the
//! gateways and the controller stamp the time of each hand-over, each with its own host's clock.
//! The rig host's gateway publishes them per cycle (`LinkFrame`); the recorder adds the time the
//! bridge took the answer (its drive frame says it) and books the hops ([`LinkBook`]) into
//! `report.json`'s `link` part.
//!
//! Within a host a hop is a difference of one clock. Across the link only the round trip is:
//! host A's time from handing the encoder frame to zenoh until the torque came back, less host
//! B's residence. Every hop is stamped before its hand-over, so the hops of a cycle add up to its
//! total, latch → the bridge took the answer: the bridge's own encoder → torque latency.

use super::stats::{Durations, Percentiles};
use iceoryx2::prelude::ZeroCopySend;
use serde::Serialize;
use std::collections::BTreeMap;

/// The hand-over times of one remote cycle, CLOCK_MONOTONIC ns; `a_` on the rig's host (A), `b_`
/// on the controller's (B). 0 where not stamped (yet).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct Handovers {
    /// The bridge latched the encoder (the torque frame echoes it).
    pub a_latch_ns: u64,
    /// Gateway A read the encoder frame, then handed it to the link.
    pub a_encoder_read_ns: u64,
    pub a_encoder_to_link_ns: u64,
    /// Gateway B took it from the link (zenoh's callback, or its UDP reader), then handed it to iceoryx2.
    pub b_encoder_in_ns: u64,
    pub b_encoder_published_ns: u64,
    /// The controller started its cycle, then sent the torque.
    pub b_compute_start_ns: u64,
    pub b_torque_sent_ns: u64,
    /// Gateway B read the torque frame, then handed it to the link.
    pub b_torque_read_ns: u64,
    pub b_torque_to_link_ns: u64,
    /// Gateway A took it from the link, then handed it to iceoryx2 (the bridge).
    pub a_torque_in_ns: u64,
    pub a_torque_published_ns: u64,
}

/// One hop of [`HOPS`]: its key in `report.json`, the host whose clock measures it, what it is.
#[derive(Debug, Clone, Copy)]
pub struct Hop {
    pub key: &'static str,
    pub host: &'static str,
    pub what: &'static str,
}

const fn hop(key: &'static str, host: &'static str, what: &'static str) -> Hop {
    Hop { key, host, what }
}

/// The hops of a remote cycle, in order; they add up to latch → the bridge took the answer.
pub const HOPS: [Hop; 10] = [
    hop("latch_to_gateway", "A", "bridge latched → gateway A read the encoder frame"),
    hop("gateway_a_encoder", "A", "gateway A read → handed to the link"),
    hop("link_round_trip", "A↔B", "the link, both ways (A's time out − B's residence)"),
    hop("gateway_b_encoder", "B", "gateway B took it from the link → handed to iceoryx2"),
    hop("controller_wake", "B", "published → the controller started its cycle"),
    hop("compute", "B", "the controller's cycle"),
    hop("controller_to_gateway", "B", "torque sent → gateway B read it"),
    hop("gateway_b_torque", "B", "gateway B read → handed to the link"),
    hop("gateway_a_torque", "A", "gateway A took it from the link → handed to iceoryx2"),
    hop("bridge_take", "A", "published → the bridge took it"),
];

impl Handovers {
    /// The hops of this cycle (ns) whose answer the bridge took at `taken_ns`; `None` when a
    /// stamp is missing or out of order (the cycle is not booked).
    pub fn hops(&self, taken_ns: u64) -> Option<[u64; HOPS.len()]> {
        let h = self;
        let stamps = [
            h.a_latch_ns,
            h.a_encoder_read_ns,
            h.a_encoder_to_link_ns,
            h.b_encoder_in_ns,
            h.b_encoder_published_ns,
            h.b_compute_start_ns,
            h.b_torque_sent_ns,
            h.b_torque_read_ns,
            h.b_torque_to_link_ns,
            h.a_torque_in_ns,
            h.a_torque_published_ns,
            taken_ns,
        ];
        if stamps.contains(&0) {
            return None;
        }
        let a_out = h.a_torque_in_ns.checked_sub(h.a_encoder_to_link_ns)?;
        let b_residence = h.b_torque_to_link_ns.checked_sub(h.b_encoder_in_ns)?;
        Some([
            h.a_encoder_read_ns.checked_sub(h.a_latch_ns)?,
            h.a_encoder_to_link_ns.checked_sub(h.a_encoder_read_ns)?,
            a_out.checked_sub(b_residence)?,
            h.b_encoder_published_ns.checked_sub(h.b_encoder_in_ns)?,
            h.b_compute_start_ns.checked_sub(h.b_encoder_published_ns)?,
            h.b_torque_sent_ns.checked_sub(h.b_compute_start_ns)?,
            h.b_torque_read_ns.checked_sub(h.b_torque_sent_ns)?,
            h.b_torque_to_link_ns.checked_sub(h.b_torque_read_ns)?,
            h.a_torque_published_ns.checked_sub(h.a_torque_in_ns)?,
            taken_ns.checked_sub(h.a_torque_published_ns)?,
        ])
    }
}

/// A cycle's drive frame stays this many cycles for its hand-overs, and they for it.
const WAIT_CYCLES: u64 = 1000;

/// A cycle's hand-overs, and when the bridge took its answer (0: none came in time).
type Halves = (Option<Handovers>, Option<u64>);

/// The hops of the cycles booked so far: a recorder gives it each cycle's hand-overs and drive
/// frame, in either order; a cycle answered in time is booked once both are in.
#[derive(Debug, Clone, Default)]
pub struct LinkBook {
    hops: [Durations; HOPS.len()],
    total: Durations,
    /// Cycles with hand-over times that could not be booked (a stamp missing or out of order).
    unbooked: u64,
    /// Cycles with one of the two in.
    pending: BTreeMap<u64, Halves>,
}

impl LinkBook {
    /// Cycle `k`'s hand-overs (from the rig host's gateway).
    pub fn handovers(&mut self, k: u64, h: Handovers) {
        self.join(k, |p| p.0 = Some(h));
    }

    /// Cycle `k`'s drive frame: the bridge took the answer at `answer_ns` (0: none came in time).
    /// Kept only once hand-overs have come (a local controller has none).
    pub fn drive(&mut self, k: u64, answer_ns: u64) {
        if self.total.count() + self.unbooked > 0 || !self.pending.is_empty() {
            self.join(k, |p| p.1 = Some(answer_ns));
        }
    }

    fn join(&mut self, k: u64, put: impl FnOnce(&mut Halves)) {
        let part = self.pending.entry(k).or_default();
        put(part);
        if let (Some(h), Some(answer_ns)) = *part {
            self.pending.remove(&k);
            if answer_ns != 0 {
                self.book(&h, answer_ns);
            }
        }
        while self.pending.first_key_value().is_some_and(|(first, _)| first + WAIT_CYCLES < k) {
            self.pending.pop_first();
        }
    }

    /// Books a cycle whose answer the bridge took at `taken_ns`.
    pub fn book(&mut self, h: &Handovers, taken_ns: u64) {
        let Some(hops) = h.hops(taken_ns) else {
            self.unbooked += 1;
            return;
        };
        for (d, ns) in self.hops.iter_mut().zip(hops) {
            d.record(ns);
        }
        self.total.record(taken_ns - h.a_latch_ns);
    }

    /// The `link` part of `report.json`; `None` when no cycle was booked (a local controller).
    pub fn report(&self) -> Option<LinkReport> {
        if self.total.count() == 0 {
            return None;
        }
        let hops: Vec<HopFigures> = HOPS
            .iter()
            .zip(&self.hops)
            .map(|(h, d)| HopFigures { key: h.key, host: h.host, what: h.what, us: d.percentiles_us() })
            .collect();
        Some(LinkReport {
            cycles: self.total.count(),
            unbooked_cycles: self.unbooked,
            hop_means_sum_us: hops.iter().map(|h| h.us.mean).sum(),
            total_us: self.total.percentiles_us(),
            hops,
        })
    }
}

/// One hop's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HopFigures {
    pub key: &'static str,
    pub host: &'static str,
    pub what: &'static str,
    pub us: Percentiles,
}

/// `report.json` → `link`: a remote run's cycle hop by hop, over the cycles answered on time.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinkReport {
    pub cycles: u64,
    pub unbooked_cycles: u64,
    pub hops: Vec<HopFigures>,
    /// Latch → the bridge took the answer: the bridge's encoder → torque latency, of these cycles.
    pub total_us: Percentiles,
    /// Equals `total_us.mean` within the histograms' precision: the hops cover the cycle.
    pub hop_means_sum_us: f64,
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// A cycle whose stamps are 10 µs … apart on A and B's clock 1 s ahead of A's.
    fn cycle(latch: u64) -> Handovers {
        let b = 1_000_000_000;
        Handovers {
            a_latch_ns: latch,
            a_encoder_read_ns: latch + 50_000,
            a_encoder_to_link_ns: latch + 55_000,
            b_encoder_in_ns: b + latch + 95_000,
            b_encoder_published_ns: b + latch + 100_000,
            b_compute_start_ns: b + latch + 160_000,
            b_torque_sent_ns: b + latch + 170_000,
            b_torque_read_ns: b + latch + 230_000,
            b_torque_to_link_ns: b + latch + 235_000,
            a_torque_in_ns: latch + 275_000,
            a_torque_published_ns: latch + 280_000,
        }
    }

    #[test]
    fn hops_are_differences_of_one_clock_and_add_up_to_the_total() {
        let hops = cycle(1_000).hops(1_000 + 300_000).unwrap();
        let us: Vec<u64> = hops.iter().map(|ns| ns / 1_000).collect();
        // The round trip: A out 220 µs, B held it 140 µs.
        assert_eq!(us, [50, 5, 80, 5, 60, 10, 60, 5, 5, 20]);
        assert_eq!(hops.iter().sum::<u64>(), 300_000);
    }

    #[test]
    fn a_missing_or_reversed_stamp_is_not_booked() {
        let mut book = LinkBook::default();
        assert!(book.report().is_none(), "nothing booked: no link part");
        book.book(&Handovers { b_torque_read_ns: 0, ..cycle(1_000) }, 301_000);
        book.book(&cycle(1_000), 270_000);
        book.book(&cycle(1_000), 301_000);
        book.book(&cycle(2_001_000), 2_301_000);
        let r = book.report().unwrap();
        assert_eq!((r.cycles, r.unbooked_cycles), (2, 2));
        assert_eq!(r.hops.len(), HOPS.len());
        assert_eq!(r.hops[2].key, "link_round_trip");
        assert!((r.hops[2].us.p50 - 80.0).abs() < 0.1, "{:?}", r.hops[2]);
        assert!((r.hop_means_sum_us - r.total_us.mean).abs() < 0.01 * r.total_us.mean, "{r:?}");
        assert!((r.total_us.mean - 300.0).abs() < 0.5, "{r:?}");
    }

    #[test]
    fn hand_overs_and_drive_frames_join_in_either_order_and_only_answered_cycles_count() {
        let mut book = LinkBook::default();
        book.drive(1, 301_000);
        assert!(book.pending.is_empty(), "no hand-overs yet: a local controller");
        book.handovers(2, cycle(1_000));
        book.drive(2, 301_000);
        book.drive(3, 2_301_000);
        book.handovers(3, cycle(2_001_000));
        book.handovers(4, cycle(4_001_000));
        book.drive(4, 0);
        let r = book.report().unwrap();
        assert_eq!((r.cycles, r.unbooked_cycles), (2, 0), "cycle 4 held: not answered on time");
        assert!(book.pending.is_empty());
        book.handovers(5, cycle(1_000));
        book.handovers(5 + 2 * WAIT_CYCLES, cycle(1_000));
        assert_eq!(book.pending.len(), 1, "a drive frame that never came is not waited for");
    }
}
