//! `ftcctl sim`: plant and controller in one process, lockstep, through the same drive emulation
//! (encoder registers, DAC) that the bridge uses, so both paths produce the same numbers
//! (MODEL.md, "One control cycle").

use crate::controller::{Controller, CycleInput};
use crate::hot_swap::{ScriptedSwitch, SwitchRefusal, SwitchRequest, SwitchScript};
use crate::trace::TraceRow;
use ftc_shared::config::control::LawName;
use ftc_shared::config::{ConfigError, RigConfig};
use ftc_shared::emulation::plant::{DriveInput, Plant, PlantError};
use ftc_shared::model::dynamics::VecN;

/// Why a simulation stopped early.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("cycle {cycle}: {source}")]
    Plant { cycle: u64, source: PlantError },
    #[error(
        "cycle {cycle}: {law} commanded a non-finite torque on joint {joint}; the drive would refuse it"
    )]
    NonFiniteTorque { cycle: u64, law: LawName, joint: usize },
    #[error("the scripted switch {switch} was refused: {reason}")]
    Switch { switch: ScriptedSwitch, reason: SwitchRefusal },
    #[error("{0}")]
    Script(String),
}

/// Runs the config's scenario starting with `law`, switching as `script` says;
/// `progress(k, cycles)` is called every 1000 cycles.
pub fn simulate<const N: usize>(
    cfg: &RigConfig,
    law: LawName,
    script: &[ScriptedSwitch],
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Vec<TraceRow<N>>, SimError> {
    let mut script = SwitchScript::new(script.to_vec()).map_err(SimError::Script)?;
    let chain = cfg.chain::<N>()?;
    let (encoder, dac) = cfg.drive(&chain)?;
    let mut plant = Plant::new(cfg.plant_params(&chain)?, cfg.initial_state()?);
    let mut controller = Controller::<N>::from_config(cfg)?;
    controller.set_active(law);
    let period = cfg.period_s();
    let cycles = cfg.cycles();
    let mut rows = Vec::with_capacity(cycles as usize);
    let (mut applied_prev, mut clamped_prev) = (VecN::<N>::zeros(), false);
    // `[drive] apply_delay_us`: the previous torque acts this long into each period.
    let delay_s = cfg.apply_delay_s();
    let mut drive_prev = DriveInput { tau_nm: VecN::<N>::zeros(), brake: false };
    for k in 0..cycles {
        let counts = encoder.latch(&plant.state().q);
        let input =
            CycleInput { k, encoder_counts: counts, applied_prev_nm: applied_prev, integrate: !clamped_prev };
        if let Some(switch) = script.due(k) {
            let req = SwitchRequest {
                to: switch.to,
                transfer: switch.transfer,
                blend_cycles: 0,
                requested_ns: None,
            };
            controller.request_switch(req).map_err(|reason| SimError::Switch { switch, reason })?;
        }
        let out = controller.cycle(&input);
        if let Some(joint) = out.tau_nm.iter().position(|t| !t.is_finite()) {
            return Err(SimError::NonFiniteTorque { cycle: k, law: out.law, joint: joint + 1 });
        }
        let dac_out = dac.write(&out.tau_nm);
        let drive = DriveInput { tau_nm: dac_out.applied_nm, brake: false };
        let clamped = dac_out.clamped.iter().any(|c| *c);
        let phi_true =
            plant.true_disturbance(&drive).map_err(|source| SimError::Plant { cycle: k, source })?;
        rows.push(TraceRow::new(&out, &dac_out.applied_nm, clamped, &phi_true, &plant.state().q));
        plant
            .step_period(&drive_prev, &drive, delay_s, period)
            .map_err(|source| SimError::Plant { cycle: k, source })?;
        drive_prev = drive;
        (applied_prev, clamped_prev) = (dac_out.applied_nm, clamped);
        if k % 1000 == 999 {
            progress(k + 1, cycles);
        }
    }
    Ok(rows)
}
