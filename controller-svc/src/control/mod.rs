//! The control mathematics and one cycle of it (MODEL.md): the extended state observer (Eq. 8),
//! the synchronisation error (Eq. 11–13), the sliding-surface pieces, the three laws behind one
//! trait, the fault supervisor, hot swap, and [`controller::Controller`] that runs them in order.
//! Nothing here does I/O: the service, `sim`, replay and the sweeps all drive the same code.

pub mod controller;
pub mod eso;
pub mod hot_swap;
pub mod law;
pub mod sliding_surface;
pub mod supervisor;
pub mod sync_error;
