//! A run folder: `trace.csv`, `report.json`, `report.md`, `config.toml` (with a copy of the URDF,
//! so the run can be repeated from its folder) and the plots; for several laws, `comparison.*`.

use crate::recording::trace::{self, TraceRow};
use crate::run::plot;
use crate::run::report::{self, Measured, Report};
use ftc_shared::config::control::ControlChoice;
use ftc_shared::config::{ConfigError, RigConfig};
use serde::Serialize;
use std::path::Path;

/// Writing a run folder failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunFolderError {
    #[error("cannot write {path}: {reason}")]
    Io { path: String, reason: String },
    #[error(transparent)]
    Plot(#[from] plot::PlotError),
    #[error(transparent)]
    Config(#[from] ConfigError),
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> RunFolderError + '_ {
    move |e| RunFolderError::Io { path: path.display().to_string(), reason: e.to_string() }
}

fn write(path: &Path, text: &str) -> Result<(), RunFolderError> {
    std::fs::write(path, text).map_err(io(path))
}

/// Builds the report of a run from its trace; `expected_cycles` is what the run should have had.
pub fn report<const N: usize>(
    cfg: &RigConfig,
    law: ControlChoice,
    mode: &'static str,
    rows: &[TraceRow<N>],
    expected_cycles: u64,
) -> Result<Report, ConfigError> {
    let onset = cfg.faults().first_onset_s();
    let params = cfg.control_params()?;
    let (drive, fault_detection, telemetry) = report::summaries(rows, expected_cycles);
    Ok(Report {
        schema: report::SCHEMA,
        controller: law,
        mode,
        config: cfg.path().display().to_string(),
        rate_hz: cfg.file().rig.rate_hz,
        duration_s: cfg.file().rig.duration_s,
        cycles: rows.len() as u64,
        guard: params.guard,
        velocity: params.velocity,
        fault_onset_s: onset,
        tracking: report::tracking(rows, onset),
        drive,
        fault_detection,
        telemetry,
        switches: report::switches(rows, cfg.file().rig.rate_hz, params.blend_cycles),
        supervisor: report::SupervisorSummary::of(rows),
        deadline: None,
        link: None,
    })
}

/// Writes one run into `dir` and returns its report.
pub fn write_run<const N: usize>(
    dir: &Path,
    cfg: &RigConfig,
    law: ControlChoice,
    mode: &'static str,
    rows: &[TraceRow<N>],
    expected_cycles: u64,
    measured: Measured,
) -> Result<Report, RunFolderError> {
    write_config(dir, cfg, law)?;
    let trace_path = dir.join("trace.csv");
    trace::write_csv(&trace_path, rows).map_err(io(&trace_path))?;
    let mut rep = report(cfg, law, mode, rows, expected_cycles)?;
    if let Some(d) = &measured.deadline {
        plot::latency_histogram(&dir.join("latency_histogram.png"), d)?;
    }
    (rep.deadline, rep.link) = (measured.deadline, measured.link);
    let json = serde_json::to_string_pretty(&rep)
        .map_err(|e| RunFolderError::Io { path: "report.json".into(), reason: e.to_string() })?;
    write(&dir.join("report.json"), &json)?;
    write(&dir.join("report.md"), &report::markdown(&rep))?;
    if !rows.is_empty() {
        plot::run_plots(dir, law, rows)?;
    }
    Ok(rep)
}

/// Writes a lockstep run simulated in process (`ftcctl sim`, a twin): no rig measured it.
pub fn write_simulated<const N: usize>(
    dir: &Path,
    cfg: &RigConfig,
    law: ControlChoice,
    rows: &[TraceRow<N>],
) -> Result<Report, RunFolderError> {
    write_run(dir, cfg, law, "lockstep-in-process", rows, rows.len() as u64, Measured::default())
}

/// Creates `dir` and writes the resolved config (with `law` active) and a copy of the URDF into
/// it; returns the config's path. The run can be repeated from its folder.
pub fn write_config(
    dir: &Path,
    cfg: &RigConfig,
    law: ControlChoice,
) -> Result<std::path::PathBuf, RunFolderError> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let urdf_name = cfg.urdf_path().file_name().map(|n| n.to_owned()).unwrap_or_else(|| "robot.urdf".into());
    let urdf_copy = dir.join(&urdf_name);
    // Re-running from the folder copies the URDF onto itself: skip that.
    if std::fs::canonicalize(cfg.urdf_path()).ok() != std::fs::canonicalize(&urdf_copy).ok() {
        std::fs::copy(cfg.urdf_path(), &urdf_copy).map_err(io(&urdf_copy))?;
    }
    let resolved = cfg.edit(|f| {
        if let Some(c) = f.controller.as_mut() {
            c.active = law;
        }
    })?;
    let path = dir.join("config.toml");
    write(&path, &resolved.to_toml(Path::new(&urdf_name))?)?;
    Ok(path)
}

/// One law's line in the comparison.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LawFigures {
    pub controller: ControlChoice,
    pub max_abs_error_before_fault_rad: Vec<f64>,
    pub max_abs_error_after_fault_rad: Vec<f64>,
    pub rms_error_after_fault_rad: Vec<f64>,
    /// The largest |e| over joints after the fault (the paper's "picking").
    pub post_fault_peak_rad: f64,
    pub max_abs_torque_nm: Vec<f64>,
    pub max_sync_spread_rad: f64,
}

/// `comparison.json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comparison {
    pub schema: u32,
    pub config: String,
    pub rate_hz: f64,
    pub laws: Vec<LawFigures>,
    /// Laws ordered by post-fault peak, smallest first.
    pub ranking_post_fault_peak: Vec<ControlChoice>,
}

impl LawFigures {
    pub fn of(rep: &Report) -> Self {
        let phase = |name: &str| rep.tracking.phases.iter().find(|p| p.name == name);
        let before = phase("before_fault").map(|p| p.max_abs_error_rad.clone()).unwrap_or_default();
        let after = phase("after_fault");
        let after_max = after.map(|p| p.max_abs_error_rad.clone()).unwrap_or_default();
        LawFigures {
            controller: rep.controller,
            max_abs_error_before_fault_rad: before,
            post_fault_peak_rad: after_max.iter().copied().fold(0.0, f64::max),
            max_abs_error_after_fault_rad: after_max,
            rms_error_after_fault_rad: after.map(|p| p.rms_error_rad.clone()).unwrap_or_default(),
            max_abs_torque_nm: rep.tracking.max_abs_torque_nm.clone(),
            max_sync_spread_rad: rep.tracking.max_sync_spread_rad,
        }
    }
}

/// Writes `comparison.json`, `comparison.md` and the overlaid plots into `dir`.
pub fn write_comparison<const N: usize>(
    dir: &Path,
    cfg: &RigConfig,
    runs: &[(Report, Vec<TraceRow<N>>)],
) -> Result<Comparison, RunFolderError> {
    let laws: Vec<LawFigures> = runs.iter().map(|(r, _)| LawFigures::of(r)).collect();
    let mut ranking: Vec<&LawFigures> = laws.iter().collect();
    ranking.sort_by(|a, b| a.post_fault_peak_rad.total_cmp(&b.post_fault_peak_rad));
    let cmp = Comparison {
        schema: report::SCHEMA,
        config: cfg.path().display().to_string(),
        rate_hz: cfg.file().rig.rate_hz,
        ranking_post_fault_peak: ranking.iter().map(|l| l.controller).collect(),
        laws,
    };
    let json = serde_json::to_string_pretty(&cmp)
        .map_err(|e| RunFolderError::Io { path: "comparison.json".into(), reason: e.to_string() })?;
    write(&dir.join("comparison.json"), &json)?;
    write(&dir.join("comparison.md"), &comparison_markdown(&cmp))?;
    let views: Vec<(ControlChoice, &[TraceRow<N>])> =
        runs.iter().map(|(r, rows)| (r.controller, rows.as_slice())).collect();
    plot::comparison_plots(dir, &views)?;
    Ok(cmp)
}

fn mrad(v: &[f64]) -> String {
    v.iter().map(|x| format!("{:.3}", x * 1e3)).collect::<Vec<_>>().join(" / ")
}

/// The comparison table, for people.
pub fn comparison_markdown(c: &Comparison) -> String {
    let mut s = format!(
        "# Comparison of laws\n\nConfig `{}` at {} Hz. Per joint 1 / 2 / 3.\n\n",
        c.config, c.rate_hz
    );
    s.push_str("| law | max \\|e\\| before fault (mrad) | max \\|e\\| after fault (mrad) | RMS e after fault (mrad) | post-fault peak (mrad) | max \\|τ\\| (N·m) | sync spread (mrad) |\n");
    s.push_str("|---|---|---|---|---|---|---|\n");
    for l in &c.laws {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {:.3} | {} | {:.3} |\n",
            l.controller,
            mrad(&l.max_abs_error_before_fault_rad),
            mrad(&l.max_abs_error_after_fault_rad),
            mrad(&l.rms_error_after_fault_rad),
            l.post_fault_peak_rad * 1e3,
            l.max_abs_torque_nm.iter().map(|t| format!("{t:.1}")).collect::<Vec<_>>().join(" / "),
            l.max_sync_spread_rad * 1e3
        ));
    }
    let rank: Vec<&str> = c.ranking_post_fault_peak.iter().map(|l| l.as_str()).collect();
    s.push_str(&format!("\nPost-fault peak, smallest first: {}.\n", rank.join(" < ")));
    s.push_str(
        "\n![tracking error](comparison_tracking_error.png)\n![sync spread](comparison_sync_spread.png)\n",
    );
    s
}
