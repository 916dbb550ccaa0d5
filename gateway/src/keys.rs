//! The zenoh key expressions of a rig (docs/two-hosts.md): every key starts `ftc/<rig>/`.
//!
//! - `stream/<name>`: each frame of a stream (`encoder`, `torque`, `drive`, `plant`,
//!   `telemetry`), its `#[repr(C)]` bytes as iceoryx2 carries them (little-endian, no padding:
//!   `shared::ipc::frames`); both ends must be builds of one ftc.
//! - `json/telemetry`: each telemetry frame as a JSON object with the frame's field names, for
//!   clients in any language.
//! - `channel/<name>`: a queryable per request channel (`control`, `bridge`, `plant`): the query's
//!   payload is the request's bytes, the reply the response's; a refusal by the gateway is a
//!   response with its refused code, a malformed query an error reply with the reason.
//! - `gateway/rig`, `gateway/remote`: each gateway's status as JSON (its plan, counts, refusals);
//!   the rig's with the key of its cycle over UDP only when the query asks (`?cycle_key`).

use ftc_shared::ipc::stream::Stream;

pub fn stream(rig: &str, stream: Stream) -> String {
    format!("ftc/{rig}/stream/{}", stream.as_str())
}

pub fn json_telemetry(rig: &str) -> String {
    format!("ftc/{rig}/json/telemetry")
}

pub fn channel(rig: &str, channel: &str) -> String {
    format!("ftc/{rig}/channel/{channel}")
}

pub fn gateway(rig: &str, side: &str) -> String {
    format!("ftc/{rig}/gateway/{side}")
}
