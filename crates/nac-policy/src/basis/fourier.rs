//! The Fourier cosine basis.

use crate::{Basis, PolicyError};

/// Fourier cosine features `φ_c(x) = cos(π c·x̃)` for every integer vector
/// `c ∈ {0, …, k}ⁿ`, where `x̃_j = (x_j − lo_j)/(hi_j − lo_j)` maps the given bounds to
/// `[0, 1]` (Konidaris et al.'s Fourier basis of order `k`).
///
/// `dim = (k+1)ⁿ`; feature `i` has the coefficients of `i` written in base `k+1` with
/// coordinate 0 the most significant digit, so feature 0 (`c = 0`) is the constant 1.
/// States outside the bounds are not clamped: the bounds only set the scaling.
#[derive(Debug, Clone, PartialEq)]
pub struct FourierBasis {
    lo: Vec<f64>,
    inv_range: Vec<f64>,
    order: usize,
    dim: usize,
}

impl FourierBasis {
    /// The order-`order` basis over the box `[lo, hi]`.
    ///
    /// Errors: empty or mismatched bounds, non-finite bounds, `hi_j ≤ lo_j`, a range
    /// `hi_j − lo_j` that overflows or is below `f64::MIN_POSITIVE` (subnormal: its inverse
    /// may overflow), or more than [`MAX_BASIS_DIM`](crate::basis::MAX_BASIS_DIM) features.
    pub fn new(lo: &[f64], hi: &[f64], order: usize) -> Result<Self, PolicyError> {
        let n = lo.len();
        super::check_input_dim(n)?;
        crate::error::check_vec("lo", lo, n)?;
        crate::error::check_vec("hi", hi, n)?;
        if let Some(j) = (0..n).find(|&j| !(hi[j] > lo[j] && (hi[j] - lo[j]).is_finite())) {
            return Err(crate::error::invalid(
                "hi",
                format!("hi[{j}] = {} must exceed lo[{j}] = {}", hi[j], lo[j]),
            ));
        }
        // hi − lo is finite and positive here; a subnormal range is refused like a scale
        let ranges: Vec<f64> = (0..n).map(|j| hi[j] - lo[j]).collect();
        let inv_range = super::inverse_scales(&ranges)
            .map_err(|e| crate::error::invalid("hi", format!("the range hi - lo: {e}")))?;
        let dim = super::check_dim(u32::try_from(n).ok().and_then(|n| (order + 1).checked_pow(n)))?;
        Ok(Self { lo: lo.to_vec(), inv_range, order, dim })
    }

    /// The order `k`.
    pub fn order(&self) -> usize {
        self.order
    }
}

impl Basis for FourierBasis {
    fn input_dim(&self) -> usize {
        self.lo.len()
    }
    fn dim(&self) -> usize {
        self.dim
    }
    fn eval(&self, x: &[f64], out: &mut [f64]) {
        let n = self.lo.len();
        debug_assert_eq!(x.len(), n);
        debug_assert_eq!(out.len(), self.dim);
        let base = self.order + 1;
        for (i, o) in out.iter_mut().enumerate() {
            let mut rest = i;
            let mut arg = 0.0;
            for j in (0..n).rev() {
                let c = rest % base;
                rest /= base;
                arg += c as f64 * (x[j] - self.lo[j]) * self.inv_range[j];
            }
            *o = (std::f64::consts::PI * arg).cos();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn known_values() {
        let b = FourierBasis::new(&[0.0, -1.0], &[2.0, 1.0], 2).unwrap();
        assert_eq!((b.input_dim(), b.dim(), b.order()), (2, 9, 2));
        let mut out = [0.0; 9];
        b.eval(&[0.0, -1.0], &mut out); // x̃ = 0: all ones
        assert!(out.iter().all(|&v| (v - 1.0).abs() < 1e-15));
        b.eval(&[0.5, 0.0], &mut out); // x̃ = [0.25, 0.5]
        for i in 0..9 {
            let (c0, c1) = ((i / 3) as f64, (i % 3) as f64);
            let want = (PI * (0.25 * c0 + 0.5 * c1)).cos();
            assert!((out[i] - want).abs() < 1e-15, "feature {i}");
        }
        // c = (0, 1): cos(π x̃_1); at x̃_1 = 1 it is −1
        b.eval(&[0.0, 1.0], &mut out);
        assert!((out[1] + 1.0).abs() < 1e-15);
        assert_eq!(FourierBasis::new(&[0.0; 4], &[1.0; 4], 3).unwrap().dim(), 256);
    }

    #[test]
    fn invalid_arguments() {
        assert!(matches!(
            FourierBasis::new(&[], &[], 1),
            Err(PolicyError::InvalidArgument { name: "input_dim", .. })
        ));
        assert_eq!(
            FourierBasis::new(&[0.0, 0.0], &[1.0], 1),
            Err(PolicyError::WrongLength { what: "hi", expected: 2, found: 1 })
        );
        assert!(matches!(
            FourierBasis::new(&[1.0], &[1.0], 1),
            Err(PolicyError::InvalidArgument { name: "hi", .. })
        ));
        assert_eq!(
            FourierBasis::new(&[f64::NAN], &[1.0], 1),
            Err(PolicyError::NonFinite { what: "lo", index: 0 })
        );
        // a subnormal range: 1/(hi − lo) would be inf
        for hi in [5e-324, 1e-309, 1e-308] {
            assert!(
                matches!(
                    FourierBasis::new(&[0.0], &[hi], 1),
                    Err(PolicyError::InvalidArgument { name: "hi", .. })
                ),
                "{hi:e}"
            );
        }
        let b = FourierBasis::new(&[0.0], &[f64::MIN_POSITIVE], 1).unwrap();
        let mut out = [0.0; 2];
        b.eval(&[0.0], &mut out);
        assert_eq!(out, [1.0, 1.0]);
        assert!(matches!(
            FourierBasis::new(&[0.0; 8], &[1.0; 8], 9),
            Err(PolicyError::InvalidArgument { name: "dim", .. })
        ));
    }
}
