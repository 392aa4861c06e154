//! An allocation-free LU solve on caller-owned buffers, for per-step use in hot loops.

use crate::error::{LinalgError, Result};

/// Factors `a` (row-major `n × n`, finite) in place as `PA = LU` by partial pivoting: the
/// strict lower triangle receives `L` (unit diagonal implied), the rest `U`. `swap(k, p)`
/// is called for every row interchange so the caller can permute its right-hand side or
/// its permutation record. Returns the pivot ratio `min|uᵢᵢ| / max|uᵢᵢ|`; fails with
/// [`LinalgError::Singular`] when a pivot is below `n·ε·max|aᵢⱼ|`.
fn factor_in_place(
    a: &mut [f64],
    n: usize,
    what: &'static str,
    mut swap: impl FnMut(usize, usize),
) -> Result<f64> {
    let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let tiny = scale * f64::EPSILON * n as f64;
    let (mut pmin, mut pmax) = (f64::INFINITY, 0.0f64);
    for k in 0..n {
        // partial pivoting: the largest entry of column k at or below the diagonal
        let mut piv = k;
        let mut best = a[k * n + k].abs();
        for i in k + 1..n {
            let v = a[i * n + k].abs();
            if v > best {
                best = v;
                piv = i;
            }
        }
        if best <= tiny || scale == 0.0 {
            return Err(LinalgError::Singular { what, condition: f64::INFINITY });
        }
        if piv != k {
            for j in 0..n {
                a.swap(k * n + j, piv * n + j);
            }
            swap(k, piv);
        }
        pmin = pmin.min(best);
        pmax = pmax.max(best);
        let ukk = 1.0 / a[k * n + k];
        for i in k + 1..n {
            let f = a[i * n + k] * ukk;
            a[i * n + k] = f;
            if f != 0.0 {
                for j in k + 1..n {
                    a[i * n + j] -= f * a[k * n + j];
                }
            }
        }
    }
    Ok(pmin / pmax)
}

/// Solves `L U x = y` for the factors left by [`factor_in_place`], in place (`x` holds the
/// permuted right-hand side on entry). Zero multipliers are skipped, as in elimination.
fn substitute_in_place(a: &[f64], x: &mut [f64], n: usize) {
    for i in 1..n {
        let mut s = x[i];
        for k in 0..i {
            let l = a[i * n + k];
            if l != 0.0 {
                s -= l * x[k];
            }
        }
        x[i] = s;
    }
    for k in (0..n).rev() {
        let mut s = x[k];
        for j in k + 1..n {
            s -= a[k * n + j] * x[j];
        }
        x[k] = s / a[k * n + k];
    }
}

/// Solves `A x = b` in place by Gaussian elimination with partial pivoting.
///
/// `a` is row-major `n × n` and is overwritten by its LU factors; `x` holds `b` on entry and
/// the solution on exit. Nothing is allocated, so the exact LSTD-Q critic can solve at every
/// step. Returns the pivot ratio `min|uᵢᵢ| / max|uᵢᵢ|`, a cheap lower-quality substitute for
/// `1/κ` (use [`crate::Lu`] for the exact condition number off the hot path).
///
/// Fails with [`LinalgError::Singular`] when a pivot is below `n·ε·max|aᵢⱼ|` (the matrix is
/// singular to working precision) or the solution is not finite; the buffers then hold
/// partial results.
pub fn lu_solve_in_place(a: &mut [f64], x: &mut [f64], n: usize) -> Result<f64> {
    if a.len() != n * n || x.len() != n {
        return Err(LinalgError::DimensionMismatch {
            what: "in-place LU",
            expected: format!("{}x{} matrix and length-{} vector", n, n, n),
            found: format!("{} and {} elements", a.len(), x.len()),
        });
    }
    if a.iter().chain(x.iter()).any(|v| !v.is_finite()) {
        return Err(LinalgError::NonFinite { what: "in-place LU matrix" });
    }
    let ratio = factor_in_place(a, n, "in-place LU", |k, p| x.swap(k, p))?;
    substitute_in_place(a, x, n);
    if x.iter().any(|v| !v.is_finite()) {
        return Err(LinalgError::Singular { what: "in-place LU", condition: f64::INFINITY });
    }
    Ok(ratio)
}

/// Inverts `A` without allocating: `a` (row-major `n × n`) is overwritten by its LU
/// factors, `inv` receives `A⁻¹`, `perm` (length `n`) is scratch for the row permutation.
///
/// The factorization of [`lu_solve_in_place`], then `n` triangular solves, O(n³). Returns
/// the pivot ratio `min|uᵢᵢ| / max|uᵢᵢ|`; fails with [`LinalgError::Singular`] under the
/// same pivot cut-off or when the inverse is not finite.
pub fn lu_invert_in_place(a: &mut [f64], inv: &mut [f64], perm: &mut [usize], n: usize) -> Result<f64> {
    if a.len() != n * n || inv.len() != n * n || perm.len() != n {
        return Err(LinalgError::DimensionMismatch {
            what: "in-place inverse",
            expected: format!("{n}x{n} matrices and a length-{n} permutation"),
            found: format!("{}, {} and {} elements", a.len(), inv.len(), perm.len()),
        });
    }
    if a.iter().any(|v| !v.is_finite()) {
        return Err(LinalgError::NonFinite { what: "in-place inverse matrix" });
    }
    for (i, p) in perm.iter_mut().enumerate() {
        *p = i;
    }
    let ratio = factor_in_place(a, n, "in-place inverse", |k, p| perm.swap(k, p))?;
    // column c of A⁻¹ solves L U x = P e_c; `inv`'s rows serve as the work vector, column
    // by column (row-major `inv`, so column c is strided)
    for c in 0..n {
        for i in 0..n {
            let mut s = if perm[i] == c { 1.0 } else { 0.0 };
            for j in 0..i {
                s -= a[i * n + j] * inv[j * n + c];
            }
            inv[i * n + c] = s;
        }
        for i in (0..n).rev() {
            let mut s = inv[i * n + c];
            for j in i + 1..n {
                s -= a[i * n + j] * inv[j * n + c];
            }
            inv[i * n + c] = s / a[i * n + i];
        }
    }
    if inv.iter().any(|v| !v.is_finite()) {
        return Err(LinalgError::Singular { what: "in-place inverse", condition: f64::INFINITY });
    }
    Ok(ratio)
}

/// The 1-norm `max_j Σ_i |m_ij|` of a row-major `n × n` matrix.
pub fn norm_1_row_major(m: &[f64], n: usize) -> f64 {
    (0..n).map(|j| (0..n).map(|i| m[i * n + j].abs()).sum::<f64>()).fold(0.0, f64::max)
}

/// The exact 1-norm condition number `‖A‖₁‖A⁻¹‖₁` without allocating: `a` (row-major
/// `n × n`) holds `A` on entry and its LU factors on exit, `inv` receives `A⁻¹`, `perm` is
/// scratch (as in [`lu_invert_in_place`]). `+∞` when `A` is zero, singular to working
/// precision, or `κ₁ε ≥ 1`.
pub fn condition_in_place(a: &mut [f64], inv: &mut [f64], perm: &mut [usize], n: usize) -> f64 {
    let norm_a = norm_1_row_major(a, n);
    if norm_a == 0.0 || lu_invert_in_place(a, inv, perm, n).is_err() {
        return f64::INFINITY;
    }
    let condition = norm_a * norm_1_row_major(inv, n);
    if condition.is_finite() && condition * f64::EPSILON < 1.0 { condition } else { f64::INFINITY }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn agrees_with_faer_lu((a, b) in (1usize..12).prop_flat_map(|n| (well_conditioned(n), vector(n)))) {
            let n = a.rows();
            let mut m = a.as_slice().to_vec();
            let mut x = b.clone();
            lu_solve_in_place(&mut m, &mut x, n).unwrap();
            let y = crate::solve(&a, &b).unwrap();
            prop_assert!(max_diff(&x, &y) <= 1e-11);
        }
    }

    proptest! {
        #[test]
        fn in_place_inverse_agrees_with_faer(a in (1usize..12).prop_flat_map(well_conditioned)) {
            let n = a.rows();
            let (mut m, mut inv, mut perm) = (a.as_slice().to_vec(), vec![0.0; n * n], vec![0; n]);
            lu_invert_in_place(&mut m, &mut inv, &mut perm, n).unwrap();
            let reference = crate::inverse(&a).unwrap();
            prop_assert!(max_diff(&inv, reference.as_slice()) <= 1e-12);
        }
    }

    #[test]
    fn singular_inverse_is_an_error() {
        let (mut a, mut inv, mut perm) = (vec![1.0, 2.0, 2.0, 4.0], vec![0.0; 4], vec![0; 2]);
        assert!(matches!(
            lu_invert_in_place(&mut a, &mut inv, &mut perm, 2),
            Err(LinalgError::Singular { .. })
        ));
        let mut nan = vec![f64::NAN, 0.0, 0.0, 1.0];
        assert!(matches!(
            lu_invert_in_place(&mut nan, &mut inv, &mut perm, 2),
            Err(LinalgError::NonFinite { .. })
        ));
        assert!(lu_invert_in_place(&mut [1.0; 3], &mut inv, &mut perm, 2).is_err());
    }

    #[test]
    fn singular_is_an_error() {
        let mut a = vec![1.0, 2.0, 2.0, 4.0];
        let mut x = vec![1.0, 1.0];
        assert!(matches!(lu_solve_in_place(&mut a, &mut x, 2), Err(LinalgError::Singular { .. })));
        let mut z = vec![0.0; 4];
        assert!(lu_solve_in_place(&mut z, &mut x, 2).is_err());
        let mut nan = vec![f64::NAN, 0.0, 0.0, 1.0];
        assert!(matches!(lu_solve_in_place(&mut nan, &mut x, 2), Err(LinalgError::NonFinite { .. })));
        assert!(lu_solve_in_place(&mut [1.0; 3], &mut x, 2).is_err());
    }
}
