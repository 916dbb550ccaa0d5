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
use crate::ports::{drive_frame, Ports};
use ftc_shared::config::RigConfig;
use ftc_shared::ipc::frames::{drive_kind, status, DriveFrame, EncoderFrame};
use ftc_shared::ipc::stream::Inlet;
use ftc_shared::model::dynamics::VecN;
use ftc_shared::monitor::deadline::{
    Action, Arrival, DeadlineMonitor, MonitorState, Policy, Recovery, StopCause,
};
use ftc_shared::platform::clock::monotonic_ns;
use ftc_shared::service::process::{announce_ready, start, Role, Started, StopFlag};
use ftc_shared::JOINTS;
use std::time::{Duration, Instant};

/// How long a peer may take to answer one lockstep cycle before the bridge gives up.
const PEER_TIMEOUT: Duration = Duration::from_secs(10);

/// What a run did.
#[derive(Debug, Default)]
pub struct RunSummary {
    pub cycles: u64,
    pub stale_frames: u64,
    pub clamped_cycles: u64,
    pub safe_stop: Option<(u64, String)>,
}

/// Waits for the frame of cycle `k`, discarding (and counting) older ones.
fn wait_for<T: std::fmt::Debug + Copy + iceoryx2::prelude::ZeroCopySend + 'static>(
    inlet: &Inlet<T>,
    peer: &'static str,
    k: u64,
    frame_k: impl Fn(&T) -> u64,
    stale: &mut u64,
    stop: &StopFlag,
) -> Result<T, BridgeError> {
    let start = Instant::now();
    loop {
        if stop.is_set() {
            return Err(BridgeError::Stopped { cycle: k });
        }
        match inlet.recv_timeout(Duration::from_millis(100), Duration::from_micros(20))? {
            Some(f) if frame_k(&f) == k => return Ok(f),
            Some(f) if frame_k(&f) < k => *stale += 1,
            Some(f) => return Err(BridgeError::FutureFrame { peer, expected: k, got: frame_k(&f) }),
            None if !inlet.has_publisher() => {
                return Err(BridgeError::PeerGone { peer, service: inlet.service().to_owned(), cycle: k })
            }
            None if start.elapsed() > PEER_TIMEOUT => {
                return Err(BridgeError::PeerTimeout { peer, cycle: k, waited_s: PEER_TIMEOUT.as_secs() })
            }
            None => {}
        }
    }
}

/// Runs the config's scenario in lockstep.
pub fn run(cfg: &RigConfig) -> Result<RunSummary, BridgeError> {
    let chain = cfg.chain::<JOINTS>()?;
    let (encoder, dac) = cfg.drive(&chain)?;
    let rig = &cfg.file.rig.name;
    let Started { stop, node, heartbeat, .. } = start(cfg, Role::Bridge)?;
    let ports = Ports::open(&node)?;
    let (bridge_desk, mut feed) = desk::desk(cfg.cycles(), cfg.file.rig.rate_hz);
    let mut requests =
        ftc_shared::ipc::bridge::relay(rig, stop.clone(), bridge_desk).map_err(BridgeError::Relay)?;
    let Ports { encoder_out, drive_out, torque_in, plant_in } = &ports;
    announce_ready();
    ports.wait_for_peers(&stop)?;
    let period = cfg.period_s();
    let cycles = cfg.cycles();
    tracing::info!(rig = %rig, cycles, rate_hz = cfg.file.rig.rate_hz, "hw-bridge: lockstep run starts");

    let mut summary = RunSummary::default();
    // Lockstep never misses a deadline; the monitor still decides on faults.
    let mut monitor = DeadlineMonitor::new(Policy { max_hold_cycles: 0, recovery: Recovery::Manual });
    let start_frame = DriveFrame {
        k: 0,
        t_sent_ns: monotonic_ns(),
        t_tick_ns: 0,
        period_s: period,
        applied_nm: [0.0; JOINTS],
        kind: drive_kind::START,
        brake: 0,
        clamped: 0,
        status: 0,
        dac_codes: [0; JOINTS],
        _reserved: [0],
    };
    drive_out.send(start_frame)?;
    let mut plant = wait_for(plant_in, "plant-sim", 0, |f| f.k, &mut summary.stale_frames, &stop)?;
    let (mut applied_prev, mut status_prev) = ([0.0; JOINTS], 0u32);
    for k in 0..cycles {
        heartbeat.beat(k);
        // `ftcctl status` works in lockstep too; a stop or resume takes effect at this boundary.
        requests.poll(|req| desk::apply(req, &mut monitor, k));
        if plant.fault != 0 {
            monitor.trip(k, StopCause::PlantFault);
        }
        let counts = encoder.latch(&VecN::from(plant.q));
        let t_latch_ns = monotonic_ns();
        encoder_out.send(EncoderFrame {
            k,
            t_latch_ns,
            applied_nm: applied_prev,
            counts,
            status: status_prev,
        })?;
        let torque = wait_for(torque_in, "controller-svc", k, |f| f.k, &mut summary.stale_frames, &stop)?;
        let (tau, brake) = match monitor.on_deadline(k, Arrival::OnTime(torque.tau_nm)) {
            Action::Apply(tau) => (VecN::from(tau), false),
            Action::Hold => (VecN::from(applied_prev), false),
            Action::SafeStop { .. } => (VecN::zeros(), true),
        };
        let dac_out = dac.write(&tau);
        let frame = drive_frame(k, 0, period, &dac_out, brake, 0);
        let st = frame.status;
        summary.clamped_cycles += u64::from(frame.clamped != 0);
        drive_out.send(frame)?;
        plant = wait_for(plant_in, "plant-sim", k + 1, |f| f.k, &mut summary.stale_frames, &stop)?;
        (applied_prev, status_prev) = (dac_out.applied_nm.into(), st);
        summary.cycles = k + 1;
        feed.push(Sample {
            k,
            counts: *monitor.counts(),
            state: monitor.state(),
            latency_ns: None,
            jitter_ns: None,
        });
    }
    encoder_out.send(EncoderFrame {
        k: cycles,
        t_latch_ns: monotonic_ns(),
        applied_nm: applied_prev,
        counts: encoder.latch(&VecN::from(plant.q)),
        status: status_prev | status::END,
    })?;
    if let MonitorState::SafeStop { since, cause, .. } = monitor.state() {
        summary.safe_stop = Some((since, cause.to_string()));
    }
    Ok(summary)
}
