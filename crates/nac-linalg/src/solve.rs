//! Checked dense solves of square systems: LU with partial pivoting, Cholesky, ridge.
//!
//! faer's LU returns `±inf` on a singular matrix without complaint; every solve here
//! computes the 1-norm condition number `κ₁(A) = ‖A‖₁‖A⁻¹‖₁` from the factorization and
//! reports [`LinalgError::Singular`] or [`LinalgError::IllConditioned`] instead. The
//! condition number is exact (not an estimate from a few iterations): at the sizes this
//! project uses (d ≤ a few hundred) forming `A⁻¹` from the factors costs about as much as
//! the factorization itself.

use crate::error::{LinalgError, Result};
use crate::matrix::{Matrix, check_square};
use faer::Side;
use faer::linalg::solvers::{DenseSolveCore, Solve};
use faer::{Mat, MatRef};

/// Default limit on the 1-norm condition number accepted by the checked solves.
///
/// At `κ = 10¹²` a solve still carries about four correct digits in double precision
/// (`κ·ε ≈ 2·10⁻⁴`); beyond that the answer is mostly rounding noise.
pub const DEFAULT_MAX_CONDITION: f64 = 1e12;

/// Options of the checked solves.
///
/// Every solve that takes options validates them first ([`SolveOptions::validate`]): an
/// invalid `max_condition` is [`LinalgError::InvalidArgument`], never a silently disabled
/// (NaN) or always-failing (below 1) check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveOptions {
    /// Largest accepted 1-norm condition number; larger gives
    /// [`LinalgError::IllConditioned`]. Must be `≥ 1` (every condition number is) or `+inf`
    /// (no limit beyond the singularity test `κ₁ε < 1`).
    pub max_condition: f64,
}

impl Default for SolveOptions {
    fn default() -> Self {
        Self { max_condition: DEFAULT_MAX_CONDITION }
    }
}

impl SolveOptions {
    /// Options with the given condition limit, validated as in [`validate`](Self::validate).
    pub fn new(max_condition: f64) -> Result<Self> {
        let opts = Self { max_condition };
        opts.validate()?;
        Ok(opts)
    }

    /// Fails with [`LinalgError::InvalidArgument`] naming `max_condition` unless it is
    /// `≥ 1` or `+inf` (NaN would disable the check; a value below 1 would reject every
    /// matrix, since `κ₁ ≥ 1`).
    pub fn validate(&self) -> Result<()> {
        // `>= 1.0` is false for NaN and admits +inf
        if self.max_condition >= 1.0 {
            Ok(())
        } else {
            Err(LinalgError::InvalidArgument {
                name: "max_condition",
                reason: format!("condition limit must be >= 1 or +inf, got {:?}", self.max_condition),
            })
        }
    }
}

pub(crate) fn check_vec(b: &[f64], n: usize, what: &'static str) -> Result<()> {
    if b.len() != n {
        return Err(LinalgError::DimensionMismatch {
            what,
            expected: format!("length {n}"),
            found: format!("length {}", b.len()),
        });
    }
    if b.iter().any(|v| !v.is_finite()) {
        return Err(LinalgError::NonFinite { what });
    }
    Ok(())
}

fn norm_1_faer(m: MatRef<'_, f64>) -> f64 {
    (0..m.ncols()).map(|j| (0..m.nrows()).map(|i| m[(i, j)].abs()).sum::<f64>()).fold(0.0, f64::max)
}

fn is_finite_faer(m: MatRef<'_, f64>) -> bool {
    (0..m.ncols()).all(|j| (0..m.nrows()).all(|i| m[(i, j)].is_finite()))
}

/// A checked LU factorization with partial pivoting (`PA = LU`) and its condition number.
///
/// Build it once with [`Lu::new`], then solve for as many right-hand sides as needed.
#[derive(Debug)]
pub struct Lu {
    lu: faer::linalg::solvers::PartialPivLu<f64>,
    inverse: Mat<f64>,
    condition: f64,
}

impl Lu {
    /// Factors `a`; fails when `opts` is invalid ([`SolveOptions::validate`]), `a` is not
    /// square, has non-finite entries, is singular, or its condition number exceeds
    /// `opts.max_condition`.
    pub fn new(a: &Matrix, opts: SolveOptions) -> Result<Self> {
        Self::new_named(a, opts, "LU solve")
    }

    pub(crate) fn new_named(a: &Matrix, opts: SolveOptions, what: &'static str) -> Result<Self> {
        opts.validate()?;
        let n = check_square(a, what)?;
        a.check_finite(what)?;
        if n == 0 {
            return Err(LinalgError::InvalidArgument { name: "a", reason: "empty matrix".into() });
        }
        let norm_a = a.norm_1();
        if norm_a == 0.0 {
            return Err(LinalgError::Singular { what, condition: f64::INFINITY });
        }
        let lu = a.view().partial_piv_lu();
        let u = lu.U();
        if (0..n).any(|i| u[(i, i)] == 0.0) {
            return Err(LinalgError::Singular { what, condition: f64::INFINITY });
        }
        let inverse = lu.inverse();
        let condition = if is_finite_faer(inverse.as_ref()) {
            norm_a * norm_1_faer(inverse.as_ref())
        } else {
            f64::INFINITY
        };
        check_condition(what, condition, opts)?;
        Ok(Self { lu, inverse, condition })
    }

    /// The 1-norm condition number `‖A‖₁‖A⁻¹‖₁`.
    pub fn condition(&self) -> f64 {
        self.condition
    }

    /// Dimension of the system.
    pub fn dim(&self) -> usize {
        self.inverse.nrows()
    }

    /// Solves `A x = b`.
    pub fn solve(&self, b: &[f64]) -> Result<Vec<f64>> {
        let n = self.dim();
        check_vec(b, n, "LU right-hand side")?;
        let mut rhs = Mat::<f64>::from_fn(n, 1, |i, _| b[i]);
        self.lu.solve_in_place(rhs.as_mut());
        let x: Vec<f64> = (0..n).map(|i| rhs[(i, 0)]).collect();
        if x.iter().any(|v| !v.is_finite()) {
            return Err(LinalgError::NonFinite { what: "LU solution" });
        }
        Ok(x)
    }

    /// Solves `A X = B` for a matrix right-hand side.
    pub fn solve_matrix(&self, b: &Matrix) -> Result<Matrix> {
        let n = self.dim();
        b.check_shape("LU right-hand side", n, b.cols())?;
        b.check_finite("LU right-hand side")?;
        let mut rhs = b.view().to_owned();
        self.lu.solve_in_place(rhs.as_mut());
        let x = Matrix::from_faer(rhs.as_ref());
        x.check_finite("LU solution")?;
        Ok(x)
    }

    /// The inverse `A⁻¹`.
    pub fn inverse(&self) -> Matrix {
        Matrix::from_faer(self.inverse.as_ref())
    }
}

/// Solves the square system `A x = b` by LU with partial pivoting, with the default
/// condition limit ([`DEFAULT_MAX_CONDITION`]).
///
/// ```
/// use nac_linalg::{Matrix, solve};
/// let a = Matrix::from_rows(&[vec![2.0, 1.0], vec![1.0, 3.0]]).unwrap();
/// let x = solve(&a, &[3.0, 5.0]).unwrap();
/// assert!((x[0] - 0.8).abs() < 1e-12 && (x[1] - 1.4).abs() < 1e-12);
/// // A singular matrix is an error, never ±inf:
/// let s = Matrix::from_rows(&[vec![1.0, 2.0], vec![2.0, 4.0]]).unwrap();
/// assert!(solve(&s, &[1.0, 1.0]).is_err());
/// ```
pub fn solve(a: &Matrix, b: &[f64]) -> Result<Vec<f64>> {
    solve_with(a, b, SolveOptions::default())
}

/// [`solve`] with explicit options; an invalid `opts` is [`LinalgError::InvalidArgument`]
/// ([`SolveOptions::validate`]).
pub fn solve_with(a: &Matrix, b: &[f64], opts: SolveOptions) -> Result<Vec<f64>> {
    Lu::new(a, opts)?.solve(b)
}

/// The inverse of a square matrix, checked like [`solve`].
pub fn inverse(a: &Matrix) -> Result<Matrix> {
    Ok(Lu::new(a, SolveOptions::default())?.inverse())
}

/// The 1-norm condition number of a square matrix (`inf` when singular).
pub fn condition_number(a: &Matrix) -> Result<f64> {
    match Lu::new(a, SolveOptions { max_condition: f64::INFINITY }) {
        Ok(lu) => Ok(lu.condition()),
        Err(LinalgError::Singular { .. }) => Ok(f64::INFINITY),
        Err(e) => Err(e),
    }
}

/// Relative asymmetry `‖A − Aᵀ‖_max / max(‖A‖_max, tiny)`.
pub(crate) fn asymmetry(a: &Matrix) -> f64 {
    let n = a.rows();
    let mut m: f64 = 0.0;
    for i in 0..n {
        for j in 0..i {
            m = m.max((a.get(i, j) - a.get(j, i)).abs());
        }
    }
    m / a.max_abs().max(f64::MIN_POSITIVE)
}

/// How far below zero (relative to `n·ε·‖A‖₁`) the smallest computed eigenvalue of a
/// matrix on which Cholesky broke down may lie for the matrix still to count as positive
/// semidefinite and singular to working precision, rather than indefinite. A symmetric
/// eigensolver is backward stable (eigenvalues exact for `A + E`, `‖E‖₂ ≲ p(n)·ε·‖A‖₂`),
/// so a singular positive-semidefinite matrix shows `|λ_min| ≲ n·ε·‖A‖`.
const PSD_EIGENVALUE_SLACK: f64 = 16.0;

/// The LU path's rule, shared by the Cholesky path: `κ₁ε ≥ 1` (or a non-finite `κ₁`) is
/// [`LinalgError::Singular`], `κ₁ > max_condition` is [`LinalgError::IllConditioned`].
fn check_condition(what: &'static str, condition: f64, opts: SolveOptions) -> Result<()> {
    if !condition.is_finite() || condition * f64::EPSILON >= 1.0 {
        return Err(LinalgError::Singular { what, condition });
    }
    if condition > opts.max_condition {
        return Err(LinalgError::IllConditioned { what, condition, limit: opts.max_condition });
    }
    Ok(())
}

/// Solves `A x = b` for a symmetric positive-definite `A` by Cholesky (`A = LLᵀ`), with the
/// default condition limit ([`DEFAULT_MAX_CONDITION`]); see [`solve_spd_with`] for the
/// errors.
///
/// ```
/// use nac_linalg::{LinalgError, Matrix, solve_spd};
/// let a = Matrix::from_rows(&[vec![4.0, 2.0], vec![2.0, 3.0]]).unwrap();
/// let x = solve_spd(&a, &[2.0, 1.0]).unwrap();
/// assert!((x[0] - 0.5).abs() < 1e-12 && x[1].abs() < 1e-12);
/// // positive semidefinite but singular: a typed error carrying its condition estimate
/// let s = Matrix::from_rows(&[vec![1.0, 1.0], vec![1.0, 1.0]]).unwrap();
/// assert!(matches!(solve_spd(&s, &[1.0, 1.0]), Err(LinalgError::Singular { condition, .. }) if condition >= 1.0 / f64::EPSILON));
/// ```
pub fn solve_spd(a: &Matrix, b: &[f64]) -> Result<Vec<f64>> {
    solve_spd_with(a, b, SolveOptions::default())
}

/// [`solve_spd`] with explicit options.
///
/// Errors (`what` is `"Cholesky solve"` unless stated):
/// - [`LinalgError::InvalidArgument`] naming `max_condition` for invalid options
///   ([`SolveOptions::validate`]).
/// - [`LinalgError::NonFinite`] naming `"Cholesky matrix"` or `"Cholesky right-hand side"`;
///   [`LinalgError::DimensionMismatch`] for a non-square `A` or a wrong length of `b`.
/// - [`LinalgError::NotPositiveDefinite`] when `A` is not symmetric (relative asymmetry above
///   `1e-10`), is empty, or is indefinite: Cholesky breaks down and the smallest eigenvalue
///   lies below `−16·n·ε·‖A‖₁`, more than rounding can explain.
/// - [`LinalgError::Singular`] when `A` is positive semidefinite but singular to working
///   precision, and [`LinalgError::IllConditioned`] when its condition exceeds
///   `opts.max_condition` — the same rule as the LU path (`κε ≥ 1` or not finite is
///   singular). Both carry a condition estimate: the exact `κ₁ = ‖A‖₁‖A⁻¹‖₁` from the
///   Cholesky factors when the factorization exists, otherwise (Cholesky broke down on a
///   pivot that is zero to rounding) the 2-norm condition `λ_max/λ_min` from the
///   eigenvalues (`inf` when `λ_min ≤ 0`), which is within a factor `n` of `κ₁`.
pub fn solve_spd_with(a: &Matrix, b: &[f64], opts: SolveOptions) -> Result<Vec<f64>> {
    opts.validate()?;
    let what = "Cholesky solve";
    let n = check_square(a, what)?;
    a.check_finite("Cholesky matrix")?;
    check_vec(b, n, "Cholesky right-hand side")?;
    if n == 0 || asymmetry(a) > 1e-10 {
        return Err(LinalgError::NotPositiveDefinite { what: "A" });
    }
    let llt = match a.view().llt(Side::Lower) {
        Ok(llt) => llt,
        Err(_) => return Err(cholesky_breakdown(a, what, opts)),
    };
    let inv = llt.inverse();
    let condition =
        if is_finite_faer(inv.as_ref()) { a.norm_1() * norm_1_faer(inv.as_ref()) } else { f64::INFINITY };
    check_condition(what, condition, opts)?;
    let mut rhs = Mat::<f64>::from_fn(n, 1, |i, _| b[i]);
    llt.solve_in_place(rhs.as_mut());
    let x: Vec<f64> = (0..n).map(|i| rhs[(i, 0)]).collect();
    if x.iter().any(|v| !v.is_finite()) {
        return Err(LinalgError::NonFinite { what: "Cholesky solution" });
    }
    Ok(x)
}

/// The error for a symmetric matrix on which Cholesky broke down (a pivot `≤ 0`): indefinite
/// ([`LinalgError::NotPositiveDefinite`]) or positive semidefinite and singular to working
/// precision ([`LinalgError::Singular`], or [`LinalgError::IllConditioned`] by the shared
/// rule, with the eigenvalue condition `λ_max/λ_min`).
fn cholesky_breakdown(a: &Matrix, what: &'static str, opts: SolveOptions) -> LinalgError {
    let Ok(ev) = crate::helpers::symmetric_eigenvalues(a) else {
        return LinalgError::NotPositiveDefinite { what: "A" };
    };
    let (lmin, lmax) = (ev[0], ev[ev.len() - 1]);
    let slack = PSD_EIGENVALUE_SLACK * a.rows() as f64 * f64::EPSILON * a.norm_1();
    if lmin < -slack {
        return LinalgError::NotPositiveDefinite { what: "A" };
    }
    let condition = if lmin > 0.0 { lmax / lmin } else { f64::INFINITY };
    // the shared rule. Cholesky completes whenever 20·n^{3/2}·κ₂·ε < 1 for the diagonally
    // scaled matrix (Demmel), so it breaks down only on a nearly singular one; a breakdown
    // at a condition within the limit (possible only with a raised limit) is `Singular` too
    check_condition(what, condition, opts).err().unwrap_or(LinalgError::Singular { what, condition })
}

/// `true` when the symmetric matrix `a` admits a Cholesky factorization (is positive
/// definite); `false` for non-square, non-finite or asymmetric input.
pub fn is_positive_definite(a: &Matrix) -> bool {
    a.is_square()
        && a.rows() > 0
        && a.is_finite()
        && asymmetry(a) <= 1e-10
        && a.view().llt(Side::Lower).is_ok()
}

/// Solves the ridge-regularized system `(A + δI) x = b`.
///
/// The regularization `delta ≥ 0` is an explicit argument: it is added to a private copy,
/// never to the caller's matrix, so repeated solves cannot accumulate it.
pub fn solve_ridge(a: &Matrix, b: &[f64], delta: f64) -> Result<Vec<f64>> {
    if !(delta.is_finite() && delta >= 0.0) {
        return Err(LinalgError::InvalidArgument {
            name: "delta",
            reason: format!("ridge regularization must be finite and >= 0, got {delta:?}"),
        });
    }
    let n = check_square(a, "ridge solve")?;
    let mut reg = a.clone();
    for i in 0..n {
        reg[(i, i)] += delta;
    }
    Lu::new_named(&reg, SolveOptions::default(), "ridge solve")?.solve(b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn lu_residual_is_small((a, b) in (1usize..12).prop_flat_map(|n| (well_conditioned(n), vector(n)))) {
            let x = solve(&a, &b).unwrap();
            let ax = a.matvec(&x).unwrap();
            prop_assert!(max_diff(&ax, &b) <= 1e-12 * (1.0 + a.max_abs() * x.iter().fold(0.0f64, |m, v| m.max(v.abs()))));
        }

        #[test]
        fn cholesky_residual_is_small((a, b) in (1usize..12).prop_flat_map(|n| (spd(n), vector(n)))) {
            let x = solve_spd(&a, &b).unwrap();
            let ax = a.matvec(&x).unwrap();
            prop_assert!(max_diff(&ax, &b) <= 1e-11);
            prop_assert!(max_diff(&x, &solve(&a, &b).unwrap()) <= 1e-10);
        }

        #[test]
        fn ridge_does_not_touch_the_matrix((a, b, delta) in (1usize..8).prop_flat_map(|n| (matrix(n, n), vector(n), 0.5f64..3.0))) {
            let before = a.clone();
            // (A + δI) x = b, checked against an explicit copy
            let mut reg = a.clone();
            for i in 0..a.rows() { reg[(i, i)] += delta; }
            if let (Ok(x), Ok(y)) = (solve_ridge(&a, &b, delta), solve(&reg, &b)) {
                prop_assert!(max_diff(&x, &y) <= 1e-9 * (1.0 + y.iter().fold(0.0f64, |m, v| m.max(v.abs()))));
            }
            prop_assert_eq!(a, before);
        }

        #[test]
        fn rank_deficient_is_an_error(n in 2usize..8, col in 0usize..8, base in matrix(8, 8)) {
            // make one column a copy of another: exactly singular
            let mut a = Matrix::zeros(n, n);
            for i in 0..n { for j in 0..n { a[(i, j)] = base.get(i, j); } }
            let c = col % n;
            let other = (c + 1) % n;
            for i in 0..n { a[(i, c)] = a[(i, other)]; }
            let r = solve(&a, &vec![1.0; n]);
            let is_singular_error = matches!(r, Err(LinalgError::Singular { .. } | LinalgError::IllConditioned { .. }));
            prop_assert!(is_singular_error, "{:?}", r);
        }
    }

    proptest! {
        #[test]
        fn cholesky_rejects_non_finite_input(
            (a, b, in_matrix, idx, bad) in (1usize..10).prop_flat_map(|n| (spd(n), vector(n), any::<bool>(), any::<prop::sample::Index>(), non_finite()))
        ) {
            let (mut a, mut b) = (a, b);
            let what = if in_matrix {
                let k = idx.index(a.rows() * a.cols());
                a.as_mut_slice()[k] = bad;
                "Cholesky matrix"
            } else {
                let k = idx.index(b.len());
                b[k] = bad;
                "Cholesky right-hand side"
            };
            prop_assert_eq!(solve_spd(&a, &b), Err(LinalgError::NonFinite { what }));
        }

        #[test]
        fn singular_psd_is_singular_with_a_condition_estimate(
            (m, rank) in (2usize..10).prop_flat_map(|n| (matrix(n, n), 1..n))
        ) {
            // A = M_r M_rᵀ with M_r the first `rank` columns of M: PSD of rank < n
            let n = m.rows();
            let mut mr = Matrix::zeros(n, rank);
            for i in 0..n { for j in 0..rank { mr[(i, j)] = m.get(i, j); } }
            let a = mr.matmul(&mr.transpose()).unwrap();
            match solve_spd(&a, &vec![1.0; n]) {
                Err(LinalgError::Singular { what: "Cholesky solve", condition }) => {
                    prop_assert!(condition * f64::EPSILON >= 1.0, "condition {condition:e}");
                }
                Err(LinalgError::IllConditioned { what: "Cholesky solve", condition, limit }) => {
                    prop_assert!(condition > limit && limit == DEFAULT_MAX_CONDITION, "condition {condition:e}");
                }
                other => prop_assert!(false, "expected Singular or IllConditioned, got {:?}", other),
            }
        }

        #[test]
        fn indefinite_is_not_positive_definite((s, k) in (1usize..10).prop_flat_map(|n| (spd(n), 0..n))) {
            // eₖᵀAeₖ = −Sₖₖ ≤ −1: an eigenvalue ≤ −1, far beyond rounding
            let mut a = s.clone();
            a[(k, k)] -= 2.0 * s.get(k, k);
            let n = a.rows();
            prop_assert_eq!(solve_spd(&a, &vec![1.0; n]), Err(LinalgError::NotPositiveDefinite { what: "A" }));
        }

        #[test]
        fn cholesky_condition_agrees_with_lu((a, b) in (1usize..10).prop_flat_map(|n| (spd(n), vector(n)))) {
            // the same exact κ₁ and the same limit as the LU path
            let kappa = condition_number(&a).unwrap();
            let tight = SolveOptions { max_condition: kappa * 0.5 };
            match solve_spd_with(&a, &b, tight) {
                Err(LinalgError::IllConditioned { condition, limit, .. }) => {
                    prop_assert!((condition - kappa).abs() <= 1e-8 * kappa && limit == tight.max_condition);
                }
                // κ₁ < 2: a limit below 1 is refused (no matrix could meet it)
                Err(LinalgError::InvalidArgument { name: "max_condition", .. }) if kappa < 2.0 => {}
                other => prop_assert!(false, "expected IllConditioned, got {:?}", other),
            }
            let loose = SolveOptions { max_condition: kappa * 2.0 };
            prop_assert!(solve_spd_with(&a, &b, loose).is_ok());
        }
    }

    #[test]
    fn cholesky_singular_and_ill_conditioned_carry_the_condition() {
        // rank one: Cholesky breaks down, or leaves a rounding-sized pivot
        let ones = Matrix::from_rows(&[vec![1.0, 1.0], vec![1.0, 1.0]]).unwrap();
        match solve_spd(&ones, &[1.0, 1.0]) {
            Err(LinalgError::Singular { condition, .. }) => {
                assert!(condition * f64::EPSILON >= 1.0, "{condition}")
            }
            other => panic!("expected Singular, got {other:?}"),
        }
        assert_eq!(
            solve_spd(&Matrix::zeros(3, 3), &[1.0; 3]),
            Err(LinalgError::Singular { what: "Cholesky solve", condition: f64::INFINITY })
        );
        // an eigenvalue −1e-20 is rounding, not indefiniteness
        assert_eq!(
            solve_spd(&Matrix::from_diag(&[1.0, -1e-20]), &[1.0; 2]),
            Err(LinalgError::Singular { what: "Cholesky solve", condition: f64::INFINITY })
        );
        // factorizable but κ₁ε ≥ 1: singular with the exact κ₁
        match solve_spd(&Matrix::from_diag(&[1.0, 1e-17]), &[1.0; 2]) {
            Err(LinalgError::Singular { condition, .. }) => {
                assert!((condition - 1e17).abs() <= 1e3, "{condition}")
            }
            other => panic!("expected Singular, got {other:?}"),
        }
        // above the limit: IllConditioned, accepted with a higher explicit limit
        let a = Matrix::from_diag(&[1.0, 1e-13]);
        match solve_spd(&a, &[1.0, 1.0]) {
            Err(LinalgError::IllConditioned { condition, limit, .. }) => {
                assert!((condition - 1e13).abs() < 1e3, "{condition}");
                assert_eq!(limit, DEFAULT_MAX_CONDITION);
            }
            other => panic!("expected IllConditioned, got {other:?}"),
        }
        let x = solve_spd_with(&a, &[1.0, 1.0], SolveOptions { max_condition: 1e14 }).unwrap();
        assert!((x[1] - 1e13).abs() < 1.0);
        // indefinite with a zero leading pivot is still indefinite
        let swap = Matrix::from_rows(&[vec![0.0, 1.0], vec![1.0, 0.0]]).unwrap();
        assert_eq!(solve_spd(&swap, &[1.0, 1.0]), Err(LinalgError::NotPositiveDefinite { what: "A" }));
    }

    #[test]
    fn singular_matrix_is_typed_error_not_inf() {
        let a = Matrix::from_rows(&[vec![1.0, 2.0], vec![2.0, 4.0]]).unwrap();
        assert!(matches!(solve(&a, &[1.0, 1.0]), Err(LinalgError::Singular { .. })));
        let z = Matrix::zeros(3, 3);
        assert!(matches!(solve(&z, &[1.0; 3]), Err(LinalgError::Singular { .. })));
    }

    #[test]
    fn ill_conditioned_matrix_reports_its_condition() {
        let a = Matrix::from_rows(&[vec![1.0, 0.0], vec![0.0, 1e-13]]).unwrap();
        match solve(&a, &[1.0, 1.0]) {
            Err(LinalgError::IllConditioned { condition, limit, .. }) => {
                assert!((condition - 1e13).abs() < 1e3, "{condition}");
                assert_eq!(limit, DEFAULT_MAX_CONDITION);
            }
            other => panic!("expected IllConditioned, got {other:?}"),
        }
        // an explicit higher limit accepts it
        let x = solve_with(&a, &[1.0, 1.0], SolveOptions { max_condition: 1e14 }).unwrap();
        assert!((x[1] - 1e13).abs() < 1.0);
    }

    #[test]
    fn non_finite_and_shape_errors() {
        let mut a = Matrix::identity(2);
        a[(0, 1)] = f64::NAN;
        assert!(matches!(solve(&a, &[1.0, 1.0]), Err(LinalgError::NonFinite { .. })));
        let i = Matrix::identity(2);
        assert!(matches!(solve(&i, &[1.0, f64::INFINITY]), Err(LinalgError::NonFinite { .. })));
        assert!(matches!(solve(&i, &[1.0]), Err(LinalgError::DimensionMismatch { .. })));
        assert!(matches!(
            solve(&Matrix::zeros(2, 3), &[1.0, 1.0]),
            Err(LinalgError::DimensionMismatch { .. })
        ));
        assert!(matches!(solve_ridge(&i, &[1.0, 1.0], -1.0), Err(LinalgError::InvalidArgument { .. })));
        assert!(matches!(solve_ridge(&i, &[1.0, 1.0], f64::NAN), Err(LinalgError::InvalidArgument { .. })));
    }

    #[test]
    fn cholesky_rejects_indefinite_and_asymmetric() {
        let indef = Matrix::from_rows(&[vec![1.0, 2.0], vec![2.0, 1.0]]).unwrap();
        assert!(matches!(solve_spd(&indef, &[1.0, 1.0]), Err(LinalgError::NotPositiveDefinite { .. })));
        let asym = Matrix::from_rows(&[vec![2.0, 1.0], vec![0.0, 2.0]]).unwrap();
        assert!(matches!(solve_spd(&asym, &[1.0, 1.0]), Err(LinalgError::NotPositiveDefinite { .. })));
        assert!(!is_positive_definite(&indef));
        assert!(is_positive_definite(&Matrix::identity(3)));
    }

    #[test]
    fn condition_number_of_diagonal() {
        let a = Matrix::from_diag(&[4.0, 0.5, 2.0]);
        assert!((condition_number(&a).unwrap() - 8.0).abs() < 1e-12);
        assert_eq!(condition_number(&Matrix::zeros(2, 2)).unwrap(), f64::INFINITY);
    }

    #[test]
    fn invalid_condition_limits_are_refused() {
        let a = Matrix::from_diag(&[4.0, 0.5]);
        let b = [1.0, 1.0];
        for bad in [f64::NAN, -1.0, 0.0, 0.5, f64::NEG_INFINITY] {
            let opts = SolveOptions { max_condition: bad };
            let is_refused =
                |r: &Result<()>| matches!(r, Err(LinalgError::InvalidArgument { name: "max_condition", .. }));
            assert!(is_refused(&opts.validate()), "{bad}");
            assert!(is_refused(&SolveOptions::new(bad).map(|_| ())), "{bad}");
            assert!(is_refused(&Lu::new(&a, opts).map(|_| ())), "{bad}");
            assert!(is_refused(&solve_with(&a, &b, opts).map(|_| ())), "{bad}");
            assert!(is_refused(&solve_spd_with(&a, &b, opts).map(|_| ())), "{bad}");
        }
        // κ₁(I) = 1: the smallest admissible limit accepts it
        assert_eq!(
            solve_with(&Matrix::identity(2), &b, SolveOptions::new(1.0).unwrap()).unwrap(),
            b.to_vec()
        );
        for good in [8.5, 1e12, f64::INFINITY] {
            let opts = SolveOptions::new(good).unwrap();
            for x in [solve_with(&a, &b, opts).unwrap(), solve_spd_with(&a, &b, opts).unwrap()] {
                assert!((x[0] - 0.25).abs() < 1e-15 && (x[1] - 2.0).abs() < 1e-15, "{x:?}");
            }
        }
        // the limit still works: κ₁ = 8 exceeds 7.9
        assert!(matches!(
            solve_with(&a, &b, SolveOptions::new(7.9).unwrap()),
            Err(LinalgError::IllConditioned { .. })
        ));
    }
}
