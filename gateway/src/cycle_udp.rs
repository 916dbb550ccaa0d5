//! The cycle path over a UDP socket of its own, for a remote controller in real time (the default;
//! `--cycle-on-zenoh` keeps it on zenoh): the encoder to the controller and its torque back skip
//! zenoh's transport, whose own round trip here was 2–7× a bare UDP ping-pong's (docs/two-hosts.md).
//! One datagram a frame, its hand-overs behind it (`hops`), read by a thread blocked in `recv`.
//! Everything else stays on zenoh: the other streams, the channels, the status, and every
//! cycle-path frame for zenoh's other subscribers.
//!
//! Every datagram is sealed (`cycle_key`): a handshake under the run's key, which the rig's gateway
//! tells the other host over zenoh, opens a session; the frames go under the session's key, each
//! with a counter. The other host says hello every 200 ms (its nonce until it is welcomed, then a
//! keep-alive in the session); the rig's host answers a new hello with a welcome, and takes the
//! session, and the address it comes from, at its first sealed datagram. A restarted remote
//! gateway is found again so; a replayed one is not. UDP neither retransmits nor encrypts here: a
//! lost frame is a missed cycle, as a late one is, and lockstep (every frame, in order) keeps its
//! cycle on zenoh's reliable channel.

use crate::cycle_key::{header, Header, Seal, KINDS};
pub use crate::cycle_key::{CycleKey, Kind, Refused, MAX_DATAGRAM};
use crate::cycle_key::{HEADER, TAG};
use ftc_shared::ipc::frames::{EncoderFrame, TorqueFrame};
use ftc_shared::monitor::link::Handovers;
use std::io;
use std::mem::size_of;
use std::net::{SocketAddr, UdpSocket};
use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// How many sessions offered are kept open to a first sealed datagram.
const OFFERED: usize = 4;
/// How long a send may block (a full socket buffer): the frame is dropped after it.
const SEND_TIMEOUT: Duration = Duration::from_millis(1);

const _: () = assert!(
    HEADER + size_of::<EncoderFrame>() + size_of::<Handovers>() + TAG <= MAX_DATAGRAM
        && HEADER + size_of::<TorqueFrame>() + size_of::<Handovers>() + TAG <= MAX_DATAGRAM,
    "a cycle-path frame with its hand-overs does not fit a datagram"
);

/// Which end of the cycle path this socket is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum End {
    /// The rig's host: bound, answering hellos.
    Rig,
    /// The other host: its nonce for this gateway's run, and where the rig's gateway is.
    Remote { nonce: u64, rig: SocketAddr },
}

impl End {
    /// Whether a datagram of `kind` comes to this end: one of its own sent back would otherwise
    /// open (both ways share the session's key) and could move the rig's peer.
    fn takes(self, kind: Kind) -> bool {
        match self {
            End::Rig => matches!(kind, Kind::Hello | Kind::Torque),
            End::Remote { .. } => matches!(kind, Kind::Welcome | Kind::Encoder),
        }
    }
}

/// The session both threads of a gateway use: its seal and where its peer is. Read without a lock
/// unless it changed (a generation count).
#[derive(Debug)]
struct Shared {
    run_key: CycleKey,
    /// The run's key as a seal, for the handshake and to derive each session's.
    run: Seal,
    end: End,
    generation: AtomicU64,
    session: Mutex<Option<(Seal, SocketAddr)>>,
    /// Each kind's last counter sent: one thread sends each kind.
    sent: [AtomicU64; KINDS.len()],
}

impl Shared {
    fn set(&self, seal: Seal, peer: SocketAddr) {
        if let Ok(mut s) = self.session.lock() {
            *s = Some((seal, peer));
            self.generation.fetch_add(1, Ordering::Release);
        }
    }

    /// The session as it is now, if it changed since `seen` (which it updates).
    fn changed(&self, seen: &mut u64) -> Option<Option<(Seal, SocketAddr)>> {
        let generation = self.generation.load(Ordering::Acquire);
        if generation == *seen {
            return None;
        }
        *seen = generation;
        Some(self.session.lock().map(|s| s.clone()).unwrap_or(None))
    }

    fn next(&self, kind: Kind) -> u64 {
        self.sent[kind.index()].fetch_add(1, Ordering::Relaxed) + 1
    }
}

/// One gateway's cycle-path socket, shared by its sending and receiving threads.
#[derive(Debug, Clone)]
pub struct CycleUdp {
    socket: Arc<UdpSocket>,
    shared: Arc<Shared>,
}

impl CycleUdp {
    /// The rig's host: bound at `addr`, sealing with `key`; its peer is whoever opens a session.
    pub fn listen(addr: SocketAddr, key: CycleKey, read_timeout: Duration) -> io::Result<Self> {
        Self::new(UdpSocket::bind(addr)?, key, End::Rig, read_timeout)
    }

    /// The other host: bound anywhere, connected to the rig's gateway at `addr`, whose key is `key`.
    pub fn connect(addr: SocketAddr, key: CycleKey, read_timeout: Duration) -> io::Result<Self> {
        let any: SocketAddr = if addr.is_ipv4() {
            ([0, 0, 0, 0], 0).into()
        } else {
            (std::net::Ipv6Addr::UNSPECIFIED, 0).into()
        };
        let socket = UdpSocket::bind(any)?;
        socket.connect(addr)?;
        let nonce = rand::random::<u64>().max(1);
        Self::new(socket, key, End::Remote { nonce, rig: addr }, read_timeout)
    }

    fn new(socket: UdpSocket, run_key: CycleKey, end: End, read_timeout: Duration) -> io::Result<Self> {
        socket.set_read_timeout(Some(read_timeout))?;
        socket.set_write_timeout(Some(SEND_TIMEOUT))?;
        let shared = Shared {
            run_key,
            run: Seal::run(&run_key),
            end,
            generation: AtomicU64::new(0),
            session: Mutex::new(None),
            sent: Default::default(),
        };
        Ok(CycleUdp { socket: Arc::new(socket), shared: Arc::new(shared) })
    }

    /// Every `recv` returns at once (`Received::Nothing` when nothing is there), and a send to a
    /// full buffer fails at once: for one thread that looks at the socket between its other work
    /// (`datagrams::answer`).
    pub fn set_nonblocking(&self) -> io::Result<()> {
        self.socket.set_nonblocking(true)
    }

    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    pub fn key(&self) -> CycleKey {
        self.shared.run_key
    }

    pub fn sender(&self) -> Sender {
        Sender { link: self.clone(), seen: 0, session: None, buf: [0; MAX_DATAGRAM] }
    }

    pub fn receiver(&self) -> Receiver {
        Receiver {
            link: self.clone(),
            seen: 0,
            session: None,
            pending: Default::default(),
            taken: [0; KINDS.len()],
            buf: [0; MAX_DATAGRAM],
            out: [0; MAX_DATAGRAM],
        }
    }

    /// Seals `parts` as a datagram of `kind` with `seal` into `buf` and sends it to `to`.
    fn send(
        &self,
        buf: &mut [u8; MAX_DATAGRAM],
        (seal, to): (&Seal, SocketAddr),
        kind: Kind,
        parts: &[&[u8]],
    ) -> io::Result<()> {
        let n = seal.seal(buf, kind, self.shared.next(kind), parts);
        self.socket.send_to(&buf[..n], to).map(|_| ())
    }
}

/// A thread's way out: its own buffer, and the session as it last saw it.
#[derive(Debug)]
pub struct Sender {
    link: CycleUdp,
    seen: u64,
    session: Option<(Seal, SocketAddr)>,
    buf: [u8; MAX_DATAGRAM],
}

impl Sender {
    /// Sends `frame` and its hand-overs as one datagram of `kind`; `Ok(false)` while no session is
    /// open. A hello goes before one too: the other host's nonce, under the run's key.
    pub fn send(&mut self, kind: Kind, frame: &[u8], h: Option<&Handovers>) -> io::Result<bool> {
        if let Some(now) = self.link.shared.changed(&mut self.seen) {
            self.session = now;
        }
        let h = h.map(bytemuck::bytes_of).unwrap_or_default();
        match (&self.session, kind, self.link.shared.end) {
            (Some((seal, peer)), _, _) => self.link.send(&mut self.buf, (seal, *peer), kind, &[frame, h]),
            (None, Kind::Hello, End::Remote { nonce, rig }) => {
                let run = &self.link.shared.run;
                self.link.send(&mut self.buf, (run, rig), Kind::Hello, &[&nonce.to_le_bytes()])
            }
            (None, _, _) => return Ok(false),
        }
        .map(|()| true)
    }
}

/// What one `recv` gave.
#[derive(Debug, PartialEq, Eq)]
pub enum Received<'a> {
    /// A frame of `kind`: its bytes on the link (`hops::from_wire`).
    Frame(Kind, &'a [u8]),
    /// The handshake's: a hello or a welcome under the run's key, a keep-alive in the session.
    Hello,
    Refused(Refused),
    /// Nothing within the read timeout, or an error the next datagram may not have (the peer's
    /// port unreachable while its gateway restarts).
    Nothing,
}

/// The receiving thread's end: its buffers, the session as it knows it, the counters taken in it;
/// on the rig's host the session a welcome offered, until a datagram sealed in it comes.
#[derive(Debug)]
pub struct Receiver {
    link: CycleUdp,
    seen: u64,
    session: Option<(Seal, SocketAddr)>,
    /// The sessions the last few welcomes offered (a replayed hello takes one slot, not all).
    pending: [Option<Seal>; OFFERED],
    taken: [u64; KINDS.len()],
    buf: [u8; MAX_DATAGRAM],
    out: [u8; MAX_DATAGRAM],
}

impl Receiver {
    /// The next datagram, waiting up to the socket's read timeout; an error that is not the
    /// network's passing state is returned.
    pub fn recv(&mut self) -> io::Result<Received<'_>> {
        let (n, from) = match self.link.socket.recv_from(&mut self.buf) {
            Ok(got) => got,
            Err(e) if passing(&e) => return Ok(Received::Nothing),
            Err(e) => return Err(e),
        };
        if let Some(now) = self.link.shared.changed(&mut self.seen) {
            self.adopt(now);
        }
        match self.check(n, from) {
            Ok(Some((kind, body))) => Ok(Received::Frame(kind, &self.buf[body])),
            Ok(None) => Ok(Received::Hello),
            Err(why) => Ok(Received::Refused(why)),
        }
    }

    /// A session another thread of this gateway opened, or a peer that moved.
    fn adopt(&mut self, now: Option<(Seal, SocketAddr)>) {
        let old = self.session.as_ref().map(|(s, _)| s.session);
        if now.as_ref().map(|(s, _)| s.session) != old {
            self.taken = [0; KINDS.len()];
        }
        self.session = now;
    }

    /// Datagram `n` bytes long from `from`: a frame's kind and body (where it lies in the
    /// buffer), or `None` for the handshake's.
    fn check(&mut self, n: usize, from: SocketAddr) -> Result<Option<(Kind, Range<usize>)>, Refused> {
        let (h, body) = header(&self.buf[..n])?;
        if h.session == 0 {
            self.link.shared.run.opens(&self.buf[..n])?;
            let mut words = [0u8; 16];
            let len = body.len().min(words.len());
            words[..len].copy_from_slice(&self.buf[body.start..body.start + len]);
            return self.handshake(h.kind, &words[..len], from).map(|()| None);
        }
        if !self.link.shared.end.takes(h.kind) {
            return Err(Refused::Direction(h.kind));
        }
        let current = self.session.as_ref().filter(|(s, _)| s.session == h.session);
        let offered = self
            .pending
            .iter()
            .enumerate()
            .find_map(|(i, s)| s.as_ref().filter(|s| s.session == h.session).map(|s| (i, s)));
        match (current, offered) {
            (Some((seal, _)), _) => seal.opens(&self.buf[..n])?,
            (None, Some((i, seal))) => {
                seal.opens(&self.buf[..n])?;
                self.open(i, from);
            }
            (None, None) => return Err(Refused::Session(h.session)),
        }
        self.count(h)?;
        if self.session.as_ref().is_some_and(|(_, peer)| *peer != from) {
            self.moved(from);
        }
        Ok(matches!(h.kind, Kind::Encoder | Kind::Torque).then_some((h.kind, body)))
    }
}

impl Receiver {
    /// A hello (the rig's host) or a welcome (the other host), under the run's key.
    fn handshake(&mut self, kind: Kind, body: &[u8], from: SocketAddr) -> Result<(), Refused> {
        let word = |i: usize| {
            body.get(i * 8..i * 8 + 8).map(|w| u64::from_le_bytes(w.try_into().unwrap_or_default()))
        };
        match (self.link.shared.end, kind) {
            (End::Rig, Kind::Hello) => {
                let hello = word(0).ok_or(Refused::Short(body.len()))?;
                if self.session.as_ref().is_some_and(|(s, _)| s.hello == hello) {
                    return Ok(()); // the session's own hello, late or replayed
                }
                let session = self.offer(hello);
                let mut words = [0u8; 16];
                words[..8].copy_from_slice(&hello.to_le_bytes());
                words[8..].copy_from_slice(&session.to_le_bytes());
                let _ =
                    self.link.send(&mut self.out, (&self.link.shared.run, from), Kind::Welcome, &[&words]);
                Ok(())
            }
            (End::Remote { nonce, rig }, Kind::Welcome) => {
                let (hello, session) = (word(0), word(1));
                if hello != Some(nonce) {
                    return Err(Refused::Handshake(kind)); // another run's, or a replay
                }
                if self.session.is_none() {
                    let session = session.filter(|&s| s != 0).ok_or(Refused::Handshake(kind))?;
                    let seal = self.link.shared.run.derive(session, nonce);
                    self.link.shared.set(seal.clone(), rig);
                    self.adopt(Some((seal.clone(), rig)));
                    tracing::info!("the cycle's UDP session with {rig} is open");
                    let _ = self.link.send(&mut self.out, (&seal, rig), Kind::Hello, &[]);
                }
                Ok(())
            }
            _ => Err(Refused::Handshake(kind)),
        }
    }

    /// The rig's host: the session offered to hello `hello` (the same again for a hello sent
    /// again), in the slot of the oldest offer if it is new; its number.
    fn offer(&mut self, hello: u64) -> u64 {
        if let Some(seal) = self.pending.iter().flatten().find(|s| s.hello == hello) {
            return seal.session;
        }
        let session = rand::random::<u64>().max(1);
        self.pending.rotate_right(1);
        self.pending[0] = Some(self.link.shared.run.derive(session, hello));
        session
    }

    /// The rig's host: offered session `i` is the one now, its peer at `from`.
    fn open(&mut self, i: usize, from: SocketAddr) {
        let offered = self.pending[i].take();
        self.pending = Default::default();
        if let Some(seal) = offered {
            self.link.shared.set(seal.clone(), from);
            self.adopt(Some((seal, from)));
            tracing::info!("the cycle's UDP peer is {from}, in a session of its own");
        }
    }

    /// A datagram of the session must be past the last of its kind taken.
    fn count(&mut self, h: Header) -> Result<(), Refused> {
        let last = &mut self.taken[h.kind.index()];
        if h.counter <= *last {
            return Err(Refused::Stale { counter: h.counter, last: *last });
        }
        *last = h.counter;
        Ok(())
    }

    /// The peer sends from another address now (its sealed datagram says so).
    fn moved(&mut self, from: SocketAddr) {
        if let Some((seal, peer)) = self.session.as_mut() {
            *peer = from;
            self.link.shared.set(seal.clone(), from);
            tracing::info!("the cycle's UDP peer is {from} now");
        }
    }
}

/// A timeout, an interrupted call, or an ICMP error from a peer not (yet) there.
fn passing(e: &io::Error) -> bool {
    use io::ErrorKind::*;
    matches!(e.kind(), WouldBlock | TimedOut | Interrupted | ConnectionRefused | ConnectionReset)
}

/// An endpoint's socket address: `tcp/10.0.0.1:7447#iface=eth0` → 10.0.0.1:7447 (a host name
/// resolved); `None` for one without a host and port.
fn endpoint_addr(endpoint: &str) -> Option<SocketAddr> {
    let host_port = endpoint.split_once('/').map_or(endpoint, |(_, rest)| rest);
    let host_port = host_port.split_once('#').map_or(host_port, |(addr, _)| addr);
    use std::net::ToSocketAddrs;
    host_port.to_socket_addrs().ok()?.next()
}

/// Where the rig's gateway takes the cycle's datagrams unless `--cycle-udp` says: the address its
/// zenoh endpoint listens on, the next port (tcp/10.0.0.1:7447 → 10.0.0.1:7448).
pub fn default_bind(listen: &str) -> Option<SocketAddr> {
    let at = endpoint_addr(listen)?;
    Some(SocketAddr::new(at.ip(), at.port().checked_add(1)?))
}

/// Where the other host sends to: the rig gateway's bound address, or, when it is bound to every
/// address, the host the other gateway reached over zenoh (`--connect`'s endpoint) at its port.
pub fn target(bound: SocketAddr, connect: &str) -> Option<SocketAddr> {
    if !bound.ip().is_unspecified() {
        return Some(bound);
    }
    Some(SocketAddr::new(endpoint_addr(connect)?.ip(), bound.port()))
}

#[cfg(test)]
pub mod test_support {
    use super::*;

    /// The other host's hello, the rig host's welcome, the keep-alive that opens the session there:
    /// `rig`'s and `remote`'s receivers read their socket for it (200 ms each at most).
    pub fn shake_hands(rig: &CycleUdp, remote: &CycleUdp) {
        remote.sender().send(Kind::Hello, &[], None).expect("hello");
        let (mut at_rig, mut at_remote) = (rig.receiver(), remote.receiver());
        assert_eq!(at_rig.recv().expect("rig"), Received::Hello, "the hello");
        assert_eq!(at_remote.recv().expect("remote"), Received::Hello, "the welcome");
        assert_eq!(at_rig.recv().expect("rig"), Received::Hello, "the keep-alive that opens the session");
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::test_support::shake_hands;
    use super::*;

    const T: Duration = Duration::from_millis(200);

    fn key(byte: u8) -> CycleKey {
        CycleKey::from_bytes([byte; 32])
    }

    /// A socket in the middle, and the other host's end sending to it.
    fn tapped() -> (UdpSocket, CycleUdp) {
        let tap = UdpSocket::bind("127.0.0.1:0").unwrap();
        tap.set_read_timeout(Some(T)).unwrap();
        let end = CycleUdp::connect(tap.local_addr().unwrap(), key(7), T).unwrap();
        (tap, end)
    }

    fn pair() -> (CycleUdp, CycleUdp) {
        let rig = CycleUdp::listen(([127, 0, 0, 1], 0).into(), key(7), T).unwrap();
        let remote = CycleUdp::connect(rig.local_addr().unwrap(), key(7), T).unwrap();
        (rig, remote)
    }

    #[test]
    fn a_session_opens_by_hello_and_welcome_and_then_carries_frames_both_ways() {
        let (rig, remote) = pair();
        let (mut to_remote, mut from_remote) = (rig.sender(), rig.receiver());
        assert!(!to_remote.send(Kind::Encoder, b"early", None).unwrap(), "no session yet: nothing sent");
        assert!(!remote.sender().send(Kind::Torque, b"early", None).unwrap());
        shake_hands(&rig, &remote);
        let h = Handovers { a_latch_ns: 5, ..Handovers::default() };
        assert!(to_remote.send(Kind::Encoder, b"k=1", Some(&h)).unwrap());
        let mut at_remote = remote.receiver();
        let Received::Frame(Kind::Encoder, body) = at_remote.recv().unwrap() else { panic!("no frame") };
        assert_eq!(body.len(), 3 + std::mem::size_of::<Handovers>());
        assert_eq!(&body[..3], b"k=1");
        assert!(remote.sender().send(Kind::Torque, b"tau", None).unwrap());
        assert_eq!(from_remote.recv().unwrap(), Received::Frame(Kind::Torque, b"tau"));
    }

    #[test]
    fn a_host_without_the_key_is_refused_and_gets_nothing() {
        let (rig, remote) = pair();
        let stranger = CycleUdp::connect(rig.local_addr().unwrap(), key(8), T).unwrap();
        stranger.sender().send(Kind::Hello, &[], None).unwrap();
        let mut at_rig = rig.receiver();
        assert_eq!(at_rig.recv().unwrap(), Received::Refused(Refused::Seal));
        assert_eq!(stranger.receiver().recv().unwrap(), Received::Nothing, "no welcome for it");
        shake_hands(&rig, &remote);
        // A datagram in the session's number, sealed with what the stranger has.
        let forged = Seal::run(&key(8)).derive(0x1234, 1);
        let mut buf = [0; MAX_DATAGRAM];
        let n = forged.seal(&mut buf, Kind::Torque, 99, &[b"tau"]);
        let to = rig.local_addr().unwrap();
        stranger.socket.send_to(&buf[..n], to).unwrap();
        assert_eq!(at_rig.recv().unwrap(), Received::Refused(Refused::Session(0x1234)));
    }

    #[test]
    fn a_recorded_datagram_replayed_is_refused_and_a_replayed_hello_opens_nothing() {
        let (rig, remote) = pair();
        let at = rig.local_addr().unwrap();
        // Every datagram the other host sends, as a wire tap would record it.
        let (tap, via_tap) = tapped();
        let mut recorded = Vec::new();
        let relay = |n: usize, buf: &[u8], recorded: &mut Vec<Vec<u8>>| {
            recorded.push(buf[..n].to_vec());
            tap.send_to(&buf[..n], at).unwrap();
        };
        let mut buf = [0; MAX_DATAGRAM];
        via_tap.sender().send(Kind::Hello, &[], None).unwrap();
        let (n, _) = tap.recv_from(&mut buf).unwrap();
        relay(n, &buf, &mut recorded);
        let mut at_rig = rig.receiver();
        assert_eq!(at_rig.recv().unwrap(), Received::Hello);
        let (n, _) = tap.recv_from(&mut buf).unwrap(); // the welcome, passed on
        tap.send_to(&buf[..n], via_tap.local_addr().unwrap()).unwrap();
        assert_eq!(via_tap.receiver().recv().unwrap(), Received::Hello, "welcomed");
        let (n, _) = tap.recv_from(&mut buf).unwrap(); // its keep-alive
        relay(n, &buf, &mut recorded);
        assert_eq!(at_rig.recv().unwrap(), Received::Hello, "the session is open");
        via_tap.sender().send(Kind::Torque, b"tau", None).unwrap();
        let (n, _) = tap.recv_from(&mut buf).unwrap();
        relay(n, &buf, &mut recorded);
        assert_eq!(at_rig.recv().unwrap(), Received::Frame(Kind::Torque, b"tau"));

        tap.send_to(&recorded[2], at).unwrap();
        assert!(
            matches!(at_rig.recv().unwrap(), Received::Refused(Refused::Stale { .. })),
            "the torque again"
        );
        // The rig host's own encoder, sent back to it from elsewhere: refused, and the peer stays.
        assert!(rig.sender().send(Kind::Encoder, b"k", None).unwrap());
        let (n, _) = tap.recv_from(&mut buf).unwrap();
        let elsewhere = UdpSocket::bind("127.0.0.1:0").unwrap();
        elsewhere.send_to(&buf[..n], at).unwrap();
        assert_eq!(at_rig.recv().unwrap(), Received::Refused(Refused::Direction(Kind::Encoder)));
        assert!(rig.sender().send(Kind::Encoder, b"k", None).unwrap());
        assert!(tap.recv_from(&mut buf).is_ok(), "the encoder still goes to the peer it had");
        // The recorded hello again, from elsewhere: a welcome to a session nobody can seal in.
        elsewhere.send_to(&recorded[0], at).unwrap();
        assert_eq!(at_rig.recv().unwrap(), Received::Hello);
        // The session's own hello replayed is no new one: nothing changes, and a real gateway
        // opens a session of its own beside it, taken at its first sealed datagram.
        shake_hands(&rig, &remote);
        assert!(remote.sender().send(Kind::Torque, b"new", None).unwrap());
        assert_eq!(at_rig.recv().unwrap(), Received::Frame(Kind::Torque, b"new"));
        let mut to_remote = rig.sender();
        assert!(to_remote.send(Kind::Encoder, b"k", None).unwrap());
        let mut at_remote = remote.receiver();
        assert!(matches!(at_remote.recv().unwrap(), Received::Frame(Kind::Encoder, _)), "to the new peer");
        // Now the first gateway's hello is an earlier session's: replayed, it is offered a session
        // of its own, which nobody can seal in; its recorded keep-alive is a session no longer open.
        elsewhere.send_to(&recorded[0], at).unwrap();
        assert_eq!(at_rig.recv().unwrap(), Received::Hello);
        let session = u64::from_le_bytes(recorded[1][8..16].try_into().unwrap());
        elsewhere.send_to(&recorded[1], at).unwrap();
        assert_eq!(at_rig.recv().unwrap(), Received::Refused(Refused::Session(session)));
        assert!(to_remote.send(Kind::Encoder, b"k", None).unwrap());
        assert!(matches!(at_remote.recv().unwrap(), Received::Frame(Kind::Encoder, _)), "still to it");
    }

    #[test]
    fn a_hello_replayed_in_the_middle_of_a_handshake_does_not_keep_the_gateway_out() {
        let (rig, remote) = pair();
        let at = rig.local_addr().unwrap();
        let (tap, earlier) = tapped();
        earlier.sender().send(Kind::Hello, &[], None).unwrap();
        let mut old_hello = [0; MAX_DATAGRAM];
        let (n, _) = tap.recv_from(&mut old_hello).unwrap();
        let (mut at_rig, mut at_remote) = (rig.receiver(), remote.receiver());
        remote.sender().send(Kind::Hello, &[], None).unwrap();
        assert_eq!(at_rig.recv().unwrap(), Received::Hello, "welcomed");
        tap.send_to(&old_hello[..n], at).unwrap();
        assert_eq!(at_rig.recv().unwrap(), Received::Hello, "the replay is offered a session too");
        assert_eq!(at_remote.recv().unwrap(), Received::Hello, "the welcome: a keep-alive goes back");
        assert_eq!(at_rig.recv().unwrap(), Received::Hello, "the gateway's session opens all the same");
        assert!(remote.sender().send(Kind::Torque, b"tau", None).unwrap());
        assert_eq!(at_rig.recv().unwrap(), Received::Frame(Kind::Torque, b"tau"));
    }

    #[test]
    fn the_cycle_binds_beside_zenoh_and_the_other_host_sends_to_the_bound_address_or_zenohs_host() {
        assert_eq!(default_bind("tcp/10.0.0.1:7447"), Some("10.0.0.1:7448".parse().unwrap()));
        assert_eq!(default_bind("tls/[::1]:7447#iface=lo"), Some("[::1]:7448".parse().unwrap()));
        assert_eq!(default_bind("tcp/10.0.0.1:65535"), None);
        assert_eq!(default_bind("unixsock-stream//tmp/zenoh.sock"), None);
        let bound: SocketAddr = "10.0.0.1:7450".parse().unwrap();
        assert_eq!(target(bound, "tcp/10.0.0.9:7447"), Some(bound));
        let any: SocketAddr = "0.0.0.0:7450".parse().unwrap();
        assert_eq!(target(any, "tcp/10.250.0.1:7447"), Some("10.250.0.1:7450".parse().unwrap()));
        assert_eq!(target(any, "tls/127.0.0.1:7447#iface=lo"), Some("127.0.0.1:7450".parse().unwrap()));
        assert_eq!(target(any, "tcp/[::1]:7447"), Some("[::1]:7450".parse().unwrap()));
        assert_eq!(target(any, "tcp/no such host:7447"), None);
    }
}
