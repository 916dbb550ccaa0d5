//! Desired joint trajectories as data (MODEL.md, Eq. 32 and Eq. 39): one signal per joint, with
//! analytic q̇_d and q̈_d.

use crate::model::dynamics::VecN;
use crate::model::expression::Signal;

/// q_d(t), q̇_d(t), q̈_d(t).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Desired<const N: usize> {
    pub q: VecN<N>,
    pub qd: VecN<N>,
    pub qdd: VecN<N>,
}

/// One signal per joint.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory<const N: usize> {
    pub joints: [Signal; N],
}

impl<const N: usize> Trajectory<N> {
    /// The desired state at `t` (no allocation).
    pub fn at(&self, t: f64) -> Desired<N> {
        let mut d = Desired { q: VecN::zeros(), qd: VecN::zeros(), qdd: VecN::zeros() };
        for (i, s) in self.joints.iter().enumerate() {
            let v = s.eval(t);
            (d.q[i], d.qd[i], d.qdd[i]) = (v.value, v.rate, v.accel);
        }
        d
    }
}

/// Joining the trajectory from wherever the arm is (DESIGN.md, "Safe stop, trips and resume"):
/// the reference is q_d(t) + (1 − s(τ))·Δq + T·g(τ)·Δv, with Δq, Δv the arm's offsets from the
/// trajectory at the start, τ = (t − t_start)/T, s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and
/// g(τ) = τ − 6τ³ + 8τ⁴ − 3τ⁵ (g(0) = 0, g'(0) = 1, zero value, slope and curvature at τ = 1).
/// So the reference starts at the arm's position and velocity, meets the trajectory with
/// continuous acceleration, and an arm already on the trajectory sees no change. Used by the
/// controller and by the bridge's following-error trip, so both mean the same reference.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rejoin<const N: usize> {
    pub t_start: f64,
    pub offset: VecN<N>,
    pub velocity_offset: VecN<N>,
    pub duration_s: f64,
}

impl<const N: usize> Rejoin<N> {
    /// Starts at `t` from the measured `q`, `qd`.
    pub fn start(trajectory: &Trajectory<N>, t: f64, q: &VecN<N>, qd: &VecN<N>, duration_s: f64) -> Self {
        let d = trajectory.at(t);
        Rejoin { t_start: t, offset: q - d.q, velocity_offset: qd - d.qd, duration_s }
    }

    /// The blended reference at `t`.
    pub fn apply(&self, d: &Desired<N>, t: f64) -> Desired<N> {
        let tau = ((t - self.t_start) / self.duration_s).clamp(0.0, 1.0);
        if tau >= 1.0 {
            return *d;
        }
        let big_t = self.duration_s;
        let (t2, t3) = (tau * tau, tau * tau * tau);
        let s = t3 * (10.0 - 15.0 * tau + 6.0 * t2);
        let sd = 30.0 * t2 * (1.0 - tau) * (1.0 - tau) / big_t;
        let sdd = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / (big_t * big_t);
        let g = tau - 6.0 * t3 + 8.0 * t2 * t2 - 3.0 * t2 * t3;
        let gd = 1.0 - 18.0 * t2 + 32.0 * t3 - 15.0 * t2 * t2;
        let gdd = (-36.0 * tau + 96.0 * t2 - 60.0 * t3) / big_t;
        let (dq, dv) = (&self.offset, &self.velocity_offset);
        Desired {
            q: d.q + (1.0 - s) * dq + (big_t * g) * dv,
            qd: d.qd - sd * dq + gd * dv,
            qdd: d.qdd - sdd * dq + gdd * dv,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::expression::{Num, Signal, Term};

    fn traj() -> Trajectory<1> {
        Trajectory {
            joints: [Signal(vec![Term::Sin { amplitude: Num(0.5), omega: Num(1.0), phase: Num(0.0) }])],
        }
    }

    #[test]
    fn rejoin_starts_at_the_arm_and_ends_on_the_trajectory_smoothly() {
        let tr = traj();
        let q = VecN::<1>::new(0.3);
        let r = Rejoin::start(&tr, 2.0, &q, &VecN::<1>::zeros(), 1.5);
        let at = |t: f64| r.apply(&tr.at(t), t);
        assert!((at(2.0).q[0] - 0.3).abs() < 1e-15, "starts where the arm is");
        assert!(at(2.0).qd[0].abs() < 1e-12, "and as fast as the arm: at rest, got {}", at(2.0).qd[0]);
        assert!((at(2.0).qdd[0] - tr.at(2.0).qdd[0]).abs() < 1e-12);
        assert_eq!(at(3.5), tr.at(3.5), "on the trajectory at the end");
        // The reference's derivatives are those of its position (finite differences).
        let h = 1e-6;
        for t in [2.3, 2.75, 3.2] {
            let (a, b, c) = (at(t - h), at(t), at(t + h));
            assert!(((c.q[0] - a.q[0]) / (2.0 * h) - b.qd[0]).abs() < 1e-6);
            assert!(((c.qd[0] - a.qd[0]) / (2.0 * h) - b.qdd[0]).abs() < 1e-5);
        }
    }

    #[test]
    fn an_arm_on_the_trajectory_sees_no_change() {
        let tr = traj();
        let d = tr.at(1.0);
        let r = Rejoin::start(&tr, 1.0, &d.q, &d.qd, 2.0);
        for t in [1.0, 1.5, 2.9] {
            assert_eq!(r.apply(&tr.at(t), t), tr.at(t));
        }
    }
}
