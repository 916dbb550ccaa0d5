//! `ftcctl`: the operator's tool of an ftc rig. `ftcctl sim` runs the plant and the controller in
//! one process, lockstep, and writes a run folder (trace, reports, plots).

use clap::{Args, Parser, Subcommand};
use controller_svc::controller::Controller;
use controller_svc::report::Report;
use controller_svc::run_folder::{self, LawFigures};
use controller_svc::sim::simulate;
use controller_svc::trace::TraceRow;
use ftc_shared::config::{ConfigError, RigConfig};
use ftc_shared::control_config::{Guard, LawName, VelocitySource};
use ftc_shared::JOINTS;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(name = "ftcctl", version, about = "Operator tool of an ftc fault-tolerant joint-control rig")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Plant and controller in one process, lockstep, through the same drive emulation as the
    /// bridge; writes trace.csv, report.json, report.md, config.toml and plots.
    Sim(SimArgs),
}

#[derive(Args, Debug)]
struct SimArgs {
    /// The rig config (TOML), e.g. config/paper-sim.toml.
    #[arg(long)]
    config: PathBuf,
    /// The law: baseline, s-tsmc1, s-tsmc2, or `all` (each into OUT/<law>/, plus a comparison).
    /// Default: the config's [controller] active.
    #[arg(long)]
    controller: Option<String>,
    /// Control rate in Hz (overrides [rig] rate_hz).
    #[arg(long)]
    rate: Option<f64>,
    /// Run length in seconds (overrides [rig] duration_s).
    #[arg(long)]
    duration: Option<f64>,
    /// Singular-term guard (overrides [controller] guard).
    #[arg(long, value_parser = ["power", "product"])]
    guard: Option<String>,
    /// Velocity for ė (overrides [controller] velocity).
    #[arg(long, value_parser = ["encoder", "eso"])]
    velocity: Option<String>,
    /// Run folder. Default: runs/<config>-<controller>-<UTC time>.
    #[arg(long)]
    out: Option<PathBuf>,
    /// No progress lines.
    #[arg(long)]
    quiet: bool,
}

/// A failure, and the exit code it deserves.
struct Failure {
    code: u8,
    message: String,
}

fn usage(message: impl ToString) -> Failure {
    Failure { code: 2, message: message.to_string() }
}

fn runtime(message: impl ToString) -> Failure {
    Failure { code: 1, message: message.to_string() }
}

fn load(args: &SimArgs) -> Result<RigConfig, Failure> {
    let mut cfg = RigConfig::load(&args.config).map_err(usage)?;
    if let Some(r) = args.rate {
        cfg.file.rig.rate_hz = r;
    }
    if let Some(d) = args.duration {
        cfg.file.rig.duration_s = d;
    }
    if let Some(ctl) = cfg.file.controller.as_mut() {
        match args.guard.as_deref() {
            Some("product") => ctl.guard = Guard::Product,
            Some(_) => ctl.guard = Guard::Power,
            None => {}
        }
        match args.velocity.as_deref() {
            Some("eso") => ctl.velocity = VelocitySource::Eso,
            Some(_) => ctl.velocity = VelocitySource::Encoder,
            None => {}
        }
    }
    let overridden = |e: ConfigError| usage(format!("{e} (after the command-line overrides)"));
    cfg.validate().map_err(overridden)?;
    // The checks that need the controller's math: the ESO's discretisation, a singular T.
    Controller::<JOINTS>::from_config(&cfg).map_err(overridden)?;
    Ok(cfg)
}

fn utc_stamp() -> String {
    let t = humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string();
    t.replace(['-', ':'], "").trim_end_matches('Z').to_owned()
}

fn summary_line(f: &LawFigures) -> String {
    let mrad = |v: &[f64]| v.iter().map(|x| format!("{:.3}", x * 1e3)).collect::<Vec<_>>().join("/");
    format!(
        "{:<9} max|e| before fault {} mrad · after {} mrad · RMS after {} mrad · max|τ| {} N·m · sync spread {:.3} mrad",
        f.controller.as_str(),
        mrad(&f.max_abs_error_before_fault_rad),
        mrad(&f.max_abs_error_after_fault_rad),
        mrad(&f.rms_error_after_fault_rad),
        f.max_abs_torque_nm.iter().map(|t| format!("{t:.0}")).collect::<Vec<_>>().join("/"),
        f.max_sync_spread_rad * 1e3
    )
}

fn run_one(
    cfg: &RigConfig,
    law: LawName,
    dir: &Path,
    quiet: bool,
) -> Result<(Report, Vec<TraceRow<JOINTS>>), Failure> {
    let mut last_pct = 0;
    let mut progress = |k: u64, n: u64| {
        let pct = k * 100 / n.max(1);
        if !quiet && pct >= last_pct + 25 {
            last_pct = pct - pct % 25;
            eprintln!(
                "[{law}] {pct:>3}% (t = {:.1} s of {:.1} s)",
                k as f64 * cfg.period_s(),
                cfg.file.rig.duration_s
            );
        }
    };
    let rows = simulate::<JOINTS>(cfg, law, &mut progress).map_err(|e| runtime(format!("{law}: {e}")))?;
    let rep = run_folder::write_run(dir, cfg, law, "lockstep-in-process", &rows).map_err(runtime)?;
    Ok((rep, rows))
}

fn sim(args: &SimArgs) -> Result<(), Failure> {
    let cfg = load(args)?;
    let which = args.controller.as_deref();
    let laws: Vec<LawName> = match which {
        Some("all") => LawName::ALL.to_vec(),
        Some(name) => vec![name.parse::<LawName>().map_err(|e| usage(format!("{e}, or all")))?],
        None => vec![cfg.control_params::<JOINTS>().map_err(usage)?.active],
    };
    let stem = args.config.file_stem().and_then(|s| s.to_str()).unwrap_or("run");
    let label = if laws.len() > 1 { "all".to_owned() } else { laws[0].to_string() };
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("{stem}-{label}-{}", utc_stamp())));
    if !args.quiet {
        eprintln!(
            "ftcctl sim: {} at {} Hz for {} s → {}",
            label,
            cfg.file.rig.rate_hz,
            cfg.file.rig.duration_s,
            out.display()
        );
    }
    let results: Vec<Result<(Report, Vec<TraceRow<JOINTS>>), Failure>> = if laws.len() == 1 {
        vec![run_one(&cfg, laws[0], &out, args.quiet)]
    } else {
        std::thread::scope(|s| {
            let handles: Vec<_> = laws
                .iter()
                .map(|&law| {
                    let (cfg, dir) = (&cfg, out.join(law.as_str()));
                    s.spawn(move || run_one(cfg, law, &dir, args.quiet))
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Sim(args) => sim(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("ftcctl: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}
