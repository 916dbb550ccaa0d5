//! How a stream's frames go on the link: the cycle path's express at zenoh's real-time
//! priority, the rest at data priority; lockstep blocks when congested, real time drops. On a
//! UDP cycle path (`cycle_udp`) each frame goes out as a datagram first, then to zenoh for its
//! other subscribers. Shared by the carrying threads (`streams`) and the controller host's
//! answer (`answer`).

use crate::cycle_udp::{CycleUdp, Kind, Sender};
use crate::error::CarryError;
use crate::hops;
use crate::status::{add, worth_logging, Counts};
use ftc_shared::config::Mode;
use ftc_shared::monitor::link::Handovers;
use std::sync::Arc;
use zenoh::pubsub::Publisher;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::{Session, Wait};

/// Lockstep carries every frame; real time drops rather than queue old ones.
pub fn congestion(mode: Mode) -> CongestionControl {
    match mode {
        Mode::Lockstep => CongestionControl::Block,
        Mode::Realtime => CongestionControl::Drop,
    }
}

/// The zenoh publisher of a stream's frames: on the cycle path express, at real-time priority.
pub fn publisher(
    session: &Session,
    key: &str,
    mode: Mode,
    cycle_path: bool,
) -> Result<Publisher<'static>, CarryError> {
    let priority = if cycle_path { Priority::RealTime } else { Priority::Data };
    session
        .declare_publisher(key.to_owned())
        .congestion_control(congestion(mode))
        .priority(priority)
        .express(cycle_path)
        .wait()
        .map_err(|e| CarryError::zenoh(key, e))
}

/// Where one stream's frames go: its zenoh publisher, and first a datagram of `Kind` on a UDP
/// cycle path.
pub struct Outbound {
    key: String,
    publisher: Publisher<'static>,
    udp: Option<(Sender, Kind)>,
    counts: Arc<Counts>,
}

impl std::fmt::Debug for Outbound {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Outbound").field("key", &self.key).field("udp", &self.udp).finish_non_exhaustive()
    }
}

impl Outbound {
    pub fn new(
        session: &Session,
        key: &str,
        (mode, cycle_path): (Mode, bool),
        udp: Option<(&CycleUdp, Kind)>,
        counts: Arc<Counts>,
    ) -> Result<Self, CarryError> {
        let publisher = publisher(session, key, mode, cycle_path)?;
        let udp = udp.map(|(link, kind)| (link.sender(), kind));
        Ok(Outbound { key: key.to_owned(), publisher, udp, counts })
    }

    /// Puts `frame` and its hand-overs out; `true` when it left on the way its reader takes
    /// (the datagram on a UDP cycle path, else zenoh). A failure is counted and warned (the first
    /// few, then one in a thousand).
    pub fn put<T: bytemuck::Pod>(&mut self, frame: &T, h: Option<&Handovers>) -> bool {
        let sent = self.udp.as_mut().map(|(sender, kind)| sender.send(*kind, bytemuck::bytes_of(frame), h));
        let by_udp = match sent {
            Some(Ok(true)) => {
                add(&self.counts.cycle_udp_out);
                Some(true)
            }
            Some(Ok(false)) => Some(false), // no peer yet: nobody to send to
            Some(Err(e)) => {
                let n = add(&self.counts.cycle_udp_failed);
                if worth_logging(n) {
                    tracing::warn!("{}: the cycle's datagram was not sent ({n} so far): {e}", self.key);
                }
                Some(false)
            }
            None => None,
        };
        let by_zenoh = match self.publisher.put(hops::to_wire(frame, h)).wait() {
            Ok(()) => true,
            Err(e) => {
                tracing::warn!("{}: {e}", self.key);
                false
            }
        };
        by_udp.unwrap_or(by_zenoh)
    }
}
