//! The OS beneath ftc: the monotonic clock, real-time scheduling and the loop clock, the stop
//! flag that SIGTERM / SIGINT set, the CPU time the process used.

pub mod clock;
pub mod cpu;
pub mod realtime;
pub mod stop;
