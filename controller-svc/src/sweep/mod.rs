//! `ftcctl sweep`: each law's fault tolerance over fault size, joint, onset, rate and guard. Each
//! point is the config's scenario with its `[[plant.fault]]` replaced by one fault (ρ, f) on one
//! joint from the onset, run by `sim::simulate` — the code of `ftcctl sim`, so a point repeated
//! with `sim` gives the same trace bit for bit. Runs go to worker threads one at a time from a
//! shared counter and their results are kept by index, so the output does not depend on `--jobs`.

pub mod figures;
pub mod heatmap;
pub mod output;
pub mod spec;

use crate::control::controller::Controller;
use crate::recording::trace::{write_csv, TraceRow};
use crate::run::sim::{simulate, SimError};
use figures::{RunFigures, Thresholds};
use ftc_shared::config::control::ControlChoice;
use ftc_shared::config::{ConfigError, FaultSection, RigConfig};
use ftc_shared::platform::stop::StopFlag;
use ftc_shared::JOINTS;
use spec::{Defaults, Point};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// A point the config refuses (ρ reaching 1, a joint out of range, a rate the ESO refuses).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("point {index} (joint {joint}, ρ {rho}, f {f_nm}, onset {onset_s} s, {rate_hz} Hz): {source}")]
pub struct PointError {
    pub index: usize,
    pub joint: usize,
    pub rho: String,
    pub f_nm: String,
    pub onset_s: f64,
    pub rate_hz: f64,
    pub source: Box<ConfigError>,
}

/// The config's values for the axes a sweep leaves out.
pub fn defaults(cfg: &RigConfig) -> Result<Defaults, ConfigError> {
    let fault = cfg.file().plant.fault.first().map(|f| (f.joint, f.onset_s, f.rho.clone(), f.f_nm.clone()));
    Ok(Defaults { fault, rate_hz: cfg.rig().rate_hz, guard: cfg.control_params()?.guard })
}

/// The config of one point, checked as `sim` checks its config (the ESO at the rate included).
pub fn point_config(base: &RigConfig, index: usize, p: &Point) -> Result<RigConfig, PointError> {
    let fail = |source| PointError {
        index,
        joint: p.joint,
        rho: p.rho.constant().map_or_else(|| format!("{} signal", p.rho.cell()), |v| format!("{v}")),
        f_nm: p.f_nm.constant().map_or_else(|| format!("{} signal", p.f_nm.cell()), |v| format!("{v} N·m")),
        onset_s: p.onset_s,
        rate_hz: p.rate_hz,
        source: Box::new(source),
    };
    let cfg = base
        .edit(|f| {
            f.plant.fault = vec![FaultSection {
                joint: p.joint,
                onset_s: p.onset_s,
                until_s: None,
                rho: p.rho.signal(),
                f_nm: p.f_nm.signal(),
            }];
            f.rig.rate_hz = p.rate_hz;
            if let Some(c) = f.controller.as_mut() {
                c.guard = p.guard;
            }
        })
        .map_err(fail)?;
    // A fault at or after the end leaves no cycle to judge: it would read as within tolerance.
    let end_s = cfg.rig().duration_s;
    if p.onset_s >= end_s {
        let why = format!("an onset before the run's end (duration_s = {end_s})");
        return Err(fail(cfg.checker().invalid("plant.fault[0].onset_s", p.onset_s, why)));
    }
    Controller::from_config(&cfg).map_err(fail)?;
    Ok(cfg)
}

/// A checked sweep: its points, their configs, the laws.
#[derive(Debug)]
pub struct Sweep {
    pub points: Vec<Point>,
    configs: Vec<RigConfig>,
    pub laws: Vec<ControlChoice>,
    pub thresholds: Thresholds,
}

impl Sweep {
    /// Checks every point before any runs.
    pub fn new(
        base: &RigConfig,
        points: Vec<Point>,
        laws: Vec<ControlChoice>,
        thresholds: Thresholds,
    ) -> Result<Self, PointError> {
        let configs =
            points.iter().enumerate().map(|(i, p)| point_config(base, i, p)).collect::<Result<_, _>>()?;
        Ok(Sweep { points, configs, laws, thresholds })
    }

    /// Runs, one per (point, law), in that order.
    pub fn runs(&self) -> usize {
        self.points.len() * self.laws.len()
    }
}

/// One run's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    pub point: usize,
    pub law: ControlChoice,
    /// The figures, or why the run failed (a failed run counts as lost).
    pub figures: Result<RunFigures, SimError>,
}

impl RunResult {
    pub fn lost(&self, th: Thresholds) -> bool {
        self.figures.as_ref().map_or(true, |f| f.lost(th))
    }
}

/// How a run of the sweep went.
#[derive(Debug)]
pub struct Outcome {
    /// By run index; `None` for the runs a stop left undone.
    pub results: Vec<Option<RunResult>>,
    pub interrupted: bool,
}

/// Runs the sweep on `jobs` threads; `keep_traces` writes each run's `trace.csv` under it;
/// `stop` ends it after the runs in progress; `progress(done)` after each run.
pub fn run(
    sweep: &Sweep,
    jobs: usize,
    keep_traces: Option<&Path>,
    stop: &StopFlag,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Outcome, std::io::Error> {
    let n = sweep.runs();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<RunResult>>> = Mutex::new(vec![None; n]);
    let failed_io: Mutex<Option<std::io::Error>> = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..jobs.clamp(1, n.max(1)) {
            s.spawn(|| loop {
                if stop.is_set() {
                    return;
                }
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= n {
                    return;
                }
                let (point, law) = (i / sweep.laws.len(), sweep.laws[i % sweep.laws.len()]);
                let cfg = &sweep.configs[point];
                let rows = simulate(cfg, law, &[], &mut |_, _| {}, None);
                if let (Some(dir), Ok(rows)) = (keep_traces, &rows) {
                    if let Err(e) = keep_trace(dir, point, law, rows) {
                        failed_io.lock().unwrap_or_else(|p| p.into_inner()).get_or_insert(e);
                        stop.set();
                    }
                }
                let onset = sweep.points[point].onset_s;
                let figures = rows.map(|rows| RunFigures::of(&rows, onset, sweep.thresholds));
                results.lock().unwrap_or_else(|p| p.into_inner())[i] =
                    Some(RunResult { point, law, figures });
                progress(done.fetch_add(1, Ordering::Relaxed) + 1);
            });
        }
    });
    if let Some(e) = failed_io.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e);
    }
    let results = results.into_inner().unwrap_or_else(|p| p.into_inner());
    let interrupted = results.iter().any(Option::is_none);
    Ok(Outcome { results, interrupted })
}

/// `traces/p<point>-<law>/trace.csv`.
pub fn trace_path(dir: &Path, point: usize, law: ControlChoice) -> PathBuf {
    dir.join(format!("p{point:05}-{law}")).join("trace.csv")
}

fn keep_trace(
    dir: &Path,
    point: usize,
    law: ControlChoice,
    rows: &[TraceRow<JOINTS>],
) -> std::io::Result<()> {
    let path = trace_path(dir, point, law);
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent)?;
    }
    write_csv(&path, rows)
}
