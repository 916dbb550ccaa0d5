//! `report.json` and `report.md`: tracking figures over the whole run and per phase (before and
//! after the first fault), computed from the trace. `report.json` has stable keys and a `schema`.

use crate::control::hot_swap::Transfer;
use crate::control::supervisor::Reason;
use crate::recording::trace::{CycleFlags, TraceRow};
use ftc_shared::config::control::{ControlChoice, Guard, LawName, VelocitySource};
use ftc_shared::monitor::link::LinkReport;
use ftc_shared::monitor::stats::{DeadlineReport, Percentiles};
use serde::Serialize;
use std::fmt::Write as _;

/// Version of `report.json`'s layout.
pub const SCHEMA: u32 = 1;

/// Figures over one stretch of time.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Phase {
    pub name: String,
    pub t_start: f64,
    pub t_end: f64,
    pub max_abs_error_rad: Vec<f64>,
    pub rms_error_rad: Vec<f64>,
    /// Largest over time of (max_i e_i − min_i e_i).
    pub max_sync_spread_rad: f64,
    pub max_abs_torque_nm: Vec<f64>,
}

/// Tracking over the whole run, and per phase, over the cycles no flag touched.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Tracking {
    pub max_abs_error_rad: Vec<f64>,
    pub rms_error_rad: Vec<f64>,
    pub max_abs_torque_nm: Vec<f64>,
    pub max_sync_spread_rad: f64,
    pub phases: Vec<Phase>,
    pub excluded_cycles: ExcludedCycles,
}

/// The cycles the tracking figures leave out (real time): every cycle with a flag — hold, late,
/// missed, a stall and its settling window, safe stop, rejoin. The figures are over the rest.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ExcludedCycles {
    pub count: u64,
    /// Of the trace's rows.
    pub share: f64,
    /// Rows carrying each flag (a row may carry several).
    pub by_flag: std::collections::BTreeMap<&'static str, u64>,
}

impl ExcludedCycles {
    fn of<const N: usize>(rows: &[TraceRow<N>]) -> Self {
        let count = rows.iter().filter(|r| !r.flags.is_empty()).count() as u64;
        let by_flag = CycleFlags::names()
            .map(|(bit, name)| (name, rows.iter().filter(|r| r.flags.has(bit)).count() as u64))
            .filter(|(_, n)| *n > 0)
            .collect();
        ExcludedCycles { count, share: count as f64 / rows.len().max(1) as f64, by_flag }
    }
}

/// What the drive did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DriveSummary {
    /// Cycles in which at least one joint's command was clamped at its limit.
    pub clamped_cycles: u64,
}

/// The ESO's fault detection (Section 6.2).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FaultDetection {
    pub first_flag_t_s: Option<f64>,
    pub flagged_cycles: u64,
}

/// Telemetry completeness: every cycle is accounted for.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TelemetrySummary {
    pub rows: u64,
    /// Cycles missing from the trace (a gap in the cycle numbers).
    pub gaps: u64,
}

/// One switch of law (hot swap).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SwitchRecord {
    /// The first cycle under the new law.
    pub cycle: u64,
    pub t: f64,
    pub from: LawName,
    pub to: LawName,
    pub transfer: Transfer,
    /// 0 for a hard switch.
    pub blend_cycles: u32,
    /// Operator's switches: request sent → first torque under the new law. Scripted: null.
    pub latency_us: Option<f64>,
    /// The supervisor's reason; null for an operator's or a script's switch.
    pub reason: Option<Reason>,
    /// Largest commanded-torque step (max over joints of |τ_k − τ_(k−1)|, N·m) over the switch's
    /// window: its blend, or for a hard switch as many cycles as the config's blend.
    pub max_torque_step: f64,
    /// The same over the second before the switch, for comparison.
    pub prior_max_torque_step: f64,
    /// The same over the second after the window: the incoming law's own steps.
    pub next_max_torque_step: f64,
}

/// One automatic switch: the first cycle under the new law, and what the supervisor saw in the
/// cycle before, when it decided.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AutoSwitch {
    pub cycle: u64,
    pub t: f64,
    pub from: LawName,
    pub to: LawName,
    pub reason: Reason,
    /// The supervisor's state when it decided, e.g. `fault on joint 2`.
    pub state: String,
    /// φ̂ in the cycle it decided (rad/s²).
    pub phi_hat: Vec<f64>,
}

/// `report.json`'s `supervisor`.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SupervisorSummary {
    /// It ran the rig.
    pub on: bool,
    pub switches: Vec<AutoSwitch>,
    /// Its state after the last cycle.
    pub final_state: Option<String>,
}

impl SupervisorSummary {
    /// The automatic switches in `rows` (cycle order).
    pub fn of<const N: usize>(rows: &[TraceRow<N>]) -> Self {
        let switches = rows
            .windows(2)
            .filter_map(|w| {
                let m = w[1].switch?;
                Some(AutoSwitch {
                    cycle: w[1].cycle,
                    t: w[1].t_s,
                    from: m.from,
                    to: w[1].law,
                    reason: m.reason?,
                    state: w[0].supervisor.map_or_else(String::new, |s| s.to_string()),
                    phi_hat: w[0].phi_hat.iter().copied().collect(),
                })
            })
            .collect();
        SupervisorSummary {
            on: rows.iter().any(|r| r.supervisor.is_some()),
            switches,
            final_state: rows.last().and_then(|r| r.supervisor).map(|s| s.to_string()),
        }
    }
}

/// Largest step max_i |τ_k − τ_(k−1)| over consecutive rows with `lo ≤ k < hi`.
pub fn max_torque_step<const N: usize>(rows: &[TraceRow<N>], lo: u64, hi: u64) -> f64 {
    rows.windows(2)
        .filter(|w| w[1].cycle == w[0].cycle + 1 && w[1].cycle >= lo && w[1].cycle < hi)
        .map(|w| (w[1].tau_nm - w[0].tau_nm).abs().max())
        .fold(0.0, f64::max)
}

/// Every switch in the trace, with its torque steps; `rows` in cycle order, `blend_cycles` the
/// config's (the window of a hard switch).
pub fn switches<const N: usize>(rows: &[TraceRow<N>], rate_hz: f64, blend_cycles: u32) -> Vec<SwitchRecord> {
    let second = rate_hz.round() as u64;
    rows.iter()
        .filter_map(|r| {
            let m = r.switch?;
            let c = r.cycle;
            let end = c + u64::from(if m.blend_cycles > 0 { m.blend_cycles } else { blend_cycles });
            Some(SwitchRecord {
                cycle: c,
                t: r.t_s,
                from: m.from,
                to: r.law,
                transfer: m.transfer,
                blend_cycles: m.blend_cycles,
                latency_us: r.switch_latency_us,
                reason: m.reason,
                max_torque_step: max_torque_step(rows, c, end),
                prior_max_torque_step: max_torque_step(rows, c.saturating_sub(second), c),
                next_max_torque_step: max_torque_step(rows, end, end + second),
            })
        })
        .collect()
}

/// `report.json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    pub schema: u32,
    pub controller: ControlChoice,
    pub mode: &'static str,
    pub config: String,
    pub rate_hz: f64,
    pub duration_s: f64,
    pub cycles: u64,
    pub guard: Guard,
    pub velocity: VelocitySource,
    pub fault_onset_s: Option<f64>,
    pub tracking: Tracking,
    pub drive: DriveSummary,
    pub fault_detection: FaultDetection,
    pub telemetry: TelemetrySummary,
    /// Every switch of law during the run, in order.
    pub switches: Vec<SwitchRecord>,
    /// The fault supervisor's automatic switches (none when it did not run the rig).
    pub supervisor: SupervisorSummary,
    /// The bridge's deadline report (realtime runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deadline: Option<DeadlineReport>,
    /// A controller on another host: its cycle hop by hop (`monitor::link`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub link: Option<LinkReport>,
}

/// What the rig measured of a run beside its trace: the bridge's deadlines (real time) and a
/// remote controller's hops.
#[derive(Clone, Debug, Default)]
pub struct Measured {
    pub deadline: Option<DeadlineReport>,
    pub link: Option<LinkReport>,
}

fn phase<const N: usize>(name: &str, rows: &[&TraceRow<N>], t_start: f64, t_end: f64) -> Phase {
    let mut max = vec![0.0_f64; N];
    let mut sq = vec![0.0_f64; N];
    let mut tau = vec![0.0_f64; N];
    let mut spread = 0.0_f64;
    for r in rows {
        for i in 0..N {
            max[i] = max[i].max(r.e[i].abs());
            sq[i] += r.e[i] * r.e[i];
            tau[i] = tau[i].max(r.tau_nm[i].abs());
        }
        spread = spread.max(r.e.max() - r.e.min());
    }
    let n = rows.len().max(1) as f64;
    Phase {
        name: name.to_owned(),
        t_start,
        t_end,
        max_abs_error_rad: max,
        rms_error_rad: sq.iter().map(|s| (s / n).sqrt()).collect(),
        max_sync_spread_rad: spread,
        max_abs_torque_nm: tau,
    }
}

/// Tracking figures; phases `before_fault` (from 1 s, past the start-up transient, to the onset)
/// and `after_fault` (from the onset to the end). Without a fault, `before_fault` runs to the end.
pub fn tracking<const N: usize>(rows: &[TraceRow<N>], fault_onset_s: Option<f64>) -> Tracking {
    let end = rows.last().map_or(0.0, |r| r.t_s);
    let excluded_cycles = ExcludedCycles::of(rows);
    let all: Vec<&TraceRow<N>> = rows.iter().filter(|r| r.flags.is_empty()).collect();
    let rows = &all;
    let whole = phase("whole", &all, 0.0, end);
    let settle = 1.0;
    let onset = fault_onset_s.unwrap_or(f64::INFINITY);
    let before: Vec<&TraceRow<N>> =
        rows.iter().copied().filter(|r| r.t_s >= settle && r.t_s < onset).collect();
    let mut phases = vec![phase("before_fault", &before, settle, onset.min(end))];
    if let Some(onset) = fault_onset_s.filter(|t| *t <= end) {
        let after: Vec<&TraceRow<N>> = rows.iter().copied().filter(|r| r.t_s >= onset).collect();
        phases.push(phase("after_fault", &after, onset, end));
    }
    Tracking {
        max_abs_error_rad: whole.max_abs_error_rad,
        rms_error_rad: whole.rms_error_rad,
        max_abs_torque_nm: whole.max_abs_torque_nm,
        max_sync_spread_rad: whole.max_sync_spread_rad,
        phases,
        excluded_cycles,
    }
}

/// Counts of clamps, fault flags and gaps (cycles of the run missing from the trace).
pub fn summaries<const N: usize>(
    rows: &[TraceRow<N>],
    expected_cycles: u64,
) -> (DriveSummary, FaultDetection, TelemetrySummary) {
    let clamped_cycles = rows.iter().filter(|r| r.clamped).count() as u64;
    let flagged: Vec<&TraceRow<N>> = rows.iter().filter(|r| r.fault_detected).collect();
    let gaps = expected_cycles.saturating_sub(rows.len() as u64);
    (
        DriveSummary { clamped_cycles },
        FaultDetection {
            first_flag_t_s: flagged.first().map(|r| r.t_s),
            flagged_cycles: flagged.len() as u64,
        },
        TelemetrySummary { rows: rows.len() as u64, gaps },
    )
}

fn joints(v: &[f64], scale: f64, digits: usize) -> String {
    v.iter().map(|x| format!("{:.*}", digits, x * scale)).collect::<Vec<_>>().join(" / ")
}

/// `report.md`.
pub fn markdown(r: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# ftc run: {} ({} mode)\n", r.controller, r.mode);
    let _ = writeln!(
        s,
        "Config `{}` · {} Hz · {} s · {} cycles · guard `{:?}` · velocity from `{:?}`\n",
        r.config, r.rate_hz, r.duration_s, r.cycles, r.guard, r.velocity
    );
    if let Some(t) = r.fault_onset_s {
        let _ = writeln!(s, "First fault onset at {t} s.\n");
    }
    tracking_markdown(&mut s, r);
    drive_markdown(&mut s, r);
    switches_markdown(&mut s, &r.switches);
    supervisor_markdown(&mut s, &r.supervisor);
    if let Some(d) = &r.deadline {
        s.push_str(&deadline_markdown(d));
    }
    if let Some(l) = &r.link {
        s.push_str(&link_markdown(l, r.deadline.as_ref()));
    }
    let _ = writeln!(s, "\n## Plots\n");
    for (f, what) in [
        ("tracking_error.png", "tracking error per joint (paper Fig. 5)"),
        ("fault_estimate.png", "ESO estimate φ̂ against the true lumped disturbance φ (Fig. 4)"),
        ("sync_error.png", "synchronisation error ε = Te (Fig. 6)"),
        ("torque.png", "commanded torque"),
        ("latency_histogram.png", "encoder → torque latency histogram (realtime runs)"),
    ] {
        let _ = writeln!(s, "- [{what}]({f})");
    }
    s
}

/// The tracking table: the whole run and each phase, and the cycles it left out.
fn tracking_markdown(s: &mut String, r: &Report) {
    let _ = writeln!(s, "## Tracking (per joint 1 / 2 / 3)\n");
    let x = &r.tracking.excluded_cycles;
    if x.count > 0 {
        let flags: Vec<String> = x.by_flag.iter().map(|(f, n)| format!("{f} {n}")).collect();
        let _ = writeln!(
            s,
            "Over the cycles no flag touched: {} of {} rows ({:.1} %) are left out ({}).\n",
            x.count,
            r.cycles,
            x.share * 100.0,
            flags.join(", ")
        );
    }
    let _ = writeln!(
        s,
        "| phase | t (s) | max \\|e\\| (mrad) | RMS e (mrad) | sync spread (mrad) | max \\|τ\\| (N·m) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    let t = &r.tracking;
    let _ = writeln!(
        s,
        "| whole run | 0 – {} | {} | {} | {:.3} | {} |",
        r.duration_s,
        joints(&t.max_abs_error_rad, 1e3, 3),
        joints(&t.rms_error_rad, 1e3, 3),
        t.max_sync_spread_rad * 1e3,
        joints(&t.max_abs_torque_nm, 1.0, 1)
    );
    for p in &t.phases {
        let _ = writeln!(
            s,
            "| {} | {} – {} | {} | {} | {:.3} | {} |",
            p.name,
            p.t_start,
            p.t_end,
            joints(&p.max_abs_error_rad, 1e3, 3),
            joints(&p.rms_error_rad, 1e3, 3),
            p.max_sync_spread_rad * 1e3,
            joints(&p.max_abs_torque_nm, 1.0, 1)
        );
    }
}

/// Clamps, the ESO's fault flag and the telemetry's completeness.
fn drive_markdown(s: &mut String, r: &Report) {
    let _ = writeln!(s, "\n## Drive and telemetry\n");
    let _ = writeln!(s, "- cycles with a clamped command: {}", r.drive.clamped_cycles);
    match r.fault_detection.first_flag_t_s {
        Some(t) => {
            let _ = writeln!(
                s,
                "- ESO fault flag first raised at {t} s ({} cycles flagged)",
                r.fault_detection.flagged_cycles
            );
        }
        None => {
            let _ = writeln!(s, "- ESO fault flag never raised (thresholds unset or not crossed)");
        }
    }
    let _ = writeln!(s, "- trace rows: {}, gaps: {}", r.telemetry.rows, r.telemetry.gaps);
}

/// The switches of law with their torque steps.
fn switches_markdown(s: &mut String, switches: &[SwitchRecord]) {
    if !switches.is_empty() {
        let _ = writeln!(s, "\n## Switches of law\n");
        let _ = writeln!(s, "Torque steps are max over joints of |τ_k − τ_(k−1)| (commanded, N·m): in the switch's window (its blend; for a hard switch as many cycles), and in the second before and after it.\n");
        let _ = writeln!(s, "| cycle | t (s) | from | to | transfer | blend (cycles) | latency (µs) | max step in window | second before | second after |");
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
        for w in switches {
            let latency = match (w.latency_us, w.reason) {
                (Some(l), _) => format!("{l:.0}"),
                (None, Some(r)) => format!("supervisor: {r}"),
                (None, None) => "scripted".to_owned(),
            };
            let _ = writeln!(
                s,
                "| {} | {:.3} | {} | {} | {} | {} | {latency} | {:.1} | {:.1} | {:.1} |",
                w.cycle,
                w.t,
                w.from,
                w.to,
                w.transfer,
                w.blend_cycles,
                w.max_torque_step,
                w.prior_max_torque_step,
                w.next_max_torque_step
            );
        }
    }
}

/// The supervisor's automatic switches, with the φ̂ that caused each.
fn supervisor_markdown(s: &mut String, sup: &SupervisorSummary) {
    if !sup.on {
        return;
    }
    let _ = writeln!(s, "\n## Supervisor\n");
    let _ = writeln!(
        s,
        "{} automatic switches; state at the end: {}.\n",
        sup.switches.len(),
        sup.final_state.as_deref().unwrap_or("—")
    );
    if !sup.switches.is_empty() {
        let _ = writeln!(s, "| cycle | t (s) | from | to | reason | state when decided | φ̂ (rad/s²) |");
        let _ = writeln!(s, "|---|---|---|---|---|---|---|");
        for w in &sup.switches {
            let _ = writeln!(
                s,
                "| {} | {:.3} | {} | {} | {} | {} | {} |",
                w.cycle,
                w.t,
                w.from,
                w.to,
                w.reason,
                w.state,
                joints(&w.phi_hat, 1.0, 1)
            );
        }
    }
}

fn row(s: &mut String, name: &str, p: &Percentiles) {
    let _ = writeln!(
        s,
        "| {name} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} |",
        p.p50, p.p90, p.p99, p.p99_9, p.p99_99, p.max
    );
}

/// The deadline table, for people (also printed by `ftcctl up`).
/// A remote controller's cycle hop by hop, beside the bridge's own latency.
pub fn link_markdown(l: &LinkReport, deadline: Option<&DeadlineReport>) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "\n## The remote cycle hop by hop ({} cycles answered on time)\n", l.cycles);
    let _ = writeln!(s, "Each hop on one host's clock (A: the rig's, B: the controller's); across the link only the round trip.\n");
    let _ = writeln!(s, "| hop | host | p50 µs | p90 µs | p99 µs | mean µs |");
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    let line = |s: &mut String, what: &str, host: &str, p: &Percentiles| {
        let _ =
            writeln!(s, "| {what} | {host} | {:.0} | {:.0} | {:.0} | {:.1} |", p.p50, p.p90, p.p99, p.mean);
    };
    for h in &l.hops {
        line(&mut s, h.what, h.host, &h.us);
    }
    line(&mut s, "total: latched → the bridge took the answer", "A", &l.total_us);
    if let Some(d) = deadline {
        line(&mut s, "the bridge's encoder → torque latency", "A", &d.latency_us);
    }
    let _ = writeln!(s, "\nThe hops' means add up to {:.1} µs.", l.hop_means_sum_us);
    if l.unbooked_cycles > 0 {
        let _ =
            writeln!(s, "{} cycles had a stamp missing or out of order and are left out.", l.unbooked_cycles);
    }
    s
}

pub fn deadline_markdown(d: &DeadlineReport) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "\n## Deadlines ({} Hz, deadline {:.0} µs)\n", d.rate_hz, d.deadline_us);
    let _ = writeln!(s, "| cycles | start-up | on time | late | missed | miss ratio | longest miss streak | overruns | held | stale | safe stops | floor miss ratio |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|");
    let _ = writeln!(
        s,
        "| {} | {} | {} | {} | {} | {:.2e} | {} | {} | {} | {} | {} | {:.2e} |",
        d.cycles,
        d.startup_cycles,
        d.on_time,
        d.late,
        d.missed,
        d.miss_ratio,
        d.longest_miss_streak,
        d.overruns,
        d.hold_cycles,
        d.stale_discarded,
        d.safe_stops,
        d.floor_miss_ratio
    );
    if d.cycles == 0 && d.startup_cycles > 0 {
        let _ = writeln!(
            s,
            "\n**The loop never closed:** no torque came in time for any of the {} cycles (all in \
             start-up), so the miss ratio above and the encoder → torque latency below count no cycle.",
            d.startup_cycles
        );
    }
    let _ = writeln!(s, "\n| µs | p50 | p90 | p99 | p99.9 | p99.99 | max |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    row(&mut s, "encoder → torque latency", &d.latency_us);
    row(&mut s, "bridge wake-up jitter", &d.wake_jitter_us);
    row(&mut s, "controller compute", &d.compute_us);
    row(&mut s, "tick → torque applied (plant)", &d.apply_delay_us);
    row(&mut s, "latch age (tick − latched state)", &d.latch_age_us);
    row(&mut s, &format!("floor: bare loop jitter ({} cycles)", d.floor_cycles), &d.floor_wake_jitter_us);
    for (law, f) in &d.per_controller {
        row(
            &mut s,
            &format!("{law}: latency ({} cycles, {} on time, {} missed)", f.cycles, f.on_time, f.missed),
            &f.latency_us,
        );
    }
    let st = &d.stalls;
    let _ = writeln!(
        s,
        "\nStalls of the machine: {} (longest {:.1} ms, {} periods skipped, {} stale latches); {} cycles flagged `stall`.",
        st.count, st.longest_ms, st.skipped_periods, st.stale_latches, st.cycles_affected
    );
    if !d.safe_stops_by_code.is_empty() {
        let by: Vec<String> = d.safe_stops_by_code.iter().map(|(code, n)| format!("{code} {n}")).collect();
        let _ = writeln!(s, "\nSafe stops by cause: {}.", by.join(", "));
    }
    if (d.safe_stop_events.len() as u64) < d.safe_stops {
        let _ = writeln!(s, "\nThe first {} of {} safe stops:", d.safe_stop_events.len(), d.safe_stops);
    }
    for e in &d.safe_stop_events {
        let _ = writeln!(s, "\n- safe stop at cycle {} (t = {:.3} s): {}", e.cycle, e.t, e.cause);
    }
    if !d.realtime_refused.is_empty() {
        let _ = writeln!(s, "\nReal-time settings refused by the OS: {}.", d.realtime_refused.join("; "));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_whose_loop_never_closed_says_so_instead_of_reading_as_clean() {
        let never = DeadlineReport { startup_cycles: 5756, ..DeadlineReport::default() };
        assert!(deadline_markdown(&never).contains("The loop never closed"));
        let closed = DeadlineReport { cycles: 5999, startup_cycles: 1, ..DeadlineReport::default() };
        assert!(!deadline_markdown(&closed).contains("never closed"));
    }
}
