//! An allocation-free LU solve on caller-owned buffers, for per-step use in hot loops.

use crate::error::{LinalgError, Result};
use crate::simd::{KernelPath, by_dim, rows, rows_mut};

/// Factors `a` (row-major `n × n`, finite) in place as `PA = LU` by partial pivoting: the
/// strict lower triangle receives `L` (unit diagonal implied), the rest `U`. `swap(k, p)`
/// is called for every row interchange so the caller can permute its right-hand side or
/// its permutation record. Returns the pivot ratio `min|uᵢᵢ| / max|uᵢᵢ|`; fails with
/// [`LinalgError::Singular`] when a pivot is below `n·ε·max|aᵢⱼ|`.
fn factor_in_place(
    a: &mut [f64],
    n: usize,
    what: &'static str,
    swap: impl FnMut(usize, usize),
) -> Result<f64> {
    factor_on(crate::simd::default_path(), a, n, what, swap)
}

/// [`factor_in_place`] on an explicit kernel path.
fn factor_on(
    path: KernelPath,
    a: &mut [f64],
    n: usize,
    what: &'static str,
    swap: impl FnMut(usize, usize),
) -> Result<f64> {
    crate::simd::arch(path).dispatch(Factor { a, n, what, swap })
}

/// [`factor_in_place`], compiled per instruction set (`simd.rs`): the elimination updates a
/// row as one element-wise sweep `a_i,k+1.. −= f·a_k,k+1..`, the same operations in the same
/// order as the scalar loop it replaced.
struct Factor<'a, F> {
    a: &'a mut [f64],
    n: usize,
    what: &'static str,
    swap: F,
}

impl<F: FnMut(usize, usize)> pulp::WithSimd for Factor<'_, F> {
    type Output = Result<f64>;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> Result<f64> {
        let Factor { a, n, what, swap } = self;
        by_dim!(n, factor_small(a, what, swap), factor_general(a, n, what, swap))
    }
}

/// [`factor_general`] at a dimension `D ≤ 16` known at compile time, on the rows as arrays:
/// the same pivot search, interchanges, multipliers and skipped zero multipliers. The
/// elimination of a row updates the entries `j > k` (a scalar head to the next multiple of
/// four, then whole blocks of four that vectorize), each with `a_ij + (−f)·a_kj`, which is
/// `a_ij − f·a_kj` to the bit (`(−f)·x = −(f·x)` exactly, `x + (−y) = x − y` by definition).
#[inline(always)]
#[allow(clippy::needless_range_loop)] // index loops of known bounds: no iterator overhead
fn factor_small<const D: usize>(
    a: &mut [f64],
    what: &'static str,
    mut swap: impl FnMut(usize, usize),
) -> Result<f64> {
    let m = rows_mut::<D>(a);
    // max|a_ij| column-wise then across: the maximum of finite numbers (every caller checks
    // finiteness first), in any order the same
    let mut col_max = [0.0f64; D];
    for row in m.iter() {
        for j in 0..D {
            let v = row[j].abs();
            col_max[j] = if v > col_max[j] { v } else { col_max[j] };
        }
    }
    let scale = col_max.iter().fold(0.0f64, |m, &v| m.max(v));
    let tiny = scale * f64::EPSILON * D as f64;
    let (mut pmin, mut pmax) = (f64::INFINITY, 0.0f64);
    for k in 0..D {
        let mut piv = k;
        let mut best = m[k][k].abs();
        for i in k + 1..D {
            let v = m[i][k].abs();
            if v > best {
                best = v;
                piv = i;
            }
        }
        if best <= tiny || scale == 0.0 {
            return Err(LinalgError::Singular { what, condition: f64::INFINITY });
        }
        if piv != k {
            m.swap(k, piv);
            swap(k, piv);
        }
        pmin = pmin.min(best);
        pmax = pmax.max(best);
        let ukk = 1.0 / m[k][k];
        let pivot_row = m[k];
        // the entries `j > k`: a scalar head up to the next multiple of four, whole blocks
        // of four, a scalar tail (plain vector loads and stores: a select over the whole row
        // became masked stores, which are slow on AMD's cores)
        let start = k + 1;
        let aligned = start.next_multiple_of(4).min(D);
        // the blocks of four end at the last multiple of four (a scalar tail when 4 ∤ D)
        let blocks_end = aligned + (D - aligned) / 4 * 4;
        for i in k + 1..D {
            let row = &mut m[i];
            let f = row[k] * ukk;
            row[k] = f;
            if f != 0.0 {
                let neg_f = -f;
                for j in start..aligned {
                    row[j] += neg_f * pivot_row[j];
                }
                for b in (aligned..blocks_end).step_by(4) {
                    let r: [f64; 4] = row[b..b + 4].try_into().expect("a block of four");
                    let p: [f64; 4] = pivot_row[b..b + 4].try_into().expect("a block of four");
                    let updated: [f64; 4] = std::array::from_fn(|l| r[l] + neg_f * p[l]);
                    row[b..b + 4].copy_from_slice(&updated);
                }
                for j in blocks_end.max(aligned)..D {
                    row[j] += neg_f * pivot_row[j];
                }
            }
        }
    }
    Ok(pmin / pmax)
}

/// The partial-pivoting factorization at any dimension.
#[inline(always)]
fn factor_general(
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
        let (top, below) = a.split_at_mut((k + 1) * n);
        let pivot_row = &top[k * n + k + 1..(k + 1) * n];
        for row in below.chunks_exact_mut(n) {
            let f = row[k] * ukk;
            row[k] = f;
            if f != 0.0 {
                crate::simd::axmy(&mut row[k + 1..], f, pivot_row);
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
    if !(crate::simd::all_finite(a) && crate::simd::all_finite(x)) {
        return Err(LinalgError::NonFinite { what: "in-place LU matrix" });
    }
    let ratio = factor_in_place(a, n, "in-place LU", |k, p| x.swap(k, p))?;
    substitute_in_place(a, x, n);
    if !crate::simd::all_finite(x) {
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
    invert_on(crate::simd::default_path(), a, inv, perm, n)
}

/// [`lu_invert_in_place`] on an explicit kernel path.
pub(crate) fn invert_on(
    path: KernelPath,
    a: &mut [f64],
    inv: &mut [f64],
    perm: &mut [usize],
    n: usize,
) -> Result<f64> {
    if a.len() != n * n || inv.len() != n * n || perm.len() != n {
        return Err(LinalgError::DimensionMismatch {
            what: "in-place inverse",
            expected: format!("{n}x{n} matrices and a length-{n} permutation"),
            found: format!("{}, {} and {} elements", a.len(), inv.len(), perm.len()),
        });
    }
    if !crate::simd::all_finite(a) {
        return Err(LinalgError::NonFinite { what: "in-place inverse matrix" });
    }
    for (i, p) in perm.iter_mut().enumerate() {
        *p = i;
    }
    let ratio = factor_on(path, a, n, "in-place inverse", |k, p| perm.swap(k, p))?;
    crate::simd::arch(path).dispatch(Invert { a, inv, perm, n });
    if !crate::simd::all_finite(inv) {
        return Err(LinalgError::Singular { what: "in-place inverse", condition: f64::INFINITY });
    }
    Ok(ratio)
}

/// `A⁻¹` from the LU factors by rows: row `i` of `L⁻¹P` is `e_{p(i)} − Σ_{j<i} l_ij (row j)`,
/// then row `i` of `U⁻¹(L⁻¹P)` is `(row i − Σ_{j>i} u_ij (row j))/u_ii`, each sum an
/// element-wise sweep in ascending `j`. Every entry sees the operations of the former
/// column-by-column substitution in the same order (the columns are independent), so the
/// bits are unchanged; the sweeps vectorize (`simd.rs`), the strided columns did not.
struct Invert<'a> {
    a: &'a [f64],
    inv: &'a mut [f64],
    perm: &'a [usize],
    n: usize,
}

impl pulp::WithSimd for Invert<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Invert { a, inv, perm, n } = self;
        by_dim!(n, invert_small(a, inv, perm), invert_general(a, inv, perm, n))
    }
}

/// [`invert_general`] at a dimension `D ≤ 16` known at compile time: the same sweeps in the
/// same order on the rows as arrays, the row being formed in registers; each `x −= l·y` is
/// written `x += (−l)·y` (the same bits, see [`factor_small`]).
#[inline(always)]
fn invert_small<const D: usize>(a: &[f64], inv: &mut [f64], perm: &[usize]) {
    let (m, inv) = (rows::<D>(a), rows_mut::<D>(inv));
    for i in 0..D {
        let mut row = [0.0f64; D];
        for (c, x) in row.iter_mut().enumerate() {
            *x = if perm[i] == c { 1.0 } else { 0.0 };
        }
        for j in 0..i {
            let neg_l = -m[i][j];
            let row_j = &inv[j];
            for c in 0..D {
                row[c] += neg_l * row_j[c];
            }
        }
        inv[i] = row;
    }
    for i in (0..D).rev() {
        let mut row = inv[i];
        for j in i + 1..D {
            let neg_u = -m[i][j];
            let row_j = &inv[j];
            for c in 0..D {
                row[c] += neg_u * row_j[c];
            }
        }
        let uii = m[i][i];
        for x in row.iter_mut() {
            *x /= uii;
        }
        inv[i] = row;
    }
}

/// `A⁻¹` from the LU factors at any dimension.
#[inline(always)]
fn invert_general(a: &[f64], inv: &mut [f64], perm: &[usize], n: usize) {
    for i in 0..n {
        let (done, rest) = inv.split_at_mut(i * n);
        let row = &mut rest[..n];
        for (c, x) in row.iter_mut().enumerate() {
            *x = if perm[i] == c { 1.0 } else { 0.0 };
        }
        for (j, row_j) in done.chunks_exact(n).enumerate() {
            crate::simd::axmy(row, a[i * n + j], row_j);
        }
    }
    for i in (0..n).rev() {
        let (head, tail) = inv.split_at_mut((i + 1) * n);
        let row = &mut head[i * n..];
        for (j, row_j) in tail.chunks_exact(n).enumerate() {
            crate::simd::axmy(row, a[i * n + i + 1 + j], row_j);
        }
        let uii = a[i * n + i];
        row.iter_mut().for_each(|x| *x /= uii);
    }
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

    /// The former scalar factorization and column-by-column inverse, kept as the reference.
    fn reference_inverse(a: &mut [f64], inv: &mut [f64], n: usize) {
        let mut perm: Vec<usize> = (0..n).collect();
        for k in 0..n {
            let mut piv = k;
            let mut best = a[k * n + k].abs();
            for i in k + 1..n {
                if a[i * n + k].abs() > best {
                    best = a[i * n + k].abs();
                    piv = i;
                }
            }
            if piv != k {
                for j in 0..n {
                    a.swap(k * n + j, piv * n + j);
                }
                perm.swap(k, piv);
            }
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
    }

    /// Both kernel paths give the former scalar code's factors and inverse, bit for bit.
    #[test]
    fn every_kernel_path_gives_the_former_bits() {
        use rand::{RngExt, SeedableRng};
        let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<u64>>();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        // every small-dimension kernel (1 ..= 16) and the general one on either side
        for n in (1usize..=17).chain([32]) {
            for _ in 0..20 {
                let a: Vec<f64> = (0..n * n).map(|_| rng.random_range(-1.0..1.0)).collect();
                let (mut ra, mut rinv) = (a.clone(), vec![0.0; n * n]);
                reference_inverse(&mut ra, &mut rinv, n);
                for path in [KernelPath::Portable, KernelPath::Native] {
                    let (mut m, mut inv, mut perm) = (a.clone(), vec![0.0; n * n], vec![0; n]);
                    invert_on(path, &mut m, &mut inv, &mut perm, n).unwrap();
                    assert_eq!(bits(&m), bits(&ra), "factors, n {n}, {path:?}");
                    assert_eq!(bits(&inv), bits(&rinv), "inverse, n {n}, {path:?}");
                }
            }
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
