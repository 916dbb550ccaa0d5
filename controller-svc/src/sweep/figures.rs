//! One sweep run's figures, from its trace, over the window from the fault's onset to the end:
//! per joint the post-fault peak of the measured |e_i|, its RMS and when it last left the
//! tolerance; the synchronisation spread, the largest torque, the clamped cycles, and whether the
//! arm was lost.

use crate::recording::trace::TraceRow;
use serde::Serialize;

/// Thresholds of a sweep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thresholds {
    /// |e| within this is "within tolerance" (`--tolerance-rad`, default 1e-3).
    pub tolerance_rad: f64,
    /// |e| beyond this after the onset is a lost arm (`--lost-rad`, default 0.1).
    pub lost_rad: f64,
}

impl Default for Thresholds {
    fn default() -> Self {
        Thresholds { tolerance_rad: 1e-3, lost_rad: 0.1 }
    }
}

/// One joint after the onset.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct JointFigures {
    pub post_fault_peak_rad: f64,
    pub rms_after_rad: f64,
    /// Time after the onset at which |e_i| last exceeded the tolerance (0 when it never did);
    /// `None` when it still exceeds it at the end.
    pub settle_s: Option<f64>,
    pub settled: bool,
}

/// One run after the onset.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunFigures {
    pub joints: Vec<JointFigures>,
    /// max over cycles of (max_i e_i − min_i e_i).
    pub max_sync_spread_rad: f64,
    /// Largest commanded |τ_i|.
    pub max_abs_torque_nm: f64,
    pub clamped_cycles: u64,
}

impl RunFigures {
    /// The figures of `rows` from `onset_s` on.
    pub fn of<const N: usize>(rows: &[TraceRow<N>], onset_s: f64, th: Thresholds) -> Self {
        let after: Vec<&TraceRow<N>> = rows.iter().filter(|r| r.t_s >= onset_s).collect();
        let n = after.len().max(1) as f64;
        let joints = (0..N)
            .map(|i| {
                let peak = after.iter().map(|r| r.e[i].abs()).fold(0.0, f64::max);
                let rms = (after.iter().map(|r| r.e[i] * r.e[i]).sum::<f64>() / n).sqrt();
                let last_out = after.iter().rposition(|r| r.e[i].abs() > th.tolerance_rad);
                let (settle_s, settled) = match last_out {
                    None => (Some(0.0), true),
                    Some(j) if j + 1 == after.len() => (None, false),
                    Some(j) => (Some(after[j].t_s - onset_s), true),
                };
                JointFigures { post_fault_peak_rad: peak, rms_after_rad: rms, settle_s, settled }
            })
            .collect();
        RunFigures {
            joints,
            max_sync_spread_rad: after.iter().map(|r| r.e.max() - r.e.min()).fold(0.0, f64::max),
            max_abs_torque_nm: after.iter().map(|r| r.tau_nm.amax()).fold(0.0, f64::max),
            clamped_cycles: after.iter().filter(|r| r.clamped).count() as u64,
        }
    }

    /// The worst joint's post-fault peak.
    pub fn worst_peak_rad(&self) -> f64 {
        self.joints.iter().map(|j| j.post_fault_peak_rad).fold(0.0, f64::max)
    }

    /// Every joint within the tolerance after the onset.
    pub fn within(&self, th: Thresholds) -> bool {
        self.worst_peak_rad() <= th.tolerance_rad
    }

    /// Some joint beyond the lost threshold after the onset (a NaN peak counts as lost).
    pub fn lost(&self, th: Thresholds) -> bool {
        !(self.worst_peak_rad() <= th.lost_rad)
    }
}
