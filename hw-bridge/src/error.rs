//! Why a bridge run stopped (lockstep and real time alike).

use ftc_shared::config::ConfigError;
use ftc_shared::ipc::IpcError;
use ftc_shared::service::process::StartError;

/// Why a bridge run stopped.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(transparent)]
    Start(#[from] StartError),
    #[error("{peer} did not come up within {waited_s} s (no publisher on {service})")]
    PeerMissing { peer: &'static str, service: String, waited_s: u64 },
    #[error("{peer} went away at cycle {cycle} (no publisher on {service})")]
    PeerGone { peer: &'static str, service: String, cycle: u64 },
    #[error("{peer} did not answer cycle {cycle} within {waited_s} s")]
    PeerTimeout { peer: &'static str, cycle: u64, waited_s: u64 },
    #[error("{peer} answered cycle {expected} with a frame for cycle {got}")]
    FutureFrame { peer: &'static str, expected: u64, got: u64 },
    #[error("stopped by signal at cycle {cycle}")]
    Stopped { cycle: u64 },
    #[error("cannot start the thread serving ftc/<rig>/bridge: {0}")]
    Relay(std::io::Error),
}
