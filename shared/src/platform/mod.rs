//! The OS beneath ftc: the monotonic clock, real-time scheduling and the loop clock, the stop
//! flag that SIGTERM / SIGINT set.

pub mod clock;
pub mod realtime;
pub mod stop;
