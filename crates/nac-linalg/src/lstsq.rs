//! Least squares by the singular value decomposition.

use crate::error::{LinalgError, Result};
use crate::matrix::Matrix;
use crate::solve::DEFAULT_MAX_CONDITION;

/// The solution of a least-squares problem and what the SVD said about it.
#[derive(Debug, Clone, PartialEq)]
pub struct LstsqSolution {
    /// The minimizer `x`.
    pub x: Vec<f64>,
    /// Number of singular values kept.
    pub rank: usize,
    /// Ratio of the largest to the smallest kept singular value (2-norm condition).
    pub condition: f64,
    /// Residual norm `‖A x − b‖₂`.
    pub residual_norm: f64,
}

struct Svd {
    u: Matrix,
    s: Vec<f64>,
    v: Matrix,
}

fn svd(a: &Matrix) -> Result<Svd> {
    let svd = a.view().thin_svd().map_err(|_| LinalgError::NoConvergence {
        what: "SVD",
        iterations: 0,
        residual: f64::NAN,
    })?;
    let k = a.rows().min(a.cols());
    let sd = svd.S();
    let s = (0..k).map(|i| sd[i]).collect();
    Ok(Svd { u: Matrix::from_faer(svd.U()), s, v: Matrix::from_faer(svd.V()) })
}

fn validate(a: &Matrix, b: &[f64], what: &'static str) -> Result<()> {
    if b.len() != a.rows() {
        return Err(LinalgError::DimensionMismatch {
            what,
            expected: format!("right-hand side of length {}", a.rows()),
            found: format!("length {}", b.len()),
        });
    }
    if a.rows() == 0 || a.cols() == 0 {
        return Err(LinalgError::InvalidArgument { name: "a", reason: "empty matrix".into() });
    }
    a.check_finite(what)?;
    if b.iter().any(|v| !v.is_finite()) {
        return Err(LinalgError::NonFinite { what });
    }
    Ok(())
}

fn apply_pinv(sv: &Svd, b: &[f64], threshold: f64) -> Vec<f64> {
    let n = sv.v.rows();
    let mut x = vec![0.0; n];
    for k in (0..sv.s.len()).filter(|&k| sv.s[k] > threshold) {
        let c: f64 = (0..sv.u.rows()).map(|i| sv.u.get(i, k) * b[i]).sum::<f64>() / sv.s[k];
        for (j, xj) in x.iter_mut().enumerate() {
            *xj += sv.v.get(j, k) * c;
        }
    }
    x
}

fn finish(a: &Matrix, b: &[f64], x: Vec<f64>, rank: usize, condition: f64) -> Result<LstsqSolution> {
    if x.iter().any(|v| !v.is_finite()) {
        return Err(LinalgError::NonFinite { what: "least-squares solution" });
    }
    let ax = a.matvec(&x)?;
    let residual_norm = ax.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum::<f64>().sqrt();
    Ok(LstsqSolution { x, rank, condition, residual_norm })
}

/// Full-rank least squares `argmin_x ‖A x − b‖₂` for `A` with at least as many rows as
/// columns.
///
/// Fails with [`LinalgError::Singular`] when `A` is rank deficient and with
/// [`LinalgError::IllConditioned`] when `σ_max/σ_min` exceeds [`DEFAULT_MAX_CONDITION`];
/// use [`lstsq_min_norm`] to ask explicitly for a minimum-norm answer instead.
pub fn lstsq(a: &Matrix, b: &[f64]) -> Result<LstsqSolution> {
    let what = "least squares";
    validate(a, b, what)?;
    if a.rows() < a.cols() {
        return Err(LinalgError::DimensionMismatch {
            what,
            expected: format!("at least {} rows (one per unknown)", a.cols()),
            found: format!("{} rows", a.rows()),
        });
    }
    let sv = svd(a)?;
    let smax = sv.s.iter().cloned().fold(0.0, f64::max);
    let smin = sv.s.iter().cloned().fold(f64::INFINITY, f64::min);
    if smax == 0.0 || smin == 0.0 || smin <= smax * f64::EPSILON * a.rows().max(a.cols()) as f64 {
        return Err(LinalgError::Singular { what, condition: f64::INFINITY });
    }
    let condition = smax / smin;
    if condition > DEFAULT_MAX_CONDITION {
        return Err(LinalgError::IllConditioned { what, condition, limit: DEFAULT_MAX_CONDITION });
    }
    let x = apply_pinv(&sv, b, 0.0);
    finish(a, b, x, sv.s.len(), condition)
}

/// Minimum-norm least squares: singular values below `rcond · σ_max` are treated as zero,
/// so the answer is the shortest `x` among the minimizers of `‖A x − b‖₂` on the kept
/// subspace. This is an explicit choice of the caller (for example for the tabular softmax,
/// whose Fisher matrix has a null direction per state), never a silent fallback.
pub fn lstsq_min_norm(a: &Matrix, b: &[f64], rcond: f64) -> Result<LstsqSolution> {
    let what = "minimum-norm least squares";
    if !(rcond.is_finite() && rcond > 0.0 && rcond < 1.0) {
        return Err(LinalgError::InvalidArgument {
            name: "rcond",
            reason: format!("must lie in (0, 1), got {rcond}"),
        });
    }
    validate(a, b, what)?;
    let sv = svd(a)?;
    let smax = sv.s.iter().cloned().fold(0.0, f64::max);
    if smax == 0.0 {
        return Err(LinalgError::Singular { what, condition: f64::INFINITY });
    }
    let threshold = rcond * smax;
    let keep = sv.s.iter().filter(|&&s| s > threshold).count();
    let smin = sv.s.iter().cloned().filter(|&s| s > threshold).fold(f64::INFINITY, f64::min);
    let condition = smax / smin;
    let x = apply_pinv(&sv, b, threshold);
    finish(a, b, x, keep, condition)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn normal_equations_hold((a, b) in (1usize..6, 0usize..6).prop_flat_map(|(n, extra)| (matrix(n + extra, n), vector(n + extra)))) {
            // random matrices are full rank with probability one; skip the rare near-rank-deficient draw
            if let Ok(sol) = lstsq(&a, &b) {
                // Aᵀ(Ax − b) = 0
                let ax = a.matvec(&sol.x).unwrap();
                let r: Vec<f64> = ax.iter().zip(&b).map(|(p, q)| p - q).collect();
                let g = a.transpose().matvec(&r).unwrap();
                prop_assert!(g.iter().all(|v| v.abs() <= 1e-9 * sol.condition), "{:?}", g);
            }
        }

        #[test]
        fn min_norm_solution_is_orthogonal_to_the_null_space((a, b) in (2usize..6).prop_flat_map(|n| (matrix(n, n - 1), vector(n)))) {
            // A = M [I | e₁]: the last unknown duplicates the first, null vector (1, 0, …, 0, −1)
            let n = a.rows();
            let mut wide = Matrix::zeros(n, n);
            for i in 0..n { for j in 0..n - 1 { wide[(i, j)] = a.get(i, j); } wide[(i, n - 1)] = a.get(i, 0); }
            prop_assert!(lstsq(&wide, &b).is_err());
            let sol = lstsq_min_norm(&wide, &b, 1e-10).unwrap();
            prop_assert!((sol.x[0] - sol.x[n - 1]).abs() <= 1e-8 * (1.0 + sol.x[0].abs()));
            prop_assert!(sol.rank < n);
        }
    }

    #[test]
    fn exact_fit_and_errors() {
        let a = Matrix::from_rows(&[vec![1.0, 0.0], vec![1.0, 1.0], vec![1.0, 2.0]]).unwrap();
        let sol = lstsq(&a, &[1.0, 3.0, 5.0]).unwrap();
        assert!(max_diff(&sol.x, &[1.0, 2.0]) < 1e-12 && sol.residual_norm < 1e-12 && sol.rank == 2);
        assert!(matches!(lstsq(&a, &[1.0, 2.0]), Err(LinalgError::DimensionMismatch { .. })));
        assert!(matches!(lstsq(&a, &[1.0, f64::NAN, 0.0]), Err(LinalgError::NonFinite { .. })));
        assert!(matches!(lstsq(&a.transpose(), &[1.0, 2.0]), Err(LinalgError::DimensionMismatch { .. })));
        assert!(matches!(
            lstsq_min_norm(&a, &[1.0, 3.0, 5.0], 0.0),
            Err(LinalgError::InvalidArgument { .. })
        ));
    }
}
