//! The controller of an ftc rig: the extended state observer, the synchronisation error, the
//! three sliding-mode laws of Le & Kang 2020, the control cycle that ties them together, and the
//! in-process lockstep simulation with its reports.

pub mod calibrate;
pub mod compare;
pub mod control_port;
pub mod controller;
pub mod eso;
pub mod frame_clock;
pub mod hot_swap;
pub mod lateness;
pub mod law;
pub mod plot;
pub mod recording;
pub mod replay;
pub mod report;
pub mod run_folder;
pub mod service;
pub mod sim;
pub mod sliding_surface;
pub mod supervisor;
pub mod sweep;
pub mod sync_error;
pub mod telemetry;
pub mod trace;
