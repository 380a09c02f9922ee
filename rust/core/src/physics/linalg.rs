//! Small fixed-size linear algebra for the inner loops.
//!
//! nalgebra's Cholesky divides by the factor's diagonal in every forward and back substitution; the
//! window dynamics solve five right-hand sides per evaluation (the free acceleration and four
//! contact directions), so those divisions, the slowest arithmetic instruction, were a large part
//! of a window. [`Cholesky`] keeps the reciprocals of the diagonal and solves by multiplication.

use nalgebra::{SMatrix, SVector};

/// Cholesky factor `A = L L^T` of a symmetric positive definite `N x N` matrix, with the
/// reciprocals of `L`'s diagonal.
#[derive(Clone, Copy, Debug)]
pub struct Cholesky<const N: usize> {
    /// Lower triangle of `L` (the strict upper triangle is zero).
    l: SMatrix<f64, N, N>,
    /// `1 / L_ii`.
    inv_diag: SVector<f64, N>,
}

impl<const N: usize> Cholesky<N> {
    /// Factorises the lower triangle of `a`; `None` unless `a` is positive definite (a NaN entry
    /// gives `None` too).
    pub fn new(a: &SMatrix<f64, N, N>) -> Option<Self> {
        let mut l = SMatrix::<f64, N, N>::zeros();
        let mut inv_diag = SVector::<f64, N>::zeros();
        for j in 0..N {
            let mut d = a[(j, j)];
            for k in 0..j {
                d -= l[(j, k)] * l[(j, k)];
            }
            if !(d > 0.0 && d.is_finite()) {
                return None;
            }
            let l_jj = d.sqrt();
            let r = 1.0 / l_jj;
            l[(j, j)] = l_jj;
            inv_diag[j] = r;
            for i in j + 1..N {
                let mut s = a[(i, j)];
                for k in 0..j {
                    s -= l[(i, k)] * l[(j, k)];
                }
                l[(i, j)] = s * r;
            }
        }
        Some(Self { l, inv_diag })
    }

    /// `A^-1 b` for `M` right-hand sides.
    pub fn solve<const M: usize>(&self, b: &SMatrix<f64, N, M>) -> SMatrix<f64, N, M> {
        let mut x = *b;
        for c in 0..M {
            // L y = b, then L^T x = y.
            for i in 0..N {
                let mut s = x[(i, c)];
                for k in 0..i {
                    s -= self.l[(i, k)] * x[(k, c)];
                }
                x[(i, c)] = s * self.inv_diag[i];
            }
            for i in (0..N).rev() {
                let mut s = x[(i, c)];
                for k in i + 1..N {
                    s -= self.l[(k, i)] * x[(k, c)];
                }
                x[(i, c)] = s * self.inv_diag[i];
            }
        }
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Matrix4};
    use rand::RngExt;

    /// Agrees with nalgebra's factorisation and solve on random well- and ill-conditioned
    /// positive definite matrices.
    #[test]
    fn solves_like_nalgebra() {
        let mut rng = crate::seeded_rng(3);
        for trial in 0..2000 {
            let g = Matrix4::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let shift = if trial % 2 == 0 { 1.0 } else { 1e-6 };
            let a = g * g.transpose() + Matrix4::identity() * shift;
            let b = SMatrix::<f64, 4, 5>::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let ours = Cholesky::new(&a).unwrap().solve(&b);
            let reference = a.cholesky().unwrap().solve(&b);
            let scale = reference.amax().max(1.0);
            assert!((ours - reference).amax() <= 1e-9 * scale, "trial {trial}: {:e}", (ours - reference).amax());
            // And it is a solution.
            assert!((a * ours - b).amax() <= 1e-9 * scale);
        }
    }

    #[test]
    fn rejects_matrices_that_are_not_positive_definite() {
        let indefinite = Matrix3::new(1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(Cholesky::new(&indefinite).is_none());
        assert!(Cholesky::new(&Matrix3::zeros()).is_none());
        let mut nan = Matrix3::identity();
        nan[(2, 2)] = f64::NAN;
        assert!(Cholesky::new(&nan).is_none());
        assert!(Cholesky::new(&Matrix3::identity()).is_some());
    }
}
