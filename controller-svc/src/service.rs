//! The controller as a service: it wakes on each `EncoderFrame{k}`, runs the control cycle and
//! publishes `TorqueFrame{k}` and `TelemetryFrame{k}`. It makes no timing decisions. Between
//! cycles — after the torque is sent — it hands switches to and from the control thread
//! (`control_port`), which serves `ftc/<rig>/control`.

use crate::control_port;
use crate::controller::{Controller, CycleInput};
use crate::hot_swap::{ScriptedSwitch, SwitchRequest, SwitchScript};
use crate::telemetry;
use ftc_shared::config::{ConfigError, Mode, RigConfig};
use ftc_shared::ipc::frames::{status, EncoderFrame, TelemetryFrame, TorqueFrame};
use ftc_shared::ipc::stream::{IpcError, Stream};
use ftc_shared::model::dynamics::VecN;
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

/// Runs until SIGTERM / SIGINT.
pub fn serve(cfg: &RigConfig, options: &ServiceOptions) -> Result<(), ControllerServiceError> {
    let mut controller = Controller::<JOINTS>::from_config(cfg)?;
    let mut script = SwitchScript::new(options.script.clone()).map_err(ControllerServiceError::Script)?;
    let delays = &options.delays;
    if delays.len() > 64 {
        return Err(ControllerServiceError::TooManyDelays { count: delays.len() });
    }
    let rig = &cfg.file.rig.name;
    let dt_s = cfg.period_s();
    let Started { stop, node, heartbeat, hangup, .. } = start(cfg, Role::Controller)?;
    let torque_out = node.outlet::<TorqueFrame>(Stream::Torque)?;
    let telemetry_out = node.outlet::<TelemetryFrame>(Stream::Telemetry)?;
    let encoder_in = node.inlet::<EncoderFrame>(Stream::Encoder)?;
    let (control_thread, mut port) = control_port::spawn(cfg, &controller, stop.clone(), hangup)
        .map_err(ControllerServiceError::ControlThread)?;
    tracing::info!(rig = %rig, law = %controller.active(), "controller-svc up: reading {}, publishing {}", encoder_in.service(), torque_out.service());
    let realtime = cfg.file.rig.mode == Mode::Realtime;
    if !delays.is_empty() {
        tracing::warn!(?delays, "test rig: answers to these cycles will be delayed");
    }
    announce_ready();
    let mut cycles = 0u64;
    let mut fired = 0u64;
    let mut ended = false;
    // When the last encoder frame came, and whether the lost bridge has been reported.
    let (mut last_frame, mut lost_reported) = (std::time::Instant::now(), false);
    let (mut switches, mut reloads, mut bridge_lost, mut standby_cycles) = (0u64, 0u64, 0u64, 0u64);
    while !stop.is_set() {
        heartbeat.beat(controller.last_cycle().unwrap_or(0));
        let frame = encoder_in.recv_timeout(Duration::from_millis(100), Duration::from_micros(20))?;
        let Some(mut f) = frame else {
            let lost = cycles > 0 && !ended && last_frame.elapsed() > BRIDGE_LOST;
            if lost && !lost_reported {
                lost_reported = true;
                bridge_lost += 1;
                tracing::warn!(
                    cycles,
                    "lost the bridge: no encoder frame for {BRIDGE_LOST:?}; standing by until it comes back"
                );
            }
            port.take_commands(&mut controller);
            port.idle(&mut controller, ended || lost, dt_s);
            continue;
        };
        last_frame = std::time::Instant::now();
        if lost_reported {
            lost_reported = false;
            tracing::info!(k = f.k, "the bridge is back");
        }
        // On the wall clock only the newest measurement matters; lockstep takes every frame.
        if realtime {
            while let Some(newer) = encoder_in.try_recv()? {
                f = newer;
            }
        }
        if f.status & status::END != 0 {
            if !ended {
                tracing::info!(cycles, "the bridge ended the run");
            }
            ended = true;
            port.idle(&mut controller, true, dt_s);
            continue;
        }
        ended = false;
        if f.status & status::WARMUP != 0 {
            let now = monotonic_ns();
            let zero = [0.0; JOINTS];
            torque_out.send(TorqueFrame {
                k: f.k,
                t_latch_ns: f.t_latch_ns,
                t_sent_ns: now,
                compute_ns: 0,
                tau_nm: zero,
                controller_id: u32::from(controller.active().id()),
                _reserved: 0,
            })?;
            continue;
        }
        let t0 = monotonic_ns();
        let integrate = f.status & (status::HOLD | status::CLAMPED | status::SAFE_STOP) == 0;
        let input = CycleInput {
            k: f.k,
            encoder_counts: f.counts,
            applied_prev_nm: VecN::from(f.applied_nm),
            integrate,
        };
        // The operator's switch, if one has come, starts at this cycle boundary (a wait-free pop).
        port.take_commands(&mut controller);
        let scripted = script.due(f.k).map(|s| {
            let req = SwitchRequest { to: s.to, transfer: s.transfer, blend_cycles: 0, requested_ns: None };
            (s, controller.request_switch(req))
        });
        // In safe stop the controller stands by; leaving it, the next cycle rejoins smoothly.
        let out = if f.status & status::SAFE_STOP != 0 {
            controller.standby(&input)
        } else if f.status & status::STALE_STATE != 0 {
            controller.coast(&input)
        } else {
            controller.cycle(&input)
        };
        // Each injected delay fires once, at the first cycle at or after its own that this
        // controller handles (on the wall clock it may never see the exact one).
        if let Some(i) = delays.iter().enumerate().position(|(i, d)| fired & (1 << i) == 0 && f.k >= d.cycle)
        {
            fired |= 1 << i;
            tracing::warn!(cycle = f.k, "test rig: answering {:?} late", delays[i].delay);
            std::thread::sleep(delays[i].delay);
        }
        let t1 = monotonic_ns();
        torque_out.send(TorqueFrame {
            k: f.k,
            t_latch_ns: f.t_latch_ns,
            t_sent_ns: t1,
            compute_ns: t1 - t0,
            tau_nm: out.tau_nm.into(),
            controller_id: u32::from(out.law.id()),
            _reserved: 0,
        })?;
        let latency_ns = out.switch.and_then(|m| m.requested_ns).map(|t| t1.saturating_sub(t));
        telemetry_out.send(telemetry::frame(&out, t1 - t0, latency_ns))?;
        cycles += 1;
        switches += u64::from(out.switch.is_some());
        reloads += u64::from(out.reloaded);
        standby_cycles += u64::from(f.status & status::SAFE_STOP != 0);
        // Between cycles: the switch's outcome to the control thread (its commands are taken at
        // the next cycle boundary, above).
        port.after_cycle(&mut controller, &out, latency_ns, dt_s);
        if let Some((s, Err(reason))) = scripted {
            port.script_refused(f.k, s, reason);
        }
    }
    tracing::info!(cycles, "controller-svc stopping on signal");
    if let Some(path) = &options.report {
        let part = serde_json::json!({
            "rig": rig,
            "cycles": cycles,
            "standby_cycles": standby_cycles,
            "last_cycle": controller.last_cycle(),
            "final_law": controller.active(),
            "switches": switches,
            "reloads": reloads,
            "bridge_lost": bridge_lost,
        });
        ftc_shared::service::process::write_part(path, &part);
    }
    // A planned stop: the bridge brings the drives to the safe state, reported as planned.
    if cycles > 0 && !ended {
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
