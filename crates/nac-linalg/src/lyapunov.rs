//! The discounted discrete Lyapunov equation `X = Q + γ FᵀXF`.

use crate::error::{LinalgError, Result};
use crate::helpers::spectral_radius;
use crate::matrix::{Matrix, check_square};

/// Relative tolerance of the doubling iteration.
const TOLERANCE: f64 = 1e-14;
/// Doubling steps: step k sums 2^k terms of the series, so 200 covers any `√γρ(F)` that is
/// distinguishable from 1 in double precision.
const MAX_DOUBLINGS: usize = 200;

/// Refuses `γ ∉ [0, 1]` (including NaN and ±inf) as [`LinalgError::InvalidArgument`] naming
/// `gamma`.
pub(crate) fn validate_gamma(gamma: f64) -> Result<()> {
    if !(gamma.is_finite() && (0.0..=1.0).contains(&gamma)) {
        return Err(LinalgError::InvalidArgument {
            name: "gamma",
            reason: format!("discount must lie in [0, 1], got {gamma:?}"),
        });
    }
    Ok(())
}

/// `√γ · ρ(F)`, the discounted spectral radius; the Lyapunov series converges iff `< 1`.
pub fn discounted_spectral_radius(f: &Matrix, gamma: f64) -> Result<f64> {
    validate_gamma(gamma)?;
    Ok(gamma.sqrt() * spectral_radius(f)?)
}

/// Solves `X = Q + γ FᵀXF`, i.e. `X = Σ_k γ^k (Fᵀ)^k Q F^k`.
///
/// Fails with [`LinalgError::Unstable`] when `√γ ρ(F) ≥ 1` (the series diverges), and with
/// [`LinalgError::NoConvergence`] if the doubling iteration does not settle. Uses Smith's
/// doubling (`X ← X + ÂᵀXÂ`, `Â ← Â²`, `Â₀ = √γF`), which converges quadratically. The
/// second moment of a linear system, `Σ = S + γ F Σ Fᵀ`, is this equation with `Fᵀ`.
pub fn discounted_lyapunov(f: &Matrix, q: &Matrix, gamma: f64) -> Result<Matrix> {
    let n = check_square(f, "Lyapunov F")?;
    q.check_shape("Lyapunov Q", n, n)?;
    f.check_finite("Lyapunov F")?;
    q.check_finite("Lyapunov Q")?;
    let scaled_radius = discounted_spectral_radius(f, gamma)?;
    if scaled_radius >= 1.0 {
        return Err(LinalgError::Unstable { scaled_radius });
    }
    let mut ahat = f.scaled(gamma.sqrt());
    let mut x = q.clone();
    let mut residual = f64::INFINITY;
    for it in 0..MAX_DOUBLINGS {
        let term = ahat.transpose().matmul(&x)?.matmul(&ahat)?;
        let tn = term.max_abs();
        x = x.add(&term)?;
        if !x.is_finite() {
            return Err(LinalgError::NonFinite { what: "Lyapunov iterate" });
        }
        residual = tn / x.max_abs().max(f64::MIN_POSITIVE);
        if residual <= TOLERANCE || tn == 0.0 {
            let _ = it;
            return Ok(x);
        }
        ahat = ahat.matmul(&ahat)?;
    }
    Err(LinalgError::NoConvergence { what: "Lyapunov doubling", iterations: MAX_DOUBLINGS, residual })
}

/// Relative residual `‖X − Q − γFᵀXF‖_max / max(‖X‖_max, ‖Q‖_max)` of a Lyapunov solution.
///
/// Errors: [`LinalgError::InvalidArgument`] naming `gamma` for `γ ∉ [0, 1]`;
/// [`LinalgError::DimensionMismatch`] unless `F`, `Q`, `X` are all `n × n`;
/// [`LinalgError::NonFinite`] naming `"Lyapunov residual F"`, `"... Q"` or `"... X"` for a
/// non-finite input, and `"Lyapunov residual"` when the residual itself overflows.
pub fn lyapunov_residual(f: &Matrix, q: &Matrix, gamma: f64, x: &Matrix) -> Result<f64> {
    validate_gamma(gamma)?;
    let n = check_square(f, "Lyapunov residual F")?;
    q.check_shape("Lyapunov residual Q", n, n)?;
    x.check_shape("Lyapunov residual X", n, n)?;
    f.check_finite("Lyapunov residual F")?;
    q.check_finite("Lyapunov residual Q")?;
    x.check_finite("Lyapunov residual X")?;
    let rhs = q.add(&f.transpose().matmul(x)?.matmul(f)?.scaled(gamma))?;
    let residual = x.sub(&rhs)?.max_abs() / x.max_abs().max(q.max_abs()).max(f64::MIN_POSITIVE);
    if !residual.is_finite() {
        return Err(LinalgError::NonFinite { what: "Lyapunov residual" });
    }
    Ok(residual)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::helpers::kron;
    use crate::solve::solve;
    use crate::testing::*;
    use proptest::prelude::*;

    /// A matrix scaled so that √γ ρ(F) = target < 1.
    fn stable(n: usize) -> impl Strategy<Value = (Matrix, f64, f64)> {
        (matrix(n, n), 0.0f64..0.99, 0.5f64..1.0).prop_map(|(m, target, gamma)| {
            let rho = spectral_radius(&m).unwrap().max(1e-12);
            (m.scaled(target / (rho * gamma.sqrt())), gamma, target)
        })
    }

    proptest! {
        #[test]
        fn residual_is_small(((f, gamma, _), q) in (1usize..7).prop_flat_map(|n| (stable(n), spd(n)))) {
            let x = discounted_lyapunov(&f, &q, gamma).unwrap();
            prop_assert!(lyapunov_residual(&f, &q, gamma, &x).unwrap() <= 1e-11);
        }

        #[test]
        fn agrees_with_kronecker_solve(((f, gamma, _), q) in (1usize..5).prop_flat_map(|n| (stable(n), matrix(n, n)))) {
            // vec(X) = (I − γ Fᵀ⊗Fᵀ)⁻¹ vec(Q), row-major vec
            let n = f.rows();
            let ft = f.transpose();
            let sys = Matrix::identity(n * n).sub(&kron(&ft, &ft).scaled(gamma)).unwrap();
            let direct = solve(&sys, q.as_slice()).unwrap();
            let x = discounted_lyapunov(&f, &q, gamma).unwrap();
            prop_assert!(max_diff(x.as_slice(), &direct) <= 1e-9 * (1.0 + x.max_abs()));
        }
    }

    proptest! {
        #[test]
        fn non_finite_input_is_named(
            ((f, gamma, _), q, in_f, idx, bad) in (1usize..6).prop_flat_map(|n| (stable(n), spd(n), any::<bool>(), any::<prop::sample::Index>(), non_finite()))
        ) {
            let (mut f, mut q) = (f, q);
            let k = idx.index(f.rows() * f.cols());
            let what = if in_f {
                f.as_mut_slice()[k] = bad;
                "Lyapunov F"
            } else {
                q.as_mut_slice()[k] = bad;
                "Lyapunov Q"
            };
            prop_assert_eq!(discounted_lyapunov(&f, &q, gamma), Err(LinalgError::NonFinite { what }));
            if in_f {
                prop_assert_eq!(discounted_spectral_radius(&f, gamma), Err(LinalgError::NonFinite { what: "spectral radius" }));
            }
        }
    }

    #[test]
    fn non_finite_gamma_is_invalid() {
        for g in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert!(matches!(
                discounted_lyapunov(&Matrix::identity(2), &Matrix::identity(2), g),
                Err(LinalgError::InvalidArgument { name: "gamma", .. })
            ));
        }
    }

    #[test]
    fn unstable_is_an_error() {
        let f = Matrix::from_diag(&[1.2, 0.1]);
        match discounted_lyapunov(&f, &Matrix::identity(2), 0.9) {
            Err(LinalgError::Unstable { scaled_radius }) => {
                assert!((scaled_radius - 1.2 * 0.9f64.sqrt()).abs() < 1e-12)
            }
            other => panic!("{other:?}"),
        }
        // unstable for γ = 1 but discounted-stable for γ = 0.5
        assert!(discounted_lyapunov(&f, &Matrix::identity(2), 0.5).is_ok());
        assert!(matches!(
            discounted_lyapunov(&f, &Matrix::identity(2), 1.5),
            Err(LinalgError::InvalidArgument { .. })
        ));
        assert!(matches!(
            discounted_lyapunov(&f, &Matrix::identity(3), 0.5),
            Err(LinalgError::DimensionMismatch { .. })
        ));
    }

    #[test]
    fn residual_validates_its_inputs() {
        let (f, q) = (Matrix::from_diag(&[0.8]), Matrix::from_diag(&[2.0]));
        let x = discounted_lyapunov(&f, &q, 0.9).unwrap();
        assert!(lyapunov_residual(&f, &q, 0.9, &x).unwrap() <= 1e-15);
        for g in [f64::NAN, f64::INFINITY, -0.1, 1.5] {
            assert!(matches!(
                lyapunov_residual(&f, &q, g, &x),
                Err(LinalgError::InvalidArgument { name: "gamma", .. })
            ));
        }
        let nan = Matrix::from_diag(&[f64::NAN]);
        assert_eq!(
            lyapunov_residual(&nan, &q, 0.9, &x),
            Err(LinalgError::NonFinite { what: "Lyapunov residual F" })
        );
        assert_eq!(
            lyapunov_residual(&f, &nan, 0.9, &x),
            Err(LinalgError::NonFinite { what: "Lyapunov residual Q" })
        );
        assert_eq!(
            lyapunov_residual(&f, &q, 0.9, &nan),
            Err(LinalgError::NonFinite { what: "Lyapunov residual X" })
        );
        assert!(matches!(
            lyapunov_residual(&f, &q, 0.9, &Matrix::identity(2)),
            Err(LinalgError::DimensionMismatch { what: "Lyapunov residual X", .. })
        ));
        // finite inputs whose residual overflows: a typed error, not inf or NaN
        let huge = Matrix::from_diag(&[1e200]);
        assert_eq!(
            lyapunov_residual(&huge, &q, 0.9, &huge),
            Err(LinalgError::NonFinite { what: "Lyapunov residual" })
        );
    }

    #[test]
    fn scalar_closed_form() {
        // x = q / (1 − γ f²)
        let x = discounted_lyapunov(&Matrix::from_diag(&[0.8]), &Matrix::from_diag(&[2.0]), 0.9).unwrap();
        assert!((x.get(0, 0) - 2.0 / (1.0 - 0.9 * 0.64)).abs() < 1e-13);
    }
}
