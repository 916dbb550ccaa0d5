//! The rig's iceoryx2 services (DESIGN.md, "Processes"): the frames, the publish-subscribe
//! streams (`stream`), the request-response channels (`channel`) and the payloads of the three
//! channels (`bridge`, `control`, `plant`).

pub mod bridge;
pub mod channel;
pub mod control;
pub mod error;
pub mod frames;
pub mod plant;
pub mod stream;

pub use error::{IpcCause, IpcError};
