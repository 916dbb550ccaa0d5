//! The controller's own view of its timing in real time, to tell the machine from ourselves when
//! the bridge reports a late or missing answer: how late its wake-ups before a due frame came,
//! how long after the latch it saw each frame, and, for every cycle it saw late, why. The kernel
//! counts the time a thread was runnable but kept off its CPU by another task (`run_delay` in
//! `/proc/thread-self/schedstat`): a late wait with little of it is the machine (the hypervisor
//! did not run the vCPU; the guest cannot see that time), one mostly spent waiting on the
//! runqueue is ours (starvation, priorities, pinning). A frame it was not waiting for (behind,
//! or blocked on the event after a gap) is counted apart.
//! Kept in fixed-size histograms and a preallocated list: nothing allocates on the cycle.

use ftc_shared::monitor::stats::{Durations, Percentiles};
use serde::{Deserialize, Serialize};

/// How many late cycles are listed one by one (all are counted).
const LISTED: usize = 256;

/// Why the controller saw a frame late.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LateCause {
    /// It waited for the frame and was not kept off its CPU by another task for most of the
    /// lateness: the machine did not run it (a vCPU stall).
    Machine,
    /// It spent most of the lateness runnable on the runqueue while another task ran: ours.
    Starved,
    /// It had no wake-up for this frame: it was behind (still busy with an earlier one) or
    /// blocked on the event (a gap in the frames, a new clock).
    NotWaiting,
}

/// One cycle seen late.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct LateCycle {
    pub k: u64,
    pub cause: LateCause,
    /// Frame latched → seen by the controller, µs.
    pub seen_after_latch_us: f64,
    /// Its wake-up before this frame came this late, µs (0 without one).
    pub wake_late_us: f64,
    /// Runnable but off its CPU between going to sleep and seeing the frame, µs.
    pub run_delay_us: f64,
    /// When the frame was due by the frames before, after its latch, µs (negative: due before).
    pub due_after_latch_us: f64,
    pub compute_us: f64,
}

/// A wake-up before a due frame: when it was asked for and when it came, when the frame was due,
/// and the thread's run delay before it slept.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Wake {
    pub target_ns: u64,
    pub woke_ns: u64,
    pub due_ns: u64,
    pub run_delay_ns: u64,
}

/// The calling thread's `run_delay` (ns runnable but not running, since it started), read from
/// a file opened once; no allocation per read.
#[derive(Debug)]
pub struct RunDelay(Option<std::fs::File>);

impl RunDelay {
    /// Opens `/proc/thread-self/schedstat` of the calling thread (`None` inside if the kernel has none).
    pub fn of_this_thread() -> Self {
        RunDelay(std::fs::File::open("/proc/thread-self/schedstat").ok())
    }

    /// The second of "exec_runtime run_delay timeslices".
    pub fn now_ns(&self) -> Option<u64> {
        use std::os::unix::fs::FileExt;
        let mut buf = [0u8; 96];
        let n = self.0.as_ref()?.read_at(&mut buf, 0).ok()?;
        let mut fields = buf[..n].split(|b| b.is_ascii_whitespace()).filter(|f| !f.is_empty());
        let field = fields.nth(1)?;
        field.iter().try_fold(0u64, |acc, b| {
            b.is_ascii_digit().then(|| acc.saturating_mul(10).saturating_add(u64::from(b - b'0')))
        })
    }
}

/// The books.
#[derive(Debug)]
pub struct Lateness {
    /// A frame seen this long after its latch is late.
    late_after_ns: u64,
    wake_late: Durations,
    seen_after_latch: Durations,
    by_cause: [u64; 3],
    listed: Vec<LateCycle>,
}

/// What goes into `controller.json`.
#[derive(Debug, Serialize, Deserialize)]
pub struct LatenessReport {
    pub late_after_us: f64,
    pub wake_late_us: Percentiles,
    pub seen_after_latch_us: Percentiles,
    pub late_cycles: u64,
    pub machine: u64,
    pub starved: u64,
    pub not_waiting: u64,
    pub listed: Vec<LateCycle>,
}

impl LatenessReport {
    /// One sentence for `report.md`.
    pub fn summary(&self) -> String {
        let (w, s) = (&self.wake_late_us, &self.seen_after_latch_us);
        format!(
            "The controller saw {} frames {:.0} µs or more after their latch: {} the machine (late, though no other task held its CPU), {} starved (runnable while another task held its CPU), {} not waiting (behind, or blocked on the event). Its wake-ups came p50 {:.1} / p99 {:.1} / max {:.1} µs late; frames were seen p50 {:.1} / p99 {:.1} µs after the latch.",
            self.late_cycles,
            self.late_after_us,
            self.machine,
            self.starved,
            self.not_waiting,
            w.p50,
            w.p99,
            w.max,
            s.p50,
            s.p99,
        )
    }
}

impl Lateness {
    /// A frame seen `late_after_ns` or more after its latch counts as late.
    pub fn new(late_after_ns: u64) -> Self {
        Lateness {
            late_after_ns,
            wake_late: Durations::new(),
            seen_after_latch: Durations::new(),
            by_cause: [0; 3],
            listed: Vec::with_capacity(LISTED),
        }
    }

    /// Cycle k's frame, latched at `t_latch_ns`, seen at `seen_ns`; `wake` if it was waited for.
    /// `run_delay_ns` is read only when the frame was late (it costs a system call).
    pub fn record(
        &mut self,
        (k, t_latch_ns, seen_ns): (u64, u64, u64),
        wake: Option<Wake>,
        run_delay_ns: impl FnOnce() -> Option<u64>,
        compute_ns: u64,
    ) {
        if let Some(w) = wake {
            self.wake_late.record(w.woke_ns.saturating_sub(w.target_ns));
        }
        let seen = seen_ns.saturating_sub(t_latch_ns);
        self.seen_after_latch.record(seen);
        if seen < self.late_after_ns {
            return;
        }
        // Late by this much beyond when it could have seen the frame at the earliest.
        let late_ns = seen_ns.saturating_sub(wake.map_or(t_latch_ns, |w| w.due_ns.max(t_latch_ns)));
        let delayed = wake.and_then(|w| Some(run_delay_ns()?.saturating_sub(w.run_delay_ns)));
        let cause = match (wake, delayed) {
            (None, _) => LateCause::NotWaiting,
            (Some(_), Some(d)) if d >= late_ns / 2 => LateCause::Starved,
            (Some(_), _) => LateCause::Machine,
        };
        self.by_cause[cause as usize] += 1;
        if self.listed.len() < LISTED {
            self.listed.push(LateCycle {
                k,
                cause,
                seen_after_latch_us: seen as f64 / 1e3,
                wake_late_us: wake.map_or(0.0, |w| w.woke_ns.saturating_sub(w.target_ns) as f64 / 1e3),
                run_delay_us: delayed.map_or(0.0, |d| d as f64 / 1e3),
                due_after_latch_us: wake.map_or(0.0, |w| (w.due_ns as f64 - t_latch_ns as f64) / 1e3),
                compute_us: compute_ns as f64 / 1e3,
            });
        }
    }

    pub fn report(&self) -> LatenessReport {
        let [machine, starved, not_waiting] = self.by_cause;
        LatenessReport {
            late_after_us: self.late_after_ns as f64 / 1e3,
            wake_late_us: self.wake_late.percentiles_us(),
            seen_after_latch_us: self.seen_after_latch.percentiles_us(),
            late_cycles: machine + starved + not_waiting,
            machine,
            starved,
            not_waiting,
            listed: self.listed.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_late_frame_is_the_machine_unless_the_thread_waited_on_its_cpu() {
        let mut l = Lateness::new(500_000);
        let t = 1_000_000_000;
        let wake = |woke_ns| Wake { target_ns: t - 100_000, woke_ns, due_ns: t, run_delay_ns: 1_000 };
        // On time: seen 5 µs after the latch.
        l.record((1, t, t + 5_000), Some(wake(t - 90_000)), || Some(1_000), 3_000);
        // 2 ms late with 10 µs more run delay: the vCPU did not run.
        l.record((2, t, t + 2_000_000), Some(wake(t + 1_900_000)), || Some(11_000), 3_000);
        // 700 µs late, 600 µs of it runnable behind another task: starved.
        l.record((3, t, t + 700_000), Some(wake(t - 95_000)), || Some(601_000), 3_000);
        // Not waiting for it.
        l.record((4, t, t + 600_000), None, || None, 3_000);
        let r = l.report();
        assert_eq!((r.late_cycles, r.machine, r.starved, r.not_waiting), (3, 1, 1, 1));
        assert_eq!(r.listed.iter().map(|c| c.k).collect::<Vec<_>>(), [2, 3, 4]);
        assert_eq!(r.listed[0].cause, LateCause::Machine);
        assert_eq!(r.listed[1].run_delay_us, 600.0);
    }

    #[test]
    fn the_run_delay_of_this_thread_is_read() {
        let r = RunDelay::of_this_thread();
        if std::path::Path::new("/proc/thread-self/schedstat").exists() {
            assert!(r.now_ns().is_some());
        }
    }
}
