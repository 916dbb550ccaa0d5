//! The rig's iceoryx2 services (DESIGN.md, "Processes"): one publish-subscribe service per data
//! stream, `ftc/<rig>/<stream>`, paired with an event service of the same name, because only
//! listeners wake a waiting process. `Outlet` publishes and notifies; `Inlet` receives, and waits
//! on the event when nothing is there.
//!
//! QoS, on purpose:
//! - one publisher per stream (`max_publishers(1)`): a second controller, bridge or plant for the
//!   same rig is refused with [`IpcError::SecondPublisher`];
//! - lockstep: no safe overflow and `RetryUntilDelivered`, so no frame is ever lost (a slow reader
//!   slows the rig, which lockstep tolerates); buffers of 256 frames, 4096 for a recorder's tap;
//! - realtime: safe overflow (the newest frame wins, nothing blocks the cycle); a control reader
//!   (the controller on `encoder`, the bridge on `torque`) keeps 8 frames, a recorder's tap
//!   ([`RigNode::tap`]) and every reader of the other streams 4096; readers count gaps by `k`.
//!
//! The reader budget: each stream takes [`MAX_READERS`] subscribers and [`MAX_LISTENERS`]
//! listeners — the cycle reader, `up`'s recorder, a gateway, two `ftcctl record`s, `top`,
//! `metrics` and one `iox2` tool (`top` and `metrics` ask the channels today and take none).
//! Every reader but the cycle reader and `up`'s recorder is a *guest* ([`RigNode::guest`]): in
//! lockstep its frames are dropped when its buffer is full, so a stalled guest (a gateway whose
//! link is slow, a recorder under SIGSTOP) never blocks the rig; it sees the loss as a gap in `k`.

use crate::config::Mode;
use crate::ipc::error::{IpcCause, IpcError};
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::port_name::PortName;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use std::fmt::Debug;
use std::time::{Duration, Instant};

/// The data streams of a rig.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stream {
    Encoder,
    Torque,
    Drive,
    Plant,
    Telemetry,
    /// A remote cycle's hand-over times (`LinkFrame`), from the rig host's gateway.
    Link,
    /// Any other stream, with the control streams' QoS (benchmarks, tools).
    Named(&'static str),
}

impl Stream {
    pub fn as_str(self) -> &'static str {
        match self {
            Stream::Encoder => "encoder",
            Stream::Torque => "torque",
            Stream::Drive => "drive",
            Stream::Plant => "plant",
            Stream::Telemetry => "telemetry",
            Stream::Link => "link",
            Stream::Named(name) => name,
        }
    }

    /// `ftc/<rig>/<stream>`.
    pub fn service_name(self, rig: &str) -> String {
        format!("ftc/{rig}/{}", self.as_str())
    }

    /// A stream whose reader is on the cycle path: the controller's encoder frames, the bridge's
    /// torques.
    fn control(self) -> bool {
        matches!(self, Stream::Encoder | Stream::Torque | Stream::Named(_))
    }

    /// (largest subscriber buffer, safe overflow) for this stream in this mode.
    fn qos(self, mode: Mode) -> (usize, bool) {
        match mode {
            Mode::Lockstep => (4096, false),
            Mode::Realtime if matches!(self, Stream::Named(_)) => (CONTROL_BUFFER, true),
            Mode::Realtime => (4096, true),
        }
    }

    /// The buffer of a reader on the cycle path.
    fn reader_buffer(self, mode: Mode) -> usize {
        match mode {
            Mode::Lockstep => LOCKSTEP_BUFFER,
            Mode::Realtime if self.control() => CONTROL_BUFFER,
            Mode::Realtime => self.qos(mode).0,
        }
    }
}

/// A lockstep reader's buffer on the cycle path (a tap takes the stream's largest, 4096).
const LOCKSTEP_BUFFER: usize = 256;

/// How long a tap's wait sleeps between looks.
const TAP_NAP: Duration = Duration::from_micros(500);

/// A real-time control reader's buffer: a late reader finds at most this many old frames.
const CONTROL_BUFFER: usize = 8;

/// Subscribers a stream takes (the reader budget in the module's doc).
pub const MAX_READERS: usize = 8;

/// Listeners a stream's event service takes.
pub const MAX_LISTENERS: usize = 8;

/// The port name of a guest reader: in lockstep the publisher drops its frames, never waits.
pub const GUEST_PORT: &str = "guest";

/// A stream's name, its data service and its event service.
type StreamServices<T> = (String, PubSubFactory<ipc::Service, T, ()>, EventFactory<ipc::Service>);

/// A process's iceoryx2 node, for one rig.
#[derive(Debug)]
pub struct RigNode {
    node: Node<ipc::Service>,
    rig: String,
    mode: Mode,
}

/// Publishes frames of one stream and wakes its readers.
#[derive(Debug)]
pub struct Outlet<T: Debug + Copy + ZeroCopySend + 'static> {
    service: String,
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
}

/// Receives frames of one stream.
#[derive(Debug)]
pub struct Inlet<T: Debug + Copy + ZeroCopySend + 'static> {
    service: String,
    factory: PubSubFactory<ipc::Service, T, ()>,
    subscriber: Subscriber<ipc::Service, T, ()>,
    /// `None` for a recorder's tap, which polls: a listener costs every publish of the stream a
    /// notification (a syscall on the cycle path) that a poller never waits for.
    listener: Option<Listener<ipc::Service>>,
}

impl RigNode {
    /// A node named `ftc-<rig>-<role>`, with iceoryx2's signal handling off (ours decides).
    pub fn new(rig: &str, role: &str, mode: Mode) -> Result<Self, IpcError> {
        set_log_level_from_env_or(LogLevel::Warn);
        let node_name = format!("ftc-{rig}-{role}");
        let err = |cause: IpcCause| IpcError::Node { node: node_name.clone(), cause };
        let name = NodeName::new(&node_name).map_err(|e| err(e.into()))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&Config::default())
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| err(e.into()))?;
        Ok(RigNode { node, rig: rig.to_owned(), mode })
    }

    /// The iceoryx2 node, for services beyond the streams.
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    pub fn rig(&self) -> &str {
        &self.rig
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    fn services<T: Debug + Copy + ZeroCopySend + 'static>(
        &self,
        stream: Stream,
    ) -> Result<StreamServices<T>, IpcError> {
        let service = stream.service_name(&self.rig);
        let err = |cause: IpcCause| IpcError::Service { service: service.clone(), cause };
        let name = ServiceName::new(&service).map_err(|e| err(e.into()))?;
        let (buffer, overflow) = stream.qos(self.mode);
        let data = self
            .node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .max_publishers(1)
            .max_subscribers(MAX_READERS)
            .history_size(0)
            .subscriber_max_buffer_size(buffer)
            .enable_safe_overflow(overflow)
            .open_or_create()
            .map_err(|e| err(e.into()))?;
        let event = self
            .node
            .service_builder(&name)
            .event()
            .max_notifiers(2)
            .max_listeners(MAX_LISTENERS)
            .open_or_create()
            .map_err(|e| err(e.into()))?;
        Ok((service, data, event))
    }

    /// The publishing end of `stream`; refused when the stream already has a publisher.
    pub fn outlet<T: Debug + Copy + ZeroCopySend + 'static>(
        &self,
        stream: Stream,
    ) -> Result<Outlet<T>, IpcError> {
        let (service, data, event) = self.services::<T>(stream)?;
        let port = |cause: IpcCause| IpcError::Port { service: service.clone(), cause };
        let backpressure = match self.mode {
            Mode::Lockstep => BackpressureStrategy::RetryUntilDelivered,
            Mode::Realtime => BackpressureStrategy::DiscardData,
        };
        let builder = data.publisher_builder().max_loaned_samples(2).backpressure_strategy(backpressure);
        let builder = match self.mode {
            // A second handle on the service, for the handler to look up who is full.
            Mode::Lockstep => builder.set_backpressure_handler(guests_drop(self.services::<T>(stream)?.1)),
            Mode::Realtime => builder,
        };
        let publisher = match builder.create() {
            Ok(p) => p,
            Err(PublisherCreateError::ExceedsMaxSupportedPublishers) => {
                return Err(IpcError::SecondPublisher { service: service.clone() })
            }
            Err(e) => return Err(port(e.into())),
        };
        let notifier = event.notifier_builder().create().map_err(|e| port(e.into()))?;
        Ok(Outlet { service, publisher, notifier })
    }

    /// A reading end of `stream`, as the process on the cycle path reads it.
    pub fn inlet<T: Debug + Copy + ZeroCopySend + 'static>(
        &self,
        stream: Stream,
    ) -> Result<Inlet<T>, IpcError> {
        self.reader(stream, stream.reader_buffer(self.mode), true, None)
    }

    /// A recorder's reading end of `stream`: the largest buffer the stream allows (4096 frames
    /// in real time, seconds of the rig), so a recorder that polls every few milliseconds keeps
    /// every frame; and no listener, so the stream's publisher never notifies it (its waits
    /// sleep-poll).
    pub fn tap<T: Debug + Copy + ZeroCopySend + 'static>(
        &self,
        stream: Stream,
    ) -> Result<Inlet<T>, IpcError> {
        self.reader(stream, stream.qos(self.mode).0, false, None)
    }

    /// A guest's reading end of `stream`: a tap whose frames the publisher drops, in lockstep,
    /// when its buffer is full, so it never blocks the rig (the gateway, `ftcctl record`).
    pub fn guest<T: Debug + Copy + ZeroCopySend + 'static>(
        &self,
        stream: Stream,
    ) -> Result<Inlet<T>, IpcError> {
        self.reader(stream, stream.qos(self.mode).0, false, Some(GUEST_PORT))
    }

    fn reader<T: Debug + Copy + ZeroCopySend + 'static>(
        &self,
        stream: Stream,
        buffer: usize,
        wakes: bool,
        port_name: Option<&str>,
    ) -> Result<Inlet<T>, IpcError> {
        let (service, data, event) = self.services::<T>(stream)?;
        let port = |cause: IpcCause| IpcError::Port { service: service.clone(), cause };
        let mut builder = data.subscriber_builder().buffer_size(buffer);
        if let Some(name) = port_name {
            builder = builder.name(&PortName::new(name).map_err(|e| port(e.into()))?);
        }
        let subscriber = builder.create().map_err(|e| port(e.into()))?;
        let listener =
            if wakes { Some(event.listener_builder().create().map_err(|e| port(e.into()))?) } else { None };
        Ok(Inlet { service, factory: data, subscriber, listener })
    }
}

/// A lockstep publisher's answer to a full reader: wait for the cycle reader and `up`'s recorder
/// (no frame is lost), drop the frame for a guest ([`GUEST_PORT`]). It runs only when a buffer
/// is full; the last verdict is kept, so a long wait looks the reader up once.
fn guests_drop<T: Debug + Copy + ZeroCopySend + 'static>(
    data: PubSubFactory<ipc::Service, T, ()>,
) -> impl Fn(&BackpressureInfo) -> BackpressureAction + Send + 'static {
    let last = std::cell::Cell::new((0u128, BackpressureAction::Retry));
    move |info: &BackpressureInfo| {
        let (id, verdict) = last.get();
        if id == info.receiver_port_id {
            return verdict;
        }
        let mut verdict = BackpressureAction::Retry;
        data.dynamic_config().list_subscribers(|details| {
            if details.subscriber_id.value() == info.receiver_port_id {
                if details.subscriber_name.as_str() == GUEST_PORT {
                    verdict = BackpressureAction::DiscardData;
                }
                return CallbackProgression::Stop;
            }
            CallbackProgression::Continue
        });
        last.set((info.receiver_port_id, verdict));
        verdict
    }
}

impl<T: Debug + Copy + ZeroCopySend + 'static> Outlet<T> {
    /// Publishes a copy of `frame` and wakes the readers (no allocation).
    pub fn send(&self, frame: T) -> Result<(), IpcError> {
        let err = |cause: IpcCause| IpcError::Send { service: self.service.clone(), cause };
        self.publisher.send_copy(frame).map_err(|e| err(e.into()))?;
        self.notifier.notify().map_err(|e| err(e.into()))?;
        Ok(())
    }

    pub fn service(&self) -> &str {
        &self.service
    }
}

impl<T: Debug + Copy + ZeroCopySend + 'static> Inlet<T> {
    /// The oldest unread frame, if any.
    pub fn try_recv(&self) -> Result<Option<T>, IpcError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample)),
            Ok(None) => Ok(None),
            Err(e) => Err(IpcError::Receive { service: self.service.clone(), cause: e.into() }),
        }
    }

    /// The oldest unread frame, waiting up to `timeout` for one: polling for the first `poll`
    /// (`[realtime] poll_us`), then blocking on the stream's event. Each polling turn yields the
    /// CPU, so a poller never keeps the process that is to answer it off a shared core (three
    /// processes, two CPUs); a poller answers within a microsecond or two, a blocked reader
    /// pays the event's wake-up (50–65 µs on an idle vCPU here).
    pub fn recv_timeout(&self, timeout: Duration, poll: Duration) -> Result<Option<T>, IpcError> {
        let start = Instant::now();
        loop {
            if let Some(frame) = self.try_recv()? {
                return Ok(Some(frame));
            }
            let waited = start.elapsed();
            if waited >= timeout {
                return Ok(None);
            }
            if waited < poll {
                std::thread::yield_now();
                continue;
            }
            // A notification that came after the receive above is still pending: no lost wake-up.
            let Some(listener) = &self.listener else {
                std::thread::sleep((timeout - waited).min(TAP_NAP));
                continue;
            };
            match listener.timed_wait(|_| {}, timeout - waited) {
                Ok(_) => {}
                // A signal woke us: let the caller look at its stop flag.
                Err(ListenerWaitError::InterruptSignal) => return Ok(None),
                Err(e) => return Err(IpcError::Receive { service: self.service.clone(), cause: e.into() }),
            }
        }
    }

    /// The oldest unread frame, waiting until `deadline_ns` (CLOCK_MONOTONIC) for one: polling
    /// for the first `poll` (yielding each turn), then looking every `every`. For waits that must
    /// end on time: the listener's own timeout rounds up to the kernel's tick (4 ms here), while
    /// `clock_nanosleep` with 1 ns timer slack does not.
    pub fn recv_until(
        &self,
        deadline_ns: u64,
        poll: Duration,
        every: Duration,
    ) -> Result<Option<T>, IpcError> {
        let now = crate::platform::clock::monotonic_ns;
        let poll_until = now().saturating_add(poll.as_nanos() as u64).min(deadline_ns);
        let every_ns = every.as_nanos() as u64;
        loop {
            if let Some(frame) = self.try_recv()? {
                return Ok(Some(frame));
            }
            let t = now();
            if t >= deadline_ns {
                return Ok(None);
            }
            if t < poll_until {
                std::thread::yield_now();
                continue;
            }
            crate::platform::realtime::sleep_until((t + every_ns).min(deadline_ns), 0);
        }
    }

    /// True while the stream has its publisher (its producing process is up).
    pub fn has_publisher(&self) -> bool {
        self.factory.dynamic_config().number_of_publishers() > 0
    }

    pub fn service(&self) -> &str {
        &self.service
    }
}

/// The mode of the rig whose plant or bridge runs on this host, read off the QoS of its
/// `plant`, `drive` or `encoder` stream (safe overflow is real time); `None` while there is none.
/// A process that joins a running rig (a gateway) opens its streams with the same QoS this way.
pub fn rig_mode(rig: &str) -> Result<Option<Mode>, IpcError> {
    use iceoryx2::service::static_config::messaging_pattern::MessagingPattern;
    let wanted = [Stream::Plant, Stream::Drive, Stream::Encoder].map(|s| s.service_name(rig));
    let mut mode = None;
    ipc::Service::list(&Config::default(), |s| {
        if wanted.iter().any(|w| s.static_details.name().as_str() == w) {
            if let MessagingPattern::PublishSubscribe(p) = s.static_details.messaging_pattern() {
                mode = Some(if p.has_safe_overflow() { Mode::Realtime } else { Mode::Lockstep });
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::Service { service: format!("ftc/{rig}/*"), cause: e.into() })?;
    Ok(mode)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    /// A guest that never reads fills its buffer; the lockstep publisher then drops the guest's
    /// frames and goes on, while the cycle reader still gets every frame. Without the guest rule
    /// the 4097th send would wait for the guest for ever (the thread would not come back).
    #[test]
    fn a_full_guest_never_holds_a_lockstep_publisher() {
        let (done, finished) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let rig = format!("test-guest-{}", std::process::id());
            let node = RigNode::new(&rig, "test", Mode::Lockstep).unwrap();
            let stream = Stream::Named("guest-check");
            let outlet = node.outlet::<u64>(stream).unwrap();
            let cycle_reader = node.inlet::<u64>(stream).unwrap();
            let guest = node.guest::<u64>(stream).unwrap();
            for k in 0..10_000u64 {
                outlet.send(k).unwrap();
                assert_eq!(cycle_reader.try_recv().unwrap(), Some(k));
            }
            let mut kept = 0;
            while let Some(k) = guest.try_recv().unwrap() {
                assert_eq!(k, kept, "a guest keeps the frames it had room for, in order");
                kept += 1;
            }
            done.send(kept).unwrap();
        });
        let kept = finished.recv_timeout(Duration::from_secs(60)).expect("the publisher waited for a guest");
        assert_eq!(kept, 4096);
    }
}
