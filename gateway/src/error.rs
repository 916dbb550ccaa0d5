//! What stops a gateway, what ends one of its threads, and why a request gets no answer: one
//! enum each, with variants that say what went wrong. The process's exit code follows from the
//! variant (2: the command line or the zenoh config is wrong; 1: the rig, the link or the machine
//! failed), as ftcctl's do.

use ftc_shared::ipc::channel::CallError;
use ftc_shared::ipc::IpcError;
use std::path::PathBuf;

/// Why the gateway process stops with an error.
#[derive(Debug, thiserror::Error)]
pub enum GatewayError {
    #[error("cannot install the signal handlers: {0}")]
    Signals(#[source] std::io::Error),
    #[error("zenoh config {}: {why}", path.display())]
    ConfigFile { path: PathBuf, why: String },
    #[error("zenoh config {key} = {value}: {why}")]
    ConfigKey { key: &'static str, value: String, why: String },
    #[error("zenoh: {0}")]
    Session(String),
    #[error("{key}: {why}")]
    Zenoh { key: String, why: String },
    #[error("cannot look for rig {rig} on this host: {source}")]
    LookUp { rig: String, source: IpcError },
    #[error("rig {rig} did not appear on this host within {wait_s} s")]
    NoRig { rig: String, wait_s: f64 },
    #[error("no gateway of rig {rig} answered at {at} within {wait_s} s")]
    NoRigGateway { rig: String, at: String, wait_s: f64 },
    #[error("{key}: the rig's gateway answered no status ({why})")]
    BadStatus { key: String, why: serde_json::Error },
    #[error("the rig's gateway carries frames of {theirs:?} bytes, this build {ours:?}: both hosts need one ftc build")]
    OtherBuild { theirs: [usize; 5], ours: [usize; 5] },
    #[error("cannot start a thread: {0}")]
    Thread(#[source] std::io::Error),
    #[error("the cycle's UDP socket at {addr}: {source} (--cycle-udp ADDR:PORT binds it elsewhere, --cycle-on-zenoh keeps the cycle on zenoh)")]
    CycleUdp { addr: std::net::SocketAddr, source: std::io::Error },
    #[error("the zenoh endpoint {listen} has no address and port to bind the cycle's UDP socket beside: give one with --cycle-udp ADDR:PORT, or keep the cycle on zenoh with --cycle-on-zenoh")]
    CycleUdpBind { listen: String },
    #[error("the rig's gateway has its cycle on UDP at {bound} but told no key for it: both hosts need one ftc build")]
    CycleUdpKey { bound: std::net::SocketAddr },
    #[error("the rig's gateway has its cycle on UDP at {bound}, but {connect} names no host to send to")]
    CycleUdpTarget { bound: std::net::SocketAddr, connect: String },
    #[error("{thread}: {end}")]
    ThreadEnded { thread: String, end: ThreadEnd },
}

impl GatewayError {
    /// 2 when what the gateway was asked for is wrong, 1 when the world failed it.
    pub fn exit_code(&self) -> u8 {
        match self {
            GatewayError::ConfigFile { .. }
            | GatewayError::ConfigKey { .. }
            | GatewayError::OtherBuild { .. }
            | GatewayError::CycleUdpBind { .. }
            | GatewayError::CycleUdpKey { .. } => 2,
            _ => 1,
        }
    }
}

/// How a carrying or channel thread ended before the gateway was stopped.
#[derive(Debug, thiserror::Error)]
pub enum ThreadEnd {
    #[error("ended")]
    Returned,
    #[error("panicked")]
    Panicked,
    #[error(transparent)]
    Failed(#[from] CarryError),
}

/// Why a thread that carries a stream or a channel gives up.
#[derive(Debug, thiserror::Error)]
pub enum CarryError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("{source} (is the process that produces '{stream}' running on this host too?)")]
    ProducedHere { stream: &'static str, source: IpcError },
    #[error("{key}: {why}")]
    Zenoh { key: String, why: String },
    #[error("{key}: the local publisher refused a frame: {source}")]
    Publish { key: String, source: IpcError },
    #[error("{key}: the cycle's UDP socket failed: {source}")]
    Udp { key: String, source: std::io::Error },
}

impl CarryError {
    /// What zenoh said about `key`.
    pub fn zenoh(key: &str, e: impl std::fmt::Display) -> Self {
        CarryError::Zenoh { key: key.to_owned(), why: e.to_string() }
    }
}

/// Why a request carried across the link has no answer.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("{key}: {why}")]
    Query { key: String, why: String },
    #[error("no gateway answered {key}")]
    NoAnswer { key: String },
    #[error("a {got}-byte answer is no {channel} response")]
    WrongSize { got: usize, channel: &'static str },
    #[error("{0}")]
    Refused(String),
}

/// Why a query to a channel's host gets an error reply instead of a response.
#[derive(Debug, thiserror::Error)]
pub enum QueryError {
    #[error("refused by the gateway: {got} bytes is no {channel} request ({want} bytes)")]
    WrongSize { got: usize, channel: &'static str, want: usize },
    #[error("refused by the gateway: not a {channel} request kind")]
    UnknownKind { channel: &'static str },
    #[error(transparent)]
    Unanswered(#[from] CallError),
}
