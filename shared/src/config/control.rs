//! The controller's sections of the rig config (MODEL.md, "Parameter sets"): `[controller]`,
//! `[eso]` and `[law.<name>]`, resolved into per-joint vectors and range-checked. The controller
//! crate builds its observer and laws from these; the checks that need its math (the discretised
//! ESO's stability, a singular T) happen there, with errors of the same form.

use crate::config::check::{Checker, ConfigError, PerJoint};
use crate::model::dynamics::VecN;
use serde::{Deserialize, Serialize};
use std::fmt;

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

/// How the singular term Λ|x|^(Λ−I)·ẋ is made finite (MODEL.md, "The three control laws").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum Guard {
    /// Remark 2: g = Λ·min(|x|^(Λ−I), u_s)·ẋ.
    #[default]
    Power,
    /// Eq. 37, symmetric: g = clamp(Λ|x|^(Λ−I)·ẋ, −u_s, u_s), 0 where ẋ = 0.
    Product,
}

/// Where ė's velocity comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum VelocitySource {
    /// Backward difference of the encoder angle.
    #[default]
    Encoder,
    /// The ESO's x̂2.
    Eso,
}

/// `[controller]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSection {
    pub active: LawName,
    #[serde(default)]
    pub guard: Guard,
    #[serde(default)]
    pub velocity: VelocitySource,
    /// λ of sat(S), Eq. 38.
    #[serde(default = "default_boundary_layer")]
    pub boundary_layer: f64,
    /// Nominal-model mismatch for robustness studies: the controller's link masses are the
    /// URDF's times this (1 = exact model).
    #[serde(default = "one")]
    pub model_mass_scale: f64,
    /// Start-up and resume join the trajectory over this long (quintic blend).
    #[serde(default = "default_rejoin")]
    pub rejoin_s: f64,
    /// A bumpless switch blends the torque from the outgoing to the incoming law over this many
    /// cycles (hot swap).
    #[serde(default = "default_blend_cycles")]
    pub blend_cycles: u32,
}

fn default_blend_cycles() -> u32 {
    25
}

/// The longest blend a switch may ask for.
pub const MAX_BLEND_CYCLES: u32 = 10_000;

fn default_rejoin() -> f64 {
    2.0
}

/// `[eso]` (Eq. 8, Eq. 44, Section 6.2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EsoSection {
    pub alpha: [f64; 3],
    pub epsilon: f64,
    /// Low-pass weight v of Eq. 44 (1 = off).
    #[serde(default = "one")]
    pub lpf_v: f64,
    /// Fault detection: φ̂ above this raises the fault flag.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault_upper: Option<PerJoint>,
    /// Fault detection: φ̂ below this raises the fault flag.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault_lower: Option<PerJoint>,
}

/// `[law.baseline]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineSection {
    pub c: PerJoint,
    pub k1: PerJoint,
    pub u_s: f64,
    pub lambda: PerJoint,
}

/// `[law.s-tsmc1]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct STsmc1Section {
    pub psi: PerJoint,
    pub alpha: PerJoint,
    pub beta: PerJoint,
    pub lambda: PerJoint,
    pub u_s: f64,
    pub gamma: PerJoint,
    pub k1: PerJoint,
}

/// `[law.s-tsmc2]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct STsmc2Section {
    pub psi: PerJoint,
    pub lambda: PerJoint,
    pub c: PerJoint,
    pub u_s: f64,
    pub k1: PerJoint,
}

/// `[law]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LawSections {
    pub baseline: BaselineSection,
    #[serde(rename = "s-tsmc1")]
    pub s_tsmc1: STsmc1Section,
    #[serde(rename = "s-tsmc2")]
    pub s_tsmc2: STsmc2Section,
}

fn default_boundary_layer() -> f64 {
    1.7
}
fn one() -> f64 {
    1.0
}

/// Resolved ESO parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EsoParams<const N: usize> {
    pub alpha: [f64; 3],
    pub epsilon: f64,
    pub lpf_v: f64,
    pub fault_upper: Option<VecN<N>>,
    pub fault_lower: Option<VecN<N>>,
}

/// Resolved baseline parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaselineParams<const N: usize> {
    pub c: VecN<N>,
    pub k1: VecN<N>,
    pub u_s: f64,
    pub lambda: VecN<N>,
}

/// Resolved S-TSMC1 parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct STsmc1Params<const N: usize> {
    pub psi: VecN<N>,
    pub alpha: VecN<N>,
    pub beta: VecN<N>,
    pub lambda: VecN<N>,
    pub u_s: f64,
    pub gamma: VecN<N>,
    pub k1: VecN<N>,
}

/// Resolved S-TSMC2 parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct STsmc2Params<const N: usize> {
    pub psi: VecN<N>,
    pub lambda: VecN<N>,
    pub c: VecN<N>,
    pub u_s: f64,
    pub k1: VecN<N>,
}

/// Everything the controller needs from the config.
#[derive(Clone, Debug, PartialEq)]
pub struct ControlParams<const N: usize> {
    pub active: LawName,
    pub guard: Guard,
    pub velocity: VelocitySource,
    pub boundary_layer: f64,
    pub model_mass_scale: f64,
    pub rejoin_s: f64,
    pub blend_cycles: u32,
    pub eso: EsoParams<N>,
    pub baseline: BaselineParams<N>,
    pub s_tsmc1: STsmc1Params<N>,
    pub s_tsmc2: STsmc2Params<N>,
}

fn positive(x: f64) -> bool {
    x > 0.0
}

fn exponent(x: f64) -> bool {
    x > 0.0 && x < 1.0
}

/// The controller's parameters from its sections, checked; an error names the missing section.
pub fn resolve<const N: usize>(
    c: &Checker<'_>,
    ctl: Option<&ControllerSection>,
    eso: Option<&EsoSection>,
    law: Option<&LawSections>,
) -> Result<ControlParams<N>, ConfigError> {
    let missing = |s: &str| c.invalid(s, "missing", format!("a [{s}] section (see config/paper-sim.toml)"));
    let ctl = ctl.ok_or_else(|| missing("controller"))?;
    let eso = eso.ok_or_else(|| missing("eso"))?;
    let law = law.ok_or_else(|| missing("law"))?;

    c.positive("controller.boundary_layer", ctl.boundary_layer)?;
    c.positive("controller.model_mass_scale", ctl.model_mass_scale)?;
    c.require(
        "controller.rejoin_s",
        ctl.rejoin_s,
        ctl.rejoin_s > 0.0 && ctl.rejoin_s <= 60.0,
        "0 < rejoin ≤ 60 s",
    )?;
    c.require(
        "controller.blend_cycles",
        f64::from(ctl.blend_cycles),
        (1..=MAX_BLEND_CYCLES).contains(&ctl.blend_cycles),
        "1 ≤ blend_cycles ≤ 10000",
    )?;

    let [a1, a2, a3] = eso.alpha;
    for (i, a) in eso.alpha.iter().enumerate() {
        c.positive(&format!("eso.alpha[{i}]"), *a)?;
    }
    c.require(
        "eso.alpha",
        a1 * a2 - a3,
        a1 * a2 > a3,
        "s³ + α1 s² + α2 s + α3 Hurwitz: α1·α2 > α3 (the value shown is α1·α2 − α3)",
    )?;
    c.open_unit("eso.epsilon", eso.epsilon)?;
    c.require("eso.lpf_v", eso.lpf_v, eso.lpf_v > 0.0 && eso.lpf_v <= 1.0, "0 < v ≤ 1 (1 = no filter)")?;
    let finite = |_: f64| true;
    let fault_upper =
        eso.fault_upper.as_ref().map(|v| c.per_joint("eso.fault_upper", v, finite, "finite")).transpose()?;
    let fault_lower =
        eso.fault_lower.as_ref().map(|v| c.per_joint("eso.fault_lower", v, finite, "finite")).transpose()?;
    if let (Some(u), Some(l)) = (fault_upper, fault_lower) {
        for i in 0..N {
            c.require(&format!("eso.fault_lower[{i}]"), l[i], l[i] < u[i], "lower < upper threshold")?;
        }
    }

    let b = &law.baseline;
    c.positive("law.baseline.u_s", b.u_s)?;
    let baseline = BaselineParams {
        c: c.per_joint("law.baseline.c", &b.c, positive, "> 0")?,
        k1: c.per_joint("law.baseline.k1", &b.k1, positive, "> 0")?,
        u_s: b.u_s,
        lambda: c.per_joint("law.baseline.lambda", &b.lambda, exponent, "0 < Λ < 1")?,
    };
    let s1 = &law.s_tsmc1;
    c.positive("law.s-tsmc1.u_s", s1.u_s)?;
    let s_tsmc1 = STsmc1Params {
        psi: c.per_joint("law.s-tsmc1.psi", &s1.psi, positive, "> 0")?,
        alpha: c.per_joint("law.s-tsmc1.alpha", &s1.alpha, positive, "> 0")?,
        beta: c.per_joint("law.s-tsmc1.beta", &s1.beta, positive, "> 0")?,
        lambda: c.per_joint("law.s-tsmc1.lambda", &s1.lambda, exponent, "0 < Λ < 1")?,
        u_s: s1.u_s,
        gamma: c.per_joint("law.s-tsmc1.gamma", &s1.gamma, positive, "> 0")?,
        k1: c.per_joint("law.s-tsmc1.k1", &s1.k1, positive, "> 0")?,
    };
    let s2 = &law.s_tsmc2;
    c.positive("law.s-tsmc2.u_s", s2.u_s)?;
    let s_tsmc2 = STsmc2Params {
        psi: c.per_joint("law.s-tsmc2.psi", &s2.psi, positive, "> 0")?,
        lambda: c.per_joint("law.s-tsmc2.lambda", &s2.lambda, exponent, "0 < Λ < 1")?,
        c: c.per_joint("law.s-tsmc2.c", &s2.c, positive, "> 0")?,
        u_s: s2.u_s,
        k1: c.per_joint("law.s-tsmc2.k1", &s2.k1, positive, "> 0")?,
    };
    Ok(ControlParams {
        active: ctl.active,
        guard: ctl.guard,
        velocity: ctl.velocity,
        boundary_layer: ctl.boundary_layer,
        model_mass_scale: ctl.model_mass_scale,
        rejoin_s: ctl.rejoin_s,
        blend_cycles: ctl.blend_cycles,
        eso: EsoParams { alpha: eso.alpha, epsilon: eso.epsilon, lpf_v: eso.lpf_v, fault_upper, fault_lower },
        baseline,
        s_tsmc1,
        s_tsmc2,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_codes_and_per_law_values_follow_the_law_not_a_position() {
        for law in LawName::ALL {
            assert_eq!(LawName::try_from(law.id()), Ok(law));
        }
        assert_eq!(LawName::try_from(3), Err(UnknownLawId(3)));
        let mut per = PerLaw::from_fn(|l| l.as_str().len());
        per[LawName::STsmc2] += 10;
        assert_eq!((per[LawName::Baseline], per[LawName::STsmc1], per[LawName::STsmc2]), (8, 7, 17));
        assert_eq!(per.iter().map(|(l, _)| l).collect::<Vec<_>>(), LawName::ALL);
    }
}
