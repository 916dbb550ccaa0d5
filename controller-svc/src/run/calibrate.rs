//! Fault-detection thresholds from data (`ftcctl calibrate`): the scenario's fault-free runs give
//! each joint's envelope of φ̂ (Section 6.2 sets its thresholds "because the real system included
//! large uncertainties"; here they are measured), and the band proposed lies a stated margin
//! beyond it: `lower = min − margin·span`, `upper = max + margin·span`, span = max − min.

use crate::recording::trace::{CycleFlags, TraceRow, TraceSample};
use crate::run::plot::{self, Panel, PlotError, Series};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// The margin beyond the envelope, as a share of its span.
pub const DEFAULT_MARGIN: f64 = 0.5;

/// φ̂'s range on one joint over the runs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Envelope {
    pub min: f64,
    pub max: f64,
}

impl Envelope {
    pub fn span(&self) -> f64 {
        self.max - self.min
    }
}

/// φ̂ of one run, cycle by cycle (safe-stop cycles left out: the ESO is reset there).
#[derive(Clone, Debug, PartialEq)]
pub struct PhiTrace {
    pub name: String,
    /// (cycle, t, φ̂ per joint).
    pub points: Vec<(u64, f64, Vec<f64>)>,
}

impl PhiTrace {
    pub fn of_rows<const N: usize>(name: &str, rows: &[TraceRow<N>]) -> Self {
        let points = rows
            .iter()
            .filter(|r| !r.flags.has(CycleFlags::SAFE_STOP))
            .map(|r| (r.cycle, r.t_s, r.phi_hat.iter().copied().collect()))
            .collect();
        PhiTrace { name: name.to_owned(), points }
    }

    /// From a `trace.csv` read back (a real-time run of `ftcctl up`).
    pub fn of_samples(name: &str, rows: &[TraceSample]) -> Self {
        let points = rows
            .iter()
            .filter(|r| !r.flags.has(CycleFlags::SAFE_STOP))
            .map(|r| (r.cycle, r.t_s, r.phi_hat.clone()))
            .collect();
        PhiTrace { name: name.to_owned(), points }
    }
}

/// What a calibration found and proposes.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Calibration {
    /// Per joint, over every run.
    pub envelope: Vec<Envelope>,
    pub margin: f64,
    pub fault_lower: Vec<f64>,
    pub fault_upper: Vec<f64>,
    /// The runs it saw, e.g. `lockstep baseline`.
    pub runs: Vec<String>,
    pub cycles: u64,
}

impl Calibration {
    /// The envelope over `runs` of `joints` joints (each a fault-free run; cycles that a stall
    /// or a rejoin touched included: the band must hold through them too).
    pub fn of(runs: &[PhiTrace], joints: usize, margin: f64) -> Self {
        let mut envelope = vec![Envelope { min: f64::INFINITY, max: f64::NEG_INFINITY }; joints];
        let mut cycles = 0;
        for (_, _, phi) in runs.iter().flat_map(|r| r.points.iter()) {
            cycles += 1;
            for (e, v) in envelope.iter_mut().zip(phi) {
                (e.min, e.max) = (e.min.min(*v), e.max.max(*v));
            }
        }
        let fault_lower = envelope.iter().map(|e| e.min - margin * e.span()).collect();
        let fault_upper = envelope.iter().map(|e| e.max + margin * e.span()).collect();
        let runs = runs.iter().map(|r| r.name.clone()).collect();
        Calibration { envelope, margin, fault_lower, fault_upper, runs, cycles }
    }

    /// `thresholds.toml`: an `[eso]` table a config or `--thresholds FILE` takes, with the
    /// envelope and the margin in comments.
    pub fn toml(&self, source: &str) -> String {
        let list = |v: &[f64]| v.iter().map(|x| format!("{x:.6}")).collect::<Vec<_>>().join(", ");
        let mut s = String::new();
        let _ =
            writeln!(s, "# Fault-detection thresholds on φ̂ (rad/s²), from `ftcctl calibrate` on {source}.");
        let _ = writeln!(s, "# Fault-free runs: {} ({} cycles).", self.runs.join(", "), self.cycles);
        for (j, e) in self.envelope.iter().enumerate() {
            let _ =
                writeln!(s, "# joint {}: envelope [{:.6}, {:.6}], span {:.6}", j + 1, e.min, e.max, e.span());
        }
        let _ = writeln!(s, "# band = envelope widened by {} × its span on each side.", self.margin);
        let _ = writeln!(
            s,
            "[eso]\nfault_lower = [{}]\nfault_upper = [{}]",
            list(&self.fault_lower),
            list(&self.fault_upper)
        );
        s
    }

    /// φ̂ of each run per joint, with the band, into `path`.
    pub fn plot(&self, path: &Path, runs: &[PhiTrace]) -> Result<(), PlotError> {
        let panels: Vec<Panel> = (0..self.envelope.len())
            .map(|j| {
                let mut series: Vec<Series> = runs.iter().map(|r| thinned(r, j)).collect();
                let t_end = runs.iter().filter_map(|r| r.points.last()).map(|p| p.1).fold(0.0, f64::max);
                for (label, v) in [("fault_lower", self.fault_lower[j]), ("fault_upper", self.fault_upper[j])]
                {
                    series.push(Series { label: label.into(), points: vec![(0.0, v), (t_end, v)] });
                }
                Panel { title: format!("joint {}", j + 1), y_label: "φ̂ (rad/s²)".into(), series }
            })
            .collect();
        plot::draw(path, "ESO estimate φ̂ on fault-free runs, and the proposed band", &panels)
    }
}

/// Joint `j`'s φ̂ of a run, at most 4000 points.
fn thinned(run: &PhiTrace, j: usize) -> Series {
    let step = run.points.len().div_ceil(4000).max(1);
    let points = run.points.iter().step_by(step).map(|(_, t, phi)| (*t, phi[j])).collect();
    Series { label: run.name.clone(), points }
}
