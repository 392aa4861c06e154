//! State basis functions `φ(x)`: the [`Basis`] trait and its named sets.
//!
//! | set | `dim` | use |
//! |---|---|---|
//! | [`ConstantBasis`] | 1 | a baseline-only critic |
//! | [`QuadraticBasis`] | `n(n+1)/2 + 1` | LQR value functions (the paper's suggestion) |
//! | [`OneHotBasis`] | `|S|` | tabular critics on discrete MDPs |
//! | [`PolynomialBasis`] | `C(n+d, d)` | smooth value functions |
//! | [`GaussianRbfBasis`] | number of centers | nonlinear cart-pole |
//! | [`FourierBasis`] | `(k+1)^n` | nonlinear cart-pole |
//! | [`ConcatBasis`] | sum of both | e.g. quadratic + RBF features |
//! | [`SelectBasis`] | the inner one's | a basis over some coordinates of the state |
//!
//! Every set validates its arguments at construction and never allocates in
//! [`eval`](Basis::eval).

mod combinators;
mod constant;
mod fourier;
mod one_hot;
mod polynomial;
mod quadratic;
mod rbf;

pub use combinators::{ConcatBasis, MAX_SELECTED, SelectBasis};
pub use constant::ConstantBasis;
pub use fourier::FourierBasis;
pub use one_hot::OneHotBasis;
pub use polynomial::PolynomialBasis;
pub use quadratic::QuadraticBasis;
pub use rbf::GaussianRbfBasis;

/// The largest `dim` a basis may have (2²⁰); larger requests are refused at construction
/// with [`PolicyError::InvalidArgument`](crate::PolicyError::InvalidArgument).
pub const MAX_BASIS_DIM: usize = 1 << 20;

/// A fixed set of features `φ(x) ∈ ℝ^dim` of a state `x ∈ ℝ^input_dim`.
///
/// ```
/// use nac_policy::{Basis, QuadraticBasis};
/// let b = QuadraticBasis::new(2, 1.0).unwrap();
/// let mut phi = [0.0; 4];
/// b.eval(&[2.0, 3.0], &mut phi);
/// assert_eq!(phi, [4.0, 6.0, 9.0, 1.0]); // x0², x0·x1, x1², 1
/// ```
pub trait Basis {
    /// Length of the input `x`.
    fn input_dim(&self) -> usize;
    /// Number of features.
    fn dim(&self) -> usize;
    /// Writes `φ(x)` into `out` (`x.len() == input_dim()`, `out.len() == dim()`, checked by
    /// `debug_assert!` only). Never allocates.
    fn eval(&self, x: &[f64], out: &mut [f64]);
}

impl<B: Basis + ?Sized> Basis for &B {
    fn input_dim(&self) -> usize {
        (**self).input_dim()
    }
    fn dim(&self) -> usize {
        (**self).dim()
    }
    fn eval(&self, x: &[f64], out: &mut [f64]) {
        (**self).eval(x, out)
    }
}

impl<B: Basis + ?Sized> Basis for Box<B> {
    fn input_dim(&self) -> usize {
        (**self).input_dim()
    }
    fn dim(&self) -> usize {
        (**self).dim()
    }
    fn eval(&self, x: &[f64], out: &mut [f64]) {
        (**self).eval(x, out)
    }
}

/// Validates per-coordinate scales (finite, at least `f64::MIN_POSITIVE`) and returns their
/// inverses. A subnormal scale is refused: its inverse can overflow to `inf` (below
/// `1/f64::MAX ≈ 5.6e-309`), and any scale below `MIN_POSITIVE` has an inverse above
/// `2^1022`, so every feature built from it overflows for states of order one.
pub(crate) fn inverse_scales(scales: &[f64]) -> Result<Vec<f64>, crate::PolicyError> {
    crate::error::check_finite("scales", scales)?;
    // finite here, so `<` also catches zero and negative scales
    if let Some((index, &value)) = scales.iter().enumerate().find(|(_, s)| **s < f64::MIN_POSITIVE) {
        return Err(crate::PolicyError::OutOfBounds {
            what: "scales",
            index,
            value,
            lo: f64::MIN_POSITIVE,
            hi: f64::MAX,
        });
    }
    Ok(scales.iter().map(|s| 1.0 / s).collect())
}

/// Checks one scale given as a number (`QuadraticBasis::new`, `PolynomialBasis::new`): the
/// error names `scale`, the argument the user passed.
pub(crate) fn check_scale(scale: f64) -> Result<(), crate::PolicyError> {
    if scale.is_finite() && scale >= f64::MIN_POSITIVE {
        Ok(())
    } else {
        Err(crate::error::invalid(
            "scale",
            format!("must be finite and positive, got {}", crate::error::compact(scale)),
        ))
    }
}

/// Refuses `n == 0`.
pub(crate) fn check_input_dim(n: usize) -> Result<(), crate::PolicyError> {
    if n == 0 { Err(crate::error::invalid("input_dim", "must be at least 1")) } else { Ok(()) }
}

/// Refuses a dimension above [`MAX_BASIS_DIM`] (or one that overflowed).
pub(crate) fn check_dim(dim: Option<usize>) -> Result<usize, crate::PolicyError> {
    match dim {
        Some(d) if d <= MAX_BASIS_DIM => Ok(d),
        _ => Err(crate::error::invalid(
            "dim",
            format!("the basis would have more than MAX_BASIS_DIM = {MAX_BASIS_DIM} features"),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn references_and_boxes_forward() {
        let b = QuadraticBasis::new(2, 0.5).unwrap();
        let boxed: Box<dyn Basis> = Box::new(b.clone());
        let r = &b;
        assert_eq!((boxed.input_dim(), boxed.dim()), (2, 4));
        assert_eq!((r.input_dim(), r.dim()), (2, 4));
        let (mut p1, mut p2, mut p3) = ([0.0; 4], [0.0; 4], [0.0; 4]);
        b.eval(&[1.0, -1.0], &mut p1);
        boxed.eval(&[1.0, -1.0], &mut p2);
        r.eval(&[1.0, -1.0], &mut p3);
        assert_eq!(p1, [4.0, -4.0, 4.0, 1.0]);
        assert_eq!(p1, p2);
        assert_eq!(p1, p3);
    }

    #[test]
    fn scales_are_validated() {
        assert_eq!(
            inverse_scales(&[1.0, 0.0]),
            Err(crate::PolicyError::OutOfBounds {
                what: "scales",
                index: 1,
                value: 0.0,
                lo: f64::MIN_POSITIVE,
                hi: f64::MAX
            })
        );
        assert_eq!(
            inverse_scales(&[f64::NAN]),
            Err(crate::PolicyError::NonFinite { what: "scales", index: 0 })
        );
        assert_eq!(inverse_scales(&[0.5, 4.0]).unwrap(), vec![2.0, 0.25]);
        // subnormal scales (1/5e-324 = inf) and negative ones are refused, the smallest normal
        // one and the largest finite one accepted with finite inverses
        for bad in [5e-324, 1e-309, f64::MIN_POSITIVE / 2.0, -1.0, -0.0] {
            assert!(
                matches!(
                    inverse_scales(&[1.0, bad]),
                    Err(crate::PolicyError::OutOfBounds { what: "scales", index: 1, .. })
                ),
                "{bad:e}"
            );
        }
        let inv = inverse_scales(&[f64::MIN_POSITIVE, f64::MAX]).unwrap();
        assert!(inv.iter().all(|v| v.is_finite() && *v > 0.0), "{inv:?}");
        assert!(check_dim(None).is_err());
        assert!(check_dim(Some(MAX_BASIS_DIM + 1)).is_err());
        assert_eq!(check_dim(Some(MAX_BASIS_DIM)), Ok(MAX_BASIS_DIM));
    }
}
