//! The bridge's own request-response service, `ftc/<rig>/bridge` (DESIGN.md, "Processes"):
//! status, report, resume, stop. Fixed-size `#[repr(C)]` requests and responses with a status
//! code and a human-readable message. The bridge answers between cycles, without blocking.
//!
//! A status is the rig's live snapshot, made off the cycle thread by the bridge's desk: counts,
//! state, latency percentiles (since the start and over the last [`RECENT_S`] s), the latency
//! histogram's buckets, safe stops by cause and the latest ones, and the machine's floor.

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

#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
#[type_name("ftc::BridgeRequest/v1")]
pub struct BridgeRequest {
    pub kind: u32,
    pub _reserved: u32,
}

const MESSAGE_BYTES: usize = 160;

/// Upper bounds (µs) of the encoder → torque latency histogram's buckets (`+Inf` is the count).
pub const LATENCY_BOUNDS_US: [f64; 10] =
    [20.0, 50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0, 10000.0, 20000.0];
/// The window of the `recent_latency_*` percentiles, seconds.
pub const RECENT_S: f64 = 5.0;
/// How many of the latest safe stops a status carries.
pub const RECENT_STOPS: usize = 4;
/// Safe-stop causes (`StopCause::CODES`).
pub const STOP_CAUSES: usize = crate::monitor::deadline::StopCause::CODES.len();

#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
#[type_name("ftc::BridgeResponse/v2")]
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
    /// Percentiles of the latencies of the last [`RECENT_S`] s (of the one before while the
    /// current window is young).
    pub recent_latency_p50_us: f64,
    pub recent_latency_p99_us: f64,
    pub recent_latency_max_us: f64,
    /// The on-time latencies the desk saw: cumulative counts at or below [`LATENCY_BOUNDS_US`],
    /// their count and sum (µs; the sum from the histogram's mean, within 0.1 %).
    pub latency_le: [u64; LATENCY_BOUNDS_US.len()],
    pub latency_count: u64,
    pub latency_sum_us: f64,
    /// The machine's floor as the bridge timed it before the run (real time; NaN in lockstep).
    pub floor_wake_jitter_p99_us: f64,
    pub floor_miss_ratio: f64,
    /// Cycles in which the DAC clamped a joint's torque.
    pub clamped_cycles: u64,
    /// Safe stops opened, by `StopCause::index`.
    pub stops_by_cause: [u64; STOP_CAUSES],
    /// The latest safe stops, newest first: their cycle, and `StopCause::index` + 1 (0: none).
    pub recent_stop_cycle: [u64; RECENT_STOPS],
    pub recent_stop_cause: [u32; RECENT_STOPS],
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
            recent_latency_p50_us: 0.0,
            recent_latency_p99_us: 0.0,
            recent_latency_max_us: 0.0,
            latency_le: [0; LATENCY_BOUNDS_US.len()],
            latency_count: 0,
            latency_sum_us: 0.0,
            floor_wake_jitter_p99_us: f64::NAN,
            floor_miss_ratio: f64::NAN,
            clamped_cycles: 0,
            stops_by_cause: [0; STOP_CAUSES],
            recent_stop_cycle: [0; RECENT_STOPS],
            recent_stop_cause: [0; RECENT_STOPS],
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
