//! The streams across the link. The host where a stream is produced reads it as a guest (a
//! reader the rig never waits for: `RigNode::guest`) and puts each frame's bytes on
//! `ftc/<rig>/stream/<name>`; the other host publishes what arrives into a stream of its own
//! with the rig's QoS, so its readers cannot tell it from a local one. A stream on the cycle path
//! across the link (the encoder to a remote controller, its torque back) is read as a cycle
//! reader is, woken by the stream's event, and sent express at zenoh's real-time priority (the
//! priority counts on the `--batched` transport only; the default low-latency one has none), with
//! the cycle's hand-over times behind each frame (`hops`). On the controller's host in real time
//! the encoder's import takes the torque itself (`answer`): no thread waits for it.
//!
//! In lockstep every frame is carried (zenoh's reliable channel, blocking when congested, which
//! stalls only the gateway); in real time a congested link drops frames rather than queue old
//! ones. A frame from the link of the wrong size is refused and counted.
//!
//! With a UDP cycle path (`cycle_udp`, real time only) the cycle-path frames go as datagrams first
//! and are imported from them by a thread blocked in `recv`; zenoh still gets every frame for its
//! other subscribers.

use crate::answer::Answerer;
use crate::cycle_udp::{CycleUdp, Kind, Received, Receiver};
use crate::error::CarryError;
use crate::hops::{self, HandoverRing, Latches, Stamped};
use crate::keys;
use crate::publish::{self, Outbound};
use crate::status::{add, worth_logging, Counts};
use ftc_shared::config::Mode;
use ftc_shared::ipc::frames::{DriveFrame, EncoderFrame, LinkFrame, PlantFrame, TelemetryFrame, TorqueFrame};
use ftc_shared::ipc::stream::{Inlet, Outlet, RigNode, Stream};
use ftc_shared::ipc::IpcError;
use ftc_shared::monitor::link::Handovers;
use ftc_shared::platform::clock::monotonic_ns;
use ftc_shared::platform::realtime::{self, RealtimeSettings};
use ftc_shared::platform::stop::StopFlag;
use iceoryx2::prelude::ZeroCopySend;
use std::fmt::Debug;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use zenoh::{Session, Wait};

/// How often a carrying thread looks at the stop flag.
pub const TURN: Duration = Duration::from_millis(100);

/// What one carrying thread needs.
#[derive(Debug, Clone)]
pub struct Carry {
    pub session: Session,
    pub rig: String,
    pub mode: Mode,
    pub counts: Arc<Counts>,
    pub stop: StopFlag,
    /// The index of the stream in `status::STREAMS`.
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
    /// The rig's host, the encoder's reader (`--cycle-poll-us`): how long it polls for each frame
    /// from shortly before its latch; zero: it waits on the stream's event.
    pub poll: Duration,
}

impl Carry {
    /// Puts the calling thread in the cycle path's seat (`--cycle-fifo-priority`, `--cycle-cpus`),
    /// if it has one. Not `require`d: refusals are warned and the thread carries on.
    fn take_seat(&self) {
        if let Some(seat) = &self.seat {
            let _ = realtime::apply_logged(seat);
        }
    }
}

/// How long before a frame's latch a polling reader wakes: the bridge publishes a few µs after.
const POLL_LEAD_NS: u64 = 20_000;

/// The next frame of `inlet`. Once the next latch is known (`due_ns`) and `poll` is not zero, the
/// reader sleeps until shortly before it and polls from there (yielding each turn, as the
/// controller does); a frame that did not come by then is waited for on the stream's event.
fn next_frame<T: Frame>(
    inlet: &Inlet<T>,
    due_ns: Option<u64>,
    poll: Duration,
) -> Result<Option<T>, IpcError> {
    if let Some(due) = due_ns.filter(|_| !poll.is_zero()) {
        if let Some(frame) = inlet.try_recv()? {
            return Ok(Some(frame)); // late already: no sleep
        }
        let wake = due.saturating_sub(POLL_LEAD_NS);
        if wake > monotonic_ns() {
            realtime::sleep_until(wake, 0);
        }
        let window = poll + Duration::from_nanos(POLL_LEAD_NS);
        if let Some(frame) = inlet.recv_until(due + poll.as_nanos() as u64, window, poll)? {
            return Ok(Some(frame));
        }
    }
    inlet.recv_timeout(TURN, Duration::ZERO)
}

/// The datagram kind of a cycle-path stream.
fn kind(stream: Stream) -> Kind {
    if stream == Stream::Torque {
        Kind::Torque
    } else {
        Kind::Encoder
    }
}

/// A stream's frame: its cycle, and what it says of its hand-overs.
pub trait Frame: Debug + Copy + ZeroCopySend + bytemuck::Pod + Stamped {
    fn k(&self) -> u64;
}

macro_rules! frames {
    ($($t:ty),*) => { $(impl Frame for $t { fn k(&self) -> u64 { self.k } })* };
}
frames!(EncoderFrame, TorqueFrame, DriveFrame, PlantFrame, TelemetryFrame);
impl Stamped for DriveFrame {}
impl Stamped for PlantFrame {}
impl Stamped for TelemetryFrame {}

/// Carries `stream` until `stop`: out to the link when it is produced on this host, else in.
pub fn carry<T: Frame>(carry: Carry, stream: Stream, out: bool) -> Result<(), CarryError> {
    if out {
        export::<T>(carry, stream)
    } else {
        import::<T>(carry, stream)
    }
}

/// Reads `stream` here and puts its frames on the link until `stop`; telemetry also as JSON.
pub fn export<T: Frame>(carry: Carry, stream: Stream) -> Result<(), CarryError> {
    let node = RigNode::new(&carry.rig, &format!("gateway-out-{}", stream.as_str()), carry.mode)?;
    let inlet = if carry.cycle_path { node.inlet::<T>(stream) } else { node.guest::<T>(stream) }?;
    let key = keys::stream(&carry.rig, stream);
    let udp = carry.udp.as_ref().map(|link| (link, kind(stream)));
    let counts = Arc::clone(&carry.counts);
    let mut out = Outbound::new(&carry.session, &key, (carry.mode, carry.cycle_path), udp, counts)?;
    let json = match stream {
        Stream::Telemetry => {
            Some(publish::publisher(&carry.session, &keys::json_telemetry(&carry.rig), carry.mode, false)?)
        }
        _ => None,
    };
    // Once the publisher is declared: a thread zenoh starts meanwhile must not inherit the seat.
    carry.take_seat();
    let (mut latches, mut due_ns) = (Latches::default(), None);
    while !carry.stop.is_set() {
        let Some(frame) = next_frame(&inlet, due_ns, carry.poll)? else {
            continue;
        };
        let handovers = carry.cycle_path.then(|| {
            let read = monotonic_ns();
            let mut h = carry.ring.as_ref().map_or_else(Handovers::default, |r| r.get(frame.k()));
            frame.stamp(&mut h);
            if frame.on_the_clock() {
                latches.observe(frame.k(), h.a_latch_ns);
                due_ns = latches.next_latch_ns(h.a_latch_ns);
            }
            hops::exported(stream, &mut h, read, monotonic_ns());
            h
        });
        if !out.put(&frame, handovers.as_ref()) {
            continue;
        }
        add(&carry.counts.frames_out[carry.index]);
        if let Some(json) = &json {
            let telemetry: TelemetryFrame = bytemuck::pod_read_unaligned(bytemuck::bytes_of(&frame));
            match serde_json::to_vec(&telemetry) {
                Ok(text) => {
                    if let Err(e) = json.put(text).wait() {
                        tracing::warn!("{}: {e}", keys::json_telemetry(&carry.rig));
                    }
                }
                Err(e) => tracing::warn!("telemetry as JSON: {e}"),
            }
        }
    }
    Ok(())
}

/// Publishes here what the link carries of `stream` until `stop`. Refused when the stream
/// already has a publisher on this host (its process runs here, or another gateway). Each frame is
/// published from zenoh's own callback: a thread of ours between the two would cost every frame a
/// wake-up (~50 µs here), twice a cycle for a remote controller. The rig's host publishes each
/// remote cycle's hand-overs as it publishes its torque (`LinkFrame`, for the recorder). A UDP
/// cycle path's frames are published by this thread, blocked in `recv` between them.
pub fn import<T: Frame>(carry: Carry, stream: Stream) -> Result<(), CarryError> {
    let end = ImportEnd::<T>::new(&carry, stream)?;
    let key = keys::stream(&carry.rig, stream);
    match carry.udp.as_ref() {
        Some(link) => import_datagrams(end, link.receiver(), &carry, key),
        None => import_zenoh(end, &carry, key),
    }
}

/// The frames of `end`'s stream from zenoh's callback, until `stop` or a publisher fails.
fn import_zenoh<T: Frame>(end: ImportEnd<T>, carry: &Carry, key: String) -> Result<(), CarryError> {
    let end = Mutex::new(end);
    let failed: Arc<Mutex<Option<IpcError>>> = Arc::default();
    let (counts, index, failure, name) =
        (Arc::clone(&carry.counts), carry.index, Arc::clone(&failed), key.clone());
    let subscriber = carry
        .session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            let taken = monotonic_ns();
            let bytes = sample.payload().to_bytes();
            let Ok(mut end) = end.lock() else { return };
            match end.publish(&bytes, taken) {
                Some(Ok(())) => {
                    add(&counts.frames_in[index]);
                }
                Some(Err(e)) => {
                    if let Ok(mut f) = failure.lock() {
                        f.get_or_insert(e);
                    }
                }
                None => end.refuse(&name, &counts, bytes.len()),
            }
        })
        .wait()
        .map_err(|e| CarryError::zenoh(&key, e))?;
    while !carry.stop.is_set() {
        if let Some(source) = failed.lock().ok().and_then(|mut f| f.take()) {
            return Err(CarryError::Publish { key, source });
        }
        std::thread::sleep(TURN);
    }
    drop(subscriber);
    Ok(())
}

/// How often the controller's host says where it is on a UDP cycle path.
const HELLO_EVERY_NS: u64 = 200_000_000;
/// How long a UDP cycle path may be silent before its import warns: a port the other host cannot
/// reach (a firewall) would otherwise show only as the bridge's missing answers.
const SILENCE_WARNED_NS: u64 = 5_000_000_000;

/// The frames of `end`'s stream from the UDP cycle path, until `stop` or a publisher fails. The
/// controller's host says hello meanwhile, so the rig's host knows where to send the encoder.
fn import_datagrams<T: Frame>(
    mut end: ImportEnd<T>,
    mut from_link: Receiver,
    carry: &Carry,
    key: String,
) -> Result<(), CarryError> {
    // The thread is ours, and zenoh's are not on this path: it may sit above them.
    carry.take_seat();
    let mut hello = carry.udp.as_ref().filter(|_| end.stream == Stream::Encoder).map(CycleUdp::sender);
    let (mut said_hello, counts) = (0u64, &carry.counts);
    let mut heard = (monotonic_ns(), false); // the last datagram with the token; silence warned
    while !carry.stop.is_set() {
        if let Some(sender) = hello.as_mut().filter(|_| monotonic_ns() >= said_hello + HELLO_EVERY_NS) {
            said_hello = monotonic_ns();
            let _ = sender.send(Kind::Hello, &[], None); // a lost hello: the next one
        }
        let got = from_link.recv().map_err(|source| CarryError::Udp { key: key.clone(), source })?;
        let taken = monotonic_ns();
        if matches!(got, Received::Frame(..) | Received::Hello) {
            if heard.1 {
                tracing::info!("{key}: the other host's gateway is heard on the cycle's UDP socket again");
            }
            heard = (taken, false);
        } else if !heard.1 && taken.saturating_sub(heard.0) >= SILENCE_WARNED_NS {
            heard.1 = true;
            tracing::warn!(
                "{key}: nothing from the other host's gateway on the cycle's UDP socket for {} s \
                 (is this socket's port reachable from there?): the cycle cannot close",
                SILENCE_WARNED_NS / 1_000_000_000
            );
        }
        match got {
            Received::Frame(k, bytes) if k == kind(end.stream) => match end.publish(bytes, taken) {
                Some(Ok(())) => {
                    add(&counts.frames_in[carry.index]);
                    add(&counts.cycle_udp_in);
                }
                Some(Err(source)) => return Err(CarryError::Publish { key, source }),
                None => end.refuse(&key, counts, bytes.len()),
            },
            Received::Frame(..) | Received::Refused(_) => {
                let n = add(&counts.cycle_udp_refused);
                if worth_logging(n) {
                    tracing::warn!(
                        "{key}: refused a datagram on the cycle's UDP socket ({n} so far): {got:?}"
                    );
                }
            }
            Received::Hello | Received::Nothing => {}
        }
    }
    Ok(())
}

/// The iceoryx2 end of an import: its node and its publishers, used only under the import's
/// mutex, from zenoh's callback threads.
struct ImportEnd<T: Debug + Copy + ZeroCopySend + 'static> {
    outlet: Outlet<T>,
    /// The rig's host, torque: each cycle's hand-overs.
    link: Option<Outlet<LinkFrame>>,
    /// The controller's host in real time, encoder: the torque's way back.
    answerer: Option<Answerer>,
    _node: RigNode,
    stream: Stream,
    cycle_path: bool,
    ring: Option<Arc<HandoverRing>>,
    /// Hand-overs that could not be published.
    unlinked: u64,
}

impl<T: Frame> ImportEnd<T> {
    /// The publishers of `stream` (and of the cycle's hand-overs, and the torque's way back).
    fn new(carry: &Carry, stream: Stream) -> Result<Self, CarryError> {
        let node = RigNode::new(&carry.rig, &format!("gateway-in-{}", stream.as_str()), carry.mode)?;
        let outlet = node
            .outlet::<T>(stream)
            .map_err(|source| CarryError::ProducedHere { stream: stream.as_str(), source })?;
        let link = if carry.cycle_path && stream == Stream::Torque {
            Some(
                node.outlet::<LinkFrame>(Stream::Link)
                    .map_err(|source| CarryError::ProducedHere { stream: Stream::Link.as_str(), source })?,
            )
        } else {
            None
        };
        let answerer = match (&carry.ring, carry.answer) {
            (Some(ring), true) => Some(Answerer::new(
                &node,
                &carry.session,
                &carry.rig,
                (Arc::clone(ring), carry.udp.as_ref()),
                Arc::clone(&carry.counts),
            )?),
            _ => None,
        };
        Ok(ImportEnd {
            outlet,
            link,
            answerer,
            _node: node,
            stream,
            cycle_path: carry.cycle_path,
            ring: carry.ring.clone(),
            unlinked: 0,
        })
    }

    /// A frame of `len` bytes that is no frame of the stream: counted, and warned now and then.
    fn refuse(&self, key: &str, counts: &Counts, len: usize) {
        let n = add(&counts.malformed_frames);
        if worth_logging(n) {
            tracing::warn!(
                "{key}: refused a {len}-byte frame ({} bytes expected; {n} malformed frames so far)",
                hops::wire_size::<T>(self.cycle_path)
            );
        }
    }

    /// Publishes a frame from the link, taken at `taken`; `None` for bytes of the wrong size.
    fn publish(&mut self, bytes: &[u8], taken: u64) -> Option<Result<(), IpcError>> {
        let (frame, mut h) = hops::from_wire::<T>(bytes, self.cycle_path)?;
        if !self.cycle_path {
            return Some(self.outlet.send(frame));
        }
        hops::imported(self.stream, &mut h, taken, monotonic_ns());
        if let Some(ring) = &self.ring {
            ring.put(frame.k(), &h);
        }
        let clock = frame.on_the_clock().then_some(h.a_latch_ns);
        if let Some(Err(e)) = self.answerer.as_mut().map(|a| a.before(frame.k(), clock)) {
            return Some(Err(e));
        }
        let sent = self.outlet.send(frame);
        if let Some(Err(e)) = self.answerer.as_mut().filter(|_| sent.is_ok()).map(|a| a.after(frame.k(), &h))
        {
            return Some(Err(e));
        }
        if let Some(link) = self.link.as_ref().filter(|_| sent.is_ok()) {
            frame.stamp(&mut h);
            if let Err(e) = link.send(LinkFrame { k: frame.k(), handovers: h }) {
                self.unlinked += 1;
                let n = self.unlinked;
                if worth_logging(n) {
                    tracing::warn!("a remote cycle's hand-overs were not published ({n} so far): {e}");
                }
            }
        }
        Some(sent)
    }
}

// SAFETY: iceoryx2's `ipc` ports are not `Send` because their handles share single-threaded
// reference counts with the node and service they came from. An `ImportEnd` owns its node and
// every handle made from it, nothing outside refers to them, and the mutex around it lets one
// thread at a time touch any of them (zenoh's callbacks; the subscriber drops it with itself).
unsafe impl<T: Debug + Copy + ZeroCopySend + 'static> Send for ImportEnd<T> {}
