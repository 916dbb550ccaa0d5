//! `trace.csv`: one row per control cycle. Floats are written in Rust's shortest round-trip form,
//! so they read back to the same bits.

use crate::controller::CycleOutput;
use crate::hot_swap::SwitchMark;
use ftc_shared::control_config::LawName;
use ftc_shared::dynamics::VecN;
use std::io::{self, Write};
use std::path::Path;

/// One cycle of a run, as the trace and the reports see it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceRow<const N: usize> {
    pub cycle: u64,
    pub t_s: f64,
    pub law: LawName,
    pub q_des: VecN<N>,
    /// Measured (from the encoder).
    pub q: VecN<N>,
    pub e: VecN<N>,
    pub ed: VecN<N>,
    /// Commanded.
    pub tau_nm: VecN<N>,
    /// Applied by the drive (after DAC quantisation, clamp, hold or safe stop).
    pub tau_applied_nm: VecN<N>,
    pub phi_hat: VecN<N>,
    /// The plant's true lumped disturbance (Eq. 7) at t_k with the applied torque.
    pub phi_true: VecN<N>,
    /// ε = T e.
    pub sync: VecN<N>,
    pub surface: VecN<N>,
    /// The plant's true joint angles.
    pub q_true: VecN<N>,
    pub clamped: bool,
    pub fault_detected: bool,
    /// Weight of the active law's torque (1 outside a blend).
    pub blend: f64,
    /// Set on the first cycle under a new law.
    pub switch: Option<SwitchMark>,
    /// For an operator's switch: request sent → first torque under the new law (µs).
    pub switch_latency_us: Option<f64>,
}

impl<const N: usize> TraceRow<N> {
    /// The controller's cycle plus what the drive and the plant report of it.
    pub fn new(
        out: &CycleOutput<N>,
        applied: &VecN<N>,
        clamped: bool,
        phi_true: &VecN<N>,
        q_true: &VecN<N>,
    ) -> Self {
        TraceRow {
            cycle: out.k,
            t_s: out.t_s,
            law: out.law,
            q_des: out.desired.q,
            q: out.q,
            e: out.e,
            ed: out.ed,
            tau_nm: out.tau_nm,
            tau_applied_nm: *applied,
            phi_hat: out.phi_hat,
            phi_true: *phi_true,
            sync: out.sync,
            surface: out.surface,
            q_true: *q_true,
            clamped,
            fault_detected: out.fault.iter().any(|f| *f),
            blend: out.blend,
            switch: out.switch,
            switch_latency_us: None,
        }
    }
}

/// Per-joint column groups, in the order `write_csv` writes them.
const GROUPS: [&str; 11] =
    ["q_des", "q", "e", "tau", "phi_hat", "phi_true", "sync", "ed", "s", "tau_applied", "q_true"];

/// The CSV header for N joints.
pub fn header(n: usize) -> String {
    let mut h = String::from("cycle,t,controller");
    for g in GROUPS {
        for i in 1..=n {
            h.push_str(&format!(",{g}_{i}"));
        }
    }
    h.push_str(",clamped,fault_detected,blend");
    h
}

/// Writes `rows` to `path` as CSV.
pub fn write_csv<const N: usize>(path: &Path, rows: &[TraceRow<N>]) -> io::Result<()> {
    let mut w = io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "{}", header(N))?;
    for r in rows {
        write!(w, "{},{:?},{}", r.cycle, r.t_s, r.law)?;
        for v in [
            &r.q_des,
            &r.q,
            &r.e,
            &r.tau_nm,
            &r.phi_hat,
            &r.phi_true,
            &r.sync,
            &r.ed,
            &r.surface,
            &r.tau_applied_nm,
            &r.q_true,
        ] {
            for x in v.iter() {
                write!(w, ",{x:?}")?;
            }
        }
        writeln!(w, ",{},{},{:?}", u8::from(r.clamped), u8::from(r.fault_detected), r.blend)?;
    }
    w.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_names_every_joint() {
        let h = header(3);
        assert!(h.starts_with(
            "cycle,t,controller,q_des_1,q_des_2,q_des_3,q_1,q_2,q_3,e_1,e_2,e_3,tau_1,tau_2,tau_3,phi_hat_1"
        ));
        assert!(h.contains("phi_true_3,sync_1") && h.ends_with("q_true_3,clamped,fault_detected,blend"));
    }

    #[test]
    fn floats_read_back_exactly() {
        for x in [0.1, -1.0e-7, 1.0 / 3.0, 123456.789e10, f64::MIN_POSITIVE] {
            let s = format!("{x:?}");
            assert_eq!(s.parse::<f64>().unwrap().to_bits(), x.to_bits());
        }
    }
}
