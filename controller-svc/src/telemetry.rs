//! Telemetry over iceoryx2: the controller publishes each cycle as a `TelemetryFrame`; a recorder
//! (`ftcctl up`) joins it with the bridge's `DriveFrame{k}` and the plant's `PlantFrame{k}` and
//! `PlantFrame{k+1}` (which carries φ of cycle k) into the same trace rows `ftcctl sim` writes.
//! Frames carry their cycle; a cycle with a missing part is counted as a gap, never invented.

use crate::controller::CycleOutput;
use crate::trace::TraceRow;
use ftc_shared::config::Mode;
use ftc_shared::control_config::LawName;
use ftc_shared::dynamics::VecN;
use ftc_shared::frames::{DriveFrame, PlantFrame, TelemetryFrame};
use ftc_shared::ipc::{Inlet, IpcError, RigNode, Stream};
use ftc_shared::JOINTS;

/// The frame of one cycle.
pub fn frame(out: &CycleOutput<JOINTS>, compute_ns: u64) -> TelemetryFrame {
    TelemetryFrame {
        k: out.k,
        t_s: out.t_s,
        compute_ns,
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
    }
}

/// A trace row from the three processes' frames of cycle k.
pub fn row(t: &TelemetryFrame, d: &DriveFrame, p_k: &PlantFrame, p_next: &PlantFrame) -> TraceRow<JOINTS> {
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
    }
}

/// Collects a run's frames by cycle.
#[derive(Debug)]
pub struct Recorder {
    telemetry_in: Inlet<TelemetryFrame>,
    drive_in: Inlet<DriveFrame>,
    plant_in: Inlet<PlantFrame>,
    telemetry: Vec<Option<TelemetryFrame>>,
    drive: Vec<Option<DriveFrame>>,
    plant: Vec<Option<PlantFrame>>,
    /// Frames for cycles outside the run.
    pub unexpected: u64,
}

impl Recorder {
    /// A recorder for a run of `cycles` cycles on `rig`.
    pub fn new(rig: &str, mode: Mode, cycles: u64) -> Result<(RigNode, Recorder), IpcError> {
        let node = RigNode::new(rig, "recorder", mode)?;
        let n = cycles as usize;
        let rec = Recorder {
            telemetry_in: node.inlet(Stream::Telemetry)?,
            drive_in: node.inlet(Stream::Drive)?,
            plant_in: node.inlet(Stream::Plant)?,
            telemetry: vec![None; n],
            drive: vec![None; n],
            plant: vec![None; n + 1],
            unexpected: 0,
        };
        Ok((node, rec))
    }

    fn store<T: Copy>(slots: &mut [Option<T>], k: u64, f: T, unexpected: &mut u64) {
        match slots.get_mut(k as usize) {
            Some(slot) => *slot = Some(f),
            None => *unexpected += 1,
        }
    }

    /// Takes every frame waiting; returns how many.
    pub fn poll(&mut self) -> Result<usize, IpcError> {
        let mut n = 0;
        while let Some(f) = self.telemetry_in.try_recv()? {
            Self::store(&mut self.telemetry, f.k, f, &mut self.unexpected);
            n += 1;
        }
        while let Some(f) = self.drive_in.try_recv()? {
            // The lockstep START frame carries no cycle of its own.
            if f.kind == ftc_shared::frames::drive_kind::APPLY {
                Self::store(&mut self.drive, f.k, f, &mut self.unexpected);
            }
            n += 1;
        }
        while let Some(f) = self.plant_in.try_recv()? {
            Self::store(&mut self.plant, f.k, f, &mut self.unexpected);
            n += 1;
        }
        Ok(n)
    }

    /// Cycles with every part recorded.
    pub fn complete_cycles(&self) -> u64 {
        (0..self.telemetry.len()).filter(|&k| self.parts(k).is_some()).count() as u64
    }

    fn parts(&self, k: usize) -> Option<TraceRow<JOINTS>> {
        let t = self.telemetry[k].as_ref()?;
        let d = self.drive[k].as_ref()?;
        let p = self.plant[k].as_ref()?;
        let pn = self.plant[k + 1].as_ref()?;
        Some(row(t, d, p, pn))
    }

    /// The trace rows and the number of cycles missing a part (gaps).
    pub fn rows(&self) -> (Vec<TraceRow<JOINTS>>, u64) {
        let rows: Vec<TraceRow<JOINTS>> = (0..self.telemetry.len()).filter_map(|k| self.parts(k)).collect();
        let gaps = self.telemetry.len() as u64 - rows.len() as u64;
        (rows, gaps)
    }
}
