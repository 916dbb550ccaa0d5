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

use crate::books::{summary_thread, Books, CycleRecord, ReportInputs};
use crate::desk::{self, DeskFeed, Sample};
use crate::error::BridgeError;
use crate::fpga::RealtimeFpga;
use crate::latch::Stalls;
use crate::ports::Ports;
use ftc_shared::config::control::LawName;
use ftc_shared::config::{RecoveryMode, RigConfig};
use ftc_shared::drive::{Drive, DriveCommand, DriveTick, DriveWrite, Latched};
use ftc_shared::emulation::drive::Encoder;
use ftc_shared::ipc::frames::{status, EncoderFrame, TorqueFrame};
use ftc_shared::model::dynamics::VecN;
use ftc_shared::model::robot::Chain;
use ftc_shared::model::trajectory::{Rejoin, Trajectory};
use ftc_shared::monitor::deadline::{
    Action, Arrival, DeadlineMonitor, MonitorState, OldFrame, Policy, Recovery, StopCause, Torque,
};
use ftc_shared::monitor::stats::{DeadlineReport, Durations};
use ftc_shared::monitor::trips::{TripLimits, Trips};
use ftc_shared::platform::clock::monotonic_ns;
use ftc_shared::platform::realtime as rt;
use ftc_shared::service::notify::Heartbeat;
use ftc_shared::service::process::{announce_ready, start, Role, Started, StopFlag};
use ftc_shared::JOINTS;
use std::sync::Arc;
use std::time::Duration;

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

/// Round trips through the controller before the clock starts, so the first timed cycles do not
/// pay for iceoryx2's lazy mapping of shared memory or cold caches. A round trip with no answer
/// for [`WARM_UP_RESEND`] sends its frame again: a remote cycle over UDP (`ftcctl gateway
/// --cycle-udp`) may lose a datagram, and one lost frame must not end the run. The controller
/// answers each copy; the copies' answers are warm-up answers, never applied (`await_torque`).
fn warm_up(ports: &Ports, stop: &StopFlag) -> Result<(), BridgeError> {
    let Ports { encoder_out, torque_in, poll, .. } = ports;
    const ROUND_TRIPS: u64 = 50;
    let mut resent = 0u64;
    for i in 0..ROUND_TRIPS {
        let frame = || EncoderFrame {
            k: 0,
            t_latch_ns: monotonic_ns(),
            applied_nm: [0.0; JOINTS],
            counts: [0; JOINTS],
            status: status::WARMUP,
        };
        encoder_out.send(frame())?;
        let start = std::time::Instant::now();
        loop {
            if stop.is_set() {
                return Err(BridgeError::Stopped { cycle: 0 });
            }
            match torque_in.recv_timeout(WARM_UP_RESEND, *poll)? {
                Some(f) if f.is_warm_up() => break,
                Some(_) => continue, // an answer of an earlier run's cycle
                None if start.elapsed() > Duration::from_secs(10) => {
                    return Err(BridgeError::PeerTimeout { peer: "controller-svc", cycle: i, waited_s: 10 });
                }
                None => {
                    resent += 1;
                    encoder_out.send(frame())?;
                }
            }
        }
    }
    if resent > 0 {
        tracing::warn!(
            "warm-up: {resent} round trips had no answer within {WARM_UP_RESEND:?} and were sent again"
        );
    }
    Ok(())
}

/// How long a warm-up round trip waits for its answer before it sends its frame again.
const WARM_UP_RESEND: Duration = Duration::from_millis(100);

/// The loop's timing, fixed before the clock starts.
#[derive(Clone, Copy, Debug)]
struct Timing {
    t0_ns: u64,
    period_ns: u64,
    period_s: f64,
    deadline_ns: u64,
    spin_ns: u64,
    /// The longest settling window after a stall (`[deadline] stall_settle_s`), in cycles.
    settle_cycles: u64,
    cycles: u64,
}

impl Timing {
    fn tick_ns(&self, k: u64) -> u64 {
        self.t0_ns + k * self.period_ns
    }
}

/// A tick as the clock gave it.
#[derive(Clone, Copy, Debug)]
struct Tick {
    k: u64,
    target_ns: u64,
    jitter_ns: u64,
    t_s: f64,
}

/// The trips' fixed parts.
#[derive(Debug)]
struct TripSetup {
    chain: Chain<JOINTS>,
    limits: TripLimits,
    trajectory: Trajectory<JOINTS>,
    rejoin_s: f64,
}

/// The bridge's real-time cycle: DESIGN.md's "One cycle" as steps — tick, latch, publish, await
/// the torque, decide, apply, book-keep — each a method, in that order in [`Cycle::run_one`].
/// It talks to a [`Drive`] (the emulated FPGA here) and to the controller over iceoryx2.
struct Cycle<'a, D> {
    timing: Timing,
    ports: &'a Ports,
    drive: D,
    /// Counts → joint angles, for the trips.
    encoder: Encoder<JOINTS>,
    monitor: DeadlineMonitor,
    plant_lost_ticks: u64,
    /// Consecutive ticks without a fresh latch (ticks the bridge ran, not wall time).
    stale_ticks: u64,
    /// The counts of the newest latch (the end frame carries them).
    counts: [i32; JOINTS],
    stalls: Stalls,
    trips: TripSetup,
    /// The reference the trips judge against after a start or a resume.
    rejoin: Option<Rejoin<JOINTS>>,
    /// The last fresh measurement and its cycle (velocity over the ticks between).
    q_prev: Option<(u64, VecN<JOINTS>)>,
    books: Books,
    feed: DeskFeed,
    /// What the drive applied in the cycle before (the DAC read-back of the next encoder frame).
    applied_prev: Torque,
    status_prev: u32,
    law_prev: LawName,
    was_stopped: bool,
    /// The stop this cycle opened (a trip), for the books.
    opened: Option<StopCause>,
}

impl<D: Drive<JOINTS, Error = BridgeError>> Cycle<'_, D> {
    /// Step 1: sleeps until t_k; a wake-up a period or more late skips those periods (keeping
    /// phase) and records a stall. `None` when the run is over.
    fn tick(&mut self, k: u64) -> Option<Tick> {
        let t = &self.timing;
        let (mut k, mut target) = (k, t.tick_ns(k));
        let mut woke = rt::sleep_until(target, t.spin_ns);
        let late_ns = woke - target;
        if late_ns >= t.period_ns {
            let skipped = late_ns / t.period_ns;
            self.monitor.on_overrun(skipped);
            k += skipped;
            target = t.tick_ns(k);
            woke = woke.max(target);
            self.stalls.record(k, late_ns, skipped, t.period_ns, t.settle_cycles);
        }
        (k < t.cycles).then(|| Tick {
            k,
            target_ns: target,
            jitter_ns: woke - target,
            t_s: k as f64 * t.period_s,
        })
    }

    /// Answers that came after the last deadline, before this tick: late (the previous cycle's)
    /// or stale. True when the previous cycle's came late.
    fn old_answers(&mut self, tick: &Tick) -> Result<bool, BridgeError> {
        let mut prev_late = false;
        while let Some(f) = self.ports.torque_in.try_recv()? {
            if f.is_warm_up() {
                continue; // a warm-up copy's answer (`warm_up`): no cycle's
            }
            if self.monitor.on_old_frame(f.k, tick.k) == OldFrame::Late {
                self.books.late_answer(law_of(&f).unwrap_or(self.law_prev));
                prev_late = true;
            }
        }
        Ok(prev_late)
    }

    /// Step 2: the drive's latch at t_k; a stale one is a stall, a fault or a lost plant a trip.
    fn latch(&mut self, tick: &Tick) -> Result<Latched<JOINTS>, BridgeError> {
        let t = self.timing;
        let latched = self.drive.latch(DriveTick::at(tick.k, tick.target_ns))?;
        if !latched.fresh || latched.stalled {
            // The plant did not run in time: its state is a tick or more old (or it caught up).
            self.stalls.record(tick.k, latched.age_ns.max(t.period_ns), 0, t.period_ns, t.settle_cycles);
        }
        if latched.fault {
            self.trip(tick.k, StopCause::PlantFault);
        }
        // No fresh plant state for this many ticks: the plant is lost (dead or hung).
        self.stale_ticks = if latched.fresh { 0 } else { self.stale_ticks + 1 };
        if self.stale_ticks >= self.plant_lost_ticks {
            self.trip(tick.k, StopCause::PlantLost);
        }
        self.counts = latched.counts;
        Ok(latched)
    }

    fn trip(&mut self, k: u64, cause: StopCause) {
        if let Some(opened) = self.monitor.trip(k, cause) {
            self.opened.get_or_insert(opened);
        }
    }

    /// Step 3: encoder registers from the latched state, the trips on what the drive measures,
    /// and `EncoderFrame{k}` with the previous cycle's DAC read-back.
    fn publish(&mut self, tick: &Tick, latched: &Latched<JOINTS>) -> Result<(), BridgeError> {
        let t_latch_ns = monotonic_ns();
        let counts = latched.counts;
        let q = self.encoder.angle(&counts.map(i64::from));
        let stopped = matches!(self.monitor.state(), MonitorState::SafeStop { .. });
        let trips = &self.trips;
        if stopped || self.rejoin.is_none() {
            // The controller rejoins from here when the drive comes back (model::trajectory).
            self.rejoin =
                Some(Rejoin::start(&trips.trajectory, tick.t_s, &q, &VecN::zeros(), trips.rejoin_s));
        }
        // Trips judge the arm's state, not the emulation's lag: only a state of this tick, and the
        // velocity over the ticks between the states themselves.
        if !stopped && self.monitor.is_armed() && latched.fresh {
            let check = Trips {
                chain: &trips.chain,
                limits: &trips.limits,
                trajectory: &trips.trajectory,
                rejoin: self.rejoin.as_ref(),
            };
            if let Some(cause) = check.check(tick.t_s, &q, self.q_prev, tick.k, self.timing.period_ns) {
                self.trip(tick.k, cause);
            }
        }
        if latched.fresh {
            self.q_prev = Some((tick.k, q));
        }
        let stale = if latched.fresh { 0 } else { status::STALE_STATE };
        let frame = EncoderFrame {
            k: tick.k,
            t_latch_ns,
            applied_nm: self.applied_prev,
            counts,
            status: self.status_prev | stale,
        };
        Ok(self.ports.encoder_out.send(frame)?)
    }

    /// Step 4: `TorqueFrame{k}` until t_k + deadline, polled for (`[realtime.bridge] poll_us`)
    /// and then looked for every 10 µs; older frames, and warm-up answers, are stale. Returns the
    /// answer and when the wait ended (the encoder → torque latency ends there).
    fn await_torque(&mut self, tick: &Tick) -> Result<(Option<TorqueFrame>, u64), BridgeError> {
        let deadline = tick.target_ns + self.timing.deadline_ns;
        let (torque_in, poll) = (&self.ports.torque_in, self.ports.poll);
        while let Some(f) = torque_in.recv_until(deadline, poll, Duration::from_micros(10))? {
            if f.k == tick.k && !f.is_warm_up() {
                return Ok((Some(f), monotonic_ns()));
            }
            self.monitor.on_stale_frame();
        }
        Ok((None, monotonic_ns()))
    }

    /// Step 5: the deadline monitor's decision.
    fn decide(&mut self, tick: &Tick, answer: Option<&TorqueFrame>) -> Action {
        let arrival = answer.map_or(Arrival::NotYet, |f| Arrival::OnTime(f.tau_nm));
        self.monitor.on_deadline(tick.k, arrival)
    }

    /// Step 6: the monitor's decision to the drive; `answered`: when cycle k's answer was taken,
    /// if it came in time.
    fn apply(
        &mut self,
        tick: &Tick,
        action: Action,
        answered: Option<u64>,
        prev_late: bool,
    ) -> Result<DriveWrite<JOINTS>, BridgeError> {
        let command = match action {
            Action::Apply(tau) => DriveCommand::Torque(VecN::from(tau)),
            Action::Hold => DriveCommand::Torque(VecN::from(self.applied_prev)),
            Action::SafeStop { .. } => DriveCommand::Brake(self.monitor.stop_cause()),
        };
        let armed = self.monitor.is_armed();
        let mut extra = self.stalls.flags(tick.k, armed);
        if action == Action::Hold {
            extra |= status::HOLD;
        }
        if answered.is_none() && armed {
            extra |= status::UNANSWERED;
        }
        if prev_late {
            extra |= status::PREV_LATE;
        }
        let drive_tick =
            DriveTick { k: tick.k, t_tick_ns: tick.target_ns, t_answer_ns: answered.unwrap_or(0) };
        self.drive.write(drive_tick, command, extra)
    }

    /// Step 7, after the drive frame is out: operator requests (they act from the next tick), the
    /// books, the desk's sample, and what the next encoder frame reads back.
    fn book(
        &mut self,
        tick: &Tick,
        (answer, t_answer_ns): (Option<&TorqueFrame>, u64),
        action: Action,
        written: &DriveWrite<JOINTS>,
        requests: &mut Requests,
    ) {
        let k = tick.k;
        let monitor = &mut self.monitor;
        requests.poll(|req| desk::apply(req, monitor, k));
        let law = answer.and_then(law_of).unwrap_or(self.law_prev);
        let opened = self.opened.take().or(match action {
            Action::SafeStop { opened } => opened,
            _ => None,
        });
        let record = CycleRecord {
            k,
            jitter_ns: tick.jitter_ns,
            answer,
            t_answer_ns,
            law,
            armed: self.monitor.is_armed(),
            action,
            opened,
            was_stopped: self.was_stopped,
            clamped: written.dac.clamped.iter().any(|c| *c),
        };
        self.books.record(&record, self.monitor.counts());
        let latency_ns = answer.map(|f| t_answer_ns.saturating_sub(f.t_latch_ns));
        let state = self.monitor.state();
        let sample = Sample {
            k,
            counts: *self.monitor.counts(),
            state,
            latency_ns,
            jitter_ns: Some(tick.jitter_ns),
            held_by: self.monitor.held_by(k),
            clamped_cycles: self.books.clamped_cycles(),
        };
        self.feed.push(sample);
        // What the drive did in cycle k goes to the controller with cycle k+1's frame.
        self.applied_prev = written.dac.applied_nm.into();
        self.status_prev =
            written.status & (status::HOLD | status::CLAMPED | status::SAFE_STOP | status::BRAKE);
        self.law_prev = law;
        self.was_stopped = action.is_safe_stop();
    }
}

/// The law that produced a torque frame (`None` for an id no law has).
fn law_of(f: &TorqueFrame) -> Option<LawName> {
    u8::try_from(f.controller_id).ok().and_then(LawName::from_id)
}

/// `[deadline] recovery` as the monitor takes it.
fn recovery(d: &ftc_shared::config::DeadlineSection) -> Recovery {
    match d.recovery {
        RecoveryMode::Manual => Recovery::Manual,
        RecoveryMode::Auto => Recovery::Auto { good_cycles: d.auto_good_cycles },
    }
}

/// The trips' chain, limits and reference (`[safety]`, the trajectory and its rejoin).
fn trip_setup(cfg: &RigConfig) -> TripSetup {
    let safety = &cfg.file().safety;
    TripSetup {
        chain: cfg.chain().clone(),
        limits: TripLimits {
            following_error_rad: safety.following_error_rad,
            joint_limits: safety.joint_limits,
            velocity_limits: safety.velocity_limits,
        },
        trajectory: cfg.trajectory().clone(),
        rejoin_s: cfg.control_params().map_or(2.0, |p| p.rejoin_s),
    }
}

/// Runs the config's scenario on the wall clock; returns the deadline report.
pub fn run(cfg: &RigConfig) -> Result<DeadlineReport, BridgeError> {
    let (encoder, dac) = cfg.drive();
    let rig = &cfg.file().rig.name;
    let d = &cfg.file().deadline;
    let Started { stop, node, refused, heartbeat, .. } = start(cfg, Role::Bridge)?;
    let (bridge_desk, feed) = desk::desk(cfg.cycles(), cfg.file().rig.rate_hz);
    let mut requests =
        ftc_shared::ipc::bridge::relay(rig, stop.clone(), bridge_desk).map_err(BridgeError::Relay)?;
    let ports = Ports::open(&node, cfg.file().realtime.poll(ftc_shared::config::Role::Bridge))?;
    announce_ready();
    ports.wait_for_peers(&stop)?;

    warm_up(&ports, &stop)?;
    let period_ns = cfg.period_ns();
    let deadline_ns = (period_ns as f64 * d.fraction).round() as u64;
    let spin_ns = u64::from(cfg.file().realtime.spin_us) * 1000;
    let (floor_jitter, floor_miss_ratio) = floor(d.floor_cycles, period_ns, deadline_ns, spin_ns);
    feed.floor(floor_jitter.percentiles_us().p99, floor_miss_ratio);
    tracing::info!(
        rig = %rig, cycles = cfg.cycles(), rate_hz = cfg.file().rig.rate_hz, deadline_us = deadline_ns as f64 / 1e3,
        floor_p99_us = floor_jitter.percentiles_us().p99, floor_miss_ratio,
        "hw-bridge: realtime run starts"
    );
    let params = cfg.control_params().ok();
    let mut cycle = Cycle {
        timing: Timing {
            t0_ns: monotonic_ns() + 2 * period_ns,
            period_ns,
            period_s: cfg.period_s(),
            deadline_ns,
            spin_ns,
            settle_cycles: (d.stall_settle_s * cfg.file().rig.rate_hz).round() as u64,
            cycles: cfg.cycles(),
        },
        ports: &ports,
        drive: RealtimeFpga::new(
            (encoder, dac),
            cfg.period_s(),
            deadline_ns,
            &ports.drive_out,
            &ports.plant_in,
        ),
        encoder,
        monitor: DeadlineMonitor::new(Policy { max_hold_cycles: d.max_hold_cycles, recovery: recovery(d) }),
        plant_lost_ticks: u64::from(d.plant_lost_cycles),
        stale_ticks: 0,
        counts: [0; JOINTS],
        stalls: Stalls::default(),
        trips: trip_setup(cfg),
        rejoin: None,
        q_prev: None,
        books: Books::default(),
        feed,
        applied_prev: [0.0; JOINTS],
        status_prev: 0,
        law_prev: params.as_ref().map_or(LawName::Baseline, |p| p.active),
        was_stopped: false,
        opened: None,
    };
    let summary =
        summary_thread(Arc::clone(&cycle.books.live), Duration::from_secs(5)).map_err(BridgeError::Relay)?;
    let k_end = cycle.run_all(&stop, &heartbeat, &mut requests)?;
    cycle.end(k_end)?;
    cycle.books.live.done.store(true, std::sync::atomic::Ordering::Relaxed);
    let _ = summary.join();
    let Cycle { books, monitor, drive, stalls, .. } = cycle;
    let latch = drive.latch;
    Ok(books.report(ReportInputs {
        counts: *monitor.counts(),
        rate_hz: cfg.file().rig.rate_hz,
        period_ns,
        deadline_ns,
        floor_cycles: u64::from(d.floor_cycles),
        floor_miss_ratio,
        floor_jitter: &floor_jitter,
        refused,
        latch: &latch,
        stalls: &stalls,
    }))
}

/// The bridge's request relay.
type Requests = ftc_shared::ipc::channel::Relay<
    ftc_shared::ipc::bridge::BridgeRequest,
    ftc_shared::ipc::bridge::BridgeResponse,
>;

impl<D: Drive<JOINTS, Error = BridgeError>> Cycle<'_, D> {
    /// One cycle, its steps in order.
    fn run_one(&mut self, tick: &Tick, requests: &mut Requests) -> Result<(), BridgeError> {
        let prev_late = self.old_answers(tick)?;
        let latched = self.latch(tick)?;
        self.publish(tick, &latched)?;
        let (answer, t_answer_ns) = self.await_torque(tick)?;
        let action = self.decide(tick, answer.as_ref());
        let written = self.apply(tick, action, answer.is_some().then_some(t_answer_ns), prev_late)?;
        self.book(tick, (answer.as_ref(), t_answer_ns), action, &written, requests);
        Ok(())
    }

    /// Every cycle of the run, until its end or a signal; returns the cycle after the last.
    fn run_all(
        &mut self,
        stop: &StopFlag,
        heartbeat: &Heartbeat,
        requests: &mut Requests,
    ) -> Result<u64, BridgeError> {
        let mut k = 0u64;
        while k < self.timing.cycles && !stop.is_set() {
            heartbeat.beat(k);
            let Some(tick) = self.tick(k) else {
                return Ok(self.timing.cycles);
            };
            self.run_one(&tick, requests)?;
            k = tick.k + 1;
        }
        Ok(k)
    }

    /// The run is over or a signal came: the drives go to the safe state first (zero torque,
    /// brake), then the controller hears that the run ended.
    fn end(&mut self, k: u64) -> Result<(), BridgeError> {
        let tick = DriveTick::at(k, self.timing.tick_ns(k));
        self.drive.write(tick, DriveCommand::Brake(None), status::SAFE_STOP | status::END)?;
        self.ports.encoder_out.send(EncoderFrame {
            k,
            t_latch_ns: monotonic_ns(),
            applied_nm: self.applied_prev,
            counts: self.counts,
            status: self.status_prev | status::END,
        })?;
        Ok(())
    }
}
