//! Telemetry over iceoryx2: the controller publishes each cycle as a `TelemetryFrame`; a recorder
//! (`ftcctl up`) joins it with the bridge's `DriveFrame{k}` and the plant's `PlantFrame{k}` and
//! `PlantFrame{k+1}` (which carries φ of cycle k) into the same trace rows `ftcctl sim` writes.
//! In real time it also waits for the next drive frame, whose status tells a late answer from a
//! missed one. Frames carry their cycle; a cycle with a missing part is counted as a gap, never
//! invented. With a recording ([`Tap`]) it also records the five streams into `run.mcap` as the
//! frames come, the encoder and torque streams included.

use crate::control::controller::CycleOutput;
use crate::control::hot_swap::{SwitchMark, Transfer};
use crate::control::supervisor::{Mode as SupervisorMode, Reason};
use crate::recording::tap::Tap;
use crate::recording::trace::CycleFlags;
use crate::recording::trace::TraceRow;
use crate::recording::{McapLog, RecordError};
use ftc_shared::config::control::LawName;
use ftc_shared::config::Mode;
use ftc_shared::ipc::frames::{
    plant_flags, status, telemetry_flags, DriveFrame, EncoderFrame, LinkFrame, PlantFrame, TelemetryFrame,
    TorqueFrame, NO_SWITCH,
};
use ftc_shared::ipc::stream::{Inlet, RigNode, Stream};
use ftc_shared::ipc::IpcError;
use ftc_shared::model::dynamics::VecN;
use ftc_shared::monitor::link::{LinkBook, LinkReport};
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
        flags: flags_of(out),
        supervisor: out.supervisor.map_or(0, SupervisorMode::code),
        switch_reason: out.switch.and_then(|m| m.reason).map_or(0, Reason::code),
    }
}

/// The telemetry flags of a cycle.
pub fn flags_of(out: &CycleOutput<JOINTS>) -> u32 {
    let mut f = 0;
    if out.standby {
        f |= telemetry_flags::STANDBY;
    }
    if out.rejoining {
        f |= telemetry_flags::REJOIN;
    }
    if out.elapsed_cycles > 1 {
        f |= telemetry_flags::GAP;
    }
    f
}

/// The switch a frame marks, and its latency (µs) if an operator asked for it.
fn switch_of(t: &TelemetryFrame) -> (Option<SwitchMark>, Option<f64>) {
    let Some(from) = u8::try_from(t.switch_from).ok().and_then(LawName::from_id) else {
        return (None, None);
    };
    let transfer = if t.switch_transfer == 1 { Transfer::Hard } else { Transfer::Bumpless };
    let latency = (t.switch_latency_ns != u64::MAX).then(|| t.switch_latency_ns as f64 / 1e3);
    let reason = Reason::from_code(t.switch_reason);
    let mark = SwitchMark { from, transfer, blend_cycles: t.blend_cycles, requested_ns: None, reason };
    (Some(mark), latency)
}

/// The flags of cycle k from its frames: the drive frame of k, the status of the drive frame
/// after it (which tells a late answer from a missed one), the plant state latched at t_k, and
/// the controller's telemetry.
fn flags_of_frames(t: &TelemetryFrame, d: &DriveFrame, d_next_status: u32, p_k: &PlantFrame) -> CycleFlags {
    let mut f = 0;
    let st = d.status;
    if st & status::HOLD != 0 {
        f |= CycleFlags::HOLD;
    }
    if st & status::UNANSWERED != 0 {
        f |= if d_next_status & status::PREV_LATE != 0 { CycleFlags::LATE } else { CycleFlags::MISSED };
    }
    if st & status::STALL != 0
        || p_k.flags & (plant_flags::STALL | plant_flags::NO_DRIVE) != 0
        || t.flags & telemetry_flags::GAP != 0
    {
        f |= CycleFlags::STALL;
    }
    if st & status::SAFE_STOP != 0 || t.flags & telemetry_flags::STANDBY != 0 {
        f |= CycleFlags::SAFE_STOP;
    }
    if t.flags & telemetry_flags::REJOIN != 0 {
        f |= CycleFlags::REJOIN;
    }
    CycleFlags(f)
}

/// A trace row from the three processes' frames of cycle k: the telemetry, the drive frame and
/// the status of the next one, the plant's state at t_k and `PlantFrame{k+1}` (φ of cycle k).
pub fn row(
    t: &TelemetryFrame,
    d: &DriveFrame,
    d_next_status: u32,
    p_k: &PlantFrame,
    p_next: &PlantFrame,
) -> TraceRow<JOINTS> {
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
        flags: flags_of_frames(t, d, d_next_status, p_k),
        supervisor: SupervisorMode::from_code(t.supervisor),
    }
}

/// The parts of one cycle seen so far.
#[derive(Debug, Default, Clone, Copy)]
struct Partial {
    telemetry: Option<TelemetryFrame>,
    drive: Option<DriveFrame>,
    /// The status of the next drive frame the bridge sent (0 when it skipped periods).
    drive_next_status: Option<u32>,
    plant: Option<PlantFrame>,
    plant_next: Option<PlantFrame>,
}

impl Partial {
    /// Every part, exactly (lockstep; real time once the next drive frame is in too).
    fn row(&self) -> Option<TraceRow<JOINTS>> {
        Some(row(
            self.telemetry.as_ref()?,
            self.drive.as_ref()?,
            self.drive_next_status.unwrap_or(0),
            self.plant.as_ref()?,
            self.plant_next.as_ref()?,
        ))
    }

    /// Real time, at the end or after a stall: the plant's newest frame stands in for a state the
    /// plant never published (it caught up past it); such a cycle is flagged `stall` anyway.
    fn row_with(&self, newest_plant: Option<&PlantFrame>) -> Option<TraceRow<JOINTS>> {
        let p = self.plant.as_ref().or(newest_plant)?;
        let next = self.plant_next.as_ref().unwrap_or(p);
        Some(row(
            self.telemetry.as_ref()?,
            self.drive.as_ref()?,
            self.drive_next_status.unwrap_or(0),
            p,
            next,
        ))
    }
}

/// Real time: a cycle with no telemetry this many cycles behind the newest drive frame was never
/// answered; its parts are dropped (a gap), so memory stays bounded.
const ABANDON_AFTER: u64 = 1000;

/// Joins a run's frames by cycle as they come: a cycle becomes a row once its parts are in, so
/// memory holds the rows and only the few cycles still in flight.
#[derive(Debug)]
pub struct Recorder {
    telemetry_in: Inlet<TelemetryFrame>,
    drive_in: Inlet<DriveFrame>,
    plant_in: Inlet<PlantFrame>,
    /// A controller on another host: each cycle's hand-overs, from the rig host's gateway.
    link_in: Inlet<LinkFrame>,
    link: LinkBook,
    cycles: u64,
    mode: Mode,
    newest_plant: Option<PlantFrame>,
    pending: BTreeMap<u64, Partial>,
    rows: Vec<TraceRow<JOINTS>>,
    /// Frames for cycles outside the run.
    pub unexpected: u64,
    /// The recording, with the streams only it reads.
    mcap: Option<(Tap, Inlet<EncoderFrame>, Inlet<TorqueFrame>)>,
}

impl Recorder {
    /// A recorder for a run of `cycles` cycles on `rig`, recording into `mcap` when given.
    pub fn new(
        rig: &str,
        mode: Mode,
        cycles: u64,
        mcap: Option<McapLog>,
    ) -> Result<(RigNode, Recorder), IpcError> {
        let node = RigNode::new(rig, "recorder", mode)?;
        let mcap = match mcap {
            Some(log) => Some((
                Tap::new(log, mode, Some(cycles)),
                node.tap(Stream::Encoder)?,
                node.tap(Stream::Torque)?,
            )),
            None => None,
        };
        let rec = Recorder {
            mcap,
            telemetry_in: node.tap(Stream::Telemetry)?,
            drive_in: node.tap(Stream::Drive)?,
            plant_in: node.tap(Stream::Plant)?,
            link_in: node.tap(Stream::Link)?,
            link: LinkBook::default(),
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
        let complete = match self.mode {
            Mode::Lockstep => true,
            Mode::Realtime => part.drive_next_status.is_some(),
        };
        if let Some(row) = part.row().filter(|_| complete) {
            self.rows.push(row);
            self.pending.remove(&k);
        }
    }

    /// Real time: drive frame `k` came; the cycles before it learn what followed them.
    fn drive_followed(&mut self, k: u64, status: u32) {
        let waiting: Vec<u64> = self
            .pending
            .range(..k)
            .filter(|(_, p)| p.drive.is_some() && p.drive_next_status.is_none())
            .map(|(c, _)| *c)
            .collect();
        for c in waiting {
            let st = if c + 1 == k { status } else { 0 };
            self.update(c, |p| p.drive_next_status = Some(st));
        }
        let stale: Vec<u64> = self
            .pending
            .range(..k.saturating_sub(ABANDON_AFTER))
            .filter(|(_, p)| p.telemetry.is_none())
            .map(|(c, _)| *c)
            .collect();
        for c in stale {
            self.pending.remove(&c);
        }
    }

    /// Real time: the plant caught up past cycles it never published (a stall); its first state
    /// after them stands in for theirs (such cycles are flagged `stall`).
    fn plant_skipped(&mut self, f: &PlantFrame) {
        let waiting: Vec<u64> = self
            .pending
            .range(..f.k.saturating_sub(1))
            .filter(|(_, p)| p.plant.is_none() || p.plant_next.is_none())
            .map(|(c, _)| *c)
            .collect();
        for c in waiting {
            self.update(c, |p| {
                p.plant.get_or_insert(*f);
                p.plant_next.get_or_insert(*f);
            });
        }
    }

    /// Takes every frame waiting; returns how many.
    pub fn poll(&mut self) -> Result<usize, IpcError> {
        let mut n = 0;
        if let Some((tap, encoder_in, torque_in)) = self.mcap.as_mut() {
            while let Some(f) = encoder_in.try_recv()? {
                tap.encoder(&f);
                n += 1;
            }
            while let Some(f) = torque_in.try_recv()? {
                tap.torque(&f);
                n += 1;
            }
        }
        while let Some(f) = self.telemetry_in.try_recv()? {
            if let Some((tap, ..)) = self.mcap.as_mut() {
                tap.telemetry(&f);
            }
            self.update(f.k, |p| p.telemetry = Some(f));
            n += 1;
        }
        while let Some(f) = self.plant_in.try_recv()? {
            n += 1;
            if let Some((tap, ..)) = self.mcap.as_mut() {
                tap.plant(&f);
            }
            self.newest_plant = Some(f);
            // PlantFrame{k} is cycle k's true state and carries cycle k−1's true φ.
            if f.k < self.cycles {
                self.update(f.k, |p| p.plant = Some(f));
            }
            if let Some(prev) = f.k.checked_sub(1) {
                self.update(prev, |p| p.plant_next = Some(f));
            }
            if self.mode == Mode::Realtime {
                self.plant_skipped(&f);
            }
        }
        while let Some(f) = self.link_in.try_recv()? {
            self.link.handovers(f.k, f.handovers);
            n += 1;
        }
        while let Some(f) = self.drive_in.try_recv()? {
            n += 1;
            // The lockstep START frame carries no cycle of its own.
            if let Some((tap, ..)) = self.mcap.as_mut() {
                tap.drive(&f);
            }
            if f.kind != ftc_shared::ipc::frames::drive_kind::APPLY {
                continue;
            }
            self.link.drive(f.k, f.t_answer_ns);
            self.update(f.k, |p| p.drive = Some(f));
            if self.mode == Mode::Realtime {
                self.drive_followed(f.k, f.status);
            }
        }
        Ok(n)
    }

    /// A remote controller's cycle hop by hop (`report.json` → `link`); `None` for a local one.
    pub fn link(&self) -> Option<LinkReport> {
        self.link.report()
    }

    /// Cycles with every part recorded.
    pub fn complete_cycles(&self) -> u64 {
        self.rows.len() as u64
    }

    /// The trace rows in cycle order, and the number of cycles missing a part (gaps). In real
    /// time the cycles still waiting for a later frame are completed with what there is.
    /// With them the recording, to be finished with its attachments, or why it failed.
    pub fn finish(mut self) -> (Vec<TraceRow<JOINTS>>, u64, Option<Result<McapLog, RecordError>>) {
        let mcap = self.mcap.take().map(|(tap, ..)| tap.finish());
        let (rows, gaps) = self.rows_and_gaps();
        (rows, gaps, mcap)
    }

    fn rows_and_gaps(mut self) -> (Vec<TraceRow<JOINTS>>, u64) {
        if self.mode == Mode::Realtime {
            let newest = self.newest_plant;
            for part in std::mem::take(&mut self.pending).into_values() {
                if let Some(row) = part.row_with(newest.as_ref()) {
                    self.rows.push(row);
                }
            }
        }
        self.rows.sort_by_key(|r| r.cycle);
        let gaps = self.cycles - self.rows.len() as u64;
        (self.rows, gaps)
    }
}
