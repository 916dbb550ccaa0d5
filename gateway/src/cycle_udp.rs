//! The cycle path over a UDP socket of its own (`--cycle-udp ADDR:PORT` on the rig's host), for a
//! network the two hosts trust: the encoder to a remote controller and its torque back skip
//! zenoh's transport, whose own round trip here was 2–7× a bare UDP ping-pong's (docs/two-hosts.md).
//! One datagram a frame, its hand-overs behind it (`hops`), read by a thread blocked in `recv`.
//! Everything else stays on zenoh: the other streams, the channels, the status, and every
//! cycle-path frame for zenoh's other subscribers.
//!
//! A datagram starts with the run's token, drawn by the rig's gateway and told to the other host
//! in its status over zenoh (TLS where zenoh is configured for it); one without it is refused and
//! counted. The rig's host learns where to send the encoder from the other host's datagrams (a
//! hello every 200 ms, then its torque), so a restarted remote gateway is found again. UDP neither
//! encrypts nor retransmits: a lost frame is a missed cycle, as a late one is, and lockstep (every
//! frame, in order) keeps its cycle on zenoh's reliable channel.

use ftc_shared::monitor::link::Handovers;
use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// What a datagram carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// The other host says where it is.
    Hello,
    Encoder,
    Torque,
}

impl Kind {
    fn byte(self) -> u8 {
        match self {
            Kind::Hello => 0,
            Kind::Encoder => 1,
            Kind::Torque => 2,
        }
    }
}

/// The token (8 bytes, little-endian), the kind, 7 bytes of zero.
const HEADER: usize = 16;
/// The largest datagram: the header and the largest cycle-path frame with its hand-overs.
pub const MAX_DATAGRAM: usize = 512;
/// How long a send may block (a full socket buffer): the frame is dropped after it.
const SEND_TIMEOUT: Duration = Duration::from_millis(1);

/// Why a datagram is refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Refused {
    #[error("{0} bytes is shorter than a cycle datagram's header")]
    Short(usize),
    #[error("not this run's token")]
    Token,
    #[error("kind {0} is no cycle datagram's")]
    Kind(u8),
}

/// `parts` as one datagram of `kind` in `buf`; its length.
pub fn encode(buf: &mut [u8; MAX_DATAGRAM], token: u64, kind: Kind, parts: &[&[u8]]) -> usize {
    buf[..8].copy_from_slice(&token.to_le_bytes());
    buf[8..HEADER].fill(0);
    buf[8] = kind.byte();
    let mut end = HEADER;
    for part in parts {
        buf[end..end + part.len()].copy_from_slice(part);
        end += part.len();
    }
    end
}

/// A datagram's kind and body, if it has the run's token.
pub fn decode(bytes: &[u8], token: u64) -> Result<(Kind, &[u8]), Refused> {
    if bytes.len() < HEADER {
        return Err(Refused::Short(bytes.len()));
    }
    if bytes[..8] != token.to_le_bytes() {
        return Err(Refused::Token);
    }
    let kind = match bytes[8] {
        0 => Kind::Hello,
        1 => Kind::Encoder,
        2 => Kind::Torque,
        other => return Err(Refused::Kind(other)),
    };
    Ok((kind, &bytes[HEADER..]))
}

/// A fresh token for a run, from the operating system's randomness.
pub fn token() -> u64 {
    rand::random()
}

/// Where the other end is: fixed on the other host, learnt on the rig's. Read without a lock
/// unless it changed (a generation count).
#[derive(Debug, Default)]
struct Peer {
    generation: AtomicU64,
    addr: Mutex<Option<SocketAddr>>,
}

impl Peer {
    fn learn(&self, addr: SocketAddr) {
        if let Ok(mut a) = self.addr.lock() {
            *a = Some(addr);
            self.generation.fetch_add(1, Ordering::Release);
        }
    }
}

/// One gateway's cycle-path socket, shared by its sending and receiving threads.
#[derive(Debug, Clone)]
pub struct CycleUdp {
    socket: Arc<UdpSocket>,
    token: u64,
    peer: Arc<Peer>,
}

impl CycleUdp {
    /// The rig's host: bound at `addr`; its peer comes from the first datagram with `token`.
    pub fn listen(addr: SocketAddr, token: u64, read_timeout: Duration) -> io::Result<Self> {
        Self::new(UdpSocket::bind(addr)?, token, None, read_timeout)
    }

    /// The other host: bound anywhere, connected to the rig's gateway at `addr`.
    pub fn connect(addr: SocketAddr, token: u64, read_timeout: Duration) -> io::Result<Self> {
        let any: SocketAddr = if addr.is_ipv4() {
            ([0, 0, 0, 0], 0).into()
        } else {
            (std::net::Ipv6Addr::UNSPECIFIED, 0).into()
        };
        let socket = UdpSocket::bind(any)?;
        socket.connect(addr)?;
        Self::new(socket, token, Some(addr), read_timeout)
    }

    fn new(
        socket: UdpSocket,
        token: u64,
        peer: Option<SocketAddr>,
        read_timeout: Duration,
    ) -> io::Result<Self> {
        socket.set_read_timeout(Some(read_timeout))?;
        socket.set_write_timeout(Some(SEND_TIMEOUT))?;
        let link = CycleUdp { socket: Arc::new(socket), token, peer: Arc::default() };
        if let Some(addr) = peer {
            link.peer.learn(addr);
        }
        Ok(link)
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

    pub fn token(&self) -> u64 {
        self.token
    }

    pub fn sender(&self) -> Sender {
        Sender { link: self.clone(), seen: 0, addr: None, buf: [0; MAX_DATAGRAM] }
    }

    pub fn receiver(&self) -> Receiver {
        Receiver { link: self.clone(), last: None, buf: [0; MAX_DATAGRAM] }
    }
}

/// A thread's way out: its own buffer, and the peer as it last saw it.
#[derive(Debug)]
pub struct Sender {
    link: CycleUdp,
    seen: u64,
    addr: Option<SocketAddr>,
    buf: [u8; MAX_DATAGRAM],
}

impl Sender {
    /// Sends `frame` and its hand-overs as one datagram of `kind`; `Ok(false)` while no peer is known.
    pub fn send(&mut self, kind: Kind, frame: &[u8], h: Option<&Handovers>) -> io::Result<bool> {
        let generation = self.link.peer.generation.load(Ordering::Acquire);
        if generation != self.seen {
            self.addr = self.link.peer.addr.lock().map(|a| *a).unwrap_or(None);
            self.seen = generation;
        }
        let Some(addr) = self.addr else { return Ok(false) };
        let h = h.map(bytemuck::bytes_of).unwrap_or_default();
        let n = encode(&mut self.buf, self.link.token, kind, &[frame, h]);
        self.link.socket.send_to(&self.buf[..n], addr).map(|_| true)
    }
}

/// What one `recv` gave.
#[derive(Debug, PartialEq, Eq)]
pub enum Received<'a> {
    /// A frame of `kind`: its bytes on the link (`hops::from_wire`).
    Frame(Kind, &'a [u8]),
    /// The other host's hello: it is where the encoder goes now.
    Hello,
    Refused(Refused),
    /// Nothing within the read timeout, or an error the next datagram may not have (the peer's
    /// port unreachable while its gateway restarts).
    Nothing,
}

/// The receiving thread's end: its buffer, and the last sender it learnt.
#[derive(Debug)]
pub struct Receiver {
    link: CycleUdp,
    last: Option<SocketAddr>,
    buf: [u8; MAX_DATAGRAM],
}

impl Receiver {
    /// The next datagram, waiting up to the socket's read timeout. A datagram with the token
    /// makes its sender the peer; an error that is not the network's passing state is returned.
    pub fn recv(&mut self) -> io::Result<Received<'_>> {
        let (n, from) = match self.link.socket.recv_from(&mut self.buf) {
            Ok(got) => got,
            Err(e) if passing(&e) => return Ok(Received::Nothing),
            Err(e) => return Err(e),
        };
        match decode(&self.buf[..n], self.link.token) {
            Ok((kind, body)) => {
                if self.last != Some(from) {
                    self.last = Some(from);
                    self.link.peer.learn(from);
                    tracing::info!("the cycle's UDP peer is {from}");
                }
                Ok(if kind == Kind::Hello { Received::Hello } else { Received::Frame(kind, body) })
            }
            Err(why) => Ok(Received::Refused(why)),
        }
    }
}

/// A timeout, an interrupted call, or an ICMP error from a peer not (yet) there.
fn passing(e: &io::Error) -> bool {
    use io::ErrorKind::*;
    matches!(e.kind(), WouldBlock | TimedOut | Interrupted | ConnectionRefused | ConnectionReset)
}

/// Where the other host sends to: the rig gateway's bound address, or, when it is bound to every
/// address, the host the other gateway reached over zenoh (`--connect`'s endpoint) at its port.
pub fn target(bound: SocketAddr, connect: &str) -> Option<SocketAddr> {
    if !bound.ip().is_unspecified() {
        return Some(bound);
    }
    let host_port = connect.split_once('/').map_or(connect, |(_, rest)| rest);
    let host_port = host_port.split_once('#').map_or(host_port, |(addr, _)| addr);
    use std::net::ToSocketAddrs;
    let host = host_port.to_socket_addrs().ok()?.next()?;
    Some(SocketAddr::new(host.ip(), bound.port()))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn a_datagram_is_taken_only_with_the_runs_token_and_a_known_kind() {
        let mut buf = [0; MAX_DATAGRAM];
        let n = encode(&mut buf, 0xfeed, Kind::Torque, &[b"frame", b"hops"]);
        assert_eq!(n, HEADER + 9);
        assert_eq!(decode(&buf[..n], 0xfeed), Ok((Kind::Torque, &b"framehops"[..])));
        assert_eq!(decode(&buf[..n], 0xbeef), Err(Refused::Token));
        assert_eq!(decode(&buf[..HEADER - 1], 0xfeed), Err(Refused::Short(HEADER - 1)));
        buf[8] = 9;
        assert_eq!(decode(&buf[..n], 0xfeed), Err(Refused::Kind(9)));
    }

    #[test]
    fn the_rig_side_learns_its_peer_from_a_hello_and_refuses_a_stranger() {
        let t = Duration::from_millis(200);
        let rig = CycleUdp::listen(([127, 0, 0, 1], 0).into(), 7, t).unwrap();
        let at = rig.local_addr().unwrap();
        let (mut to_remote, mut from_remote) = (rig.sender(), rig.receiver());
        assert!(!to_remote.send(Kind::Encoder, b"early", None).unwrap(), "no peer yet: nothing sent");
        let stranger = CycleUdp::connect(at, 8, t).unwrap();
        stranger.sender().send(Kind::Hello, &[], None).unwrap();
        assert_eq!(from_remote.recv().unwrap(), Received::Refused(Refused::Token));
        let remote = CycleUdp::connect(at, 7, t).unwrap();
        remote.sender().send(Kind::Hello, &[], None).unwrap();
        assert_eq!(from_remote.recv().unwrap(), Received::Hello);
        let h = Handovers { a_latch_ns: 5, ..Handovers::default() };
        assert!(to_remote.send(Kind::Encoder, b"k=1", Some(&h)).unwrap());
        let mut at_remote = remote.receiver();
        let Received::Frame(Kind::Encoder, body) = at_remote.recv().unwrap() else { panic!("no frame") };
        assert_eq!(body.len(), 3 + std::mem::size_of::<Handovers>());
        assert_eq!(&body[..3], b"k=1");
        assert_eq!(stranger.receiver().recv().unwrap(), Received::Nothing, "the stranger got nothing");
    }

    #[test]
    fn the_other_host_sends_to_the_bound_address_or_the_zenoh_peers_host() {
        let bound: SocketAddr = "10.0.0.1:7450".parse().unwrap();
        assert_eq!(target(bound, "tcp/10.0.0.9:7447"), Some(bound));
        let any: SocketAddr = "0.0.0.0:7450".parse().unwrap();
        assert_eq!(target(any, "tcp/10.250.0.1:7447"), Some("10.250.0.1:7450".parse().unwrap()));
        assert_eq!(target(any, "tls/127.0.0.1:7447#iface=lo"), Some("127.0.0.1:7450".parse().unwrap()));
        assert_eq!(target(any, "tcp/[::1]:7447"), Some("[::1]:7450".parse().unwrap()));
        assert_eq!(target(any, "tcp/no such host:7447"), None);
    }
}
