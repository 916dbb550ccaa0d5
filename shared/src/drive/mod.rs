//! The drive interface (DESIGN.md, "Beyond this machine"): what a control cycle asks of the
//! hardware — latch the encoder counters at a tick, write the DAC or apply the brake — as a trait,
//! so the cycle does not know which drive it runs on. ftc has three: the emulated NI PXI FPGA over
//! iceoryx2 (`hw-bridge`, in lockstep and on the wall clock) and the in-process drive of
//! `ftcctl sim` ([`in_process`]); an EtherCAT or NI backend is one more implementation.
//!
//! [`lockstep`] is the lockstep cycle over a drive and a controller end, shared by the bridge and
//! `ftcctl sim`, so both run the same steps and give the same numbers.

pub mod in_process;
pub mod lockstep;

use crate::emulation::drive::DacOutput;
use crate::ipc::frames::{drive_kind, status, DriveFrame};
use crate::model::dynamics::VecN;
use crate::monitor::deadline::StopCause;
use crate::platform::clock::monotonic_ns;
use crate::JOINTS;

/// The tick of cycle k: when its encoders are latched (CLOCK_MONOTONIC ns; 0 in lockstep, which
/// has no wall clock); for a write, when the bridge took cycle k's answer (0: none came in time).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DriveTick {
    pub k: u64,
    pub t_tick_ns: u64,
    pub t_answer_ns: u64,
}

impl DriveTick {
    /// Cycle `k`'s tick, before any answer.
    pub fn at(k: u64, t_tick_ns: u64) -> Self {
        DriveTick { k, t_tick_ns, t_answer_ns: 0 }
    }
}

/// The encoder counters latched at a tick, and what the drive knows about them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Latched<const N: usize> {
    /// The counter registers (wrapping, as the hardware's).
    pub counts: [i32; N],
    /// The counts are the arm's at this tick (an emulated plant behind after a stall gives an
    /// older state: `false`).
    pub fresh: bool,
    /// How much older than the tick the latched state is (ns; 0 for a hardware latch).
    pub age_ns: u64,
    /// The plant reports a stall of its own (it woke late and caught up).
    pub stalled: bool,
    /// The drive or the plant reports a fault: the cycle must safe-stop.
    pub fault: bool,
}

/// What the drive is told to do for one cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DriveCommand<const N: usize> {
    /// This torque, through the DAC (quantised and clamped there).
    Torque(VecN<N>),
    /// Zero torque and the holding brake: the safe state, with why (`None`: the drive is not
    /// armed yet, or the run ended).
    Brake(Option<StopCause>),
}

impl<const N: usize> DriveCommand<N> {
    /// The torque the DAC is written with, and whether the brake is applied.
    pub fn dac_and_brake(self) -> (VecN<N>, bool) {
        match self {
            DriveCommand::Torque(tau) => (tau, false),
            DriveCommand::Brake(_) => (VecN::zeros(), true),
        }
    }

    /// The stop's cause as `DriveFrame::stop_cause` carries it (0: none).
    pub fn stop_cause(self) -> u16 {
        match self {
            DriveCommand::Brake(Some(cause)) => cause.wire(),
            _ => 0,
        }
    }
}

/// What the drive did with one cycle's command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriveWrite<const N: usize> {
    pub dac: DacOutput<N>,
    /// The drive's status register for the cycle (`ipc::frames::status` bits).
    pub status: u32,
    /// Why the drive brakes (`DriveCommand::stop_cause`).
    pub stop_cause: u16,
}

/// A drive: encoder latches and DAC writes, one of each per cycle, in that order.
pub trait Drive<const N: usize> {
    type Error;

    /// Latches the encoder counters at `tick`.
    fn latch(&mut self, tick: DriveTick) -> Result<Latched<N>, Self::Error>;

    /// Writes cycle `tick.k`'s command; `flags` (HOLD, UNANSWERED, PREV_LATE, STALL, END) add to
    /// the status bits the write itself sets (CLAMPED, SAFE_STOP, BRAKE).
    fn write(
        &mut self,
        tick: DriveTick,
        command: DriveCommand<N>,
        flags: u32,
    ) -> Result<DriveWrite<N>, Self::Error>;
}

/// The status bits of a write: `flags`, CLAMPED when a joint was clamped, SAFE_STOP and BRAKE for
/// the brake.
pub fn write_status<const N: usize>(dac: &DacOutput<N>, brake: bool, flags: u32) -> u32 {
    let mut st = flags;
    if dac.clamped.iter().any(|c| *c) {
        st |= status::CLAMPED;
    }
    if brake {
        st |= status::SAFE_STOP | status::BRAKE;
    }
    st
}

/// The clamped joints as a bit mask (bit i: joint i).
pub fn clamped_mask<const N: usize>(dac: &DacOutput<N>) -> u32 {
    dac.clamped.iter().enumerate().fold(0u32, |m, (i, c)| m | (u32::from(*c) << i))
}

/// Cycle k's drive frame, stamped now: the DAC's output, the status bits, the tick (0 in
/// lockstep), why it brakes (`stop_cause`). The bridge sends it to the plant; the in-process
/// drive of `ftcctl sim` makes the same frame for its recording.
pub fn drive_frame(
    tick: DriveTick,
    period_s: f64,
    dac: &DacOutput<JOINTS>,
    (brake, stop_cause): (bool, u16),
    flags: u32,
) -> DriveFrame {
    DriveFrame {
        k: tick.k,
        t_sent_ns: monotonic_ns(),
        t_tick_ns: tick.t_tick_ns,
        t_answer_ns: tick.t_answer_ns,
        period_s,
        applied_nm: dac.applied_nm.into(),
        kind: drive_kind::APPLY,
        brake: u32::from(brake),
        clamped: clamped_mask(dac),
        status: write_status(dac, brake, flags),
        dac_codes: dac.codes,
        stop_cause,
    }
}
