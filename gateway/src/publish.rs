//! How a stream's frames go on the link: the cycle path's express at zenoh's real-time
//! priority, the rest at data priority; lockstep blocks when congested, real time drops.
//! Shared by the carrying threads (`streams`) and the controller host's answer (`answer`).

use crate::error::CarryError;
use ftc_shared::config::Mode;
use zenoh::pubsub::Publisher;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::{Session, Wait};

/// Lockstep carries every frame; real time drops rather than queue old ones.
pub fn congestion(mode: Mode) -> CongestionControl {
    match mode {
        Mode::Lockstep => CongestionControl::Block,
        Mode::Realtime => CongestionControl::Drop,
    }
}

/// The zenoh publisher of a stream's frames: on the cycle path express, at real-time priority.
pub fn publisher(
    session: &Session,
    key: &str,
    mode: Mode,
    cycle_path: bool,
) -> Result<Publisher<'static>, CarryError> {
    let priority = if cycle_path { Priority::RealTime } else { Priority::Data };
    session
        .declare_publisher(key.to_owned())
        .congestion_control(congestion(mode))
        .priority(priority)
        .express(cycle_path)
        .wait()
        .map_err(|e| CarryError::zenoh(key, e))
}
