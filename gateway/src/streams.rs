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
//! and are imported from them (`datagrams`); zenoh still gets every frame for its other
//! subscribers.

use crate::carry::Carry;
use crate::datagrams::{self, DatagramIn};
use crate::error::CarryError;
use crate::hops::{self, Frame, Latches};
use crate::import_end::ImportEnd;
use crate::keys;
use crate::publish::{self, Outbound};
use crate::status::{self, add};
use ftc_shared::ipc::frames::{TelemetryFrame, TorqueFrame};
use ftc_shared::ipc::stream::{Inlet, RigNode, Stream};
use ftc_shared::ipc::IpcError;
use ftc_shared::monitor::link::Handovers;
use ftc_shared::platform::clock::monotonic_ns;
use ftc_shared::platform::realtime;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use zenoh::pubsub::Publisher;
use zenoh::Wait;

/// How often a carrying thread looks at the stop flag.
pub const TURN: Duration = Duration::from_millis(100);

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

/// Carries `stream` until `stop`: out to the link when it is produced on this host, else in.
pub fn carry<T: Frame>(carry: Carry, stream: Stream, out: bool) -> Result<(), CarryError> {
    if out {
        export::<T>(carry, stream)
    } else {
        import::<T>(carry, stream)
    }
}

/// Reads `stream` here and puts its frames on the link until `stop`; telemetry also as JSON. On
/// the rig's host with `--cycle-one-thread` the encoder's reader also takes each frame's torque.
pub fn export<T: Frame>(carry: Carry, stream: Stream) -> Result<(), CarryError> {
    let node = RigNode::new(&carry.rig, &format!("gateway-out-{}", stream.as_str()), carry.mode)?;
    let inlet = if carry.cycle_path { node.inlet::<T>(stream) } else { node.guest::<T>(stream) }?;
    let key = keys::stream(&carry.rig, stream);
    let udp = carry.udp.as_ref().map(|link| (link, datagrams::kind(stream)));
    let counts = Arc::clone(&carry.counts);
    let mut out = Outbound::new(&carry.session, &key, (carry.mode, carry.cycle_path), udp, counts)?;
    let json = match stream {
        Stream::Telemetry => {
            Some(publish::publisher(&carry.session, &keys::json_telemetry(&carry.rig), carry.mode, false)?)
        }
        _ => None,
    };
    let mut torque = torque_in(&carry)?;
    // Once the publisher is declared: a thread zenoh starts meanwhile must not inherit the seat.
    carry.take_seat();
    let (mut latches, mut due_ns) = (Latches::default(), None);
    while !carry.stop.is_set() {
        let Some(frame) = next_frame(&inlet, due_ns, carry.poll)? else {
            if let Some(torque) = torque.as_mut() {
                torque.drain()?; // the other host's hellos: where the encoder goes
            }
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
        let sent = out.put(&frame, handovers.as_ref());
        match torque.as_mut() {
            Some(torque) if sent => datagrams::answer(torque, frame.k(), latches.period_ns)?,
            Some(torque) => torque.drain()?,
            None => {}
        }
        if !sent {
            continue;
        }
        add(&carry.counts.frames_out[carry.index]);
        if let Some(json) = &json {
            put_json(json, &frame, &carry.rig);
        }
    }
    Ok(())
}

/// The rig's host with `--cycle-one-thread`: the torque's way in, for the encoder's reader to take
/// between its frames; its socket no longer waits in `recv`.
fn torque_in(carry: &Carry) -> Result<Option<DatagramIn<TorqueFrame>>, CarryError> {
    let Some(link) = carry.udp.as_ref().filter(|_| carry.take_torque) else {
        return Ok(None);
    };
    let key = keys::stream(&carry.rig, Stream::Torque);
    link.set_nonblocking().map_err(|source| CarryError::Udp { key: key.clone(), source })?;
    let torque = Carry { index: status::TORQUE, ..carry.clone() };
    let end = ImportEnd::<TorqueFrame>::new(&torque, Stream::Torque)?;
    Ok(Some(DatagramIn::new(end, link.receiver(), key, &torque)))
}

/// A telemetry frame as JSON on `ftc/<rig>/json/telemetry`; a failure is warned.
fn put_json<T: Frame>(json: &Publisher<'static>, frame: &T, rig: &str) {
    let telemetry: TelemetryFrame = bytemuck::pod_read_unaligned(bytemuck::bytes_of(frame));
    match serde_json::to_vec(&telemetry) {
        Ok(text) => {
            if let Err(e) = json.put(text).wait() {
                tracing::warn!("{}: {e}", keys::json_telemetry(rig));
            }
        }
        Err(e) => tracing::warn!("telemetry as JSON: {e}"),
    }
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
        Some(link) => datagrams::import(end, link, &carry, key),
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
                Some(Ok(_)) => {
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
