//! The controller as a running process: [`process`] wakes on each encoder frame and answers it,
//! [`control_port`] serves the control channel from its own thread, [`telemetry`] publishes each
//! cycle and joins it back into trace rows, [`frame_clock`] tells when the next frame is due,
//! [`lateness`] keeps the books of the controller's own timing.

pub mod control_port;
pub mod frame_clock;
pub mod lateness;
pub mod process;
pub mod telemetry;
