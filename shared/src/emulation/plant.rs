//! The "true" robot (MODEL.md, Eq. 5): M(q)q̈ + C(q,q̇)q̇ + G(q) + F_f(q̇) = (I − ρ(t))τ + f(t),
//! integrated by fixed-step RK4 with the drive torque held (zero-order hold) over each call.
//!
//! Used by the `plant-sim` service and by the in-process `ftcctl sim` alike, so both run the same
//! physics. The controller never sees this module's state except through the encoders.

use crate::model::dynamics::{NotPositiveDefinite, VecN};
use crate::model::fault::FaultSchedule;
use crate::model::robot::Chain;

/// Friction of Eq. 33: F_i = coulomb_i · sgn(q̇_i) + viscous_i · q̇_i, with sgn(0) = 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Friction<const N: usize> {
    pub coulomb_nm: VecN<N>,
    pub viscous_nm_s: VecN<N>,
}

impl<const N: usize> Friction<N> {
    pub fn none() -> Self {
        Friction { coulomb_nm: VecN::zeros(), viscous_nm_s: VecN::zeros() }
    }

    pub fn torque(&self, qd: &VecN<N>) -> VecN<N> {
        VecN::from_fn(|i, _| {
            let sgn = if qd[i] > 0.0 {
                1.0
            } else if qd[i] < 0.0 {
                -1.0
            } else {
                0.0
            };
            self.coulomb_nm[i] * sgn + self.viscous_nm_s[i] * qd[i]
        })
    }
}

/// The safe-state brake: viscous (−b·q̇) until every joint is slower than `lock_speed`, then it
/// holds the arm where it is until released, like a spring-applied holding brake.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Brake {
    pub damping_nm_s: f64,
    pub lock_speed_rad_s: f64,
}

/// Everything about the plant that is not its state.
#[derive(Clone, Debug, PartialEq)]
pub struct PlantParams<const N: usize> {
    pub chain: Chain<N>,
    pub friction: Friction<N>,
    pub faults: FaultSchedule,
    pub brake: Brake,
    /// RK4 sub-step (s); each call is split into equal sub-steps no longer than this.
    pub substep_s: f64,
}

/// Time, joint angles and velocities.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantState<const N: usize> {
    pub t: f64,
    pub q: VecN<N>,
    pub qd: VecN<N>,
}

/// What the drives give the plant for one hold interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriveInput<const N: usize> {
    pub tau_nm: VecN<N>,
    pub brake: bool,
}

/// The integration failed: the state is no longer physical.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum PlantError {
    #[error("plant diverged at t = {t_s} s (non-finite state)")]
    Diverged { t_s: f64 },
    #[error("plant at t = {t_s} s: {source}")]
    Singular { t_s: f64, source: NotPositiveDefinite },
}

/// The simulated arm.
#[derive(Clone, Debug)]
pub struct Plant<const N: usize> {
    params: PlantParams<N>,
    state: PlantState<N>,
    locked: bool,
}

impl<const N: usize> Plant<N> {
    pub fn new(params: PlantParams<N>, initial: PlantState<N>) -> Self {
        Plant { params, state: initial, locked: false }
    }

    pub fn state(&self) -> &PlantState<N> {
        &self.state
    }

    pub fn params(&self) -> &PlantParams<N> {
        &self.params
    }

    /// The faults in force; a test rig changes them while the arm moves (live injection).
    pub fn faults_mut(&mut self) -> &mut FaultSchedule {
        &mut self.params.faults
    }

    /// True while the holding brake has the arm locked.
    pub fn is_locked(&self) -> bool {
        self.locked
    }

    /// Integrates `dt_s` seconds with `drive` held (no allocation).
    pub fn step(&mut self, drive: &DriveInput<N>, dt_s: f64) -> Result<(), PlantError> {
        if !drive.brake {
            self.locked = false;
        }
        let steps = ((dt_s / self.params.substep_s) - 1e-9).ceil().max(1.0) as usize;
        let h = dt_s / steps as f64;
        let t_end = self.state.t + dt_s;
        for n in 0..steps {
            if drive.brake && !self.locked && self.state.qd.amax() < self.params.brake.lock_speed_rad_s {
                self.locked = true;
            }
            if self.locked {
                self.state.qd = VecN::zeros();
            } else {
                self.state = self.rk4(&self.state, drive, h)?;
            }
            // Land exactly on the hold interval's end, whatever the rounding of n·h.
            self.state.t = if n + 1 == steps { t_end } else { self.state.t };
        }
        if self.locked {
            self.state.t = t_end;
        }
        let s = &self.state;
        if !(s.q.iter().chain(s.qd.iter()).all(|v| v.is_finite())) {
            return Err(PlantError::Diverged { t_s: s.t });
        }
        Ok(())
    }

    /// One control period with the drive's delay: `previous` (the torque applied until now) for
    /// `delay_s`, then `drive` for the rest of the period, each stretch in equal sub-steps no longer
    /// than `substep_s`, so a delay that is no multiple of the sub-step is integrated exactly.
    /// With `delay_s` = 0 this is `step(drive, period_s)`, bit for bit.
    pub fn step_period(
        &mut self,
        previous: &DriveInput<N>,
        drive: &DriveInput<N>,
        delay_s: f64,
        period_s: f64,
    ) -> Result<(), PlantError> {
        if delay_s > 0.0 {
            self.step(previous, delay_s)?;
        }
        self.step(drive, period_s - delay_s)
    }

    /// Integrates with `drive` held up to the time `t_s` and lands on it exactly (realtime: the
    /// rig's clock gives the times, k·T and the instants torques were applied). A time not after
    /// the present state's changes nothing.
    pub fn step_to(&mut self, drive: &DriveInput<N>, t_s: f64) -> Result<(), PlantError> {
        let dt = t_s - self.state.t;
        if dt > 0.0 {
            self.step(drive, dt)?;
            self.state.t = t_s;
        }
        Ok(())
    }

    /// Sets the plant's clock (a new run on the rig's clock); the arm's state stays.
    pub fn set_time(&mut self, t_s: f64) {
        self.state.t = t_s;
    }

    /// The true lumped disturbance of Eq. 6–7 at the present state when the drive applies `tau`:
    /// φ = q̈ − M⁻¹(τ − H) = M⁻¹(−ρτ + f − F_f − τ_brake). Telemetry only.
    pub fn true_disturbance(&self, drive: &DriveInput<N>) -> Result<VecN<N>, PlantError> {
        let s = &self.state;
        if self.locked {
            return Ok(VecN::zeros());
        }
        let chain = &self.params.chain;
        let (m, _) = chain.mass_and_bias(&s.q, &s.qd);
        let chol = nalgebra::Cholesky::new(m)
            .ok_or(PlantError::Singular { t_s: s.t, source: NotPositiveDefinite })?;
        let extra = self.joint_torque(s.t, &s.qd, drive) - drive.tau_nm;
        Ok(chol.solve(&extra))
    }

    /// Net actuator-side torque: faults, friction and brake applied to the drive torque.
    fn joint_torque(&self, t: f64, qd: &VecN<N>, drive: &DriveInput<N>) -> VecN<N> {
        let p = &self.params;
        let mut tau = p.faults.apply(t, &drive.tau_nm) - p.friction.torque(qd);
        if drive.brake {
            tau -= p.brake.damping_nm_s * qd;
        }
        tau
    }

    fn accel(&self, t: f64, q: &VecN<N>, qd: &VecN<N>, drive: &DriveInput<N>) -> Result<VecN<N>, PlantError> {
        let tau = self.joint_torque(t, qd, drive);
        self.params
            .chain
            .forward_dynamics(q, qd, &tau)
            .map_err(|source| PlantError::Singular { t_s: t, source })
    }

    fn rk4(&self, s: &PlantState<N>, drive: &DriveInput<N>, h: f64) -> Result<PlantState<N>, PlantError> {
        let (t, q, v) = (s.t, s.q, s.qd);
        let a1 = self.accel(t, &q, &v, drive)?;
        let (q2, v2) = (q + 0.5 * h * v, v + 0.5 * h * a1);
        let a2 = self.accel(t + 0.5 * h, &q2, &v2, drive)?;
        let (q3, v3) = (q + 0.5 * h * v2, v + 0.5 * h * a2);
        let a3 = self.accel(t + 0.5 * h, &q3, &v3, drive)?;
        let (q4, v4) = (q + h * v3, v + h * a3);
        let a4 = self.accel(t + h, &q4, &v4, drive)?;
        Ok(PlantState {
            t: t + h,
            q: q + h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4),
            qd: v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fara() -> Chain<3> {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/fara_at2_3dof.urdf");
        Chain::<3>::from_urdf_file(std::path::Path::new(path)).unwrap()
    }

    fn params(friction: Friction<3>) -> PlantParams<3> {
        PlantParams {
            chain: fara(),
            friction,
            faults: FaultSchedule::default(),
            brake: Brake { damping_nm_s: 8000.0, lock_speed_rad_s: 0.05 },
            substep_s: 1e-4,
        }
    }

    #[test]
    fn unforced_frictionless_arm_conserves_energy() {
        let start = PlantState { t: 0.0, q: VecN::zeros(), qd: VecN::<3>::new(1.0, -1.0, 0.5) };
        let mut plant = Plant::new(params(Friction::none()), start);
        let chain = fara();
        let energy = |s: &PlantState<3>| chain.kinetic_energy(&s.q, &s.qd) + chain.potential_energy(&s.q);
        let e0 = energy(plant.state());
        let (mut worst, mut max_ke) = (0.0_f64, 0.0_f64);
        let free = DriveInput { tau_nm: VecN::zeros(), brake: false };
        for _ in 0..100_000 {
            plant.step(&free, 1e-4).unwrap();
            let s = plant.state();
            worst = worst.max((energy(s) - e0).abs());
            max_ke = max_ke.max(chain.kinetic_energy(&s.q, &s.qd));
        }
        assert!((plant.state().t - 10.0).abs() < 1e-9);
        assert!(max_ke > 1.0, "the arm must really move (max KE {max_ke})");
        assert!(worst <= 1e-8 * max_ke, "energy drift {worst} J against max KE {max_ke} J");
    }

    #[test]
    fn holding_gravity_keeps_the_arm_still_and_true_disturbance_is_friction_free_zero() {
        let chain = fara();
        let q = VecN::<3>::new(0.0, -0.3, -0.2);
        let tau = chain.gravity_torque(&q);
        let mut plant = Plant::new(params(Friction::none()), PlantState { t: 0.0, q, qd: VecN::zeros() });
        let drive = DriveInput { tau_nm: tau, brake: false };
        assert!(plant.true_disturbance(&drive).unwrap().norm() < 1e-12);
        plant.step(&drive, 1.0).unwrap();
        assert!((plant.state().q - q).norm() < 1e-9, "{}", plant.state().q);
    }

    #[test]
    fn brake_brings_a_moving_arm_to_rest_and_holds_it() {
        let friction = Friction { coulomb_nm: VecN::repeat(0.2), viscous_nm_s: VecN::repeat(0.3) };
        let start =
            PlantState { t: 0.0, q: VecN::<3>::new(0.0, -0.3, -0.2), qd: VecN::<3>::new(1.0, -1.0, 0.5) };
        let mut plant = Plant::new(params(friction), start);
        let braked = DriveInput { tau_nm: VecN::zeros(), brake: true };
        for _ in 0..500 {
            plant.step(&braked, 2e-3).unwrap();
        }
        assert!(plant.is_locked());
        let q = plant.state().q;
        plant.step(&braked, 1.0).unwrap();
        assert_eq!(plant.state().q, q);
        assert_eq!(plant.state().qd, VecN::<3>::zeros());
        // Released, gravity takes it again.
        plant.step(&DriveInput { tau_nm: VecN::zeros(), brake: false }, 0.1).unwrap();
        assert!(!plant.is_locked());
        assert!(plant.state().qd.norm() > 0.1);
    }

    /// Checked by hand: the waist (joint 1, vertical axis) from rest with the shoulder and elbow
    /// held against gravity. M(0)₁₁ is constant to first order and gravity does not act on joint 1,
    /// so q̈₁ = τ₁/M₁₁: a for the delay D, then b for T − D, and
    /// q₁(T) = aD²/2 + aD(T − D) + b(T − D)²/2, q̇₁(T) = aD + b(T − D). RK4 is exact on that
    /// polynomial; the centrifugal coupling of q̇₁ ≤ 2 mrad/s is below 1e-9 of it.
    #[test]
    fn a_delayed_torque_is_integrated_as_two_stretches_checked_by_hand() {
        let chain = fara();
        let q0 = VecN::<3>::zeros();
        let (m, _) = chain.mass_and_bias(&q0, &VecN::zeros());
        let hold = chain.gravity_torque(&q0);
        let (a, b) = (1.0, -3.0);
        let drive =
            |acc: f64| DriveInput { tau_nm: hold + VecN::<3>::new(acc * m[(0, 0)], 0.0, 0.0), brake: false };
        let (period, delay) = (2e-3, 3.7e-4); // not a multiple of the 1e-4 sub-step
        let mut plant = Plant::new(params(Friction::none()), PlantState { t: 0.0, q: q0, qd: VecN::zeros() });
        plant.step_period(&drive(a), &drive(b), delay, period).unwrap();
        let rest = period - delay;
        let q1 = a * delay * delay / 2.0 + a * delay * rest + b * rest * rest / 2.0;
        let qd1 = a * delay + b * rest;
        let s = plant.state();
        assert!((s.q[0] - q1).abs() <= 1e-9 * q1.abs(), "q1 {} against {q1}", s.q[0]);
        assert!((s.qd[0] - qd1).abs() <= 1e-9 * qd1.abs(), "qd1 {} against {qd1}", s.qd[0]);
        assert!((s.t - period).abs() < 1e-15);
        // Without the delay the same torques give another state, far outside that tolerance.
        let mut prompt =
            Plant::new(params(Friction::none()), PlantState { t: 0.0, q: q0, qd: VecN::zeros() });
        prompt.step_period(&drive(a), &drive(b), 0.0, period).unwrap();
        assert!(
            (prompt.state().q[0] - b * period * period / 2.0).abs() <= 1e-9 * (b * period * period).abs()
        );
        // Zero delay is one plain step, bit for bit.
        let mut plain = Plant::new(params(Friction::none()), PlantState { t: 0.0, q: q0, qd: VecN::zeros() });
        plain.step(&drive(b), period).unwrap();
        assert_eq!(plain.state(), prompt.state());
    }

    #[test]
    fn step_to_lands_on_the_time_exactly() {
        let mut plant =
            Plant::new(params(Friction::none()), PlantState { t: 0.0, q: VecN::zeros(), qd: VecN::zeros() });
        let free = DriveInput { tau_nm: VecN::zeros(), brake: true };
        for k in 1..=1000u64 {
            plant.step_to(&free, k as f64 * 0.002).unwrap();
            assert_eq!(plant.state().t, k as f64 * 0.002);
        }
        let before = *plant.state();
        plant.step_to(&free, 1.0).unwrap();
        assert_eq!(*plant.state(), before, "a time in the past changes nothing");
    }

    #[test]
    fn friction_is_eq33_with_sgn_zero() {
        let f = Friction { coulomb_nm: VecN::<3>::repeat(0.2), viscous_nm_s: VecN::repeat(0.3) };
        let t = f.torque(&VecN::<3>::new(2.0, 0.0, -1.0));
        assert_eq!(t, VecN::<3>::new(0.2 + 0.6, 0.0, -0.2 - 0.3));
    }
}
