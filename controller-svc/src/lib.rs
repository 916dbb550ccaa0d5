//! The controller of an ftc rig: the extended state observer, the synchronisation error, the
//! three sliding-mode laws of Le & Kang 2020 and the cycle that ties them together; the service
//! that runs them; the records a run leaves; the in-process runs, reports and studies.
//!
//! Layers, bottom first; each imports only from those below it (`tests/tests/module_layers.rs`):
//! 1. [`control`] — the mathematics and one control cycle, no I/O;
//! 2. [`recording`] — how a cycle is written down: `trace.csv` rows and `run.mcap`;
//! 3. [`service`] — the controller as a process on iceoryx2, its control port and telemetry;
//! 4. [`run`] — `sim`, replay, reports, the run folder, plots, comparison, calibration;
//! 5. [`sweep`] — the parameter studies, many runs at once.

pub mod control;
pub mod recording;
pub mod run;
pub mod service;
pub mod sweep;
