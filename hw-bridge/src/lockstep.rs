//! The bridge as lockstep clock master (DESIGN.md, "Modes"): for each cycle k, publish
//! `EncoderFrame{k}`, wait for `TorqueFrame{k}`, write the DAC, publish `DriveFrame{k}`, wait for
//! `PlantFrame{k+1}`. No sleeping: the run is deterministic and as fast as the processes answer.
//!
//! The FPGA register map it emulates (one module in `shared::drive`, also used by `ftcctl sim`):
//! | register | type | meaning |
//! |---|---|---|
//! | `ENC[i]` | i32, wrapping | motor quadrature counts of joint i (2048 lines ×4 × gear) |
//! | `DAC[i]` | i16 | ±32767 ↔ ±10 V; N·m = code × nm_per_volt × 10 / 32767, clamped |
//! | `ENABLE` | bit | drives enabled (cleared in safe stop) |
//! | `BRAKE` | bit | holding brake applied (set in safe stop) |
//! | `TICK` | u64 | loop-timer tick = cycle k |

use crate::desk::{self, Sample};
use crate::error::BridgeError;
use crate::fpga::LockstepFpga;
use crate::ports::{wait_for, Ports};
use ftc_shared::config::RigConfig;
use ftc_shared::drive::lockstep::{ControlEnd, LockstepCycle};
use ftc_shared::ipc::frames::{EncoderFrame, TorqueFrame};
use ftc_shared::ipc::stream::{Inlet, Outlet};
use ftc_shared::monitor::deadline::{MonitorState, Torque};
use ftc_shared::service::process::{announce_ready, start, Role, Started, StopFlag};

/// What a run did.
#[derive(Debug, Default)]
pub struct RunSummary {
    pub cycles: u64,
    pub stale_frames: u64,
    pub clamped_cycles: u64,
    pub safe_stop: Option<(u64, String)>,
}

/// The controller-svc over iceoryx2 as the cycle's controller end: `EncoderFrame{k}` out,
/// `TorqueFrame{k}` back.
#[derive(Debug)]
struct ControllerLink<'a> {
    encoder_out: &'a Outlet<EncoderFrame>,
    torque_in: &'a Inlet<TorqueFrame>,
    stop: StopFlag,
    poll: std::time::Duration,
    /// Torque frames older than the one waited for (discarded).
    stale_frames: u64,
}

impl ControlEnd for ControllerLink<'_> {
    type Error = BridgeError;
    type Answer = TorqueFrame;

    fn torque(&mut self, frame: &EncoderFrame) -> Result<(Torque, TorqueFrame), BridgeError> {
        self.encoder_out.send(*frame)?;
        let answer = wait_for(
            self.torque_in,
            "controller-svc",
            (frame.k, |f: &TorqueFrame| f.k),
            &mut self.stale_frames,
            (&self.stop, self.poll),
        )?;
        Ok((answer.tau_nm, answer))
    }

    fn end(&mut self, frame: &EncoderFrame) -> Result<(), BridgeError> {
        Ok(self.encoder_out.send(*frame)?)
    }
}

/// Runs the config's scenario in lockstep: the shared lockstep cycle
/// (`ftc_shared::drive::lockstep`) on the emulated FPGA, with the controller over iceoryx2.
pub fn run(cfg: &RigConfig) -> Result<RunSummary, BridgeError> {
    let rig = &cfg.rig().name;
    let Started { stop, node, heartbeat, .. } = start(cfg, Role::Bridge)?;
    let ports = Ports::open(&node, cfg.file().realtime.poll(ftc_shared::config::Role::Bridge))?;
    let (bridge_desk, mut feed) = desk::desk(cfg.cycles(), cfg.rig().rate_hz);
    let mut requests =
        ftc_shared::ipc::bridge::relay(rig, stop.clone(), bridge_desk).map_err(BridgeError::Relay)?;
    let Ports { encoder_out, drive_out, torque_in, plant_in, poll } = &ports;
    announce_ready();
    ports.wait_for_peers(&stop)?;
    let cycles = cfg.cycles();
    tracing::info!(rig = %rig, cycles, rate_hz = cfg.rig().rate_hz, "hw-bridge: lockstep run starts");

    let fpga = LockstepFpga::start(cfg.drive(), cfg.period_s(), drive_out, plant_in, (stop.clone(), *poll))?;
    let link = ControllerLink { encoder_out, torque_in, stop: stop.clone(), poll: *poll, stale_frames: 0 };
    let mut cycle = LockstepCycle::new(fpga, link);
    let mut summary = RunSummary::default();
    for k in 0..cycles {
        heartbeat.beat(k);
        // `ftcctl status` works in lockstep too; a stop or resume takes effect at this boundary.
        requests.poll(|req| desk::apply(req, cycle.monitor_mut(), k));
        let step = cycle.step(k)?;
        summary.clamped_cycles += u64::from(step.write.dac.clamped.iter().any(|c| *c));
        summary.cycles = k + 1;
        let monitor = cycle.monitor();
        feed.push(Sample {
            k,
            counts: *monitor.counts(),
            state: monitor.state(),
            latency_ns: None,
            jitter_ns: None,
            held_by: monitor.held_by(k),
            clamped_cycles: summary.clamped_cycles,
        });
    }
    cycle.finish(cycles)?;
    summary.stale_frames = cycle.drive.stale_frames + cycle.control.stale_frames;
    if let MonitorState::SafeStop { since, cause, .. } = cycle.monitor().state() {
        summary.safe_stop = Some((since, cause.to_string()));
    }
    Ok(summary)
}
