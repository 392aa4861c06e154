//! A critic's value basis over a policy's normalized observation: the quadratic monomials of
//! `y = [ô, 1]`, for LSTD-Q(λ) on a [`BatchGaussian`](super::BatchGaussian).

use super::normalizer::ObsNormalizer;
use crate::error::invalid;
use crate::{Basis, PolicyError};

/// `φ(x) = [y_i y_j for 0 ≤ i ≤ j ≤ n]` with `y = [ô, 1]`, `ô` the raw observation `x`
/// normalized by a (frozen) [`ObsNormalizer`]: every monomial of degree ≤ 2 in `ô` once —
/// the quadratic terms, the linear terms `ô_i·1` and the constant `1·1` last —
/// `dim = (n+1)(n+2)/2`.
///
/// The value basis NAC's critic needs on the batch policies: the observations of today's
/// benchmarks differ in scale by orders of magnitude, which raw monomials carry into
/// LSTD-Q's matrix; over the normalized observation every feature is of order one. The
/// normalization is evaluated on the fly, component by component, so `eval` needs no buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct NormalizedQuadraticBasis {
    normalizer: ObsNormalizer,
}

impl NormalizedQuadraticBasis {
    /// The basis over observations normalized by `normalizer` (typically a copy of the
    /// policy's, [`BatchGaussian::normalizer`](super::BatchGaussian::normalizer)).
    ///
    /// Errors: [`PolicyError::InvalidArgument`] for a normalizer of dimension 0.
    pub fn new(normalizer: ObsNormalizer) -> Result<Self, PolicyError> {
        if normalizer.dim() == 0 {
            return Err(invalid("normalizer", "the observation dimension must be at least 1"));
        }
        Ok(Self { normalizer })
    }

    /// The normalizer.
    pub fn normalizer(&self) -> &ObsNormalizer {
        &self.normalizer
    }

    #[inline]
    fn y(&self, x: &[f64], i: usize) -> f64 {
        if i < x.len() { self.normalizer.normalize_component(i, x[i]) } else { 1.0 }
    }
}

impl Basis for NormalizedQuadraticBasis {
    fn input_dim(&self) -> usize {
        self.normalizer.dim()
    }

    fn dim(&self) -> usize {
        let n = self.normalizer.dim();
        (n + 1) * (n + 2) / 2
    }

    fn eval(&self, x: &[f64], out: &mut [f64]) {
        let n = self.normalizer.dim();
        debug_assert_eq!(x.len(), n);
        debug_assert_eq!(out.len(), self.dim());
        let mut k = 0;
        for i in 0..=n {
            let yi = self.y(x, i);
            for j in i..=n {
                out[k] = yi * self.y(x, j);
                k += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::QuadraticBasis;

    /// The basis is `QuadraticBasis` (scale 1) of `[ô, 1]` computed with a buffer, without
    /// its duplicate constant, bit for bit; the normalization is the normalizer's.
    #[test]
    fn it_is_the_quadratic_basis_of_the_normalized_observation_with_a_one() {
        let mut z = ObsNormalizer::new(3);
        z.merge_batch(&[0.0, 10.0, -4.0, 2.0, 30.0, 0.0, 1.0, 50.0, 4.0]);
        let b = NormalizedQuadraticBasis::new(z.clone()).unwrap();
        assert_eq!((b.input_dim(), b.dim()), (3, 10));
        let q = QuadraticBasis::new(4, 1.0).unwrap();
        for x in [[0.5, 20.0, 1.0], [3.0, -7.0, 2.5], [1.0, 30.0, 0.0]] {
            let mut y = [1.0; 4];
            z.normalize(&x, &mut y[..3]);
            let mut want = vec![0.0; q.dim()];
            q.eval(&y, &mut want);
            let mut got = vec![0.0; b.dim()];
            b.eval(&x, &mut got);
            assert_eq!(got[..], want[..10], "at {x:?}");
            assert_eq!(got[9], 1.0);
        }
        assert!(NormalizedQuadraticBasis::new(ObsNormalizer::new(0)).is_err());
    }
}
