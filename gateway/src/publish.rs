//! How a stream's frames go on the link: the cycle path's express at zenoh's real-time
//! priority, the rest at data priority; lockstep blocks when congested, real time drops. On a
//! UDP cycle path (`cycle_udp`) each frame goes out as a datagram first, then to zenoh for its
//! other subscribers, while zenoh says it has any (a matching listener): with none, the cycle's
//! thread neither allocates the frame's bytes for zenoh nor spends its time on the put. Shared
//! by the carrying threads (`streams`) and the controller host's answer (`answer`).

use crate::cycle_udp::{CycleUdp, Kind, Sender};
use crate::error::CarryError;
use crate::hops;
use crate::status::{add, worth_logging, Counts};
use ftc_shared::config::Mode;
use ftc_shared::monitor::link::Handovers;
use std::sync::atomic::{AtomicBool, Ordering};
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
    /// zenoh has a subscriber of the key (kept by a matching listener; only with `udp`).
    zenoh_listens: Arc<AtomicBool>,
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
        let zenoh_listens = Arc::new(AtomicBool::new(true));
        if udp.is_some() {
            listen_for_subscribers(&publisher, key, &zenoh_listens);
        }
        let udp = udp.map(|(link, kind)| (link.sender(), kind));
        Ok(Outbound { key: key.to_owned(), publisher, udp, zenoh_listens, counts })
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
        if by_udp == Some(true) && !self.zenoh_listens.load(Ordering::Relaxed) {
            return true; // nobody on zenoh: the datagram was all
        }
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

/// Keeps `listens` to whether zenoh has a subscriber of `publisher`'s key: its status now, then
/// each change. Where zenoh cannot tell, every frame is put (as without the UDP cycle path).
fn listen_for_subscribers(publisher: &Publisher<'static>, key: &str, listens: &Arc<AtomicBool>) {
    if let Ok(status) = publisher.matching_status().wait() {
        listens.store(status.matching(), Ordering::Relaxed);
    }
    let flag = Arc::clone(listens);
    let declared = publisher
        .matching_listener()
        .callback(move |status| flag.store(status.matching(), Ordering::Relaxed))
        .background()
        .wait();
    if let Err(e) = declared {
        listens.store(true, Ordering::Relaxed);
        tracing::warn!("{key}: zenoh cannot say who subscribes ({e}); each frame also goes to zenoh");
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::cycle_udp::Received;
    use ftc_shared::ipc::frames::EncoderFrame;
    use std::time::{Duration, Instant};

    /// Waits up to 5 s for `listens` to read `want`.
    fn until(listens: &AtomicBool, want: bool) -> bool {
        let start = Instant::now();
        while listens.load(Ordering::Relaxed) != want {
            if start.elapsed() > Duration::from_secs(5) {
                return false;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        true
    }

    #[test]
    fn on_a_udp_cycle_path_a_frame_also_goes_to_zenoh_only_while_zenoh_has_a_subscriber() {
        let mut config = zenoh::Config::default();
        config.insert_json5("scouting/multicast/enabled", "false").unwrap();
        config.insert_json5("listen/endpoints", "[\"tcp/127.0.0.1:0\"]").unwrap();
        let session = zenoh::open(config).wait().unwrap();
        let t = Duration::from_millis(500);
        let key = crate::cycle_udp::CycleKey::from_bytes([7; 32]);
        let rig = CycleUdp::listen(([127, 0, 0, 1], 0).into(), key, t).unwrap();
        let remote = CycleUdp::connect(rig.local_addr().unwrap(), key, t).unwrap();
        crate::cycle_udp::test_support::shake_hands(&rig, &remote);
        let key = "ftc-test/outbound/encoder";
        let counts = Arc::new(Counts::default());
        let mut out =
            Outbound::new(&session, key, (Mode::Realtime, true), Some((&rig, Kind::Encoder)), counts)
                .unwrap();
        let frame = |k| EncoderFrame { k, ..bytemuck::Zeroable::zeroed() };
        let listens = Arc::clone(&out.zenoh_listens);
        assert!(until(&listens, false), "no subscriber of {key}, and zenoh would be put to all the same");
        assert!(out.put(&frame(1), None), "the datagram left");
        let mut at_remote = remote.receiver();
        assert!(matches!(at_remote.recv().unwrap(), Received::Frame(Kind::Encoder, _)));

        let (tx, rx) = std::sync::mpsc::channel();
        let sub = session
            .declare_subscriber(key)
            .callback(move |s| {
                let _ = tx.send(s.payload().len());
            })
            .wait()
            .unwrap();
        assert!(until(&listens, true), "a subscriber of {key} went unnoticed");
        assert!(out.put(&frame(2), None));
        let got = rx.recv_timeout(Duration::from_secs(5)).unwrap();
        assert_eq!(got, std::mem::size_of::<EncoderFrame>(), "the frame reached zenoh's subscriber");
        drop(sub);
        assert!(until(&listens, false), "the subscriber left, and zenoh would still be put to");
    }
}
