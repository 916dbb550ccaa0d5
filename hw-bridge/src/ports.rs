//! What both clocks of the bridge share: its ports on the rig's streams, waiting for the peers,
//! the drive frame that carries one cycle's DAC output to the plant, and the answers to
//! `ftcctl`'s requests.

use crate::deadline_monitor::{DeadlineMonitor, MonitorState, StopCause};
use crate::lockstep::{wait_for_publisher, BridgeError};
use ftc_shared::bridge_channel::{code, drive_state, request, BridgeRequest, BridgeResponse};
use ftc_shared::clock::monotonic_ns;
use ftc_shared::drive::DacOutput;
use ftc_shared::frames::{drive_kind, status, DriveFrame, EncoderFrame, PlantFrame, TorqueFrame};
use ftc_shared::ipc::{Inlet, Outlet, RigNode, Stream};
use ftc_shared::process::StopFlag;
use ftc_shared::stats::Durations;
use ftc_shared::JOINTS;

/// The bridge's four streams.
#[derive(Debug)]
pub struct Ports {
    pub encoder_out: Outlet<EncoderFrame>,
    pub drive_out: Outlet<DriveFrame>,
    pub torque_in: Inlet<TorqueFrame>,
    pub plant_in: Inlet<PlantFrame>,
}

impl Ports {
    pub fn open(node: &RigNode) -> Result<Self, BridgeError> {
        Ok(Ports {
            encoder_out: node.outlet(Stream::Encoder)?,
            drive_out: node.outlet(Stream::Drive)?,
            torque_in: node.inlet(Stream::Torque)?,
            plant_in: node.inlet(Stream::Plant)?,
        })
    }

    /// Waits until the plant and the controller publish.
    pub fn wait_for_peers(&self, stop: &StopFlag) -> Result<(), BridgeError> {
        wait_for_publisher(&self.plant_in, "plant-sim", stop)?;
        wait_for_publisher(&self.torque_in, "controller-svc", stop)
    }
}

/// One cycle's drive frame; `extra` status bits (HOLD, UNANSWERED, PREV_LATE, STALL) add to
/// CLAMPED, SAFE_STOP and BRAKE. `t_tick_ns` is the cycle's tick (0 in lockstep).
pub fn drive_frame(
    k: u64,
    t_tick_ns: u64,
    period_s: f64,
    dac: &DacOutput<JOINTS>,
    brake: bool,
    extra: u32,
) -> DriveFrame {
    let clamped = dac.clamped.iter().enumerate().fold(0u32, |m, (i, c)| m | (u32::from(*c) << i));
    let mut st = extra;
    if clamped != 0 {
        st |= status::CLAMPED;
    }
    if brake {
        st |= status::SAFE_STOP | status::BRAKE;
    }
    DriveFrame {
        k,
        t_sent_ns: monotonic_ns(),
        t_tick_ns,
        period_s,
        applied_nm: dac.applied_nm.into(),
        kind: drive_kind::APPLY,
        brake: u32::from(brake),
        clamped,
        status: st,
        dac_codes: dac.codes,
        _reserved: [0],
    }
}

/// Answers one request from `ftcctl` (status, report, resume, stop).
pub fn answer(
    req: &BridgeRequest,
    monitor: &mut DeadlineMonitor,
    k: u64,
    cycles: u64,
    rate_hz: f64,
    latency: &Durations,
    jitter: &Durations,
) -> BridgeResponse {
    let mut r = match req.kind {
        request::STATUS | request::REPORT => BridgeResponse::new(code::OK, ""),
        request::RESUME => match monitor.resume() {
            Ok(()) => {
                BridgeResponse::new(code::OK, &format!("resumed at cycle {k}; rejoining the trajectory"))
            }
            Err(e) => BridgeResponse::new(code::REFUSED, &format!("resume refused: {e}")),
        },
        request::STOP => {
            monitor.trip(k, StopCause::Operator);
            BridgeResponse::new(code::OK, &format!("operator stop at cycle {k}: zero torque, brake applied"))
        }
        request::PLANNED_STOP => {
            monitor.trip(k, StopCause::Planned);
            BridgeResponse::new(code::OK, &format!("planned stop at cycle {k}: zero torque, brake applied"))
        }
        other => return BridgeResponse::new(code::UNKNOWN_REQUEST, &format!("unknown request kind {other}")),
    };
    let c = monitor.counts();
    let (l, j) = (latency.percentiles_us(), jitter.percentiles_us());
    r.cycle = k;
    r.cycles_total = cycles;
    (r.on_time, r.late, r.missed, r.hold_cycles, r.safe_stops, r.overruns) =
        (c.on_time, c.late, c.missed, c.hold_cycles, c.safe_stops, c.overruns);
    r.miss_ratio = c.miss_ratio();
    (r.latency_p50_us, r.latency_p99_us, r.latency_max_us, r.wake_jitter_p99_us) =
        (l.p50, l.p99, l.max, j.p99);
    r.rate_hz = rate_hz;
    r.state = match monitor.state() {
        MonitorState::Running => drive_state::RUNNING,
        MonitorState::Holding { .. } => drive_state::HOLDING,
        MonitorState::SafeStop { .. } => drive_state::SAFE_STOP,
    };
    if r.message().is_empty() {
        if let MonitorState::SafeStop { since, cause, .. } = monitor.state() {
            r.set_message(&format!("safe stop since cycle {since}: {cause}"));
        }
    }
    r
}
