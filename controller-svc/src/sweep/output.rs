//! A sweep's folder: `sweep.csv` (one row per point and law), `sweep.json` (the same), and
//! `sweep.md` (where each law stays within tolerance, which law wins each point, where all are
//! lost). Numbers are written in Rust's shortest round-trip form, so the files are the same
//! whatever `--jobs` was.

use super::figures::Thresholds;
use super::spec::Point;
use super::{Outcome, RunResult, Sweep};
use ftc_shared::config::control::{ControlChoice, Guard};
use ftc_shared::JOINTS;
use std::fmt::Write as _;
use std::path::Path;

/// The guard as the command line and the CSV name it.
pub fn guard_name(g: Guard) -> &'static str {
    match g {
        Guard::Power => "power",
        Guard::Product => "product",
    }
}

/// The CSV header.
pub fn header() -> String {
    let mut h = String::from("controller,joint,rho,f_nm,onset_s,rate_hz,guard");
    for i in 1..=JOINTS {
        let _ = write!(h, ",post_fault_peak_rad_{i},rms_after_rad_{i},settle_s_{i},settled_{i}");
    }
    h.push_str(",max_sync_spread_rad,max_abs_torque_nm,clamped_cycles,lost,point,error");
    h
}

/// A CSV cell: quoted when it holds a comma or a quote.
fn cell(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

fn row(p: &Point, r: &RunResult, th: Thresholds) -> String {
    let mut s = format!(
        "{},{},{},{},{},{},{}",
        r.law,
        p.joint,
        cell(&p.rho.cell()),
        cell(&p.f_nm.cell()),
        p.onset_s,
        p.rate_hz,
        guard_name(p.guard)
    );
    match &r.figures {
        Ok(f) => {
            for j in &f.joints {
                let settle = j.settle_s.map_or(String::new(), |v| format!("{v}"));
                let _ = write!(s, ",{},{},{settle},{}", j.post_fault_peak_rad, j.rms_after_rad, j.settled);
            }
            let _ = write!(
                s,
                ",{},{},{},{},{},",
                f.max_sync_spread_rad,
                f.max_abs_torque_nm,
                f.clamped_cycles,
                f.lost(th),
                cell(&p.name)
            );
        }
        Err(e) => {
            for _ in 0..JOINTS {
                s.push_str(",,,,false");
            }
            let _ = write!(s, ",,,,true,{},{}", cell(&p.name), cell(&e.to_string()));
        }
    }
    s
}

/// The finished runs, in run order.
fn finished(o: &Outcome) -> impl Iterator<Item = &RunResult> {
    o.results.iter().flatten()
}

pub fn write_csv(dir: &Path, sweep: &Sweep, o: &Outcome) -> std::io::Result<()> {
    write_rows(&dir.join("sweep.csv"), sweep, o)
}

/// The finished runs' rows, as `sweep.csv` has them, into `path` (a shard's `shard.csv`).
pub fn write_rows(path: &Path, sweep: &Sweep, o: &Outcome) -> std::io::Result<()> {
    let mut text = header();
    text.push('\n');
    for r in finished(o) {
        text.push_str(&row(&sweep.points[r.point], r, sweep.thresholds));
        text.push('\n');
    }
    std::fs::write(path, text)
}

pub fn write_json(dir: &Path, sweep: &Sweep, o: &Outcome) -> std::io::Result<()> {
    let th = sweep.thresholds;
    let rows: Vec<serde_json::Value> = finished(o)
        .map(|r| {
            let p = &sweep.points[r.point];
            let level = |l: &super::spec::Level| match l.constant() {
                Some(v) => serde_json::json!(v),
                None => serde_json::json!(l.cell()),
            };
            let mut v = serde_json::json!({
                "controller": r.law,
                "joint": p.joint,
                "rho": level(&p.rho),
                "f_nm": level(&p.f_nm),
                "onset_s": p.onset_s,
                "rate_hz": p.rate_hz,
                "guard": guard_name(p.guard),
                "point": p.name,
                "lost": r.lost(th),
            });
            match &r.figures {
                Ok(f) => {
                    v["joints"] = serde_json::json!(f.joints);
                    v["max_sync_spread_rad"] = serde_json::json!(f.max_sync_spread_rad);
                    v["max_abs_torque_nm"] = serde_json::json!(f.max_abs_torque_nm);
                    v["clamped_cycles"] = serde_json::json!(f.clamped_cycles);
                }
                Err(e) => v["error"] = serde_json::json!(e.to_string()),
            }
            v
        })
        .collect();
    let doc = serde_json::json!({
        "tolerance_rad": th.tolerance_rad,
        "lost_rad": th.lost_rad,
        "points": sweep.points.len(),
        "laws": sweep.laws,
        "runs": sweep.runs(),
        "finished": rows.len(),
        "interrupted": o.interrupted,
        "rows": rows,
    });
    let text = serde_json::to_string_pretty(&doc).map_err(std::io::Error::other)?;
    std::fs::write(dir.join("sweep.json"), text)
}

/// A point in words.
fn describe(p: &Point) -> String {
    let name = if p.name.is_empty() { String::new() } else { format!("`{}` ", p.name) };
    format!(
        "{name}joint {}, ρ {}, f {} N·m, onset {} s, {} Hz, {}",
        p.joint,
        p.rho.short(),
        p.f_nm.short(),
        p.onset_s,
        p.rate_hz,
        guard_name(p.guard)
    )
}

/// The law with the smallest worst-joint post-fault peak among those not lost at `point`.
pub fn winner(o: &Outcome, point: usize, th: Thresholds) -> Option<(ControlChoice, f64)> {
    finished(o)
        .filter(|r| r.point == point && !r.lost(th))
        .filter_map(|r| r.figures.as_ref().ok().map(|f| (r.law, f.worst_peak_rad())))
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

pub fn write_markdown(dir: &Path, sweep: &Sweep, o: &Outcome, plots: &[String]) -> std::io::Result<()> {
    let th = sweep.thresholds;
    let mut md = String::from("# Fault-tolerance sweep\n\n");
    let _ = writeln!(
        md,
        "{} points × {} laws = {} runs{}. Within tolerance: every joint's |e| ≤ {} rad from the onset to the end. Lost: some |e| > {} rad after the onset, or the run failed.\n",
        sweep.points.len(),
        sweep.laws.len(),
        sweep.runs(),
        if o.interrupted { format!(" ({} finished: interrupted)", finished(o).count()) } else { String::new() },
        th.tolerance_rad,
        th.lost_rad
    );
    md.push_str("| law | within tolerance | lost | best at (points won) |\n|---|---|---|---|\n");
    let points = sweep.points.len();
    for &law in &sweep.laws {
        let mine: Vec<&RunResult> = finished(o).filter(|r| r.law == law).collect();
        let within = mine.iter().filter(|r| r.figures.as_ref().is_ok_and(|f| f.within(th))).count();
        let lost = mine.iter().filter(|r| r.lost(th)).count();
        let won = (0..points).filter(|&p| winner(o, p, th).is_some_and(|(l, _)| l == law)).count();
        let _ = writeln!(md, "| {law} | {within} of {} | {lost} | {won} |", mine.len());
    }
    md.push_str("\n## Where each law stays within tolerance\n\nFor each value of the other axes, the values of f within tolerance.\n\n");
    for &law in &sweep.laws {
        let _ = writeln!(md, "- **{law}**:");
        for (key, fs) in groups(sweep, o, law, |r| r.figures.as_ref().is_ok_and(|f| f.within(th))) {
            let _ = writeln!(md, "  - {key}: {fs}");
        }
    }
    md.push_str("\n## The winner of each point\n\nThe smallest worst-joint post-fault peak among the laws not lost.\n\n");
    md.push_str("| point | winner | peak (rad) |\n|---|---|---|\n");
    for (i, p) in sweep.points.iter().enumerate() {
        let w = winner(o, i, th).map_or(("all lost".to_owned(), String::from("–")), |(l, v)| {
            (l.to_string(), format!("{v:.3e}"))
        });
        let _ = writeln!(md, "| {} | {} | {} |", describe(p), w.0, w.1);
    }
    let all_lost: Vec<String> = (0..points)
        .filter(|&i| {
            let runs: Vec<&RunResult> = finished(o).filter(|r| r.point == i).collect();
            !runs.is_empty() && runs.iter().all(|r| r.lost(th))
        })
        .map(|i| describe(&sweep.points[i]))
        .collect();
    let _ =
        writeln!(md, "\n## Points where every law is lost\n\n{} points{}", all_lost.len(), list(&all_lost));
    if !plots.is_empty() {
        md.push_str("\n## Plots\n\n");
        for p in plots {
            let _ = writeln!(md, "- `{p}`");
        }
    }
    std::fs::write(dir.join("sweep.md"), md)
}

/// The points of `law`, grouped by every axis but f, with the f values where `pick` holds.
fn groups(
    sweep: &Sweep,
    o: &Outcome,
    law: ControlChoice,
    pick: impl Fn(&RunResult) -> bool,
) -> Vec<(String, String)> {
    let mut out: Vec<(String, Vec<String>, usize)> = Vec::new();
    for r in finished(o).filter(|r| r.law == law) {
        let p = &sweep.points[r.point];
        let name = if p.name.is_empty() { String::new() } else { format!("`{}` ", p.name) };
        let key = format!(
            "{name}joint {}, ρ {}, onset {} s, {} Hz, {}",
            p.joint,
            p.rho.short(),
            p.onset_s,
            p.rate_hz,
            guard_name(p.guard)
        );
        let i = match out.iter().position(|(k, _, _)| *k == key) {
            Some(i) => i,
            None => {
                out.push((key, Vec::new(), 0));
                out.len() - 1
            }
        };
        out[i].2 += 1;
        if pick(r) {
            // A named point's f is a signal: say so rather than repeat its name.
            out[i].1.push(if p.f_nm.constant().is_some() { p.f_nm.short() } else { "its signal".to_owned() });
        }
    }
    out.into_iter()
        .map(|(k, fs, total)| {
            let v = match fs.as_slice() {
                [] => "none".to_owned(),
                [one] if one == "its signal" => "within".to_owned(),
                _ => format!("f = {} N·m", fs.join(", ")),
            };
            (k, format!("{v} ({} of {total})", fs.len()))
        })
        .collect()
}

fn list(items: &[String]) -> String {
    if items.is_empty() {
        String::new()
    } else {
        format!(":\n{}", items.iter().map(|s| format!("  - {s}")).collect::<Vec<_>>().join("\n"))
    }
}
