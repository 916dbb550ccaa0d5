//! `ftcctl up --mode realtime --twin`: after the real-time run, its lockstep twin — the same
//! config, law and scripted switches, in process (bit for bit what `up` in lockstep gives), with
//! every torque applied the real-time run's measured median delay after its tick — and the
//! comparison of the two (`compare.md`, `compare.json`, `report.json` → `twin`); then the same
//! against the zero-delay twin, the law as the paper simulated it (`twin-0/`).

use crate::{runtime, Failure};
use controller_svc::control::hot_swap::ScriptedSwitch;
use controller_svc::run::compare;
use controller_svc::run::run_folder;
use controller_svc::run::sim::simulate;
use ftc_shared::config::control::ControlChoice;
use ftc_shared::config::{Mode, RigConfig};
use ftc_shared::monitor::stats::DeadlineReport;
use std::path::Path;

/// The twin's delay: the measured median, whole µs, below one period.
pub fn delay_us(cfg: &RigConfig, d: &DeadlineReport) -> u32 {
    let period_us = (1e6 / cfg.file().rig.rate_hz).floor() as u32;
    (d.apply_delay_us.p50.round().max(0.0) as u32).min(period_us.saturating_sub(1))
}

/// Runs the twin into `out/twin` and compares `out` against it (`out/compare.md`); then the
/// zero-delay twin — the law as the paper simulated it, torque at the tick — into `out/twin-0`,
/// compared against `out` there (`out/twin-0/compare.md`).
pub fn run(
    cfg: &RigConfig,
    law: ControlChoice,
    script: &[ScriptedSwitch],
    out: &Path,
    d: &DeadlineReport,
    quiet: bool,
) -> Result<(), Failure> {
    let delay = delay_us(cfg, d);
    if !quiet {
        eprintln!(
            "ftcctl up: the lockstep twin, torque applied {delay} µs after each tick (the measured median)"
        );
    }
    let c = twin(cfg, (law, script), out, delay, "twin")?;
    compare::write(out, &c).map_err(runtime)?;
    print_ratios(&format!("twin ({delay} µs)"), &c);
    println!("twin comparison: {}", out.join("compare.md").display());
    let zero = twin(cfg, (law, script), out, 0, "twin-0")?;
    compare::write(&out.join("twin-0"), &zero).map_err(runtime)?;
    print_ratios("zero-delay twin (the paper's simulation)", &zero);
    add_to_report(out, delay, &c, &zero);
    Ok(())
}

/// The lockstep twin with torque applied `delay` µs after each tick, in `out/<name>`, compared
/// with the real-time run in `out`.
fn twin(
    cfg: &RigConfig,
    (law, script): (ControlChoice, &[ScriptedSwitch]),
    out: &Path,
    delay: u32,
    name: &str,
) -> Result<compare::Comparison, Failure> {
    let twin = cfg
        .edit(|f| {
            f.rig.mode = Mode::Lockstep;
            f.drive.apply_delay_us = delay;
        })
        .map_err(runtime)?;
    let rows =
        simulate(&twin, law, script, &mut |_, _| {}, None).map_err(|e| runtime(format!("twin: {e}")))?;
    let dir = out.join(name);
    run_folder::write_simulated(&dir, &twin, law, &rows).map_err(runtime)?;
    compare::compare(&dir, out).map_err(runtime)
}

fn print_ratios(what: &str, c: &compare::Comparison) {
    for p in &c.phases {
        let w = &p.worst_joint;
        let r = |x: &compare::Pair| x.ratio.map_or("–".to_owned(), |v| format!("{v:.2}"));
        println!(
            "{what} {:<12} median |e| ×{} · median |Δτ| ×{} · max |e| ×{} (real time / lockstep, {} cycles)",
            p.name,
            r(&w.median_abs_e_rad),
            r(&w.median_abs_dtau_nm),
            r(&w.max_abs_e_rad),
            p.cycles
        );
    }
}

/// report.json `twin`: the delay, the folder and the comparison, and the zero-delay twin's.
fn add_to_report(out: &Path, delay_us: u32, c: &compare::Comparison, zero: &compare::Comparison) {
    let path = out.join("report.json");
    let Ok(Ok(mut rep)) =
        std::fs::read_to_string(&path).map(|t| serde_json::from_str::<serde_json::Value>(&t))
    else {
        return;
    };
    rep["twin"] = serde_json::json!({
        "dir": "twin",
        "apply_delay_us": delay_us,
        "comparison": c,
        "zero_delay": { "dir": "twin-0", "comparison": zero },
    });
    if let Ok(text) = serde_json::to_string_pretty(&rep) {
        let _ = std::fs::write(&path, text);
    }
}
