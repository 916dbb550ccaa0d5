//! `ftcctl sim`: plant and controller in one process, lockstep, through the same drive emulation
//! (encoder registers, DAC) that the bridge uses, so both paths produce the same numbers
//! (MODEL.md, "One control cycle").

use crate::control::controller::{Controller, CycleOutput};
use crate::control::hot_swap::{ScriptedSwitch, SwitchRefusal, SwitchRequest, SwitchScript};
use crate::recording::trace::TraceRow;
use crate::recording::{McapLog, RecordError};
use crate::service::telemetry;
use ftc_shared::config::control::{ControlChoice, LawName};
use ftc_shared::config::{ConfigError, RigConfig};
use ftc_shared::drive::in_process::{InProcessDrive, InProcessError};
use ftc_shared::drive::lockstep::{ControlEnd, LockstepCycle};
use ftc_shared::drive::{drive_frame, DriveTick};
use ftc_shared::emulation::plant::{Plant, PlantError};
use ftc_shared::ipc::frames::{status, EncoderFrame, PlantFrame, TorqueFrame};
use ftc_shared::model::dynamics::VecN;
use ftc_shared::monitor::deadline::Torque;
use ftc_shared::platform::clock::monotonic_ns;
use ftc_shared::JOINTS;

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
    #[error(transparent)]
    Record(#[from] RecordError),
}

/// The in-process controller as the cycle's controller end: the scripted switches at their
/// cycle, then the law (as controller-svc answers, [`Controller::answer`]); its whole output and
/// its compute time are the answer (for the trace and the recording).
struct InProcessControl {
    controller: Controller<JOINTS>,
    script: SwitchScript,
}

impl ControlEnd for InProcessControl {
    type Error = SimError;
    type Answer = (CycleOutput<JOINTS>, u64);

    fn torque(&mut self, frame: &EncoderFrame) -> Result<(Torque, Self::Answer), SimError> {
        let t0 = monotonic_ns();
        let k = frame.k;
        if let Some(switch) = self.script.due(k) {
            let req = SwitchRequest {
                to: switch.to,
                transfer: switch.transfer,
                blend_cycles: 0,
                requested_ns: None,
            };
            self.controller
                .request_operator_switch(req)
                .map_err(|reason| SimError::Switch { switch, reason })?;
        }
        let out = self.controller.answer(frame);
        if let Some(joint) = out.tau_nm.iter().position(|t| !t.is_finite()) {
            return Err(SimError::NonFiniteTorque { cycle: k, law: out.law, joint: joint + 1 });
        }
        Ok((out.tau_nm.into(), (out, monotonic_ns() - t0)))
    }

    fn end(&mut self, _frame: &EncoderFrame) -> Result<(), SimError> {
        Ok(())
    }
}

impl From<InProcessError> for SimError {
    fn from(e: InProcessError) -> Self {
        SimError::Plant { cycle: e.cycle, source: e.source }
    }
}

/// `cfg` run by `choice` (`[controller] active`): a fixed law, or the supervisor — which needs
/// the ESO's thresholds, and says so naming the key.
pub fn with_choice(cfg: &RigConfig, choice: ControlChoice) -> Result<RigConfig, ConfigError> {
    cfg.edit(|f| {
        if let Some(ctl) = f.controller.as_mut() {
            ctl.active = choice;
        }
    })
}

/// Runs the config's scenario with `choice` (a law, or the supervisor from its nominal law),
/// switching as `script` says, on the lockstep cycle the bridge runs
/// (`ftc_shared::drive::lockstep`) with the in-process drive;
/// `progress(k, cycles)` is called every 1000 cycles. With `record`, every cycle's five frames
/// go into it — the frames the three processes of `ftcctl up` would publish.
pub fn simulate(
    cfg: &RigConfig,
    choice: impl Into<ControlChoice>,
    script: &[ScriptedSwitch],
    progress: &mut dyn FnMut(u64, u64),
    mut record: Option<&mut McapLog>,
) -> Result<Vec<TraceRow<JOINTS>>, SimError> {
    let script = SwitchScript::new(script.to_vec()).map_err(SimError::Script)?;
    let cfg = &with_choice(cfg, choice.into())?;
    let (encoder, dac) = cfg.drive();
    let plant = Plant::new(cfg.plant_params().clone(), cfg.initial_state());
    let drive = InProcessDrive::new(plant, encoder, dac, cfg.period_s(), cfg.apply_delay_s());
    let controller = Controller::from_config(cfg)?;
    let control = InProcessControl { controller, script };
    let mut cycle = LockstepCycle::new(drive, control);
    let cycles = cfg.cycles();
    let delay_ns = u64::from(cfg.file().drive.apply_delay_us) * 1000;
    if let Some(log) = record.as_deref_mut() {
        log.record(&PlantFrame::of_plant(0, cycle.drive.plant(), &VecN::zeros(), false, 0, 0), 0)?;
    }
    let mut rows = Vec::with_capacity(cycles as usize);
    for k in 0..cycles {
        let step = cycle.step(k)?;
        let (out, compute_ns) = &step.answer;
        let written = cycle.drive.last_write();
        let dac = &step.write.dac;
        let clamped = dac.clamped.iter().any(|c| *c);
        rows.push(TraceRow::new(out, &dac.applied_nm, clamped, &written.phi_true, &written.q));
        if let Some(log) = record.as_deref_mut() {
            let torque = TorqueFrame {
                k,
                t_latch_ns: step.frame.t_latch_ns,
                t_sent_ns: monotonic_ns(),
                compute_ns: *compute_ns,
                tau_nm: out.tau_nm.into(),
                controller_id: u32::from(out.law.id()),
                flags: 0,
            };
            let brake = step.write.status & status::BRAKE != 0;
            let stop = (brake, step.write.stop_cause);
            let drive = drive_frame(
                DriveTick { k, t_tick_ns: 0, t_answer_ns: torque.t_sent_ns },
                cfg.period_s(),
                dac,
                stop,
                0,
            );
            let plant =
                PlantFrame::of_plant(k + 1, cycle.drive.plant(), &written.phi_true, false, delay_ns, 0);
            log.record(&step.frame, 0)?;
            log.record(&torque, 0)?;
            log.record(&telemetry::frame(out, *compute_ns, None), 0)?;
            log.record(&drive, 0)?;
            log.record(&plant, 0)?;
        }
        if k % 1000 == 999 {
            progress(k + 1, cycles);
        }
    }
    cycle.finish(cycles)?;
    Ok(rows)
}
