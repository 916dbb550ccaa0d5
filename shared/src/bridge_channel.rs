//! The bridge's own request-response service, `ftc/<rig>/bridge` (DESIGN.md, "Processes"):
//! status, report, resume, stop. Fixed-size `#[repr(C)]` requests and responses with a status
//! code and a human-readable message. The bridge answers between cycles, without blocking.

use crate::ipc::IpcError;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// `BridgeRequest::kind`.
pub mod request {
    pub const STATUS: u32 = 1;
    pub const REPORT: u32 = 2;
    pub const RESUME: u32 = 3;
    pub const STOP: u32 = 4;
}

/// `BridgeResponse::code`.
pub mod code {
    pub const OK: u32 = 0;
    pub const REFUSED: u32 = 1;
    pub const UNKNOWN_REQUEST: u32 = 2;
}

/// `BridgeResponse::state`.
pub mod drive_state {
    pub const RUNNING: u32 = 0;
    pub const HOLDING: u32 = 1;
    pub const SAFE_STOP: u32 = 2;
}

#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("ftc::BridgeRequest/v1")]
pub struct BridgeRequest {
    pub kind: u32,
    pub _reserved: u32,
}

const MESSAGE_BYTES: usize = 160;

#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("ftc::BridgeResponse/v1")]
pub struct BridgeResponse {
    pub cycle: u64,
    pub cycles_total: u64,
    pub on_time: u64,
    pub late: u64,
    pub missed: u64,
    pub hold_cycles: u64,
    pub safe_stops: u64,
    pub overruns: u64,
    pub miss_ratio: f64,
    pub latency_p50_us: f64,
    pub latency_p99_us: f64,
    pub latency_max_us: f64,
    pub wake_jitter_p99_us: f64,
    pub rate_hz: f64,
    pub state: u32,
    pub code: u32,
    pub message: [u8; MESSAGE_BYTES],
}

impl BridgeResponse {
    /// An empty response with `code` and `message` (cut to fit, at a character boundary).
    pub fn new(code: u32, message: &str) -> Self {
        let mut r = BridgeResponse {
            cycle: 0,
            cycles_total: 0,
            on_time: 0,
            late: 0,
            missed: 0,
            hold_cycles: 0,
            safe_stops: 0,
            overruns: 0,
            miss_ratio: 0.0,
            latency_p50_us: 0.0,
            latency_p99_us: 0.0,
            latency_max_us: 0.0,
            wake_jitter_p99_us: 0.0,
            rate_hz: 0.0,
            state: 0,
            code,
            message: [0; MESSAGE_BYTES],
        };
        r.set_message(message);
        r
    }

    pub fn set_message(&mut self, message: &str) {
        let mut end = message.len().min(MESSAGE_BYTES);
        while !message.is_char_boundary(end) {
            end -= 1;
        }
        self.message = [0; MESSAGE_BYTES];
        self.message[..end].copy_from_slice(&message.as_bytes()[..end]);
    }

    pub fn message(&self) -> &str {
        let end = self.message.iter().position(|b| *b == 0).unwrap_or(MESSAGE_BYTES);
        std::str::from_utf8(&self.message[..end]).unwrap_or("")
    }
}

fn service_name(rig: &str) -> Result<ServiceName, IpcError> {
    let name = format!("ftc/{rig}/bridge");
    ServiceName::new(&name).map_err(|e| IpcError::Service { service: name, reason: format!("{e:?}") })
}

/// The bridge's end.
#[derive(Debug)]
pub struct BridgeServer {
    server: Server<ipc::Service, BridgeRequest, (), BridgeResponse, ()>,
}

impl BridgeServer {
    pub fn new(node: &Node<ipc::Service>, rig: &str) -> Result<Self, IpcError> {
        let name = service_name(rig)?;
        let service = format!("ftc/{rig}/bridge");
        let err = |reason: String| IpcError::Service { service: service.clone(), reason };
        let rr = node
            .service_builder(&name)
            .request_response::<BridgeRequest, BridgeResponse>()
            .max_servers(1)
            .max_clients(8)
            .open_or_create()
            .map_err(|e| err(format!("{e:?}")))?;
        let server = rr.server_builder().create().map_err(|e| err(format!("{e:?}")))?;
        Ok(BridgeServer { server })
    }

    /// Answers every waiting request with `handle` (non-blocking).
    pub fn poll(&self, mut handle: impl FnMut(&BridgeRequest) -> BridgeResponse) -> Result<usize, IpcError> {
        let err = |reason: String| IpcError::Receive { service: "bridge".into(), reason };
        let mut n = 0;
        while let Some(active) = self.server.receive().map_err(|e| err(format!("{e:?}")))? {
            let resp = handle(active.payload());
            active.send_copy(resp).map_err(|e| err(format!("{e:?}")))?;
            n += 1;
        }
        Ok(n)
    }
}

/// What a client call can end in.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BridgeCallError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("no bridge answered on ftc/{rig}/bridge within {waited_ms} ms")]
    NoAnswer { rig: String, waited_ms: u64 },
    #[error("no rig is running on this host (no ftc/<rig>/bridge service)")]
    NoRig,
    #[error("several rigs are running ({rigs}); choose one with --rig")]
    SeveralRigs { rigs: String },
}

/// Sends one request to the rig's bridge and waits up to `timeout` for its answer.
pub fn call(rig: &str, kind: u32, timeout: Duration) -> Result<BridgeResponse, BridgeCallError> {
    set_log_level_from_env_or(LogLevel::Error);
    let service = format!("ftc/{rig}/bridge");
    let err = |reason: String| IpcError::Service { service: service.clone(), reason };
    let node = NodeBuilder::new()
        .config(&Config::default())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| err(format!("{e:?}")))?;
    let rr = node
        .service_builder(&service_name(rig)?)
        .request_response::<BridgeRequest, BridgeResponse>()
        .open()
        .map_err(|_| BridgeCallError::NoAnswer { rig: rig.to_owned(), waited_ms: 0 })?;
    let client = rr.client_builder().create().map_err(|e| err(format!("{e:?}")))?;
    let pending =
        client.send_copy(BridgeRequest { kind, _reserved: 0 }).map_err(|e| err(format!("{e:?}")))?;
    let start = Instant::now();
    while start.elapsed() < timeout {
        if let Some(resp) = pending.receive().map_err(|e| err(format!("{e:?}")))? {
            return Ok(*resp);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    Err(BridgeCallError::NoAnswer { rig: rig.to_owned(), waited_ms: timeout.as_millis() as u64 })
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
    .map_err(|e| IpcError::Service { service: "ftc/*/bridge".into(), reason: format!("{e:?}") })?;
    rigs.sort();
    rigs.dedup();
    Ok(rigs)
}

/// `--rig` if given, else the one rig running.
pub fn choose_rig(rig: Option<&str>) -> Result<String, BridgeCallError> {
    if let Some(r) = rig {
        return Ok(r.to_owned());
    }
    match running_rigs()?.as_slice() {
        [] => Err(BridgeCallError::NoRig),
        [one] => Ok(one.clone()),
        many => Err(BridgeCallError::SeveralRigs { rigs: many.join(", ") }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_are_cut_at_character_boundaries() {
        let r = BridgeResponse::new(code::OK, &"é".repeat(200));
        assert!(r.message().len() <= MESSAGE_BYTES && r.message().chars().all(|c| c == 'é'));
        assert_eq!(BridgeResponse::new(code::REFUSED, "not in safe stop").message(), "not in safe stop");
    }
}
