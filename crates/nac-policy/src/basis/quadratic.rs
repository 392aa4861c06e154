//! Quadratic monomials of the scaled state plus a constant (the paper's LQR value basis).

use crate::{Basis, PolicyError};

/// `φ(x) = [y_i y_j for 0 ≤ i ≤ j < n (row-major upper triangle); 1]` with `y = x / scale`.
///
/// Order: `y0², y0·y1, …, y0·y_{n−1}, y1², y1·y2, …, y_{n−1}², 1`, so
/// `dim = n(n+1)/2 + 1` (11 for the 4-D cart-pole). An LQR value `V(x) = −(xᵀPx + c)` is
/// exactly representable: the weight of `y_i y_j` is `−scale_i scale_j P_ij · (2 if i < j)`.
///
/// Why `scale`: LSTD-Q's matrix holds products of these features with the compatible
/// features; with states of size ~0.1 (the cart-pole), raw `x²` features are ~1e-4 and the
/// matrix gets eigenvalues near 1e-9. Scaling as `x / 0.1` (`scale = 0.1`) brings the features
/// to order one and keeps the system well conditioned (reproduction spec, Fig. 2 notes).
/// `scale = 1` gives the raw monomials.
#[derive(Debug, Clone, PartialEq)]
pub struct QuadraticBasis {
    inv_scales: Vec<f64>,
}

impl QuadraticBasis {
    /// Monomials of `x / scale` for `x ∈ ℝⁿ`, `n ≥ 1`, with one scale for every coordinate.
    ///
    /// Errors: `n = 0`, `scale` not finite and positive.
    pub fn new(n: usize, scale: f64) -> Result<Self, PolicyError> {
        super::check_input_dim(n)?;
        super::check_scale(scale)?;
        Self::with_scales(&vec![scale; n])
    }

    /// Monomials of `y_i = x_i / scales[i]` (one positive, finite scale per coordinate).
    pub fn with_scales(scales: &[f64]) -> Result<Self, PolicyError> {
        let n = scales.len();
        super::check_input_dim(n)?;
        super::check_dim(n.checked_mul(n + 1).map(|t| t / 2 + 1))?;
        Ok(Self { inv_scales: super::inverse_scales(scales)? })
    }

    /// The position of the monomial `y_i y_j` in `φ` (order of `i`, `j` does not matter).
    ///
    /// Panics if `i` or `j` is not below `n`.
    pub fn monomial_index(&self, i: usize, j: usize) -> usize {
        let n = self.inv_scales.len();
        let (i, j) = if i <= j { (i, j) } else { (j, i) };
        assert!(j < n, "monomial_index: index out of range");
        // Rows 0..i of the upper triangle hold n + (n−1) + … + (n−i+1) = i·n − i(i−1)/2.
        i * n - i * i.saturating_sub(1) / 2 + (j - i)
    }
}

impl Basis for QuadraticBasis {
    fn input_dim(&self) -> usize {
        self.inv_scales.len()
    }
    fn dim(&self) -> usize {
        let n = self.inv_scales.len();
        n * (n + 1) / 2 + 1
    }
    fn eval(&self, x: &[f64], out: &mut [f64]) {
        let n = self.inv_scales.len();
        debug_assert_eq!(x.len(), n);
        debug_assert_eq!(out.len(), self.dim());
        // the common small state dimensions get fully unrolled code (the same products in
        // the same order, so the same bits as the general loop)
        match n {
            1 => eval_fixed::<1>(&self.inv_scales, x, out),
            2 => eval_fixed::<2>(&self.inv_scales, x, out),
            3 => eval_fixed::<3>(&self.inv_scales, x, out),
            4 => eval_fixed::<4>(&self.inv_scales, x, out),
            _ => eval_general(&self.inv_scales, x, out),
        }
    }
}

/// [`QuadraticBasis::eval`] for any `n`: `out[k] = (y_i·x_j)·(1/scale_j)` in row order.
fn eval_general(inv_scales: &[f64], x: &[f64], out: &mut [f64]) {
    let n = inv_scales.len();
    let mut k = 0;
    for i in 0..n {
        let yi = x[i] * inv_scales[i];
        for j in i..n {
            out[k] = yi * x[j] * inv_scales[j];
            k += 1;
        }
    }
    out[k] = 1.0;
}

/// [`eval_general`] for `n = N` known at compile time (fully unrolled, no bounds checks
/// left in the loop); the same operations in the same order.
#[inline(always)]
fn eval_fixed<const N: usize>(inv_scales: &[f64], x: &[f64], out: &mut [f64]) {
    let (Ok(s), Ok(x)) = (<&[f64; N]>::try_from(inv_scales), <&[f64; N]>::try_from(x)) else {
        return eval_general(inv_scales, x, out);
    };
    let Some(out) = out.get_mut(..N * (N + 1) / 2 + 1) else {
        return eval_general(inv_scales, x, out);
    };
    let mut k = 0;
    for i in 0..N {
        let yi = x[i] * s[i];
        for j in i..N {
            out[k] = yi * x[j] * s[j];
            k += 1;
        }
    }
    out[k] = 1.0;
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn known_values_and_order() {
        let b = QuadraticBasis::new(3, 0.5).unwrap();
        assert_eq!((b.input_dim(), b.dim()), (3, 7));
        let mut out = [0.0; 7];
        b.eval(&[0.5, 1.0, -1.5], &mut out);
        // y = [1, 2, -3]
        assert_eq!(out, [1.0, 2.0, -3.0, 4.0, -6.0, 9.0, 1.0]);
        assert_eq!(QuadraticBasis::new(4, 0.1).unwrap().dim(), 11);
        let s = QuadraticBasis::with_scales(&[1.0, 2.0]).unwrap();
        let mut o2 = [0.0; 4];
        s.eval(&[3.0, 4.0], &mut o2);
        assert_eq!(o2, [9.0, 6.0, 4.0, 1.0]);
    }

    #[test]
    fn invalid_arguments() {
        assert!(matches!(
            QuadraticBasis::new(0, 1.0),
            Err(PolicyError::InvalidArgument { name: "input_dim", .. })
        ));
        // one scale given as a number: the error names `scale`, in a short message
        for bad in [0.0, -1.0, f64::NAN, 1e-310] {
            let e = QuadraticBasis::new(2, bad).unwrap_err();
            assert!(matches!(e, PolicyError::InvalidArgument { name: "scale", .. }), "{bad}: {e:?}");
            assert!(e.to_string().len() < 80, "{e}");
        }
        assert!(matches!(
            QuadraticBasis::with_scales(&[1.0, 0.0]),
            Err(PolicyError::OutOfBounds { what: "scales", .. })
        ));
        assert_eq!(
            QuadraticBasis::with_scales(&[1.0, f64::INFINITY]),
            Err(PolicyError::NonFinite { what: "scales", index: 1 })
        );
    }

    proptest! {
        /// The unrolled small-`n` code gives the bits of the general loop (per-coordinate
        /// scales, so a swapped scale index would show).
        #[test]
        fn unrolled_eval_gives_the_general_bits(
            xs in proptest::collection::vec(-3.0f64..3.0, 4),
            scales in proptest::collection::vec(0.05f64..3.0, 4),
        ) {
            for n in 1..=4 {
                let b = QuadraticBasis::with_scales(&scales[..n]).unwrap();
                let (mut fast, mut general) = (vec![0.0; b.dim()], vec![0.0; b.dim()]);
                b.eval(&xs[..n], &mut fast);
                eval_general(&b.inv_scales, &xs[..n], &mut general);
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                prop_assert_eq!(bits(&fast), bits(&general));
            }
        }
    }

    proptest! {
        /// `monomial_index` agrees with `eval`, and a quadratic form `xᵀPx` is reproduced by
        /// the documented weights.
        #[test]
        fn monomial_index_and_quadratic_forms(
            n in 1usize..6,
            scale in 0.05f64..3.0,
            xs in proptest::collection::vec(-2.0f64..2.0, 6),
            ps in proptest::collection::vec(-2.0f64..2.0, 36),
        ) {
            let b = QuadraticBasis::new(n, scale).unwrap();
            let x = &xs[..n];
            let mut phi = vec![0.0; b.dim()];
            b.eval(x, &mut phi);
            prop_assert_eq!(phi[b.dim() - 1], 1.0);
            let mut w = vec![0.0; b.dim()];
            let mut quad = 0.0;
            for i in 0..n {
                for j in 0..n {
                    let pij = 0.5 * (ps[i * 6 + j] + ps[j * 6 + i]);
                    quad += x[i] * pij * x[j];
                    if i <= j {
                        let k = b.monomial_index(i, j);
                        prop_assert_eq!(k, b.monomial_index(j, i));
                        let want = x[i] * x[j] / (scale * scale);
                        prop_assert!((phi[k] - want).abs() <= 1e-12 * (1.0 + want.abs()));
                        w[k] = scale * scale * pij * if i < j { 2.0 } else { 1.0 };
                    }
                }
            }
            let fit: f64 = w.iter().zip(&phi).map(|(a, b)| a * b).sum();
            prop_assert!((fit - quad).abs() <= 1e-10 * (1.0 + quad.abs()));
        }
    }
}
