//! The constant basis `φ(x) = [1]`.

use crate::Basis;

/// The single feature `φ(x) = [1]` for any input of length `input_dim` (a baseline only).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConstantBasis {
    input_dim: usize,
}

impl ConstantBasis {
    /// A constant basis over inputs of length `input_dim` (any length, including 0).
    pub fn new(input_dim: usize) -> Self {
        Self { input_dim }
    }
}

impl Basis for ConstantBasis {
    fn input_dim(&self) -> usize {
        self.input_dim
    }
    fn dim(&self) -> usize {
        1
    }
    fn eval(&self, x: &[f64], out: &mut [f64]) {
        debug_assert_eq!(x.len(), self.input_dim);
        debug_assert_eq!(out.len(), 1);
        out[0] = 1.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn is_one() {
        let b = ConstantBasis::new(3);
        assert_eq!((b.input_dim(), b.dim()), (3, 1));
        let mut out = [7.0];
        b.eval(&[1.0, 2.0, 3.0], &mut out);
        assert_eq!(out, [1.0]);
    }
}
