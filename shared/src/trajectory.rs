//! Desired joint trajectories as data (MODEL.md, Eq. 32 and Eq. 39): one signal per joint, with
//! analytic q̇_d and q̈_d.

use crate::dynamics::VecN;
use crate::signal::Signal;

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
