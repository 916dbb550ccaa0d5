//! What both clocks of the bridge share: its ports on the rig's streams and waiting for the peers
//! (to come up, and in lockstep for each frame).

use crate::error::BridgeError;
use ftc_shared::ipc::frames::{DriveFrame, EncoderFrame, PlantFrame, TorqueFrame};
use ftc_shared::ipc::stream::{Inlet, Outlet, RigNode, Stream};
use ftc_shared::platform::stop::StopFlag;
use std::time::{Duration, Instant};

/// The bridge's four streams.
#[derive(Debug)]
pub struct Ports {
    pub encoder_out: Outlet<EncoderFrame>,
    pub drive_out: Outlet<DriveFrame>,
    pub torque_in: Inlet<TorqueFrame>,
    pub plant_in: Inlet<PlantFrame>,
    /// How long a wait for a due frame polls before it blocks (`[realtime.bridge] poll_us`).
    pub poll: Duration,
}

impl Ports {
    pub fn open(node: &RigNode, poll: Duration) -> Result<Self, BridgeError> {
        Ok(Ports {
            encoder_out: node.outlet(Stream::Encoder)?,
            drive_out: node.outlet(Stream::Drive)?,
            torque_in: node.inlet(Stream::Torque)?,
            plant_in: node.inlet(Stream::Plant)?,
            poll,
        })
    }

    /// Waits until the plant and the controller publish.
    pub fn wait_for_peers(&self, stop: &StopFlag) -> Result<(), BridgeError> {
        wait_for_publisher(&self.plant_in, "plant-sim", stop)?;
        wait_for_publisher(&self.torque_in, "controller-svc", stop)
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

/// How long a peer may take to answer one lockstep cycle before the bridge gives up.
const PEER_TIMEOUT: Duration = Duration::from_secs(10);

/// Waits for the frame of cycle `k` (polling for `poll` first), discarding (and counting) older
/// ones.
pub fn wait_for<T: std::fmt::Debug + Copy + iceoryx2::prelude::ZeroCopySend + 'static>(
    inlet: &Inlet<T>,
    peer: &'static str,
    (k, frame_k): (u64, impl Fn(&T) -> u64),
    stale: &mut u64,
    (stop, poll): (&StopFlag, Duration),
) -> Result<T, BridgeError> {
    let start = Instant::now();
    loop {
        if stop.is_set() {
            return Err(BridgeError::Stopped { cycle: k });
        }
        match inlet.recv_timeout(Duration::from_millis(100), poll)? {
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
