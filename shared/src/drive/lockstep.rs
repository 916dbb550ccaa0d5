//! The lockstep cycle (DESIGN.md, "Modes" and "One cycle"), over any [`Drive`] and any
//! [`ControlEnd`]: latch the encoders, hand `EncoderFrame{k}` to the controller, let the deadline
//! monitor decide on its torque, write the drive. The bridge runs it with the emulated FPGA and
//! the controller over iceoryx2; `ftcctl sim` with the in-process drive and controller. Nothing
//! here sleeps or reads a clock beyond the latch stamp: the run is deterministic.

use super::{Drive, DriveCommand, DriveTick, DriveWrite};
use crate::ipc::frames::{status, EncoderFrame};
use crate::model::dynamics::VecN;
use crate::monitor::deadline::{Action, Arrival, DeadlineMonitor, Policy, Recovery, StopCause, Torque};
use crate::platform::clock::monotonic_ns;
use crate::JOINTS;

/// Where the encoder frame goes and the torque comes from.
pub trait ControlEnd {
    type Error;
    /// What the controller answered beyond the torque (the torque frame, the law's output).
    type Answer;

    /// The controller's torque for `frame` (cycle `frame.k`), and its whole answer.
    fn torque(&mut self, frame: &EncoderFrame) -> Result<(Torque, Self::Answer), Self::Error>;

    /// The run ended: `frame` carries `END` and the last counts.
    fn end(&mut self, frame: &EncoderFrame) -> Result<(), Self::Error>;
}

/// What one lockstep cycle did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LockstepStep<A> {
    /// The encoder frame the controller got.
    pub frame: EncoderFrame,
    pub answer: A,
    /// The monitor's decision on its answer.
    pub action: Action,
    pub write: DriveWrite<JOINTS>,
}

/// The cycle and what it carries from one period to the next.
#[derive(Debug)]
pub struct LockstepCycle<D, C> {
    pub drive: D,
    pub control: C,
    monitor: DeadlineMonitor,
    /// The drive's read-back of the cycle before, for the next encoder frame.
    applied_prev: Torque,
    status_prev: u32,
}

impl<D: Drive<JOINTS>, C: ControlEnd> LockstepCycle<D, C>
where
    C::Error: From<D::Error>,
{
    /// Lockstep never misses a deadline; its monitor still decides on faults, trips and the
    /// operator's stop and resume (manual recovery).
    pub fn new(drive: D, control: C) -> Self {
        let monitor = DeadlineMonitor::new(Policy { max_hold_cycles: 0, recovery: Recovery::Manual });
        LockstepCycle { drive, control, monitor, applied_prev: [0.0; JOINTS], status_prev: 0 }
    }

    /// The monitor, for the operator's requests between cycles.
    pub fn monitor_mut(&mut self) -> &mut DeadlineMonitor {
        &mut self.monitor
    }

    pub fn monitor(&self) -> &DeadlineMonitor {
        &self.monitor
    }

    /// Cycle k: latch, the controller's torque, the monitor's decision, the drive.
    pub fn step(&mut self, k: u64) -> Result<LockstepStep<C::Answer>, C::Error> {
        let latched = self.drive.latch(DriveTick::at(k, 0))?;
        if latched.fault {
            self.monitor.trip(k, StopCause::PlantFault);
        }
        let frame = EncoderFrame {
            k,
            t_latch_ns: monotonic_ns(),
            applied_nm: self.applied_prev,
            counts: latched.counts,
            status: self.status_prev,
        };
        let (tau, answer) = self.control.torque(&frame)?;
        let tick = DriveTick { k, t_tick_ns: 0, t_answer_ns: monotonic_ns() };
        let action = self.monitor.on_deadline(k, Arrival::OnTime(tau));
        let command = match action {
            Action::Apply(tau) => DriveCommand::Torque(VecN::from(tau)),
            Action::Hold => DriveCommand::Torque(VecN::from(self.applied_prev)),
            Action::SafeStop { .. } => DriveCommand::Brake(self.monitor.stop_cause()),
        };
        let write = self.drive.write(tick, command, 0)?;
        self.applied_prev = write.dac.applied_nm.into();
        self.status_prev = write.status;
        Ok(LockstepStep { frame, answer, action, write })
    }

    /// After the last cycle, k: the controller hears the run ended, with the counts at k.
    pub fn finish(&mut self, k: u64) -> Result<(), C::Error> {
        let latched = self.drive.latch(DriveTick::at(k, 0))?;
        let frame = EncoderFrame {
            k,
            t_latch_ns: monotonic_ns(),
            applied_nm: self.applied_prev,
            counts: latched.counts,
            status: self.status_prev | status::END,
        };
        self.control.end(&frame)
    }
}
