//! The real-time plant on the rig's clock (DESIGN.md, "One cycle", steps 2 and 5).
//!
//! The bridge's drive frames carry their tick time t_k = t_0 + k·T; from the first one on, the
//! plant's time at tick k is k·T, as in lockstep, so fault onsets, signals and φ_true agree with
//! the lockstep twin. A drive frame's torque acts from the instant the frame arrives (its delay
//! after the tick is stamped and published as `apply_delay_ns`); the torque before it acts until
//! then. Once cycle k's torque is in, the arm's motion up to t_(k+1) is known — no other torque can
//! come before that tick — so the plant integrates to t_(k+1) exactly and publishes
//! `PlantFrame{k+1}` at once: the bridge latches the state at its tick, not one 0–T/2 old.
//!
//! When no drive frame has come by `lead` before the next tick (the bridge is late, stalled or
//! gone), the plant integrates to the tick with the torque it holds and publishes that state
//! (`NO_DRIVE`); a drive frame that comes after that acts from the plant's present time. When the
//! plant itself wakes late (a stall of the machine, seen as a gap in its own loop), it catches up
//! to the newest tick (`STALL`) and does not count the stall against the bridge: the drive
//! watchdog counts ticks the plant lived through without a drive frame, not wall time.

use crate::plant_io::{answer, PlantServiceError, Tally};
use ftc_shared::config::RigConfig;
use ftc_shared::emulation::plant::{DriveInput, Plant};
use ftc_shared::ipc::channel::Relay;
use ftc_shared::ipc::frames::{drive_kind, plant_flags, status, DriveFrame, PlantFrame};
use ftc_shared::ipc::plant::{PlantRequest, PlantResponse};
use ftc_shared::ipc::stream::{Inlet, Outlet};
use ftc_shared::model::dynamics::VecN;
use ftc_shared::platform::clock::monotonic_ns;
use ftc_shared::platform::stop::StopFlag;
use ftc_shared::service::notify::Heartbeat;
use ftc_shared::JOINTS;
use std::time::Duration;

/// The plant's ports, its stop flag and its heartbeat.
#[derive(Debug)]
pub struct Io<'a> {
    pub drive_in: &'a Inlet<DriveFrame>,
    pub plant_out: &'a Outlet<PlantFrame>,
    pub requests: &'a mut Relay<PlantRequest, PlantResponse>,
    pub stop: &'a StopFlag,
    pub heartbeat: &'a Heartbeat,
}

/// How finely the plant looks for a drive frame while one is due, after its polling stretch.
const POLL: Duration = Duration::from_micros(10);
/// The drive frame is expected this share of the smallest recent apply delay after the tick: it
/// cannot come before the controller has answered, and a poller that wakes earlier may take a CPU
/// the controller needs (two CPUs, three processes, in another CPU plan than the paper's). The
/// plant wakes half its polling stretch
/// before then, since a wake-up itself takes tens of µs on an idle vCPU.
const SLEEP_SHARE: f64 = 0.75;

/// The rig's clock as a drive frame gives it: tick k at `t0_ns + k·period_ns`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct RigClock {
    t0_ns: u64,
    period_ns: u64,
}

impl RigClock {
    fn of(d: &DriveFrame, period_ns: u64) -> Option<Self> {
        (d.t_tick_ns != 0).then(|| RigClock { t0_ns: d.t_tick_ns.saturating_sub(d.k * period_ns), period_ns })
    }

    fn tick_ns(&self, k: u64) -> u64 {
        self.t0_ns + k * self.period_ns
    }

    /// The newest tick whose state is due by `now_ns` (due `lead_ns` before the tick).
    fn due_tick(&self, now_ns: u64, lead_ns: u64) -> u64 {
        (now_ns + lead_ns).saturating_sub(self.t0_ns) / self.period_ns
    }

    /// Another bridge (or a restarted one) keeps another clock.
    fn differs(&self, other: &RigClock) -> bool {
        self.t0_ns.abs_diff(other.t0_ns) > self.period_ns / 2
    }
}

/// Where the plant is on the rig's clock.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    /// No run yet, or the run ended: the arm rests under its brake and time stands still.
    Unclocked,
    /// The state is at tick `at` (time at·T) and `PlantFrame{at}` is out.
    Clocked { clock: RigClock, at: u64 },
}

/// The real-time plant's loop state.
struct Emulation<'a> {
    plant: &'a mut Plant<JOINTS>,
    period_s: f64,
    period_ns: u64,
    /// States are published this long before their tick when no drive frame is due any more.
    lead_ns: u64,
    watchdog_ticks: u64,
    held: DriveInput<JOINTS>,
    phase: Phase,
    /// Consecutive ticks published without a drive frame; the watchdog brakes at `watchdog_ticks`.
    without_drive: u64,
    watchdog_tripped: bool,
    last_loop_ns: u64,
    /// The smallest apply delay of the recent cycles (decays towards the newest), ns.
    recent_delay_ns: f64,
    /// How long the plant polls for a due drive frame (`[realtime.plant] poll_us`).
    poll: Duration,
}

/// Runs the real-time plant until SIGTERM / SIGINT.
pub fn run(
    cfg: &RigConfig,
    plant: &mut Plant<JOINTS>,
    io: Io<'_>,
    tally: &mut Tally,
) -> Result<(), PlantServiceError> {
    let period_ns = cfg.period_ns();
    let mut em = Emulation {
        plant,
        period_s: cfg.period_s(),
        period_ns,
        lead_ns: (period_ns as f64 * (1.0 - cfg.file().deadline.fraction) / 2.0) as u64,
        watchdog_ticks: u64::from(cfg.file().drive.watchdog_cycles),
        // Powered up with the brakes applied, like a real arm, until the bridge drives it.
        held: DriveInput { tau_nm: VecN::zeros(), brake: true },
        phase: Phase::Unclocked,
        without_drive: 0,
        watchdog_tripped: false,
        last_loop_ns: monotonic_ns(),
        recent_delay_ns: 0.0,
        poll: cfg.file().realtime.poll(ftc_shared::config::Role::Plant),
    };
    let Io { drive_in, plant_out, requests, stop, heartbeat } = io;
    while !stop.is_set() {
        heartbeat.beat(em.tick());
        requests.poll(|r| answer(cfg, em.plant, r, tally));
        let now = monotonic_ns();
        let stalled = now.saturating_sub(em.last_loop_ns) > 2 * period_ns;
        em.last_loop_ns = now;
        if stalled {
            // The plant itself did not run: the bridge is not to blame for the missing frames.
            em.without_drive = 0;
        }
        match em.phase {
            Phase::Unclocked => em.unclocked(drive_in, plant_out, tally)?,
            Phase::Clocked { clock, at } => em.clocked(clock, at, drive_in, plant_out, tally)?,
        }
        tally.frames += 1;
    }
    tracing::info!(t_s = em.plant.state().t, "plant-sim stopping on signal");
    Ok(())
}

impl Emulation<'_> {
    fn tick(&self) -> u64 {
        match self.phase {
            Phase::Unclocked => 0,
            Phase::Clocked { at, .. } => at,
        }
    }

    fn t_of(&self, k: u64) -> f64 {
        k as f64 * self.period_s
    }

    fn publish(
        &self,
        out: &Outlet<PlantFrame>,
        k: u64,
        phi: &VecN<JOINTS>,
        delay_ns: u64,
        flags: u32,
    ) -> Result<(), PlantServiceError> {
        Ok(out.send(PlantFrame::of_plant(k, self.plant, phi, false, delay_ns, flags))?)
    }

    /// Integrates to `t_s` with the held drive; a physics failure is published and ends the run.
    fn advance(&mut self, out: &Outlet<PlantFrame>, k: u64, t_s: f64) -> Result<(), PlantServiceError> {
        if let Err(source) = self.plant.step_to(&self.held, t_s) {
            out.send(PlantFrame::of_plant(k, self.plant, &VecN::zeros(), true, 0, 0))?;
            return Err(PlantServiceError::Physics { k, source });
        }
        Ok(())
    }

    /// Before the rig's clock: the state (k = 0, unclocked) every period until a drive frame
    /// brings the clock.
    fn unclocked(
        &mut self,
        drive_in: &Inlet<DriveFrame>,
        out: &Outlet<PlantFrame>,
        tally: &mut Tally,
    ) -> Result<(), PlantServiceError> {
        // The braked arm comes to rest in wall time while the rig's time stands still.
        let t = self.plant.state().t;
        if let Err(source) = self.plant.step(&self.held, self.period_s) {
            return Err(PlantServiceError::Physics { k: 0, source });
        }
        self.plant.set_time(t);
        self.publish(out, 0, &VecN::zeros(), 0, plant_flags::UNCLOCKED)?;
        let until = monotonic_ns() + self.period_ns;
        while let Some(d) = drive_in.recv_until(until, Duration::ZERO, Duration::from_micros(100))? {
            let Some(clock) = RigClock::of(&d, self.period_ns).filter(|_| d.kind == drive_kind::APPLY) else {
                continue;
            };
            return self.take_clock(clock, d, out, tally);
        }
        Ok(())
    }

    /// On the clock: wait for the drive frame of the tick the state is at, until `lead` before
    /// the next tick; then integrate ahead without it.
    fn clocked(
        &mut self,
        clock: RigClock,
        at: u64,
        drive_in: &Inlet<DriveFrame>,
        out: &Outlet<PlantFrame>,
        tally: &mut Tally,
    ) -> Result<(), PlantServiceError> {
        // No drive frame for tick `at` comes before that tick and the controller's answer: sleep
        // until shortly before it is due, and poll from there.
        let expected = clock.tick_ns(at) + (self.recent_delay_ns * SLEEP_SHARE) as u64;
        let due = expected.saturating_sub(self.poll.as_nanos() as u64 / 2);
        if monotonic_ns() < due {
            if let Some(d) = drive_in.try_recv()? {
                return self.arrived(clock, d, out, tally);
            }
            ftc_shared::platform::realtime::sleep_until(due, 0);
        }
        let give_up = clock.tick_ns(at + 1).saturating_sub(self.lead_ns);
        if let Some(d) = drive_in.recv_until(give_up, self.poll, POLL)? {
            return self.arrived(clock, d, out, tally);
        }
        // No drive frame in time: the state at the next tick (or, after a stall of the plant,
        // the newest one due) with the torque held.
        let now = monotonic_ns();
        let due = clock.due_tick(now, self.lead_ns).max(at + 1);
        let mut flags = plant_flags::NO_DRIVE;
        if due > at + 1 {
            flags |= plant_flags::STALL;
            tally.stalls += 1;
            self.without_drive = 0;
        }
        self.advance(out, due, self.t_of(due))?;
        self.publish(out, due, &VecN::zeros(), 0, flags)?;
        self.phase = Phase::Clocked { clock, at: due };
        tally.ticks_without_drive += 1;
        self.without_drive += 1;
        if self.without_drive >= self.watchdog_ticks && !self.watchdog_tripped {
            self.watchdog_tripped = true;
            tally.watchdog_trips += 1;
            self.held = DriveInput { tau_nm: VecN::zeros(), brake: true };
            tracing::warn!(
                tick = due,
                "no drive frame for {} ticks: brake applied, torque zero (drive watchdog; is hw-bridge alive?)",
                self.without_drive
            );
        }
        Ok(())
    }

    /// A drive frame came: from a new clock (a new bridge), for the tick the state is at (or a
    /// later one, when the bridge skipped periods), or late.
    fn arrived(
        &mut self,
        clock: RigClock,
        d: DriveFrame,
        out: &Outlet<PlantFrame>,
        tally: &mut Tally,
    ) -> Result<(), PlantServiceError> {
        if d.kind != drive_kind::APPLY {
            return Ok(());
        }
        let Some(theirs) = RigClock::of(&d, self.period_ns) else { return Ok(()) };
        if theirs.differs(&clock) {
            return self.take_clock(theirs, d, out, tally);
        }
        self.apply(clock, d, out, tally)
    }

    /// A bridge's clock from its drive frame k (the first, or a restarted bridge's): the plant's
    /// time becomes k·T on it, the arm's state stays.
    fn take_clock(
        &mut self,
        clock: RigClock,
        d: DriveFrame,
        out: &Outlet<PlantFrame>,
        tally: &mut Tally,
    ) -> Result<(), PlantServiceError> {
        tally.clocks += 1;
        tracing::info!(k = d.k, "on the rig's clock from drive frame {}: time is {} s", d.k, self.t_of(d.k));
        self.plant.set_time(self.t_of(d.k));
        self.phase = Phase::Clocked { clock, at: d.k };
        self.apply(clock, d, out, tally)
    }

    /// Applies drive frame k from its arrival, integrates to t_(k+1) and publishes that state.
    fn apply(
        &mut self,
        clock: RigClock,
        d: DriveFrame,
        out: &Outlet<PlantFrame>,
        tally: &mut Tally,
    ) -> Result<(), PlantServiceError> {
        let arrived_ns = monotonic_ns();
        let Phase::Clocked { at, .. } = self.phase else { return Ok(()) };
        let drive = DriveInput { tau_nm: VecN::from(d.applied_nm), brake: d.brake != 0 };
        if self.watchdog_tripped {
            self.watchdog_tripped = false;
            tracing::info!(k = d.k, "drive frames again: the bridge drives the arm");
        }
        self.without_drive = 0;
        if d.k < at {
            // The plant already integrated past this cycle without it: it acts from now on.
            tally.late_drive_frames += 1;
            self.held = drive;
            return Ok(());
        }
        // The bridge skipped periods (it stalled): the held torque acted all along.
        self.advance(out, d.k, self.t_of(d.k))?;
        let delay_ns = arrived_ns.saturating_sub(clock.tick_ns(d.k));
        // The smallest recent delay, forgetting slowly (about 50 cycles) so it follows the machine.
        let seen = delay_ns.min(self.period_ns / 2) as f64;
        self.recent_delay_ns = if seen < self.recent_delay_ns {
            seen
        } else {
            self.recent_delay_ns + 0.02 * (seen - self.recent_delay_ns)
        };
        let phi = self.plant.true_disturbance(&drive).unwrap_or_else(|_| VecN::zeros());
        let applied_s = self.t_of(d.k) + (delay_ns.min(self.period_ns) as f64 / 1e9);
        self.advance(out, d.k, applied_s)?;
        self.held = drive;
        let next = d.k + 1;
        self.advance(out, next, self.t_of(next))?;
        self.publish(out, next, &phi, delay_ns, 0)?;
        self.phase = Phase::Clocked { clock, at: next };
        if d.status & status::END != 0 {
            // The run is over: the arm rests in the safe state until the next run's clock.
            tracing::info!(k = d.k, "the bridge ended the run; waiting for the next clock");
            self.phase = Phase::Unclocked;
        }
        Ok(())
    }
}
