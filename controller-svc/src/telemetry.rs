//! Telemetry over iceoryx2: the controller publishes each cycle as a `TelemetryFrame`; a recorder
//! (`ftcctl up`) joins it with the bridge's `DriveFrame{k}` and the plant's `PlantFrame{k}` and
//! `PlantFrame{k+1}` (which carries φ of cycle k) into the same trace rows `ftcctl sim` writes.
//! Frames carry their cycle; a cycle with a missing part is counted as a gap, never invented.

use crate::controller::CycleOutput;
use crate::hot_swap::{SwitchMark, Transfer};
use crate::trace::TraceRow;
use ftc_shared::config::Mode;
use ftc_shared::control_config::LawName;
use ftc_shared::dynamics::VecN;
use ftc_shared::frames::{DriveFrame, PlantFrame, TelemetryFrame, NO_SWITCH};
use ftc_shared::ipc::{Inlet, IpcError, RigNode, Stream};
use ftc_shared::JOINTS;
use std::collections::BTreeMap;

/// The frame of one cycle; `switch_latency_ns` for an operator's switch on its first cycle.
pub fn frame(out: &CycleOutput<JOINTS>, compute_ns: u64, switch_latency_ns: Option<u64>) -> TelemetryFrame {
    let (switch_from, switch_transfer, blend_cycles) = match out.switch {
        Some(m) => (u32::from(m.from.id()), u32::from(m.transfer == Transfer::Hard), m.blend_cycles),
        None => (NO_SWITCH, 0, 0),
    };
    TelemetryFrame {
        k: out.k,
        t_s: out.t_s,
        compute_ns,
        blend: out.blend,
        switch_latency_ns: switch_latency_ns.unwrap_or(u64::MAX),
        q_des: out.desired.q.into(),
        q: out.q.into(),
        qd: out.qd.into(),
        e: out.e.into(),
        ed: out.ed.into(),
        sync: out.sync.into(),
        surface: out.surface.into(),
        phi_hat: out.phi_hat.into(),
        tau_nm: out.tau_nm.into(),
        controller_id: u32::from(out.law.id()),
        fault_bits: out.fault.iter().enumerate().fold(0, |m, (i, f)| m | (u32::from(*f) << i)),
        switch_from,
        switch_transfer,
        blend_cycles,
        _reserved: 0,
    }
}

/// The switch a frame marks, and its latency (µs) if an operator asked for it.
fn switch_of(t: &TelemetryFrame) -> (Option<SwitchMark>, Option<f64>) {
    let Some(from) = u8::try_from(t.switch_from).ok().and_then(LawName::from_id) else {
        return (None, None);
    };
    let transfer = if t.switch_transfer == 1 { Transfer::Hard } else { Transfer::Bumpless };
    let latency = (t.switch_latency_ns != u64::MAX).then(|| t.switch_latency_ns as f64 / 1e3);
    let mark = SwitchMark { from, transfer, blend_cycles: t.blend_cycles, requested_ns: None };
    (Some(mark), latency)
}

/// A trace row from the three processes' frames of cycle k.
pub fn row(t: &TelemetryFrame, d: &DriveFrame, p_k: &PlantFrame, p_next: &PlantFrame) -> TraceRow<JOINTS> {
    let (switch, switch_latency_us) = switch_of(t);
    TraceRow {
        cycle: t.k,
        t_s: t.t_s,
        law: u8::try_from(t.controller_id).ok().and_then(LawName::from_id).unwrap_or(LawName::Baseline),
        q_des: VecN::from(t.q_des),
        q: VecN::from(t.q),
        e: VecN::from(t.e),
        ed: VecN::from(t.ed),
        tau_nm: VecN::from(t.tau_nm),
        tau_applied_nm: VecN::from(d.applied_nm),
        phi_hat: VecN::from(t.phi_hat),
        phi_true: VecN::from(p_next.phi_prev),
        sync: VecN::from(t.sync),
        surface: VecN::from(t.surface),
        q_true: VecN::from(p_k.q),
        clamped: d.clamped != 0,
        fault_detected: t.fault_bits != 0,
        blend: t.blend,
        switch,
        switch_latency_us,
    }
}

/// The parts of one cycle seen so far.
#[derive(Debug, Default, Clone, Copy)]
struct Partial {
    telemetry: Option<TelemetryFrame>,
    drive: Option<DriveFrame>,
    plant: Option<PlantFrame>,
    plant_next: Option<PlantFrame>,
}

impl Partial {
    /// Lockstep: all four parts.
    fn row(&self) -> Option<TraceRow<JOINTS>> {
        Some(row(
            self.telemetry.as_ref()?,
            self.drive.as_ref()?,
            self.plant.as_ref()?,
            self.plant_next.as_ref()?,
        ))
    }

    /// Realtime: the controller's and the drive's frames; the plant integrates continuously, so
    /// its newest state stands in for the true state and disturbance of the cycle.
    fn row_realtime(&self, newest_plant: Option<&PlantFrame>) -> Option<TraceRow<JOINTS>> {
        let p = self.plant.as_ref().or(newest_plant)?;
        Some(row(self.telemetry.as_ref()?, self.drive.as_ref()?, p, p))
    }
}

/// Joins a run's frames by cycle as they come: a cycle becomes a row once its four parts are in,
/// so memory holds the rows and only the few cycles still in flight.
#[derive(Debug)]
pub struct Recorder {
    telemetry_in: Inlet<TelemetryFrame>,
    drive_in: Inlet<DriveFrame>,
    plant_in: Inlet<PlantFrame>,
    cycles: u64,
    mode: Mode,
    newest_plant: Option<PlantFrame>,
    pending: BTreeMap<u64, Partial>,
    rows: Vec<TraceRow<JOINTS>>,
    /// Frames for cycles outside the run.
    pub unexpected: u64,
}

impl Recorder {
    /// A recorder for a run of `cycles` cycles on `rig`.
    pub fn new(rig: &str, mode: Mode, cycles: u64) -> Result<(RigNode, Recorder), IpcError> {
        let node = RigNode::new(rig, "recorder", mode)?;
        let rec = Recorder {
            telemetry_in: node.inlet(Stream::Telemetry)?,
            drive_in: node.inlet(Stream::Drive)?,
            plant_in: node.inlet(Stream::Plant)?,
            cycles,
            mode,
            newest_plant: None,
            pending: BTreeMap::new(),
            rows: Vec::new(),
            unexpected: 0,
        };
        Ok((node, rec))
    }

    /// Applies `put` to cycle k's parts; moves the cycle to the rows once it is complete.
    fn update(&mut self, k: u64, put: impl FnOnce(&mut Partial)) {
        if k >= self.cycles {
            self.unexpected += 1;
            return;
        }
        let part = self.pending.entry(k).or_default();
        put(part);
        let row = match self.mode {
            Mode::Lockstep => part.row(),
            Mode::Realtime => part.row_realtime(self.newest_plant.as_ref()),
        };
        if let Some(row) = row {
            self.rows.push(row);
            self.pending.remove(&k);
        }
    }

    /// Takes every frame waiting; returns how many.
    pub fn poll(&mut self) -> Result<usize, IpcError> {
        let mut n = 0;
        while let Some(f) = self.telemetry_in.try_recv()? {
            self.update(f.k, |p| p.telemetry = Some(f));
            n += 1;
        }
        while let Some(f) = self.drive_in.try_recv()? {
            // The lockstep START frame carries no cycle of its own.
            if f.kind == ftc_shared::frames::drive_kind::APPLY {
                self.update(f.k, |p| p.drive = Some(f));
            }
            n += 1;
        }
        while let Some(f) = self.plant_in.try_recv()? {
            n += 1;
            if self.mode == Mode::Realtime {
                self.newest_plant = Some(f);
                continue;
            }
            // PlantFrame{k} is cycle k's true state and carries cycle k−1's true φ.
            if f.k < self.cycles {
                self.update(f.k, |p| p.plant = Some(f));
            }
            if let Some(prev) = f.k.checked_sub(1) {
                self.update(prev, |p| p.plant_next = Some(f));
            }
        }
        Ok(n)
    }

    /// Cycles with every part recorded.
    pub fn complete_cycles(&self) -> u64 {
        self.rows.len() as u64
    }

    /// The trace rows in cycle order, and the number of cycles missing a part (gaps).
    pub fn into_rows(mut self) -> (Vec<TraceRow<JOINTS>>, u64) {
        self.rows.sort_by_key(|r| r.cycle);
        let gaps = self.cycles - self.rows.len() as u64;
        (self.rows, gaps)
    }
}
