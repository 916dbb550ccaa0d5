//! What both clocks of the bridge share: its ports on the rig's streams, waiting for the peers,
//! and the drive frame that carries one cycle's DAC output to the plant.

use crate::lockstep::{wait_for_publisher, BridgeError};
use ftc_shared::clock::monotonic_ns;
use ftc_shared::drive::DacOutput;
use ftc_shared::frames::{drive_kind, status, DriveFrame, EncoderFrame, PlantFrame, TorqueFrame};
use ftc_shared::ipc::{Inlet, Outlet, RigNode, Stream};
use ftc_shared::process::StopFlag;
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
