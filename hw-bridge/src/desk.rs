//! The bridge's desk: `ftc/<rig>/bridge` answered off the cycle thread. Each cycle the loop pushes
//! one `Copy` sample — its counts, the monitor's state, the cycle's latency and wake-up jitter — into
//! a wait-free ring (`rtrb`); the relay thread drains it into histograms of its own and answers
//! `status` and `report` from them, percentiles and words included. Only the requests that change
//! the drive (resume, stop, planned stop) go to the loop, which applies them at a cycle boundary
//! and answers with a code; the desk words the answer. So the cycle never formats a message or
//! computes a percentile for a client.

use ftc_shared::ipc::bridge::{code, drive_state, request, BridgeRequest, BridgeResponse};
use ftc_shared::ipc::channel::Desk;
use ftc_shared::monitor::deadline::{Counts, DeadlineMonitor, MonitorState, StopCause};
use ftc_shared::monitor::stats::Durations;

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
}

/// Samples the ring holds while the desk is away (4 s at 500 Hz).
const SAMPLES: usize = 2048;

/// The loop's end: pushes a sample per cycle (wait-free; a full ring drops it).
#[derive(Debug)]
pub struct DeskFeed(rtrb::Producer<Sample>);

impl DeskFeed {
    pub fn push(&mut self, sample: Sample) {
        let _ = self.0.push(sample);
    }
}

/// The relay thread's end.
#[derive(Debug)]
pub struct BridgeDesk {
    samples: rtrb::Consumer<Sample>,
    latency: Durations,
    jitter: Durations,
    last: Option<Sample>,
    cycles_total: u64,
    rate_hz: f64,
}

/// A desk and its feed, for a run of `cycles_total` cycles at `rate_hz`.
pub fn desk(cycles_total: u64, rate_hz: f64) -> (BridgeDesk, DeskFeed) {
    let (tx, rx) = rtrb::RingBuffer::new(SAMPLES);
    let desk = BridgeDesk {
        samples: rx,
        latency: Durations::new(),
        jitter: Durations::new(),
        last: None,
        cycles_total,
        rate_hz,
    };
    (desk, DeskFeed(tx))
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
}
