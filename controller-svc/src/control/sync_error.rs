//! The synchronisation error ε = T e (Eq. 11–13): each joint's error coupled to its two cyclic
//! neighbours, ε_i = (1 + ψ_i ψ_(i−1)) e_i − ψ_i e_(i+1) − ψ_i e_(i−1).

use ftc_shared::model::dynamics::{MatN, VecN};

/// ψ made T singular: ε would lose information about e.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error(
    "the synchronisation matrix T is singular for these ψ (det T = {det:.3e}); ψ = 1 does that for 3 joints"
)]
pub struct SingularSyncMatrix {
    pub det: f64,
}

/// T of Eq. 13.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SyncMatrix<const N: usize> {
    pub t: MatN<N>,
}

impl<const N: usize> SyncMatrix<N> {
    pub fn new(psi: &VecN<N>) -> Result<Self, SingularSyncMatrix> {
        let mut t = MatN::<N>::zeros();
        for i in 0..N {
            let prev = (i + N - 1) % N;
            let next = (i + 1) % N;
            t[(i, i)] += 1.0 + psi[i] * psi[prev];
            t[(i, next)] -= psi[i];
            t[(i, prev)] -= psi[i];
        }
        let det = determinant(t);
        let scale = t.abs().max().powi(N as i32);
        if !(det.abs() > 1e-9 * scale) {
            return Err(SingularSyncMatrix { det });
        }
        Ok(SyncMatrix { t })
    }

    /// ε = T e.
    pub fn apply(&self, e: &VecN<N>) -> VecN<N> {
        self.t * e
    }
}

/// Determinant by Gaussian elimination with partial pivoting (generic N, no allocation).
fn determinant<const N: usize>(mut a: MatN<N>) -> f64 {
    let mut det = 1.0;
    for col in 0..N {
        let pivot = (col..N).max_by(|&x, &y| a[(x, col)].abs().total_cmp(&a[(y, col)].abs())).unwrap_or(col);
        if a[(pivot, col)] == 0.0 {
            return 0.0;
        }
        if pivot != col {
            a.swap_rows(pivot, col);
            det = -det;
        }
        det *= a[(col, col)];
        for row in col + 1..N {
            let f = a[(row, col)] / a[(col, col)];
            for k in col..N {
                a[(row, k)] -= f * a[(col, k)];
            }
        }
    }
    det
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn psi_two_for_three_joints() {
        let s = SyncMatrix::<3>::new(&VecN::<3>::repeat(2.0)).unwrap();
        let want = MatN::<3>::new(5.0, -2.0, -2.0, -2.0, 5.0, -2.0, -2.0, -2.0, 5.0);
        assert_eq!(s.t, want);
        let mut eig: Vec<f64> = s.t.symmetric_eigen().eigenvalues.iter().copied().collect();
        eig.sort_by(f64::total_cmp);
        for (got, want) in eig.iter().zip([1.0, 7.0, 7.0]) {
            assert!((got - want).abs() < 1e-12, "{eig:?}");
        }
    }

    #[test]
    fn general_psi_follows_eq13() {
        let psi = VecN::<3>::new(1.5, 2.0, 3.0);
        let t = SyncMatrix::new(&psi).unwrap().t;
        let want = MatN::<3>::new(
            1.0 + 1.5 * 3.0,
            -1.5,
            -1.5,
            -2.0,
            1.0 + 2.0 * 1.5,
            -2.0,
            -3.0,
            -3.0,
            1.0 + 3.0 * 2.0,
        );
        assert_eq!(t, want);
    }

    #[test]
    fn determinant_matches_nalgebra() {
        let m = MatN::<3>::new(0.0, 2.0, 1.0, 3.0, -1.0, 4.0, 2.0, 5.0, -2.0);
        assert!((determinant(m) - m.determinant()).abs() < 1e-12);
    }

    #[test]
    fn psi_one_is_refused() {
        assert!(SyncMatrix::<3>::new(&VecN::<3>::repeat(1.0)).is_err());
    }
}
