//! The pieces every sliding surface is built from (MODEL.md, "The three control laws"):
//! [x]^Λ (Definition 1), the singular term Λ|x|^(Λ−1)·ẋ made finite by one of two guards, and the
//! boundary-layer saturation of Eq. 38. Element-wise, on scalars.

use ftc_shared::config::control::Guard;

/// [x]^λ = |x|^λ · sign(x) (Definition 1).
pub fn sig_pow(x: f64, lambda: f64) -> f64 {
    if x == 0.0 {
        0.0
    } else {
        x.abs().powf(lambda).copysign(x)
    }
}

/// d/dt [x]^λ = λ|x|^(λ−1)·ẋ (Definition 3), made finite:
/// `Power` (Remark 2): λ·min(|x|^(λ−1), u_s)·ẋ; `Product` (Eq. 37, symmetric):
/// clamp(λ|x|^(λ−1)·ẋ, −u_s, u_s), and 0 where ẋ = 0 (x = ẋ = 0 would be ∞·0).
pub fn singular_term(guard: Guard, x: f64, xd: f64, lambda: f64, u_s: f64) -> f64 {
    let gain = x.abs().powf(lambda - 1.0); // +∞ at x = 0
    match guard {
        Guard::Power => lambda * gain.min(u_s) * xd,
        Guard::Product if xd == 0.0 => 0.0,
        Guard::Product => (lambda * gain * xd).clamp(-u_s, u_s),
    }
}

/// sat(S) of Eq. 38: sign(S) outside the boundary layer |S| ≥ λ, S/λ inside.
pub fn sat(s: f64, layer: f64) -> f64 {
    (s / layer).clamp(-1.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sig_pow_is_odd_and_zero_at_zero() {
        assert_eq!(sig_pow(0.0, 0.6), 0.0);
        assert!((sig_pow(0.25, 0.5) - 0.5).abs() < 1e-15);
        assert!((sig_pow(-0.25, 0.5) + 0.5).abs() < 1e-15);
    }

    #[test]
    fn guards_by_hand() {
        // x = 0.01, ẋ = 0.2, λ = 0.6: |x|^(λ−1) = 0.01^-0.4 = 6.3096
        let gain = 0.01_f64.powf(-0.4);
        assert!((gain - 6.309_573_444_801_933).abs() < 1e-12);
        let p = singular_term(Guard::Power, 0.01, 0.2, 0.6, 20.0);
        assert!((p - 0.6 * gain * 0.2).abs() < 1e-12);
        // Gain capped at u_s = 3 under `power`.
        let p = singular_term(Guard::Power, 0.01, 0.2, 0.6, 3.0);
        assert!((p - 0.6 * 3.0 * 0.2).abs() < 1e-12);
        // `product` caps the rate instead: 0.6·6.31·0.2 = 0.757 < 3, uncapped; 0.6·6.31·2 = 7.57 → 3.
        let r = singular_term(Guard::Product, 0.01, 0.2, 0.6, 3.0);
        assert!((r - 0.6 * gain * 0.2).abs() < 1e-12);
        assert_eq!(singular_term(Guard::Product, 0.01, 2.0, 0.6, 3.0), 3.0);
        assert_eq!(singular_term(Guard::Product, -0.01, -2.0, 0.6, 3.0), -3.0);
        // x = 0: finite under both guards, and ẋ = 0 gives 0, never NaN.
        assert_eq!(singular_term(Guard::Power, 0.0, 0.5, 0.6, 20.0), 0.6 * 20.0 * 0.5);
        assert_eq!(singular_term(Guard::Product, 0.0, 0.5, 0.6, 20.0), 20.0);
        assert_eq!(singular_term(Guard::Product, 0.0, 0.0, 0.6, 20.0), 0.0);
        assert_eq!(singular_term(Guard::Power, 0.0, 0.0, 0.6, 20.0), 0.0);
    }

    #[test]
    fn boundary_layer() {
        assert_eq!(sat(3.4, 1.7), 1.0);
        assert_eq!(sat(-1.7, 1.7), -1.0);
        assert!((sat(0.85, 1.7) - 0.5).abs() < 1e-15);
    }
}
