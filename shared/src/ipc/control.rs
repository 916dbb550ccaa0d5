//! The controller's request-response service, `ftc/<rig>/control` (DESIGN.md, "Hot swap"):
//! list, status, switch and reload. The law travels by name, so an unknown name reaches the
//! controller and is refused there with the list of valid ones.

use crate::ipc::channel::{self, read_text, write_text, CallError, ChannelServer, MESSAGE_BYTES};
use crate::ipc::IpcError;
use crate::JOINTS;
use iceoryx2::prelude::*;
use std::time::Duration;

/// `ControlRequest::kind`.
pub mod request {
    /// The laws and their parameters.
    pub const LIST: u32 = 1;
    /// Active law, cycle, mode, blend and the ESO's estimate.
    pub const STATUS: u32 = 2;
    /// Switch to `law` at the next cycle boundary; answered once it took effect.
    pub const SWITCH: u32 = 3;
    /// Reload the law parameters from the config file.
    pub const RELOAD: u32 = 4;
    /// Hand the law to the supervisor (`law` = "auto") or pin it ("manual").
    pub const SUPERVISE: u32 = 5;
}

/// Kinds of automatic switch counted, by the supervisor's reason (1 fault, 2 fault cleared,
/// 3 timing, 4 timing healthy, 5 handed back) at `reason − 1`.
pub const REASONS: usize = 5;

/// `ControlResponse::code`.
pub mod code {
    pub const OK: u32 = 0;
    /// The request was understood and refused; nothing changed.
    pub const REFUSED: u32 = 1;
    pub const UNKNOWN_REQUEST: u32 = 2;
    /// A switch to the law already active: nothing to do.
    pub const NO_CHANGE: u32 = 3;
    pub const MALFORMED: u32 = 4;
}

/// `ControlRequest::transfer`.
/// Kinds of switch counted: each law as the incoming one, bumpless or hard.
pub const SWITCH_KINDS: usize = 6;

/// The place of a switch to the law with wire code `law_id` by `transfer` in
/// [`ControlResponse::switches`].
pub fn switch_index(law_id: u8, transfer: u32) -> usize {
    usize::from(law_id) * 2 + usize::from(transfer == transfer::HARD)
}

pub mod transfer {
    /// The torque is blended from the outgoing to the incoming law.
    pub const BUMPLESS: u32 = 0;
    /// The incoming law's torque from the first cycle on.
    pub const HARD: u32 = 1;
}

/// `ControlResponse::state`.
pub mod state {
    /// Waiting for the bridge's first cycle, or the run ended.
    pub const IDLE: u32 = 0;
    pub const RUNNING: u32 = 1;
    pub const BLENDING: u32 = 2;
    /// The drive is in safe stop; the controller stands by.
    pub const STANDBY: u32 = 3;
}

/// Room for a law's name.
pub const LAW_BYTES: usize = 16;

#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
#[type_name("ftc::ControlRequest/v1")]
pub struct ControlRequest {
    /// CLOCK_MONOTONIC when sent: the controller measures the switch latency from it.
    pub t_sent_ns: u64,
    pub kind: u32,
    pub transfer: u32,
    /// Blend length of a bumpless switch; 0 = the config's `blend_cycles`.
    pub blend_cycles: u32,
    pub _reserved: u32,
    pub law: [u8; LAW_BYTES],
}

impl ControlRequest {
    pub fn new(kind: u32) -> Self {
        ControlRequest {
            t_sent_ns: crate::platform::clock::monotonic_ns(),
            kind,
            transfer: transfer::BUMPLESS,
            blend_cycles: 0,
            _reserved: 0,
            law: [0; LAW_BYTES],
        }
    }

    /// `supervise auto` (true) or `supervise manual`.
    pub fn supervise(auto: bool) -> Self {
        let mut r = ControlRequest::new(request::SUPERVISE);
        write_text(&mut r.law, if auto { "auto" } else { "manual" });
        r
    }

    pub fn switch(law: &str, hard: bool, blend_cycles: u32) -> Self {
        let mut r = ControlRequest::new(request::SWITCH);
        r.transfer = if hard { transfer::HARD } else { transfer::BUMPLESS };
        r.blend_cycles = blend_cycles;
        write_text(&mut r.law, law);
        r
    }

    /// The law's name; `None` if the bytes are not text.
    pub fn law(&self) -> Option<&str> {
        read_text(&self.law)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
#[type_name("ftc::ControlResponse/v3")]
pub struct ControlResponse {
    /// The controller's latest cycle; for a switch, the first cycle under the new law.
    pub cycle: u64,
    /// Switch: request sent → first torque under the new law, ns.
    pub latency_ns: u64,
    /// Switch: the controller's latest cycle when the request arrived.
    pub received_cycle: u64,
    pub t_s: f64,
    /// φ̂, the ESO's estimate of the lumped disturbance of Eq. 7 (rad/s²).
    pub phi_hat: [f64; JOINTS],
    /// The latest cycle's reference q_d, measured q and e = q_d − q (rad).
    pub q_des: [f64; JOINTS],
    pub q: [f64; JOINTS],
    pub e: [f64; JOINTS],
    /// The latest cycle's commanded torque, and what the drive applied in the cycle before (its
    /// DAC read-back), N·m.
    pub tau_nm: [f64; JOINTS],
    pub tau_applied_nm: [f64; JOINTS],
    /// The ESO's fault-detection thresholds on φ̂ (`[eso] fault_upper / fault_lower`; NaN unset).
    pub phi_upper: [f64; JOINTS],
    pub phi_lower: [f64; JOINTS],
    /// Weight of the active law's torque (1 outside a blend).
    pub blend: f64,
    /// Switches that took effect since the controller started (scripted and asked for), at
    /// [`switch_index`]`(to, transfer)`.
    pub switches: [u64; SWITCH_KINDS],
    /// Periods the controller saw no frame for (skipped or dropped), since it started.
    pub gap_cycles: u64,
    /// The supervisor's automatic switches since the controller started, by reason.
    pub auto_switches: [u64; REASONS],
    pub code: u32,
    /// `LawName::id` of the active law (after a switch: the incoming one).
    pub active: u32,
    /// For a switch: the law it switched from.
    pub from: u32,
    pub state: u32,
    /// 0 lockstep, 1 realtime.
    pub mode: u32,
    pub blend_cycles: u32,
    /// The supervisor's state (`TelemetryFrame::supervisor`'s code; 0: no supervisor).
    pub supervisor: u32,
    /// The reason code of its last automatic switch (0: none yet).
    pub last_reason: u32,
    pub message: [u8; MESSAGE_BYTES],
}

impl ControlResponse {
    pub fn new(code: u32, message: &str) -> Self {
        let mut r = ControlResponse {
            cycle: 0,
            latency_ns: 0,
            received_cycle: 0,
            t_s: 0.0,
            phi_hat: [0.0; JOINTS],
            q_des: [0.0; JOINTS],
            q: [0.0; JOINTS],
            e: [0.0; JOINTS],
            tau_nm: [0.0; JOINTS],
            tau_applied_nm: [0.0; JOINTS],
            phi_upper: [f64::NAN; JOINTS],
            phi_lower: [f64::NAN; JOINTS],
            blend: 1.0,
            switches: [0; SWITCH_KINDS],
            gap_cycles: 0,
            auto_switches: [0; REASONS],
            code,
            active: 0,
            from: 0,
            state: state::IDLE,
            mode: 0,
            blend_cycles: 0,
            supervisor: 0,
            last_reason: 0,
            message: [0; MESSAGE_BYTES],
        };
        r.set_message(message);
        r
    }

    pub fn set_message(&mut self, message: &str) {
        write_text(&mut self.message, message);
    }

    pub fn message(&self) -> &str {
        read_text(&self.message).unwrap_or("")
    }
}

/// A control request taken and not yet answered.
pub type Pending = channel::Pending<ControlRequest, ControlResponse>;

/// The controller's end of `ftc/<rig>/control`.
pub type ControlServer = ChannelServer<ControlRequest, ControlResponse>;

/// Serves `ftc/<rig>/control`.
pub fn serve(node: &Node<ipc::Service>, rig: &str) -> Result<ControlServer, IpcError> {
    ChannelServer::new(node, rig, "control")
}

/// Sends one request to the rig's controller and waits up to `timeout` for its answer.
pub fn call(rig: &str, request: ControlRequest, timeout: Duration) -> Result<ControlResponse, CallError> {
    channel::call_stamped(rig, "control", request, timeout, |r| {
        r.t_sent_ns = crate::platform::clock::monotonic_ns()
    })
}
