//! The bridge's books, kept after each cycle's drive frame is out: latency, jitter and compute
//! histograms overall and per law (fixed memory, no allocation), the first safe stops in
//! preallocated room, the counters the summary thread logs every few seconds, and the deadline
//! report assembled at the end.

use crate::latch::{Latch, Stalls};
use ftc_shared::config::control::{LawName, PerLaw};
use ftc_shared::ipc::frames::TorqueFrame;
use ftc_shared::monitor::deadline::{Action, Counts, StopCause};
use ftc_shared::monitor::stats::{ControllerFigures, DeadlineReport, Durations, SafeStopEvent};
use ftc_shared::platform::realtime as rt;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Safe stops recorded one by one in the report (all are counted).
const MAX_RECORDED_STOPS: usize = 1024;

/// Counters the summary thread reads.
#[derive(Debug, Default)]
pub struct Live {
    pub cycles: AtomicU64,
    pub on_time: AtomicU64,
    pub late_or_missed: AtomicU64,
    pub safe_stops: AtomicU64,
    pub max_latency_ns: AtomicU64,
    pub last_stop_cycle: AtomicU64,
    pub done: AtomicBool,
}

/// A safe stop as the cycle records it: `Copy`, no allocation.
#[derive(Clone, Copy, Debug)]
struct StopRecord {
    cycle: u64,
    cause: StopCause,
    recovered_at: Option<u64>,
}

impl StopRecord {
    fn event(&self, period_ns: u64) -> SafeStopEvent {
        SafeStopEvent {
            cycle: self.cycle,
            t: self.cycle as f64 * period_ns as f64 / 1e9,
            cause: self.cause.to_string(),
            code: self.cause.code().to_owned(),
            first_missed: match self.cause {
                StopCause::Missed { first } => Some(first),
                _ => None,
            },
            recovered_at: self.recovered_at,
        }
    }
}

/// Logs the counters every `every` from an ordinary thread (not SCHED_FIFO, not on the loop's CPU).
pub fn summary_thread(live: Arc<Live>, every: Duration) -> std::io::Result<std::thread::JoinHandle<()>> {
    rt::spawn_helper("summary", move || {
        let (mut waited, mut stops) = (Duration::ZERO, 0);
        while !live.done.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(100));
            waited += Duration::from_millis(100);
            let now = live.safe_stops.load(Ordering::Relaxed);
            if now > stops {
                stops = now;
                tracing::warn!(
                    safe_stops = now,
                    cycle = live.last_stop_cycle.load(Ordering::Relaxed),
                    "hw-bridge: safe stop"
                );
            }
            if waited >= every {
                waited = Duration::ZERO;
                tracing::info!(
                    cycles = live.cycles.load(Ordering::Relaxed),
                    on_time = live.on_time.load(Ordering::Relaxed),
                    late_or_missed = live.late_or_missed.load(Ordering::Relaxed),
                    safe_stops = live.safe_stops.load(Ordering::Relaxed),
                    max_latency_us = live.max_latency_ns.swap(0, Ordering::Relaxed) as f64 / 1e3,
                    "hw-bridge"
                );
            }
        }
    })
}

/// Per-law statistics (the torque frame says which law produced it).
#[derive(Debug, Default)]
struct LawStats {
    figures: ControllerFigures,
    latency: Durations,
    compute: Durations,
}

/// Everything the bridge counts and times.
#[derive(Debug)]
pub struct Books {
    latency: Durations,
    jitter: Durations,
    compute: Durations,
    per_law: PerLaw<LawStats>,
    events: Vec<StopRecord>,
    /// Every stop opened, by `StopCause::index` (a fixed array: no allocation on the cycle).
    stops_by_code: [u64; StopCause::CODES.len()],
    clamped_cycles: u64,
    pub live: Arc<Live>,
}

impl Default for Books {
    fn default() -> Self {
        Books {
            latency: Durations::new(),
            jitter: Durations::new(),
            compute: Durations::new(),
            per_law: Default::default(),
            // Room for the first safe stops, allocated here, not on the cycle.
            events: Vec::with_capacity(MAX_RECORDED_STOPS),
            stops_by_code: [0; StopCause::CODES.len()],
            clamped_cycles: 0,
            live: Arc::new(Live::default()),
        }
    }
}

/// One cycle as the books take it.
#[derive(Clone, Copy, Debug)]
pub struct CycleRecord<'a> {
    pub k: u64,
    pub jitter_ns: u64,
    pub answer: Option<&'a TorqueFrame>,
    /// When the answer was taken.
    pub t_answer_ns: u64,
    pub law: LawName,
    pub armed: bool,
    pub action: Action,
    /// The stop this cycle opened (a trip or the deadline's decision).
    pub opened: Option<StopCause>,
    /// The drive was in safe stop the cycle before.
    pub was_stopped: bool,
    pub clamped: bool,
}

impl Books {
    /// The previous cycle's answer came late (after its deadline): its law's figures say so.
    pub fn late_answer(&mut self, law: LawName) {
        let f = &mut self.per_law[law].figures;
        f.missed = f.missed.saturating_sub(1);
        f.late += 1;
    }

    /// Cycles so far in which the DAC clamped a joint's torque.
    pub fn clamped_cycles(&self) -> u64 {
        self.clamped_cycles
    }

    /// Books one cycle (no allocation: records go into preallocated room).
    pub fn record(&mut self, c: &CycleRecord<'_>, counts: &Counts) {
        self.jitter.record(c.jitter_ns);
        self.clamped_cycles += u64::from(c.clamped);
        let stats = &mut self.per_law[c.law];
        stats.figures.cycles += u64::from(c.armed);
        if let Some(f) = c.answer {
            let l = c.t_answer_ns.saturating_sub(f.t_latch_ns);
            self.latency.record(l);
            self.compute.record(f.compute_ns);
            stats.latency.record(l);
            stats.compute.record(f.compute_ns);
            stats.figures.on_time += 1;
            self.live.max_latency_ns.fetch_max(l, Ordering::Relaxed);
        } else if c.armed {
            stats.figures.missed += 1;
        }
        if let Some(cause) = c.opened {
            self.stops_by_code[cause.index()] += 1;
        }
        if let Some(cause) = c.opened.filter(|_| self.events.len() < self.events.capacity()) {
            self.events.push(StopRecord { cycle: c.k, cause, recovered_at: None });
            self.live.last_stop_cycle.store(c.k, Ordering::Relaxed);
        }
        if c.was_stopped && !c.action.is_safe_stop() {
            if let Some(e) = self.events.last_mut().filter(|e| e.recovered_at.is_none()) {
                e.recovered_at = Some(c.k);
            }
        }
        let live = &self.live;
        live.cycles.store(counts.cycles, Ordering::Relaxed);
        live.on_time.store(counts.on_time, Ordering::Relaxed);
        live.late_or_missed.store(counts.late + counts.missed, Ordering::Relaxed);
        live.safe_stops.store(counts.safe_stops, Ordering::Relaxed);
    }

    /// The deadline report of the run.
    pub fn report(self, run: ReportInputs<'_>) -> DeadlineReport {
        let c = run.counts;
        let mut per_controller = std::collections::BTreeMap::new();
        for (law, s) in self.per_law.iter() {
            if s.figures.cycles > 0 {
                let mut figures = s.figures.clone();
                figures.latency_us = s.latency.percentiles_us();
                figures.compute_us = s.compute.percentiles_us();
                per_controller.insert(law.as_str().to_owned(), figures);
            }
        }
        let mut stalls = run.stalls.report.clone();
        stalls.stale_latches = run.latch.stale_latches;
        DeadlineReport {
            rate_hz: run.rate_hz,
            deadline_us: run.deadline_ns as f64 / 1e3,
            cycles: c.cycles,
            startup_cycles: c.startup,
            on_time: c.on_time,
            late: c.late,
            missed: c.missed,
            miss_ratio: c.miss_ratio(),
            longest_miss_streak: c.longest_miss_streak,
            overruns: c.overruns,
            hold_cycles: c.hold_cycles,
            stale_discarded: c.stale_discarded,
            planned_idle_cycles: c.planned_idle,
            non_finite: c.non_finite,
            clamped_cycles: self.clamped_cycles,
            safe_stops: c.safe_stops,
            safe_stops_by_code: StopCause::CODES
                .iter()
                .zip(self.stops_by_code)
                .filter(|(_, n)| *n > 0)
                .map(|(code, n)| ((*code).to_owned(), n))
                .collect(),
            safe_stop_events: self.events.iter().map(|e| e.event(run.period_ns)).collect(),
            floor_cycles: run.floor_cycles,
            floor_miss_ratio: run.floor_miss_ratio,
            latency_us: self.latency.percentiles_us(),
            wake_jitter_us: self.jitter.percentiles_us(),
            compute_us: self.compute.percentiles_us(),
            floor_wake_jitter_us: run.floor_jitter.percentiles_us(),
            per_controller,
            realtime_refused: run.refused,
            latency_histogram_us: self.latency.buckets_us(),
            stalls,
            apply_delay_us: run.latch.apply_delay.percentiles_us(),
            latch_age_us: run.latch.age.percentiles_us(),
            cpu: ftc_shared::platform::cpu::used(),
        }
    }
}

/// What the report needs beyond the books.
#[derive(Debug)]
pub struct ReportInputs<'a> {
    pub counts: Counts,
    pub rate_hz: f64,
    pub period_ns: u64,
    pub deadline_ns: u64,
    pub floor_cycles: u64,
    pub floor_miss_ratio: f64,
    pub floor_jitter: &'a Durations,
    pub refused: Vec<String>,
    pub latch: &'a Latch,
    pub stalls: &'a Stalls,
}
