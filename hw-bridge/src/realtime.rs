//! The bridge on the wall clock, like the FPGA's timed loop: cycle k starts at t0 + k·T
//! (absolute deadlines, so the loop never drifts). At each tick it latches the encoders from the
//! plant's state at t_k (which the plant publishes before the tick), publishes `EncoderFrame{k}`,
//! waits for `TorqueFrame{k}` until t_k + deadline, and lets the deadline monitor decide: apply,
//! hold, or safe stop. When the bridge itself wakes more than a period late it skips those periods
//! and keeps phase. A stall of the machine (the bridge woke after a deadline, the latched state is
//! older than the tick, the plant caught up) is recorded in `deadline.stalls` and flags the cycles
//! of its settling window; the trips that count time count ticks the bridge ran, not wall time.
//!
//! Statistics are recorded into fixed-size histograms after the drive frame is out; a separate
//! thread prints a summary line every few seconds from atomic counters, and the relay thread
//! answers `ftcctl status` and `report` from samples the cycle hands it (`desk`).

use crate::deadline_monitor::{Action, Arrival, DeadlineMonitor, MonitorState, Policy, Recovery, StopCause};
use crate::desk::{self, Sample};
use crate::error::BridgeError;
use crate::ports::{drive_frame, Ports};
use ftc_shared::config::control::LawName;
use ftc_shared::config::{RecoveryMode, RigConfig};
use ftc_shared::ipc::frames::{plant_flags, status, EncoderFrame, PlantFrame, TorqueFrame};
use ftc_shared::model::dynamics::VecN;
use ftc_shared::model::trajectory::{Rejoin, Trajectory};
use ftc_shared::monitor::stats::{ControllerFigures, DeadlineReport, Durations, SafeStopEvent, StallReport};
use ftc_shared::platform::clock::monotonic_ns;
use ftc_shared::platform::realtime as rt;
use ftc_shared::service::process::{announce_ready, start, Role, Started, StopFlag};
use ftc_shared::JOINTS;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Counters the summary thread reads.
#[derive(Debug, Default)]
struct Live {
    cycles: AtomicU64,
    on_time: AtomicU64,
    late_or_missed: AtomicU64,
    safe_stops: AtomicU64,
    max_latency_ns: AtomicU64,
    last_stop_cycle: AtomicU64,
    done: AtomicBool,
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
            first_missed: match self.cause {
                StopCause::Missed { first } => Some(first),
                _ => None,
            },
            recovered_at: self.recovered_at,
        }
    }
}

/// Logs the counters every `every` from an ordinary thread (not SCHED_FIFO, not on the loop's CPU).
fn summary_thread(live: Arc<Live>, every: Duration) -> std::io::Result<std::thread::JoinHandle<()>> {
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

/// Times a bare loop of the same period and scheduling: the machine's own floor.
fn floor(cycles: u32, period_ns: u64, deadline_ns: u64, spin_ns: u64) -> (Durations, f64) {
    let mut jitter = Durations::new();
    let mut late = 0u64;
    let t0 = monotonic_ns() + period_ns;
    for i in 0..u64::from(cycles) {
        let target = t0 + i * period_ns;
        let woke = rt::sleep_until(target, spin_ns);
        jitter.record(woke - target);
        late += u64::from(woke - target > deadline_ns);
    }
    let share = if cycles == 0 { 0.0 } else { late as f64 / f64::from(cycles) };
    (jitter, share)
}

/// The trips of DESIGN.md ("Safe stop, trips and resume"): following error against the
/// (rejoined) reference, URDF position limits, URDF velocity limits.
struct Trips<'a> {
    chain: &'a ftc_shared::model::robot::Chain<JOINTS>,
    safety: &'a ftc_shared::config::SafetySection,
    trajectory: &'a Trajectory<JOINTS>,
    rejoin: Option<&'a Rejoin<JOINTS>>,
}

impl Trips<'_> {
    /// The trip at cycle k (time `t`) with the measured `q`, if any; the velocity is the encoder's
    /// over the ticks since the previous measurement (Δk·T: periods skipped in a stall count).
    fn check(
        &self,
        t: f64,
        q: &VecN<JOINTS>,
        q_prev: Option<(u64, VecN<JOINTS>)>,
        k: u64,
        period_ns: u64,
    ) -> Option<StopCause> {
        let d = self.trajectory.at(t);
        let reference = self.rejoin.map_or(d, |r| r.apply(&d, t));
        for (i, b) in self.chain.bodies.iter().enumerate() {
            let joint = i + 1;
            if (reference.q[i] - q[i]).abs() > self.safety.following_error_rad {
                return Some(StopCause::FollowingError { joint });
            }
            // A joint outside its range trips unless it is moving back into it: after a recovery
            // the controller must be able to bring it back, or auto recovery would trip forever.
            let (above, below) = (q[i] > b.limits.upper_rad, q[i] < b.limits.lower_rad);
            let outward = q_prev.is_none_or(|(_, qp)| (above && q[i] > qp[i]) || (below && q[i] < qp[i]));
            if self.safety.joint_limits && (above || below) && outward {
                return Some(StopCause::JointLimit { joint });
            }
            if let (true, Some((k_prev, qp))) = (self.safety.velocity_limits, q_prev) {
                let dt = (k - k_prev) as f64 * period_ns as f64 / 1e9;
                if dt > 0.0 && ((q[i] - qp[i]) / dt).abs() > b.limits.velocity_rad_s {
                    return Some(StopCause::VelocityLimit { joint });
                }
            }
        }
        None
    }
}

/// Round trips through the controller before the clock starts, so the first timed cycles do not
/// pay for iceoryx2's lazy mapping of shared memory or cold caches.
fn warm_up(
    encoder_out: &ftc_shared::ipc::stream::Outlet<EncoderFrame>,
    torque_in: &ftc_shared::ipc::stream::Inlet<TorqueFrame>,
    stop: &StopFlag,
) -> Result<(), BridgeError> {
    const ROUND_TRIPS: u64 = 50;
    for i in 0..ROUND_TRIPS {
        let frame = EncoderFrame {
            k: 0,
            t_latch_ns: monotonic_ns(),
            applied_nm: [0.0; JOINTS],
            counts: [0; JOINTS],
            status: status::WARMUP,
        };
        encoder_out.send(frame)?;
        let start = std::time::Instant::now();
        loop {
            if stop.is_set() {
                return Err(BridgeError::Stopped { cycle: 0 });
            }
            if torque_in.recv_timeout(Duration::from_millis(100), Duration::ZERO)?.is_some() {
                break;
            }
            if start.elapsed() > Duration::from_secs(10) {
                return Err(BridgeError::PeerTimeout { peer: "controller-svc", cycle: i, waited_s: 10 });
            }
        }
    }
    Ok(())
}

/// Safe stops recorded one by one in the report (all are counted).
const MAX_RECORDED_STOPS: usize = 1024;

/// The plant state the bridge latches at each tick, and how fresh it is.
#[derive(Debug, Default)]
struct Latch {
    newest: Option<PlantFrame>,
    /// Consecutive ticks without a fresh plant frame (ticks the bridge ran, not wall time).
    stale_ticks: u64,
    stale_latches: u64,
    age: Durations,
    apply_delay: Durations,
}

impl Latch {
    /// Takes the plant frames that came; returns the state to latch at tick k, whether it is the
    /// state at t_k itself, and whether the plant reports a stall of its own.
    /// A state not there at the tick is waited for until `wait_until_ns` (the emulated plant
    /// catching up after a stall; a real latch never lags).
    fn at_tick(
        &mut self,
        plant_in: &ftc_shared::ipc::stream::Inlet<PlantFrame>,
        k: u64,
        t_k: f64,
        wait_until_ns: u64,
    ) -> Result<Option<(PlantFrame, bool, bool)>, BridgeError> {
        let mut came = false;
        let current = |f: &PlantFrame| f.k >= k || f.flags & plant_flags::UNCLOCKED != 0;
        let mut take = |latch: &mut Self, f: PlantFrame| {
            // Cycle k−1's torque was applied this long after its tick (stamped by the plant).
            if f.k == k && f.flags == 0 {
                latch.apply_delay.record(f.apply_delay_ns);
            }
            latch.newest = Some(f);
            came = true;
        };
        while let Some(f) = plant_in.try_recv()? {
            take(self, f);
        }
        while !self.newest.as_ref().is_some_and(current) {
            match plant_in.recv_until(wait_until_ns, Duration::from_micros(10))? {
                Some(f) => take(self, f),
                None => break,
            }
        }
        let Some(p) = self.newest else { return Ok(None) };
        let unclocked = p.flags & plant_flags::UNCLOCKED != 0;
        let fresh = came && (p.k == k || unclocked);
        if fresh {
            self.stale_ticks = 0;
        } else {
            self.stale_ticks += 1;
            self.stale_latches += 1;
        }
        if !unclocked {
            self.age.record(((t_k - p.t_s).max(0.0) * 1e9) as u64);
        }
        Ok(Some((p, fresh, p.flags & plant_flags::STALL != 0)))
    }
}

/// Stalls of the machine: the bridge woke a period or more late and skipped periods, or the
/// plant's state at the tick was not there (it did not run in time, or it caught up after a stall).
#[derive(Debug, Default)]
struct Stalls {
    report: StallReport,
    /// Cycles before this one are flagged `stall` (the settling window of the last stall).
    until_k: u64,
}

/// The settling window after a stall, in multiples of its length (capped by `stall_settle_s`):
/// the arm coasted on the held torque for that long, and the loop needs a few times as long.
const SETTLE_PER_STALL: u64 = 20;

impl Stalls {
    /// A stall of `stall_ns` ended before cycle k; `skipped` periods were skipped.
    fn record(&mut self, k: u64, stall_ns: u64, skipped: u64, period_ns: u64, max_settle_cycles: u64) {
        // A stall inside the settling window of the last one lengthens it: one stall.
        if k >= self.until_k {
            self.report.count += 1;
        }
        self.report.longest_ms = self.report.longest_ms.max(stall_ns as f64 / 1e6);
        self.report.skipped_periods += skipped;
        let settle = (SETTLE_PER_STALL * stall_ns).div_ceil(period_ns).min(max_settle_cycles);
        self.until_k = self.until_k.max(k + 1 + settle);
    }

    fn flags(&mut self, k: u64, monitored: bool) -> u32 {
        if k < self.until_k {
            self.report.cycles_affected += u64::from(monitored);
            status::STALL
        } else {
            0
        }
    }
}

/// Runs the config's scenario on the wall clock; returns the deadline report.
pub fn run(cfg: &RigConfig) -> Result<DeadlineReport, BridgeError> {
    let chain = cfg.chain::<JOINTS>()?;
    let (encoder, dac) = cfg.drive(&chain)?;
    let rig = &cfg.file.rig.name;
    let d = &cfg.file.deadline;
    let Started { stop, node, refused, heartbeat, .. } = start(cfg, Role::Bridge)?;
    let (bridge_desk, mut feed) = desk::desk(cfg.cycles(), cfg.file.rig.rate_hz);
    let mut requests =
        ftc_shared::ipc::bridge::relay(rig, stop.clone(), bridge_desk).map_err(BridgeError::Relay)?;
    let ports = Ports::open(&node)?;
    let Ports { encoder_out, drive_out, torque_in, plant_in } = &ports;
    announce_ready();
    ports.wait_for_peers(&stop)?;

    warm_up(encoder_out, torque_in, &stop)?;
    let period_ns = (1e9 / cfg.file.rig.rate_hz).round() as u64;
    let period_s = cfg.period_s();
    let deadline_ns = (period_ns as f64 * d.fraction).round() as u64;
    let spin_ns = u64::from(cfg.file.realtime.spin_us) * 1000;
    let settle_cycles = (d.stall_settle_s * cfg.file.rig.rate_hz).round() as u64;
    let cycles = cfg.cycles();
    let (floor_jitter, floor_miss_ratio) = floor(d.floor_cycles, period_ns, deadline_ns, spin_ns);
    tracing::info!(
        rig = %rig, cycles, rate_hz = cfg.file.rig.rate_hz, deadline_us = deadline_ns as f64 / 1e3,
        floor_p99_us = floor_jitter.percentiles_us().p99, floor_miss_ratio,
        "hw-bridge: realtime run starts"
    );

    let recovery = match d.recovery {
        RecoveryMode::Manual => Recovery::Manual,
        RecoveryMode::Auto => Recovery::Auto { good_cycles: d.auto_good_cycles },
    };
    let mut monitor = DeadlineMonitor::new(Policy { max_hold_cycles: d.max_hold_cycles, recovery });
    let (mut latency, mut jitter, mut compute) = (Durations::new(), Durations::new(), Durations::new());
    let mut per_law: [LawStats; 3] = Default::default();
    // Room for the first safe stops, allocated here, not on the cycle; later ones are counted only.
    let mut events: Vec<StopRecord> = Vec::with_capacity(MAX_RECORDED_STOPS);
    let live = Arc::new(Live::default());
    let summary = summary_thread(Arc::clone(&live), Duration::from_secs(5)).map_err(BridgeError::Relay)?;

    let trajectory = cfg.trajectory::<JOINTS>()?;
    let rejoin_s = cfg.control_params::<JOINTS>().map_or(2.0, |p| p.rejoin_s);
    let safety = &cfg.file.safety;
    let mut rejoin: Option<Rejoin<JOINTS>> = None;
    let mut q_prev: Option<(u64, VecN<JOINTS>)> = None;
    let mut latch = Latch::default();
    let mut stalls = Stalls::default();
    let (mut applied_prev, mut status_prev, mut clamped_cycles) = ([0.0; JOINTS], 0u32, 0u64);
    let (mut armed, mut startup_cycles) = (false, 0u64);
    let mut stopped_before = false;
    let mut law_prev = cfg.control_params::<JOINTS>().map_or(LawName::Baseline, |p| p.active).id() as usize;
    let t0 = monotonic_ns() + 2 * period_ns;
    let mut k = 0u64;
    while k < cycles && !stop.is_set() {
        heartbeat.beat(k);
        let mut target = t0 + k * period_ns;
        let mut woke = rt::sleep_until(target, spin_ns);
        let late_ns = woke - target;
        if late_ns >= period_ns {
            let skipped = late_ns / period_ns;
            monitor.on_overrun(skipped);
            k += skipped;
            if k >= cycles {
                break;
            }
            target = t0 + k * period_ns;
            woke = woke.max(target);
            stalls.record(k, late_ns, skipped, period_ns, settle_cycles);
        }
        jitter.record(woke - target);
        let stops_before = monitor.counts().safe_stops;
        // The drive was in safe stop in the cycle before (a resume answered after it acts here).
        let stopped_at_tick = stopped_before;
        // Answers that came after the last deadline, before this tick: late, or stale.
        let mut prev_late = false;
        while let Some(f) = torque_in.try_recv()? {
            let late_before = monitor.counts().late;
            monitor.on_old_frame(f.k, k);
            if monitor.counts().late > late_before {
                // The law's figures too: that cycle was late, not missed.
                let figures = &mut per_law[(f.controller_id as usize).min(2)].figures;
                figures.missed = figures.missed.saturating_sub(1);
                figures.late += 1;
                prev_late = true;
            }
        }
        let t_k = k as f64 * period_s;
        let Some((p, fresh, plant_stalled)) = latch.at_tick(plant_in, k, t_k, target + deadline_ns / 2)?
        else {
            return Err(BridgeError::PeerTimeout { peer: "plant-sim", cycle: k, waited_s: 0 });
        };
        if !fresh || plant_stalled {
            // The plant did not run in time: its state is a tick or more old (or it caught up).
            let age_ns = (((t_k - p.t_s) * 1e9) as u64).max(period_ns);
            stalls.record(k, age_ns, 0, period_ns, settle_cycles);
        }
        if p.fault != 0 {
            monitor.trip(k, StopCause::PlantFault);
        }
        // No fresh plant state for this many ticks: the plant is lost (dead or hung).
        if latch.stale_ticks >= u64::from(d.plant_lost_cycles) {
            monitor.trip(k, StopCause::PlantLost);
        }
        let t_latch_ns = monotonic_ns();
        let counts = encoder.latch(&VecN::from(p.q));
        // Trips, on what the drive measures: the encoder angle.
        let q = encoder.angle(&counts.map(i64::from));
        let stopped = matches!(monitor.state(), MonitorState::SafeStop { .. });
        if stopped || rejoin.is_none() {
            // The controller rejoins from here when the drive comes back (shared::trajectory).
            rejoin = Some(Rejoin::start(&trajectory, t_k, &q, &VecN::zeros(), rejoin_s));
        }
        // Trips judge the arm's state, not the emulation's lag: only a state of this tick, and the
        // velocity over the ticks between the states themselves.
        if !stopped && armed && fresh {
            let trips = Trips { chain: &chain, safety, trajectory: &trajectory, rejoin: rejoin.as_ref() };
            if let Some(trip) = trips.check(t_k, &q, q_prev, k, period_ns) {
                monitor.trip(k, trip);
            }
        }
        if fresh {
            q_prev = Some((k, q));
        }
        let stale = if fresh { 0 } else { status::STALE_STATE };
        encoder_out.send(EncoderFrame {
            k,
            t_latch_ns,
            applied_nm: applied_prev,
            counts,
            status: status_prev | stale,
        })?;

        let deadline_abs = target + deadline_ns;
        let mut answer: Option<TorqueFrame> = None;
        while let Some(f) = torque_in.recv_until(deadline_abs, Duration::from_micros(10))? {
            if f.k == k {
                answer = Some(f);
                break;
            }
            monitor.on_stale_frame();
        }
        let t_answer = monotonic_ns();
        let arrival = match &answer {
            Some(f) => Arrival::OnTime { finite: f.tau_nm.iter().all(|t| t.is_finite()) },
            None => Arrival::NotYet,
        };
        // The drive arms on the controller's first answer; until then the brake stays on and the
        // cycle is a start-up cycle, not a miss.
        armed |= answer.is_some();
        if !armed {
            startup_cycles += 1;
        }
        let action = if armed { monitor.on_deadline(k, arrival) } else { Action::SafeStop };
        let (tau, brake) = match (action, &answer) {
            (Action::Apply, Some(f)) => (VecN::from(f.tau_nm), false),
            (Action::Apply, None) | (Action::Hold, _) => (VecN::from(applied_prev), false),
            (Action::SafeStop, _) => (VecN::zeros(), true),
        };
        let dac_out = dac.write(&tau);
        let mut extra = stalls.flags(k, armed);
        if action == Action::Hold {
            extra |= status::HOLD;
        }
        if answer.is_none() && armed {
            extra |= status::UNANSWERED;
        }
        if prev_late {
            extra |= status::PREV_LATE;
        }
        let frame = drive_frame(k, target, period_s, &dac_out, brake, extra);
        let (st, clamped) = (frame.status, frame.clamped);
        drive_out.send(frame)?;

        // Book-keeping, after the drive frame is out. Operator requests first (off the tick →
        // latch → encoder path); a stop or resume acts from the next tick.
        requests.poll(|req| desk::apply(req, &mut monitor, k));
        clamped_cycles += u64::from(clamped != 0);
        let law = answer.map_or(law_prev, |f| (f.controller_id as usize).min(2));
        let stats = &mut per_law[law];
        stats.figures.cycles += u64::from(armed);
        if let Some(f) = &answer {
            let l = t_answer.saturating_sub(f.t_latch_ns);
            latency.record(l);
            compute.record(f.compute_ns);
            stats.latency.record(l);
            stats.compute.record(f.compute_ns);
            stats.figures.on_time += 1;
            live.max_latency_ns.fetch_max(l, Ordering::Relaxed);
        } else if armed {
            stats.figures.missed += 1;
        }
        let latency_ns = answer.map(|f| t_answer.saturating_sub(f.t_latch_ns));
        let sample = Sample {
            k,
            counts: *monitor.counts(),
            state: monitor.state(),
            latency_ns,
            jitter_ns: Some(woke - target),
        };
        feed.push(sample);
        // Copy records into preallocated room; they are formatted and logged off the cycle.
        if monitor.counts().safe_stops > stops_before && events.len() < events.capacity() {
            if let MonitorState::SafeStop { cause, .. } = monitor.state() {
                events.push(StopRecord { cycle: k, cause, recovered_at: None });
                live.last_stop_cycle.store(k, Ordering::Relaxed);
            }
        }
        if stopped_at_tick && action != Action::SafeStop {
            if let Some(e) = events.last_mut().filter(|e| e.recovered_at.is_none()) {
                e.recovered_at = Some(k);
            }
        }
        let c = monitor.counts();
        live.cycles.store(c.cycles, Ordering::Relaxed);
        live.on_time.store(c.on_time, Ordering::Relaxed);
        live.late_or_missed.store(c.late + c.missed, Ordering::Relaxed);
        live.safe_stops.store(c.safe_stops, Ordering::Relaxed);
        // What the drive did in cycle k goes to the controller with cycle k+1's frame.
        let carried = st & (status::HOLD | status::CLAMPED | status::SAFE_STOP | status::BRAKE);
        (applied_prev, status_prev, law_prev) = (dac_out.applied_nm.into(), carried, law);
        stopped_before = action == Action::SafeStop;
        k += 1;
    }
    // The run is over or a signal came: the drives go to the safe state first (zero torque,
    // brake), then the controller hears that the run ended.
    let safe = dac.write(&VecN::zeros());
    let end = drive_frame(k, t0 + k * period_ns, period_s, &safe, true, status::SAFE_STOP | status::END);
    drive_out.send(end)?;
    encoder_out.send(EncoderFrame {
        k,
        t_latch_ns: monotonic_ns(),
        applied_nm: applied_prev,
        counts: latch.newest.map_or([0; JOINTS], |p| encoder.latch(&VecN::from(p.q))),
        status: status_prev | status::END,
    })?;
    live.done.store(true, Ordering::Relaxed);
    let _ = summary.join();

    let c = *monitor.counts();
    let mut per_controller = std::collections::BTreeMap::new();
    for (id, s) in per_law.iter_mut().enumerate() {
        if s.figures.cycles > 0 {
            s.figures.latency_us = s.latency.percentiles_us();
            s.figures.compute_us = s.compute.percentiles_us();
            let name = LawName::from_id(id as u8).map_or("unknown", LawName::as_str);
            per_controller.insert(name.to_owned(), s.figures.clone());
        }
    }
    let mut stall_report = stalls.report;
    stall_report.stale_latches = latch.stale_latches;
    Ok(DeadlineReport {
        rate_hz: cfg.file.rig.rate_hz,
        deadline_us: deadline_ns as f64 / 1e3,
        cycles: c.cycles,
        startup_cycles,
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
        clamped_cycles,
        safe_stops: c.safe_stops,
        safe_stop_events: events.iter().map(|e| e.event(period_ns)).collect(),
        floor_cycles: u64::from(d.floor_cycles),
        floor_miss_ratio,
        latency_us: latency.percentiles_us(),
        wake_jitter_us: jitter.percentiles_us(),
        compute_us: compute.percentiles_us(),
        floor_wake_jitter_us: floor_jitter.percentiles_us(),
        per_controller,
        realtime_refused: refused,
        latency_histogram_us: latency.buckets_us(),
        stalls: stall_report,
        apply_delay_us: latch.apply_delay.percentiles_us(),
        latch_age_us: latch.age.percentiles_us(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ftc_shared::config::RigConfig;

    #[test]
    fn a_joint_outside_its_range_trips_unless_it_moves_back() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper-sim.toml");
        let cfg = RigConfig::load(&path).unwrap();
        let chain = cfg.chain::<JOINTS>().unwrap();
        let mut safety = cfg.file.safety.clone();
        (safety.following_error_rad, safety.velocity_limits) = (100.0, false);
        let traj = cfg.trajectory::<JOINTS>().unwrap();
        let upper = chain.bodies[1].limits.upper_rad;
        let q = |x: f64| VecN::<JOINTS>::new(0.0, x, 0.0);
        let trips = Trips { chain: &chain, safety: &safety, trajectory: &traj, rejoin: None };
        let trip = |now: f64, before: Option<f64>| {
            trips.check(0.0, &q(now), before.map(|b| (0, q(b))), 1, 2_000_000)
        };
        assert_eq!(
            trip(upper + 0.01, Some(upper - 0.01)),
            Some(StopCause::JointLimit { joint: 2 }),
            "leaving"
        );
        assert_eq!(
            trip(upper + 0.02, Some(upper + 0.01)),
            Some(StopCause::JointLimit { joint: 2 }),
            "going on out"
        );
        assert_eq!(trip(upper + 0.01, Some(upper + 0.02)), None, "coming back");
        assert_eq!(trip(upper + 0.01, Some(upper + 0.01)), None, "at rest outside, as after a recovery");
        assert_eq!(trip(upper + 0.01, None), Some(StopCause::JointLimit { joint: 2 }), "no history: trip");
        assert_eq!(trip(upper - 0.01, Some(upper + 0.01)), None);
    }
}
