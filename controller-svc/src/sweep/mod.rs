//! `ftcctl sweep`: each law's fault tolerance over fault size, joint, onset, rate and guard. Each
//! point is the config's scenario with its `[[plant.fault]]` replaced by one fault (ρ, f) on one
//! joint from the onset, run by `sim::simulate` — the code of `ftcctl sim`, so a point repeated
//! with `sim` gives the same trace bit for bit. Runs go to worker threads one at a time from a
//! shared counter and their results are kept by index, so the output does not depend on `--jobs`.

pub mod figures;
pub mod heatmap;
pub mod output;
pub mod shard;
pub mod spec;

use crate::control::controller::Controller;
use crate::recording::trace::{write_csv, TraceRow};
use crate::run::sim::simulate;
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

/// Why a run failed, in the words of `sim`'s error (kept as text: a shard's failed runs reach
/// `sweep merge` from another machine).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct RunFailed(pub String);

/// One run's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    pub point: usize,
    pub law: ControlChoice,
    /// The figures, or why the run failed (a failed run counts as lost).
    pub figures: Result<RunFigures, RunFailed>,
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

/// How a sweep's runs are carried out.
pub struct Runner<'a> {
    /// Runs at once.
    pub jobs: usize,
    /// Write each run's `trace.csv` under this folder.
    pub keep_traces: Option<&'a Path>,
    /// Ends the sweep after the runs in progress.
    pub stop: &'a StopFlag,
    /// Called after each run with the number done.
    pub progress: &'a (dyn Fn(usize) + Sync),
    /// Called with each finished run by the worker that ran it (a shard's journal); an error
    /// stops the sweep and is returned.
    pub finished: &'a (dyn Fn(usize, &RunResult) -> std::io::Result<()> + Sync),
}

impl std::fmt::Debug for Runner<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Runner").field("jobs", &self.jobs).field("keep_traces", &self.keep_traces).finish()
    }
}

/// Runs every run of the sweep.
pub fn run(sweep: &Sweep, runner: &Runner) -> Result<Outcome, std::io::Error> {
    let all: Vec<usize> = (0..sweep.runs()).collect();
    run_some(sweep, &all, vec![None; sweep.runs()], runner)
}

/// Runs the runs `todo` (indices in run order) that `prior` has no result for; `prior` holds a
/// result or `None` for every run. `interrupted` says whether some run of `todo` is left undone.
pub fn run_some(
    sweep: &Sweep,
    todo: &[usize],
    prior: Vec<Option<RunResult>>,
    runner: &Runner,
) -> Result<Outcome, std::io::Error> {
    let todo: Vec<usize> =
        todo.iter().copied().filter(|&i| prior.get(i).is_some_and(Option::is_none)).collect();
    let done = AtomicUsize::new(prior.iter().flatten().count());
    let next = AtomicUsize::new(0);
    let results = Mutex::new(prior);
    let failed_io: Mutex<Option<std::io::Error>> = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..runner.jobs.clamp(1, todo.len().max(1)) {
            s.spawn(|| loop {
                let Some(&i) = todo.get(next.fetch_add(1, Ordering::Relaxed)) else { return };
                if runner.stop.is_set() {
                    return;
                }
                let result =
                    run_one(sweep, i, runner.keep_traces).and_then(|r| (runner.finished)(i, &r).map(|()| r));
                match result {
                    Ok(r) => results.lock().unwrap_or_else(|p| p.into_inner())[i] = Some(r),
                    Err(e) => {
                        failed_io.lock().unwrap_or_else(|p| p.into_inner()).get_or_insert(e);
                        runner.stop.set();
                        return;
                    }
                }
                (runner.progress)(done.fetch_add(1, Ordering::Relaxed) + 1);
            });
        }
    });
    if let Some(e) = failed_io.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e);
    }
    let results = results.into_inner().unwrap_or_else(|p| p.into_inner());
    let interrupted = todo.iter().any(|&i| results[i].is_none());
    Ok(Outcome { results, interrupted })
}

/// Run `i`: point `i / laws`, law `i % laws`.
fn run_one(sweep: &Sweep, i: usize, keep_traces: Option<&Path>) -> std::io::Result<RunResult> {
    let (point, law) = (i / sweep.laws.len(), sweep.laws[i % sweep.laws.len()]);
    let rows = simulate(&sweep.configs[point], law, &[], &mut |_, _| {}, None);
    if let (Some(dir), Ok(rows)) = (keep_traces, &rows) {
        keep_trace(dir, point, law, rows)?;
    }
    let onset = sweep.points[point].onset_s;
    let figures =
        rows.map(|rows| RunFigures::of(&rows, onset, sweep.thresholds)).map_err(|e| RunFailed(e.to_string()));
    Ok(RunResult { point, law, figures })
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
