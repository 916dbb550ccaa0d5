//! The in-process drive of `ftcctl sim`: the emulated FPGA's encoder registers and DAC on a plant
//! in the same process, one period per write — the same numbers as the bridge and plant-sim in
//! lockstep (MODEL.md, "One control cycle").

use super::{write_status, Drive, DriveCommand, DriveTick, DriveWrite, Latched};
use crate::emulation::drive::{Dac, Encoder};
use crate::emulation::plant::{DriveInput, Plant, PlantError};
use crate::model::dynamics::VecN;

/// A plant driven through the emulated registers.
#[derive(Debug)]
pub struct InProcessDrive<const N: usize> {
    plant: Plant<N>,
    encoder: Encoder<N>,
    dac: Dac<N>,
    period_s: f64,
    /// `[drive] apply_delay_us` (s): the previous torque acts this long into each period.
    apply_delay_s: f64,
    drive_prev: DriveInput<N>,
    last: Written<N>,
}

/// The plant as the last write found it, before it integrated the period (for the trace); before
/// the first write, the initial state and no disturbance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Written<const N: usize> {
    /// The true lumped disturbance φ under the written torque (Eq. 4).
    pub phi_true: VecN<N>,
    /// The joint angles the period started from.
    pub q: VecN<N>,
}

/// A plant step failed at cycle `cycle`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("cycle {cycle}: {source}")]
pub struct InProcessError {
    pub cycle: u64,
    pub source: PlantError,
}

impl<const N: usize> InProcessDrive<N> {
    pub fn new(plant: Plant<N>, encoder: Encoder<N>, dac: Dac<N>, period_s: f64, apply_delay_s: f64) -> Self {
        let drive_prev = DriveInput { tau_nm: VecN::zeros(), brake: false };
        let last = Written { phi_true: VecN::zeros(), q: plant.state().q };
        InProcessDrive { plant, encoder, dac, period_s, apply_delay_s, drive_prev, last }
    }

    /// What the last write found.
    pub fn last_write(&self) -> &Written<N> {
        &self.last
    }

    /// The plant: after a write, integrated to the next tick.
    pub fn plant(&self) -> &Plant<N> {
        &self.plant
    }
}

impl<const N: usize> Drive<N> for InProcessDrive<N> {
    type Error = InProcessError;

    fn latch(&mut self, _tick: DriveTick) -> Result<Latched<N>, InProcessError> {
        let counts = self.encoder.latch(&self.plant.state().q);
        Ok(Latched { counts, fresh: true, age_ns: 0, stalled: false, fault: false })
    }

    fn write(
        &mut self,
        tick: DriveTick,
        command: DriveCommand<N>,
        flags: u32,
    ) -> Result<DriveWrite<N>, InProcessError> {
        let (tau, brake) = command.dac_and_brake();
        let dac = self.dac.write(&tau);
        let drive = DriveInput { tau_nm: dac.applied_nm, brake };
        let fail = |source| InProcessError { cycle: tick.k, source };
        let phi_true = self.plant.true_disturbance(&drive).map_err(fail)?;
        self.last = Written { phi_true, q: self.plant.state().q };
        self.plant.step_period(&self.drive_prev, &drive, self.apply_delay_s, self.period_s).map_err(fail)?;
        self.drive_prev = drive;
        Ok(DriveWrite { dac, status: write_status(&dac, brake, flags), stop_cause: command.stop_cause() })
    }
}
