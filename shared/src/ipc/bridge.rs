//! The bridge's own request-response service, `ftc/<rig>/bridge` (DESIGN.md, "Processes"):
//! status, report, resume, stop. Fixed-size `#[repr(C)]` requests and responses with a status
//! code and a human-readable message. The bridge answers between cycles, without blocking.

use crate::ipc::channel::{self, CallError, Relay};
use iceoryx2::prelude::*;
use std::time::Duration;

/// `BridgeRequest::kind`.
pub mod request {
    pub const STATUS: u32 = 1;
    pub const REPORT: u32 = 2;
    pub const RESUME: u32 = 3;
    pub const STOP: u32 = 4;
    /// The controller is stopping in order: a planned safe stop, reported as planned.
    pub const PLANNED_STOP: u32 = 5;
}

/// `BridgeResponse::code`.
pub mod code {
    pub const OK: u32 = 0;
    pub const REFUSED: u32 = 1;
    pub const UNKNOWN_REQUEST: u32 = 2;
}

/// `BridgeResponse::state`.
pub mod drive_state {
    pub const RUNNING: u32 = 0;
    pub const HOLDING: u32 = 1;
    pub const SAFE_STOP: u32 = 2;
    /// The run has not started: the bridge warms the IPC path and times the floor loop.
    pub const STARTING: u32 = 3;
}

#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("ftc::BridgeRequest/v1")]
pub struct BridgeRequest {
    pub kind: u32,
    pub _reserved: u32,
}

const MESSAGE_BYTES: usize = 160;

#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("ftc::BridgeResponse/v1")]
pub struct BridgeResponse {
    pub cycle: u64,
    pub cycles_total: u64,
    pub on_time: u64,
    pub late: u64,
    pub missed: u64,
    pub hold_cycles: u64,
    pub safe_stops: u64,
    pub overruns: u64,
    pub miss_ratio: f64,
    pub latency_p50_us: f64,
    pub latency_p99_us: f64,
    pub latency_max_us: f64,
    pub wake_jitter_p99_us: f64,
    pub rate_hz: f64,
    pub state: u32,
    pub code: u32,
    pub message: [u8; MESSAGE_BYTES],
}

impl BridgeResponse {
    /// An empty response with `code` and `message` (cut to fit, at a character boundary).
    pub fn new(code: u32, message: &str) -> Self {
        let mut r = BridgeResponse {
            cycle: 0,
            cycles_total: 0,
            on_time: 0,
            late: 0,
            missed: 0,
            hold_cycles: 0,
            safe_stops: 0,
            overruns: 0,
            miss_ratio: 0.0,
            latency_p50_us: 0.0,
            latency_p99_us: 0.0,
            latency_max_us: 0.0,
            wake_jitter_p99_us: 0.0,
            rate_hz: 0.0,
            state: 0,
            code,
            message: [0; MESSAGE_BYTES],
        };
        r.set_message(message);
        r
    }

    pub fn set_message(&mut self, message: &str) {
        let mut end = message.len().min(MESSAGE_BYTES);
        while !message.is_char_boundary(end) {
            end -= 1;
        }
        self.message = [0; MESSAGE_BYTES];
        self.message[..end].copy_from_slice(&message.as_bytes()[..end]);
    }

    pub fn message(&self) -> &str {
        let end = self.message.iter().position(|b| *b == 0).unwrap_or(MESSAGE_BYTES);
        std::str::from_utf8(&self.message[..end]).unwrap_or("")
    }
}

/// Serves `ftc/<rig>/bridge` from its own thread: `desk` answers what it can there (status and
/// report); the bridge's loop answers the rest with `Relay::poll`.
pub fn relay(
    rig: &str,
    stop: crate::platform::stop::StopFlag,
    desk: impl channel::Desk<BridgeRequest, BridgeResponse>,
) -> std::io::Result<Relay<BridgeRequest, BridgeResponse>> {
    Relay::spawn_with(
        rig,
        "bridge",
        "bridge",
        stop,
        || BridgeResponse::new(code::REFUSED, "the bridge is busy; ask again"),
        desk,
    )
}

/// Sends one request to the rig's bridge and waits up to `timeout` for its answer.
pub fn call(rig: &str, kind: u32, timeout: Duration) -> Result<BridgeResponse, CallError> {
    channel::call(rig, "bridge", BridgeRequest { kind, _reserved: 0 }, timeout)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_are_cut_at_character_boundaries() {
        let r = BridgeResponse::new(code::OK, &"é".repeat(200));
        assert!(r.message().len() <= MESSAGE_BYTES && r.message().chars().all(|c| c == 'é'));
        assert_eq!(BridgeResponse::new(code::REFUSED, "not in safe stop").message(), "not in safe stop");
    }
}
