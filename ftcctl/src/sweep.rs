//! `ftcctl sweep`: each law's fault tolerance over ρ, f, joint, onset, rate and guard, on every
//! core (`controller_svc::sweep`). Every refusal — a bad list, ρ reaching 1, a joint out of range,
//! a rate the ESO refuses, a non-empty folder, too many points — exits 2 before any run.

use crate::{usage, Failure, LawChoice};
use clap::{Args, Parser, Subcommand, ValueEnum};
use controller_svc::sweep::figures::Thresholds;
use controller_svc::sweep::shard::{self, Journal, Manifest, MergeError, ShardId};
use controller_svc::sweep::spec::{parse_guards, parse_joints, parse_list, Axes, SpecFile};
use controller_svc::sweep::{self, heatmap, output, Outcome, Runner, Sweep};
use ftc_shared::config::RigConfig;
use ftc_shared::platform::stop::StopFlag;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Points a sweep runs without `--yes`.
const MAX_POINTS: usize = 10_000;

#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SweepArgs {
    #[command(subcommand)]
    pub command: Option<SweepCommand>,
    #[command(flatten)]
    pub spec: SpecArgs,
    /// The sweep's folder (sweep.csv, sweep.json, sweep.md, the maps), or with --shard the shard's.
    #[arg(long, required = true)]
    pub out: Option<PathBuf>,
    /// Runs at once (default: the machine's CPUs).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Run shard I of N only: the points p with p mod N = I − 1, every law of each (1 ≤ I ≤ N).
    /// OUT gets shard.json, runs.jsonl and shard.csv; `ftcctl sweep merge` joins the N folders.
    /// A shard that finds its complete output in OUT skips; a partial one does what is missing.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<ShardId>,
    /// Keep each run's trace.csv under OUT/traces/.
    #[arg(long)]
    pub keep_traces: bool,
    /// Write into a folder that is not empty (with --shard: replace another shard's output).
    #[arg(long)]
    pub force: bool,
    /// Run more than 10 000 points.
    #[arg(long)]
    pub yes: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Subcommand, Debug)]
pub enum SweepCommand {
    /// Join the N shard folders of one sweep (`--shard I/N`) into the files of the one-machine run,
    /// byte for byte. A shard missing, given twice, of another sweep or build exits 2 naming it.
    Merge(MergeArgs),
}

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// The shard folders, in any order.
    #[arg(required = true, value_name = "SHARD_DIR")]
    pub dirs: Vec<PathBuf>,
    /// The merged sweep's folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Write into a folder that is not empty.
    #[arg(long)]
    pub force: bool,
    /// No summary on stderr.
    #[arg(long)]
    pub quiet: bool,
}

/// What decides a sweep's points and numbers; a shard's manifest keeps them for `sweep merge`.
#[derive(Args, Debug, Clone)]
pub struct SpecArgs {
    /// The rig config whose scenario each point runs, e.g. config/paper-sim.toml.
    #[arg(long, required = true)]
    pub config: Option<PathBuf>,
    /// The laws: one, the supervisor, or all (the three, and the supervisor when thresholds are set).
    #[arg(long, value_enum, default_value_t = LawChoice::All)]
    pub controller: LawChoice,
    /// Replace the config's [eso] fault_lower / fault_upper with this file's (`ftcctl calibrate`).
    #[arg(long, value_name = "FILE")]
    pub thresholds: Option<PathBuf>,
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
}

/// The spec's arguments alone, as a shard's manifest keeps them.
#[derive(Parser, Debug)]
#[command(no_binary_name = true)]
struct Respec {
    #[command(flatten)]
    spec: SpecArgs,
}

impl SpecArgs {
    fn config(&self) -> Result<&Path, Failure> {
        self.config.as_deref().ok_or_else(|| usage("--config FILE is needed"))
    }

    /// The arguments again, paths made canonical, numbers in their shortest round-trip form.
    fn to_args(&self) -> Result<Vec<String>, Failure> {
        let abs = |p: &Path| {
            std::fs::canonicalize(p)
                .map(|p| p.display().to_string())
                .map_err(|e| usage(format!("{}: {e}", p.display())))
        };
        let mut args = vec!["--config".to_owned(), abs(self.config()?)?];
        let law = self.controller.to_possible_value().map(|v| v.get_name().to_owned());
        args.extend(["--controller".to_owned(), law.unwrap_or_default()]);
        for (flag, path) in [("--thresholds", &self.thresholds), ("--spec", &self.spec)] {
            if let Some(p) = path {
                args.extend([flag.to_owned(), abs(p)?]);
            }
        }
        let lists = [
            ("--joint", &self.joint),
            ("--rho", &self.rho),
            ("--f-nm", &self.f_nm),
            ("--onset", &self.onset),
            ("--rate", &self.rate),
            ("--guard", &self.guard),
        ];
        for (flag, v) in lists {
            if let Some(v) = v {
                args.extend([flag.to_owned(), v.clone()]);
            }
        }
        let numbers = [
            ("--duration", self.duration),
            ("--tolerance-rad", self.tolerance_rad),
            ("--lost-rad", self.lost_rad),
        ];
        for (flag, v) in numbers {
            if let Some(v) = v {
                args.extend([flag.to_owned(), format!("{v:?}")]);
            }
        }
        Ok(args)
    }
}

/// The axes of the command line over those of the sweep file.
fn axes(a: &SpecArgs, file: Option<&Axes>) -> Result<Option<Axes>, Failure> {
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
fn prepare(a: &SpecArgs, quiet: bool, yes: bool) -> Result<Sweep, Failure> {
    let thresholds = a.thresholds.as_deref().map(crate::read_thresholds).transpose()?;
    let base = RigConfig::load_edited(a.config()?, |f| {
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
    if points.len() > MAX_POINTS && !yes {
        return Err(usage(format!("{} points: more than {MAX_POINTS}; add --yes to run them", points.len())));
    }
    let laws = match a.controller.choice() {
        Some(c) => vec![crate::with_law(&base, c).map(|_| c)?],
        None => {
            let (all, left_out) = crate::all_choices(&base)?;
            if let (Some(note), false) = (left_out, quiet) {
                eprintln!("ftcctl sweep: {note}");
            }
            all
        }
    };
    Sweep::new(&base, points, laws, thresholds).map_err(usage)
}

fn runtime(e: &dyn std::fmt::Display) -> Failure {
    Failure { code: 1, message: format!("sweep: {e}") }
}

/// Refuses a folder that holds something, unless `force`.
fn check_empty(out: &Path, force: bool) -> Result<(), Failure> {
    let non_empty = std::fs::read_dir(out).is_ok_and(|mut d| d.next().is_some());
    if non_empty && !force {
        return Err(usage(format!(
            "{} exists and is not empty; add --force to write into it",
            out.display()
        )));
    }
    Ok(())
}

pub fn run(a: &SweepArgs) -> Result<(), Failure> {
    if let Some(SweepCommand::Merge(m)) = &a.command {
        return merge(m);
    }
    let out = a.out.as_deref().ok_or_else(|| usage("--out DIR is needed"))?;
    let sweep = prepare(&a.spec, a.quiet, a.yes)?;
    match a.shard {
        Some(id) => run_shard(a, out, &sweep, id),
        None => {
            check_empty(out, a.force)?;
            std::fs::create_dir_all(out)
                .map_err(|e| runtime(&format!("cannot create {}: {e}", out.display())))?;
            let all: Vec<usize> = (0..sweep.runs()).collect();
            let (outcome, wall, jobs) =
                execute(a, out, &sweep, &all, vec![None; sweep.runs()], &|_, _| Ok(()))?;
            write_all(out, &sweep, &outcome)?;
            finish(&outcome, all.len(), wall, jobs, &out.join("sweep.md"))
        }
    }
}

/// Runs `todo` with a progress bar; returns the outcome, the wall time and the jobs.
fn execute(
    a: &SweepArgs,
    out: &Path,
    sweep: &Sweep,
    todo: &[usize],
    prior: Vec<Option<sweep::RunResult>>,
    finished: &(dyn Fn(usize, &sweep::RunResult) -> std::io::Result<()> + Sync),
) -> Result<(Outcome, f64, usize), Failure> {
    let stop =
        StopFlag::install().map_err(|e| runtime(&format!("cannot install the signal handlers: {e}")))?;
    let jobs = a.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1);
    let left = todo.iter().filter(|&&i| prior[i].is_none()).count();
    let bar = if a.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(todo.len() as u64)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} runs · {per_sec} · ETA {eta} ")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_position((todo.len() - left) as u64);
    if !a.quiet {
        let shard =
            a.shard.map_or(String::new(), |s| format!(", shard {s}: {} runs, {left} to do", todo.len()));
        eprintln!(
            "ftcctl sweep: {} points × {} laws = {} runs{shard} on {jobs} jobs → {}",
            sweep.points.len(),
            sweep.laws.len(),
            sweep.runs(),
            out.display()
        );
    }
    let t0 = Instant::now();
    let traces = a.keep_traces.then(|| out.join("traces"));
    let before = todo.len() - left;
    let progress = |done: usize| bar.set_position((before + done) as u64);
    let runner = Runner { jobs, keep_traces: traces.as_deref(), stop: &stop, progress: &progress, finished };
    let outcome = sweep::run_some(sweep, todo, prior, &runner).map_err(|e| runtime(&e))?;
    bar.finish_and_clear();
    Ok((outcome, t0.elapsed().as_secs_f64(), jobs))
}

/// The one-machine run's files: sweep.csv, sweep.json, the maps, sweep.md.
fn write_all(out: &Path, sweep: &Sweep, outcome: &Outcome) -> Result<(), Failure> {
    output::write_csv(out, sweep, outcome).map_err(|e| runtime(&e))?;
    output::write_json(out, sweep, outcome).map_err(|e| runtime(&e))?;
    let plots = heatmap::draw_all(out, sweep, outcome).map_err(|e| runtime(&e))?;
    output::write_markdown(out, sweep, outcome, &plots).map_err(|e| runtime(&e))
}

/// The closing line, and exit 130 when a stop left runs undone.
fn finish(o: &Outcome, todo: usize, wall: f64, jobs: usize, summary: &Path) -> Result<(), Failure> {
    let finished = o.results.iter().flatten().count();
    println!(
        "{finished} of {todo} runs in {wall:.1} s ({:.1} runs/s on {jobs} jobs) → {}",
        finished as f64 / wall.max(1e-9),
        summary.display()
    );
    if o.interrupted {
        return Err(Failure {
            code: 130,
            message: format!(
                "interrupted: {finished} of {todo} runs finished and written to {}",
                summary.display()
            ),
        });
    }
    Ok(())
}

/// `--shard I/N`: its runs into OUT's journal, then its rows and a complete manifest.
fn run_shard(a: &SweepArgs, out: &Path, sweep: &Sweep, id: ShardId) -> Result<(), Failure> {
    let hash = shard::spec_hash(sweep).map_err(|e| runtime(&e))?;
    let build =
        shard::build_id().map_err(|e| runtime(&format!("cannot read this ftcctl's executable: {e}")))?;
    let manifest = Manifest::new(sweep, id, hash, build, a.spec.to_args()?);
    match Manifest::read(out) {
        Ok(old) if old.same_work(&manifest) => {}
        Ok(_) if a.force => {
            for f in [shard::MANIFEST, shard::JOURNAL, shard::ROWS] {
                let _ = std::fs::remove_file(out.join(f));
            }
        }
        Ok(old) => {
            return Err(usage(format!(
            "{} holds shard {} of another sweep or build (spec {:.12}…, build {}); add --force to replace it",
            out.display(),
            old.id(),
            old.spec_hash,
            old.build
        )))
        }
        Err(_) => check_empty(out, a.force)?,
    }
    let io = |e: std::io::Error| runtime(&format!("{}: {e}", out.display()));
    std::fs::create_dir_all(out).map_err(io)?;
    let (journal, prior) = Journal::open(out, sweep, id).map_err(io)?;
    let todo = id.runs(sweep);
    if todo.iter().all(|&i| prior[i].is_some()) && Manifest::read(out).is_ok_and(|m| m.complete) {
        println!("shard {id} is complete in {} from an earlier attempt; nothing to run", out.display());
        return Ok(());
    }
    manifest.write(out).map_err(io)?;
    let earlier = prior.iter().flatten().count();
    if earlier > 0 {
        println!("shard {id}: {earlier} of its {} runs from an earlier attempt", todo.len());
    }
    let (outcome, wall, jobs) = execute(a, out, sweep, &todo, prior, &|i, r| journal.append(i, r))?;
    output::write_rows(&out.join(shard::ROWS), sweep, &outcome).map_err(io)?;
    if !outcome.interrupted {
        Manifest { complete: true, ..manifest }.write(out).map_err(io)?;
    }
    finish(&outcome, todo.len(), wall, jobs, &out.join(shard::ROWS))
}

/// `sweep merge`: the set checked, the sweep rebuilt from its arguments, the files written.
fn merge(m: &MergeArgs) -> Result<(), Failure> {
    let t0 = Instant::now();
    let set = m
        .dirs
        .iter()
        .map(|d| shard::read_complete(d, None).map(|man| (d.clone(), man)))
        .collect::<Result<Vec<_>, _>>()
        .map_err(usage)?;
    shard::check_set(&set).map_err(usage)?;
    let first = &set[0].1;
    let mine =
        shard::build_id().map_err(|e| runtime(&format!("cannot read this ftcctl's executable: {e}")))?;
    if first.build != mine {
        return Err(usage(MergeError::ThisBuild { theirs: first.build.clone(), mine }));
    }
    let spec = Respec::try_parse_from(&first.spec_args)
        .map_err(|e| usage(format!("{}: its spec arguments: {e}", set[0].0.display())))?
        .spec;
    let sweep = prepare(&spec, true, true)?;
    let now = shard::spec_hash(&sweep).map_err(|e| runtime(&e))?;
    if now != first.spec_hash {
        return Err(usage(MergeError::SpecChanged { now, then: first.spec_hash.clone() }));
    }
    let results = shard::gather(&sweep, &set).map_err(usage)?;
    check_empty(&m.out, m.force)?;
    std::fs::create_dir_all(&m.out)
        .map_err(|e| runtime(&format!("cannot create {}: {e}", m.out.display())))?;
    let outcome = Outcome { results, interrupted: false };
    write_all(&m.out, &sweep, &outcome)?;
    if !m.quiet {
        eprintln!(
            "ftcctl sweep merge: {} shards, {} runs in {:.1} s",
            set.len(),
            sweep.runs(),
            t0.elapsed().as_secs_f64()
        );
    }
    println!("{}", m.out.join("sweep.md").display());
    Ok(())
}
