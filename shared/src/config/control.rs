//! The controller's sections of the rig config (MODEL.md, "Parameter sets"): `[controller]`,
//! `[eso]` and `[law.<name>]`, resolved into per-joint vectors and range-checked. The controller
//! crate builds its observer and laws from these; the checks that need its math (the discretised
//! ESO's stability, a singular T) happen there, with errors of the same form.

use crate::config::check::{Checker, ConfigError, PerJoint};
pub use crate::config::choice::{
    ControlChoice, LawName, PerLaw, Transfer, UnknownControlChoice, UnknownLawId, UnknownLawName,
    MAX_BLEND_CYCLES,
};
use crate::config::supervisor::{SupervisorParams, SupervisorSection};
use crate::model::dynamics::VecN;
use serde::{Deserialize, Serialize};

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
    pub active: ControlChoice,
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

/// A thresholds file (`ftcctl calibrate`'s `thresholds.toml`): an `[eso]` table with the two
/// bands, which `--thresholds FILE` puts in place of the config's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThresholdsFile {
    pub eso: ThresholdsSection,
}

/// `[eso]` of a thresholds file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThresholdsSection {
    pub fault_lower: PerJoint,
    pub fault_upper: PerJoint,
}

impl ThresholdsFile {
    /// The config's `[eso]` with these thresholds (checked when the config is).
    pub fn apply(&self, eso: &mut EsoSection) {
        eso.fault_lower = Some(self.eso.fault_lower.clone());
        eso.fault_upper = Some(self.eso.fault_upper.clone());
    }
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
    /// The law the run starts with (the supervisor's nominal law when it is on).
    pub active: LawName,
    /// The supervisor's policy, when it runs the rig (`[controller] active = "supervisor"`).
    pub supervisor: Option<SupervisorParams>,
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

/// The controller's sections as the file has them.
#[derive(Clone, Copy, Debug)]
pub struct Sections<'a> {
    pub controller: Option<&'a ControllerSection>,
    pub eso: Option<&'a EsoSection>,
    pub law: Option<&'a LawSections>,
    pub supervisor: &'a SupervisorSection,
    pub rate_hz: f64,
}

/// The controller's parameters from its sections, checked; an error names the missing section.
pub fn resolve<const N: usize>(c: &Checker<'_>, s: Sections<'_>) -> Result<ControlParams<N>, ConfigError> {
    let missing = |s: &str| c.invalid(s, "missing", format!("a [{s}] section (see config/paper-sim.toml)"));
    let ctl = s.controller.ok_or_else(|| missing("controller"))?;
    let eso = resolve_eso(c, s.eso.ok_or_else(|| missing("eso"))?)?;
    let law = s.law.ok_or_else(|| missing("law"))?;
    check_controller(c, ctl)?;
    let supervisor = match ctl.active {
        ControlChoice::Supervisor => Some(supervised(c, s.supervisor, &eso, s.rate_hz)?),
        // The policy is checked even when off: a reload or a later run may turn it on.
        _ => s.supervisor.resolve(c, s.rate_hz).map(|_| None)?,
    };
    Ok(ControlParams {
        active: supervisor.map_or_else(|| ctl.active.law().unwrap_or(LawName::Baseline), |p| p.nominal),
        supervisor,
        guard: ctl.guard,
        velocity: ctl.velocity,
        boundary_layer: ctl.boundary_layer,
        model_mass_scale: ctl.model_mass_scale,
        rejoin_s: ctl.rejoin_s,
        blend_cycles: ctl.blend_cycles,
        eso,
        baseline: resolve_baseline(c, &law.baseline)?,
        s_tsmc1: resolve_s_tsmc1(c, &law.s_tsmc1)?,
        s_tsmc2: resolve_s_tsmc2(c, &law.s_tsmc2)?,
    })
}

/// The supervisor's policy; it needs the ESO's thresholds to detect anything.
fn supervised<const N: usize>(
    c: &Checker<'_>,
    section: &SupervisorSection,
    eso: &EsoParams<N>,
    rate_hz: f64,
) -> Result<SupervisorParams, ConfigError> {
    for (key, set) in
        [("eso.fault_lower", eso.fault_lower.is_some()), ("eso.fault_upper", eso.fault_upper.is_some())]
    {
        if !set {
            return Err(c.invalid(
                key,
                "missing",
                "per-joint thresholds on φ̂ while the supervisor runs the rig (ftcctl calibrate writes them; pass them with --thresholds FILE)",
            ));
        }
    }
    section.resolve(c, rate_hz)
}

fn check_controller(c: &Checker<'_>, ctl: &ControllerSection) -> Result<(), ConfigError> {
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
    )
}

fn resolve_eso<const N: usize>(c: &Checker<'_>, eso: &EsoSection) -> Result<EsoParams<N>, ConfigError> {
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
    Ok(EsoParams { alpha: eso.alpha, epsilon: eso.epsilon, lpf_v: eso.lpf_v, fault_upper, fault_lower })
}

fn resolve_baseline<const N: usize>(
    c: &Checker<'_>,
    b: &BaselineSection,
) -> Result<BaselineParams<N>, ConfigError> {
    c.positive("law.baseline.u_s", b.u_s)?;
    Ok(BaselineParams {
        c: c.per_joint("law.baseline.c", &b.c, positive, "> 0")?,
        k1: c.per_joint("law.baseline.k1", &b.k1, positive, "> 0")?,
        u_s: b.u_s,
        lambda: c.per_joint("law.baseline.lambda", &b.lambda, exponent, "0 < Λ < 1")?,
    })
}

fn resolve_s_tsmc1<const N: usize>(
    c: &Checker<'_>,
    s1: &STsmc1Section,
) -> Result<STsmc1Params<N>, ConfigError> {
    c.positive("law.s-tsmc1.u_s", s1.u_s)?;
    Ok(STsmc1Params {
        psi: c.per_joint("law.s-tsmc1.psi", &s1.psi, positive, "> 0")?,
        alpha: c.per_joint("law.s-tsmc1.alpha", &s1.alpha, positive, "> 0")?,
        beta: c.per_joint("law.s-tsmc1.beta", &s1.beta, positive, "> 0")?,
        lambda: c.per_joint("law.s-tsmc1.lambda", &s1.lambda, exponent, "0 < Λ < 1")?,
        u_s: s1.u_s,
        gamma: c.per_joint("law.s-tsmc1.gamma", &s1.gamma, positive, "> 0")?,
        k1: c.per_joint("law.s-tsmc1.k1", &s1.k1, positive, "> 0")?,
    })
}

fn resolve_s_tsmc2<const N: usize>(
    c: &Checker<'_>,
    s2: &STsmc2Section,
) -> Result<STsmc2Params<N>, ConfigError> {
    c.positive("law.s-tsmc2.u_s", s2.u_s)?;
    Ok(STsmc2Params {
        psi: c.per_joint("law.s-tsmc2.psi", &s2.psi, positive, "> 0")?,
        lambda: c.per_joint("law.s-tsmc2.lambda", &s2.lambda, exponent, "0 < Λ < 1")?,
        c: c.per_joint("law.s-tsmc2.c", &s2.c, positive, "> 0")?,
        u_s: s2.u_s,
        k1: c.per_joint("law.s-tsmc2.k1", &s2.k1, positive, "> 0")?,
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
