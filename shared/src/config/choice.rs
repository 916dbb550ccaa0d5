//! Which law: the paper's three laws by name and wire code, one value per law, the controller a
//! run chooses (a law or the supervisor), and how a switch passes the torque on. Every other
//! controller section names laws through these.

use serde::{Deserialize, Serialize};
use std::fmt;

/// The longest blend a switch may ask for.
pub const MAX_BLEND_CYCLES: u32 = 10_000;

/// The three laws of the paper.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum LawName {
    /// "[23]+ESO": TSMC with the ESO (Eq. 35–36).
    #[serde(rename = "baseline")]
    #[cfg_attr(feature = "cli", value(name = "baseline"))]
    Baseline,
    /// AFTC S-TSMC1 (Eq. 14–16).
    #[serde(rename = "s-tsmc1")]
    #[cfg_attr(feature = "cli", value(name = "s-tsmc1"))]
    STsmc1,
    /// AFTC S-TSMC2 (Eq. 26–27).
    #[serde(rename = "s-tsmc2")]
    #[cfg_attr(feature = "cli", value(name = "s-tsmc2"))]
    STsmc2,
}

impl LawName {
    pub const ALL: [LawName; 3] = [LawName::Baseline, LawName::STsmc1, LawName::STsmc2];

    pub fn as_str(self) -> &'static str {
        match self {
            LawName::Baseline => "baseline",
            LawName::STsmc1 => "s-tsmc1",
            LawName::STsmc2 => "s-tsmc2",
        }
    }

    /// The law's wire code (`TorqueFrame::controller_id`, telemetry, the control channel): fixed
    /// numbers, whatever the order of the variants.
    pub fn id(self) -> u8 {
        match self {
            LawName::Baseline => 0,
            LawName::STsmc1 => 1,
            LawName::STsmc2 => 2,
        }
    }

    /// The law of a wire code, if any.
    pub fn from_id(id: u8) -> Option<LawName> {
        LawName::try_from(id).ok()
    }
}

/// A wire code no law has.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("no law has the wire code {0} (0 baseline, 1 s-tsmc1, 2 s-tsmc2)")]
pub struct UnknownLawId(pub u8);

impl TryFrom<u8> for LawName {
    type Error = UnknownLawId;
    fn try_from(id: u8) -> Result<Self, UnknownLawId> {
        match id {
            0 => Ok(LawName::Baseline),
            1 => Ok(LawName::STsmc1),
            2 => Ok(LawName::STsmc2),
            other => Err(UnknownLawId(other)),
        }
    }
}

/// One value per law, indexed by the law itself (never by a position that reordering the laws
/// would move).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PerLaw<T> {
    pub baseline: T,
    pub s_tsmc1: T,
    pub s_tsmc2: T,
}

impl<T> PerLaw<T> {
    /// Each law's value from `f`.
    pub fn from_fn(mut f: impl FnMut(LawName) -> T) -> Self {
        PerLaw { baseline: f(LawName::Baseline), s_tsmc1: f(LawName::STsmc1), s_tsmc2: f(LawName::STsmc2) }
    }

    /// The laws with their values, in `LawName::ALL`'s order.
    pub fn iter(&self) -> impl Iterator<Item = (LawName, &T)> {
        [
            (LawName::Baseline, &self.baseline),
            (LawName::STsmc1, &self.s_tsmc1),
            (LawName::STsmc2, &self.s_tsmc2),
        ]
        .into_iter()
    }

    /// The values, mutable, in `LawName::ALL`'s order.
    pub fn values_mut(&mut self) -> impl Iterator<Item = &mut T> {
        [&mut self.baseline, &mut self.s_tsmc1, &mut self.s_tsmc2].into_iter()
    }
}

impl<T> std::ops::Index<LawName> for PerLaw<T> {
    type Output = T;
    fn index(&self, law: LawName) -> &T {
        match law {
            LawName::Baseline => &self.baseline,
            LawName::STsmc1 => &self.s_tsmc1,
            LawName::STsmc2 => &self.s_tsmc2,
        }
    }
}

impl<T> std::ops::IndexMut<LawName> for PerLaw<T> {
    fn index_mut(&mut self, law: LawName) -> &mut T {
        match law {
            LawName::Baseline => &mut self.baseline,
            LawName::STsmc1 => &mut self.s_tsmc1,
            LawName::STsmc2 => &mut self.s_tsmc2,
        }
    }
}

impl fmt::Display for LawName {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A law name that is none of the three.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown controller `{0}`; the laws are baseline, s-tsmc1, s-tsmc2")]
pub struct UnknownLawName(pub String);

impl std::str::FromStr for LawName {
    type Err = UnknownLawName;
    fn from_str(s: &str) -> Result<Self, UnknownLawName> {
        LawName::ALL.into_iter().find(|l| l.as_str() == s).ok_or_else(|| UnknownLawName(s.to_owned()))
    }
}

/// What runs the rig: one of the laws, or the supervisor choosing among them (`[supervisor]`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum ControlChoice {
    #[cfg_attr(feature = "cli", value(name = "baseline"))]
    Baseline,
    #[serde(rename = "s-tsmc1")]
    #[cfg_attr(feature = "cli", value(name = "s-tsmc1"))]
    STsmc1,
    #[serde(rename = "s-tsmc2")]
    #[cfg_attr(feature = "cli", value(name = "s-tsmc2"))]
    STsmc2,
    /// The fault supervisor: `[supervisor] nominal`, `on_fault` on a confirmed fault.
    #[cfg_attr(feature = "cli", value(name = "supervisor"))]
    Supervisor,
}

impl ControlChoice {
    pub const ALL: [ControlChoice; 4] =
        [ControlChoice::Baseline, ControlChoice::STsmc1, ControlChoice::STsmc2, ControlChoice::Supervisor];

    /// The fixed law chosen; `None` for the supervisor.
    pub fn law(self) -> Option<LawName> {
        match self {
            ControlChoice::Baseline => Some(LawName::Baseline),
            ControlChoice::STsmc1 => Some(LawName::STsmc1),
            ControlChoice::STsmc2 => Some(LawName::STsmc2),
            ControlChoice::Supervisor => None,
        }
    }

    pub fn as_str(self) -> &'static str {
        self.law().map_or("supervisor", LawName::as_str)
    }
}

impl From<LawName> for ControlChoice {
    fn from(law: LawName) -> Self {
        match law {
            LawName::Baseline => ControlChoice::Baseline,
            LawName::STsmc1 => ControlChoice::STsmc1,
            LawName::STsmc2 => ControlChoice::STsmc2,
        }
    }
}

impl fmt::Display for ControlChoice {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A controller name that is none of the laws nor the supervisor.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown controller `{0}`; the choices are baseline, s-tsmc1, s-tsmc2, supervisor")]
pub struct UnknownControlChoice(pub String);

impl std::str::FromStr for ControlChoice {
    type Err = UnknownControlChoice;
    fn from_str(s: &str) -> Result<Self, UnknownControlChoice> {
        ControlChoice::ALL
            .into_iter()
            .find(|l| l.as_str() == s)
            .ok_or_else(|| UnknownControlChoice(s.to_owned()))
    }
}

/// How the torque passes from one law to the next (hot swap, DESIGN.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Transfer {
    /// The incoming law starts from the present state; the torque is blended over some cycles.
    Bumpless,
    /// The incoming law as it is, its torque from the first cycle on.
    Hard,
}

impl fmt::Display for Transfer {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str(match self {
            Transfer::Bumpless => "bumpless",
            Transfer::Hard => "hard",
        })
    }
}
