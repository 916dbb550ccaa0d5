//! Actuator faults (MODEL.md, Eq. 4–5 and Eq. 34): per joint, from an onset time on, a loss of
//! effectiveness ρ(t) and an additive fault f(t) (N·m), so the joint receives (1 − ρ)τ + f.

use crate::model::dynamics::VecN;
use crate::model::expression::Signal;

/// One fault on one joint.
#[derive(Clone, Debug, PartialEq)]
pub struct Fault {
    /// Joint index, 0-based.
    pub joint: usize,
    pub onset_s: f64,
    /// The fault ends here (a transient fault); `None`: it lasts to the end of the run.
    pub until_s: Option<f64>,
    /// Loss of effectiveness ρ(t); checked to stay below 1.
    pub rho: Signal,
    /// Additive fault f(t) in N·m.
    pub bias_nm: Signal,
}

impl Fault {
    /// True from the onset until the fault ends.
    pub fn is_active(&self, t: f64) -> bool {
        t >= self.onset_s && self.until_s.is_none_or(|u| t < u)
    }
}

/// All faults of a scenario; several on one joint add up.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FaultSchedule {
    pub faults: Vec<Fault>,
}

impl FaultSchedule {
    /// ρ(t) per joint.
    pub fn rho<const N: usize>(&self, t: f64) -> VecN<N> {
        self.sum(t, |f| &f.rho)
    }

    /// f(t) per joint (N·m).
    pub fn bias_nm<const N: usize>(&self, t: f64) -> VecN<N> {
        self.sum(t, |f| &f.bias_nm)
    }

    /// The torque the joints receive when the drive applies `tau`: (I − ρ(t))τ + f(t).
    pub fn apply<const N: usize>(&self, t: f64, tau: &VecN<N>) -> VecN<N> {
        let rho = self.rho::<N>(t);
        tau - rho.component_mul(tau) + self.bias_nm::<N>(t)
    }

    /// How many faults act on each joint at `t` (saturating at 255): what a recording shows of
    /// the schedule, so an injection or a clear can be found by its cycle (no allocation).
    pub fn active_per_joint<const N: usize>(&self, t: f64) -> [u8; N] {
        let mut n = [0u8; N];
        for f in self.faults.iter().filter(|f| f.is_active(t) && f.joint < N) {
            n[f.joint] = n[f.joint].saturating_add(1);
        }
        n
    }

    /// The first onset, if any fault is scheduled.
    pub fn first_onset_s(&self) -> Option<f64> {
        self.faults.iter().map(|f| f.onset_s).reduce(f64::min)
    }

    fn sum<const N: usize>(&self, t: f64, pick: impl Fn(&Fault) -> &Signal) -> VecN<N> {
        let mut v = VecN::zeros();
        for f in self.faults.iter().filter(|f| f.is_active(t) && f.joint < N) {
            v[f.joint] += pick(f).value(t);
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::expression::{Num, Term};
    use std::f64::consts::PI;

    /// The paper's Eq. 34: ρ2 = 0.4 sin(πt), f2 = −80 sin(πt/2) for t ≥ 5 s.
    fn eq34() -> FaultSchedule {
        FaultSchedule {
            faults: vec![Fault {
                joint: 1,
                onset_s: 5.0,
                until_s: None,
                rho: Signal(vec![Term::Sin { amplitude: Num(0.4), omega: Num(PI), phase: Num(0.0) }]),
                bias_nm: Signal(vec![Term::Sin {
                    amplitude: Num(-80.0),
                    omega: Num(PI / 2.0),
                    phase: Num(0.0),
                }]),
            }],
        }
    }

    #[test]
    fn the_faults_acting_are_counted_per_joint_from_onset_to_end() {
        let mut s = eq34();
        let mut transient = s.faults[0].clone();
        (transient.onset_s, transient.until_s) = (6.0, Some(7.0));
        s.faults.push(transient);
        assert_eq!(s.active_per_joint::<3>(4.99), [0, 0, 0]);
        assert_eq!(s.active_per_joint::<3>(5.0), [0, 1, 0]);
        assert_eq!(s.active_per_joint::<3>(6.5), [0, 2, 0]);
        assert_eq!(s.active_per_joint::<3>(7.0), [0, 1, 0]);
    }

    #[test]
    fn eq34_values() {
        let s = eq34();
        assert_eq!(s.rho::<3>(4.99), VecN::<3>::zeros());
        assert_eq!(s.bias_nm::<3>(4.99), VecN::<3>::zeros());
        for &t in &[5.0, 5.25, 5.5, 6.0, 7.3, 12.0] {
            let rho = s.rho::<3>(t);
            let f = s.bias_nm::<3>(t);
            assert!((rho[1] - 0.4 * (PI * t).sin()).abs() < 1e-12);
            assert!((f[1] + 80.0 * (PI * t / 2.0).sin()).abs() < 1e-12);
            assert_eq!((rho[0], rho[2], f[0], f[2]), (0.0, 0.0, 0.0, 0.0));
        }
        assert!((s.bias_nm::<3>(5.0)[1] + 80.0).abs() < 1e-9, "f2 jumps to -80 at onset");
        assert!((s.rho::<3>(5.5)[1] + 0.4).abs() < 1e-12, "ρ2 is negative half the time");
        let tau = VecN::<3>::new(1.0, 100.0, 1.0);
        let got = s.apply(5.5, &tau);
        assert!((got[1] - (1.4 * 100.0 - 80.0 * (PI * 5.5 / 2.0).sin())).abs() < 1e-9);
    }
}
