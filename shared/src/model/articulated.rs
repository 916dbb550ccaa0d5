//! Featherstone's articulated-body algorithm (ABA; *Rigid Body Dynamics Algorithms*, 2008, Table
//! 7.1) for a chain of revolute joints: q̈ from τ in three passes over the bodies, without forming
//! M(q). Every spatial quantity is in the base frame about its origin (Featherstone §7.3's
//! variant), so the inward pass sums inertias without moving them between frames: for three
//! joints that is what makes it cheaper than CRBA + RNEA + Cholesky. Spatial vectors are
//! (angular, linear) pairs; gravity enters as the base's acceleration, as in `dynamics.rs`.

use crate::model::dynamics::{Kinematics, NotPositiveDefinite, VecN};
use crate::model::robot::Chain;
use nalgebra::{Matrix3, Vector3};

/// A spatial motion or force: (angular, linear).
type Spatial = (Vector3<f64>, Vector3<f64>);

/// A spatial inertia about the base's origin, in blocks [[A, B], [Bᵀ, C]].
#[derive(Clone, Copy, Debug)]
struct Inertia {
    a: Matrix3<f64>,
    b: Matrix3<f64>,
    c: Matrix3<f64>,
}

impl Inertia {
    /// A rigid body of mass `m`, centre of mass `com` and rotational inertia `at_com` about it.
    fn rigid(m: f64, com: &Vector3<f64>, at_com: &Matrix3<f64>) -> Self {
        // −c×c× = (c·c)1 − c cᵀ: the parallel-axis term without a matrix product.
        let shift = Matrix3::from_diagonal_element(com.norm_squared()) - com * com.transpose();
        Inertia { a: at_com + m * shift, b: m * com.cross_matrix(), c: Matrix3::from_diagonal_element(m) }
    }

    /// The momentum (or force) `I · (w, v)`.
    fn apply(&self, (w, v): &Spatial) -> Spatial {
        (self.a * w + self.b * v, self.b.transpose() * w + self.c * v)
    }

    /// `I − U Uᵀ / d`: what the body's articulated inertia hands to its parent.
    fn less(&self, (un, uf): &Spatial, d: f64) -> Self {
        Inertia {
            a: self.a - un * un.transpose() / d,
            b: self.b - un * uf.transpose() / d,
            c: self.c - uf * uf.transpose() / d,
        }
    }
}

/// `m × n` of two spatial motions.
fn cross_motion((w, v): &Spatial, (w2, v2): &Spatial) -> Spatial {
    (w.cross(w2), w.cross(v2) + v.cross(w2))
}

/// `m ×* f` of a motion and a force.
fn cross_force((w, v): &Spatial, (n, f): &Spatial) -> Spatial {
    (w.cross(n) + v.cross(f), w.cross(f))
}

/// The pairing `m · f` of a motion and a force.
fn dot((w, v): &Spatial, (n, f): &Spatial) -> f64 {
    w.dot(n) + v.dot(f)
}

impl<const N: usize> Chain<N> {
    /// The q̈ of [`Chain::forward_dynamics`] by the articulated-body algorithm: O(N), no M formed;
    /// the cross-check of the plant's path, and the faster route for long chains.
    pub fn forward_dynamics_aba(
        &self,
        q: &VecN<N>,
        qd: &VecN<N>,
        tau: &VecN<N>,
    ) -> Result<VecN<N>, NotPositiveDefinite> {
        aba(self, &self.kinematics(q), qd, tau)
    }
}

/// q̈ of M(q)q̈ + h(q, q̇) = τ at the poses `k`; an articulated inertia that is not positive
/// along its joint's axis (a broken model or a non-finite state) is refused.
fn aba<const N: usize>(
    chain: &Chain<N>,
    k: &Kinematics<N>,
    qd: &VecN<N>,
    tau: &VecN<N>,
) -> Result<VecN<N>, NotPositiveDefinite> {
    let zero = (Vector3::zeros(), Vector3::zeros());
    let mut inertia = [Inertia { a: Matrix3::zeros(), b: Matrix3::zeros(), c: Matrix3::zeros() }; N];
    let (mut axis, mut product, mut bias) = ([zero; N], [zero; N], [zero; N]);
    // Outward: each joint's axis S_i, velocity v_i, velocity-product c_i and bias force p_i.
    let (mut rot, mut origin) = (Matrix3::identity(), Vector3::zeros());
    let mut vel = zero;
    for (i, b) in chain.bodies.iter().enumerate() {
        origin += rot * k.pos[i];
        rot *= k.rot[i];
        let z = rot * b.axis;
        axis[i] = (z, origin.cross(&z));
        let joint = (axis[i].0 * qd[i], axis[i].1 * qd[i]);
        product[i] = cross_motion(&vel, &joint);
        vel = (vel.0 + joint.0, vel.1 + joint.1);
        let at_com = rot * b.inertia_com * rot.transpose();
        inertia[i] = Inertia::rigid(b.mass_kg, &(origin + rot * b.com_m), &at_com);
        bias[i] = cross_force(&vel, &inertia[i].apply(&vel));
    }
    // Inward: articulated inertias and bias forces, each summed into its parent's.
    let (mut big_u, mut d, mut u) = ([zero; N], [0.0; N], [0.0; N]);
    for i in (0..N).rev() {
        big_u[i] = inertia[i].apply(&axis[i]);
        d[i] = dot(&axis[i], &big_u[i]);
        if !(d[i] > 0.0) {
            return Err(NotPositiveDefinite);
        }
        u[i] = tau[i] - dot(&axis[i], &bias[i]);
        if i == 0 {
            break;
        }
        let handed = inertia[i].less(&big_u[i], d[i]);
        let (cn, cf) = handed.apply(&product[i]);
        let (un, uf) = big_u[i];
        let s = u[i] / d[i];
        bias[i - 1].0 += bias[i].0 + cn + un * s;
        bias[i - 1].1 += bias[i].1 + cf + uf * s;
        let parent = &mut inertia[i - 1];
        (parent.a, parent.b, parent.c) = (parent.a + handed.a, parent.b + handed.b, parent.c + handed.c);
    }
    // Outward: accelerations, gravity as the base's.
    let mut qdd = VecN::zeros();
    let mut acc = (Vector3::zeros(), -chain.gravity);
    for i in 0..N {
        acc = (acc.0 + product[i].0, acc.1 + product[i].1);
        qdd[i] = (u[i] - dot(&acc, &big_u[i])) / d[i];
        acc = (acc.0 + axis[i].0 * qdd[i], acc.1 + axis[i].1 * qdd[i]);
    }
    Ok(qdd)
}
