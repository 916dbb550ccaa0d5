//! The UDP cycle path's way in (`cycle_udp`): each datagram of a cycle-path stream published on
//! this host. By default a thread blocks in `recv` and wakes as each datagram comes (`import`). On
//! the rig's host with `--cycle-one-thread` the encoder's reader takes each frame's torque itself
//! (`answer`): it sent the frame, so it knows the answer is due within a round trip and polls the
//! socket for it, as the controller's host polls its controller (`answer.rs`): a wake-up less a
//! cycle.

use crate::answer::{wait_window, LOOK_EVERY_NS};
use crate::carry::Carry;
use crate::cycle_udp::{CycleUdp, Kind, Received, Receiver};
use crate::error::CarryError;
use crate::hops::Frame;
use crate::import_end::ImportEnd;
use crate::status::{add, worth_logging, Counts};
use ftc_shared::ipc::frames::TorqueFrame;
use ftc_shared::ipc::stream::Stream;
use ftc_shared::platform::clock::monotonic_ns;
use ftc_shared::platform::realtime;
use std::sync::Arc;

/// How often the controller's host says where it is on a UDP cycle path.
const HELLO_EVERY_NS: u64 = 200_000_000;
/// How long a UDP cycle path may be silent before its import warns: a port the other host cannot
/// reach (a firewall) would otherwise show only as the bridge's missing answers.
const SILENCE_WARNED_NS: u64 = 5_000_000_000;

/// What one look at the socket gave.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Taken {
    /// A frame of the stream, published: its cycle.
    Frame(u64),
    /// A hello, or a datagram refused (and counted).
    Other,
    /// Nothing within the socket's read timeout (at once on a socket that does not wait).
    Nothing,
}

/// A cycle-path stream's frames from the UDP socket, published here.
pub struct DatagramIn<T: Frame> {
    end: ImportEnd<T>,
    from_link: Receiver,
    key: String,
    /// The stream's index in `Counts::frames_in`.
    index: usize,
    counts: Arc<Counts>,
    /// When the last datagram with the token came, and whether the silence since was warned.
    heard: (u64, bool),
}

impl<T: Frame> DatagramIn<T> {
    pub fn new(end: ImportEnd<T>, from_link: Receiver, key: String, carry: &Carry) -> Self {
        let counts = Arc::clone(&carry.counts);
        DatagramIn { end, from_link, key, index: carry.index, counts, heard: (monotonic_ns(), false) }
    }

    /// One look at the socket, waiting as long as it waits: a frame of the stream is published.
    pub fn take(&mut self) -> Result<Taken, CarryError> {
        let key = &self.key;
        let got = self.from_link.recv().map_err(|source| CarryError::Udp { key: key.clone(), source })?;
        let taken = monotonic_ns();
        let heard = &mut self.heard;
        if matches!(got, Received::Frame(..) | Received::Hello) {
            if heard.1 {
                tracing::info!("{key}: the other host's gateway is heard on the cycle's UDP socket again");
            }
            *heard = (taken, false);
        } else if !heard.1 && taken.saturating_sub(heard.0) >= SILENCE_WARNED_NS {
            heard.1 = true;
            tracing::warn!(
                "{key}: nothing from the other host's gateway on the cycle's UDP socket for {} s \
                 (is this socket's port reachable from there?): the cycle cannot close",
                SILENCE_WARNED_NS / 1_000_000_000
            );
        }
        let counts = &self.counts;
        Ok(match got {
            Received::Frame(k, bytes) if k == kind(self.end.stream) => match self.end.publish(bytes, taken) {
                Some(Ok(cycle)) => {
                    add(&counts.frames_in[self.index]);
                    add(&counts.cycle_udp_in);
                    Taken::Frame(cycle)
                }
                Some(Err(source)) => return Err(CarryError::Publish { key: key.clone(), source }),
                None => {
                    self.end.refuse(key, counts, bytes.len());
                    Taken::Other
                }
            },
            Received::Frame(..) | Received::Refused(_) => {
                let n = add(&counts.cycle_udp_refused);
                if worth_logging(n) {
                    tracing::warn!(
                        "{key}: refused a datagram on the cycle's UDP socket ({n} so far): {got:?}"
                    );
                }
                Taken::Other
            }
            Received::Hello => Taken::Other,
            Received::Nothing => Taken::Nothing,
        })
    }

    /// Everything the socket holds now (it must not wait: `CycleUdp::set_nonblocking`).
    pub fn drain(&mut self) -> Result<(), CarryError> {
        while self.take()? != Taken::Nothing {}
        Ok(())
    }
}

/// The datagram kind of a cycle-path stream.
pub fn kind(stream: Stream) -> Kind {
    if stream == Stream::Torque {
        Kind::Torque
    } else {
        Kind::Encoder
    }
}

/// The frames of `end`'s stream from the UDP cycle path, until `stop` or a publisher fails, by a
/// thread blocked in `recv` between them. The controller's host says hello meanwhile, so the rig's
/// host knows where to send the encoder.
pub fn import<T: Frame>(
    end: ImportEnd<T>,
    link: &CycleUdp,
    carry: &Carry,
    key: String,
) -> Result<(), CarryError> {
    // The thread is ours, and zenoh's are not on this path: it may sit above them.
    carry.take_seat();
    let mut hello = (end.stream == Stream::Encoder).then(|| link.sender());
    let mut said_hello = 0u64;
    let mut from_link = DatagramIn::new(end, link.receiver(), key, carry);
    while !carry.stop.is_set() {
        if let Some(sender) = hello.as_mut().filter(|_| monotonic_ns() >= said_hello + HELLO_EVERY_NS) {
            said_hello = monotonic_ns();
            let _ = sender.send(Kind::Hello, &[], None); // a lost hello: the next one
        }
        from_link.take()?;
    }
    Ok(())
}

/// The rig's host with `--cycle-one-thread`: after encoder frame `k` went out, its torque from the
/// socket, polled for (yielding each turn) up to half a period, then looked for every 20 µs until
/// an eighth of a period before the next frame, as the controller's host waits for its controller
/// (`answer.rs`). Late torques that come first are published as they come (the bridge counts them
/// late); one that comes later still goes out at the next look.
pub fn answer(
    torque: &mut DatagramIn<TorqueFrame>,
    k: u64,
    period_ns: Option<u64>,
) -> Result<(), CarryError> {
    let (poll_until, end) = wait_window(monotonic_ns(), period_ns);
    loop {
        let got = torque.take()?;
        if matches!(got, Taken::Frame(cycle) if cycle >= k) {
            return Ok(());
        }
        let t = monotonic_ns();
        if t >= end {
            return Ok(()); // also when datagrams keep coming: a flood never holds the encoder
        }
        if got != Taken::Nothing {
            continue; // more may be waiting
        }
        if t < poll_until {
            std::thread::yield_now();
        } else {
            realtime::sleep_until((t + LOOK_EVERY_NS).min(end), 0);
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::cycle_udp::CycleUdp;
    use crate::status::TORQUE;
    use ftc_shared::config::Mode;
    use ftc_shared::ipc::stream::RigNode;
    use ftc_shared::monitor::link::Handovers;
    use ftc_shared::platform::stop::StopFlag;
    use std::time::Duration;
    use zenoh::Wait;

    /// The rig's host with `--cycle-one-thread`, through a real socket and real iceoryx2 shared
    /// memory: the encoder's reader waits for frame k's torque past a keep-alive, a stranger's hello
    /// and a late torque (each published or counted as it comes), and a wait with no answer ends.
    #[test]
    fn the_encoders_reader_takes_its_torque_from_the_socket_and_publishes_what_comes_first() {
        let t = Duration::from_millis(200);
        let key = crate::cycle_udp::CycleKey::from_bytes([7; 32]);
        let rig_udp = CycleUdp::listen(([127, 0, 0, 1], 0).into(), key, t).unwrap();
        let at = rig_udp.local_addr().unwrap();
        let remote = CycleUdp::connect(at, key, t).unwrap();
        crate::cycle_udp::test_support::shake_hands(&rig_udp, &remote);
        rig_udp.set_nonblocking().unwrap();
        let mut config = zenoh::Config::default();
        config.insert_json5("scouting/multicast/enabled", "false").unwrap();
        config.insert_json5("listen/endpoints", "[]").unwrap();
        let rig = format!("test-dg-{}", std::process::id());
        let carry = Carry {
            session: zenoh::open(config).wait().unwrap(),
            rig: rig.clone(),
            mode: Mode::Realtime,
            counts: Arc::default(),
            stop: StopFlag::default(),
            index: TORQUE,
            cycle_path: true,
            ring: None,
            answer: false,
            seat: None,
            udp: Some(rig_udp.clone()),
            take_torque: true,
            poll: Duration::ZERO,
        };
        let end = ImportEnd::<TorqueFrame>::new(&carry, Stream::Torque).unwrap();
        let mut torque = DatagramIn::new(end, rig_udp.receiver(), "torque".into(), &carry);
        let reader = RigNode::new(&rig, "test-reader", Mode::Realtime).unwrap();
        let bridge = reader.tap::<TorqueFrame>(Stream::Torque).unwrap();
        assert_eq!(torque.take().unwrap(), Taken::Nothing, "an empty socket does not wait");

        let stranger = CycleUdp::connect(at, crate::cycle_udp::CycleKey::from_bytes([8; 32]), t).unwrap();
        let answer_to = |k: u64| TorqueFrame { k, ..bytemuck::Zeroable::zeroed() };
        let h = Handovers::default();
        let sender = std::thread::spawn(move || {
            let mut to_rig = remote.sender();
            to_rig.send(Kind::Hello, &[], None).unwrap();
            stranger.sender().send(Kind::Hello, &[], None).unwrap(); // no session: its hello, refused
            to_rig.send(Kind::Torque, bytemuck::bytes_of(&answer_to(4)), Some(&h)).unwrap();
            std::thread::sleep(Duration::from_millis(2));
            to_rig.send(Kind::Torque, bytemuck::bytes_of(&answer_to(5)), Some(&h)).unwrap();
        });
        // A period of a second: the answer comes within its polling half.
        answer(&mut torque, 5, Some(1_000_000_000)).unwrap();
        sender.join().unwrap();
        let published: Vec<u64> = std::iter::from_fn(|| bridge.try_recv().unwrap()).map(|f| f.k).collect();
        assert_eq!(published, [4, 5], "the late answer first, then frame 5's; the stranger's refused");
        let counts = carry.counts.snapshot();
        assert_eq!((counts.frames_in[TORQUE], counts.cycle_udp_refused), (2, 1));

        answer(&mut torque, 6, Some(2_000_000)).unwrap(); // no answer: back for the next frame
        torque.drain().unwrap();
        assert_eq!(bridge.try_recv().unwrap().map(|f| f.k), None);
    }
}
