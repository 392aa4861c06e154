//! The discounted discrete algebraic Riccati equation.

use crate::error::{LinalgError, Result};
use crate::helpers::{spectral_radius, symmetric_eigenvalues, symmetric_part};
use crate::lyapunov::{discounted_lyapunov, validate_gamma};
use crate::matrix::{Matrix, check_square};
use crate::solve::{Lu, SolveOptions, is_positive_definite};

/// The stabilizing solution of the discounted DARE and its gain.
#[derive(Debug, Clone, PartialEq)]
pub struct RiccatiSolution {
    /// `P`, with `P = Q + γAᵀPA − γ²AᵀPB(R + γBᵀPB)⁻¹BᵀPA`.
    pub p: Matrix,
    /// The optimal gain for `u = Kx`: `K = −(R + γBᵀPB)⁻¹ γBᵀPA`.
    pub k: Matrix,
    /// `√γ ρ(A + BK)`, below 1.
    pub scaled_radius: f64,
    /// Doubling iterations used.
    pub iterations: usize,
    /// Relative residual of the equation at `P`.
    pub residual: f64,
}

const TOLERANCE: f64 = 1e-13;
const MAX_ITERATIONS: usize = 100;
/// Newton refinement steps after doubling.
const REFINEMENTS: usize = 4;
/// Residual below which no refinement is attempted.
const REFINE_BELOW: f64 = 1e-14;
/// Largest accepted relative residual of the returned solution.
const MAX_RESIDUAL: f64 = 1e-8;

/// Solves the discounted DARE for the cost `Σ γ^t (xᵀQx + uᵀRu)` of `x' = Ax + Bu`.
///
/// Validation: `Q` symmetric positive semidefinite, `R` symmetric positive definite,
/// `γ ∈ (0, 1]`, shapes `A: n×n`, `B: n×m`, `Q: n×n`, `R: m×m`. The method is the
/// structure-preserving doubling algorithm on the `√γ`-scaled pair `(√γA, √γB)`. A
/// non-stabilizable pair (or a non-detectable cost) shows as a diverging iteration or a
/// solution whose closed loop is unstable: both are [`LinalgError::NotStabilizable`],
/// never an endless loop.
pub fn discounted_dare(
    a: &Matrix,
    b: &Matrix,
    q: &Matrix,
    r: &Matrix,
    gamma: f64,
) -> Result<RiccatiSolution> {
    let n = check_square(a, "Riccati A")?;
    let m = b.cols();
    b.check_shape("Riccati B", n, m)?;
    q.check_shape("Riccati Q", n, n)?;
    r.check_shape("Riccati R", m, m)?;
    for (mat, what) in [(a, "Riccati A"), (b, "Riccati B"), (q, "Riccati Q"), (r, "Riccati R")] {
        mat.check_finite(what)?;
    }
    if !(gamma.is_finite() && gamma > 0.0 && gamma <= 1.0) {
        return Err(LinalgError::InvalidArgument {
            name: "gamma",
            reason: format!("discount must lie in (0, 1], got {gamma:?}"),
        });
    }
    if !is_positive_definite(r) {
        return Err(LinalgError::NotPositiveDefinite { what: "R" });
    }
    let qs = symmetric_part(q)?;
    if q.sub(&qs)?.max_abs() > 1e-10 * q.max_abs().max(1.0) {
        return Err(LinalgError::InvalidArgument { name: "Q", reason: "must be symmetric".into() });
    }
    let qmin = symmetric_eigenvalues(&qs)?.first().copied().unwrap_or(0.0);
    if qmin < -1e-10 * qs.max_abs().max(1.0) {
        return Err(LinalgError::InvalidArgument {
            name: "Q",
            reason: format!("must be positive semidefinite (smallest eigenvalue {qmin:e})"),
        });
    }
    let sg = gamma.sqrt();
    let ah = a.scaled(sg);
    let bh = b.scaled(sg);
    let rinv = Lu::new(r, SolveOptions::default())?.inverse();
    let mut g = bh.matmul(&rinv)?.matmul(&bh.transpose())?;
    let mut h = qs.clone();
    let mut ak = ah.clone();
    let eye = Matrix::identity(n);
    let mut iterations = 0;
    let mut converged = false;
    while iterations < MAX_ITERATIONS {
        iterations += 1;
        let w = eye.add(&g.matmul(&h)?)?;
        let winv = match Lu::new(&w, SolveOptions::default()) {
            Ok(lu) => lu.inverse(),
            Err(e) => {
                return Err(LinalgError::NotStabilizable { reason: format!("doubling step failed: {e}") });
            }
        };
        let ak_winv = ak.matmul(&winv)?;
        let a_next = ak_winv.matmul(&ak)?;
        let g_next = g.add(&ak_winv.matmul(&g)?.matmul(&ak.transpose())?)?;
        let h_next = h.add(&ak.transpose().matmul(&h)?.matmul(&winv)?.matmul(&ak)?)?;
        if !(a_next.is_finite() && g_next.is_finite() && h_next.is_finite()) {
            return Err(LinalgError::NotStabilizable { reason: "the doubling iteration diverged".into() });
        }
        let change = h_next.sub(&h)?.max_abs() / h_next.max_abs().max(f64::MIN_POSITIVE);
        ak = a_next;
        g = g_next;
        h = symmetric_part(&h_next)?;
        if change <= TOLERANCE || h.max_abs() == 0.0 && ak.max_abs() == 0.0 {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(LinalgError::NotStabilizable {
            reason: format!("the doubling iteration did not settle in {MAX_ITERATIONS} steps"),
        });
    }
    let mut p = h;
    let mut k = optimal_gain(a, b, r, &p, gamma)?;
    let mut residual = riccati_residual(a, b, q, r, gamma, &p)?;
    // Newton (Hewer) refinement: the value of the current gain by a Lyapunov solve, then the
    // greedy gain. It repairs the accuracy that doubling loses on badly conditioned pairs.
    for _ in 0..REFINEMENTS {
        if residual <= REFINE_BELOW {
            break;
        }
        let closed = a.add(&b.matmul(&k)?)?;
        let cost = qs.add(&k.transpose().matmul(r)?.matmul(&k)?)?;
        let Ok(pk) = discounted_lyapunov(&closed, &cost, gamma) else { break };
        let pk = symmetric_part(&pk)?;
        let rk = riccati_residual(a, b, q, r, gamma, &pk)?;
        if rk.partial_cmp(&residual) != Some(std::cmp::Ordering::Less) {
            break;
        }
        p = pk;
        residual = rk;
        k = optimal_gain(a, b, r, &p, gamma)?;
    }
    let closed = a.add(&b.matmul(&k)?)?;
    let scaled_radius = sg * spectral_radius(&closed)?;
    if scaled_radius >= 1.0 {
        return Err(LinalgError::NotStabilizable {
            reason: format!("the solution's closed loop has sqrt(gamma)*rho = {scaled_radius}"),
        });
    }
    if residual > MAX_RESIDUAL {
        return Err(LinalgError::NoConvergence { what: "Riccati residual", iterations, residual });
    }
    Ok(RiccatiSolution { p, k, scaled_radius, iterations, residual })
}

/// Validates the operands of [`optimal_gain`] and [`riccati_residual`]: `γ ∈ [0, 1]`, shapes
/// `A: n×n`, `B: n×m`, `R: m×m`, `P: n×n` (and `Q: n×n` when given), every entry finite.
/// Names are `"<what> A"`, `"<what> B"`, … for the given prefix.
fn check_operands(
    names: [&'static str; 5],
    a: &Matrix,
    b: &Matrix,
    q: Option<&Matrix>,
    r: &Matrix,
    gamma: f64,
    p: &Matrix,
) -> Result<()> {
    let [na, nb, nq, nr, np] = names;
    validate_gamma(gamma)?;
    let n = check_square(a, na)?;
    let m = b.cols();
    b.check_shape(nb, n, m)?;
    r.check_shape(nr, m, m)?;
    p.check_shape(np, n, n)?;
    if let Some(q) = q {
        q.check_shape(nq, n, n)?;
        q.check_finite(nq)?;
    }
    for (mat, what) in [(a, na), (b, nb), (r, nr), (p, np)] {
        mat.check_finite(what)?;
    }
    Ok(())
}

/// The greedy gain of a value matrix: `K = −(R + γBᵀPB)⁻¹ γBᵀPA` (for `u = Kx`).
///
/// Errors: [`LinalgError::InvalidArgument`] naming `gamma` for `γ ∉ [0, 1]`;
/// [`LinalgError::DimensionMismatch`] unless `A: n×n`, `B: n×m`, `R: m×m`, `P: n×n`;
/// [`LinalgError::NonFinite`] naming `"optimal gain A"` (`B`, `R`, `P`) for a non-finite
/// input, `"optimal gain (R + γBᵀPB)"` or `"optimal gain (γBᵀPA)"` when a term overflows
/// and `"optimal gain"` for a gain that overflows; the LU errors of the solve with
/// `R + γBᵀPB`.
pub fn optimal_gain(a: &Matrix, b: &Matrix, r: &Matrix, p: &Matrix, gamma: f64) -> Result<Matrix> {
    let names = ["optimal gain A", "optimal gain B", "optimal gain Q", "optimal gain R", "optimal gain P"];
    check_operands(names, a, b, None, r, gamma, p)?;
    let bt_p = b.transpose().matmul(p)?;
    let huu = r.add(&bt_p.matmul(b)?.scaled(gamma))?;
    let hux = bt_p.matmul(a)?.scaled(gamma);
    huu.check_finite("optimal gain (R + γBᵀPB)")?;
    hux.check_finite("optimal gain (γBᵀPA)")?;
    let k = match Lu::new(&huu, SolveOptions::default())?.solve_matrix(&hux) {
        Err(LinalgError::NonFinite { .. }) => return Err(LinalgError::NonFinite { what: "optimal gain" }),
        k => k?.scaled(-1.0),
    };
    Ok(k)
}

/// Backward-error residual of the discounted DARE at `P`: `‖P − Q − γAᵀPA + γ²AᵀPB H⁻¹BᵀPA‖`
/// divided by the size of the terms, `‖P‖ + ‖Q‖ + γ‖AᵀPA‖` (max-abs norms), so that a badly
/// conditioned but correctly solved equation is not mistaken for a wrong one.
///
/// Errors: [`LinalgError::InvalidArgument`] naming `gamma` for `γ ∉ [0, 1]`;
/// [`LinalgError::DimensionMismatch`] unless `A: n×n`, `B: n×m`, `Q: n×n`, `R: m×m`,
/// `P: n×n`; [`LinalgError::NonFinite`] naming `"Riccati residual A"` (`B`, `Q`, `R`, `P`)
/// for a non-finite input and `"Riccati residual"` when the residual (or one of its terms)
/// overflows; the LU errors of the solve with `R + γBᵀPB`.
pub fn riccati_residual(
    a: &Matrix,
    b: &Matrix,
    q: &Matrix,
    r: &Matrix,
    gamma: f64,
    p: &Matrix,
) -> Result<f64> {
    let names = [
        "Riccati residual A",
        "Riccati residual B",
        "Riccati residual Q",
        "Riccati residual R",
        "Riccati residual P",
    ];
    check_operands(names, a, b, Some(q), r, gamma, p)?;
    let at_p = a.transpose().matmul(p)?;
    let at_p_a = at_p.matmul(a)?;
    let at_p_b = at_p.matmul(b)?;
    let huu = r.add(&b.transpose().matmul(p)?.matmul(b)?.scaled(gamma))?;
    if !(at_p_a.is_finite() && at_p_b.is_finite() && huu.is_finite()) {
        return Err(LinalgError::NonFinite { what: "Riccati residual" });
    }
    let x = match Lu::new(&huu, SolveOptions::default())?.solve_matrix(&at_p_b.transpose()) {
        Err(LinalgError::NonFinite { .. }) => {
            return Err(LinalgError::NonFinite { what: "Riccati residual" });
        }
        x => x?,
    };
    let rhs = q.add(&at_p_a.scaled(gamma))?.sub(&at_p_b.matmul(&x)?.scaled(gamma * gamma))?;
    let scale = p.max_abs() + q.max_abs() + gamma * at_p_a.max_abs();
    let residual = p.sub(&rhs)?.max_abs() / scale.max(f64::MIN_POSITIVE);
    if !residual.is_finite() {
        return Err(LinalgError::NonFinite { what: "Riccati residual" });
    }
    Ok(residual)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::*;
    use proptest::prelude::*;

    /// Positive root of `γb²p² + (r − qγb² − γa²r)p − qr = 0`, the scalar discounted DARE.
    fn scalar_p(a: f64, b: f64, q: f64, r: f64, g: f64) -> f64 {
        let qa = g * b * b;
        let qb = r - q * g * b * b - g * a * a * r;
        let qc = -q * r;
        (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa)
    }

    proptest! {
        #[test]
        fn scalar_matches_closed_form(a in -2.0f64..2.0, b in 0.1f64..2.0, q in 0.1f64..5.0, r in 0.01f64..5.0, g in 0.5f64..1.0) {
            let s = discounted_dare(&Matrix::from_diag(&[a]), &Matrix::from_diag(&[b]), &Matrix::from_diag(&[q]),
                &Matrix::from_diag(&[r]), g).unwrap();
            let p = scalar_p(a, b, q, r, g);
            prop_assert!((s.p.get(0, 0) - p).abs() <= 1e-10 * p.max(1.0));
            let k = -g * b * p * a / (r + g * b * b * p);
            prop_assert!((s.k.get(0, 0) - k).abs() <= 1e-9 * k.abs().max(1.0));
        }

        /// The solution satisfies the discounted DARE, recomputed here from `P` alone (not by
        /// the solver's own residual), and its gain is discount-stabilizing.
        #[test]
        fn random_systems_satisfy_the_equation_and_are_stabilized((a, b, q) in (1usize..6, 1usize..4).prop_flat_map(|(n, m)| (matrix(n, n).prop_map(|a| { let rho = spectral_radius(&a).unwrap().max(1e-9); a.scaled(1.3 / rho) }), matrix(n, m), spd(n)))) {
            let r = Matrix::identity(b.cols());
            let gamma = 0.95;
            // random B is full rank, so (A, B) is controllable with probability one
            let s = discounted_dare(&a, &b, &q, &r, gamma).unwrap();
            let p = &s.p;
            // P = Q + γAᵀPA − γ²AᵀPB (R + γBᵀPB)⁻¹ BᵀPA, written out
            let (at, bt) = (a.transpose(), b.transpose());
            let atpa = at.matmul(p).unwrap().matmul(&a).unwrap();
            let atpb = at.matmul(p).unwrap().matmul(&b).unwrap();
            let huu = r.add(&bt.matmul(p).unwrap().matmul(&b).unwrap().scaled(gamma)).unwrap();
            let huu_inv = crate::solve::inverse(&huu).unwrap();
            let correction = atpb.matmul(&huu_inv).unwrap().matmul(&atpb.transpose()).unwrap().scaled(gamma * gamma);
            let rhs = q.add(&atpa.scaled(gamma)).unwrap().sub(&correction).unwrap();
            // backward error: relative to the size of the equation's terms
            let scale = p.max_abs() + q.max_abs() + gamma * atpa.max_abs();
            let residual = p.sub(&rhs).unwrap().max_abs() / scale;
            // attainable accuracy: P ⪰ Q, and ‖P‖/λ_min(Q) grows as (A, B) nears
            // uncontrollability (up to about 1e8 in these cases); the backward error is about
            // ε‖P‖/λ_min(Q) (at most 1.5× that over 1.6·10⁴ cases), so 16× that is asserted
            let qmin = symmetric_eigenvalues(&q).unwrap()[0];
            let tol = 16.0 * f64::EPSILON * p.max_abs() / qmin;
            prop_assert!(residual <= tol, "recomputed residual {residual:e} > {tol:e} (solver says {:e})", s.residual);
            prop_assert!(s.residual <= tol, "reported residual {:e} > {tol:e}", s.residual);
            prop_assert!(symmetric_eigenvalues(p).unwrap()[0] > 0.0);
            // the returned gain is the greedy gain of P: K = −γ(R + γBᵀPB)⁻¹BᵀPA
            let k = huu_inv.matmul(&atpb.transpose()).unwrap().scaled(-gamma);
            prop_assert!(max_diff(s.k.as_slice(), k.as_slice()) <= 1e-9 * (1.0 + k.max_abs()));
            // the closed loop of the returned gain is discount-stable, by its eigenvalues ...
            let closed = a.add(&b.matmul(&s.k).unwrap()).unwrap();
            let scaled_radius = gamma.sqrt() * spectral_radius(&closed).unwrap();
            prop_assert!(scaled_radius < 1.0, "sqrt(gamma) rho(A + BK) = {scaled_radius}");
            prop_assert!((scaled_radius - s.scaled_radius).abs() <= 1e-12);
            // ... and by a Lyapunov certificate that needs no non-symmetric eigenvalues:
            // P ≻ 0 and P − γFᵀPF ≻ 0 give γ|λ|² < 1 for every eigenvalue λ of F = A + BK
            let decrease = p.sub(&closed.transpose().matmul(p).unwrap().matmul(&closed).unwrap().scaled(gamma)).unwrap();
            prop_assert!(symmetric_eigenvalues(&decrease).unwrap()[0] > 0.0);
        }

        #[test]
        fn non_finite_input_is_named(
            (a, b, q, r, which, idx, bad) in (1usize..5, 1usize..3).prop_flat_map(|(n, m)| (matrix(n, n), matrix(n, m), spd(n), spd(m), 0usize..4, any::<prop::sample::Index>(), non_finite()))
        ) {
            let mut mats = [a, b, q, r];
            let names = ["Riccati A", "Riccati B", "Riccati Q", "Riccati R"];
            let target = &mut mats[which];
            let k = idx.index(target.rows() * target.cols());
            target.as_mut_slice()[k] = bad;
            let [a, b, q, r] = &mats;
            prop_assert_eq!(discounted_dare(a, b, q, r, 0.9), Err(LinalgError::NonFinite { what: names[which] }));
        }
    }

    #[test]
    fn non_stabilizable_pair_is_an_error() {
        // unstable mode that the input cannot reach
        let a = Matrix::from_diag(&[2.0, 0.5]);
        let b = Matrix::from_rows(&[vec![0.0], vec![1.0]]).unwrap();
        let r = discounted_dare(&a, &b, &Matrix::identity(2), &Matrix::identity(1), 0.99);
        assert!(matches!(r, Err(LinalgError::NotStabilizable { .. })), "{r:?}");
        // ... but discounting can make it harmless: √0.2 · 2 < 1
        assert!(discounted_dare(&a, &b, &Matrix::identity(2), &Matrix::identity(1), 0.2).is_ok());
    }

    #[test]
    fn invalid_inputs_are_errors() {
        let i = Matrix::identity(2);
        let b = Matrix::from_rows(&[vec![0.0], vec![1.0]]).unwrap();
        let r = Matrix::identity(1);
        assert!(matches!(
            discounted_dare(&i, &b, &i, &Matrix::from_diag(&[0.0]), 0.9),
            Err(LinalgError::NotPositiveDefinite { .. })
        ));
        assert!(matches!(
            discounted_dare(&i, &b, &Matrix::from_diag(&[1.0, -1.0]), &r, 0.9),
            Err(LinalgError::InvalidArgument { .. })
        ));
        assert!(matches!(discounted_dare(&i, &b, &i, &r, 0.0), Err(LinalgError::InvalidArgument { .. })));
        assert!(matches!(discounted_dare(&i, &i, &i, &r, 0.9), Err(LinalgError::DimensionMismatch { .. })));
        let mut nan = i.clone();
        nan[(0, 0)] = f64::NAN;
        assert!(matches!(discounted_dare(&nan, &b, &i, &r, 0.9), Err(LinalgError::NonFinite { .. })));
        for g in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert!(matches!(
                discounted_dare(&i, &b, &i, &r, g),
                Err(LinalgError::InvalidArgument { name: "gamma", .. })
            ));
        }
    }

    #[test]
    fn gain_and_residual_validate_their_inputs() {
        let (a, b, q, r) =
            (Matrix::from_diag(&[0.9]), Matrix::from_diag(&[1.0]), Matrix::identity(1), Matrix::identity(1));
        let s = discounted_dare(&a, &b, &q, &r, 0.9).unwrap();
        assert_eq!(optimal_gain(&a, &b, &r, &s.p, 0.9).unwrap(), s.k);
        assert!(riccati_residual(&a, &b, &q, &r, 0.9, &s.p).unwrap() <= 1e-14);
        for g in [f64::NAN, f64::INFINITY, -0.5, 1.5] {
            assert!(matches!(
                optimal_gain(&a, &b, &r, &s.p, g),
                Err(LinalgError::InvalidArgument { name: "gamma", .. })
            ));
            assert!(matches!(
                riccati_residual(&a, &b, &q, &r, g, &s.p),
                Err(LinalgError::InvalidArgument { name: "gamma", .. })
            ));
        }
        let nan = Matrix::from_diag(&[f64::NAN]);
        let gain_inputs = [
            ("optimal gain A", [&nan, &b, &r, &s.p]),
            ("optimal gain B", [&a, &nan, &r, &s.p]),
            ("optimal gain R", [&a, &b, &nan, &s.p]),
            ("optimal gain P", [&a, &b, &r, &nan]),
        ];
        for (what, [a, b, r, p]) in gain_inputs {
            assert_eq!(optimal_gain(a, b, r, p, 0.9), Err(LinalgError::NonFinite { what }));
        }
        let residual_inputs = [
            ("Riccati residual A", [&nan, &b, &q, &r, &s.p]),
            ("Riccati residual B", [&a, &nan, &q, &r, &s.p]),
            ("Riccati residual Q", [&a, &b, &nan, &r, &s.p]),
            ("Riccati residual R", [&a, &b, &q, &nan, &s.p]),
            ("Riccati residual P", [&a, &b, &q, &r, &nan]),
        ];
        for (what, [a, b, q, r, p]) in residual_inputs {
            assert_eq!(riccati_residual(a, b, q, r, 0.9, p), Err(LinalgError::NonFinite { what }));
        }
        let two = Matrix::identity(2);
        assert!(matches!(
            optimal_gain(&a, &b, &r, &two, 0.9),
            Err(LinalgError::DimensionMismatch { what: "optimal gain P", .. })
        ));
        assert!(matches!(
            riccati_residual(&a, &b, &two, &r, 0.9, &s.p),
            Err(LinalgError::DimensionMismatch { what: "Riccati residual Q", .. })
        ));
        // finite inputs whose results overflow: typed errors, not inf or NaN
        let huge = Matrix::from_diag(&[1e300]);
        assert_eq!(
            optimal_gain(&huge, &b, &r, &huge, 0.9),
            Err(LinalgError::NonFinite { what: "optimal gain (γBᵀPA)" })
        );
        // K = −γBPA/(R + γB²P) = −0.9·1e-160·1e200/1e-300 overflows
        let (tiny_r, tiny_b, big_a) =
            (Matrix::from_diag(&[1e-300]), Matrix::from_diag(&[1e-160]), Matrix::from_diag(&[1e200]));
        assert_eq!(
            optimal_gain(&big_a, &tiny_b, &tiny_r, &q, 0.9),
            Err(LinalgError::NonFinite { what: "optimal gain" })
        );
        assert_eq!(
            riccati_residual(&huge, &b, &q, &r, 0.9, &huge),
            Err(LinalgError::NonFinite { what: "Riccati residual" })
        );
        assert_eq!(
            riccati_residual(&big_a, &tiny_b, &q, &tiny_r, 0.9, &q),
            Err(LinalgError::NonFinite { what: "Riccati residual" })
        );
    }
}
