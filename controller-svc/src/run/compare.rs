//! `ftcctl compare RUN_A RUN_B`: two runs of one scenario side by side — typically a real-time run
//! (B) against its lockstep twin (A) — over the cycles both have and no flag touched, per joint
//! and per phase (before the fault, after it), with the ratio B/A. That ratio tells the rig from
//! the law: with the twin's delay set to the rig's measured one, what remains is the machine.
//!
//! Δτ_k = τ_k − τ_(k−1) (commanded) counts only where cycles k−1 and k are both compared.

use crate::recording::trace::{self, TraceReadError, TraceSample};
use ftc_shared::config::{ConfigError, RigConfig};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Why two runs cannot be compared.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CompareError {
    #[error(transparent)]
    Trace(#[from] TraceReadError),
    #[error("{run}: its config: {source}")]
    Config { run: String, source: ConfigError },
    #[error("the runs differ in {what}: {a} against {b}; only runs of one scenario compare")]
    Mismatch { what: &'static str, a: String, b: String },
    #[error("the runs have no cycle in common that no flag touched")]
    NothingInCommon,
    #[error("cannot write {path}: {reason}")]
    Write { path: String, reason: String },
}

/// One quantity in both runs, and B/A.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Pair {
    pub a: f64,
    pub b: f64,
    /// b / a (null when a is 0).
    pub ratio: Option<f64>,
}

impl Pair {
    fn new(a: f64, b: f64) -> Self {
        Pair { a, b, ratio: (a != 0.0).then(|| b / a) }
    }
}

/// The figures of one joint (or the worst joint per cycle) in one phase.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Figures {
    pub max_abs_e_rad: Pair,
    pub median_abs_e_rad: Pair,
    pub rms_e_rad: Pair,
    pub median_abs_dtau_nm: Pair,
    pub p90_abs_dtau_nm: Pair,
}

/// One phase of the run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PhaseComparison {
    pub name: &'static str,
    pub t_start: f64,
    pub t_end: f64,
    pub cycles: u64,
    /// Per joint, 1-based in order.
    pub joints: Vec<Figures>,
    /// Over cycles of max over joints: |e| and |Δτ| of the worst joint each cycle.
    pub worst_joint: Figures,
}

/// `compare.json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comparison {
    pub schema: u32,
    pub a: String,
    pub b: String,
    pub rate_hz: f64,
    pub joints: usize,
    pub fault_onset_s: Option<f64>,
    /// Cycles in both runs that no flag touched, and the cycles each run has that were left out.
    pub cycles_compared: u64,
    pub cycles_only_or_flagged_a: u64,
    pub cycles_only_or_flagged_b: u64,
    pub phases: Vec<PhaseComparison>,
    /// max over joints and cycles after the onset of |e|.
    pub post_fault_peak_rad: Option<Pair>,
}

/// A run folder's trace and config.
struct Run {
    dir: PathBuf,
    cfg: RigConfig,
    joints: usize,
    rows: Vec<TraceSample>,
}

impl Run {
    fn load(dir: &Path) -> Result<Self, CompareError> {
        let cfg = RigConfig::load(&dir.join("config.toml"))
            .map_err(|source| CompareError::Config { run: dir.display().to_string(), source })?;
        let (joints, rows) = trace::read_csv(&dir.join("trace.csv"))?;
        Ok(Run { dir: dir.to_owned(), cfg, joints, rows })
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn p90(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * 0.9).round() as usize]
}

/// |e| and |Δτ| series of one run over the compared cycles of a phase, for one joint or (None)
/// the worst joint each cycle.
fn series(rows: &BTreeMap<u64, &TraceSample>, cycles: &[u64], joint: Option<usize>) -> (Vec<f64>, Vec<f64>) {
    let pick = |v: &[f64]| match joint {
        Some(j) => v[j].abs(),
        None => v.iter().fold(0.0_f64, |m, x| m.max(x.abs())),
    };
    let e = cycles.iter().map(|c| pick(&rows[c].e)).collect();
    let dtau = cycles
        .iter()
        .filter_map(|c| {
            let prev = rows.get(&c.checked_sub(1)?)?;
            let step: Vec<f64> = rows[c].tau_nm.iter().zip(&prev.tau_nm).map(|(a, b)| a - b).collect();
            Some(pick(&step))
        })
        .collect();
    (e, dtau)
}

fn figures(
    a: &BTreeMap<u64, &TraceSample>,
    b: &BTreeMap<u64, &TraceSample>,
    cycles: &[u64],
    joint: Option<usize>,
) -> Figures {
    let (ea, da) = series(a, cycles, joint);
    let (eb, db) = series(b, cycles, joint);
    let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt();
    Figures {
        max_abs_e_rad: Pair::new(max(&ea), max(&eb)),
        median_abs_e_rad: Pair::new(median(ea.clone()), median(eb.clone())),
        rms_e_rad: Pair::new(rms(&ea), rms(&eb)),
        median_abs_dtau_nm: Pair::new(median(da.clone()), median(db.clone())),
        p90_abs_dtau_nm: Pair::new(p90(da), p90(db)),
    }
}

/// Compares run B against run A (both run folders). Runs of different rates, joint counts or
/// scenarios (trajectory, faults) are refused.
pub fn compare(dir_a: &Path, dir_b: &Path) -> Result<Comparison, CompareError> {
    let (a, b) = (Run::load(dir_a)?, Run::load(dir_b)?);
    let mismatch = |what, x: String, y: String| Err(CompareError::Mismatch { what, a: x, b: y });
    if a.cfg.file().rig.rate_hz != b.cfg.file().rig.rate_hz {
        return mismatch(
            "rate",
            format!("{} Hz", a.cfg.file().rig.rate_hz),
            format!("{} Hz", b.cfg.file().rig.rate_hz),
        );
    }
    if a.joints != b.joints {
        return mismatch("joints", a.joints.to_string(), b.joints.to_string());
    }
    if a.cfg.file().trajectory != b.cfg.file().trajectory {
        return mismatch("trajectory", "one [[trajectory.joint]] set".into(), "another".into());
    }
    if a.cfg.file().plant.fault != b.cfg.file().plant.fault {
        let n = |r: &Run| {
            format!(
                "{} faults {:?}",
                r.cfg.file().plant.fault.len(),
                r.cfg.file().plant.fault.iter().map(|f| (f.joint, f.onset_s)).collect::<Vec<_>>()
            )
        };
        return mismatch("faults ([[plant.fault]])", n(&a), n(&b));
    }
    let onset = a.cfg.file().plant.fault.iter().map(|f| f.onset_s).reduce(f64::min);
    fn by_cycle(r: &Run) -> BTreeMap<u64, &TraceSample> {
        r.rows.iter().map(|s| (s.cycle, s)).collect()
    }
    let (ma, mb) = (by_cycle(&a), by_cycle(&b));
    let clean = |m: &BTreeMap<u64, &TraceSample>, c: &u64| m.get(c).is_some_and(|s| s.flags.is_empty());
    let common: Vec<u64> = ma.keys().copied().filter(|c| clean(&ma, c) && clean(&mb, c)).collect();
    if common.is_empty() {
        return Err(CompareError::NothingInCommon);
    }
    // Δτ needs the cycle before compared too: keep only those in the maps used for it.
    let keep: std::collections::BTreeSet<u64> = common.iter().copied().collect();
    fn only<'r>(
        m: &BTreeMap<u64, &'r TraceSample>,
        keep: &std::collections::BTreeSet<u64>,
    ) -> BTreeMap<u64, &'r TraceSample> {
        m.iter().filter(|(c, _)| keep.contains(c)).map(|(c, s)| (*c, *s)).collect()
    }
    let (ca, cb) = (only(&ma, &keep), only(&mb, &keep));
    let end = common.last().map_or(0.0, |c| ma[c].t_s);
    let settle = 1.0;
    let mut phases = Vec::new();
    let split = onset.unwrap_or(f64::INFINITY);
    for (name, lo, hi) in [("before_fault", settle, split), ("after_fault", split, f64::INFINITY)] {
        let cycles: Vec<u64> = common.iter().copied().filter(|c| ma[c].t_s >= lo && ma[c].t_s < hi).collect();
        if cycles.is_empty() {
            continue;
        }
        phases.push(PhaseComparison {
            name,
            t_start: lo,
            t_end: hi.min(end),
            cycles: cycles.len() as u64,
            joints: (0..a.joints).map(|j| figures(&ca, &cb, &cycles, Some(j))).collect(),
            worst_joint: figures(&ca, &cb, &cycles, None),
        });
    }
    let post_fault_peak_rad =
        phases.iter().find(|p| p.name == "after_fault").map(|p| p.worst_joint.max_abs_e_rad);
    Ok(Comparison {
        schema: crate::run::report::SCHEMA,
        a: a.dir.display().to_string(),
        b: b.dir.display().to_string(),
        rate_hz: a.cfg.file().rig.rate_hz,
        joints: a.joints,
        fault_onset_s: onset,
        cycles_compared: common.len() as u64,
        cycles_only_or_flagged_a: (a.rows.len() - common.len()) as u64,
        cycles_only_or_flagged_b: (b.rows.len().saturating_sub(common.len())) as u64,
        phases,
        post_fault_peak_rad,
    })
}

fn ratio(p: &Pair) -> String {
    p.ratio.map_or("–".to_owned(), |r| format!("{r:.2}"))
}

/// `compare.md`: per phase a row per joint and one for the worst joint.
pub fn markdown(c: &Comparison) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Comparison: B against A\n");
    let _ = writeln!(s, "- A: `{}`\n- B: `{}`\n", c.a, c.b);
    let _ = writeln!(
        s,
        "{} Hz, {} joints; {} cycles in both runs that no flag touched (left out: {} of A, {} of B). Ratios are B / A.\n",
        c.rate_hz, c.joints, c.cycles_compared, c.cycles_only_or_flagged_a, c.cycles_only_or_flagged_b
    );
    for p in &c.phases {
        let _ = writeln!(s, "## {} ({:.3} – {:.3} s, {} cycles)\n", p.name, p.t_start, p.t_end, p.cycles);
        let _ = writeln!(s, "| joint | max \\|e\\| A / B (mrad) | ratio | median \\|e\\| A / B (mrad) | ratio | RMS e A / B (mrad) | ratio | median \\|Δτ\\| A / B (N·m) | ratio | p90 \\|Δτ\\| A / B (N·m) | ratio |");
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
        let rows = p
            .joints
            .iter()
            .enumerate()
            .map(|(i, f)| ((i + 1).to_string(), f))
            .chain(std::iter::once(("worst".to_owned(), &p.worst_joint)));
        for (name, f) in rows {
            let m = |x: &Pair| format!("{:.4} / {:.4}", x.a * 1e3, x.b * 1e3);
            let n = |x: &Pair| format!("{:.2} / {:.2}", x.a, x.b);
            let _ = writeln!(
                s,
                "| {name} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                m(&f.max_abs_e_rad),
                ratio(&f.max_abs_e_rad),
                m(&f.median_abs_e_rad),
                ratio(&f.median_abs_e_rad),
                m(&f.rms_e_rad),
                ratio(&f.rms_e_rad),
                n(&f.median_abs_dtau_nm),
                ratio(&f.median_abs_dtau_nm),
                n(&f.p90_abs_dtau_nm),
                ratio(&f.p90_abs_dtau_nm)
            );
        }
        let _ = writeln!(s);
    }
    if let Some(p) = &c.post_fault_peak_rad {
        let _ = writeln!(
            s,
            "Post-fault peak (worst joint): A {:.4} mrad, B {:.4} mrad, ratio {}.",
            p.a * 1e3,
            p.b * 1e3,
            ratio(p)
        );
    }
    s
}

/// Writes `compare.md` and `compare.json` into `dir`.
pub fn write(dir: &Path, c: &Comparison) -> Result<(), CompareError> {
    let put = |name: &str, text: String| {
        let path = dir.join(name);
        std::fs::write(&path, text)
            .map_err(|e| CompareError::Write { path: path.display().to_string(), reason: e.to_string() })
    };
    let json = serde_json::to_string_pretty(c)
        .map_err(|e| CompareError::Write { path: "compare.json".into(), reason: e.to_string() })?;
    put("compare.json", json)?;
    put("compare.md", markdown(c))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_and_p90() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
        assert_eq!(p90((1..=11).map(f64::from).collect()), 10.0);
        assert_eq!(Pair::new(0.0, 1.0).ratio, None);
        assert_eq!(Pair::new(2.0, 1.0).ratio, Some(0.5));
    }
}
