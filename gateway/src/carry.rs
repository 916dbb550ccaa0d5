//! What one carrying thread is given: its session, its stream's place on the cycle path, and the
//! seat the cycle path's threads take.

use crate::cycle_udp::CycleUdp;
use crate::hops::HandoverRing;
use crate::status::Counts;
use ftc_shared::config::Mode;
use ftc_shared::platform::realtime::{self, RealtimeSettings};
use ftc_shared::platform::stop::StopFlag;
use std::sync::Arc;
use std::time::Duration;
use zenoh::Session;

/// What one carrying thread needs.
#[derive(Debug, Clone)]
pub struct Carry {
    pub session: Session,
    pub rig: String,
    pub mode: Mode,
    pub counts: Arc<Counts>,
    pub stop: StopFlag,
    /// The stream's index in `Counts::frames_out` and `frames_in`.
    pub index: usize,
    /// The stream is on the cycle path across the link: its frames carry their hand-overs.
    pub cycle_path: bool,
    /// The controller's host: the encoder's hand-overs, kept for its cycle's torque.
    pub ring: Option<Arc<HandoverRing>>,
    /// The controller's host in real time, encoder: each frame's import waits for its answer and
    /// puts it on the link (`answer`); no thread of its own carries the torque.
    pub answer: bool,
    /// A cycle-path stream: the real-time settings of its reader's thread, when not the gateway's.
    pub seat: Option<RealtimeSettings>,
    /// A cycle-path stream in real time with `--cycle-udp`: its socket.
    pub udp: Option<CycleUdp>,
    /// The rig's host with `--cycle-udp`, encoder (`--cycle-one-thread`): its reader also takes
    /// each frame's torque from the socket (`datagrams::answer`); no thread blocks in `recv` for it.
    pub take_torque: bool,
    /// The rig's host, the encoder's reader (`--cycle-poll-us`): how long it polls for each frame
    /// from shortly before its latch; zero: it waits on the stream's event.
    pub poll: Duration,
}

impl Carry {
    /// Puts the calling thread in the cycle path's seat (`--cycle-fifo-priority`, `--cycle-cpus`),
    /// if it has one. Not `require`d: refusals are warned and the thread carries on.
    pub fn take_seat(&self) {
        if let Some(seat) = &self.seat {
            let _ = realtime::apply_logged(seat);
        }
    }
}
