//! A recursively updated inverse for rank-one updates with forgetting (Sherman–Morrison).

use crate::error::{LinalgError, Result};

/// Maintains `A` and `A⁻¹` under `A ← βA + u vᵀ` in O(d²) per update, without allocation.
///
/// `A` starts at `A₀ = δI` (so `A⁻¹ = I/δ`): `δ > 0` is a regularization and an explicit,
/// visible argument. With forgetting `β ∈ (0, 1]` the whole matrix, regularization
/// included, is scaled by `β`; `β = 0` restarts from `δI`. Because rounding errors in the
/// inverse accumulate, [`RecursiveInverse::rebuild`] recomputes `A⁻¹` from the accumulated
/// `A` by a checked LU solve.
///
/// This is the recursive critic of LSTD-Q(λ) (Table 1), whose `A` is not symmetric.
///
/// ```
/// use nac_linalg::RecursiveInverse;
/// let mut r = RecursiveInverse::new(2, 1.0).unwrap();
/// r.rank_one_update(&[1.0, 0.0], &[0.0, 1.0]).unwrap(); // A = [[1, 1], [0, 1]]
/// let mut x = [0.0; 2];
/// r.try_solve_into(&[2.0, 1.0], &mut x).unwrap();
/// assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] - 1.0).abs() < 1e-12);
/// ```
#[derive(Debug, Clone)]
pub struct RecursiveInverse {
    d: usize,
    delta: f64,
    a: Vec<f64>,
    inv: Vec<f64>,
    inv_u: Vec<f64>,
    vt_inv: Vec<f64>,
    lu: Vec<f64>,
    inv_new: Vec<f64>,
    perm: Vec<usize>,
}

/// Relative size below which `1 + vᵀA⁻¹u` counts as zero (the update would make `A`
/// singular).
const DENOMINATOR_TOLERANCE: f64 = 1e-12;

impl RecursiveInverse {
    /// A `d × d` recursive inverse starting from `A₀ = δI`.
    pub fn new(d: usize, delta: f64) -> Result<Self> {
        if d == 0 {
            return Err(LinalgError::InvalidArgument { name: "d", reason: "must be at least 1".into() });
        }
        if !(delta.is_finite() && delta > 0.0) {
            return Err(LinalgError::InvalidArgument {
                name: "delta",
                reason: format!("initial regularization must be finite and > 0, got {delta}"),
            });
        }
        let mut r = Self {
            d,
            delta,
            a: vec![0.0; d * d],
            inv: vec![0.0; d * d],
            inv_u: vec![0.0; d],
            vt_inv: vec![0.0; d],
            lu: vec![0.0; d * d],
            inv_new: vec![0.0; d * d],
            perm: vec![0; d],
        };
        r.reset();
        Ok(r)
    }

    /// Dimension `d`.
    pub fn dim(&self) -> usize {
        self.d
    }

    /// The initial regularization `δ`.
    pub fn delta(&self) -> f64 {
        self.delta
    }

    /// Restarts from `A = δI`.
    pub fn reset(&mut self) {
        let d = self.d;
        self.a.fill(0.0);
        self.inv.fill(0.0);
        for i in 0..d {
            self.a[i * d + i] = self.delta;
            self.inv[i * d + i] = 1.0 / self.delta;
        }
    }

    /// Forgetting `A ← βA` (`β ∈ [0, 1]`); `β = 0` restarts from `δI`.
    pub fn forget(&mut self, beta: f64) -> Result<()> {
        if !(0.0..=1.0).contains(&beta) {
            return Err(LinalgError::InvalidArgument {
                name: "beta",
                reason: format!("forgetting factor must lie in [0, 1], got {beta}"),
            });
        }
        if beta == 0.0 {
            self.reset();
        } else if beta != 1.0 {
            let ib = 1.0 / beta;
            self.a.iter_mut().for_each(|x| *x *= beta);
            self.inv.iter_mut().for_each(|x| *x *= ib);
        }
        Ok(())
    }

    /// `A ← A + u vᵀ`, updating `A⁻¹` by Sherman–Morrison:
    /// `(A + uvᵀ)⁻¹ = A⁻¹ − (A⁻¹u)(vᵀA⁻¹) / (1 + vᵀA⁻¹u)`.
    ///
    /// Fails, leaving the state unchanged, when `u` or `v` has the wrong length or a
    /// non-finite entry, or when `1 + vᵀA⁻¹u` vanishes (the updated `A` would be singular).
    pub fn rank_one_update(&mut self, u: &[f64], v: &[f64]) -> Result<()> {
        let d = self.d;
        if u.len() != d || v.len() != d {
            return Err(LinalgError::DimensionMismatch {
                what: "rank-one update",
                expected: format!("vectors of length {d}"),
                found: format!("lengths {} and {}", u.len(), v.len()),
            });
        }
        if u.iter().chain(v).any(|x| !x.is_finite()) {
            return Err(LinalgError::NonFinite { what: "rank-one update vectors" });
        }
        // inv_u = A⁻¹ u ; vt_inv = vᵀ A⁻¹
        self.vt_inv.fill(0.0);
        matvec(&self.inv, u, &mut self.inv_u);
        for (row, &vi) in self.inv.chunks_exact(d).zip(v) {
            if vi != 0.0 {
                axpy(&mut self.vt_inv, vi, row);
            }
        }
        let vt_inv_u: f64 = v.iter().zip(&self.inv_u).map(|(a, b)| a * b).sum();
        let denom = 1.0 + vt_inv_u;
        if !denom.is_finite() || denom.abs() <= DENOMINATOR_TOLERANCE * (1.0 + vt_inv_u.abs()) {
            return Err(LinalgError::Singular { what: "Sherman-Morrison update", condition: f64::INFINITY });
        }
        let inv_denom = 1.0 / denom;
        let rows = self.a.chunks_exact_mut(d).zip(self.inv.chunks_exact_mut(d));
        for (i, (arow, row)) in rows.enumerate() {
            let ci = self.inv_u[i] * inv_denom;
            axpy(arow, u[i], v);
            axmy(row, ci, &self.vt_inv);
        }
        Ok(())
    }

    /// Forgetting followed by a rank-one update: `A ← βA + u vᵀ`.
    pub fn update(&mut self, beta: f64, u: &[f64], v: &[f64]) -> Result<()> {
        self.forget(beta)?;
        self.rank_one_update(u, v)
    }

    /// `x = A⁻¹ b` from the maintained inverse, O(d²), allocation-free.
    ///
    /// Fails with [`LinalgError::DimensionMismatch`] (an O(1) check, before anything is
    /// written) unless `b.len() == d` and `x.len() == d`.
    pub fn try_solve_into(&self, b: &[f64], x: &mut [f64]) -> Result<()> {
        let d = self.d;
        if b.len() != d || x.len() != d {
            return Err(LinalgError::DimensionMismatch {
                what: "recursive-inverse solve",
                expected: format!("right-hand side and solution of length {d}"),
                found: format!("lengths {} and {}", b.len(), x.len()),
            });
        }
        matvec(&self.inv, b, x);
        Ok(())
    }

    /// `x = A⁻¹ b` from the maintained inverse, O(d²), allocation-free; the panicking form of
    /// [`try_solve_into`](Self::try_solve_into).
    ///
    /// # Panics
    ///
    /// When `b.len() != d` or `x.len() != d` (in every build profile).
    pub fn solve_into(&self, b: &[f64], x: &mut [f64]) {
        if self.try_solve_into(b, x).is_err() {
            panic!(
                "RecursiveInverse::solve_into: right-hand side and solution must have length {}, got {} and {}",
                self.d,
                b.len(),
                x.len()
            );
        }
    }

    /// Recomputes `A⁻¹` from the accumulated `A` (stops drift) by an allocation-free
    /// partial-pivoting LU in preallocated scratch, O(d³). Returns the pivot ratio
    /// `min|uᵢᵢ|/max|uᵢᵢ|` (a cheap indicator of conditioning; small is bad).
    ///
    /// Fails with [`LinalgError::Singular`] when `A` is singular to working precision; the
    /// maintained inverse is then left unchanged.
    pub fn rebuild(&mut self) -> Result<f64> {
        self.lu.copy_from_slice(&self.a);
        let ratio =
            crate::dense_lu::lu_invert_in_place(&mut self.lu, &mut self.inv_new, &mut self.perm, self.d)?;
        std::mem::swap(&mut self.inv, &mut self.inv_new);
        Ok(ratio)
    }

    /// The accumulated matrix `A` (row-major).
    pub fn matrix(&self) -> &[f64] {
        &self.a
    }

    /// The maintained inverse `A⁻¹` (row-major).
    pub fn inverse(&self) -> &[f64] {
        &self.inv
    }

    /// The 1-norm condition number `‖A‖₁‖A⁻¹‖₁` from the maintained matrices, O(d²).
    pub fn condition_estimate(&self) -> f64 {
        crate::norm_1_row_major(&self.a, self.d) * crate::norm_1_row_major(&self.inv, self.d)
    }
}

// The O(d²) kernels of the update, as separate, non-inlined functions taking slices: only
// at a function boundary does the compiler know that the rows of `A⁻¹` and the buffers of
// `self` do not alias, and only then does it vectorize the loops (inlined into
// `rank_one_update` they compiled to scalar code). Roundings are unchanged: the element-wise
// loops are element-wise, and the dot products of four rows are interleaved with each row
// still summed left to right from −0.0, exactly as `Iterator::sum` does.

/// `y += a·x`, element by element.
#[inline(never)]
fn axpy(y: &mut [f64], a: f64, x: &[f64]) {
    for (yi, &xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

/// `y −= a·x`, element by element.
#[inline(never)]
fn axmy(y: &mut [f64], a: f64, x: &[f64]) {
    for (yi, &xi) in y.iter_mut().zip(x) {
        *yi -= a * xi;
    }
}

/// `out = M x` for the row-major `out.len() × x.len()` matrix `m`; each entry is the
/// left-to-right sum `Σ_j m_ij x_j` starting from −0.0 (as `Iterator::sum`).
#[inline(never)]
fn matvec(m: &[f64], x: &[f64], out: &mut [f64]) {
    let d = x.len();
    let mut blocks = m.chunks_exact(4 * d);
    let mut outs = out.chunks_exact_mut(4);
    for (rows, o) in (&mut blocks).zip(&mut outs) {
        let (r0, rest) = rows.split_at(d);
        let (r1, rest) = rest.split_at(d);
        let (r2, r3) = rest.split_at(d);
        let (mut s0, mut s1, mut s2, mut s3) = (-0.0, -0.0, -0.0, -0.0);
        for j in 0..d {
            let xj = x[j];
            s0 += r0[j] * xj;
            s1 += r1[j] * xj;
            s2 += r2[j] * xj;
            s3 += r3[j] * xj;
        }
        o.copy_from_slice(&[s0, s1, s2, s3]);
    }
    for (row, o) in blocks.remainder().chunks_exact(d).zip(outs.into_remainder()) {
        let mut s = -0.0;
        for (&a, &b) in row.iter().zip(x) {
            s += a * b;
        }
        *o = s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::matrix::Matrix;
    use crate::norm_1_row_major as norm_1;
    use crate::solve::{Lu, SolveOptions};
    use crate::testing::*;
    use proptest::prelude::*;

    /// Largest 1-norm condition number allowed along a generated trajectory.
    const KAPPA_MAX: f64 = 1e8;
    /// Largest cancellation factor (`g_k`, `h_k` below) of an applied update.
    const CANCEL_MAX: f64 = 4.0;
    /// The constant of the drift bound `C·d·N·ε·κ_max` (see `agrees_with_a_fresh_inverse`).
    const C_DRIFT: f64 = 32.0;

    /// `‖X − Y‖₁ / ‖Y‖₁` for row-major `d × d` matrices.
    fn rel_err_1(x: &[f64], y: &[f64], d: usize) -> f64 {
        let diff: Vec<f64> = x.iter().zip(y).map(|(a, b)| a - b).collect();
        norm_1(&diff, d) / norm_1(y, d)
    }

    /// Steps `(β, s, u, v)`: forgetting `β` (1, in `[0.9, 1)`, or 0 = restart), then the
    /// update `(10^s·u) vᵀ`, `s ∈ [−2, 2]`, so that `κ(A)` spans many decades.
    fn updates(d: usize) -> impl Strategy<Value = Vec<(f64, f64, Vec<f64>, Vec<f64>)>> {
        proptest::collection::vec(
            (
                prop_oneof![20 => Just(1.0), 20 => 0.9f64..1.0, 1 => Just(0.0)],
                -2.0f64..2.0,
                vector(d),
                vector(d),
            ),
            1..60,
        )
    }

    proptest! {
        /// The drift of the recursive inverse against a fresh inverse of the same `A`, with a
        /// tolerance from first-order perturbation theory.
        ///
        /// Step `k` (`A_k = βA_{k−1} + uvᵀ`) rounds (a) the accumulated matrix, at relative
        /// level `~dε·g_k` with `g_k = (‖βA_{k−1}‖₁ + ‖u‖₁‖v‖_∞)/‖A_k‖₁` (size of the terms
        /// over the result): the recursive inverse is that of the unrounded sum, a matrix that
        /// far from the stored `A_k`, which its inverse sees amplified by `κ₁(A_k)`; and (b)
        /// the inverse itself, at
        /// relative level `~dε·h_k` with `h_k = ‖(βA_{k−1})⁻¹‖₁/‖A_k⁻¹‖₁` (the correction
        /// subtracted is of the size of the old inverse). An exact Sherman–Morrison step maps
        /// `(A + E)⁻¹` to `(A + E + uvᵀ)⁻¹`, carrying an earlier perturbation `E` forward
        /// unchanged (scaled by later forgetting), so the errors add rather than compound, and
        /// to first order the relative error of the inverse after `N` updates since the last
        /// restart is at most `c·d·ε·Σ_k (κ_k g_k + h_k) ≤ c·d·N·ε·G·2κ_max` when every
        /// `g_k, h_k ≤ G`.
        ///
        /// The trajectories are shaped so that this is a real test: an update is applied, to
        /// the kernel and to the reference alike, only when `g_k, h_k ≤ G = 4` (no
        /// catastrophic cancellation, whose drift `rebuild` exists for) and
        /// `κ₁(A_k) ≤ 10⁸`. The asserted bound is `C·d·N·ε·κ_max` with `C = 32` (`= 2G·c`,
        /// `c = 4`); it stays below `32·9·59·ε·10⁸ ≈ 4·10⁻⁴`, far under the `O(1)` error of
        /// a wrong update, while κ still spans `1 … 10⁸`. (Measured over 3·10⁴ such
        /// trajectories, the worst ratio `err/(d·N·ε·κ_max)` was below 6.)
        #[test]
        fn agrees_with_a_fresh_inverse((d, delta_exp, ups) in (1usize..10).prop_flat_map(|d| (Just(d), -3.0f64..0.3, updates(d)))) {
            let delta = 10f64.powf(delta_exp);
            let mut r = RecursiveInverse::new(d, delta).unwrap();
            // direct reference: A accumulated independently, inverted afresh
            let mut a = Matrix::identity(d).scaled(delta);
            // updates since the last restart, and the largest κ₁(A_k) among them (κ₁(δI) = 1)
            let (mut n_since, mut kappa_max) = (0usize, 1.0f64);
            let exact = SolveOptions { max_condition: f64::INFINITY };
            for (beta, s, u, v) in &ups {
                let u: Vec<f64> = u.iter().map(|x| x * 10f64.powf(*s)).collect();
                let start = if *beta == 0.0 { Matrix::identity(d).scaled(delta) } else { a.scaled(*beta) };
                let mut next = start.clone();
                for i in 0..d { for j in 0..d { next[(i, j)] += u[i] * v[j]; } }
                // shaping: skip (on both sides) an update that is ill-conditioned or cancels
                let Ok(lu_next) = Lu::new(&next, SolveOptions { max_condition: KAPPA_MAX }) else { continue };
                let lu_start = Lu::new(&start, exact).unwrap();
                let terms = start.norm_1() + u.iter().map(|x| x.abs()).sum::<f64>() * v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                let g = terms / next.norm_1();
                let h = lu_start.inverse().norm_1() / lu_next.inverse().norm_1();
                if g > CANCEL_MAX || h > CANCEL_MAX { continue; }
                // such an update is well away from singular and must be accepted
                let applied = r.update(*beta, &u, v);
                prop_assert!(applied.is_ok(), "{:?}", applied);
                a = next;
                if *beta == 0.0 { n_since = 0; kappa_max = 1.0; }
                n_since += 1;
                kappa_max = kappa_max.max(lu_next.condition());
            }
            prop_assert!(max_diff(r.matrix(), a.as_slice()) <= 1e-12 * (1.0 + a.max_abs()));
            let lu = Lu::new(&a, exact).unwrap();
            let inv = lu.inverse();
            let eps = f64::EPSILON;
            let bound = C_DRIFT * d as f64 * n_since.max(1) as f64 * eps * kappa_max;
            prop_assert!(bound < 1e-3, "bound {bound:e} too loose to test anything");
            let err = rel_err_1(r.inverse(), inv.as_slice(), d);
            prop_assert!(err <= bound, "relative error {err:e} > bound {bound:e} (d {d}, N {n_since}, kappa_max {kappa_max:e})");
            // rebuild gives the fresh inverse to the accuracy of a backward-stable LU inverse,
            // relative error O(d·ε·κ₁(A))
            let mut rb = r.clone();
            rb.rebuild().unwrap();
            let err_rb = rel_err_1(rb.inverse(), inv.as_slice(), d);
            let bound_rb = C_DRIFT * d as f64 * eps * lu.condition();
            prop_assert!(err_rb <= bound_rb, "rebuild: relative error {err_rb:e} > {bound_rb:e}");
        }
    }

    #[test]
    fn beta_zero_restarts_from_the_regularization() {
        let mut r = RecursiveInverse::new(3, 2.0).unwrap();
        r.rank_one_update(&[1.0, 2.0, 3.0], &[0.5, -1.0, 0.0]).unwrap();
        r.forget(0.0).unwrap();
        assert_eq!(r.matrix(), Matrix::identity(3).scaled(2.0).as_slice());
        assert_eq!(r.inverse(), Matrix::identity(3).scaled(0.5).as_slice());
    }

    #[test]
    fn singular_update_is_refused_and_state_kept() {
        // A = I, u = e₀, v = −e₀ makes A + uvᵀ singular
        let mut r = RecursiveInverse::new(2, 1.0).unwrap();
        let before = r.clone();
        let e = r.rank_one_update(&[1.0, 0.0], &[-1.0, 0.0]);
        assert!(matches!(e, Err(LinalgError::Singular { .. })));
        assert_eq!(r.matrix(), before.matrix());
        assert_eq!(r.inverse(), before.inverse());
    }

    #[test]
    fn invalid_arguments() {
        assert!(matches!(RecursiveInverse::new(0, 1.0), Err(LinalgError::InvalidArgument { .. })));
        assert!(matches!(RecursiveInverse::new(2, 0.0), Err(LinalgError::InvalidArgument { .. })));
        assert!(matches!(RecursiveInverse::new(2, f64::NAN), Err(LinalgError::InvalidArgument { .. })));
        let mut r = RecursiveInverse::new(2, 1.0).unwrap();
        assert!(matches!(r.forget(1.5), Err(LinalgError::InvalidArgument { .. })));
        assert!(matches!(r.rank_one_update(&[1.0], &[1.0, 0.0]), Err(LinalgError::DimensionMismatch { .. })));
        assert!(matches!(
            r.rank_one_update(&[f64::NAN, 0.0], &[1.0, 0.0]),
            Err(LinalgError::NonFinite { .. })
        ));
    }

    #[test]
    fn solve_checks_lengths() {
        let r = RecursiveInverse::new(3, 2.0).unwrap();
        let mut x = [7.0; 3];
        for b in [&[][..], &[1.0, 2.0][..], &[1.0, 2.0, 3.0, 4.0][..]] {
            assert!(matches!(
                r.try_solve_into(b, &mut x),
                Err(LinalgError::DimensionMismatch { what: "recursive-inverse solve", .. })
            ));
            assert_eq!(x, [7.0; 3], "nothing written on error");
        }
        let mut short = [0.0; 2];
        assert!(matches!(
            r.try_solve_into(&[1.0; 3], &mut short),
            Err(LinalgError::DimensionMismatch { .. })
        ));
        r.try_solve_into(&[1.0, 2.0, 3.0], &mut x).unwrap();
        assert_eq!(x, [0.5, 1.0, 1.5]);
        let mut y = [0.0; 3];
        r.solve_into(&[1.0, 2.0, 3.0], &mut y);
        assert_eq!(x, y);
    }

    #[test]
    #[should_panic(
        expected = "RecursiveInverse::solve_into: right-hand side and solution must have length 3"
    )]
    fn solve_into_panics_on_an_empty_right_hand_side() {
        let r = RecursiveInverse::new(3, 2.0).unwrap();
        r.solve_into(&[], &mut [0.0; 3]);
    }
}
