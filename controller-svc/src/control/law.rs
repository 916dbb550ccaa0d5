//! The three control laws (MODEL.md, "The three control laws"), behind one trait. All share
//! τ = M(q)(q̈_d + ff + K1 sat(S) − φ̂) + H(q, q̇), so that Ṡ = −K1 sat(S) − (φ − φ̂):
//!
//! | law | sliding surface | ff |
//! |---|---|---|
//! | baseline "[23]+ESO" (Eq. 35–36) | S = ė + c[e]^Λ | c·g(e, ė) |
//! | S-TSMC1 (Eq. 14–16) | E = αe + β∫[ε]^Λ, Ė = αė + β[ε]^Λ, S = Ė + Γ[E]^Λ | α⁻¹β·g(ε, ε̇) + α⁻¹Γ·g(E, Ė) |
//! | S-TSMC2 (Eq. 26–27) | S = ė + c[Te]^Λ | c·g(ε, ε̇) |
//!
//! with ε = Te, ε̇ = Tė and g the guarded singular term.

use crate::control::sliding_surface::{sat, sig_pow, singular_term};
use crate::control::sync_error::SyncMatrix;
use ftc_shared::config::control::{BaselineParams, Guard, LawName, STsmc1Params, STsmc2Params};
use ftc_shared::model::dynamics::{MatN, VecN};

/// What a law sees of one cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LawInput<const N: usize> {
    /// e = q_d − q.
    pub e: VecN<N>,
    /// ė = q̇_d − q̇.
    pub ed: VecN<N>,
    pub qdd_des: VecN<N>,
    /// φ̂ from the ESO.
    pub phi_hat: VecN<N>,
    pub dt_s: f64,
    /// False while the drive holds, clamps or is in safe stop: S-TSMC1 stops integrating.
    pub integrate: bool,
}

/// The nominal model at the present q and measured q̇.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelTerms<const N: usize> {
    pub m: MatN<N>,
    pub h: VecN<N>,
}

/// A law's answer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LawOutput<const N: usize> {
    pub tau_nm: VecN<N>,
    pub surface: VecN<N>,
}

/// Guard and boundary layer, common to the three laws.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shaping {
    pub guard: Guard,
    /// λ of sat(S), Eq. 38.
    pub boundary_layer: f64,
}

/// A control law. `step` allocates nothing.
pub trait ControlLaw<const N: usize>: Send + std::fmt::Debug {
    fn name(&self) -> LawName;
    /// Starts from the present state without a jump (hot swap, resume): S-TSMC1's integral
    /// restarts at zero, so E = αe (MODEL.md).
    fn init_from(&mut self, input: &LawInput<N>);
    fn step(&mut self, input: &LawInput<N>, model: &ModelTerms<N>) -> LawOutput<N>;
}

/// τ = M(q̈_d + ff + K1 sat(S) − φ̂) + H.
fn torque<const N: usize>(
    model: &ModelTerms<N>,
    input: &LawInput<N>,
    ff: &VecN<N>,
    k1: &VecN<N>,
    surface: &VecN<N>,
    layer: f64,
) -> VecN<N> {
    let reach = VecN::from_fn(|i, _| k1[i] * sat(surface[i], layer));
    model.m * (input.qdd_des + ff + reach - input.phi_hat) + model.h
}

/// [x]^Λ element-wise.
fn sig_pow_v<const N: usize>(x: &VecN<N>, lambda: &VecN<N>) -> VecN<N> {
    VecN::from_fn(|i, _| sig_pow(x[i], lambda[i]))
}

/// g(x, ẋ) element-wise.
fn singular_v<const N: usize>(
    guard: Guard,
    x: &VecN<N>,
    xd: &VecN<N>,
    lambda: &VecN<N>,
    u_s: f64,
) -> VecN<N> {
    VecN::from_fn(|i, _| singular_term(guard, x[i], xd[i], lambda[i], u_s))
}

/// Baseline "[23]+ESO" (Eq. 35–36).
#[derive(Clone, Debug)]
pub struct Baseline<const N: usize> {
    pub p: BaselineParams<N>,
    pub shaping: Shaping,
}

impl<const N: usize> ControlLaw<N> for Baseline<N> {
    fn name(&self) -> LawName {
        LawName::Baseline
    }

    fn init_from(&mut self, _: &LawInput<N>) {}

    fn step(&mut self, input: &LawInput<N>, model: &ModelTerms<N>) -> LawOutput<N> {
        let p = &self.p;
        let surface = input.ed + p.c.component_mul(&sig_pow_v(&input.e, &p.lambda));
        let ff = p.c.component_mul(&singular_v(self.shaping.guard, &input.e, &input.ed, &p.lambda, p.u_s));
        let tau_nm = torque(model, input, &ff, &p.k1, &surface, self.shaping.boundary_layer);
        LawOutput { tau_nm, surface }
    }
}

/// AFTC S-TSMC1 (Eq. 14–16): an integral synchronous surface.
#[derive(Clone, Debug)]
pub struct STsmc1<const N: usize> {
    pub p: STsmc1Params<N>,
    pub shaping: Shaping,
    pub sync: SyncMatrix<N>,
    /// I = ∫[ε]^Λ dt, forward Euler at the control rate.
    pub integral: VecN<N>,
}

impl<const N: usize> ControlLaw<N> for STsmc1<N> {
    fn name(&self) -> LawName {
        LawName::STsmc1
    }

    fn init_from(&mut self, _: &LawInput<N>) {
        self.integral = VecN::zeros();
    }

    fn step(&mut self, input: &LawInput<N>, model: &ModelTerms<N>) -> LawOutput<N> {
        let (p, guard) = (&self.p, self.shaping.guard);
        let eps = self.sync.apply(&input.e);
        let eps_d = self.sync.apply(&input.ed);
        let sig_eps = sig_pow_v(&eps, &p.lambda);
        let big_e = p.alpha.component_mul(&input.e) + p.beta.component_mul(&self.integral);
        let big_ed = p.alpha.component_mul(&input.ed) + p.beta.component_mul(&sig_eps);
        let surface = big_ed + p.gamma.component_mul(&sig_pow_v(&big_e, &p.lambda));
        let g_eps = singular_v(guard, &eps, &eps_d, &p.lambda, p.u_s);
        let g_e = singular_v(guard, &big_e, &big_ed, &p.lambda, p.u_s);
        let ff = (p.beta.component_mul(&g_eps) + p.gamma.component_mul(&g_e)).component_div(&p.alpha);
        let tau_nm = torque(model, input, &ff, &p.k1, &surface, self.shaping.boundary_layer);
        // Cycle k used I_k; I_(k+1) = I_k + T·[ε_k]^Λ unless the drive holds or clamps.
        if input.integrate {
            self.integral += input.dt_s * sig_eps;
        }
        LawOutput { tau_nm, surface }
    }
}

/// AFTC S-TSMC2 (Eq. 26–27): a synchronous surface without integral.
#[derive(Clone, Debug)]
pub struct STsmc2<const N: usize> {
    pub p: STsmc2Params<N>,
    pub shaping: Shaping,
    pub sync: SyncMatrix<N>,
}

impl<const N: usize> ControlLaw<N> for STsmc2<N> {
    fn name(&self) -> LawName {
        LawName::STsmc2
    }

    fn init_from(&mut self, _: &LawInput<N>) {}

    fn step(&mut self, input: &LawInput<N>, model: &ModelTerms<N>) -> LawOutput<N> {
        let p = &self.p;
        let eps = self.sync.apply(&input.e);
        let eps_d = self.sync.apply(&input.ed);
        let surface = input.ed + p.c.component_mul(&sig_pow_v(&eps, &p.lambda));
        let ff = p.c.component_mul(&singular_v(self.shaping.guard, &eps, &eps_d, &p.lambda, p.u_s));
        let tau_nm = torque(model, input, &ff, &p.k1, &surface, self.shaping.boundary_layer);
        LawOutput { tau_nm, surface }
    }
}

#[cfg(test)]
mod tests {
    //! Torques pinned to the values of `controller-svc/tests/reference/law_torques.py`, plain
    //! Python written from MODEL.md's formulas alone (no ftc code; run it to see them), for inputs
    //! where the two guards differ: e₁ = 1e-4 puts |e|^(Λ−1) above u_s, ė₂ = 3 makes the product
    //! exceed u_s.
    use super::*;

    const E: [f64; 3] = [1e-4, -0.02, 0.005];
    const ED: [f64; 3] = [0.2, 3.0, -0.3];

    fn input() -> LawInput<3> {
        LawInput {
            e: VecN::from(E),
            ed: VecN::from(ED),
            qdd_des: VecN::<3>::new(0.5, -0.1, 0.2),
            phi_hat: VecN::<3>::new(3.0, -1.0, 0.5),
            dt_s: 0.002,
            integrate: true,
        }
    }

    fn model() -> ModelTerms<3> {
        ModelTerms {
            m: MatN::<3>::new(2.0, 0.5, 0.0, 0.5, 3.0, 0.2, 0.0, 0.2, 1.5),
            h: VecN::<3>::new(1.0, -2.0, 0.5),
        }
    }

    fn shaping(guard: Guard) -> Shaping {
        Shaping { guard, boundary_layer: 1.7 }
    }

    fn k1() -> VecN<3> {
        VecN::<3>::new(80.0, 80.0, 110.0)
    }

    fn sync() -> SyncMatrix<3> {
        SyncMatrix::new(&VecN::<3>::repeat(2.0)).unwrap()
    }

    fn assert_close(got: &VecN<3>, want: [f64; 3]) {
        for i in 0..3 {
            assert!(
                (got[i] - want[i]).abs() <= 1e-9 * want[i].abs().max(1.0),
                "joint {i}: {got} vs {want:?}"
            );
        }
    }

    fn baseline(guard: Guard) -> Baseline<3> {
        let p =
            BaselineParams { c: VecN::<3>::repeat(7.0), k1: k1(), u_s: 10.0, lambda: VecN::<3>::repeat(0.5) };
        Baseline { p, shaping: shaping(guard) }
    }

    fn s_tsmc1(guard: Guard) -> STsmc1<3> {
        let p = STsmc1Params {
            psi: VecN::<3>::repeat(2.0),
            alpha: VecN::<3>::repeat(1.0),
            beta: VecN::<3>::repeat(0.5),
            lambda: VecN::<3>::repeat(0.5),
            u_s: 3.0,
            gamma: VecN::<3>::repeat(7.0),
            k1: k1(),
        };
        STsmc1 { p, shaping: shaping(guard), sync: sync(), integral: VecN::<3>::new(0.001, -0.002, 0.0005) }
    }

    fn s_tsmc2(guard: Guard) -> STsmc2<3> {
        let p = STsmc2Params {
            psi: VecN::<3>::repeat(2.0),
            lambda: VecN::<3>::repeat(0.5),
            c: VecN::<3>::repeat(7.0),
            u_s: 3.0,
            k1: k1(),
        };
        STsmc2 { p, shaping: shaping(guard), sync: sync() }
    }

    #[test]
    fn baseline_torque_by_hand() {
        let t = baseline(Guard::Power).step(&input(), &model()).tau_nm;
        assert_close(&t, [112.9848707181761, 472.4047798562759, 34.25326195023882]);
        let t = baseline(Guard::Product).step(&input(), &model()).tau_nm;
        assert_close(&t, [236.86176470588236, 490.29629530153, 26.880155937945077]);
    }

    #[test]
    fn s_tsmc2_torque_by_hand() {
        let t = s_tsmc2(Guard::Power).step(&input(), &model()).tau_nm;
        assert_close(&t, [133.6439482555938, 586.6191905274936, 57.92208707677839]);
        let t = s_tsmc2(Guard::Product).step(&input(), &model()).tau_nm;
        assert_close(&t, [114.74394825559384, 195.80919052749374, 123.12708707677842]);
    }

    #[test]
    fn s_tsmc1_torque_and_integral_by_hand() {
        let mut law = s_tsmc1(Guard::Power);
        let t = law.step(&input(), &model()).tau_nm;
        assert_close(&t, [99.6421554482235, 376.2957769581941, 45.31756927293984]);
        assert_close(&law.integral, [0.0013492849839314596, -0.0026639277069079132, 0.001009116882454314]);
        let t = s_tsmc1(Guard::Product).step(&input(), &model()).tau_nm;
        assert_close(&t, [129.8798143979, 329.7948434880726, 38.42917416448212]);
    }

    #[test]
    fn s_tsmc1_anti_windup_and_bumpless_init() {
        let mut law = s_tsmc1(Guard::Power);
        let held = LawInput { integrate: false, ..input() };
        let before = law.integral;
        law.step(&held, &model());
        assert_eq!(law.integral, before, "no integration while the drive holds or clamps");
        law.init_from(&input());
        assert_eq!(law.integral, VecN::<3>::zeros(), "E = αe after a switch or resume");
    }

    #[test]
    fn zero_error_at_rest_gives_the_model_torque_and_no_nan() {
        let rest = LawInput {
            e: VecN::<3>::zeros(),
            ed: VecN::<3>::zeros(),
            qdd_des: VecN::<3>::zeros(),
            phi_hat: VecN::<3>::zeros(),
            ..input()
        };
        for guard in [Guard::Power, Guard::Product] {
            let laws: [Box<dyn ControlLaw<3>>; 3] = [
                Box::new(baseline(guard)),
                Box::new(STsmc1 { integral: VecN::<3>::zeros(), ..s_tsmc1(guard) }),
                Box::new(s_tsmc2(guard)),
            ];
            for mut law in laws {
                let out = law.step(&rest, &model());
                assert_eq!(out.tau_nm, model().h, "{:?}", law.name());
                assert_eq!(out.surface, VecN::<3>::zeros());
            }
        }
    }
}
