//! State–action features `φ(x, a)` for policies that are linear in θ over discrete actions.

use crate::Basis;

/// Features `φ(x, a) ∈ ℝ^dim` of a state `x` and a discrete action `a ∈ 0..n_actions`, as
/// used by [`GibbsLinear`](crate::GibbsLinear).
pub trait StateActionFeatures {
    /// Number of features.
    fn dim(&self) -> usize;
    /// Number of discrete actions.
    fn n_actions(&self) -> usize;
    /// Length of the state `x`.
    fn state_dim(&self) -> usize;
    /// Writes `φ(x, a)` into `out` (length [`dim`](StateActionFeatures::dim)); never allocates.
    fn eval(&self, x: &[f64], a: usize, out: &mut [f64]);
}

/// `φ(x, a) = e_a ⊗ φ_B(x)`: one copy of a state basis per action.
///
/// Layout: block `a` (entries `a·d .. (a+1)·d`, `d = basis.dim()`) holds `φ_B(x)`, every other
/// block is zero, so θ is `|A|` weight vectors of length `d`, one per action. With
/// [`OneHotBasis`](crate::OneHotBasis) this is the tabular Gibbs policy with θ stored
/// action-major (`θ[a·|S| + s] = θ_sa`).
#[derive(Debug, Clone, PartialEq)]
pub struct OneHotActionFeatures<B> {
    basis: B,
    n_actions: usize,
}

impl<B: Basis> OneHotActionFeatures<B> {
    /// One copy of `basis` per action; `n_actions ≥ 1`.
    pub fn new(basis: B, n_actions: usize) -> Result<Self, crate::PolicyError> {
        if n_actions == 0 {
            return Err(crate::error::invalid("n_actions", "must be at least 1"));
        }
        if basis.dim() == 0 {
            return Err(crate::error::invalid("basis", "has no features"));
        }
        crate::basis::check_dim(basis.dim().checked_mul(n_actions))?;
        Ok(Self { basis, n_actions })
    }

    /// The state basis.
    pub fn basis(&self) -> &B {
        &self.basis
    }
}

impl<B: Basis> StateActionFeatures for OneHotActionFeatures<B> {
    fn dim(&self) -> usize {
        self.basis.dim() * self.n_actions
    }
    fn n_actions(&self) -> usize {
        self.n_actions
    }
    fn state_dim(&self) -> usize {
        self.basis.input_dim()
    }
    fn eval(&self, x: &[f64], a: usize, out: &mut [f64]) {
        debug_assert_eq!(out.len(), self.dim());
        debug_assert!(a < self.n_actions);
        let d = self.basis.dim();
        out.fill(0.0);
        self.basis.eval(x, &mut out[a * d..(a + 1) * d]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ConstantBasis, QuadraticBasis};

    #[test]
    fn block_layout() {
        let f = OneHotActionFeatures::new(QuadraticBasis::new(1, 1.0).unwrap(), 3).unwrap();
        assert_eq!((f.dim(), f.n_actions(), f.state_dim()), (6, 3, 1));
        let mut out = [9.0; 6];
        f.eval(&[2.0], 1, &mut out);
        assert_eq!(out, [0.0, 0.0, 4.0, 1.0, 0.0, 0.0]);
        assert_eq!(f.basis().dim(), 2);
        assert!(matches!(
            OneHotActionFeatures::new(ConstantBasis::new(1), 0),
            Err(crate::PolicyError::InvalidArgument { name: "n_actions", .. })
        ));
    }
}
