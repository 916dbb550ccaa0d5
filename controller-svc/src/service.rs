//! The controller as a service: it wakes on each `EncoderFrame{k}`, runs the control cycle and
//! publishes `TorqueFrame{k}` and `TelemetryFrame{k}`. It makes no timing decisions.

use crate::controller::{Controller, CycleInput};
use crate::telemetry;
use ftc_shared::clock::monotonic_ns;
use ftc_shared::config::{ConfigError, RigConfig};
use ftc_shared::dynamics::VecN;
use ftc_shared::frames::{status, EncoderFrame, TelemetryFrame, TorqueFrame};
use ftc_shared::ipc::{IpcError, Stream};
use ftc_shared::process::{announce_ready, start, StartError, Started};
use ftc_shared::JOINTS;
use std::time::Duration;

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

/// Runs until SIGTERM / SIGINT.
pub fn serve(cfg: &RigConfig, delays: &[InjectedDelay]) -> Result<(), ControllerServiceError> {
    let mut controller = Controller::<JOINTS>::from_config(cfg)?;
    let rig = &cfg.file.rig.name;
    let Started { stop, node, .. } = start(cfg, "controller")?;
    let torque_out = node.outlet::<TorqueFrame>(Stream::Torque)?;
    let telemetry_out = node.outlet::<TelemetryFrame>(Stream::Telemetry)?;
    let encoder_in = node.inlet::<EncoderFrame>(Stream::Encoder)?;
    tracing::info!(rig = %rig, law = %controller.active(), "controller-svc up: reading {}, publishing {}", encoder_in.service(), torque_out.service());
    let realtime = cfg.file.rig.mode == ftc_shared::config::Mode::Realtime;
    if delays.len() > 64 {
        return Err(ControllerServiceError::TooManyDelays { count: delays.len() });
    }
    if !delays.is_empty() {
        tracing::warn!(?delays, "test rig: answers to these cycles will be delayed");
    }
    announce_ready();
    let mut cycles = 0u64;
    let mut fired = 0u64;
    while !stop.is_set() {
        let Some(mut f) = encoder_in.recv_timeout(Duration::from_millis(100), Duration::from_micros(20))?
        else {
            continue;
        };
        // On the wall clock only the newest measurement matters; lockstep takes every frame.
        if realtime {
            while let Some(newer) = encoder_in.try_recv()? {
                f = newer;
            }
        }
        if f.status & status::END != 0 {
            tracing::info!(cycles, "the bridge ended the run");
            continue;
        }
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
        // In safe stop the controller stands by; leaving it, the next cycle rejoins smoothly.
        let out = if f.status & status::SAFE_STOP != 0 {
            controller.standby(&input)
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
        telemetry_out.send(telemetry::frame(&out, t1 - t0))?;
        cycles += 1;
    }
    tracing::info!(cycles, "controller-svc stopping on signal");
    Ok(())
}
