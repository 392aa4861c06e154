//! All monomials up to a given total degree.

use crate::{Basis, PolicyError};

/// All monomials `Π_j y_j^{e_j}` with `Σ e_j ≤ degree` of the scaled state `y = x / scale`,
/// including the constant.
///
/// Order: by total degree (0, 1, …, `degree`), and within one degree lexicographically by
/// descending exponent of `y0`, then `y1`, …: for `n = 2`, `degree = 2` that is
/// `1, y0, y1, y0², y0·y1, y1²`. `dim = C(n + degree, degree)`.
#[derive(Debug, Clone, PartialEq)]
pub struct PolynomialBasis {
    n: usize,
    degree: u32,
    inv_scale: f64,
    /// Exponents, row-major `dim × n`.
    exponents: Vec<u32>,
}

impl PolynomialBasis {
    /// Monomials of `x / scale ∈ ℝⁿ` up to total degree `degree`.
    ///
    /// Errors: `n = 0`, `scale` not finite and positive, or more than
    /// [`MAX_BASIS_DIM`](crate::basis::MAX_BASIS_DIM) monomials.
    pub fn new(n: usize, degree: u32, scale: f64) -> Result<Self, PolicyError> {
        super::check_input_dim(n)?;
        super::check_scale(scale)?;
        let inv_scale = super::inverse_scales(&[scale])?[0];
        // C(n + d, d) computed incrementally: C(n + k, k) = C(n + k − 1, k − 1)·(n + k)/k.
        let mut count: Option<usize> = Some(1);
        for k in 1..=degree as usize {
            count = count
                .and_then(|c| c.checked_mul(n + k))
                .map(|c| c / k)
                .filter(|&c| c <= super::MAX_BASIS_DIM);
        }
        let dim = super::check_dim(count)?;
        let mut exponents = Vec::with_capacity(dim * n);
        let mut e = vec![0u32; n];
        for d in 0..=degree {
            push_exponents(&mut e, 0, d, &mut exponents);
        }
        debug_assert_eq!(exponents.len(), dim * n);
        Ok(Self { n, degree, inv_scale, exponents })
    }

    /// The maximal total degree.
    pub fn degree(&self) -> u32 {
        self.degree
    }

    /// The exponents `[e_0, …, e_{n−1}]` of feature `k`.
    ///
    /// Panics if `k ≥ dim`.
    pub fn exponents(&self, k: usize) -> &[u32] {
        &self.exponents[k * self.n..(k + 1) * self.n]
    }
}

/// Appends every exponent vector with entries `j ≥ pos` summing to `left`, `e[pos]` descending.
fn push_exponents(e: &mut [u32], pos: usize, left: u32, out: &mut Vec<u32>) {
    if pos == e.len() - 1 {
        e[pos] = left;
        out.extend_from_slice(e);
        return;
    }
    for v in (0..=left).rev() {
        e[pos] = v;
        push_exponents(e, pos + 1, left - v, out);
    }
    e[pos] = 0;
}

impl Basis for PolynomialBasis {
    fn input_dim(&self) -> usize {
        self.n
    }
    fn dim(&self) -> usize {
        self.exponents.len() / self.n
    }
    fn eval(&self, x: &[f64], out: &mut [f64]) {
        debug_assert_eq!(x.len(), self.n);
        debug_assert_eq!(out.len(), self.dim());
        for (o, e) in out.iter_mut().zip(self.exponents.chunks_exact(self.n)) {
            *o = x.iter().zip(e).map(|(&xj, &ej)| (xj * self.inv_scale).powi(ej as i32)).product();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn binom(n: usize, k: usize) -> usize {
        (1..=k).fold(1, |c, i| c * (n - k + i) / i)
    }

    #[test]
    fn dims_are_binomial() {
        for n in 1..5 {
            for d in 0..5u32 {
                let b = PolynomialBasis::new(n, d, 1.0).unwrap();
                assert_eq!(b.dim(), binom(n + d as usize, d as usize), "n={n} d={d}");
                assert_eq!(b.input_dim(), n);
                // every exponent vector distinct and of total degree ≤ d
                let mut seen = std::collections::HashSet::new();
                for k in 0..b.dim() {
                    assert!(b.exponents(k).iter().sum::<u32>() <= d);
                    assert!(seen.insert(b.exponents(k).to_vec()));
                }
            }
        }
    }

    #[test]
    fn known_values_and_order() {
        let b = PolynomialBasis::new(2, 2, 0.5).unwrap();
        assert_eq!(b.degree(), 2);
        let mut out = [0.0; 6];
        b.eval(&[1.0, -1.5], &mut out); // y = [2, -3]
        assert_eq!(out, [1.0, 2.0, -3.0, 4.0, -6.0, 9.0]);
        let c = PolynomialBasis::new(3, 0, 1.0).unwrap();
        let mut one = [0.0];
        c.eval(&[1.0, 2.0, 3.0], &mut one);
        assert_eq!(one, [1.0]);
        let cubic = PolynomialBasis::new(1, 3, 1.0).unwrap();
        let mut o = [0.0; 4];
        cubic.eval(&[2.0], &mut o);
        assert_eq!(o, [1.0, 2.0, 4.0, 8.0]);
    }

    #[test]
    fn invalid_arguments() {
        assert!(matches!(
            PolynomialBasis::new(0, 2, 1.0),
            Err(PolicyError::InvalidArgument { name: "input_dim", .. })
        ));
        assert!(matches!(
            PolynomialBasis::new(2, 2, 0.0),
            Err(PolicyError::InvalidArgument { name: "scale", .. })
        ));
        assert!(matches!(
            PolynomialBasis::new(30, 30, 1.0),
            Err(PolicyError::InvalidArgument { name: "dim", .. })
        ));
    }
}
