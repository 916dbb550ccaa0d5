//! A sweep in shards: `ftcctl sweep --shard I/N` runs the points `p` with `p mod N = I − 1`
//! (every law of each), so the shards differ by at most one point whatever `--jobs` is, and a
//! grid's costly corner spreads over all of them. A shard folder holds:
//! - `shard.json`, its manifest: the sweep's spec hash, the build, I and N, and the spec's
//!   arguments, from which `sweep merge` rebuilds the sweep;
//! - `runs.jsonl`, one line per finished run, its figures as the bits of each float (the raw data
//!   of the rows and maps), appended as runs finish so a killed shard keeps what it did;
//! - `shard.csv`, its rows as `sweep.csv` writes them, for reading.
//!
//! `sweep merge` checks the set (one spec, one build, shards 1..N each once, each complete) and
//! writes the one-machine run's files from the journals: the same bytes, since both write from
//! the same figures.

use super::figures::{JointFigures, RunFigures};
use super::{RunFailed, RunResult, Sweep};
use ftc_shared::config::control::ControlChoice;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The manifest's file name.
pub const MANIFEST: &str = "shard.json";
/// The journal's file name.
pub const JOURNAL: &str = "runs.jsonl";
/// The shard's rows.
pub const ROWS: &str = "shard.csv";
/// The manifest's format.
const FORMAT: u32 = 1;

/// Shard `index` of `count` (1-based), as `--shard I/N` gives it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShardId {
    pub index: usize,
    pub count: usize,
}

impl std::str::FromStr for ShardId {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("--shard `{s}`: I/N with 1 ≤ I ≤ N, e.g. 2/4");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if index == 0 || index > count {
            return Err(bad());
        }
        Ok(ShardId { index, count })
    }
}

impl std::fmt::Display for ShardId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl ShardId {
    /// Whether point `p` (0-based, in the sweep's order) is this shard's.
    pub fn owns(self, point: usize) -> bool {
        point % self.count == self.index - 1
    }

    /// This shard's run indices, in run order.
    pub fn runs(self, sweep: &Sweep) -> Vec<usize> {
        (0..sweep.runs()).filter(|i| self.owns(i / sweep.laws.len())).collect()
    }
}

/// A shard folder's manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: u32,
    /// [`spec_hash`] of the whole sweep.
    pub spec_hash: String,
    /// [`build_id`] of the ftcctl that ran it.
    pub build: String,
    pub shard: usize,
    pub shards: usize,
    /// The whole sweep's points and laws.
    pub points: usize,
    pub laws: Vec<ControlChoice>,
    /// This shard's runs.
    pub runs: usize,
    /// Every run of the shard is in the journal.
    pub complete: bool,
    /// The sweep's arguments (`--config …`, paths canonical), for `sweep merge` to rebuild it.
    pub spec_args: Vec<String>,
}

impl Manifest {
    pub fn new(sweep: &Sweep, id: ShardId, spec_hash: String, build: String, spec_args: Vec<String>) -> Self {
        Manifest {
            format: FORMAT,
            spec_hash,
            build,
            shard: id.index,
            shards: id.count,
            points: sweep.points.len(),
            laws: sweep.laws.clone(),
            runs: id.runs(sweep).len(),
            complete: false,
            spec_args,
        }
    }

    /// The same work: the same spec hash, build and shard (the arguments may name the same files
    /// by other paths).
    pub fn same_work(&self, other: &Manifest) -> bool {
        Manifest { complete: other.complete, spec_args: other.spec_args.clone(), ..self.clone() } == *other
    }

    pub fn id(&self) -> ShardId {
        ShardId { index: self.shard, count: self.shards }
    }

    /// `dir/shard.json`, or why it is not a shard folder.
    pub fn read(dir: &Path) -> Result<Manifest, String> {
        let path = dir.join(MANIFEST);
        let text =
            std::fs::read_to_string(&path).map_err(|e| format!("no {MANIFEST} ({e}): not a shard folder"))?;
        let m: Manifest = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        if m.format != FORMAT {
            return Err(format!("{}: format {}, this ftcctl writes {FORMAT}", path.display(), m.format));
        }
        Ok(m)
    }

    /// Written whole or not at all (a temporary file renamed over it).
    pub fn write(&self, dir: &Path) -> std::io::Result<()> {
        let tmp = dir.join(format!("{MANIFEST}.tmp"));
        std::fs::write(&tmp, serde_json::to_string_pretty(self).map_err(std::io::Error::other)? + "\n")?;
        std::fs::rename(tmp, dir.join(MANIFEST))
    }
}

/// SHA-256 of everything that decides a sweep's numbers: every point's config as TOML, the
/// robot's URDF, the points, the laws and the thresholds.
pub fn spec_hash(sweep: &Sweep) -> Result<String, String> {
    let mut h = Sha256::new();
    let mut urdfs: Vec<PathBuf> = Vec::new();
    for cfg in &sweep.configs {
        let urdf = cfg.urdf_path();
        h.update(cfg.to_toml(Path::new("robot.urdf")).map_err(|e| e.to_string())?.as_bytes());
        if !urdfs.contains(&urdf) {
            h.update(std::fs::read(&urdf).map_err(|e| format!("{}: {e}", urdf.display()))?);
            urdfs.push(urdf);
        }
    }
    h.update(format!("{:?}|{:?}|{:?}", sweep.points, sweep.laws, sweep.thresholds).as_bytes());
    Ok(hex(&h.finalize()))
}

/// The crate's version and the SHA-256 of the running executable (its first 16 hex digits):
/// two shards of one build give the same maps' bytes.
pub fn build_id() -> std::io::Result<String> {
    let exe = std::fs::read(std::env::current_exe()?)?;
    Ok(format!("{} {}", env!("CARGO_PKG_VERSION"), &hex(&Sha256::digest(exe))[..16]))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

/// One journal line: a run and its figures, each float as its bits (NaN and ±∞ included).
#[derive(Debug, Serialize, Deserialize)]
struct Entry {
    run: usize,
    point: usize,
    law: ControlChoice,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    figures: Option<RawFigures>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    error: Option<String>,
}

#[derive(Debug, Serialize, Deserialize)]
struct RawFigures {
    /// Per joint: post-fault peak, RMS, settle time (`None`: not settled), settled.
    joints: Vec<(u64, u64, Option<u64>, bool)>,
    max_sync_spread_rad: u64,
    max_abs_torque_nm: u64,
    clamped_cycles: u64,
}

impl Entry {
    fn of(run: usize, r: &RunResult) -> Self {
        let (figures, error) = match &r.figures {
            Ok(f) => (
                Some(RawFigures {
                    joints: f
                        .joints
                        .iter()
                        .map(|j| {
                            let settle = j.settle_s.map(f64::to_bits);
                            (j.post_fault_peak_rad.to_bits(), j.rms_after_rad.to_bits(), settle, j.settled)
                        })
                        .collect(),
                    max_sync_spread_rad: f.max_sync_spread_rad.to_bits(),
                    max_abs_torque_nm: f.max_abs_torque_nm.to_bits(),
                    clamped_cycles: f.clamped_cycles,
                }),
                None,
            ),
            Err(e) => (None, Some(e.0.clone())),
        };
        Entry { run, point: r.point, law: r.law, figures, error }
    }

    fn result(self) -> Option<RunResult> {
        let figures = match (self.figures, self.error) {
            (Some(f), None) => Ok(RunFigures {
                joints: f
                    .joints
                    .into_iter()
                    .map(|(peak, rms, settle, settled)| JointFigures {
                        post_fault_peak_rad: f64::from_bits(peak),
                        rms_after_rad: f64::from_bits(rms),
                        settle_s: settle.map(f64::from_bits),
                        settled,
                    })
                    .collect(),
                max_sync_spread_rad: f64::from_bits(f.max_sync_spread_rad),
                max_abs_torque_nm: f64::from_bits(f.max_abs_torque_nm),
                clamped_cycles: f.clamped_cycles,
            }),
            (None, Some(e)) => Err(RunFailed(e)),
            _ => return None,
        };
        Some(RunResult { point: self.point, law: self.law, figures })
    }
}

/// A shard's journal, appended from the workers as runs finish.
#[derive(Debug)]
pub struct Journal {
    file: Mutex<std::fs::File>,
}

impl Journal {
    /// Opens `dir/runs.jsonl`, keeping the lines that are whole runs of this shard (a line cut by
    /// a kill is dropped, and the file rewritten without it); returns the results by run index.
    pub fn open(
        dir: &Path,
        sweep: &Sweep,
        id: ShardId,
    ) -> std::io::Result<(Journal, Vec<Option<RunResult>>)> {
        let path = dir.join(JOURNAL);
        let (results, kept) = parse_journal(&std::fs::read(&path).unwrap_or_default(), sweep, id);
        std::fs::write(&path, kept)?;
        let file = std::fs::OpenOptions::new().append(true).open(&path)?;
        Ok((Journal { file: Mutex::new(file) }, results))
    }

    /// Appends run `i` as one line.
    pub fn append(&self, i: usize, r: &RunResult) -> std::io::Result<()> {
        let mut line = serde_json::to_string(&Entry::of(i, r)).map_err(std::io::Error::other)?;
        line.push('\n');
        self.file.lock().unwrap_or_else(|p| p.into_inner()).write_all(line.as_bytes())
    }
}

/// A journal's whole runs of shard `id`, by run index (the first of a run given twice), and the
/// lines that hold them. A torn line, or bytes that are not text (a disk's garbage), are dropped.
fn parse_journal(bytes: &[u8], sweep: &Sweep, id: ShardId) -> (Vec<Option<RunResult>>, String) {
    let mut results = vec![None; sweep.runs()];
    let mut kept = String::new();
    for line in bytes.split(|b| *b == b'\n').filter_map(|l| std::str::from_utf8(l).ok()) {
        let Some((i, r)) = decode(line, sweep) else { continue };
        if id.owns(r.point) && results[i].is_none() {
            results[i] = Some(r);
            kept.push_str(line);
            kept.push('\n');
        }
    }
    (results, kept)
}

/// A journal line as run `i`'s result, when it is one of `sweep`'s runs.
fn decode(line: &str, sweep: &Sweep) -> Option<(usize, RunResult)> {
    let e: Entry = serde_json::from_str(line).ok()?;
    let i = e.run;
    let r = e.result()?;
    let consistent =
        i < sweep.runs() && r.point == i / sweep.laws.len() && r.law == sweep.laws[i % sweep.laws.len()];
    consistent.then_some((i, r))
}

/// Why a set of shard folders cannot be merged. Each names the folder or shard at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MergeError {
    #[error("{dir}: {reason}")]
    NotAShard { dir: String, reason: String },
    #[error("{dir}: shard {shard} is not complete ({done} of {runs} runs in its {JOURNAL}); run it again to finish it")]
    Incomplete { dir: String, shard: ShardId, done: usize, runs: usize },
    #[error("{dir} is shard {theirs} of another sweep than {first} (spec {their_hash:.12}… against {first_hash:.12}…)")]
    Foreign { dir: String, theirs: ShardId, first: String, their_hash: String, first_hash: String },
    #[error("{dir} was run by another build ({theirs}) than {first} ({mine})")]
    Build { dir: String, theirs: String, first: String, mine: String },
    #[error("shard {shard} is given twice: {a} and {b}")]
    Twice { shard: ShardId, a: String, b: String },
    #[error("shards missing: {}, of {count}", .missing.iter().map(ToString::to_string).collect::<Vec<_>>().join(", "))]
    Missing { missing: Vec<usize>, count: usize },
    #[error(
        "the shards were run by build {theirs}; this ftcctl is {mine}: merge with the build that ran them"
    )]
    ThisBuild { theirs: String, mine: String },
    #[error("the sweep rebuilt from the shards' arguments has spec {now:.12}…, the shards {then:.12}…: its config, sweep file or URDF changed since they ran")]
    SpecChanged { now: String, then: String },
}

/// Checks a set of (folder, manifest): one spec, one build, shards 1..N each once.
pub fn check_set(set: &[(PathBuf, Manifest)]) -> Result<(), MergeError> {
    let Some((first_dir, first)) = set.first() else {
        return Err(MergeError::Missing { missing: vec![], count: 0 });
    };
    let name = |d: &Path| d.display().to_string();
    let mut seen: Vec<Option<&Path>> = vec![None; first.shards];
    for (dir, m) in set {
        if m.spec_hash != first.spec_hash || m.shards != first.shards {
            return Err(MergeError::Foreign {
                dir: name(dir),
                theirs: m.id(),
                first: name(first_dir),
                their_hash: m.spec_hash.clone(),
                first_hash: first.spec_hash.clone(),
            });
        }
        if m.build != first.build {
            let (theirs, mine) = (m.build.clone(), first.build.clone());
            return Err(MergeError::Build { dir: name(dir), theirs, first: name(first_dir), mine });
        }
        match seen.get_mut(m.shard - 1) {
            Some(Some(a)) => return Err(MergeError::Twice { shard: m.id(), a: name(a), b: name(dir) }),
            Some(slot) => *slot = Some(dir),
            None => {
                let reason = format!("shard {} in its {MANIFEST}", m.id());
                return Err(MergeError::NotAShard { dir: name(dir), reason });
            }
        }
    }
    let missing: Vec<usize> =
        seen.iter().enumerate().filter(|(_, s)| s.is_none()).map(|(i, _)| i + 1).collect();
    if missing.is_empty() {
        Ok(())
    } else {
        Err(MergeError::Missing { missing, count: first.shards })
    }
}

/// Reads a shard folder's manifest, checked to be a complete shard of a plausible split.
pub fn read_complete(dir: &Path, sweep_runs: Option<usize>) -> Result<Manifest, MergeError> {
    let not = |reason: String| MergeError::NotAShard { dir: dir.display().to_string(), reason };
    let m = Manifest::read(dir).map_err(not)?;
    if m.shard == 0 || m.shard > m.shards {
        return Err(not(format!("shard {}/{} in its {MANIFEST}", m.shard, m.shards)));
    }
    if let Some(n) = sweep_runs {
        if n != m.points * m.laws.len() {
            return Err(not(format!("{} runs in its manifest, the sweep has {n}", m.points * m.laws.len())));
        }
    }
    Ok(m)
}

/// The results of a checked set, by run index: each shard's journal must hold all its runs.
pub fn gather(sweep: &Sweep, set: &[(PathBuf, Manifest)]) -> Result<Vec<Option<RunResult>>, MergeError> {
    let mut all = vec![None; sweep.runs()];
    for (dir, m) in set {
        let id = m.id();
        let bytes = std::fs::read(dir.join(JOURNAL)).map_err(|e| MergeError::NotAShard {
            dir: dir.display().to_string(),
            reason: format!("{JOURNAL}: {e}"),
        })?;
        let (results, _) = parse_journal(&bytes, sweep, id);
        let mut done = 0;
        for (i, r) in results.into_iter().enumerate() {
            if let (Some(r), None) = (r, &all[i]) {
                all[i] = Some(r);
                done += 1;
            }
        }
        if !m.complete || done != id.runs(sweep).len() {
            return Err(MergeError::Incomplete {
                dir: dir.display().to_string(),
                shard: id,
                done,
                runs: m.runs,
            });
        }
    }
    Ok(all)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_shard_is_i_of_n_with_i_from_one_to_n() {
        assert_eq!("2/4".parse::<ShardId>(), Ok(ShardId { index: 2, count: 4 }));
        for bad in ["0/4", "5/4", "4", "a/b", "1/0", "-1/3", ""] {
            assert!(bad.parse::<ShardId>().is_err(), "{bad}");
        }
    }

    #[test]
    fn the_shards_of_a_split_own_every_point_once_and_differ_by_at_most_one() {
        for n in 1..7 {
            let owned: Vec<usize> = (1..=n)
                .map(|i| (0..101).filter(|&p| ShardId { index: i, count: n }.owns(p)).count())
                .collect();
            assert_eq!(owned.iter().sum::<usize>(), 101);
            assert!(owned.iter().max().unwrap() - owned.iter().min().unwrap() <= 1, "{owned:?}");
            for p in 0..101 {
                assert_eq!((1..=n).filter(|&i| ShardId { index: i, count: n }.owns(p)).count(), 1);
            }
        }
    }

    #[test]
    fn a_figure_survives_the_journal_bit_for_bit_nan_included() {
        let f = RunFigures {
            joints: vec![JointFigures {
                post_fault_peak_rad: f64::NAN,
                rms_after_rad: 0.1 + 0.2,
                settle_s: None,
                settled: false,
            }],
            max_sync_spread_rad: f64::INFINITY,
            max_abs_torque_nm: 1.0 / 3.0,
            clamped_cycles: 7,
        };
        let r = RunResult { point: 3, law: ControlChoice::STsmc2, figures: Ok(f.clone()) };
        let line = serde_json::to_string(&Entry::of(9, &r)).unwrap();
        let back = serde_json::from_str::<Entry>(&line).unwrap().result().unwrap();
        let g = back.figures.unwrap();
        assert!(g.joints[0].post_fault_peak_rad.is_nan());
        assert_eq!(g.joints[0].rms_after_rad.to_bits(), f.joints[0].rms_after_rad.to_bits());
        assert_eq!(
            (g.max_sync_spread_rad, g.max_abs_torque_nm, g.clamped_cycles),
            (f64::INFINITY, 1.0 / 3.0, 7)
        );
        let failed = RunResult {
            point: 1,
            law: ControlChoice::Baseline,
            figures: Err(RunFailed("cycle 4: x".into())),
        };
        let line = serde_json::to_string(&Entry::of(2, &failed)).unwrap();
        assert_eq!(serde_json::from_str::<Entry>(&line).unwrap().result(), Some(failed));
    }
}
