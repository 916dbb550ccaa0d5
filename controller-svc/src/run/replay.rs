//! `ftcctl replay`: a recorded run's encoder frames, in order, into a controller, and how far its
//! torques are from the recorded ones. The plant does not react: the controller sees exactly
//! what the recorded controller saw, so replaying a run with its own law and config gives its
//! torques bit for bit, and another law answers "what would it have commanded on that input"
//! (open loop). The drive and plant frames in the outputs are the recording's.

use crate::control::controller::Controller;
use crate::control::hot_swap::{SwitchRefusal, SwitchRequest, Transfer};
use crate::recording::trace::TraceRow;
use crate::recording::{McapLog, ReadError, RecordError, Recording};
use crate::service::telemetry;
use ftc_shared::config::control::{ControlChoice, LawName};
use ftc_shared::config::{ConfigError, RigConfig};
use ftc_shared::ipc::frames::{DriveFrame, EncoderFrame, PlantFrame, TelemetryFrame, TorqueFrame, NO_SWITCH};
use ftc_shared::platform::clock::monotonic_ns;
use ftc_shared::JOINTS;
use serde::Serialize;
use std::collections::BTreeMap;

/// Why a replay stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error("{path}: no encoder frames to replay")]
    Empty { path: String },
    #[error("{path}: encoder frame {k} follows frame {prev}: the recording is out of order")]
    OutOfOrder { path: String, prev: u64, k: u64 },
    #[error("the recorded switch at cycle {cycle} to {to} was refused: {reason}")]
    Switch { cycle: u64, to: LawName, reason: SwitchRefusal },
}

/// A recorded run, read back.
#[derive(Clone, Debug)]
pub struct RecordedRun {
    pub encoder: Vec<EncoderFrame>,
    pub torque: Vec<TorqueFrame>,
    pub drive: Vec<DriveFrame>,
    pub plant: Vec<PlantFrame>,
    pub telemetry: Vec<TelemetryFrame>,
    pub metadata: BTreeMap<String, String>,
}

impl RecordedRun {
    /// Every stream of `rec`, checked to be ftc's with this build's frames; the encoder frames
    /// must come in cycle order. Of a truncated recording, the cycles it holds whole.
    pub fn read(rec: &Recording) -> Result<Self, ReplayError> {
        rec.check_ftc()?;
        let mut run = RecordedRun {
            encoder: rec.frames()?,
            torque: rec.frames()?,
            drive: rec.frames()?,
            plant: rec.frames()?,
            telemetry: rec.frames()?,
            metadata: rec.metadata()?,
        };
        if rec.is_truncated() {
            run.keep_whole_cycles();
        }
        let path = rec.path().display().to_string();
        if run.encoder.is_empty() {
            return Err(ReplayError::Empty { path });
        }
        for w in run.encoder.windows(2) {
            if w[1].k <= w[0].k {
                return Err(ReplayError::OutOfOrder { path, prev: w[0].k, k: w[1].k });
            }
        }
        Ok(run)
    }

    /// A recording cut short ends its streams at different cycles (its recorder takes each
    /// stream's frames in turn): keeps the cycles whose every part is in, a cycle's row also
    /// needing the next drive frame (its status) and the next plant frame (its true φ).
    fn keep_whole_cycles(&mut self) {
        let last = |k: Option<u64>| k.unwrap_or(0);
        let whole = last(self.encoder.last().map(|f| f.k))
            .min(last(self.torque.last().map(|f| f.k)))
            .min(last(self.telemetry.last().map(|f| f.k)))
            .min(last(self.drive.last().map(|f| f.k)).saturating_sub(1))
            .min(last(self.plant.last().map(|f| f.k)).saturating_sub(1));
        self.encoder.retain(|f| f.k <= whole);
        self.torque.retain(|f| f.k <= whole);
        self.telemetry.retain(|f| f.k <= whole);
        self.drive.retain(|f| f.k <= whole + 1);
        self.plant.retain(|f| f.k <= whole + 1);
    }

    /// The law the run started with (its first telemetry or torque frame).
    pub fn first_law(&self) -> Option<LawName> {
        let id = self
            .telemetry
            .first()
            .map(|t| t.controller_id)
            .or(self.torque.first().map(|t| t.controller_id))?;
        u8::try_from(id).ok().and_then(LawName::from_id)
    }

    /// What ran the rig: the supervisor when the first telemetry frame carries its state, else
    /// the first law.
    pub fn first_choice(&self) -> Option<ControlChoice> {
        match self.telemetry.first() {
            Some(t) if t.supervisor != 0 => Some(ControlChoice::Supervisor),
            _ => self.first_law().map(ControlChoice::from),
        }
    }

    /// The switches the telemetry marks, at the first cycle under each new law; the supervisor's
    /// own are left out (a replayed supervisor decides them again).
    pub fn switches(&self) -> Vec<RecordedSwitch> {
        self.telemetry
            .iter()
            .filter(|t| t.switch_from != NO_SWITCH && t.switch_reason == 0)
            .filter_map(|t| {
                let to = u8::try_from(t.controller_id).ok().and_then(LawName::from_id)?;
                let transfer = if t.switch_transfer == 1 { Transfer::Hard } else { Transfer::Bumpless };
                Some(RecordedSwitch { cycle: t.k, to, transfer, blend_cycles: t.blend_cycles })
            })
            .collect()
    }
}

/// A switch as the recording shows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RecordedSwitch {
    /// The first cycle under the new law.
    pub cycle: u64,
    pub to: LawName,
    pub transfer: Transfer,
    pub blend_cycles: u32,
}

/// What the replayed controller answered.
#[derive(Clone, Debug, Default)]
pub struct Replayed {
    pub torque: Vec<TorqueFrame>,
    pub telemetry: Vec<TelemetryFrame>,
}

/// Feeds `run`'s encoder frames into the in-process controller of `cfg`, run by `law` (a law or
/// the supervisor) and taking `switches` at their cycles. The supervisor's timing rule sees the
/// apply delay the recording measured (its torque frames: tick → sent) for the cycle before.
pub fn in_process(
    cfg: &RigConfig,
    law: ControlChoice,
    switches: &[RecordedSwitch],
    run: &RecordedRun,
) -> Result<Replayed, ReplayError> {
    let mut controller = Controller::from_config(&crate::run::sim::with_choice(cfg, law)?)?;
    // A lockstep run's delay is its config's (the controller knows it); a real-time one's measured.
    let realtime = cfg.file().rig.mode == ftc_shared::config::Mode::Realtime;
    let delays: BTreeMap<u64, u64> = run
        .torque
        .iter()
        .filter(|_| realtime)
        .map(|t| (t.k, t.t_sent_ns.saturating_sub(t.t_latch_ns)))
        .collect();
    let mut out = Replayed::default();
    let mut due = switches.iter().peekable();
    for f in &run.encoder {
        if let Some((_, d)) = delays.range(..f.k).next_back() {
            controller.note_apply_delay(*d);
        }
        while let Some(s) = due.next_if(|s| s.cycle <= f.k) {
            let req = SwitchRequest {
                to: s.to,
                transfer: s.transfer,
                blend_cycles: s.blend_cycles,
                requested_ns: None,
            };
            controller.request_operator_switch(req).map_err(|reason| ReplayError::Switch {
                cycle: s.cycle,
                to: s.to,
                reason,
            })?;
        }
        let t0 = monotonic_ns();
        let o = controller.answer(f);
        let t1 = monotonic_ns();
        out.torque.push(TorqueFrame {
            k: f.k,
            t_latch_ns: f.t_latch_ns,
            t_sent_ns: t1,
            compute_ns: t1 - t0,
            tau_nm: o.tau_nm.into(),
            controller_id: u32::from(o.law.id()),
            flags: 0,
        });
        out.telemetry.push(telemetry::frame(&o, t1 - t0, None));
    }
    Ok(out)
}

/// The trace rows of a replay: the replayed telemetry with the recording's drive and plant
/// frames (what the rig applied and measured; the plant did not react to the replay).
pub fn rows(run: &RecordedRun, replayed: &Replayed) -> Vec<TraceRow<JOINTS>> {
    let drive: BTreeMap<u64, &DriveFrame> = run.drive.iter().map(|d| (d.k, d)).collect();
    let plant: BTreeMap<u64, &PlantFrame> = run.plant.iter().map(|p| (p.k, p)).collect();
    replayed
        .telemetry
        .iter()
        .filter_map(|t| {
            let d = drive.get(&t.k)?;
            let next_status = drive.get(&(t.k + 1)).map(|d| d.status).unwrap_or(0);
            let p = plant.get(&t.k)?;
            let p_next = plant.get(&(t.k + 1)).unwrap_or(p);
            Some(telemetry::row(t, d, next_status, p, p_next))
        })
        .collect()
}

/// Per joint, how far the replayed torques are from the recorded ones.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Difference {
    /// Cycles with a torque in both.
    pub cycles_compared: u64,
    /// Recorded cycles the replay has no torque for, and the reverse.
    pub only_recorded: u64,
    pub only_replayed: u64,
    pub max_abs_nm: [f64; JOINTS],
    pub rms_nm: [f64; JOINTS],
    /// The first cycle where any joint's torque differs in any bit.
    pub first_differing_cycle: Option<u64>,
    /// Cycles where any joint's torque differs in any bit.
    pub differing_cycles: u64,
}

impl Difference {
    pub fn of(recorded: &[TorqueFrame], replayed: &[TorqueFrame]) -> Self {
        let rec: BTreeMap<u64, &TorqueFrame> = recorded.iter().map(|t| (t.k, t)).collect();
        let mut d = Difference {
            cycles_compared: 0,
            only_recorded: 0,
            only_replayed: 0,
            max_abs_nm: [0.0; JOINTS],
            rms_nm: [0.0; JOINTS],
            first_differing_cycle: None,
            differing_cycles: 0,
        };
        let mut sq = [0.0; JOINTS];
        let mut seen = 0;
        for t in replayed {
            let Some(r) = rec.get(&t.k) else {
                d.only_replayed += 1;
                continue;
            };
            seen += 1;
            let mut differs = false;
            for (j, (x, y)) in t.tau_nm.iter().zip(&r.tau_nm).enumerate() {
                differs |= x.to_bits() != y.to_bits();
                let delta = x - y;
                // A NaN on one side is as different as it gets.
                let a = if delta.is_nan() { f64::INFINITY } else { delta.abs() };
                d.max_abs_nm[j] = d.max_abs_nm[j].max(a);
                sq[j] += a * a;
            }
            if differs {
                d.differing_cycles += 1;
                d.first_differing_cycle.get_or_insert(t.k);
            }
        }
        d.cycles_compared = seen;
        d.only_recorded = recorded.len() as u64 - seen;
        if seen > 0 {
            d.rms_nm = sq.map(|s| (s / seen as f64).sqrt());
        }
        d
    }

    /// Bit for bit the same torques on every cycle both have.
    pub fn identical(&self) -> bool {
        self.differing_cycles == 0 && self.cycles_compared > 0
    }
}

/// `replay.json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReplayReport {
    pub schema: u32,
    pub recording: String,
    /// `in-process` or `controller-svc` (lockstep, over iceoryx2).
    pub through: &'static str,
    /// The law the replay started with, and the recorded run's.
    pub law: ControlChoice,
    pub recorded_law: Option<LawName>,
    /// `recording` (the attached config) or the file given.
    pub config: String,
    pub switches_replayed: usize,
    pub difference: Difference,
}

/// `replay.md`.
pub fn markdown(r: &ReplayReport) -> String {
    let d = &r.difference;
    let per = |v: &[f64; JOINTS]| v.iter().map(|x| format!("{x:.6e}")).collect::<Vec<_>>().join(" / ");
    let verdict = if d.identical() {
        "The replayed torques equal the recorded ones bit for bit.".to_owned()
    } else {
        format!(
            "The torques differ on {} of {} cycles, first at cycle {}.",
            d.differing_cycles,
            d.cycles_compared,
            d.first_differing_cycle.map(|c| c.to_string()).unwrap_or_else(|| "—".into())
        )
    };
    let recorded = r.recorded_law.map(|l| l.to_string()).unwrap_or_else(|| "unknown".into());
    format!(
        "# Replay\n\n`{}` replayed {} into {} (recorded with {recorded}; config: {}; {} recorded switches replayed).\n\n\
         The plant does not react in a replay: each cycle's encoder frame is the recorded one, so this is the open-loop \
         answer to \"what would this law have commanded on exactly that input\".\n\n{verdict}\n\n\
         | per joint 1 / 2 / 3 | |\n|---|---|\n| largest \\|Δτ\\| (N·m) | {} |\n| RMS Δτ (N·m) | {} |\n\
         | cycles compared | {} |\n| recorded cycles not replayed | {} |\n",
        r.recording,
        r.through,
        r.law,
        r.config,
        r.switches_replayed,
        per(&d.max_abs_nm),
        per(&d.rms_nm),
        d.cycles_compared,
        d.only_recorded
    )
}

/// Writes `run.mcap` of a replay: the recorded encoder, drive and plant frames, the replayed
/// torque and telemetry.
pub fn record(log: &mut McapLog, run: &RecordedRun, replayed: &Replayed) -> Result<(), RecordError> {
    let mut plant = run.plant.iter().peekable();
    let (mut drive, mut torque, mut tele) =
        (run.drive.iter().peekable(), replayed.torque.iter(), replayed.telemetry.iter());
    for e in &run.encoder {
        while let Some(p) = plant.next_if(|p| p.k <= e.k) {
            log.record(p, 0)?;
        }
        log.record(e, 0)?;
        if let Some(t) = torque.next() {
            log.record(t, 0)?;
        }
        if let Some(t) = tele.next() {
            log.record(t, 0)?;
        }
        while let Some(d) = drive.next_if(|d| d.k <= e.k) {
            log.record(d, 0)?;
        }
    }
    for p in plant {
        log.record(p, 0)?;
    }
    for d in drive {
        log.record(d, 0)?;
    }
    Ok(())
}
