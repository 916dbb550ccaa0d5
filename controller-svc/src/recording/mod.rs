//! The two records of a run's cycles. [`trace`]: `trace.csv`, one row a cycle, which the reports
//! and plots read. `run.mcap`: every frame as an MCAP file (the robotics recording format that
//! Foxglove and rosbag2 read), and the recordings read back for `ftcctl replay` and `ftcctl
//! mcap-info`: [`codec`] says how a frame is stored, [`writer`] writes a run as it goes, [`tap`]
//! picks the frames to keep, [`reader`] reads it.

pub mod codec;
pub mod compact;
pub mod foxglove;
pub mod reader;
pub mod tap;
pub mod trace;
pub mod writer;

pub use reader::{ReadError, Recording};
pub use writer::{AttachedFile, Live, McapLog, RecordError, RunInfo};

use ftc_shared::config::RigConfig;
use std::path::Path;

/// `run.mcap`'s name in a run folder.
pub const FILE: &str = "run.mcap";

impl RunInfo {
    /// The run `cfg` describes, with `law` first, in `mode` (`lockstep`, `realtime`,
    /// `lockstep-in-process`, `replay`).
    pub fn of(cfg: &RigConfig, law: &str, mode: &str) -> Self {
        RunInfo {
            rig: cfg.file().rig.name.clone(),
            mode: mode.to_owned(),
            law: law.to_owned(),
            rate_hz: cfg.file().rig.rate_hz,
            cycles: cfg.cycles(),
            start_wall_ns: 0,
            arm: foxglove::Arm::of(cfg),
        }
    }
}

/// The run folder's files a recording carries: `config.toml`, the URDF it names and the reports
/// (those that exist), so a recording alone can be replayed.
pub fn folder_attachments(dir: &Path, cfg: &RigConfig) -> Vec<AttachedFile> {
    let mut files = config_attachments(dir, cfg);
    files.extend(read_files(dir, [("report.json", "application/json"), ("report.md", "text/markdown")]));
    files
}

/// The files a run starts with, attached before its first frame ([`McapLog::attach_now`]): its
/// `config.toml` and the URDF it names, so a recording cut short can still be replayed.
pub fn config_attachments(dir: &Path, cfg: &RigConfig) -> Vec<AttachedFile> {
    let urdf = cfg.urdf_path().file_name().map(|n| n.to_string_lossy().into_owned());
    let mut files = read_files(dir, [("config.toml", "application/toml")]);
    if let Some(u) = urdf {
        files.extend(read_files(dir, [(u.as_str(), "application/xml")]));
    }
    files
}

/// The `(name, media type)` files of `dir` that exist.
fn read_files<'a>(dir: &Path, files: impl IntoIterator<Item = (&'a str, &'static str)>) -> Vec<AttachedFile> {
    files
        .into_iter()
        .filter_map(|(name, media)| {
            std::fs::read(dir.join(name)).ok().map(|data| (name.to_owned(), media, data))
        })
        .collect()
}
