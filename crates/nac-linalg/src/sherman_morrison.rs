//! A recursively updated inverse for rank-one updates with forgetting (Sherman–Morrison).

use crate::error::{LinalgError, Result};
use crate::simd::{KernelPath, axmy, axpy, by_dim, by_fours, fixed, rows, rows_mut};
use pulp::{Simd, WithSimd};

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
    /// `A`, up to the updates still in the log below.
    a: Vec<f64>,
    /// For `d ≤ SMALL_D_MAX`: the accepted updates `(u, v)` not yet added to `a` (rows of
    /// `d` values, `pending` of them, at most `PENDING_MAX`). Adding them later, in order,
    /// gives every entry of `A` the same operations as adding them at once, while the
    /// per-step kernel stores two vectors instead of a `d × d` matrix; `a` is brought up to
    /// date (`flush`) before anything reads it and when the log is full.
    pending_u: Vec<f64>,
    pending_v: Vec<f64>,
    pending: usize,
    inv: Vec<f64>,
    /// `(A⁻¹)ᵀ`, kept equal to the transpose of `inv` bit for bit: with both, each of the two
    /// products `A⁻¹u` and `vᵀA⁻¹` is a sweep of element-wise row updates (no reduction).
    inv_t: Vec<f64>,
    inv_u: Vec<f64>,
    vt_inv: Vec<f64>,
    lu: Vec<f64>,
    inv_new: Vec<f64>,
    perm: Vec<usize>,
    path: KernelPath,
    arch: pulp::Arch,
}

/// Updates kept in the log of a small `RecursiveInverse` before they are added to `A`.
const PENDING_MAX: usize = 32;

/// Relative size below which `1 + vᵀA⁻¹u` counts as zero (the update would make `A`
/// singular).
const DENOMINATOR_TOLERANCE: f64 = 1e-12;

impl RecursiveInverse {
    /// A `d × d` recursive inverse starting from `A₀ = δI`, on the kernel path
    /// [`simd::default_path`](crate::simd::default_path) gives.
    pub fn new(d: usize, delta: f64) -> Result<Self> {
        Self::with_path(d, delta, crate::simd::default_path())
    }

    /// [`RecursiveInverse::new`] on an explicit kernel path (every path gives the same bits;
    /// module [`simd`](crate::simd)).
    pub fn with_path(d: usize, delta: f64, path: KernelPath) -> Result<Self> {
        if d == 0 {
            return Err(LinalgError::InvalidArgument { name: "d", reason: "must be at least 1".into() });
        }
        if !(delta.is_finite() && delta > 0.0) {
            return Err(LinalgError::InvalidArgument {
                name: "delta",
                reason: format!("initial regularization must be finite and > 0, got {delta:?}"),
            });
        }
        let mut r = Self {
            d,
            delta,
            a: vec![0.0; d * d],
            pending_u: vec![0.0; if d <= crate::simd::SMALL_D_MAX { PENDING_MAX * d } else { 0 }],
            pending_v: vec![0.0; if d <= crate::simd::SMALL_D_MAX { PENDING_MAX * d } else { 0 }],
            pending: 0,
            inv: vec![0.0; d * d],
            inv_t: vec![0.0; d * d],
            inv_u: vec![0.0; d],
            vt_inv: vec![0.0; d],
            lu: vec![0.0; d * d],
            inv_new: vec![0.0; d * d],
            perm: vec![0; d],
            path,
            arch: crate::simd::arch(path),
        };
        r.reset();
        Ok(r)
    }

    /// Dimension `d`.
    pub fn dim(&self) -> usize {
        self.d
    }

    /// The kernel path this object runs.
    pub fn path(&self) -> KernelPath {
        self.path
    }

    /// The initial regularization `δ`.
    pub fn delta(&self) -> f64 {
        self.delta
    }

    /// Restarts from `A = δI`.
    pub fn reset(&mut self) {
        let d = self.d;
        self.pending = 0;
        self.a.fill(0.0);
        self.inv.fill(0.0);
        self.inv_t.fill(0.0);
        for i in 0..d {
            self.a[i * d + i] = self.delta;
            self.inv[i * d + i] = 1.0 / self.delta;
            self.inv_t[i * d + i] = 1.0 / self.delta;
        }
    }

    /// Forgetting `A ← βA` (`β ∈ [0, 1]`); `β = 0` restarts from `δI`.
    pub fn forget(&mut self, beta: f64) -> Result<()> {
        if !(0.0..=1.0).contains(&beta) {
            return Err(LinalgError::InvalidArgument {
                name: "beta",
                reason: format!("forgetting factor must lie in [0, 1], got {beta:?}"),
            });
        }
        if beta == 0.0 {
            self.reset();
        } else if beta != 1.0 {
            self.flush();
            let ib = 1.0 / beta;
            self.a.iter_mut().for_each(|x| *x *= beta);
            self.inv.iter_mut().for_each(|x| *x *= ib);
            self.inv_t.iter_mut().for_each(|x| *x *= ib);
        }
        Ok(())
    }

    /// `A ← A + u vᵀ`, updating `A⁻¹` by Sherman–Morrison:
    /// `(A + uvᵀ)⁻¹ = A⁻¹ − (A⁻¹u)(vᵀA⁻¹) / (1 + vᵀA⁻¹u)`.
    ///
    /// Fails, leaving the state unchanged, when `u` or `v` has the wrong length or a
    /// non-finite entry, or when `1 + vᵀA⁻¹u` vanishes (the updated `A` would be singular).
    pub fn rank_one_update(&mut self, u: &[f64], v: &[f64]) -> Result<()> {
        let arch = self.arch;
        arch.dispatch(RankOneOp { r: self, u, v })
    }

    /// [`rank_one_update`](Self::rank_one_update) for a caller that is already running inside
    /// a `pulp` dispatch (its `WithSimd::with_simd` body, with the `simd` token it was given):
    /// the same kernel inlined into the caller's compiled function, so a per-step loop pays
    /// one dispatch instead of one per kernel (LSTD-Q's `observe` does). The same checks and
    /// errors, the same bits, on any instruction set: a `simd` of another set than this
    /// object's [`path`](Self::path) only changes the speed.
    #[inline(always)]
    pub fn rank_one_update_with<S: Simd>(&mut self, simd: S, u: &[f64], v: &[f64]) -> Result<()> {
        let d = self.d;
        if u.len() != d || v.len() != d {
            return Err(LinalgError::DimensionMismatch {
                what: "rank-one update",
                expected: format!("vectors of length {d}"),
                found: format!("lengths {} and {}", u.len(), v.len()),
            });
        }
        if d > crate::simd::SMALL_D_MAX && u.iter().chain(v).any(|x| !x.is_finite()) {
            // (the small-dimension kernels check in their own, vectorized loop)
            return Err(LinalgError::NonFinite { what: "rank-one update vectors" });
        }
        let state = State {
            d,
            a: &mut self.a,
            log: Log { u: &mut self.pending_u, v: &mut self.pending_v, len: &mut self.pending },
            inv: &mut self.inv,
            inv_t: &mut self.inv_t,
            inv_u: &mut self.inv_u,
            vt_inv: &mut self.vt_inv,
        };
        let _ = simd; // the kernels below are inlined into the caller's dispatched function
        by_dim!(
            d,
            rank_one_small(state.a, state.log, state.inv, state.inv_t, u, v),
            rank_one_general(state, u, v)
        )
    }

    /// Adds the logged updates to `A` (a no-op when the log is empty).
    fn flush(&mut self) {
        if self.pending > 0 {
            let log = Log { u: &mut self.pending_u, v: &mut self.pending_v, len: &mut self.pending };
            self.arch.dispatch(Flush { a: &mut self.a, log, d: self.d });
        }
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
        self.arch.dispatch(Solve { inv_t: &self.inv_t, b, x, d });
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
        self.flush();
        self.lu.copy_from_slice(&self.a);
        let ratio =
            crate::dense_lu::invert_on(self.path, &mut self.lu, &mut self.inv_new, &mut self.perm, self.d)?;
        std::mem::swap(&mut self.inv, &mut self.inv_new);
        crate::simd::transpose_on(self.path, &self.inv, &mut self.inv_t, self.d);
        Ok(ratio)
    }

    /// The accumulated matrix `A` (row-major). Takes `&mut self` to add the updates the small
    /// kernels keep in their log first (the values are those of adding every update at once).
    pub fn matrix(&mut self) -> &[f64] {
        self.flush();
        &self.a
    }

    /// The maintained inverse `A⁻¹` (row-major).
    pub fn inverse(&self) -> &[f64] {
        &self.inv
    }

    /// The 1-norm condition number `‖A‖₁‖A⁻¹‖₁` from the maintained matrices, O(d²).
    pub fn condition_estimate(&mut self) -> f64 {
        self.flush();
        crate::norm_1_row_major(&self.a, self.d) * crate::norm_1_row_major(&self.inv, self.d)
    }
}

// The O(d²) kernels, compiled once per instruction set by `pulp` (`simd.rs`). Each is a
// sweep of element-wise row updates, so every path rounds every element the same way, and the
// results are also those of the scalar code this replaced: `A⁻¹u` as `Σ_j u_j (A⁻¹)ᵀ_j`
// accumulates every entry left to right from −0.0 (the former row-by-row dot product, term
// for term), `vᵀA⁻¹` as `Σ_i v_i A⁻¹_i` from +0.0 skipping zero `v_i` (as before), and the
// update of `(A⁻¹)ᵀ` applies to each element the product of the update of `A⁻¹` (products
// commute exactly), so `inv_t` stays the exact transpose of `inv`.

/// The buffers one update touches (disjoint borrows of `RecursiveInverse`).
struct State<'a> {
    d: usize,
    a: &'a mut [f64],
    log: Log<'a>,
    inv: &'a mut [f64],
    inv_t: &'a mut [f64],
    inv_u: &'a mut [f64],
    vt_inv: &'a mut [f64],
}

/// [`RecursiveInverse::rank_one_update`] as a dispatched operation.
struct RankOneOp<'a, 'b> {
    r: &'a mut RecursiveInverse,
    u: &'b [f64],
    v: &'b [f64],
}

impl WithSimd for RankOneOp<'_, '_> {
    type Output = Result<()>;

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> Result<()> {
        self.r.rank_one_update_with(simd, self.u, self.v)
    }
}

/// The log of updates not yet added to `A` (fields of `RecursiveInverse`).
struct Log<'a> {
    u: &'a mut [f64],
    v: &'a mut [f64],
    len: &'a mut usize,
}

/// [`RecursiveInverse::flush`] as a dispatched operation.
struct Flush<'a> {
    a: &'a mut [f64],
    log: Log<'a>,
    d: usize,
}

impl WithSimd for Flush<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, _simd: S) {
        let Flush { a, log, d } = self;
        let n = *log.len;
        by_dim!(d, flush_small(a, log.u, log.v, n), unreachable!("only the small kernels keep a log"));
        *log.len = 0;
    }
}

/// Adds the logged updates to `A` in the order they were made: `a_ij += u_i·v_j` for each,
/// the operations the eager update performs, entry by entry; each row of `A` stays in
/// registers over the whole log.
#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn flush_small<const D: usize>(a: &mut [f64], log_u: &[f64], log_v: &[f64], n: usize) {
    let a = rows_mut::<D>(a);
    let (us, _) = log_u[..n * D].as_chunks::<D>();
    let (vs, _) = log_v[..n * D].as_chunks::<D>();
    for i in 0..D {
        let mut row = a[i];
        for (u, v) in us.iter().zip(vs) {
            let ui = u[i];
            for k in 0..D {
                row[k] += ui * v[k];
            }
        }
        a[i] = row;
    }
}

/// The Sherman–Morrison update at a dimension `D ≤ 16` known at compile time: the
/// operations of [`rank_one_general`] on every element, in the same order, with `u`, `v`,
/// `A⁻¹u`, `vᵀA⁻¹` and `c` in local arrays (registers) and every loop of known length, so
/// LLVM unrolls it. The two corrections `x −= p` are written `x += (−p)` with the sign on
/// the scalar factor: `(−a)·b` is `−(a·b)` exactly and `x + (−y)` is `x − y` by definition
/// (IEEE 754), so the bits are those of the subtraction, one instruction (the load of `x`)
/// shorter. Checks the finiteness of `u` and `v` first (as `rank_one_update` does for the
/// general path), without an early exit so that it vectorizes. `A` itself is not touched:
/// the accepted `(u, v)` join the log that [`flush_small`] adds to `A` later, in order (the
/// per-step kernel then stores two vectors instead of the `D × D` matrix; on the NAC
/// benchmark the stores, not the arithmetic, bound the update).
#[inline(always)]
#[allow(clippy::needless_range_loop)] // one index into several arrays of the same length D
fn rank_one_small<const D: usize>(
    a: &mut [f64],
    log: Log<'_>,
    inv: &mut [f64],
    inv_t: &mut [f64],
    u: &[f64],
    v: &[f64],
) -> Result<()> {
    let (inv, inv_t) = (rows_mut::<D>(inv), rows_mut::<D>(inv_t));
    // local copies: LLVM then knows `u` and `v` do not alias the rows it updates
    let (u, v) = (*fixed::<D>(u), *fixed::<D>(v));
    let mut finite = true;
    for k in 0..D {
        finite &= u[k].is_finite() & v[k].is_finite();
    }
    if !finite {
        return Err(LinalgError::NonFinite { what: "rank-one update vectors" });
    }
    // inv_u = A⁻¹ u ; vt_inv = vᵀ A⁻¹
    let mut inv_u = [-0.0f64; D];
    by_fours!(j, 0, D, {
        for k in 0..D {
            inv_u[k] += u[j] * inv_t[j][k];
        }
    });
    let mut vt_inv = [0.0f64; D];
    by_fours!(i, 0, D, {
        if v[i] != 0.0 {
            for k in 0..D {
                vt_inv[k] += v[i] * inv[i][k];
            }
        }
    });
    let vt_inv_u: f64 = v.iter().zip(inv_u.iter()).map(|(a, b)| a * b).sum();
    let denom = 1.0 + vt_inv_u;
    if !denom.is_finite() || denom.abs() <= DENOMINATOR_TOLERANCE * (1.0 + vt_inv_u.abs()) {
        return Err(LinalgError::Singular { what: "Sherman-Morrison update", condition: f64::INFINITY });
    }
    let inv_denom = 1.0 / denom;
    let c = inv_u.map(|x| x * inv_denom);
    let neg_c = c.map(|x| -x);
    let neg_vt_inv = vt_inv.map(|x| -x);
    // `A += u vᵀ`, deferred: the update joins the log, which is added to `A` (in order, so
    // with the bits of adding each update at once) when it is full or `A` is read
    if *log.len == PENDING_MAX {
        flush_small::<D>(a, log.u, log.v, PENDING_MAX);
        *log.len = 0;
    }
    let n = *log.len;
    let slot_u: &mut [f64; D] = (&mut log.u[n * D..(n + 1) * D]).try_into().expect("a log row");
    *slot_u = u;
    let slot_v: &mut [f64; D] = (&mut log.v[n * D..(n + 1) * D]).try_into().expect("a log row");
    *slot_v = v;
    *log.len = n + 1;
    by_fours!(i, 0, D, {
        for k in 0..D {
            inv[i][k] += neg_c[i] * vt_inv[k];
        }
    });
    by_fours!(j, 0, D, {
        for k in 0..D {
            inv_t[j][k] += neg_vt_inv[j] * c[k];
        }
    });
    Ok(())
}

/// The Sherman–Morrison update at any dimension, row by row.
#[inline(always)]
fn rank_one_general(s: State<'_>, u: &[f64], v: &[f64]) -> Result<()> {
    let d = s.d;
    // inv_u = A⁻¹ u ; vt_inv = vᵀ A⁻¹
    s.inv_u.fill(-0.0);
    for (row_t, &uj) in s.inv_t.chunks_exact(d).zip(u) {
        axpy(s.inv_u, uj, row_t);
    }
    s.vt_inv.fill(0.0);
    for (row, &vi) in s.inv.chunks_exact(d).zip(v) {
        if vi != 0.0 {
            axpy(s.vt_inv, vi, row);
        }
    }
    let vt_inv_u: f64 = v.iter().zip(s.inv_u.iter()).map(|(a, b)| a * b).sum();
    let denom = 1.0 + vt_inv_u;
    if !denom.is_finite() || denom.abs() <= DENOMINATOR_TOLERANCE * (1.0 + vt_inv_u.abs()) {
        return Err(LinalgError::Singular { what: "Sherman-Morrison update", condition: f64::INFINITY });
    }
    let inv_denom = 1.0 / denom;
    // c = A⁻¹u / denom, in place
    s.inv_u.iter_mut().for_each(|x| *x *= inv_denom);
    let c = &*s.inv_u;
    let rows = s.a.chunks_exact_mut(d).zip(s.inv.chunks_exact_mut(d));
    for (i, (arow, row)) in rows.enumerate() {
        axpy(arow, u[i], v);
        axmy(row, c[i], s.vt_inv);
    }
    for (row_t, &wj) in s.inv_t.chunks_exact_mut(d).zip(s.vt_inv.iter()) {
        axmy(row_t, wj, c);
    }
    Ok(())
}

/// `x = A⁻¹ b` as `Σ_j b_j (A⁻¹)ᵀ_j` from −0.0 (each entry the left-to-right dot product
/// of a row of `A⁻¹` with `b`).
struct Solve<'a> {
    inv_t: &'a [f64],
    b: &'a [f64],
    x: &'a mut [f64],
    d: usize,
}

impl WithSimd for Solve<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, _simd: S) {
        let Solve { inv_t, b, x, d } = self;
        by_dim!(d, solve_small(inv_t, b, x), solve_general(inv_t, b, x, d))
    }
}

/// [`solve_general`] at a dimension `D ≤ 16` known at compile time (the same
/// operations in the same order, `x` in registers).
#[inline(always)]
#[allow(clippy::needless_range_loop)] // one index into several arrays of the same length D
fn solve_small<const D: usize>(inv_t: &[f64], b: &[f64], x: &mut [f64]) {
    let (inv_t, b) = (rows::<D>(inv_t), *fixed::<D>(b));
    let mut acc = [-0.0f64; D];
    by_fours!(j, 0, D, {
        for k in 0..D {
            acc[k] += b[j] * inv_t[j][k];
        }
    });
    x.copy_from_slice(&acc);
}

/// `x = A⁻¹ b` at any dimension.
#[inline(always)]
fn solve_general(inv_t: &[f64], b: &[f64], x: &mut [f64], d: usize) {
    x.fill(-0.0);
    for (row_t, &bj) in inv_t.chunks_exact(d).zip(b) {
        axpy(x, bj, row_t);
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

    /// The former scalar update (row-by-row dot products for `A⁻¹u`), kept here as the
    /// reference the dispatched kernels must reproduce bit for bit.
    fn reference_update(a: &mut [f64], inv: &mut [f64], u: &[f64], v: &[f64]) {
        let d = u.len();
        let inv_u: Vec<f64> =
            inv.chunks_exact(d).map(|row| row.iter().zip(u).map(|(x, y)| x * y).sum()).collect();
        let mut vt_inv = vec![0.0; d];
        for (row, &vi) in inv.chunks_exact(d).zip(v) {
            if vi != 0.0 {
                vt_inv.iter_mut().zip(row).for_each(|(y, x)| *y += vi * x);
            }
        }
        let denom = 1.0 + v.iter().zip(&inv_u).map(|(a, b)| a * b).sum::<f64>();
        let inv_denom = 1.0 / denom;
        for i in 0..d {
            let ci = inv_u[i] * inv_denom;
            for j in 0..d {
                a[i * d + j] += u[i] * v[j];
                inv[i * d + j] -= ci * vt_inv[j];
            }
        }
    }

    /// Every kernel path gives the same bits — for the matrix, the inverse, its kept
    /// transpose and the solve — and those are the bits of the former scalar code, over
    /// long runs of updates with forgetting and rebuilds, at sizes that do and do not fill
    /// whole vectors.
    #[test]
    fn every_kernel_path_gives_the_same_bits() {
        use rand::{RngExt, SeedableRng};
        let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<u64>>();
        // every small-dimension kernel (1 ..= 16) and the general one on either side
        for d in (1usize..=17).chain([33]) {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(d as u64);
            let mut portable = RecursiveInverse::with_path(d, 0.5, KernelPath::Portable).unwrap();
            let mut native = RecursiveInverse::with_path(d, 0.5, KernelPath::Native).unwrap();
            let (mut ref_a, mut ref_inv) = (portable.matrix().to_vec(), portable.inverse().to_vec());
            for step in 0..400 {
                let u: Vec<f64> = (0..d).map(|_| rng.random_range(-1.0..1.0)).collect();
                let v: Vec<f64> = (0..d)
                    .map(|_| if rng.random_bool(0.1) { 0.0 } else { rng.random_range(-1.0..1.0) })
                    .collect();
                let beta = if step % 50 == 49 { 0.97 } else { 1.0 };
                let (p, n) = (portable.update(beta, &u, &v), native.update(beta, &u, &v));
                assert_eq!(p.is_ok(), n.is_ok());
                if p.is_ok() && beta == 1.0 && step % 100 != 99 {
                    reference_update(&mut ref_a, &mut ref_inv, &u, &v);
                    assert_eq!(
                        bits(portable.inverse()),
                        bits(&ref_inv),
                        "d {d} step {step}: not the former bits"
                    );
                    assert_eq!(bits(portable.matrix()), bits(&ref_a));
                }
                if step % 100 == 99 {
                    portable.rebuild().unwrap();
                    native.rebuild().unwrap();
                }
                if beta != 1.0 || step % 100 == 99 {
                    (ref_a, ref_inv) = (portable.matrix().to_vec(), portable.inverse().to_vec());
                }
                assert_eq!(bits(portable.matrix()), bits(native.matrix()), "d {d} step {step}");
                assert_eq!(bits(portable.inverse()), bits(native.inverse()), "d {d} step {step}");
                for r in [&portable, &native] {
                    for i in 0..d {
                        for j in 0..d {
                            assert_eq!(r.inv_t[j * d + i].to_bits(), r.inv[i * d + j].to_bits());
                        }
                    }
                }
                let b: Vec<f64> = (0..d).map(|_| rng.random_range(-1.0..1.0)).collect();
                let (mut xp, mut xn) = (vec![0.0; d], vec![0.0; d]);
                portable.solve_into(&b, &mut xp);
                native.solve_into(&b, &mut xn);
                assert_eq!(bits(&xp), bits(&xn));
                let xr: Vec<f64> = portable
                    .inverse()
                    .chunks_exact(d)
                    .map(|row| row.iter().zip(&b).map(|(x, y)| x * y).sum())
                    .collect();
                assert_eq!(bits(&xp), bits(&xr), "solve: not the former bits");
            }
        }
    }

    /// The in-dispatch entry point is the same update: from inside a caller's dispatch (on
    /// the native set and on the scalar one) it leaves the bits `rank_one_update` leaves, and
    /// it refuses what `rank_one_update` refuses, leaving the state unchanged.
    #[test]
    fn the_update_from_inside_a_dispatch_is_the_same_update() {
        use rand::{RngExt, SeedableRng};
        struct Inside<'a> {
            r: &'a mut RecursiveInverse,
            u: &'a [f64],
            v: &'a [f64],
        }
        impl WithSimd for Inside<'_> {
            type Output = Result<()>;
            fn with_simd<S: Simd>(self, simd: S) -> Result<()> {
                self.r.rank_one_update_with(simd, self.u, self.v)
            }
        }
        let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<u64>>();
        for d in [3usize, 16, 20] {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(100 + d as u64);
            let mut plain = RecursiveInverse::new(d, 0.5).unwrap();
            let (mut native, mut scalar) = (plain.clone(), plain.clone());
            for _ in 0..200 {
                let u: Vec<f64> = (0..d).map(|_| rng.random_range(-1.0..1.0)).collect();
                let v: Vec<f64> = (0..d).map(|_| rng.random_range(-1.0..1.0)).collect();
                let p = plain.rank_one_update(&u, &v);
                let n = pulp::Arch::new().dispatch(Inside { r: &mut native, u: &u, v: &v });
                let s = pulp::Arch::Scalar.dispatch(Inside { r: &mut scalar, u: &u, v: &v });
                assert_eq!((p.is_ok(), n.is_ok()), (s.is_ok(), s.is_ok()));
                let want_a = bits(plain.matrix());
                for r in [&mut native, &mut scalar] {
                    assert_eq!(bits(r.inverse()), bits(plain.inverse()), "d {d}");
                    assert_eq!(bits(r.matrix()), want_a, "d {d}");
                }
            }
            let before = native.clone();
            let mut bad = vec![0.5; d];
            bad[d - 1] = f64::NAN;
            let e = pulp::Arch::new().dispatch(Inside { r: &mut native, u: &bad, v: &bad });
            assert!(matches!(e, Err(LinalgError::NonFinite { .. })), "{e:?}");
            let e = pulp::Arch::new().dispatch(Inside { r: &mut native, u: &bad[1..], v: &bad });
            assert!(matches!(e, Err(LinalgError::DimensionMismatch { .. })), "{e:?}");
            assert_eq!(bits(native.inverse()), bits(before.inverse()));
        }
    }

    /// The small kernels' deferred `A`: an object read only now and then (so its log fills,
    /// is added when full, and is added before forgetting, rebuilding and reading) holds the
    /// bits of one read after every update (a log of one) and of the eager reference update,
    /// over long runs with forgetting and rebuilds.
    #[test]
    fn the_deferred_matrix_update_gives_the_eager_bits() {
        use rand::{RngExt, SeedableRng};
        let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<u64>>();
        for d in [2usize, 5, 16] {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(200 + d as u64);
            let mut lazy = RecursiveInverse::new(d, 0.5).unwrap();
            let mut eager = lazy.clone();
            let mut ref_a = eager.matrix().to_vec();
            for step in 0..1000 {
                let u: Vec<f64> = (0..d).map(|_| rng.random_range(-1.0..1.0)).collect();
                let v: Vec<f64> = (0..d).map(|_| rng.random_range(-1.0..1.0)).collect();
                let beta = if step % 97 == 96 { 0.9 } else { 1.0 };
                let (l, e) = (lazy.update(beta, &u, &v), eager.update(beta, &u, &v));
                assert_eq!(l.is_ok(), e.is_ok());
                if beta != 1.0 {
                    ref_a.iter_mut().for_each(|x| *x *= beta);
                }
                if e.is_ok() {
                    for i in 0..d {
                        for j in 0..d {
                            ref_a[i * d + j] += u[i] * v[j];
                        }
                    }
                }
                assert_eq!(bits(eager.matrix()), bits(&ref_a), "d {d} step {step}");
                if step % 150 == 149 {
                    lazy.rebuild().unwrap();
                    eager.rebuild().unwrap();
                }
                if step % 333 == 332 {
                    assert_eq!(bits(lazy.matrix()), bits(&ref_a), "d {d} step {step}");
                }
                assert_eq!(bits(lazy.inverse()), bits(eager.inverse()), "d {d} step {step}");
            }
            assert_eq!(bits(lazy.matrix()), bits(&ref_a), "d {d} at the end");
            assert_eq!(lazy.condition_estimate().to_bits(), eager.condition_estimate().to_bits());
        }
    }

    /// The comparison above sees a single changed rounding: a solve that sums one entry in
    /// another order differs in its bits.
    #[test]
    fn the_bit_comparison_sees_a_reordered_sum() {
        let x = [1.0, 1e-16, -1.0, 1e-16];
        let forward: f64 = x.iter().sum();
        let backward: f64 = x.iter().rev().sum();
        assert_ne!(forward.to_bits(), backward.to_bits());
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
        let mut before = r.clone();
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
        // the non-finiteness check of the small-dimension kernels and of the general one
        for d in [2usize, 5, 16, 17, 33] {
            let mut r = RecursiveInverse::new(d, 1.0).unwrap();
            let mut before = r.clone();
            for (k, bad) in [(0, f64::INFINITY), (d - 1, f64::NAN), (d / 2, f64::NEG_INFINITY)] {
                let mut x = vec![0.5; d];
                x[k] = bad;
                let ok = vec![0.5; d];
                for (u, v) in [(&x, &ok), (&ok, &x)] {
                    assert!(matches!(r.rank_one_update(u, v), Err(LinalgError::NonFinite { .. })), "d {d}");
                    assert_eq!(r.matrix(), before.matrix());
                    assert_eq!(r.inverse(), before.inverse());
                }
            }
        }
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
