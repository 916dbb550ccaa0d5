//! Rigid-body dynamics of a serial chain (MODEL.md, Eq. 5): the mass matrix M(q) by the composite
//! rigid body algorithm, the bias h = C(q,q̇)q̇ + G(q) and G(q) by recursive Newton–Euler, and
//! forward dynamics q̈ = M⁻¹(τ − h) by Cholesky (the plant's path) or by Featherstone's
//! articulated-body algorithm (`articulated.rs`, its cross-check). Fixed-size nalgebra types only:
//! no heap allocation per call.
//!
//! Frames: body i's frame is its joint frame; `R_i` maps body-i vectors into body i−1 (the base
//! for i = 0) and `p_i` is body i's origin in body i−1.

use crate::model::robot::Chain;
use nalgebra::{Cholesky, Matrix3, SMatrix, SVector, Vector3};

pub type VecN<const N: usize> = SVector<f64, N>;
pub type MatN<const N: usize> = SMatrix<f64, N, N>;

/// The pose of every body at one q.
#[derive(Clone, Copy, Debug)]
pub struct Kinematics<const N: usize> {
    /// `R_i`: body-i vectors into body i−1.
    pub(crate) rot: [Matrix3<f64>; N],
    /// `p_i`: body i's origin in body i−1.
    pub(crate) pos: [Vector3<f64>; N],
}

/// M(q) was not positive definite (a broken model or a NaN state).
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("mass matrix is not positive definite (non-physical model or non-finite state)")]
pub struct NotPositiveDefinite;

impl<const N: usize> Chain<N> {
    /// Body poses at `q`.
    pub fn kinematics(&self, q: &VecN<N>) -> Kinematics<N> {
        let mut rot = [Matrix3::identity(); N];
        let mut pos = [Vector3::zeros(); N];
        for (i, b) in self.bodies.iter().enumerate() {
            let (s, c) = q[i].sin_cos();
            rot[i] = b.origin_rotation * axis_rotation(&b.axis, s, c);
            pos[i] = b.origin_position;
        }
        Kinematics { rot, pos }
    }

    /// Inverse dynamics τ = M(q)q̈ + C(q,q̇)q̇ + G(q) by recursive Newton–Euler.
    pub fn rnea(&self, q: &VecN<N>, qd: &VecN<N>, qdd: &VecN<N>) -> VecN<N> {
        self.rnea_at(&self.kinematics(q), qd, qdd, true)
    }

    /// h(q, q̇) = C(q,q̇)q̇ + G(q).
    pub fn bias(&self, q: &VecN<N>, qd: &VecN<N>) -> VecN<N> {
        self.rnea_at(&self.kinematics(q), qd, &VecN::zeros(), true)
    }

    /// G(q).
    pub fn gravity_torque(&self, q: &VecN<N>) -> VecN<N> {
        self.rnea_at(&self.kinematics(q), &VecN::zeros(), &VecN::zeros(), true)
    }

    /// M(q) by the composite rigid body algorithm.
    pub fn mass_matrix(&self, q: &VecN<N>) -> MatN<N> {
        self.mass_matrix_at(&self.kinematics(q))
    }

    /// M(q) and h(q, q̇) sharing one kinematics pass: what a control step needs.
    pub fn mass_and_bias(&self, q: &VecN<N>, qd: &VecN<N>) -> (MatN<N>, VecN<N>) {
        let k = self.kinematics(q);
        (self.mass_matrix_at(&k), self.rnea_at(&k, qd, &VecN::zeros(), true))
    }

    /// q̈ = M⁻¹(τ − h) (CRBA, RNEA and Cholesky): what the plant integrates. For three joints
    /// this is faster than the articulated-body algorithm (docs/benchmarks.md, "Forward dynamics").
    pub fn forward_dynamics(
        &self,
        q: &VecN<N>,
        qd: &VecN<N>,
        tau: &VecN<N>,
    ) -> Result<VecN<N>, NotPositiveDefinite> {
        let (m, h) = self.mass_and_bias(q, qd);
        let chol = Cholesky::new(m).ok_or(NotPositiveDefinite)?;
        Ok(chol.solve(&(tau - h)))
    }

    /// Kinetic energy ½ q̇ᵀ M q̇ (J).
    pub fn kinetic_energy(&self, q: &VecN<N>, qd: &VecN<N>) -> f64 {
        0.5 * qd.dot(&(self.mass_matrix(q) * qd))
    }

    /// Potential energy −Σ mᵢ g·cᵢ of the bodies' centres of mass in the base frame (J).
    pub fn potential_energy(&self, q: &VecN<N>) -> f64 {
        let k = self.kinematics(q);
        let (mut rot, mut pos) = (Matrix3::identity(), Vector3::zeros());
        let mut v = 0.0;
        for (i, b) in self.bodies.iter().enumerate() {
            pos += rot * k.pos[i];
            rot *= k.rot[i];
            v -= b.mass_kg * self.gravity.dot(&(pos + rot * b.com_m));
        }
        v
    }

    fn rnea_at(&self, k: &Kinematics<N>, qd: &VecN<N>, qdd: &VecN<N>, gravity: bool) -> VecN<N> {
        let mut force = [Vector3::zeros(); N];
        let mut moment = [Vector3::zeros(); N];
        let (mut w, mut wd) = (Vector3::zeros(), Vector3::zeros());
        // The base accelerates upwards at g: gravity for free in every body.
        let mut a = if gravity { -self.gravity } else { Vector3::zeros() };
        for (i, b) in self.bodies.iter().enumerate() {
            let rt = k.rot[i].transpose();
            let p = &k.pos[i];
            a = rt * (a + wd.cross(p) + w.cross(&w.cross(p)));
            let w_in = rt * w;
            let spin = b.axis * qd[i];
            w = w_in + spin;
            wd = rt * wd + b.axis * qdd[i] + w_in.cross(&spin);
            let c = &b.com_m;
            let a_com = a + wd.cross(c) + w.cross(&w.cross(c));
            force[i] = b.mass_kg * a_com;
            moment[i] = b.inertia_com * wd + w.cross(&(b.inertia_com * w)) + c.cross(&force[i]);
        }
        let mut tau = VecN::zeros();
        let (mut f, mut n) = (Vector3::zeros(), Vector3::zeros());
        for i in (0..N).rev() {
            // (f, n) are what body i+1 takes from body i, already in body i's frame.
            f += force[i];
            n += moment[i];
            tau[i] = self.bodies[i].axis.dot(&n);
            let (r, p) = (&k.rot[i], &k.pos[i]);
            f = r * f;
            n = r * n + p.cross(&f);
        }
        tau
    }

    fn mass_matrix_at(&self, k: &Kinematics<N>) -> MatN<N> {
        // Composite inertia of bodies i..N about body i's origin: mass, first moment, inertia.
        let mut mass = [0.0; N];
        let mut first = [Vector3::zeros(); N];
        let mut about = [Matrix3::zeros(); N];
        for (i, b) in self.bodies.iter().enumerate() {
            let cx = b.com_m.cross_matrix();
            mass[i] = b.mass_kg;
            first[i] = b.mass_kg * b.com_m;
            about[i] = b.inertia_com - b.mass_kg * cx * cx;
        }
        for i in (1..N).rev() {
            let (r, p) = (&k.rot[i], &k.pos[i]);
            let rh = r * first[i];
            let (px, rhx) = (p.cross_matrix(), rh.cross_matrix());
            let moved = r * about[i] * r.transpose() - mass[i] * px * px - px * rhx - rhx * px;
            mass[i - 1] += mass[i];
            first[i - 1] += mass[i] * p + rh;
            about[i - 1] += moved;
        }
        let mut m = MatN::zeros();
        for i in 0..N {
            let a = &self.bodies[i].axis;
            // Momentum of composite i turning at unit rate about its joint axis.
            let mut n = about[i] * a;
            let mut f = a.cross(&first[i]);
            m[(i, i)] = a.dot(&n);
            for j in (0..i).rev() {
                let (r, p) = (&k.rot[j + 1], &k.pos[j + 1]);
                f = r * f;
                n = r * n + p.cross(&f);
                let v = self.bodies[j].axis.dot(&n);
                m[(i, j)] = v;
                m[(j, i)] = v;
            }
        }
        m
    }
}

/// Rodrigues' rotation about the unit `axis` by the angle whose sine and cosine are given.
fn axis_rotation(axis: &Vector3<f64>, s: f64, c: f64) -> Matrix3<f64> {
    let k = axis.cross_matrix();
    Matrix3::identity() + s * k + (1.0 - c) * k * k
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::robot::Chain;
    use rand::{Rng, SeedableRng};

    pub fn fara() -> Chain<3> {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/fara_at2_3dof.urdf");
        Chain::<3>::from_urdf_file(std::path::Path::new(path)).unwrap()
    }

    #[test]
    fn check_values_at_zero() {
        let c = fara();
        let g = c.gravity_torque(&VecN::zeros());
        let want_g = [0.0, -213.15, -31.55];
        for i in 0..3 {
            assert!((g[i] - want_g[i]).abs() < 5e-3, "G = {g}");
        }
        let m = c.mass_matrix(&VecN::zeros());
        let want_m = [[9.0542, 0.0, 0.0], [0.0, 8.0111, 2.5773], [0.0, 2.5773, 1.7573]];
        for i in 0..3 {
            for j in 0..3 {
                assert!((m[(i, j)] - want_m[i][j]).abs() < 1e-4, "M = {m}");
            }
        }
    }

    #[test]
    fn mass_matrix_symmetric_positive_definite() {
        let c = fara();
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        for _ in 0..1000 {
            let q = VecN::<3>::from_fn(|_, _| rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI));
            let m = c.mass_matrix(&q);
            assert!((m - m.transpose()).abs().max() < 1e-12);
            assert!(Cholesky::new(m).is_some(), "not PD at {q}");
            assert!(m.symmetric_eigen().eigenvalues.min() > 0.0);
        }
    }

    #[test]
    fn rnea_equals_mass_matrix_times_qdd_plus_bias() {
        let c = fara();
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        for _ in 0..200 {
            let mut r = || VecN::<3>::from_fn(|_, _| rng.gen_range(-3.0..3.0));
            let (q, qd, qdd) = (r(), r(), r());
            let lhs = c.rnea(&q, &qd, &qdd);
            let rhs = c.mass_matrix(&q) * qdd + c.bias(&q, &qd);
            assert!((lhs - rhs).norm() <= 1e-10 * lhs.norm().max(1.0), "{lhs} vs {rhs}");
        }
    }

    #[test]
    fn bias_is_quadratic_in_velocity_and_forward_dynamics_inverts_rnea() {
        let c = fara();
        let q = VecN::<3>::new(0.3, -0.7, 1.1);
        let qd = VecN::<3>::new(1.0, -2.0, 0.5);
        let g = c.gravity_torque(&q);
        let cv1 = c.bias(&q, &qd) - g;
        let cv2 = c.bias(&q, &(2.0 * qd)) - g;
        assert!((cv2 - 4.0 * cv1).norm() < 1e-10 * cv2.norm());
        let tau = VecN::<3>::new(10.0, -50.0, 20.0);
        let qdd = c.forward_dynamics(&q, &qd, &tau).unwrap();
        assert!((c.rnea(&q, &qd, &qdd) - tau).norm() < 1e-9);
    }

    /// A chain of `N` bodies with random axes, frames, masses and inertias: every convention of
    /// the algorithms exercised, not only the FARA's axes.
    fn random_chain<const N: usize>(rng: &mut rand::rngs::StdRng) -> Chain<N> {
        let mut c = fara();
        let mut unit = || Vector3::<f64>::from_fn(|_, _| rng.gen_range(-1.0..1.0)).normalize();
        let axes: Vec<(Vector3<f64>, Vector3<f64>, Vector3<f64>)> =
            (0..N).map(|_| (unit(), unit(), unit())).collect();
        let bodies = std::array::from_fn(|i| {
            let mut b = c.bodies[i % 3].clone();
            let (axis, turn, com) = axes[i];
            b.axis = axis;
            b.origin_rotation = nalgebra::Rotation3::from_scaled_axis(turn * 1.3).into_inner();
            b.origin_position = turn.cross(&com) * 0.4 + com * 0.2;
            b.com_m = com * 0.15;
            b.mass_kg = 1.0 + 3.0 * com.x.abs();
            let r = nalgebra::Rotation3::from_scaled_axis(com * 0.7).into_inner();
            b.inertia_com = r * Matrix3::from_diagonal(&Vector3::new(0.05, 0.08, 0.11)) * r.transpose();
            b
        });
        c.gravity = unit() * 9.81;
        Chain { name: "random".into(), bodies, tool: None, gravity: c.gravity }
    }

    #[test]
    fn the_articulated_body_algorithm_gives_the_q_dd_of_crba_and_cholesky() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(23);
        let fara = fara();
        for n in 0..2000 {
            let chain = if n % 2 == 0 { fara.clone() } else { random_chain::<3>(&mut rng) };
            let mut r = |s: f64| VecN::<3>::from_fn(|_, _| rng.gen_range(-s..s));
            let (q, qd, tau) = (r(std::f64::consts::PI), r(3.0), r(100.0));
            let aba = chain.forward_dynamics_aba(&q, &qd, &tau).unwrap();
            let crba = chain.forward_dynamics(&q, &qd, &tau).unwrap();
            assert!((aba - crba).norm() <= 1e-12 * crba.norm().max(1.0), "{n}: {aba} vs {crba}");
            assert!((chain.rnea(&q, &qd, &aba) - tau).norm() <= 1e-10 * tau.norm().max(1.0));
        }
    }

    #[test]
    fn the_articulated_body_algorithm_never_turns_a_non_finite_state_into_a_finite_q_dd() {
        let c = fara();
        for i in 0..3 {
            let mut q = VecN::<3>::zeros();
            q[i] = f64::NAN;
            let qdd = c.forward_dynamics_aba(&q, &VecN::zeros(), &VecN::zeros());
            assert!(
                qdd.is_err() || qdd.is_ok_and(|a| a.iter().any(|v| !v.is_finite())),
                "joint {i}: {qdd:?}"
            );
        }
        // An inertia that vanishes along its axis (a massless last link) is refused.
        let mut broken = fara();
        broken.bodies[2].mass_kg = 0.0;
        broken.bodies[2].inertia_com = Matrix3::zeros();
        assert_eq!(
            broken.forward_dynamics_aba(&VecN::zeros(), &VecN::zeros(), &VecN::zeros()),
            Err(NotPositiveDefinite)
        );
    }

    #[test]
    fn gravity_is_the_gradient_of_potential_energy() {
        let c = fara();
        let q = VecN::<3>::new(0.2, -0.4, 0.9);
        let g = c.gravity_torque(&q);
        let h = 1e-6;
        for i in 0..3 {
            let mut e = VecN::<3>::zeros();
            e[i] = h;
            let d = (c.potential_energy(&(q + e)) - c.potential_energy(&(q - e))) / (2.0 * h);
            assert!((d - g[i]).abs() < 1e-5, "joint {i}: {d} vs {}", g[i]);
        }
    }
}
