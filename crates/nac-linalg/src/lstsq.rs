//! Least squares by the singular value decomposition.
//!
//! [`lstsq`] and [`lstsq_min_norm`] allocate their SVD on every call; for a minimum-norm
//! solve inside a hot loop (the LSTD-Q critic's `MinNorm` mode solves at every step),
//! [`MinNormWorkspace`] holds the SVD's factors and faer's scratch memory, sized once, and
//! solves without allocating.

use crate::error::{LinalgError, Result};
use crate::matrix::{Matrix, dot};
use crate::solve::DEFAULT_MAX_CONDITION;
use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::svd::{ComputeSvdVectors, svd_scratch};
use faer::{Mat, MatRef, Par};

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
    check_rcond(rcond)?;
    validate(a, b, "minimum-norm least squares")?;
    // one solve on a fresh workspace: the per-step solver and this one are the same code
    let mut ws = MinNormWorkspace::alloc(a.rows(), a.cols())?;
    let mut x = vec![0.0; a.cols()];
    let info = ws.solve(a.as_slice(), b, rcond, &mut x)?;
    Ok(LstsqSolution { x, rank: info.rank, condition: info.condition, residual_norm: info.residual_norm })
}

fn check_rcond(rcond: f64) -> Result<()> {
    if !(rcond.is_finite() && rcond > 0.0 && rcond < 1.0) {
        return Err(LinalgError::InvalidArgument {
            name: "rcond",
            reason: format!("must lie in (0, 1), got {rcond:?}"),
        });
    }
    Ok(())
}

/// What a [`MinNormWorkspace::solve`] found (the fields of [`LstsqSolution`] other than `x`,
/// which the caller's buffer receives).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MinNormInfo {
    /// Number of singular values kept (those above `rcond · σ_max`).
    pub rank: usize,
    /// Ratio of the largest to the smallest kept singular value (2-norm condition).
    pub condition: f64,
    /// Residual norm `‖A x − b‖₂`.
    pub residual_norm: f64,
}

/// Reusable buffers for an allocation-free [`lstsq_min_norm`] of a fixed shape.
///
/// [`new`](Self::new) (square `d × d`) or [`with_shape`](Self::with_shape) allocates the thin
/// SVD's factors `U`, `S`, `V` and faer's scratch memory once; [`solve`](Self::solve) then
/// computes the SVD of a row-major slice with faer's low-level `linalg::svd::svd` into those
/// buffers and applies the pseudo-inverse without allocating. [`lstsq_min_norm`] is one
/// solve on a fresh workspace, so the two agree by construction.
///
/// Cloning allocates a fresh workspace of the same shape (the buffers carry no state
/// between solves; no warm-up SVD, see below).
///
/// **One allocation per thread outside the workspace.** faer's x86 matrix-multiply kernel
/// (used inside the SVD beyond small sizes: seen at `d = 24`, not at `d = 16`) packs its operands in a per-thread buffer sized by
/// the L3 cache (4 MiB on the project's machine), allocated on its first use in each thread
/// and kept for the thread's life. [`with_shape`](Self::with_shape) therefore makes one
/// SVD of its shape, so that this happens at construction on the constructing thread; a
/// workspace moved to a thread that has never run a faer product allocates that buffer once,
/// at its first solve there, and never again.
pub struct MinNormWorkspace {
    rows: usize,
    cols: usize,
    u: Mat<f64>,
    s: Diag<f64>,
    v: Mat<f64>,
    mem: MemBuffer,
}

impl MinNormWorkspace {
    /// A workspace for square `d × d` systems; fails when `d = 0`.
    pub fn new(d: usize) -> Result<Self> {
        Self::with_shape(d, d)
    }

    /// A workspace for `rows × cols` systems (any aspect ratio); fails on an empty shape.
    pub fn with_shape(rows: usize, cols: usize) -> Result<Self> {
        let mut ws = Self::alloc(rows, cols)?;
        // warm-up (type docs): one SVD of a full-rank matrix of this shape initializes faer's
        // per-thread packing buffer now rather than at the first solve
        let a: Vec<f64> = (0..rows * cols)
            .map(|i| if i / cols == i % cols { 2.0 } else { 0.5 * ((i as f64) * 0.618).sin() })
            .collect();
        let (b, mut x) = (vec![1.0; rows], vec![0.0; cols]);
        ws.solve(&a, &b, 0.5, &mut x)?;
        Ok(ws)
    }

    /// The buffers of a `rows × cols` workspace, without the warm-up SVD.
    fn alloc(rows: usize, cols: usize) -> Result<Self> {
        if rows == 0 || cols == 0 {
            return Err(LinalgError::InvalidArgument { name: "a", reason: "empty matrix".into() });
        }
        let k = rows.min(cols);
        let thin = ComputeSvdVectors::Thin;
        // sequential, as `thin_svd` is in this build (faer without its `rayon` feature)
        let req = svd_scratch::<f64>(rows, cols, thin, thin, Par::Seq, Default::default());
        Ok(Self {
            rows,
            cols,
            u: Mat::zeros(rows, k),
            s: Diag::zeros(k),
            v: Mat::zeros(cols, k),
            mem: MemBuffer::new(req),
        })
    }

    /// Number of rows of the systems this workspace solves.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns (unknowns) of the systems this workspace solves.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// The minimum-norm least-squares solution of `A x = b` into `out` (what
    /// [`lstsq_min_norm`] returns): singular values at or below `rcond · σ_max` are dropped. `a` is
    /// row-major `rows × cols`, `b` has length `rows`, `out` length `cols`. Allocation-free
    /// (except in the error values of malformed arguments).
    ///
    /// Errors (those of [`lstsq_min_norm`]): `rcond ∉ (0, 1)`; wrong lengths; non-finite
    /// input; `A = 0` ([`LinalgError::Singular`]); an SVD that does not converge; a
    /// non-finite solution (`out` then holds it).
    pub fn solve(&mut self, a: &[f64], b: &[f64], rcond: f64, out: &mut [f64]) -> Result<MinNormInfo> {
        let what = "minimum-norm least squares";
        check_rcond(rcond)?;
        let (m, n) = (self.rows, self.cols);
        if a.len() != m * n || b.len() != m || out.len() != n {
            return Err(LinalgError::DimensionMismatch {
                what,
                expected: format!("a {m}x{n} matrix, a length-{m} right-hand side and a length-{n} output"),
                found: format!("{}, {} and {} elements", a.len(), b.len(), out.len()),
            });
        }
        if a.iter().chain(b).any(|v| !v.is_finite()) {
            return Err(LinalgError::NonFinite { what });
        }
        faer::linalg::svd::svd(
            MatRef::from_row_major_slice(a, m, n),
            self.s.as_mut(),
            Some(self.u.as_mut()),
            Some(self.v.as_mut()),
            Par::Seq,
            MemStack::new(&mut self.mem),
            Default::default(),
        )
        .map_err(|_| LinalgError::NoConvergence {
            what: "SVD",
            iterations: 0,
            residual: f64::NAN,
        })?;
        let s = self.s.column_vector();
        let k = s.nrows();
        let smax = (0..k).map(|i| s[i]).fold(0.0, f64::max);
        if smax == 0.0 {
            return Err(LinalgError::Singular { what, condition: f64::INFINITY });
        }
        let threshold = rcond * smax;
        let keep = (0..k).filter(|&i| s[i] > threshold).count();
        let smin = (0..k).map(|i| s[i]).filter(|&v| v > threshold).fold(f64::INFINITY, f64::min);
        // the pseudo-inverse: x = Σ_k v_k (u_kᵀ b) / σ_k
        out.fill(0.0);
        for c in (0..k).filter(|&c| s[c] > threshold) {
            let coef: f64 = (0..m).map(|i| self.u[(i, c)] * b[i]).sum::<f64>() / s[c];
            for (j, xj) in out.iter_mut().enumerate() {
                *xj += self.v[(j, c)] * coef;
            }
        }
        if out.iter().any(|v| !v.is_finite()) {
            return Err(LinalgError::NonFinite { what: "least-squares solution" });
        }
        let residual_norm = a
            .chunks_exact(n)
            .zip(b)
            .map(|(row, q)| {
                let p = dot(row, out);
                (p - q) * (p - q)
            })
            .sum::<f64>()
            .sqrt();
        Ok(MinNormInfo { rank: keep, condition: smax / smin, residual_norm })
    }
}

impl Clone for MinNormWorkspace {
    fn clone(&self) -> Self {
        Self::alloc(self.rows, self.cols).expect("a workspace's shape is never empty")
    }
}

impl std::fmt::Debug for MinNormWorkspace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MinNormWorkspace").field("rows", &self.rows).field("cols", &self.cols).finish()
    }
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

        #[test]
        fn workspace_agrees_with_lstsq_min_norm((a, b) in (1usize..8, 1usize..8).prop_flat_map(|(r, c)| (matrix(r, c), vector(r)))) {
            let (r, c) = (a.rows(), a.cols());
            let mut ws = MinNormWorkspace::with_shape(r, c).unwrap();
            let mut x = vec![f64::NAN; c];
            for rcond in [1e-10, 0.3] {
                let reference = lstsq_min_norm(&a, &b, rcond).unwrap();
                let info = ws.solve(a.as_slice(), &b, rcond, &mut x).unwrap();
                prop_assert!(max_diff(&x, &reference.x) <= 1e-12, "{:?} vs {:?}", x, reference.x);
                prop_assert_eq!(info.rank, reference.rank);
                prop_assert!((info.condition - reference.condition).abs() <= 1e-12 * reference.condition);
                prop_assert!((info.residual_norm - reference.residual_norm).abs() <= 1e-12);
            }
        }

        #[test]
        fn workspace_agrees_on_rank_deficient_squares((m, b, rank) in (2usize..9).prop_flat_map(|n| (matrix(n, n), vector(n), 1..n))) {
            // A = M P with P the projector onto the first `rank` coordinates: rank ≤ `rank`,
            // and with a null space the minimum-norm choice matters
            let n = m.rows();
            let mut a = m.clone();
            for i in 0..n {
                for j in rank..n {
                    a[(i, j)] = 0.0;
                }
                // a duplicated column as well: a null direction that is not a coordinate axis
                a[(i, n - 1)] = a.get(i, 0);
            }
            let mut ws = MinNormWorkspace::new(n).unwrap();
            let mut x = vec![0.0; n];
            let reference = lstsq_min_norm(&a, &b, 1e-10).unwrap();
            let info = ws.solve(a.as_slice(), &b, 1e-10, &mut x).unwrap();
            prop_assert!(reference.rank < n);
            prop_assert_eq!(info.rank, reference.rank);
            prop_assert!(max_diff(&x, &reference.x) <= 1e-12, "{:?} vs {:?}", x, reference.x);
            // the same workspace, reused on another matrix, still agrees
            let reference = lstsq_min_norm(&m, &b, 1e-10).unwrap();
            ws.solve(m.as_slice(), &b, 1e-10, &mut x).unwrap();
            prop_assert!(max_diff(&x, &reference.x) <= 1e-12 * (1.0 + reference.x.iter().fold(0.0f64, |s, v| s.max(v.abs()))));
        }
    }

    #[test]
    fn workspace_errors_are_those_of_lstsq_min_norm() {
        assert!(matches!(MinNormWorkspace::new(0), Err(LinalgError::InvalidArgument { .. })));
        let mut ws = MinNormWorkspace::new(2).unwrap();
        assert_eq!((ws.rows(), ws.cols()), (2, 2));
        let mut x = [0.0; 2];
        let a = [1.0, 2.0, 2.0, 4.0];
        assert!(matches!(ws.solve(&a, &[1.0, 1.0], 0.0, &mut x), Err(LinalgError::InvalidArgument { .. })));
        assert!(matches!(ws.solve(&a, &[1.0, 1.0], 1.0, &mut x), Err(LinalgError::InvalidArgument { .. })));
        assert!(matches!(
            ws.solve(&a[..3], &[1.0, 1.0], 0.5, &mut x),
            Err(LinalgError::DimensionMismatch { .. })
        ));
        assert!(matches!(ws.solve(&a, &[1.0], 0.5, &mut x), Err(LinalgError::DimensionMismatch { .. })));
        assert!(matches!(
            ws.solve(&a, &[1.0, 1.0], 0.5, &mut x[..1]),
            Err(LinalgError::DimensionMismatch { .. })
        ));
        assert!(matches!(ws.solve(&a, &[1.0, f64::NAN], 0.5, &mut x), Err(LinalgError::NonFinite { .. })));
        assert!(matches!(ws.solve(&[0.0; 4], &[1.0, 1.0], 0.5, &mut x), Err(LinalgError::Singular { .. })));
        // a rank-one matrix: the minimum-norm answer lies along its row space (1, 2)
        let info = ws.solve(&a, &[1.0, 2.0], 1e-10, &mut x).unwrap();
        assert_eq!(info.rank, 1);
        assert!((x[1] - 2.0 * x[0]).abs() < 1e-12 && info.residual_norm < 1e-12, "{x:?}");
        let clone = ws.clone();
        assert_eq!(format!("{clone:?}"), "MinNormWorkspace { rows: 2, cols: 2 }");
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
