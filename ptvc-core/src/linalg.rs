//! Small dense linear algebra with fixed work and no panics, for symmetric positive definite
//! systems (M q̈ = r in the plant, the damped Gram matrices of the transversal law).

use crate::scalar::Real;
use nalgebra::{SMatrix, SVector};

/// Cholesky factor L (A = L Lᵀ) of a symmetric matrix and det A = Π L_ii²; `None` when A is
/// not positive definite (a pivot ≤ 0). O(N³) fixed work, no panics.
pub fn cholesky<T: Real, const N: usize>(a: &SMatrix<T, N, N>) -> Option<(SMatrix<T, N, N>, T)> {
    let mut l = SMatrix::<T, N, N>::zeros();
    let mut det = T::one();
    for j in 0..N {
        let mut d = *a.get((j, j))?;
        for k in 0..j {
            let ljk = *l.get((j, k))?;
            d -= ljk * ljk;
        }
        if !(d > T::zero()) {
            return None;
        }
        det *= d;
        let ljj = d.square_root();
        *l.get_mut((j, j))? = ljj;
        for i in j + 1..N {
            let mut v = *a.get((i, j))?;
            for k in 0..j {
                v -= *l.get((i, k))? * *l.get((j, k))?;
            }
            *l.get_mut((i, j))? = v / ljj;
        }
    }
    Some((l, det))
}

/// Solves L Lᵀ x = b by forward and back substitution. No panics.
pub fn cholesky_solve<T: Real, const N: usize>(l: &SMatrix<T, N, N>, b: &SVector<T, N>) -> SVector<T, N> {
    let mut y = *b;
    for i in 0..N {
        let mut v = y[i];
        for k in 0..i {
            v -= l.get((i, k)).copied().unwrap_or(T::zero()) * y[k];
        }
        y[i] = v / l.get((i, i)).copied().unwrap_or(T::one());
    }
    for i in (0..N).rev() {
        let mut v = y[i];
        for k in i + 1..N {
            v -= l.get((k, i)).copied().unwrap_or(T::zero()) * y[k];
        }
        y[i] = v / l.get((i, i)).copied().unwrap_or(T::one());
    }
    y
}

/// Solves A x = b for symmetric positive definite A; `None` if A is not.
pub fn solve_spd<T: Real, const N: usize>(a: &SMatrix<T, N, N>, b: &SVector<T, N>) -> Option<SVector<T, N>> {
    cholesky(a).map(|(l, _)| cholesky_solve(&l, b))
}
