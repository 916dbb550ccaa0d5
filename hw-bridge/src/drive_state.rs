//! The drive's state (DESIGN.md, "Safe stop"), one enum matched in one place, so no code path
//! can apply torque in safe stop.

use ftc_shared::dynamics::VecN;

/// Why the drive is in safe stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SafeStopCause {
    /// The controller sent a NaN or infinite torque.
    NonFiniteTorque { joint: usize },
    /// The plant reported a physics fault.
    PlantFault,
}

impl std::fmt::Display for SafeStopCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SafeStopCause::NonFiniteTorque { joint } => write!(f, "non-finite torque on joint {joint}"),
            SafeStopCause::PlantFault => f.write_str("plant fault"),
        }
    }
}

/// Enabled drives apply the command; a safe stop applies zero torque with the brake, latched.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DriveState {
    Enabled,
    SafeStop { since_cycle: u64, cause: SafeStopCause },
}

/// What the drive outputs for one cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriveCommand<const N: usize> {
    pub tau_nm: VecN<N>,
    pub brake: bool,
}

impl DriveState {
    /// The output for a command, given the state.
    pub fn output<const N: usize>(&self, command: &VecN<N>) -> DriveCommand<N> {
        match self {
            DriveState::Enabled => DriveCommand { tau_nm: *command, brake: false },
            DriveState::SafeStop { .. } => DriveCommand { tau_nm: VecN::zeros(), brake: true },
        }
    }

    /// Enters safe stop unless already there (the first cause is kept).
    pub fn trip(&mut self, cycle: u64, cause: SafeStopCause) {
        if *self == DriveState::Enabled {
            *self = DriveState::SafeStop { since_cycle: cycle, cause };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn safe_stop_applies_no_torque_and_latches_the_first_cause() {
        let mut s = DriveState::Enabled;
        let cmd = VecN::<3>::new(1.0, 2.0, 3.0);
        assert_eq!(s.output(&cmd), DriveCommand { tau_nm: cmd, brake: false });
        s.trip(7, SafeStopCause::NonFiniteTorque { joint: 2 });
        s.trip(9, SafeStopCause::PlantFault);
        assert_eq!(
            s,
            DriveState::SafeStop { since_cycle: 7, cause: SafeStopCause::NonFiniteTorque { joint: 2 } }
        );
        assert_eq!(s.output(&cmd), DriveCommand { tau_nm: VecN::zeros(), brake: true });
    }
}
