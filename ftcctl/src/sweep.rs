//! `ftcctl sweep`: each law's fault tolerance over ρ, f, joint, onset, rate and guard, on every
//! core (`controller_svc::sweep`). Every refusal — a bad list, ρ reaching 1, a joint out of range,
//! a rate the ESO refuses, a non-empty folder, too many points — exits 2 before any run.

use crate::{usage, Failure, LawChoice};
use clap::Args;
use controller_svc::sweep::figures::Thresholds;
use controller_svc::sweep::spec::{parse_guards, parse_joints, parse_list, Axes, SpecFile};
use controller_svc::sweep::{self, heatmap, output, Sweep};
use ftc_shared::config::RigConfig;
use ftc_shared::platform::stop::StopFlag;
use std::path::PathBuf;
use std::time::Instant;

/// Points a sweep runs without `--yes`.
const MAX_POINTS: usize = 10_000;

#[derive(Args, Debug)]
pub struct SweepArgs {
    /// The rig config whose scenario each point runs, e.g. config/paper-sim.toml.
    #[arg(long)]
    pub config: PathBuf,
    /// The sweep's folder (sweep.csv, sweep.json, sweep.md, the maps).
    #[arg(long)]
    pub out: PathBuf,
    /// The laws: one, the supervisor, or all (the three, and the supervisor when thresholds are set).
    #[arg(long, value_enum, default_value_t = LawChoice::All)]
    pub controller: LawChoice,
    /// Replace the config's [eso] fault_lower / fault_upper with this file's (`ftcctl calibrate`).
    #[arg(long, value_name = "FILE")]
    pub thresholds: Option<PathBuf>,
    /// Runs at once (default: the machine's CPUs).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// A sweep file (TOML; e.g. config/sweeps/paper-joint2.toml); the flags below override its axes.
    #[arg(long)]
    pub spec: Option<PathBuf>,
    /// Faulty joints, 1-based: LIST is `a,b,c` or `start:stop:n` (n values, both ends included).
    #[arg(long, value_name = "LIST", allow_hyphen_values = true)]
    pub joint: Option<String>,
    /// Loss of effectiveness ρ (constant from the onset; ρ < 1).
    #[arg(long, value_name = "LIST", allow_hyphen_values = true)]
    pub rho: Option<String>,
    /// Additive fault f (N·m, constant from the onset), e.g. `-100:100:9`.
    #[arg(long = "f-nm", value_name = "LIST", allow_hyphen_values = true)]
    pub f_nm: Option<String>,
    /// Fault onset (s).
    #[arg(long, value_name = "LIST", allow_hyphen_values = true)]
    pub onset: Option<String>,
    /// Control rate (Hz).
    #[arg(long, value_name = "LIST", allow_hyphen_values = true)]
    pub rate: Option<String>,
    /// Singular-term guards: `power`, `product` or `power,product`.
    #[arg(long, value_name = "LIST")]
    pub guard: Option<String>,
    /// Run length (s) of every point (overrides [rig] duration_s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// |e| within this is within tolerance (rad).
    #[arg(long = "tolerance-rad")]
    pub tolerance_rad: Option<f64>,
    /// |e| beyond this after the onset is a lost arm (rad).
    #[arg(long = "lost-rad")]
    pub lost_rad: Option<f64>,
    /// Keep each run's trace.csv under OUT/traces/.
    #[arg(long)]
    pub keep_traces: bool,
    /// Write into a folder that is not empty.
    #[arg(long)]
    pub force: bool,
    /// Run more than 10 000 points.
    #[arg(long)]
    pub yes: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// The axes of the command line over those of the sweep file.
fn axes(a: &SweepArgs, file: Option<&Axes>) -> Result<Option<Axes>, Failure> {
    let list =
        |axis, t: &Option<String>| t.as_deref().map(|t| parse_list(axis, t)).transpose().map_err(usage);
    let cli = Axes {
        joint: a.joint.as_deref().map(parse_joints).transpose().map_err(usage)?,
        rho: list("rho", &a.rho)?,
        f_nm: list("f-nm", &a.f_nm)?,
        onset_s: list("onset", &a.onset)?,
        rate_hz: list("rate", &a.rate)?,
        guard: a.guard.as_deref().map(parse_guards).transpose().map_err(usage)?,
    };
    if cli == Axes::default() {
        return Ok(file.cloned());
    }
    let f = file.cloned().unwrap_or_default();
    Ok(Some(Axes {
        joint: cli.joint.or(f.joint),
        rho: cli.rho.or(f.rho),
        f_nm: cli.f_nm.or(f.f_nm),
        onset_s: cli.onset_s.or(f.onset_s),
        rate_hz: cli.rate_hz.or(f.rate_hz),
        guard: cli.guard.or(f.guard),
    }))
}

/// Everything checked, nothing run yet.
fn prepare(a: &SweepArgs) -> Result<Sweep, Failure> {
    let thresholds = a.thresholds.as_deref().map(crate::read_thresholds).transpose()?;
    let base = RigConfig::load_edited(&a.config, |f| {
        f.rig.duration_s = a.duration.unwrap_or(f.rig.duration_s);
        crate::put_thresholds(thresholds.as_ref(), f);
    })
    .map_err(usage)?;
    let defaults = sweep::defaults(&base).map_err(usage)?;
    let file = a
        .spec
        .as_deref()
        .map(|p| SpecFile::load(p, &defaults))
        .transpose()
        .map_err(usage)?
        .unwrap_or_default();
    let mut points = match axes(a, file.axes.as_ref())? {
        Some(axes) => axes.points(&defaults).map_err(usage)?,
        None if file.named.is_empty() => Axes::default().points(&defaults).map_err(usage)?,
        None => Vec::new(),
    };
    points.extend(file.named.iter().cloned());
    let thresholds = Thresholds {
        tolerance_rad: a.tolerance_rad.or(file.tolerance_rad).unwrap_or(Thresholds::default().tolerance_rad),
        lost_rad: a.lost_rad.or(file.lost_rad).unwrap_or(Thresholds::default().lost_rad),
    };
    let th = thresholds;
    if !(th.tolerance_rad > 0.0
        && th.tolerance_rad.is_finite()
        && th.lost_rad.is_finite()
        && th.lost_rad > th.tolerance_rad)
    {
        return Err(usage(format!(
            "--tolerance-rad {} and --lost-rad {}: 0 < tolerance < lost, both finite",
            th.tolerance_rad, th.lost_rad
        )));
    }
    if points.len() > MAX_POINTS && !a.yes {
        return Err(usage(format!("{} points: more than {MAX_POINTS}; add --yes to run them", points.len())));
    }
    let non_empty = std::fs::read_dir(&a.out).is_ok_and(|mut d| d.next().is_some());
    if non_empty && !a.force {
        return Err(usage(format!(
            "{} exists and is not empty; add --force to write into it",
            a.out.display()
        )));
    }
    let laws = match a.controller.choice() {
        Some(c) => vec![crate::with_law(&base, c).map(|_| c)?],
        None => {
            let (all, left_out) = crate::all_choices(&base)?;
            if let (Some(note), false) = (left_out, a.quiet) {
                eprintln!("ftcctl sweep: {note}");
            }
            all
        }
    };
    Sweep::new(&base, points, laws, thresholds).map_err(usage)
}

pub fn run(a: &SweepArgs) -> Result<(), Failure> {
    let sweep = prepare(a)?;
    let runtime = |e: &dyn std::fmt::Display| Failure { code: 1, message: format!("sweep: {e}") };
    std::fs::create_dir_all(&a.out)
        .map_err(|e| runtime(&format!("cannot create {}: {e}", a.out.display())))?;
    let stop =
        StopFlag::install().map_err(|e| runtime(&format!("cannot install the signal handlers: {e}")))?;
    let jobs = a.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1);
    let n = sweep.runs();
    let bar = if a.quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(n as u64) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} runs · {per_sec} · ETA {eta} ")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    if !a.quiet {
        eprintln!(
            "ftcctl sweep: {} points × {} laws = {n} runs on {jobs} jobs → {}",
            sweep.points.len(),
            sweep.laws.len(),
            a.out.display()
        );
    }
    let t0 = Instant::now();
    let traces = a.keep_traces.then(|| a.out.join("traces"));
    let outcome = sweep::run(&sweep, jobs, traces.as_deref(), &stop, &|done| bar.set_position(done as u64))
        .map_err(|e| runtime(&e))?;
    bar.finish_and_clear();
    let wall = t0.elapsed().as_secs_f64();
    output::write_csv(&a.out, &sweep, &outcome).map_err(|e| runtime(&e))?;
    output::write_json(&a.out, &sweep, &outcome).map_err(|e| runtime(&e))?;
    let plots = heatmap::draw_all(&a.out, &sweep, &outcome).map_err(|e| runtime(&e))?;
    output::write_markdown(&a.out, &sweep, &outcome, &plots).map_err(|e| runtime(&e))?;
    let finished = outcome.results.iter().flatten().count();
    println!(
        "{finished} of {n} runs in {wall:.1} s ({:.1} runs/s on {jobs} jobs) → {}",
        finished as f64 / wall.max(1e-9),
        a.out.join("sweep.md").display()
    );
    if outcome.interrupted {
        return Err(Failure {
            code: 130,
            message: format!(
                "interrupted: {finished} of {n} runs finished and written to {}",
                a.out.display()
            ),
        });
    }
    Ok(())
}
