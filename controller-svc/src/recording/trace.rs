//! `trace.csv`: one row per control cycle. Floats are written in Rust's shortest round-trip form,
//! so they read back to the same bits.

use crate::control::controller::CycleOutput;
use crate::control::hot_swap::SwitchMark;
use crate::control::supervisor::Mode;
use ftc_shared::config::control::LawName;
use ftc_shared::model::dynamics::VecN;
use std::io::{self, Write};
use std::path::Path;

/// What happened to a cycle beyond the law (real time): `trace.csv`'s `flags` column, names joined
/// by `+` (empty when none).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CycleFlags(pub u8);

impl CycleFlags {
    /// The drive held the previous torque: the answer had not come by the deadline.
    pub const HOLD: u8 = 1;
    /// The answer came after the deadline, before the next tick (not applied).
    pub const LATE: u8 = 2;
    /// The answer had not come by the next tick.
    pub const MISSED: u8 = 4;
    /// The machine stalled before this cycle: the bridge woke a period or more late, the latched
    /// state was older than the tick, the plant caught up, or the controller skipped ticks.
    pub const STALL: u8 = 8;
    pub const SAFE_STOP: u8 = 16;
    /// The reference rejoins the trajectory after a safe stop.
    pub const REJOIN: u8 = 32;
    const NAMES: [(u8, &'static str); 6] = [
        (Self::HOLD, "hold"),
        (Self::LATE, "late"),
        (Self::MISSED, "missed"),
        (Self::STALL, "stall"),
        (Self::SAFE_STOP, "safe_stop"),
        (Self::REJOIN, "rejoin"),
    ];

    pub fn has(self, flag: u8) -> bool {
        self.0 & flag != 0
    }

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Each flag's name.
    pub fn names() -> impl Iterator<Item = (u8, &'static str)> {
        Self::NAMES.into_iter()
    }
}

impl std::fmt::Display for CycleFlags {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut first = true;
        for (bit, name) in Self::NAMES {
            if self.has(bit) {
                if !first {
                    f.write_str("+")?;
                }
                f.write_str(name)?;
                first = false;
            }
        }
        Ok(())
    }
}

impl std::str::FromStr for CycleFlags {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let mut bits = 0;
        for part in s.split('+').filter(|p| !p.is_empty()) {
            let (bit, _) = Self::NAMES
                .iter()
                .find(|(_, n)| *n == part)
                .ok_or_else(|| format!("unknown cycle flag `{part}`"))?;
            bits |= bit;
        }
        Ok(CycleFlags(bits))
    }
}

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
    /// Hold, late, missed, stall, safe stop, rejoin (real time).
    pub flags: CycleFlags,
    /// The supervisor's state after the cycle, when it runs the rig.
    pub supervisor: Option<Mode>,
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
            flags: CycleFlags::default(),
            supervisor: out.supervisor,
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
    h.push_str(",clamped,fault_detected,blend,flags");
    h
}

/// Writes `rows` to `path` as CSV. A supervised run has one more column, `supervisor` (its state
/// after the cycle, e.g. `fault on joint 2`); a fixed-law run's trace is as it always was.
pub fn write_csv<const N: usize>(path: &Path, rows: &[TraceRow<N>]) -> io::Result<()> {
    let mut w = io::BufWriter::new(std::fs::File::create(path)?);
    let supervised = rows.iter().any(|r| r.supervisor.is_some());
    writeln!(w, "{}{}", header(N), if supervised { ",supervisor" } else { "" })?;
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
        write!(w, ",{},{},{:?},{}", u8::from(r.clamped), u8::from(r.fault_detected), r.blend, r.flags)?;
        match r.supervisor {
            Some(m) if supervised => writeln!(w, ",{m}")?,
            _ if supervised => writeln!(w, ",")?,
            _ => writeln!(w)?,
        }
    }
    w.flush()
}

/// What `ftcctl compare` reads back from a `trace.csv`: per cycle the time, the measured error,
/// the commanded torque and the flags.
#[derive(Clone, Debug, PartialEq)]
pub struct TraceSample {
    pub cycle: u64,
    pub t_s: f64,
    pub e: Vec<f64>,
    pub tau_nm: Vec<f64>,
    /// φ̂ per joint (empty when the trace has no `phi_hat_*` columns).
    pub phi_hat: Vec<f64>,
    pub flags: CycleFlags,
}

/// Reading a `trace.csv` failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TraceReadError {
    #[error("{path}: cannot read: {reason}")]
    Io { path: String, reason: String },
    #[error("{path}: no column `{column}` (is it an ftc trace.csv?)")]
    Column { path: String, column: String },
    #[error("{path}, line {line}: {reason}")]
    Row { path: String, line: usize, reason: String },
}

/// Reads `trace.csv` back (any joint count; the `flags` column is optional, as in older traces).
pub fn read_csv(path: &Path) -> Result<(usize, Vec<TraceSample>), TraceReadError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| TraceReadError::Io { path: p.clone(), reason: e.to_string() })?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| TraceReadError::Column { path: p.clone(), column: name.to_owned() })
    };
    let n = (1..).take_while(|i| header.contains(&format!("e_{i}").as_str())).count();
    if n == 0 {
        return Err(TraceReadError::Column { path: p, column: "e_1".into() });
    }
    let (cycle, t) = (col("cycle")?, col("t")?);
    let e: Vec<usize> = (1..=n).map(|i| col(&format!("e_{i}"))).collect::<Result<_, _>>()?;
    let tau: Vec<usize> = (1..=n).map(|i| col(&format!("tau_{i}"))).collect::<Result<_, _>>()?;
    let flags = header.iter().position(|h| *h == "flags");
    let phi: Vec<usize> =
        (1..=n).filter_map(|i| header.iter().position(|h| *h == format!("phi_hat_{i}"))).collect();
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        let bad = |reason: String| TraceReadError::Row { path: p.clone(), line: i + 2, reason };
        let num = |c: usize| -> Result<f64, TraceReadError> {
            let v = f.get(c).ok_or_else(|| bad(format!("only {} fields", f.len())))?;
            v.parse::<f64>().map_err(|_| bad(format!("`{v}` is not a number")))
        };
        let cycle_v =
            f.get(cycle).and_then(|v| v.parse::<u64>().ok()).ok_or_else(|| bad("no cycle number".into()))?;
        rows.push(TraceSample {
            cycle: cycle_v,
            t_s: num(t)?,
            e: e.iter().map(|&c| num(c)).collect::<Result<_, _>>()?,
            tau_nm: tau.iter().map(|&c| num(c)).collect::<Result<_, _>>()?,
            phi_hat: phi.iter().map(|&c| num(c)).collect::<Result<_, _>>()?,
            flags: match flags.and_then(|c| f.get(c)) {
                Some(v) => v.parse().map_err(bad)?,
                None => CycleFlags::default(),
            },
        });
    }
    Ok((n, rows))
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
        assert!(
            h.contains("phi_true_3,sync_1") && h.ends_with("q_true_3,clamped,fault_detected,blend,flags")
        );
    }

    #[test]
    fn flags_write_and_read_back() {
        let f = CycleFlags(CycleFlags::HOLD | CycleFlags::STALL | CycleFlags::REJOIN);
        assert_eq!(f.to_string(), "hold+stall+rejoin");
        assert_eq!("hold+stall+rejoin".parse::<CycleFlags>(), Ok(f));
        assert_eq!("".parse::<CycleFlags>(), Ok(CycleFlags::default()));
        assert!("hold+nap".parse::<CycleFlags>().is_err());
    }

    #[test]
    fn floats_read_back_exactly() {
        for x in [0.1, -1.0e-7, 1.0 / 3.0, 123456.789e10, f64::MIN_POSITIVE] {
            let s = format!("{x:?}");
            assert_eq!(s.parse::<f64>().unwrap().to_bits(), x.to_bits());
        }
    }
}
