//! `ftcctl sim`: plant and controller in one process.

use crate::{default_out, law, load, runtime, summary_line, usage, Failure, LawChoice, RunArgs};
use clap::Args;
use controller_svc::control::hot_swap::ScriptedSwitch;
use controller_svc::recording::trace::TraceRow;
use controller_svc::recording::{self, McapLog, RunInfo};
use controller_svc::run::report::Report;
use controller_svc::run::run_folder::{self, LawFigures};
use controller_svc::run::sim::simulate;
use ftc_shared::config::control::ControlChoice;
use ftc_shared::config::RigConfig;
use ftc_shared::JOINTS;
use std::path::Path;

#[derive(Args, Debug)]
pub struct SimArgs {
    #[command(flatten)]
    pub run: RunArgs,
}

type Run = (Report, Vec<TraceRow<JOINTS>>);

fn run_one(
    cfg: &RigConfig,
    law: ControlChoice,
    script: &[ScriptedSwitch],
    dir: &Path,
    (quiet, mcap): (bool, bool),
) -> Result<Run, Failure> {
    let mut next_pct = 10;
    let mut progress = |k: u64, n: u64| {
        let pct = k * 100 / n.max(1);
        if !quiet && pct >= next_pct {
            next_pct = pct - pct % 10 + 10;
            eprintln!(
                "[{law}] {pct:>3}% (t = {:.1} s of {:.1} s)",
                k as f64 * cfg.period_s(),
                cfg.file().rig.duration_s
            );
        }
    };
    let mut log = if mcap {
        std::fs::create_dir_all(dir).map_err(|e| runtime(format!("cannot create {}: {e}", dir.display())))?;
        let info = RunInfo::of(cfg, law.as_str(), "lockstep-in-process");
        run_folder::write_config(dir, cfg, law).map_err(runtime)?;
        let mut log = McapLog::create(&dir.join(recording::FILE), &info).map_err(runtime)?;
        log.attach_now(&recording::config_attachments(dir, cfg)).map_err(runtime)?;
        Some(log)
    } else {
        None
    };
    let rows = match simulate(cfg, law, script, &mut progress, log.as_mut()) {
        Ok(rows) => rows,
        Err(e) => {
            if let Some(log) = log {
                log.abandon();
            }
            return Err(runtime(format!("{law}: {e}")));
        }
    };
    let rep = run_folder::write_simulated(dir, cfg, law, &rows).map_err(runtime)?;
    if let Some(log) = log {
        log.finish(&recording::folder_attachments(dir, cfg)).map_err(runtime)?;
    }
    Ok((rep, rows))
}

pub fn run(args: &SimArgs) -> Result<(), Failure> {
    let a = &args.run;
    let cfg = load(a, None, None)?;
    let (laws, left_out) = match a.controller {
        Some(LawChoice::All) => crate::all_choices(&cfg)?,
        choice => (vec![law(&cfg, choice, "")?], None),
    };
    if laws.len() > 1 && !a.switch_at.is_empty() {
        return Err(usage("--switch-at runs one scenario; choose the starting law with --controller"));
    }
    // The choice checked up front: the supervisor without thresholds exits 2 naming the key.
    let first = crate::with_law(&cfg, laws[0])?;
    let script = crate::switch_script(a, &first)?;
    if let (Some(note), false) = (left_out, a.quiet) {
        eprintln!("ftcctl sim: {note}");
    }
    let label = if laws.len() > 1 { "all".to_owned() } else { laws[0].to_string() };
    let out = a.out.clone().unwrap_or_else(|| default_out(a, &label));
    if !a.quiet {
        eprintln!(
            "ftcctl sim: {label} at {} Hz for {} s → {}",
            cfg.file().rig.rate_hz,
            cfg.file().rig.duration_s,
            out.display()
        );
    }
    let results: Vec<Result<Run, Failure>> = if laws.len() == 1 {
        vec![run_one(&cfg, laws[0], &script, &out, (a.quiet, !a.no_mcap))]
    } else {
        std::thread::scope(|s| {
            let handles: Vec<_> = laws
                .iter()
                .map(|&law| {
                    let (cfg, dir) = (&cfg, out.join(law.as_str()));
                    s.spawn(move || run_one(cfg, law, &[], &dir, (a.quiet, !a.no_mcap)))
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|_| Err(runtime("a simulation thread panicked"))))
                .collect()
        })
    };
    let runs = results.into_iter().collect::<Result<Vec<_>, Failure>>()?;
    for (rep, _) in &runs {
        println!("{}", summary_line(&LawFigures::of(rep)));
    }
    if runs.len() > 1 {
        let cmp = run_folder::write_comparison(&out, &cfg, &runs).map_err(runtime)?;
        let rank: Vec<&str> = cmp.ranking_post_fault_peak.iter().map(|l| l.as_str()).collect();
        println!("post-fault peak, smallest first: {}", rank.join(" < "));
        println!("report: {}", out.join("comparison.md").display());
    } else {
        println!("report: {}", out.join("report.md").display());
    }
    Ok(())
}
