//! Bases built from other bases: concatenation and coordinate selection.

use super::Basis;
use crate::PolicyError;

/// The concatenation `φ(x) = [φ_a(x); φ_b(x)]` of two bases over the same input.
///
/// ```
/// use nac_policy::{Basis, ConcatBasis, ConstantBasis, QuadraticBasis};
/// let b = ConcatBasis::new(QuadraticBasis::new(1, 1.0).unwrap(), ConstantBasis::new(1)).unwrap();
/// let mut phi = [0.0; 3];
/// b.eval(&[3.0], &mut phi);
/// assert_eq!(phi, [9.0, 1.0, 1.0]);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ConcatBasis<A, B> {
    a: A,
    b: B,
}

impl<A: Basis, B: Basis> ConcatBasis<A, B> {
    /// Fails unless both bases take inputs of the same length.
    pub fn new(a: A, b: B) -> Result<Self, PolicyError> {
        if a.input_dim() != b.input_dim() {
            return Err(PolicyError::InvalidArgument {
                name: "ConcatBasis",
                reason: format!("input dimensions differ: {} and {}", a.input_dim(), b.input_dim()),
            });
        }
        Ok(Self { a, b })
    }

    /// The first basis.
    pub fn first(&self) -> &A {
        &self.a
    }

    /// The second basis.
    pub fn second(&self) -> &B {
        &self.b
    }
}

impl<A: Basis, B: Basis> Basis for ConcatBasis<A, B> {
    fn input_dim(&self) -> usize {
        self.a.input_dim()
    }
    fn dim(&self) -> usize {
        self.a.dim() + self.b.dim()
    }
    fn eval(&self, x: &[f64], out: &mut [f64]) {
        let (oa, ob) = out.split_at_mut(self.a.dim());
        self.a.eval(x, oa);
        self.b.eval(x, ob);
    }
}

/// The largest number of coordinates a [`SelectBasis`] may pick (its gather buffer lives on
/// the stack, so evaluation never allocates).
pub const MAX_SELECTED: usize = 32;

/// A basis over selected coordinates of the state: `φ(x) = φ_inner(x[i₁], …, x[i_k])`, e.g.
/// radial basis functions over the pendulum coordinates `(θ, θ̇)` of a cart-pole.
///
/// ```
/// use nac_policy::{Basis, QuadraticBasis, SelectBasis};
/// let b = SelectBasis::new(QuadraticBasis::new(1, 1.0).unwrap(), 3, &[2]).unwrap();
/// let mut phi = [0.0; 2];
/// b.eval(&[5.0, 6.0, 2.0], &mut phi);
/// assert_eq!(phi, [4.0, 1.0]);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SelectBasis<B> {
    inner: B,
    input_dim: usize,
    indices: Vec<usize>,
}

impl<B: Basis> SelectBasis<B> {
    /// `inner` over the coordinates `indices` of an `input_dim`-dimensional state. Fails if
    /// an index is out of range, the count differs from `inner.input_dim()`, or more than
    /// [`MAX_SELECTED`] coordinates are picked.
    pub fn new(inner: B, input_dim: usize, indices: &[usize]) -> Result<Self, PolicyError> {
        if indices.len() != inner.input_dim() {
            return Err(PolicyError::WrongLength {
                what: "SelectBasis indices",
                expected: inner.input_dim(),
                found: indices.len(),
            });
        }
        if indices.len() > MAX_SELECTED {
            return Err(PolicyError::InvalidArgument {
                name: "SelectBasis indices",
                reason: format!("at most {MAX_SELECTED} coordinates, got {}", indices.len()),
            });
        }
        if let Some(&i) = indices.iter().find(|&&i| i >= input_dim) {
            return Err(PolicyError::InvalidArgument {
                name: "SelectBasis indices",
                reason: format!("index {i} is outside a state of dimension {input_dim}"),
            });
        }
        Ok(Self { inner, input_dim, indices: indices.to_vec() })
    }
}

impl<B: Basis> Basis for SelectBasis<B> {
    fn input_dim(&self) -> usize {
        self.input_dim
    }
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn eval(&self, x: &[f64], out: &mut [f64]) {
        debug_assert_eq!(x.len(), self.input_dim);
        let mut buf = [0.0; MAX_SELECTED];
        let k = self.indices.len();
        for (b, &i) in buf.iter_mut().zip(&self.indices) {
            *b = x[i];
        }
        self.inner.eval(&buf[..k], out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ConstantBasis, QuadraticBasis};

    #[test]
    fn concat_and_select_evaluate_and_validate() {
        let q = QuadraticBasis::new(2, 1.0).unwrap();
        let c = ConcatBasis::new(
            q.clone(),
            SelectBasis::new(QuadraticBasis::new(1, 1.0).unwrap(), 2, &[1]).unwrap(),
        )
        .unwrap();
        assert_eq!(c.dim(), 4 + 2);
        let mut phi = [0.0; 6];
        c.eval(&[2.0, 3.0], &mut phi);
        assert_eq!(phi, [4.0, 6.0, 9.0, 1.0, 9.0, 1.0]);
        assert!(ConcatBasis::new(q, ConstantBasis::new(3)).is_err());
        assert!(SelectBasis::new(QuadraticBasis::new(1, 1.0).unwrap(), 2, &[2]).is_err());
        assert!(SelectBasis::new(QuadraticBasis::new(2, 1.0).unwrap(), 2, &[0]).is_err());
    }
}
