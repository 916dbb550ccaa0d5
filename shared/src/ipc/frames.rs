//! The payloads exchanged through iceoryx2 (DESIGN.md, "Processes"): `#[repr(C)]`, fixed-size,
//! `Copy`, with explicit versioned type names that every process agrees on. Every frame carries
//! the cycle number `k` and CLOCK_MONOTONIC timestamps (ns). Fields are ordered to leave no
//! padding, which `bytemuck::Pod` checks at compile time: a frame's bytes can be recorded and
//! read back (`run.mcap`).

use crate::emulation::plant::Plant;
use crate::model::dynamics::VecN;
use crate::platform::clock::monotonic_ns;
use crate::JOINTS;
use iceoryx2::prelude::*;

/// `EncoderFrame::status` and `TelemetryFrame::drive_status` bits: what the drive did in cycle k−1.
pub mod status {
    /// The drive held the previous torque (the controller's answer was late or missing).
    pub const HOLD: u32 = 1;
    /// At least one joint's command was clamped at its limit.
    pub const CLAMPED: u32 = 2;
    /// The drive is in safe stop (zero torque, brake).
    pub const SAFE_STOP: u32 = 4;
    /// The brake is applied.
    pub const BRAKE: u32 = 8;
    /// The run has ended; this frame carries no new measurement.
    pub const END: u32 = 16;
    /// Before the run: answer at once with zero torque and leave every state alone (it warms the
    /// IPC path: iceoryx2 maps a publisher's memory on the first receive).
    pub const WARMUP: u32 = 32;
    /// `DriveFrame` only: the controller's answer had not come by this cycle's deadline.
    pub const UNANSWERED: u32 = 64;
    /// `DriveFrame` only: the previous cycle's answer came after its deadline, before this
    /// cycle's tick (it was late, not missed).
    pub const PREV_LATE: u32 = 128;
    /// `EncoderFrame` only: the latched state is older than this tick (the emulated plant had not
    /// caught up after a stall): nothing new is measured; the controller coasts.
    pub const STALE_STATE: u32 = 512;
    /// `DriveFrame` only: the machine stalled — the bridge woke a period or more late before this
    /// cycle, or latched a plant state older than this tick.
    pub const STALL: u32 = 256;
}

/// `PlantFrame::flags`: how the plant reached the state it publishes.
pub mod plant_flags {
    /// No drive frame for the previous cycle had come: the state was integrated with the torque
    /// held from before (the bridge was late, stalled or gone).
    pub const NO_DRIVE: u32 = 1;
    /// The plant itself woke late (a stall of the machine) and caught up to this tick.
    pub const STALL: u32 = 2;
    /// Before the rig's clock: the arm at rest under its brake, waiting for the first drive frame.
    pub const UNCLOCKED: u32 = 4;
}

/// Bridge → controller, cycle k: the encoder registers latched at t_k and, like a DAC read-back,
/// the torque applied during cycle k−1.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
#[type_name("ftc::EncoderFrame/v1")]
pub struct EncoderFrame {
    pub k: u64,
    pub t_latch_ns: u64,
    pub applied_nm: [f64; JOINTS],
    pub counts: [i32; JOINTS],
    pub status: u32,
}

/// Controller → bridge, cycle k.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
#[type_name("ftc::TorqueFrame/v2")]
pub struct TorqueFrame {
    pub k: u64,
    /// The encoder latch time of cycle k, echoed (encoder → torque latency).
    pub t_latch_ns: u64,
    pub t_sent_ns: u64,
    /// Time the controller spent on the cycle.
    pub compute_ns: u64,
    pub tau_nm: [f64; JOINTS],
    /// `LawName::id` of the law that produced the torque.
    pub controller_id: u32,
    /// [`torque_flags`] bits.
    pub flags: u32,
}

impl EncoderFrame {
    /// A warm-up frame (`status::WARMUP`): latched before the run's clock, to be answered at once.
    pub fn is_warm_up(&self) -> bool {
        self.status & status::WARMUP != 0
    }

    /// A frame of the run's clock: neither a warm-up frame nor the one that says the run ended.
    pub fn is_a_cycle(&self) -> bool {
        self.status & (status::WARMUP | status::END) == 0
    }
}

impl TorqueFrame {
    /// The answer to a warm-up encoder frame (before the run's clock): no cycle's torque.
    pub fn is_warm_up(&self) -> bool {
        self.flags & torque_flags::WARMUP != 0
    }
}

/// `TorqueFrame::flags`.
pub mod torque_flags {
    /// The answer to a `WARMUP` encoder frame (before the run; recorders leave it out).
    pub const WARMUP: u32 = 1;
}

/// `DriveFrame::kind`.
pub mod drive_kind {
    /// Lockstep: send the initial state as PlantFrame{0}; nothing is integrated.
    pub const START: u32 = 0;
    /// Apply the torque for one period.
    pub const APPLY: u32 = 1;
}

/// Bridge → plant, cycle k: the torque the drives apply (after DAC, clamp, hold or safe stop).
/// `t_tick_ns` is the tick t_k = t_0 + k·T on CLOCK_MONOTONIC (realtime; 0 in lockstep): the plant
/// runs on the rig's clock from it, so its time at tick k is k·T.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
#[type_name("ftc::DriveFrame/v4")]
pub struct DriveFrame {
    pub k: u64,
    pub t_sent_ns: u64,
    pub t_tick_ns: u64,
    /// When the bridge took the controller's answer of cycle k (0: none came in time); the
    /// encoder → torque latency ends there. v4: new.
    pub t_answer_ns: u64,
    pub period_s: f64,
    pub applied_nm: [f64; JOINTS],
    pub kind: u32,
    /// Non-zero: the brake is applied.
    pub brake: u32,
    /// Bit i: joint i's command was clamped.
    pub clamped: u32,
    /// `status` bits of the drive for this cycle.
    pub status: u32,
    pub dac_codes: [i16; JOINTS],
    /// Why the drive is in safe stop, as `StopCause::wire` (0: not stopped, or no cause yet).
    /// v3: v2 had a reserved field here.
    pub stop_cause: u16,
}

/// Plant → bridge (and telemetry readers): the true state at t_k = k·T exactly (`t_s`), published
/// before tick k so the bridge latches the state at its tick. The true lumped disturbance of cycle
/// k−1 (Eq. 7, at its start, under its drive) rides along for telemetry only; the controller
/// never reads this service. `apply_delay_ns`: tick k−1 → the plant applying cycle k−1's torque
/// (realtime, stamped by the plant; the configured delay in lockstep).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
#[type_name("ftc::PlantFrame/v2")]
pub struct PlantFrame {
    pub k: u64,
    pub t_sent_ns: u64,
    pub apply_delay_ns: u64,
    pub t_s: f64,
    pub q: [f64; JOINTS],
    pub qd: [f64; JOINTS],
    pub phi_prev: [f64; JOINTS],
    /// Non-zero: the holding brake has the arm locked.
    pub locked: u32,
    /// Non-zero: the plant failed (diverged); the state is the last good one.
    pub fault: u32,
    /// [`plant_flags`] bits.
    pub flags: u32,
    /// Faults acting on each joint at `t_s` (MODEL.md Eq. 4–5), as the plant's schedule stood
    /// when the frame was sent: a live injection or clear shows from the next frame on.
    pub actuator_faults: [u8; JOINTS],
    pub _reserved: [u8; 4 - JOINTS],
}

impl PlantFrame {
    /// The plant's state as `PlantFrame{k}`, stamped now; `phi_prev` is cycle k−1's true φ,
    /// `apply_delay_ns` and `flags` say how the plant got here. plant-sim publishes it, and the
    /// in-process drive of `ftcctl sim` makes the same frame for its recording.
    pub fn of_plant(
        k: u64,
        plant: &Plant<JOINTS>,
        phi_prev: &VecN<JOINTS>,
        fault: bool,
        apply_delay_ns: u64,
        flags: u32,
    ) -> Self {
        let s = plant.state();
        PlantFrame {
            k,
            t_sent_ns: monotonic_ns(),
            apply_delay_ns,
            t_s: s.t,
            q: s.q.into(),
            qd: s.qd.into(),
            phi_prev: (*phi_prev).into(),
            locked: u32::from(plant.is_locked()),
            fault: u32::from(fault),
            flags,
            actuator_faults: plant.params().faults.active_per_joint(s.t),
            _reserved: [0; 4 - JOINTS],
        }
    }
}

/// `TelemetryFrame::switch_from` when the cycle is not the first under a new law.
pub const NO_SWITCH: u32 = u32::MAX;

/// Controller → readers, cycle k: everything the controller computed.
#[derive(
    Debug, Clone, Copy, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable, serde::Serialize,
)]
#[repr(C)]
#[type_name("ftc::TelemetryFrame/v4")]
pub struct TelemetryFrame {
    pub k: u64,
    pub t_s: f64,
    pub compute_ns: u64,
    /// Weight of the active law's torque (1 outside a blend).
    pub blend: f64,
    /// On a switch's first cycle: operator request sent → this cycle's torque sent, ns;
    /// `u64::MAX` for a scripted switch or no switch.
    pub switch_latency_ns: u64,
    pub q_des: [f64; JOINTS],
    pub q: [f64; JOINTS],
    pub qd: [f64; JOINTS],
    pub e: [f64; JOINTS],
    pub ed: [f64; JOINTS],
    pub sync: [f64; JOINTS],
    pub surface: [f64; JOINTS],
    pub phi_hat: [f64; JOINTS],
    pub tau_nm: [f64; JOINTS],
    pub controller_id: u32,
    /// Bit i: the ESO's fault flag on joint i.
    pub fault_bits: u32,
    /// On a switch's first cycle: `LawName::id` of the outgoing law; else [`NO_SWITCH`].
    pub switch_from: u32,
    /// 0 bumpless, 1 hard.
    pub switch_transfer: u32,
    /// The switch's blend length (0 for hard).
    pub blend_cycles: u32,
    /// [`telemetry_flags`] bits.
    pub flags: u32,
    /// The fault supervisor's state after this cycle: 0 when no supervisor runs the rig, else
    /// 1 nominal, 2 fault, 3 holding, 4 timing, 5 manual in the low byte and the fault's joints
    /// (bit i = joint i+1) in the next.
    pub supervisor: u32,
    /// On a switch's first cycle: why the supervisor asked for it (1 fault, 2 fault cleared,
    /// 3 timing, 4 timing healthy, 5 handed back); 0 for an operator's, a script's or no switch.
    pub switch_reason: u32,
}

/// Gateway A → recorder, cycle k of a controller on another host: when each hand-over of the
/// cycle happened, on each host's clock (`monitor::link`).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
#[type_name("ftc::LinkFrame/v1")]
pub struct LinkFrame {
    pub k: u64,
    pub handovers: crate::monitor::link::Handovers,
}

/// `TelemetryFrame::flags`.
pub mod telemetry_flags {
    /// The controller stood by (the drive was in safe stop).
    pub const STANDBY: u32 = 1;
    /// The reference was rejoining the trajectory after a safe stop (DESIGN.md, "Resume").
    pub const REJOIN: u32 = 2;
    /// Cycles had passed since the controller's previous frame (skipped or dropped periods).
    pub const GAP: u32 = 4;
}
