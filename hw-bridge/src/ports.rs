//! What both clocks of the bridge share: its ports on the rig's streams, waiting for the peers,
//! and the drive frame that carries one cycle's DAC output to the plant.

use crate::error::BridgeError;
use ftc_shared::emulation::drive::DacOutput;
use ftc_shared::ipc::frames::{drive_kind, status, DriveFrame, EncoderFrame, PlantFrame, TorqueFrame};
use ftc_shared::ipc::stream::{Inlet, Outlet, RigNode, Stream};
use ftc_shared::platform::clock::monotonic_ns;
use ftc_shared::platform::stop::StopFlag;
use ftc_shared::JOINTS;
use std::time::{Duration, Instant};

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

/// How long the bridge waits for its peers to come up.
const STARTUP_TIMEOUT: Duration = Duration::from_secs(30);

/// Waits until `inlet`'s stream has its publisher (the peer process is up).
fn wait_for_publisher<T: std::fmt::Debug + Copy + iceoryx2::prelude::ZeroCopySend + 'static>(
    inlet: &Inlet<T>,
    peer: &'static str,
    stop: &StopFlag,
) -> Result<(), BridgeError> {
    let start = Instant::now();
    let mut said = false;
    while !inlet.has_publisher() {
        if stop.is_set() {
            return Err(BridgeError::Stopped { cycle: 0 });
        }
        if start.elapsed() > STARTUP_TIMEOUT {
            return Err(BridgeError::PeerMissing {
                peer,
                service: inlet.service().to_owned(),
                waited_s: STARTUP_TIMEOUT.as_secs(),
            });
        }
        if !said {
            tracing::info!("waiting for {peer} on {}", inlet.service());
            said = true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(())
}
