//! What a recorder keeps of the frames it reads: each stream's frames of the run, once each, in
//! cycle order, and the cycles it never saw (gaps, by cycle). The warm-up exchange, the end
//! frame and the lockstep start frame are not cycles of the run and are left out; before the rig's
//! clock the plant repeats its state at rest, and the last of those is recorded as cycle 0.
//! `ftcctl up`'s recorder and `ftcctl record` both record through a [`Tap`].

use super::codec::Recorded;
use super::{McapLog, RecordError};
use ftc_shared::config::Mode;
use ftc_shared::ipc::frames::{
    drive_kind, plant_flags, DriveFrame, EncoderFrame, PlantFrame, TelemetryFrame, TorqueFrame,
};
use ftc_shared::ipc::stream::Stream;
use ftc_shared::platform::clock::monotonic_ns;

/// The streams in recording order: encoder, torque, drive, plant, telemetry.
pub const STREAMS: [&str; 5] = ["encoder", "torque", "drive", "plant", "telemetry"];

/// Records frames as a recorder reads them.
#[derive(Debug)]
pub struct Tap {
    log: McapLog,
    mode: Mode,
    /// The run's cycles, when known (`ftcctl up`); a frame past them is not the run's.
    cycles: Option<u64>,
    newest: [Option<u64>; 5],
    gaps: [u64; 5],
    unclocked: Option<PlantFrame>,
    /// Wall clock − CLOCK_MONOTONIC (ns), to stamp real-time messages with wall-clock times.
    wall_minus_mono: i128,
    started: bool,
    error: Option<RecordError>,
    /// Frames of cycles before this are left out (a recorder attached to a running rig starts
    /// every stream at one cycle: [`Tap::start_after`]).
    from: u64,
}

impl Tap {
    /// Attached mid-run: leave out every cycle up to `k`, the newest any stream showed before
    /// recording, so all streams start at the same cycle.
    pub fn start_after(&mut self, k: Option<u64>) {
        self.from = k.map_or(0, |k| k + 1);
    }

    pub fn new(log: McapLog, mode: Mode, cycles: Option<u64>) -> Self {
        Tap {
            log,
            mode,
            cycles,
            newest: [None; 5],
            gaps: [0; 5],
            unclocked: None,
            wall_minus_mono: wall_minus_mono(),
            started: false,
            error: None,
            from: 0,
        }
    }

    pub fn encoder(&mut self, f: &EncoderFrame) {
        if f.is_a_cycle() {
            self.record(f, f.t_latch_ns);
        }
    }

    pub fn torque(&mut self, f: &TorqueFrame) {
        if !f.is_warm_up() {
            // The first stamp sets tick 0's wall time: the latch the torque echoes is exact.
            let stamp = if self.started { f.t_sent_ns } else { f.t_latch_ns };
            self.record(f, stamp);
        }
    }

    pub fn drive(&mut self, f: &DriveFrame) {
        if f.kind == drive_kind::APPLY {
            let stamp = if self.mode == Mode::Realtime { f.t_tick_ns } else { f.t_sent_ns };
            self.record(f, stamp);
        }
    }

    pub fn plant(&mut self, f: &PlantFrame) {
        if f.flags & plant_flags::UNCLOCKED != 0 {
            self.unclocked = Some(*f);
            return;
        }
        if let Some(u) = self.unclocked.take().filter(|u| u.k < f.k) {
            self.record(&u, u.t_sent_ns);
        }
        self.record(f, f.t_sent_ns);
    }

    pub fn telemetry(&mut self, f: &TelemetryFrame) {
        // Telemetry carries no send stamp: its arrival stands in.
        self.record(f, monotonic_ns());
    }

    /// Cycles missing between recorded frames, per stream ([`STREAMS`] order).
    pub fn gaps(&self) -> [u64; 5] {
        self.gaps
    }

    /// Messages recorded per stream.
    pub fn counts(&self) -> [u64; 5] {
        self.log.counts()
    }

    /// The recording, to be finished with its attachments; or why it failed (the partial file
    /// is removed).
    pub fn finish(mut self) -> Result<McapLog, RecordError> {
        if let Some(u) = self.unclocked.take() {
            self.record(&u, u.t_sent_ns);
        }
        match self.error {
            Some(e) => {
                self.log.abandon();
                Err(e)
            }
            None => Ok(self.log),
        }
    }

    fn record<F: Recorded>(&mut self, f: &F, mono_ns: u64) {
        let slot = super::writer::slot(F::STREAM);
        let k = f.cycle();
        // The plant's stream also has the state after the last cycle.
        let past = self.cycles.is_some_and(|n| if F::STREAM == Stream::Plant { k > n } else { k >= n });
        if past || k < self.from || self.newest[slot].is_some_and(|n| k <= n) || self.error.is_some() {
            return;
        }
        let expected = self.newest[slot].map_or(0, |n| n + 1);
        if self.newest[slot].is_some() {
            self.gaps[slot] += k - expected;
        }
        self.newest[slot] = Some(k);
        let offset = self.wall_minus_mono;
        let wall = |mono: u64| (i128::from(mono) + offset).max(0) as u64;
        if self.mode == Mode::Realtime && !self.started {
            // Tick 0's wall time: this frame's stamp less k periods.
            let period_ns = self.log.log_time_ns(1) - self.log.log_time_ns(0);
            self.log.set_start_wall_ns(wall(mono_ns).saturating_sub(k.saturating_mul(period_ns)));
            self.started = true;
        }
        let published = if self.mode == Mode::Realtime { wall(mono_ns) } else { 0 };
        if let Err(e) = self.log.record(f, published) {
            self.error = Some(e);
        }
    }
}

/// Wall clock − CLOCK_MONOTONIC, ns.
pub fn wall_minus_mono() -> i128 {
    let mono = monotonic_ns();
    let wall = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i128)
        .unwrap_or(0);
    wall - i128::from(mono)
}
