//! The controller as a service: it wakes on each `EncoderFrame{k}`, runs the control cycle and
//! publishes `TorqueFrame{k}` and `TelemetryFrame{k}`. It makes no timing decisions. Between
//! cycles — after the torque is sent — it hands switches to and from the control thread
//! (`control_port`), which serves `ftc/<rig>/control`.

use crate::control::controller::Controller;
use crate::control::hot_swap::{ScriptedSwitch, SwitchRequest, SwitchScript};
use crate::service::control_port;
use crate::service::control_port::CycleSide;
use crate::service::frame_clock::FrameClock;
use crate::service::lateness::{Lateness, RunDelay, Wake};
use crate::service::telemetry;
use ftc_shared::config::{ConfigError, Mode, RigConfig};
use ftc_shared::ipc::frames::{status, torque_flags, EncoderFrame, TelemetryFrame, TorqueFrame};
use ftc_shared::ipc::stream::{Inlet, Outlet, Stream};
use ftc_shared::ipc::IpcError;
use ftc_shared::platform::clock::monotonic_ns;
use ftc_shared::service::process::{announce_ready, start, Role, StartError, Started};
use ftc_shared::JOINTS;
use std::time::Duration;

/// What the command line adds to the config.
#[derive(Clone, Debug, Default)]
pub struct ServiceOptions {
    /// Test rigs: answers delayed on purpose.
    pub delays: Vec<InjectedDelay>,
    /// Scripted switches (exact in lockstep).
    pub script: Vec<ScriptedSwitch>,
    /// Where to write this service's part of the report on exit (`controller.json`).
    pub report: Option<std::path::PathBuf>,
}

/// Why the controller service stopped.
#[derive(Debug, thiserror::Error)]
pub enum ControllerServiceError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(transparent)]
    Start(#[from] StartError),
    #[error("{count} injected delays; at most 64")]
    TooManyDelays { count: usize },
    #[error("--switch-at: {0}")]
    Script(String),
    #[error("cannot start the control thread: {0}")]
    ControlThread(std::io::Error),
}

/// A test-rig fault injection: answer cycle `cycle` only after `delay`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct InjectedDelay {
    pub cycle: u64,
    pub delay: Duration,
}

impl std::str::FromStr for InjectedDelay {
    type Err = String;
    /// `CYCLE:MS`, e.g. `2600:20`.
    fn from_str(s: &str) -> Result<Self, String> {
        let (c, ms) = s.split_once(':').ok_or_else(|| format!("`{s}` is not CYCLE:MS"))?;
        let cycle = c.parse().map_err(|_| format!("`{c}` is not a cycle number"))?;
        let ms: u64 = ms.parse().map_err(|_| format!("`{ms}` is not a whole number of ms"))?;
        Ok(InjectedDelay { cycle, delay: Duration::from_millis(ms) })
    }
}

/// No encoder frame for this long while the run has not ended: the bridge is lost.
const BRIDGE_LOST: Duration = Duration::from_secs(1);

/// What the service counts, for its part of the report.
#[derive(Debug, Default)]
struct Tally {
    cycles: u64,
    switches: u64,
    reloads: u64,
    bridge_lost: u64,
    standby_cycles: u64,
}

/// The controller service's loop state: the controller, its streams, the control thread's end,
/// and what it has seen of the bridge.
struct Service<'a> {
    controller: Controller<JOINTS>,
    script: SwitchScript,
    delays: &'a [InjectedDelay],
    /// Bit i: delay i has fired.
    fired: u64,
    torque_out: Outlet<TorqueFrame>,
    telemetry_out: Outlet<TelemetryFrame>,
    encoder_in: Inlet<EncoderFrame>,
    port: CycleSide,
    realtime: bool,
    dt_s: f64,
    /// How long the wait for a due encoder frame polls before it blocks (`poll_us`).
    poll: Duration,
    /// Real time: when the next encoder frame is due, the wake-up before the frame in hand, and
    /// the books of both.
    frame_clock: FrameClock,
    wake: Option<Wake>,
    lateness: Lateness,
    run_delay: RunDelay,
    /// The bridge ended the run.
    ended: bool,
    /// When the last encoder frame came (CLOCK_MONOTONIC: the frame clock's phase, the lost
    /// bridge), and whether the lost bridge has been reported.
    arrived_ns: u64,
    lost_reported: bool,
    tally: Tally,
}

/// Runs until SIGTERM / SIGINT.
pub fn serve(cfg: &RigConfig, options: &ServiceOptions) -> Result<(), ControllerServiceError> {
    let controller = Controller::<JOINTS>::from_config(cfg)?;
    let script = SwitchScript::new(options.script.clone()).map_err(ControllerServiceError::Script)?;
    let delays = &options.delays;
    if delays.len() > 64 {
        return Err(ControllerServiceError::TooManyDelays { count: delays.len() });
    }
    let rig = &cfg.file().rig.name;
    let Started { stop, node, heartbeat, hangup, .. } = start(cfg, Role::Controller)?;
    let (control_thread, port) = control_port::spawn(cfg, &controller, stop.clone(), hangup)
        .map_err(ControllerServiceError::ControlThread)?;
    let mut svc = Service {
        controller,
        script,
        delays,
        fired: 0,
        torque_out: node.outlet(Stream::Torque)?,
        telemetry_out: node.outlet(Stream::Telemetry)?,
        encoder_in: node.inlet(Stream::Encoder)?,
        port,
        realtime: cfg.file().rig.mode == Mode::Realtime,
        dt_s: cfg.period_s(),
        poll: cfg.file().realtime.poll(ftc_shared::config::Role::Controller),
        frame_clock: FrameClock::new(cfg.period_ns()),
        wake: None,
        run_delay: RunDelay::of_this_thread(),
        // A frame seen half the deadline after its latch leaves the answer half its time.
        lateness: Lateness::new((cfg.file().deadline.fraction * cfg.period_s() * 0.5e9) as u64),
        ended: false,
        arrived_ns: 0,
        lost_reported: false,
        tally: Tally::default(),
    };
    tracing::info!(rig = %rig, law = %svc.controller.active(), "controller-svc up: reading {}, publishing {}", svc.encoder_in.service(), svc.torque_out.service());
    if !delays.is_empty() {
        tracing::warn!(?delays, "test rig: answers to these cycles will be delayed");
    }
    announce_ready();
    while !stop.is_set() {
        heartbeat.beat(svc.controller.last_cycle().unwrap_or(0));
        svc.turn()?;
    }
    tracing::info!(cycles = svc.tally.cycles, "controller-svc stopping on signal");
    if let Some(path) = &options.report {
        ftc_shared::service::process::write_part(path, svc.report_part(rig));
    }
    // A planned stop: the bridge brings the drives to the safe state, reported as planned.
    if svc.tally.cycles > 0 && !svc.ended {
        let request = ftc_shared::ipc::bridge::request::PLANNED_STOP;
        match ftc_shared::ipc::bridge::call(rig, request, Duration::from_millis(500)) {
            Ok(r) => tracing::info!("told the bridge: {}", r.message()),
            Err(e) => tracing::warn!("could not tell the bridge of the planned stop: {e}"),
        }
    }
    if control_thread.join().is_err() {
        tracing::error!("the control thread panicked");
    }
    Ok(())
}

impl Service<'_> {
    /// One turn of the loop: the next encoder frame, or the wait's timeout.
    fn turn(&mut self) -> Result<(), ControllerServiceError> {
        let Some(f) = self.next_frame()? else {
            self.no_frame();
            return Ok(());
        };
        if f.status & status::END != 0 {
            self.frame_clock.forget();
            if !self.ended {
                tracing::info!(cycles = self.tally.cycles, "the bridge ended the run");
            }
            self.ended = true;
            self.port.idle(&mut self.controller, true, self.dt_s);
            return Ok(());
        }
        self.ended = false;
        if f.is_warm_up() {
            return self.warm_up(&f);
        }
        self.frame_clock.observe(f.k, self.arrived_ns);
        self.cycle(&f)
    }

    /// The next encoder frame within 100 ms, polled for `poll` (in real time from half of it
    /// before the frame is due, slept until then); on the wall clock only the newest matters,
    /// lockstep takes every frame.
    fn next_frame(&mut self) -> Result<Option<EncoderFrame>, ControllerServiceError> {
        self.wake = None;
        let mut f = match self.encoder_in.try_recv()? {
            Some(f) => f,
            None => {
                self.wake = self.sleep_until_due();
                let Some(f) = self.encoder_in.recv_timeout(Duration::from_millis(100), self.poll)? else {
                    return Ok(None);
                };
                f
            }
        };
        self.arrived_ns = monotonic_ns();
        if self.lost_reported {
            self.lost_reported = false;
            tracing::info!(k = f.k, "the bridge is back");
        }
        if self.realtime {
            while let Some(newer) = self.encoder_in.try_recv()? {
                f = newer;
            }
        }
        Ok(Some(f))
    }

    /// Real time: sleeps until half the polling stretch before the next frame is due (at most a
    /// period, so a stop request is seen). The wake-up, when it slept.
    fn sleep_until_due(&self) -> Option<Wake> {
        let due_ns = self.frame_clock.next_due_ns().filter(|_| self.realtime)?;
        let now = monotonic_ns();
        let target_ns = due_ns.saturating_sub(self.poll.as_nanos() as u64 / 2);
        (now < target_ns && target_ns - now <= self.frame_clock.period_ns()).then(|| {
            let run_delay_ns = self.run_delay.now_ns().unwrap_or(0);
            let woke_ns = ftc_shared::platform::realtime::sleep_until(target_ns, 0);
            Wake { target_ns, woke_ns, due_ns, run_delay_ns }
        })
    }

    /// No frame came: the control thread's commands, and a bridge gone for [`BRIDGE_LOST`].
    fn no_frame(&mut self) {
        let silent_ns = monotonic_ns().saturating_sub(self.arrived_ns);
        let lost = self.tally.cycles > 0 && !self.ended && silent_ns > BRIDGE_LOST.as_nanos() as u64;
        if lost && !self.lost_reported {
            self.lost_reported = true;
            self.tally.bridge_lost += 1;
            tracing::warn!(
                cycles = self.tally.cycles,
                "lost the bridge: no encoder frame for {BRIDGE_LOST:?}; standing by until it comes back"
            );
        }
        self.port.take_commands(&mut self.controller);
        self.port.idle(&mut self.controller, self.ended || lost, self.dt_s);
    }

    /// Before the run: answer at once with zero torque, leaving every state alone.
    fn warm_up(&mut self, f: &EncoderFrame) -> Result<(), ControllerServiceError> {
        self.torque_out.send(TorqueFrame {
            k: f.k,
            t_latch_ns: f.t_latch_ns,
            t_sent_ns: monotonic_ns(),
            compute_ns: 0,
            tau_nm: [0.0; JOINTS],
            controller_id: u32::from(self.controller.active().id()),
            flags: torque_flags::WARMUP,
        })?;
        Ok(())
    }

    /// One control cycle: commands at the boundary, the law (or standby, or coast), the torque
    /// and the telemetry out, then the switch's outcome to the control thread.
    fn cycle(&mut self, f: &EncoderFrame) -> Result<(), ControllerServiceError> {
        let t0 = monotonic_ns();
        // The operator's switch, if one has come, starts at this cycle boundary (a wait-free pop).
        self.port.take_commands(&mut self.controller);
        let controller = &mut self.controller;
        let scripted = self.script.due(f.k).map(|s| {
            let req = SwitchRequest { to: s.to, transfer: s.transfer, blend_cycles: 0, requested_ns: None };
            (s, controller.request_operator_switch(req))
        });
        // In safe stop the controller stands by; leaving it, the next cycle rejoins smoothly.
        let out = controller.answer(f);
        self.injected_delay(f.k);
        let t1 = monotonic_ns();
        self.torque_out.send(TorqueFrame {
            k: f.k,
            t_latch_ns: f.t_latch_ns,
            t_sent_ns: t1,
            compute_ns: t1 - t0,
            tau_nm: out.tau_nm.into(),
            controller_id: u32::from(out.law.id()),
            flags: 0,
        })?;
        if self.realtime {
            // The bridge polls for this answer, in the paper's CPU plan on this CPU at this
            // priority: let it take the answer now, before the telemetry and the books.
            std::thread::yield_now();
            let run_delay = &self.run_delay;
            self.lateness.record((f.k, f.t_latch_ns, t0), self.wake, || run_delay.now_ns(), t1 - t0);
            // The supervisor's timing rule sees this cycle's apply delay (latch → torque sent).
            self.controller.note_apply_delay(t1.saturating_sub(f.t_latch_ns));
        }
        let latency_ns = out.switch.and_then(|m| m.requested_ns).map(|t| t1.saturating_sub(t));
        self.telemetry_out.send(telemetry::frame(&out, t1 - t0, latency_ns))?;
        let t = &mut self.tally;
        t.cycles += 1;
        t.switches += u64::from(out.switch.is_some());
        t.reloads += u64::from(out.reloaded);
        t.standby_cycles += u64::from(f.status & status::SAFE_STOP != 0);
        // Between cycles: the switch's outcome to the control thread (its commands are taken at
        // the next cycle boundary, above).
        self.port.read_back(f.applied_nm);
        self.port.after_cycle(&mut self.controller, &out, latency_ns, self.dt_s);
        if let Some((s, Err(reason))) = scripted {
            self.port.script_refused(f.k, s, reason);
        }
        Ok(())
    }

    /// Test rigs: each injected delay fires once, at the first cycle at or after its own that this
    /// controller handles (on the wall clock it may never see the exact one).
    fn injected_delay(&mut self, k: u64) {
        let fired = self.fired;
        if let Some(i) =
            self.delays.iter().enumerate().position(|(i, d)| fired & (1 << i) == 0 && k >= d.cycle)
        {
            self.fired |= 1 << i;
            tracing::warn!(cycle = k, "test rig: answering {:?} late", self.delays[i].delay);
            std::thread::sleep(self.delays[i].delay);
        }
    }

    /// This service's part of the report (`controller.json`).
    fn report_part(&self, rig: &str) -> serde_json::Value {
        let t = &self.tally;
        serde_json::json!({
            "rig": rig,
            "cycles": t.cycles,
            "standby_cycles": t.standby_cycles,
            "last_cycle": self.controller.last_cycle(),
            "final_law": self.controller.active(),
            "switches": t.switches,
            "reloads": t.reloads,
            "bridge_lost": t.bridge_lost,
            "lateness": self.realtime.then(|| self.lateness.report()),
        })
    }
}
