//! Hot swap (DESIGN.md, "Hot swap"): a switch is asked for between cycles and takes effect at the
//! start of the next cycle, never mid-cycle. The ESO is the controller's, so it runs on across a
//! switch. Bumpless: the incoming law starts from the present state (`ControlLaw::init_from`;
//! S-TSMC1's integral at zero, so E = αe, MODEL.md) and the torque is blended from the outgoing to
//! the incoming law over `blend_cycles`, both laws computing. Hard: the incoming law as it is
//! (no initialisation) and its torque from the first cycle on.

use crate::control::supervisor::Reason;
pub use ftc_shared::config::control::Transfer;
use ftc_shared::config::control::{LawName, MAX_BLEND_CYCLES};
use std::fmt;

/// A switch asked for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SwitchRequest {
    pub to: LawName,
    pub transfer: Transfer,
    /// Blend length of a bumpless switch (ignored by a hard one).
    pub blend_cycles: u32,
    /// CLOCK_MONOTONIC when the operator sent it; `None` for a scripted switch.
    pub requested_ns: Option<u64>,
}

/// Why a switch was refused; nothing changed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SwitchRefusal {
    #[error("a switch to {to} is already waiting for the next cycle")]
    Pending { to: LawName },
    #[error("the switch from {from} to {to} is still blending ({done} of {cycles} cycles)")]
    Blending { from: LawName, to: LawName, done: u32, cycles: u32 },
    #[error("the drive is in safe stop; resume first, then switch")]
    SafeStop,
    #[error("a blend of {cycles} cycles; allowed 1 to {MAX_BLEND_CYCLES}")]
    BlendLength { cycles: u32 },
}

/// What the controller says to a switch it accepts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SwitchAccepted {
    /// It takes effect at the start of the next cycle.
    Scheduled,
    /// The law is already active: nothing to do.
    AlreadyActive,
}

/// A blend in progress: cycle `done` of `cycles` gives the incoming law weight done / cycles.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Blend {
    pub from: LawName,
    pub cycles: u32,
    pub done: u32,
}

/// Marks the first cycle under a new law (trace, telemetry, report).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SwitchMark {
    pub from: LawName,
    pub transfer: Transfer,
    /// 0 for a hard switch.
    pub blend_cycles: u32,
    pub requested_ns: Option<u64>,
    /// Set when the supervisor asked for the switch: why.
    pub reason: Option<Reason>,
}

/// One scripted switch: `CYCLE:LAW[:hard]`, the cycle being the first under the new law.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ScriptedSwitch {
    pub cycle: u64,
    pub to: LawName,
    pub transfer: Transfer,
}

impl std::str::FromStr for ScriptedSwitch {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let mut parts = s.split(':');
        let (Some(c), Some(law)) = (parts.next(), parts.next()) else {
            return Err(format!("`{s}` is not CYCLE:LAW[:hard]"));
        };
        let cycle = c.parse().map_err(|_| format!("`{c}` in `{s}` is not a cycle number"))?;
        let to = law.parse::<LawName>().map_err(|e| e.to_string())?;
        let transfer = match parts.next() {
            None | Some("bumpless") => Transfer::Bumpless,
            Some("hard") => Transfer::Hard,
            Some(other) => return Err(format!("`{other}` in `{s}`: the transfer is bumpless or hard")),
        };
        if parts.next().is_some() {
            return Err(format!("`{s}` is not CYCLE:LAW[:hard]"));
        }
        Ok(ScriptedSwitch { cycle, to, transfer })
    }
}

impl fmt::Display for ScriptedSwitch {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self.transfer {
            Transfer::Bumpless => write!(f, "{}:{}", self.cycle, self.to),
            Transfer::Hard => write!(f, "{}:{}:hard", self.cycle, self.to),
        }
    }
}

/// Scripted switches in cycle order; each fires once, at the first cycle at or after its own.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SwitchScript {
    entries: Vec<ScriptedSwitch>,
    next: usize,
}

impl SwitchScript {
    /// Refuses a script whose cycles do not strictly increase.
    pub fn new(mut entries: Vec<ScriptedSwitch>) -> Result<Self, String> {
        entries.sort_by_key(|e| e.cycle);
        if let Some(w) = entries.windows(2).find(|w| w[0].cycle == w[1].cycle) {
            return Err(format!("two switches at cycle {}", w[0].cycle));
        }
        Ok(SwitchScript { entries, next: 0 })
    }

    pub fn entries(&self) -> &[ScriptedSwitch] {
        &self.entries
    }

    /// The switch due before cycle `k`, if any (no allocation).
    pub fn due(&mut self, k: u64) -> Option<ScriptedSwitch> {
        let e = *self.entries.get(self.next)?;
        if e.cycle > k {
            return None;
        }
        self.next += 1;
        Some(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scripted_switches_parse_and_fire_once_in_order() {
        let a: ScriptedSwitch = "2500:s-tsmc1".parse().unwrap();
        let b: ScriptedSwitch = "1000:baseline:hard".parse().unwrap();
        assert_eq!(a, ScriptedSwitch { cycle: 2500, to: LawName::STsmc1, transfer: Transfer::Bumpless });
        assert_eq!(b.to_string(), "1000:baseline:hard");
        for bad in ["", "12", "x:s-tsmc1", "1:pid", "1:s-tsmc1:soft", "1:s-tsmc1:hard:x"] {
            assert!(bad.parse::<ScriptedSwitch>().is_err(), "{bad}");
        }
        assert!("1:pid".parse::<ScriptedSwitch>().unwrap_err().contains("s-tsmc2"), "names the laws");
        let mut s = SwitchScript::new(vec![a, b]).unwrap();
        assert_eq!(s.due(999), None);
        assert_eq!(s.due(1000), Some(b));
        assert_eq!(s.due(1000), None);
        assert_eq!(s.due(3000), Some(a), "a late look still fires it");
        assert_eq!(s.due(4000), None);
        assert!(SwitchScript::new(vec![a, a]).is_err());
    }
}
