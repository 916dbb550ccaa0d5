//! `[supervisor]`: the policy of the fault supervisor (docs/supervisor.md). It joins the
//! ESO's detection flags (Section 6.2's thresholds on φ̂) to hot swap: the nominal law while
//! nothing is wrong, the fault-tolerant law from the cycle a fault is confirmed, back after φ̂
//! has stayed inside its band for `hold_s`; and a delay-robust law while the loop's timing is
//! poor. Every key has a default, so a paper config needs no edit.

use crate::config::check::{Checker, ConfigError};
use crate::config::choice::{LawName, Transfer, MAX_BLEND_CYCLES};
use serde::{Deserialize, Serialize};

/// The longest timing window (cycles) the supervisor keeps, as a fixed bit ring.
pub const MAX_TIMING_WINDOW: u32 = 1024;

/// `[supervisor]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SupervisorSection {
    /// The law while nothing is wrong.
    pub nominal: LawName,
    /// The law from the cycle a fault is confirmed.
    pub on_fault: LawName,
    /// A fault is confirmed after this many consecutive cycles with a detection flag.
    pub debounce_cycles: u32,
    /// Back to `nominal` once every φ̂ has stayed inside its band this long (s).
    pub hold_s: f64,
    /// How an automatic switch passes the torque on.
    pub transfer: Transfer,
    /// Blend of a bumpless escalation (to `on_fault` or `delay_robust`); 0 or 1 = none: the
    /// incoming law starts from the present state and its torque counts whole from the first
    /// cycle. None by default: the fault's peak comes within tens of ms, and blending two
    /// sliding-mode laws through a severe fault's transient was measured to be worse than
    /// either (docs/supervisor.md).
    pub blend_cycles: u32,
    /// Blend of a bumpless return to `nominal`.
    pub return_blend_cycles: u32,
    /// The timing rule: the law preferred while the timing is poor.
    pub delay_robust: LawName,
    /// Poor timing: more than this share of the last `timing_window_cycles` cycles late, held,
    /// stale or skipped…
    pub max_late_share: f64,
    pub timing_window_cycles: u32,
    /// …or the measured apply delay (tick → torque sent, filtered over the window) above this
    /// (µs); 0 = no delay limit.
    pub max_apply_delay_us: f64,
    /// The timing rule lets go once the timing has been good this long (s).
    pub healthy_s: f64,
}

impl Default for SupervisorSection {
    fn default() -> Self {
        SupervisorSection {
            nominal: LawName::Baseline,
            on_fault: LawName::STsmc2,
            debounce_cycles: 2,
            hold_s: 3.0,
            transfer: Transfer::Bumpless,
            blend_cycles: 0,
            return_blend_cycles: 50,
            delay_robust: LawName::Baseline,
            max_late_share: 0.2,
            timing_window_cycles: 100,
            max_apply_delay_us: 0.0,
            healthy_s: 5.0,
        }
    }
}

/// The resolved policy, in cycles at the rig's rate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SupervisorParams {
    pub nominal: LawName,
    pub on_fault: LawName,
    pub debounce_cycles: u32,
    pub hold_cycles: u64,
    pub transfer: Transfer,
    pub blend_cycles: u32,
    pub return_blend_cycles: u32,
    pub delay_robust: LawName,
    pub max_late_share: f64,
    pub timing_window_cycles: u32,
    /// `None`: no delay limit.
    pub max_apply_delay_ns: Option<u64>,
    pub healthy_cycles: u64,
}

impl SupervisorSection {
    /// Checks the policy; an error names the key.
    pub fn resolve(&self, c: &Checker<'_>, rate_hz: f64) -> Result<SupervisorParams, ConfigError> {
        if self.nominal == self.on_fault {
            return Err(c.invalid(
                "supervisor.on_fault",
                self.on_fault,
                format!("a law other than the nominal one ({})", self.nominal),
            ));
        }
        let count = |key: &str, v: u32, lo: u32, hi: u32| {
            c.require(key, f64::from(v), (lo..=hi).contains(&v), &format!("{lo} ≤ {key} ≤ {hi}"))
        };
        count("supervisor.debounce_cycles", self.debounce_cycles, 1, 1000)?;
        count("supervisor.blend_cycles", self.blend_cycles, 0, MAX_BLEND_CYCLES)?;
        count("supervisor.return_blend_cycles", self.return_blend_cycles, 1, MAX_BLEND_CYCLES)?;
        count("supervisor.timing_window_cycles", self.timing_window_cycles, 1, MAX_TIMING_WINDOW)?;
        let seconds = |key: &str, v: f64| c.require(key, v, (0.0..=3600.0).contains(&v), "0 ≤ s ≤ 3600");
        seconds("supervisor.hold_s", self.hold_s)?;
        seconds("supervisor.healthy_s", self.healthy_s)?;
        let share = self.max_late_share;
        c.require("supervisor.max_late_share", share, share > 0.0 && share <= 1.0, "0 < share ≤ 1")?;
        let delay = self.max_apply_delay_us;
        c.require(
            "supervisor.max_apply_delay_us",
            delay,
            (0.0..1e6).contains(&delay),
            "0 ≤ µs < 1e6 (0: off)",
        )?;
        let cycles = |s: f64| (s * rate_hz).round() as u64;
        Ok(SupervisorParams {
            nominal: self.nominal,
            on_fault: self.on_fault,
            debounce_cycles: self.debounce_cycles,
            hold_cycles: cycles(self.hold_s),
            transfer: self.transfer,
            blend_cycles: self.blend_cycles,
            return_blend_cycles: self.return_blend_cycles,
            delay_robust: self.delay_robust,
            max_late_share: share,
            timing_window_cycles: self.timing_window_cycles,
            max_apply_delay_ns: (delay > 0.0).then_some((delay * 1e3) as u64),
            healthy_cycles: cycles(self.healthy_s),
        })
    }
}
