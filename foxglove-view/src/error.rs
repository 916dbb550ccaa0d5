//! What can end the view, and its exit code: 2 for what the operator gave, 1 for the rest.

use ftc_shared::ipc::IpcError;

#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    #[error("--listen {0}: give HOST:PORT, e.g. 127.0.0.1:8765")]
    Listen(String),
    #[error("--config: {0}")]
    Config(String),
    #[error("cannot install the signal handlers: {0}")]
    Signals(String),
    #[error("rig {rig}: no rig of that name runs on this host after {waited_s} s (ftcctl up --rig {rig} …)")]
    NoRig { rig: String, waited_s: f64 },
    #[error("cannot serve on {addr}: {why}")]
    Serve { addr: String, why: String },
    #[error("Foxglove channel {topic}: {why}")]
    Channel { topic: String, why: String },
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

impl ViewError {
    pub fn exit_code(&self) -> u8 {
        match self {
            ViewError::Listen(_) | ViewError::Config(_) | ViewError::NoRig { .. } => 2,
            _ => 1,
        }
    }
}
