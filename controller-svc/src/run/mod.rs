//! What a run leaves behind and the runs that need no service: [`sim`] (lockstep in process),
//! [`replay`] (a recording into a controller), the reports and the run folder, the plots, the
//! comparison of two runs, and the thresholds [`calibrate`] measures from fault-free runs.

pub mod calibrate;
pub mod compare;
pub mod plot;
pub mod replay;
pub mod report;
pub mod run_folder;
pub mod sim;
