//! `ftcctl calibrate`: fault-detection thresholds from fault-free runs of the scenario
//! (`controller_svc::run::calibrate`). Lockstep runs each law once in process (they are
//! deterministic); real time runs `ftcctl up --mode realtime` `--runs` times per law, so the band
//! covers the real rig's jitter and stalls.

use crate::{runtime, usage, Failure, LawChoice};
use clap::Args;
use controller_svc::run::calibrate::{Calibration, PhiTrace, DEFAULT_MARGIN};
use controller_svc::run::run_folder;
use controller_svc::run::sim::simulate;
use ftc_shared::config::control::{ControlChoice, LawName};
use ftc_shared::config::{Mode, RigConfig};
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct CalibrateArgs {
    /// The rig config whose scenario is run with its faults removed.
    #[arg(long)]
    pub config: PathBuf,
    /// Where thresholds.toml, calibration.json, phi_hat.png (and real-time runs) go.
    #[arg(long)]
    pub out: PathBuf,
    /// Real time: runs per law (lockstep runs are deterministic: one per law).
    #[arg(long, default_value_t = 1)]
    pub runs: u32,
    /// lockstep (in process) or realtime (the three processes, `ftcctl up`).
    #[arg(long, value_enum, default_value_t = Mode::Lockstep)]
    pub mode: Mode,
    /// The band lies this share of the envelope's span beyond it, on each side.
    #[arg(long, default_value_t = DEFAULT_MARGIN)]
    pub margin: f64,
    /// One law (default: all three, since the supervisor may run any of them).
    #[arg(long, value_enum)]
    pub controller: Option<LawChoice>,
    /// Run length in seconds (overrides [rig] duration_s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Control rate in Hz (overrides [rig] rate_hz).
    #[arg(long)]
    pub rate: Option<f64>,
}

pub fn run(a: &CalibrateArgs) -> Result<(), Failure> {
    if !(a.margin >= 0.0 && a.margin.is_finite()) || a.runs == 0 {
        return Err(usage(format!("--margin {} and --runs {}: margin ≥ 0, runs ≥ 1", a.margin, a.runs)));
    }
    let laws: Vec<LawName> = match a.controller.map(LawChoice::choice) {
        None | Some(None) => LawName::ALL.to_vec(),
        Some(Some(c)) => {
            vec![c.law().ok_or_else(|| usage("calibrate under the laws, not the supervisor"))?]
        }
    };
    let cfg = RigConfig::load(&a.config).map_err(usage)?;
    let cfg = cfg
        .edit(|f| {
            f.plant.fault.clear();
            f.rig.duration_s = a.duration.unwrap_or(f.rig.duration_s);
            f.rig.rate_hz = a.rate.unwrap_or(f.rig.rate_hz);
            f.rig.mode = a.mode;
        })
        .map_err(usage)?;
    std::fs::create_dir_all(&a.out)
        .map_err(|e| runtime(format!("cannot create {}: {e}", a.out.display())))?;
    eprintln!(
        "ftcctl calibrate: {} without its faults, {:?}, {} Hz for {} s, under {} → {}",
        a.config.display(),
        a.mode,
        cfg.rig().rate_hz,
        cfg.rig().duration_s,
        laws.iter().map(|l| l.as_str()).collect::<Vec<_>>().join(", "),
        a.out.display()
    );
    let traces = match a.mode {
        Mode::Lockstep => lockstep(&cfg, &laws)?,
        Mode::Realtime => realtime(&cfg, &laws, a)?,
    };
    let cal = Calibration::of(&traces, ftc_shared::JOINTS, a.margin);
    write(a, &cal, &traces)
}

/// Each law once, in process, in parallel.
fn lockstep(cfg: &RigConfig, laws: &[LawName]) -> Result<Vec<PhiTrace>, Failure> {
    std::thread::scope(|s| {
        let handles: Vec<_> = laws
            .iter()
            .map(|&law| {
                s.spawn(move || {
                    let rows = simulate(cfg, law, &[], &mut |_, _| {}, None)
                        .map_err(|e| runtime(format!("{law}: {e}")))?;
                    Ok(PhiTrace::of_rows(&format!("lockstep {law}"), &rows))
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|_| Err(runtime("a run panicked")))).collect()
    })
}

/// `runs` real-time runs of each law through the three processes, one after the other.
fn realtime(cfg: &RigConfig, laws: &[LawName], a: &CalibrateArgs) -> Result<Vec<PhiTrace>, Failure> {
    let child_cfg = run_folder::write_config(&a.out, cfg, ControlChoice::from(laws[0])).map_err(runtime)?;
    let exe = std::env::current_exe().map_err(|e| runtime(format!("cannot find ftcctl's own path: {e}")))?;
    let mut traces = Vec::new();
    for law in laws {
        for i in 1..=a.runs {
            let dir = a.out.join("runs").join(format!("{law}-{i}"));
            eprintln!("[{law}] real-time run {i} of {} → {}", a.runs, dir.display());
            let status = std::process::Command::new(&exe)
                .args(["up", "--mode", "realtime", "--quiet", "--no-mcap", "--controller", law.as_str()])
                .arg("--config")
                .arg(&child_cfg)
                .arg("--out")
                .arg(&dir)
                .status()
                .map_err(|e| runtime(format!("cannot run ftcctl up: {e}")))?;
            if !status.success() {
                return Err(runtime(format!("the real-time run {} failed ({status})", dir.display())));
            }
            traces.push(read_run(&dir, &format!("realtime {law} #{i}"))?);
        }
    }
    Ok(traces)
}

fn read_run(dir: &Path, name: &str) -> Result<PhiTrace, Failure> {
    let (_, rows) = controller_svc::recording::trace::read_csv(&dir.join("trace.csv")).map_err(runtime)?;
    Ok(PhiTrace::of_samples(name, &rows))
}

fn write(a: &CalibrateArgs, cal: &Calibration, traces: &[PhiTrace]) -> Result<(), Failure> {
    let put = |name: &str, text: &str| {
        let path = a.out.join(name);
        std::fs::write(&path, text).map_err(|e| runtime(format!("cannot write {}: {e}", path.display())))
    };
    put("thresholds.toml", &cal.toml(&a.config.display().to_string()))?;
    put("calibration.json", &serde_json::to_string_pretty(cal).map_err(runtime)?)?;
    cal.plot(&a.out.join("phi_hat.png"), traces).map_err(runtime)?;
    for (j, e) in cal.envelope.iter().enumerate() {
        println!(
            "joint {}: φ̂ in [{:.3}, {:.3}] → band [{:.3}, {:.3}] rad/s²",
            j + 1,
            e.min,
            e.max,
            cal.fault_lower[j],
            cal.fault_upper[j]
        );
    }
    println!("thresholds: {} (use: --thresholds FILE)", a.out.join("thresholds.toml").display());
    Ok(())
}
