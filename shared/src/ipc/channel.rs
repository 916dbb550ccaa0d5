//! The request-response services each process serves beside its streams (DESIGN.md,
//! "Processes"): `ftc/<rig>/bridge`, `ftc/<rig>/control` and `ftc/<rig>/plant`. Requests and
//! responses are fixed-size `#[repr(C)]` types; servers take requests between cycles without
//! blocking; clients wait a bounded time for the answer. The payload types live in
//! `bridge_channel`, `control_channel` and `plant_channel`.

use crate::ipc::error::{IpcCause, IpcError};
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use std::fmt::Debug;
use std::time::{Duration, Instant};

/// Room in a response for its human-readable message.
pub const MESSAGE_BYTES: usize = 480;

/// A fixed-size, NUL-padded UTF-8 text field.
pub fn write_text<const B: usize>(field: &mut [u8; B], text: &str) {
    let mut end = text.len().min(B);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    *field = [0; B];
    field[..end].copy_from_slice(&text.as_bytes()[..end]);
}

/// The text of a field written by [`write_text`]; `None` if it is not UTF-8.
pub fn read_text<const B: usize>(field: &[u8; B]) -> Option<&str> {
    let end = field.iter().position(|b| *b == 0).unwrap_or(B);
    std::str::from_utf8(&field[..end]).ok()
}

/// `ftc/<rig>/<channel>`.
pub fn service_name(rig: &str, channel: &str) -> Result<ServiceName, IpcError> {
    let name = format!("ftc/{rig}/{channel}");
    ServiceName::new(&name).map_err(|e| IpcError::Service { service: name, cause: e.into() })
}

/// A request waiting for its answer; it may be kept and answered on a later cycle.
pub type Pending<Req, Resp> = ActiveRequest<ipc::Service, Req, (), Resp, ()>;

/// The serving end of one channel.
#[derive(Debug)]
pub struct ChannelServer<Req: Debug + ZeroCopySend + Copy, Resp: Debug + ZeroCopySend + Copy> {
    server: Server<ipc::Service, Req, (), Resp, ()>,
    service: String,
}

impl<Req: Debug + ZeroCopySend + Copy, Resp: Debug + ZeroCopySend + Copy> ChannelServer<Req, Resp> {
    /// Serves `ftc/<rig>/<channel>` (one server, up to 8 clients at once).
    pub fn new(node: &Node<ipc::Service>, rig: &str, channel: &str) -> Result<Self, IpcError> {
        let service = format!("ftc/{rig}/{channel}");
        let err = |cause: IpcCause| IpcError::Service { service: service.clone(), cause };
        let rr = node
            .service_builder(&service_name(rig, channel)?)
            .request_response::<Req, Resp>()
            .max_servers(1)
            .max_clients(8)
            .open_or_create()
            .map_err(|e| err(e.into()))?;
        let server = rr.server_builder().create().map_err(|e| err(e.into()))?;
        Ok(ChannelServer { server, service })
    }

    /// The next waiting request, if any (non-blocking).
    pub fn receive(&self) -> Result<Option<Pending<Req, Resp>>, IpcError> {
        self.server
            .receive()
            .map_err(|e| IpcError::Receive { service: self.service.clone(), cause: e.into() })
    }

    /// Answers `request`. A client that gave up meanwhile is not an error of the server.
    pub fn answer(&self, request: Pending<Req, Resp>, response: Resp) -> Result<(), IpcError> {
        if !request.is_connected() {
            return Ok(());
        }
        request
            .send_copy(response)
            .map_err(|e| IpcError::Send { service: self.service.clone(), cause: e.into() })
    }

    /// Answers every waiting request with `handle` (non-blocking); returns how many.
    pub fn poll(&self, mut handle: impl FnMut(&Req) -> Resp) -> Result<usize, IpcError> {
        let mut n = 0;
        while let Some(request) = self.receive()? {
            let response = handle(request.payload());
            self.answer(request, response)?;
            n += 1;
        }
        Ok(n)
    }
}

/// What a client call can end in.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CallError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("nothing serves {service}: is the rig running, and is {role} up?")]
    NotServed { service: String, role: &'static str },
    #[error("no answer on {service} within {waited_ms} ms")]
    NoAnswer { service: String, waited_ms: u64 },
    #[error("no rig is running on this host (no ftc/<rig>/bridge service)")]
    NoRig,
    #[error("several rigs are running ({rigs}); choose one with --rig")]
    SeveralRigs { rigs: String },
}

/// The process that serves each channel, for error messages.
fn role(channel: &str) -> &'static str {
    use crate::config::Role;
    match channel {
        "bridge" => Role::Bridge.process(),
        "control" => Role::Controller.process(),
        "plant" => Role::Plant.process(),
        _ => "its service",
    }
}

/// Sends one request on `ftc/<rig>/<channel>` and waits up to `timeout` for the answer.
pub fn call<Req: Debug + ZeroCopySend + Copy, Resp: Debug + ZeroCopySend + Copy>(
    rig: &str,
    channel: &'static str,
    request: Req,
    timeout: Duration,
) -> Result<Resp, CallError> {
    call_stamped(rig, channel, request, timeout, |_| {})
}

/// [`call`], with `stamp` applied to the request just before it is sent (once the connection is
/// up), for requests that carry their send time.
pub fn call_stamped<Req: Debug + ZeroCopySend + Copy, Resp: Debug + ZeroCopySend + Copy>(
    rig: &str,
    channel: &'static str,
    request: Req,
    timeout: Duration,
    stamp: impl FnOnce(&mut Req),
) -> Result<Resp, CallError> {
    Caller::new(rig, channel).call_stamped(request, timeout, stamp)
}

type RequestResponse<Req, Resp> =
    iceoryx2::service::port_factory::request_response::PortFactory<ipc::Service, Req, (), Resp, ()>;
type Client<Req, Resp> = iceoryx2::port::client::Client<ipc::Service, Req, (), Resp, ()>;
/// An open service and this caller's client port on it.
type Connection<Req, Resp> = (RequestResponse<Req, Resp>, Client<Req, Resp>);

/// A client of `ftc/<rig>/<channel>` that stays connected across calls, for a tool that asks
/// several times a second (`ftcctl top`, `ftcctl metrics`): one node and one client port, not one
/// of each per call, so a call costs the serving process no new connection to map (0.1–1.3 ms
/// measured here) and the caller no node to create. A failed call drops the connection; the next
/// one opens a new one, so a rig that went away and came back is found again.
#[derive(Debug)]
pub struct Caller<Req: Debug + ZeroCopySend + Copy, Resp: Debug + ZeroCopySend + Copy> {
    rig: String,
    channel: &'static str,
    node: Option<Node<ipc::Service>>,
    connected: Option<Connection<Req, Resp>>,
}

impl<Req: Debug + ZeroCopySend + Copy, Resp: Debug + ZeroCopySend + Copy> Caller<Req, Resp> {
    /// Connects on the first call.
    pub fn new(rig: &str, channel: &'static str) -> Self {
        Caller { rig: rig.to_owned(), channel, node: None, connected: None }
    }

    fn service(&self) -> String {
        format!("ftc/{}/{}", self.rig, self.channel)
    }

    fn client_error(&self, cause: IpcCause) -> CallError {
        IpcError::Client { service: self.service(), cause }.into()
    }

    /// The connection, opened if there is none.
    fn connect(&mut self) -> Result<&Connection<Req, Resp>, CallError> {
        if self.connected.is_none() {
            set_log_level_from_env_or(LogLevel::Error);
            if self.node.is_none() {
                // iceoryx2's files are owner-only: another user's rig shows up as an internal error.
                let node = NodeBuilder::new()
                    .config(&Config::default())
                    .signal_handling_mode(SignalHandlingMode::Disabled)
                    .create::<ipc::Service>()
                    .map_err(|e| self.client_error(e.into()))?;
                self.node = Some(node);
            }
            let name = service_name(&self.rig, self.channel)?;
            let not_served = || CallError::NotServed { service: self.service(), role: role(self.channel) };
            let node = self.node.as_ref().ok_or_else(not_served)?;
            let rr = node
                .service_builder(&name)
                .request_response::<Req, Resp>()
                .open()
                .map_err(|_| not_served())?;
            let client = rr.client_builder().create().map_err(|e| self.client_error(e.into()))?;
            self.connected = Some((rr, client));
        }
        self.connected
            .as_ref()
            .ok_or_else(|| CallError::NotServed { service: self.service(), role: role(self.channel) })
    }

    /// One request; waits up to `timeout` for a server and its answer.
    pub fn call(&mut self, request: Req, timeout: Duration) -> Result<Resp, CallError> {
        self.call_stamped(request, timeout, |_| {})
    }

    /// [`Caller::call`], with `stamp` applied to the request just before it is sent.
    pub fn call_stamped(
        &mut self,
        request: Req,
        timeout: Duration,
        stamp: impl FnOnce(&mut Req),
    ) -> Result<Resp, CallError> {
        let answer = self.exchange(request, timeout, stamp);
        if answer.is_err() {
            self.connected = None;
        }
        answer
    }

    fn exchange(
        &mut self,
        mut request: Req,
        timeout: Duration,
        stamp: impl FnOnce(&mut Req),
    ) -> Result<Resp, CallError> {
        let service = self.service();
        let role = role(self.channel);
        let err = |cause: IpcCause| CallError::from(IpcError::Client { service: service.clone(), cause });
        let (rr, client) = self.connect()?;
        let start = Instant::now();
        // A server that is gone leaves the service behind for a moment; wait for one to be there.
        while rr.dynamic_config().number_of_servers() == 0 {
            if start.elapsed() >= timeout {
                return Err(CallError::NotServed { service, role });
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        stamp(&mut request);
        let pending = client.send_copy(request).map_err(|e| err(e.into()))?;
        while start.elapsed() < timeout {
            if let Some(resp) = pending.receive().map_err(|e| err(e.into()))? {
                return Ok(*resp);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        Err(CallError::NoAnswer { service, waited_ms: timeout.as_millis() as u64 })
    }
}

/// The rigs with a bridge service on this host.
pub fn running_rigs() -> Result<Vec<String>, IpcError> {
    let mut rigs = Vec::new();
    ipc::Service::list(&Config::default(), |s| {
        let name = s.static_details.name().as_str();
        if let Some(rig) = name.strip_prefix("ftc/").and_then(|r| r.strip_suffix("/bridge")) {
            rigs.push(rig.to_owned());
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::Service { service: "ftc/*/bridge".into(), cause: e.into() })?;
    rigs.sort();
    rigs.dedup();
    Ok(rigs)
}

/// `--rig` if given, else the one rig running.
pub fn choose_rig(rig: Option<&str>) -> Result<String, CallError> {
    if let Some(r) = rig {
        return Ok(r.to_owned());
    }
    match running_rigs()?.as_slice() {
        [] => Err(CallError::NoRig),
        [one] => Ok(one.clone()),
        many => Err(CallError::SeveralRigs { rigs: many.join(", ") }),
    }
}

/// A channel served from its own thread for a real-time loop: iceoryx2 sets up a client's
/// connection inside `receive` (mapping its memory: 0.1–1.3 ms measured here), which must not
/// happen on the cycle thread. The relay thread owns the server and hands requests to the loop
/// through a wait-free ring (`rtrb`); the loop answers them between cycles with [`Relay::poll`].
#[derive(Debug)]
pub struct Relay<Req: Send + 'static, Resp: Send + 'static> {
    requests: rtrb::Consumer<(u64, Req)>,
    responses: rtrb::Producer<(u64, Resp)>,
    thread: Option<std::thread::JoinHandle<()>>,
    /// Set when the loop is done with the relay (or on SIGTERM through the process's flag).
    done: crate::platform::stop::StopFlag,
}

/// Requests the relay holds for the loop at once; more are refused with `busy`.
const RELAY_RING: usize = 16;

/// What a relay thread does by itself, off the loop: answer a request from what it keeps (so the
/// loop never formats or computes an answer), word the loop's answer, and keep its state up to
/// date between requests. The default hands every request to the loop and passes its answer on.
pub trait Desk<Req, Resp>: Send + 'static {
    /// Called every relay round (about 1 ms), requests or not.
    fn tick(&mut self) {}
    /// Answers `req` here, or `None` to hand it to the loop.
    fn answer_here(&mut self, _req: &Req) -> Option<Resp> {
        None
    }
    /// The loop's answer to `req`, as the client gets it.
    fn finish(&mut self, _req: &Req, answer: Resp) -> Resp {
        answer
    }
}

/// A desk that hands everything to the loop.
#[derive(Debug, Clone, Copy, Default)]
pub struct ToTheLoop;

impl<Req, Resp> Desk<Req, Resp> for ToTheLoop {}

impl<Req, Resp> Relay<Req, Resp>
where
    Req: Debug + ZeroCopySend + Copy + Send + 'static,
    Resp: Debug + ZeroCopySend + Copy + Send + 'static,
{
    /// Serves `ftc/<rig>/<channel>` from a new thread (node `ftc-<rig>-<role>-<channel>`) until
    /// `stop` is set; `busy` answers a request the loop has no room for.
    pub fn spawn(
        rig: &str,
        role: &str,
        channel: &'static str,
        stop: crate::platform::stop::StopFlag,
        busy: fn() -> Resp,
    ) -> std::io::Result<Self> {
        Self::spawn_with(rig, role, channel, stop, busy, ToTheLoop)
    }

    /// As [`Relay::spawn`], with `desk` on the relay thread answering what it can by itself.
    pub fn spawn_with(
        rig: &str,
        role: &str,
        channel: &'static str,
        stop: crate::platform::stop::StopFlag,
        busy: fn() -> Resp,
        mut desk: impl Desk<Req, Resp>,
    ) -> std::io::Result<Self> {
        let (request_tx, requests) = rtrb::RingBuffer::new(RELAY_RING);
        let (responses, response_rx) = rtrb::RingBuffer::new(RELAY_RING);
        let (rig, node_role) = (rig.to_owned(), format!("{role}-{channel}"));
        let done = crate::platform::stop::StopFlag::new();
        let finished = done.clone();
        let (up_tx, up_rx) = std::sync::mpsc::channel();
        let thread = crate::platform::realtime::spawn_helper(&format!("{channel}-relay"), move || {
            let stops = [&stop, &finished];
            let ends = (request_tx, response_rx);
            let served = Served { rig: &rig, role: &node_role, channel };
            if let Err(e) = relay::<Req, Resp>(served, &stops, ends, busy, &mut desk, up_tx) {
                tracing::error!("ftc/{rig}/{channel} is unavailable: {e}; the loop goes on");
            }
        })?;
        // The service is ready only once its channel serves (or failed, and said so).
        let _ = up_rx.recv_timeout(Duration::from_secs(5));
        Ok(Relay { requests, responses, thread: Some(thread), done })
    }

    /// On the loop's thread: answers every request waiting with `handle` (wait-free, no
    /// allocation here); returns how many.
    pub fn poll(&mut self, mut handle: impl FnMut(&Req) -> Resp) -> usize {
        let mut n = 0;
        while self.responses.slots() > 0 {
            let Ok((id, req)) = self.requests.pop() else { break };
            let _ = self.responses.push((id, handle(&req)));
            n += 1;
        }
        n
    }
}

impl<Req: Send + 'static, Resp: Send + 'static> Drop for Relay<Req, Resp> {
    /// Ends the relay thread and waits for it, so its node is gone before the process exits.
    fn drop(&mut self) {
        self.done.set();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The relay thread's ends of the two rings: requests to the loop, responses from it.
type RelayEnds<Req, Resp> = (rtrb::Producer<(u64, Req)>, rtrb::Consumer<(u64, Resp)>);

/// Where a relay serves: the rig, the node's role and the channel.
struct Served<'a> {
    rig: &'a str,
    role: &'a str,
    channel: &'a str,
}

/// The relay thread's loop.
fn relay<Req, Resp>(
    Served { rig, role, channel }: Served<'_>,
    stops: &[&crate::platform::stop::StopFlag],
    (mut to_loop, mut from_loop): RelayEnds<Req, Resp>,
    busy: fn() -> Resp,
    desk: &mut impl Desk<Req, Resp>,
    up: std::sync::mpsc::Sender<()>,
) -> Result<(), IpcError>
where
    Req: Debug + ZeroCopySend + Copy,
    Resp: Debug + ZeroCopySend + Copy,
{
    let mode = crate::config::Mode::Realtime;
    let node = crate::ipc::stream::RigNode::new(rig, role, mode)?;
    let server = ChannelServer::<Req, Resp>::new(node.node(), rig, channel)?;
    let _ = up.send(());
    let mut waiting: std::collections::BTreeMap<u64, Pending<Req, Resp>> = std::collections::BTreeMap::new();
    let mut next = 0u64;
    while !stops.iter().any(|s| s.is_set()) {
        desk.tick();
        while let Ok((id, resp)) = from_loop.pop() {
            if let Some(req) = waiting.remove(&id) {
                let answer = desk.finish(req.payload(), resp);
                server.answer(req, answer)?;
            }
        }
        while let Some(req) = server.receive()? {
            if let Some(answer) = desk.answer_here(req.payload()) {
                server.answer(req, answer)?;
                continue;
            }
            next += 1;
            match to_loop.push((next, *req.payload())) {
                Ok(()) => {
                    waiting.insert(next, req);
                }
                Err(_) => server.answer(req, busy())?,
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_cut_at_character_boundaries() {
        let mut f = [0u8; 16];
        write_text(&mut f, &"é".repeat(20));
        assert_eq!(read_text(&f), Some("éééééééé"));
        write_text(&mut f, "ok");
        assert_eq!(read_text(&f), Some("ok"));
        f[0] = 0xff;
        assert_eq!(read_text(&f), None, "garbage is refused, not read");
    }
}
