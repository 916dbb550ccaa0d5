//! The request channels across the link. On the host of the channel's process a zenoh
//! queryable (`ftc/<rig>/channel/<name>`) takes each query, checks it and asks the process
//! through a persistent iceoryx2 client; on the other host the gateway serves the channel itself
//! and carries each request there with a zenoh `get`. iceoryx2's link tunnel does not carry
//! request-response (iceoryx2 issue #818): a query is zenoh's own request-response.
//!
//! Safe by default: a request that changes the rig (switch, supervise, reload, resume, stop, fault inject
//! and clear) from the network is answered with the channel's refused code and a message naming
//! `--allow-control`, unless the rig's gateway was started with it. A query of the wrong size or
//! an unknown kind is refused with an error reply and counted; nothing reaches the rig.

use crate::error::{CarryError, LinkError, QueryError};
use crate::keys;
use crate::status::{add, worth_logging, Counts};
use ftc_shared::ipc::bridge::{self as bridge_channel, BridgeRequest, BridgeResponse};
use ftc_shared::ipc::channel::{Caller, ChannelServer};
use ftc_shared::ipc::control::{self as control_channel, ControlRequest, ControlResponse};
use ftc_shared::ipc::plant::{self as plant_channel, PlantRequest, PlantResponse};
use ftc_shared::ipc::stream::RigNode;
use ftc_shared::platform::stop::StopFlag;
use iceoryx2::prelude::ZeroCopySend;
use std::fmt::Debug;
use std::sync::Arc;
use std::time::Duration;
use zenoh::bytes::ZBytes;
use zenoh::{Session, Wait};

/// How long the channel's host waits for its process (a switch is answered once it took effect).
const LOCAL_TIMEOUT: Duration = Duration::from_millis(1500);
/// How long the other host waits for the link's answer: under a client's default 2 s.
const REMOTE_TIMEOUT: Duration = Duration::from_millis(1900);
/// How often a queryable or a served channel looks at the stop flag.
const TURN: Duration = Duration::from_millis(100);

/// One request channel: its payloads and what in a request changes the rig.
pub trait Channel: 'static {
    type Req: Debug + Copy + ZeroCopySend + bytemuck::Pod + Send;
    type Resp: Debug + Copy + ZeroCopySend + bytemuck::Pod + Send;
    const NAME: &'static str;
    /// `Some(true)`: the request changes the rig; `None`: no request of this channel.
    fn changes_rig(request: &Self::Req) -> Option<bool>;
    /// The channel's own refusal, with `message`.
    fn refused(message: &str) -> Self::Resp;
    /// Stamps what the request carries of the sender's clock with this host's.
    fn restamp(_request: &mut Self::Req) {}
}

#[derive(Debug)]
pub struct Control;
#[derive(Debug)]
pub struct Bridge;
#[derive(Debug)]
pub struct Plant;

impl Channel for Control {
    type Req = ControlRequest;
    type Resp = ControlResponse;
    const NAME: &'static str = "control";
    fn changes_rig(request: &ControlRequest) -> Option<bool> {
        use control_channel::request::*;
        match request.kind {
            LIST | STATUS => Some(false),
            SWITCH | RELOAD | SUPERVISE => Some(true),
            _ => None,
        }
    }
    fn refused(message: &str) -> ControlResponse {
        ControlResponse::new(control_channel::code::REFUSED, message)
    }
    /// The switch latency is measured from the request's arrival on the rig's host.
    fn restamp(request: &mut ControlRequest) {
        request.t_sent_ns = ftc_shared::platform::clock::monotonic_ns();
    }
}

impl Channel for Bridge {
    type Req = BridgeRequest;
    type Resp = BridgeResponse;
    const NAME: &'static str = "bridge";
    fn changes_rig(request: &BridgeRequest) -> Option<bool> {
        use bridge_channel::request::*;
        match request.kind {
            STATUS | REPORT => Some(false),
            RESUME | STOP | PLANNED_STOP => Some(true),
            _ => None,
        }
    }
    fn refused(message: &str) -> BridgeResponse {
        BridgeResponse::new(bridge_channel::code::REFUSED, message)
    }
}

impl Channel for Plant {
    type Req = PlantRequest;
    type Resp = PlantResponse;
    const NAME: &'static str = "plant";
    fn changes_rig(request: &PlantRequest) -> Option<bool> {
        use plant_channel::request::*;
        match request.kind {
            LIST => Some(false),
            INJECT | CLEAR => Some(true),
            _ => None,
        }
    }
    fn refused(message: &str) -> PlantResponse {
        PlantResponse::new(plant_channel::code::REFUSED, f64::NAN, 0, message)
    }
}

/// What the host of a channel's process does with one query's payload: the response's bytes, or
/// why the query gets an error reply (malformed, or the process did not answer), counted by kind.
pub fn answer_query<C: Channel>(
    payload: &[u8],
    allow_control: bool,
    caller: &mut Caller<C::Req, C::Resp>,
    counts: &Counts,
) -> Result<Vec<u8>, QueryError> {
    let answer = respond::<C>(payload, allow_control, caller);
    match &answer {
        Ok(Reply::Answered(_)) => {
            add(&counts.answered_requests);
        }
        Ok(Reply::ReadOnly(_)) => {
            let n = add(&counts.refused_requests);
            if worth_logging(n) {
                tracing::warn!("refused a {} request that changes the rig ({n} so far)", C::NAME);
            }
        }
        Err(QueryError::Unanswered(_)) => {
            add(&counts.unanswered_requests);
        }
        Err(why) => {
            let n = add(&counts.malformed_requests);
            if worth_logging(n) {
                tracing::warn!("{why} ({n} malformed requests so far)");
            }
        }
    }
    answer.map(|(Reply::Answered(bytes) | Reply::ReadOnly(bytes))| bytes)
}

/// A query's response: the process's answer, or the gateway's refusal of a change.
enum Reply {
    Answered(Vec<u8>),
    ReadOnly(Vec<u8>),
}

fn respond<C: Channel>(
    payload: &[u8],
    allow_control: bool,
    caller: &mut Caller<C::Req, C::Resp>,
) -> Result<Reply, QueryError> {
    let want = std::mem::size_of::<C::Req>();
    if payload.len() != want {
        return Err(QueryError::WrongSize { got: payload.len(), channel: C::NAME, want });
    }
    let mut request: C::Req = bytemuck::pod_read_unaligned(payload);
    match C::changes_rig(&request) {
        None => Err(QueryError::UnknownKind { channel: C::NAME }),
        Some(true) if !allow_control => {
            let message = "refused: this rig is read-only over the network; \
                           start its gateway with --allow-control to let remote hosts change it";
            Ok(Reply::ReadOnly(bytemuck::bytes_of(&C::refused(message)).to_vec()))
        }
        Some(_) => {
            C::restamp(&mut request);
            Ok(Reply::Answered(bytemuck::bytes_of(&caller.call(request, LOCAL_TIMEOUT)?).to_vec()))
        }
    }
}

/// The host of `C`'s process: answers the channel's queries until `stop`.
pub fn serve_queries<C: Channel>(
    session: Session,
    rig: String,
    allow_control: bool,
    counts: Arc<Counts>,
    stop: StopFlag,
) -> Result<(), CarryError> {
    let key = keys::channel(&rig, C::NAME);
    let queryable = session.declare_queryable(&key).wait().map_err(|e| CarryError::zenoh(&key, e))?;
    let mut caller = Caller::<C::Req, C::Resp>::new(&rig, C::NAME);
    while !stop.is_set() {
        let query = match queryable.recv_timeout(TURN) {
            Ok(Some(query)) => query,
            Ok(None) => continue,
            Err(e) => return Err(CarryError::zenoh(&key, e)),
        };
        let payload = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
        let sent = match answer_query::<C>(&payload, allow_control, &mut caller, &counts) {
            Ok(bytes) => query.reply(&key, bytes).wait(),
            Err(why) => query.reply_err(why.to_string()).wait(),
        };
        if let Err(e) = sent {
            tracing::warn!("{key}: the reply was not sent: {e}");
        }
    }
    Ok(())
}

/// The other host: serves `ftc/<rig>/<channel>` here and carries each request across the link.
/// A request the link does not answer stays unanswered: the client says so after its timeout.
pub fn forward_requests<C: Channel>(
    session: Session,
    rig: String,
    counts: Arc<Counts>,
    stop: StopFlag,
) -> Result<(), CarryError> {
    let key = keys::channel(&rig, C::NAME);
    let node = RigNode::new(&rig, &format!("gateway-{}", C::NAME), ftc_shared::config::Mode::Realtime)?;
    let server = ChannelServer::<C::Req, C::Resp>::new(node.node(), &rig, C::NAME)?;
    while !stop.is_set() {
        let pending = match server.receive() {
            Ok(Some(p)) => p,
            Ok(None) => {
                std::thread::sleep(Duration::from_millis(1));
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        let request = *pending.payload();
        let response = match ask_remote::<C>(&session, &key, &request) {
            Ok(response) => {
                add(&counts.answered_requests);
                response
            }
            // The far side said why: the client hears it now, not after its timeout.
            Err(LinkError::Refused(why)) => {
                add(&counts.unanswered_requests);
                C::refused(&format!("the rig's host did not answer: {why}"))
            }
            // Nothing came back: the client's timeout tells the operator.
            Err(why) => {
                add(&counts.unanswered_requests);
                tracing::warn!("{key}: no answer over the link: {why}");
                continue;
            }
        };
        if let Err(e) = server.answer(pending, response) {
            tracing::warn!("{key}: {e}");
        }
    }
    Ok(())
}

/// One request across the link: the response, or why there is none.
pub fn ask_remote<C: Channel>(session: &Session, key: &str, request: &C::Req) -> Result<C::Resp, LinkError> {
    let replies = session
        .get(key)
        .payload(ZBytes::from(bytemuck::bytes_of(request).to_vec()))
        .timeout(REMOTE_TIMEOUT)
        .wait()
        .map_err(|e| LinkError::Query { key: key.to_owned(), why: e.to_string() })?;
    let reply = replies.recv().map_err(|_| LinkError::NoAnswer { key: key.to_owned() })?;
    match reply.result() {
        Ok(sample) => {
            let bytes = sample.payload().to_bytes();
            if bytes.len() != std::mem::size_of::<C::Resp>() {
                return Err(LinkError::WrongSize { got: bytes.len(), channel: C::NAME });
            }
            Ok(bytemuck::pod_read_unaligned(&bytes))
        }
        Err(e) => Err(LinkError::Refused(
            e.payload().try_to_string().map(|s| s.into_owned()).unwrap_or_else(|_| "error".into()),
        )),
    }
}
