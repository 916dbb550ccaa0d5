//! The extended state observer of Eq. 8, per joint, forward Euler at the control rate:
//!
//! x̂1' = x̂2 + (α1/ε)(q − x̂1)
//! x̂2' = M⁻¹(q)(τ − H(q, x̂2)) + (α2/ε²)(q − x̂1) + φ̂
//! φ̂'  = (α3/ε³)(q − x̂1)
//!
//! with the optional low-pass of Eq. 44 on φ̂ and the fault-detection thresholds of Section 6.2.
//! The ESO belongs to the controller service, not to a law, so its estimate survives a switch.

use ftc_shared::config::control::EsoParams;
use ftc_shared::model::dynamics::VecN;
use ftc_shared::model::robot::Chain;
use nalgebra::{Cholesky, Matrix3};

/// The discretised observer would diverge at this rate.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error(
    "the ESO discretised at {rate_hz} Hz is unstable (spectral radius {spectral_radius:.4} ≥ 1); \
     these α and ε need at least about {min_rate_hz:.0} Hz (or a larger ε)"
)]
pub struct UnstableDiscretisation {
    pub rate_hz: f64,
    pub spectral_radius: f64,
    pub min_rate_hz: f64,
}

/// Spectral radius of the forward-Euler error dynamics at step `dt_s`: I + dt·A with
/// A = [[−α1/ε, 1, 0], [−α2/ε², 0, 1], [−α3/ε³, 0, 0]].
pub fn spectral_radius(alpha: [f64; 3], epsilon: f64, dt_s: f64) -> f64 {
    let [a1, a2, a3] = alpha;
    let a = Matrix3::new(
        -a1 / epsilon,
        1.0,
        0.0,
        -a2 / epsilon.powi(2),
        0.0,
        1.0,
        -a3 / epsilon.powi(3),
        0.0,
        0.0,
    );
    let ad = Matrix3::identity() + dt_s * a;
    ad.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max)
}

/// The observer's state for N joints.
#[derive(Clone, Debug)]
pub struct Eso<const N: usize> {
    gain: [f64; 3],
    dt_s: f64,
    lpf_v: f64,
    fault_upper: Option<VecN<N>>,
    fault_lower: Option<VecN<N>>,
    x1: VecN<N>,
    x2: VecN<N>,
    phi: VecN<N>,
    phi_filtered: VecN<N>,
}

impl<const N: usize> Eso<N> {
    /// Checks that the Euler discretisation is stable at `rate_hz`.
    pub fn new(p: &EsoParams<N>, rate_hz: f64) -> Result<Self, UnstableDiscretisation> {
        let dt_s = 1.0 / rate_hz;
        let rho = spectral_radius(p.alpha, p.epsilon, dt_s);
        if !(rho < 1.0) {
            // Bisect for the slowest stable rate, to say what would work.
            let (mut lo, mut hi) = (rate_hz, rate_hz.max(1.0) * 1e4);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if spectral_radius(p.alpha, p.epsilon, 1.0 / mid) < 1.0 {
                    hi = mid
                } else {
                    lo = mid
                }
            }
            return Err(UnstableDiscretisation { rate_hz, spectral_radius: rho, min_rate_hz: hi });
        }
        let e = p.epsilon;
        Ok(Eso {
            gain: [p.alpha[0] / e, p.alpha[1] / (e * e), p.alpha[2] / (e * e * e)],
            dt_s,
            lpf_v: p.lpf_v,
            fault_upper: p.fault_upper,
            fault_lower: p.fault_lower,
            x1: VecN::zeros(),
            x2: VecN::zeros(),
            phi: VecN::zeros(),
            phi_filtered: VecN::zeros(),
        })
    }

    /// Initial state (MODEL.md): x̂1 = q, x̂2 = 0, φ̂ = 0; also after a resume.
    pub fn reset(&mut self, q: &VecN<N>) {
        self.x1 = *q;
        self.x2 = VecN::zeros();
        self.phi = VecN::zeros();
        self.phi_filtered = VecN::zeros();
    }

    /// One Euler step k−1 → k, driven by q_(k−1) and the torque applied during cycle k−1.
    pub fn step(&mut self, model: &Chain<N>, q: &VecN<N>, tau_applied: &VecN<N>) {
        let [g1, g2, g3] = self.gain;
        let err = q - self.x1;
        let (m, h) = model.mass_and_bias(q, &self.x2);
        // M is positive definite for a valid model; a NaN state leaves the model term out.
        let accel = Cholesky::new(m).map(|c| c.solve(&(tau_applied - h))).unwrap_or_else(VecN::zeros);
        let dt = self.dt_s;
        let x1 = self.x1 + dt * (self.x2 + g1 * err);
        let x2 = self.x2 + dt * (accel + g2 * err + self.phi);
        let phi = self.phi + dt * g3 * err;
        (self.x1, self.x2, self.phi) = (x1, x2, phi);
        let v = self.lpf_v;
        self.phi_filtered = (1.0 - v) * self.phi_filtered + v * self.phi;
    }

    /// One Euler step without a measurement (a tick whose encoder frame never came): the model
    /// and φ̂ carry the state on, with no correction term; φ̂ itself stays.
    pub fn predict(&mut self, model: &Chain<N>, tau_applied: &VecN<N>) {
        let (m, h) = model.mass_and_bias(&self.x1, &self.x2);
        let accel = Cholesky::new(m).map(|c| c.solve(&(tau_applied - h))).unwrap_or_else(VecN::zeros);
        let dt = self.dt_s;
        (self.x1, self.x2) = (self.x1 + dt * self.x2, self.x2 + dt * (accel + self.phi));
    }

    /// φ̂ as the laws use it (after the Eq. 44 low-pass; v = 1 is no filter).
    pub fn disturbance(&self) -> &VecN<N> {
        &self.phi_filtered
    }

    /// x̂2, the velocity estimate.
    pub fn velocity(&self) -> &VecN<N> {
        &self.x2
    }

    /// Per joint: φ̂ beyond a fault-detection threshold (Section 6.2).
    pub fn fault_flags(&self) -> [bool; N] {
        std::array::from_fn(|i| {
            let v = self.phi_filtered[i];
            self.fault_upper.is_some_and(|u| v > u[i]) || self.fault_lower.is_some_and(|l| v < l[i])
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> EsoParams<3> {
        EsoParams { alpha: [8.0, 28.0, 7.0], epsilon: 0.01, lpf_v: 1.0, fault_upper: None, fault_lower: None }
    }

    #[test]
    fn discretisation_margin_as_model_md_says() {
        let rho = spectral_radius([8.0, 28.0, 7.0], 0.01, 1.0 / 500.0);
        assert!((rho - 0.946).abs() < 1e-3, "{rho}");
        assert!(Eso::<3>::new(&paper(), 500.0).is_ok());
        let err = Eso::<3>::new(&paper(), 300.0).unwrap_err();
        assert!((err.min_rate_hz - 335.0).abs() < 5.0, "{err}");
    }

    #[test]
    fn converges_on_a_constant_disturbance() {
        // A unit-inertia 1-joint robot with no gravity: q̈ = τ + φ, φ = 3 constant.
        let urdf = r#"<robot name="r"><link name="base"/><link name="a"><inertial><mass value="1"/>
            <inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
            <joint name="j" type="continuous"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
            <limit effort="10" velocity="10"/></joint></robot>"#;
        let chain = Chain::<1>::from_urdf_str(urdf).unwrap();
        let p = EsoParams {
            alpha: [8.0, 28.0, 7.0],
            epsilon: 0.01,
            lpf_v: 1.0,
            fault_upper: None,
            fault_lower: None,
        };
        let mut eso = Eso::<1>::new(&p, 1000.0).unwrap();
        let (dt, phi, tau) = (1e-3, 3.0, 0.5);
        let (mut q, mut qd) = (0.0, 0.0);
        eso.reset(&VecN::<1>::new(q));
        for _ in 0..3000 {
            let q_prev = VecN::<1>::new(q);
            // Exact integration of q̈ = τ + φ over one step.
            let a = tau + phi;
            q += qd * dt + 0.5 * a * dt * dt;
            qd += a * dt;
            eso.step(&chain, &q_prev, &VecN::<1>::new(tau));
        }
        let est = eso.disturbance()[0];
        assert!((est - phi).abs() < 1e-3 * phi, "φ̂ = {est}");
        assert!((eso.velocity()[0] - qd).abs() < 1e-2 * qd.abs(), "x̂2 = {}, q̇ = {qd}", eso.velocity()[0]);
    }

    #[test]
    fn low_pass_and_fault_flags() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/fara_at2_3dof.urdf");
        let chain = Chain::<3>::from_urdf_file(std::path::Path::new(path)).unwrap();
        let mut p = paper();
        p.fault_upper = Some(VecN::<3>::repeat(1.0));
        p.fault_lower = Some(VecN::<3>::repeat(-1.0));
        let (mut raw, mut filtered) = (Eso::<3>::new(&p, 500.0).unwrap(), {
            p.lpf_v = 0.05;
            Eso::<3>::new(&p, 500.0).unwrap()
        });
        let q = VecN::<3>::new(0.0, -0.2, 0.1);
        let tau = chain.gravity_torque(&q);
        for eso in [&mut raw, &mut filtered] {
            eso.reset(&VecN::<3>::zeros());
            eso.step(&chain, &q, &tau);
        }
        // One step from rest: φ̂ = dt·α3/ε³·(q − x̂1), filtered by v = 0.05.
        let want = 1.0 / 500.0 * 7.0 / 1e-6 * q;
        assert!((raw.disturbance() - want).norm() < 1e-9 * want.norm());
        assert!((filtered.disturbance() - 0.05 * want).norm() < 1e-9 * want.norm());
        // φ̂ = (0, −280, 140) against thresholds ±1.
        assert_eq!(raw.fault_flags(), [false, true, true]);
    }
}
