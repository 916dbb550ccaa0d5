//! The OS beneath ftc: the monotonic clock, real-time scheduling and the loop clock, idle CPUs
//! that poll where the kernel cannot, the stop flag that SIGTERM / SIGINT set, the CPU time the
//! process used.

pub mod affinity;
pub mod clock;
pub mod cpu;
pub mod idle_poll;
pub mod realtime;
pub mod stop;
