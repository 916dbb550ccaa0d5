//! The bridge's desk: `ftc/<rig>/bridge` answered off the cycle thread. Each cycle the loop pushes
//! one `Copy` sample — its counts, the monitor's state, the cycle's latency and wake-up jitter — into
//! a wait-free ring (`rtrb`); the relay thread drains it into histograms of its own and answers
//! `status` and `report` from them, percentiles and words included. Only the requests that change
//! the drive (resume, stop, planned stop) go to the loop, which applies them at a cycle boundary
//! and answers with a code; the desk words the answer. So the cycle never formats a message or
//! computes a percentile for a client.
//!
//! A status is the rig's live snapshot (`ftcctl status`, `top`, `metrics` alike): besides the
//! counts and percentiles since the start, the percentiles of the last `RECENT_S` seconds, the
//! latency histogram's buckets, the safe stops by cause and the latest ones, and the machine's
//! floor, which the loop hands over once it has timed it.

use ftc_shared::ipc::bridge::{
    code, drive_state, request, BridgeRequest, BridgeResponse, LATENCY_BOUNDS_US, RECENT_S, RECENT_STOPS,
};
use ftc_shared::ipc::channel::Desk;
use ftc_shared::monitor::deadline::{Counts, DeadlineMonitor, MonitorState, StopCause};
use ftc_shared::monitor::stats::Durations;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// One cycle as the desk sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    pub k: u64,
    pub counts: Counts,
    pub state: MonitorState,
    /// Encoder → torque latency of an on-time answer.
    pub latency_ns: Option<u64>,
    /// Wake-up jitter (real time).
    pub jitter_ns: Option<u64>,
    /// A cause present this cycle that holds the safe stop back from recovery, when it is not
    /// the stop's first cause ([`DeadlineMonitor::held_by`]).
    pub held_by: Option<StopCause>,
    /// Cycles so far in which the DAC clamped a joint's torque.
    pub clamped_cycles: u64,
}

/// Samples the ring holds while the desk is away (4 s at 500 Hz).
const SAMPLES: usize = 2048;

/// The loop's end: pushes a sample per cycle (wait-free; a full ring drops it).
#[derive(Debug)]
pub struct DeskFeed(rtrb::Producer<Sample>, Arc<Floor>);

/// The floor's figures as f64 bits, set once before the run (NaN until then).
#[derive(Debug)]
struct Floor {
    wake_jitter_p99_us: AtomicU64,
    miss_ratio: AtomicU64,
}

impl DeskFeed {
    pub fn push(&mut self, sample: Sample) {
        let _ = self.0.push(sample);
    }

    /// The machine's floor, timed before the run.
    pub fn floor(&self, wake_jitter_p99_us: f64, miss_ratio: f64) {
        self.1.wake_jitter_p99_us.store(wake_jitter_p99_us.to_bits(), Ordering::Relaxed);
        self.1.miss_ratio.store(miss_ratio.to_bits(), Ordering::Relaxed);
    }
}

/// The latencies of the last `RECENT_S` seconds, in two half windows: the one being filled and
/// the one before (so a status covers the last 2.5 to 5 s).
#[derive(Debug)]
struct Recent {
    half_cycles: u64,
    start_k: u64,
    current: Durations,
    previous: Durations,
}

impl Recent {
    fn record(&mut self, k: u64, ns: u64) {
        if k >= self.start_k + self.half_cycles {
            let start_k = k - (k - self.start_k) % self.half_cycles;
            std::mem::swap(&mut self.current, &mut self.previous);
            self.current.reset();
            // After a pause (a safe stop answers nothing) the window before is not the last one.
            if start_k != self.start_k + self.half_cycles {
                self.previous.reset();
            }
            self.start_k = start_k;
        }
        self.current.record(ns);
    }

    fn window(&self) -> Durations {
        let mut both = self.previous.clone();
        both.add(&self.current);
        both
    }
}

/// The relay thread's end.
#[derive(Debug)]
pub struct BridgeDesk {
    samples: rtrb::Consumer<Sample>,
    latency: Durations,
    jitter: Durations,
    recent: Recent,
    /// The latest safe stops, newest first: (since, cause).
    stops: [Option<(u64, StopCause)>; RECENT_STOPS],
    last: Option<Sample>,
    floor: Arc<Floor>,
    cycles_total: u64,
    rate_hz: f64,
}

/// A desk and its feed, for a run of `cycles_total` cycles at `rate_hz`.
pub fn desk(cycles_total: u64, rate_hz: f64) -> (BridgeDesk, DeskFeed) {
    let (tx, rx) = rtrb::RingBuffer::new(SAMPLES);
    let floor = Arc::new(Floor {
        wake_jitter_p99_us: AtomicU64::new(f64::NAN.to_bits()),
        miss_ratio: AtomicU64::new(f64::NAN.to_bits()),
    });
    let desk = BridgeDesk {
        samples: rx,
        latency: Durations::new(),
        jitter: Durations::new(),
        recent: Recent {
            half_cycles: (RECENT_S * rate_hz / 2.0).round().max(1.0) as u64,
            start_k: 0,
            current: Durations::new(),
            previous: Durations::new(),
        },
        stops: [None; RECENT_STOPS],
        last: None,
        floor: Arc::clone(&floor),
        cycles_total,
        rate_hz,
    };
    (desk, DeskFeed(tx, floor))
}

impl BridgeDesk {
    /// A response with the counts, percentiles and state as of the newest sample.
    fn figures(&self, code: u32, message: &str) -> BridgeResponse {
        let mut r = BridgeResponse::new(code, message);
        let (l, j) = (self.latency.percentiles_us(), self.jitter.percentiles_us());
        r.cycles_total = self.cycles_total;
        r.rate_hz = self.rate_hz;
        (r.latency_p50_us, r.latency_p99_us, r.latency_max_us, r.wake_jitter_p99_us) =
            (l.p50, l.p99, l.max, j.p99);
        let recent = self.recent.window().percentiles_us();
        (r.recent_latency_p50_us, r.recent_latency_p99_us, r.recent_latency_max_us) =
            (recent.p50, recent.p99, recent.max);
        for (le, bound_us) in r.latency_le.iter_mut().zip(LATENCY_BOUNDS_US) {
            *le = self.latency.count_at_or_below((bound_us * 1e3) as u64);
        }
        (r.latency_count, r.latency_sum_us) = (self.latency.count(), self.latency.sum_us());
        r.floor_wake_jitter_p99_us = f64::from_bits(self.floor.wake_jitter_p99_us.load(Ordering::Relaxed));
        r.floor_miss_ratio = f64::from_bits(self.floor.miss_ratio.load(Ordering::Relaxed));
        for (i, (since, cause)) in self.stops.iter().flatten().enumerate() {
            r.recent_stop_cycle[i] = *since;
            r.recent_stop_cause[i] = cause.index() as u32 + 1;
        }
        let Some(s) = self.last else {
            r.state = drive_state::STARTING;
            if r.message().is_empty() {
                r.set_message("starting: the bridge warms up and times the machine's floor; no cycle yet");
            }
            return r;
        };
        let c = s.counts;
        r.cycle = s.k;
        (r.on_time, r.late, r.missed, r.hold_cycles, r.safe_stops, r.overruns) =
            (c.on_time, c.late, c.missed, c.hold_cycles, c.safe_stops, c.overruns);
        r.miss_ratio = c.miss_ratio();
        (r.stops_by_cause, r.clamped_cycles) = (c.stops_by_cause, s.clamped_cycles);
        r.state = match s.state {
            MonitorState::Startup => drive_state::STARTING,
            MonitorState::Running => drive_state::RUNNING,
            MonitorState::Holding { .. } => drive_state::HOLDING,
            MonitorState::SafeStop { .. } => drive_state::SAFE_STOP,
        };
        if r.message().is_empty() {
            if let MonitorState::SafeStop { since, cause, .. } = s.state {
                r.set_message(&match s.held_by {
                    Some(now) => format!("safe stop since cycle {since}: {cause}; held now by {now}"),
                    None => format!("safe stop since cycle {since}: {cause}"),
                });
            }
        }
        r
    }
}

impl Desk<BridgeRequest, BridgeResponse> for BridgeDesk {
    fn tick(&mut self) {
        while let Ok(s) = self.samples.pop() {
            if let Some(l) = s.latency_ns {
                self.latency.record(l);
                self.recent.record(s.k, l);
            }
            if let MonitorState::SafeStop { since, cause, .. } = s.state {
                if self.stops[0].is_none_or(|(newest, _)| newest != since) {
                    self.stops.rotate_right(1);
                    self.stops[0] = Some((since, cause));
                }
            }
            if let Some(j) = s.jitter_ns {
                self.jitter.record(j);
            }
            self.last = Some(s);
        }
    }

    fn answer_here(&mut self, req: &BridgeRequest) -> Option<BridgeResponse> {
        match req.kind {
            request::STATUS | request::REPORT => {
                self.tick();
                Some(self.figures(code::OK, ""))
            }
            request::RESUME | request::STOP | request::PLANNED_STOP => None,
            other => {
                Some(BridgeResponse::new(code::UNKNOWN_REQUEST, &format!("unknown request kind {other}")))
            }
        }
    }

    /// The loop answered with a code and the cycle it acted at; the words are added here.
    fn finish(&mut self, req: &BridgeRequest, answer: BridgeResponse) -> BridgeResponse {
        self.tick();
        let k = answer.cycle;
        let message = match (req.kind, answer.code) {
            (request::RESUME, code::OK) => format!("resumed at cycle {k}; rejoining the trajectory"),
            (request::RESUME, _) => "resume refused: the drive is not in safe stop".to_owned(),
            (request::STOP, _) => format!("operator stop at cycle {k}: zero torque, brake applied"),
            (request::PLANNED_STOP, _) => format!("planned stop at cycle {k}: zero torque, brake applied"),
            _ => String::new(),
        };
        let mut r = self.figures(answer.code, &message);
        r.cycle = k;
        r
    }
}

/// On the loop, at a cycle boundary: applies a request that changes the drive; answers with a code
/// and the cycle (no words: the desk adds them).
pub fn apply(req: &BridgeRequest, monitor: &mut DeadlineMonitor, k: u64) -> BridgeResponse {
    let status = match req.kind {
        request::RESUME => match monitor.resume() {
            Ok(()) => code::OK,
            Err(_) => code::REFUSED,
        },
        request::STOP => {
            monitor.trip(k, StopCause::Operator);
            code::OK
        }
        request::PLANNED_STOP => {
            monitor.trip(k, StopCause::Planned);
            code::OK
        }
        _ => code::UNKNOWN_REQUEST,
    };
    let mut r = BridgeResponse::new(status, "");
    r.cycle = k;
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use ftc_shared::monitor::deadline::{Policy, Recovery};

    fn req(kind: u32) -> BridgeRequest {
        BridgeRequest { kind, _reserved: 0 }
    }

    #[test]
    fn status_comes_from_the_samples_and_commands_from_the_loop() {
        let (mut desk, mut feed) = desk(100, 500.0);
        let before = desk.answer_here(&req(request::STATUS)).unwrap();
        assert_eq!(before.state, drive_state::STARTING, "no cycle yet: not running");
        let mut m = DeadlineMonitor::new(Policy { max_hold_cycles: 2, recovery: Recovery::Manual });
        for k in 0..10 {
            m.on_deadline(k, ftc_shared::monitor::deadline::Arrival::OnTime([0.0; ftc_shared::JOINTS]));
            feed.push(Sample {
                k,
                counts: *m.counts(),
                state: m.state(),
                latency_ns: Some(100_000),
                jitter_ns: Some(1000),
                held_by: m.held_by(k),
                clamped_cycles: 0,
            });
        }
        let s = desk.answer_here(&req(request::STATUS)).unwrap();
        assert_eq!((s.cycle, s.on_time, s.state), (9, 10, drive_state::RUNNING));
        assert!((s.latency_p50_us - 100.0).abs() < 0.1, "{}", s.latency_p50_us);
        assert!(desk.answer_here(&req(request::STOP)).is_none(), "a stop goes to the loop");
        let loop_answer = apply(&req(request::STOP), &mut m, 10);
        feed.push(Sample {
            k: 10,
            counts: *m.counts(),
            state: m.state(),
            latency_ns: None,
            jitter_ns: None,
            held_by: None,
            clamped_cycles: 0,
        });
        let r = desk.finish(&req(request::STOP), loop_answer);
        assert_eq!((r.code, r.state), (code::OK, drive_state::SAFE_STOP));
        assert_eq!(r.message(), "operator stop at cycle 10: zero torque, brake applied");
        let refused = desk.finish(
            &req(request::RESUME),
            apply(
                &req(request::RESUME),
                &mut DeadlineMonitor::new(Policy { max_hold_cycles: 2, recovery: Recovery::Manual }),
                11,
            ),
        );
        assert_eq!(refused.code, code::REFUSED);
        assert_eq!(desk.answer_here(&req(99)).unwrap().code, code::UNKNOWN_REQUEST);
    }

    #[test]
    fn the_live_snapshot_has_buckets_recent_figures_stops_by_cause_and_the_floor() {
        use ftc_shared::monitor::deadline::Arrival;
        let (mut desk, mut feed) = desk(10_000, 500.0);
        let before = desk.answer_here(&req(request::STATUS)).unwrap();
        assert!(before.floor_miss_ratio.is_nan(), "no floor timed yet");
        feed.floor(12.5, 0.001);
        let mut m =
            DeadlineMonitor::new(Policy { max_hold_cycles: 0, recovery: Recovery::Auto { good_cycles: 1 } });
        // 400 µs answers for 2 s (1000 cycles), then 40 µs ones; misses at 3000 and 3100.
        for k in 0..5000u64 {
            let missed = k == 3000 || k == 3100;
            m.on_deadline(
                k,
                if missed { Arrival::NotYet } else { Arrival::OnTime([0.0; ftc_shared::JOINTS]) },
            );
            let latency_ns = (!missed).then_some(if k < 1000 { 400_000 } else { 40_000 });
            feed.push(Sample {
                k,
                counts: *m.counts(),
                state: m.state(),
                latency_ns,
                jitter_ns: Some(1000),
                held_by: None,
                clamped_cycles: k / 100,
            });
            if k % 1000 == 0 {
                desk.tick();
            }
        }
        let s = desk.answer_here(&req(request::STATUS)).unwrap();
        assert_eq!(s.latency_count, 4998);
        assert_eq!(s.latency_le[..4], [0, 3998, 3998, 3998], "≤ 20, ≤ 50, ≤ 100, ≤ 200 µs");
        assert_eq!(s.latency_le[4], 4998, "≤ 500 µs: all");
        assert!((s.latency_sum_us - (3998.0 * 40.0 + 1000.0 * 400.0)).abs() < 600.0, "{}", s.latency_sum_us);
        assert!((s.latency_max_us - 400.0).abs() < 1.0, "since the start: {}", s.latency_max_us);
        assert!(
            (s.recent_latency_max_us - 40.0).abs() < 0.1,
            "the last seconds: {}",
            s.recent_latency_max_us
        );
        assert_eq!(s.stops_by_cause[StopCause::Missed { first: 0 }.index()], 2);
        assert_eq!((s.recent_stop_cycle, s.recent_stop_cause), ([3100, 3000, 0, 0], [1, 1, 0, 0]));
        assert_eq!((s.floor_wake_jitter_p99_us, s.floor_miss_ratio, s.clamped_cycles), (12.5, 0.001, 49));
        // 400 µs answers once more, then none for 10 s, then one 40 µs answer: the last seconds
        // hold that one only.
        let mut push = |k: u64, latency_ns: Option<u64>| {
            feed.push(Sample {
                k,
                counts: *m.counts(),
                state: m.state(),
                latency_ns,
                jitter_ns: None,
                held_by: None,
                clamped_cycles: 49,
            })
        };
        push(5000, Some(400_000));
        push(10_000, Some(40_000));
        let s = desk.answer_here(&req(request::STATUS)).unwrap();
        assert!((s.recent_latency_max_us - 40.0).abs() < 0.1, "after a pause: {}", s.recent_latency_max_us);
    }
}
