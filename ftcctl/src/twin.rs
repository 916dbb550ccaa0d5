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
    write_comparison(out, &format!("twin ({delay} µs)"), &c)?;
    println!("twin comparison: {}", out.join("compare.md").display());
    let zero = twin(cfg, (law, script), out, 0, "twin-0")?;
    write_comparison(&out.join("twin-0"), "zero-delay twin (the paper's simulation)", &zero)?;
    add_to_report(out, delay, &c, &zero);
    Ok(())
}

/// A twin's comparison with the real-time run, or why there is none. A run whose every cycle
/// carries a flag (a safe stop from its start, say) has nothing to compare and is still a run:
/// its report stands, the twin is written, and the comparison says why it is empty.
type Compared = Result<compare::Comparison, String>;

/// `compare.json` and `compare.md` in `dir`, and the ratios printed; or, with nothing to
/// compare, both files saying why, and a warning.
fn write_comparison(dir: &Path, what: &str, c: &Compared) -> Result<(), Failure> {
    match c {
        Ok(c) => {
            compare::write(dir, c).map_err(runtime)?;
            print_ratios(what, c);
        }
        Err(why) => {
            eprintln!("ftcctl up: {what}: not compared: {why}");
            let json = serde_json::json!({ "compared": false, "why": why });
            let md = format!("# Real time against its lockstep twin\n\nNot compared: {why}.\n");
            std::fs::write(dir.join("compare.json"), format!("{json:#}"))
                .and_then(|()| std::fs::write(dir.join("compare.md"), md))
                .map_err(|e| runtime(format!("{}: {e}", dir.display())))?;
        }
    }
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
) -> Result<Compared, Failure> {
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
    match compare::compare(&dir, out) {
        Ok(c) => Ok(Ok(c)),
        Err(e @ compare::CompareError::NothingInCommon) => {
            Ok(Err(format!("{e}: every cycle of the real-time run carries a flag (report.md says which)")))
        }
        Err(e) => Err(runtime(e)),
    }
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
fn add_to_report(out: &Path, delay_us: u32, c: &Compared, zero: &Compared) {
    let path = out.join("report.json");
    let Ok(Ok(mut rep)) =
        std::fs::read_to_string(&path).map(|t| serde_json::from_str::<serde_json::Value>(&t))
    else {
        return;
    };
    rep["twin"] = serde_json::json!({
        "dir": "twin",
        "apply_delay_us": delay_us,
        "comparison": c.as_ref().ok(),
        "not_compared": c.as_ref().err(),
        "zero_delay": { "dir": "twin-0", "comparison": zero.as_ref().ok(), "not_compared": zero.as_ref().err() },
    });
    if let Ok(text) = serde_json::to_string_pretty(&rep) {
        let _ = std::fs::write(&path, text);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller_svc::recording::trace::CycleFlags;

    /// A 0.2 s lockstep run of the paper's scenario in a scratch folder `name`, as the real-time
    /// run of a twin; `flag_all` flags every cycle, as a run in safe stop from its start.
    fn run(name: &str, flag_all: bool) -> (RigConfig, std::path::PathBuf) {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper-sim.toml");
        let cfg = RigConfig::load_edited(&path, |f| {
            f.rig.duration_s = 0.2;
            f.rig.mode = Mode::Lockstep;
        })
        .unwrap();
        let mut rows = simulate(&cfg, ControlChoice::STsmc2, &[], &mut |_, _| {}, None).unwrap();
        if flag_all {
            rows.iter_mut().for_each(|r| r.flags = CycleFlags(CycleFlags::SAFE_STOP));
        }
        let out = std::env::temp_dir().join(format!("ftcctl-twin-{name}-{}", std::process::id()));
        run_folder::write_simulated(&out, &cfg, ControlChoice::STsmc2, &rows).unwrap();
        (cfg, out)
    }

    #[test]
    fn a_run_with_clean_cycles_is_compared_with_its_twin() {
        let (cfg, out) = run("clean", false);
        let c = twin(&cfg, (ControlChoice::STsmc2, &[]), &out, 0, "twin").unwrap().unwrap();
        assert_eq!(c.cycles_compared, 100, "0.2 s at 500 Hz");
        write_comparison(&out, "twin", &Ok(c)).unwrap();
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("compare.json")).unwrap()).unwrap();
        assert_eq!(json["cycles_compared"], 100);
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn a_run_flagged_throughout_has_its_twin_and_says_why_nothing_was_compared() {
        let (cfg, out) = run("flagged", true);
        let c = twin(&cfg, (ControlChoice::STsmc2, &[]), &out, 0, "twin").unwrap();
        let why = c.clone().unwrap_err();
        assert!(why.contains("no cycle in common"), "{why}");
        assert!(out.join("twin/trace.csv").exists(), "the twin is written all the same");
        write_comparison(&out, "twin", &c).unwrap();
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("compare.json")).unwrap()).unwrap();
        assert_eq!(json["compared"], false);
        assert!(std::fs::read_to_string(out.join("compare.md")).unwrap().contains("Not compared"));
        std::fs::remove_dir_all(&out).unwrap();
    }
}
