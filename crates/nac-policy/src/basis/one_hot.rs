//! The one-hot (tabular) basis.

use crate::Basis;
use crate::policy::index_of;

/// Tabular features `φ(x) = e_s` for the state index `s = x[0]` (stored as an `f64`), the
/// indicator basis of a discrete MDP. `input_dim = 1`, `dim = |S|`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OneHotBasis {
    n: usize,
}

impl OneHotBasis {
    /// A one-hot basis over `n_states ≥ 1` states.
    pub fn new(n_states: usize) -> Result<Self, crate::PolicyError> {
        if n_states == 0 {
            return Err(crate::error::invalid("n_states", "must be at least 1"));
        }
        super::check_dim(Some(n_states))?;
        Ok(Self { n: n_states })
    }

    /// Number of states `|S|`.
    pub fn n_states(&self) -> usize {
        self.n
    }
}

impl Basis for OneHotBasis {
    fn input_dim(&self) -> usize {
        1
    }
    fn dim(&self) -> usize {
        self.n
    }
    fn eval(&self, x: &[f64], out: &mut [f64]) {
        debug_assert_eq!(x.len(), 1);
        debug_assert_eq!(out.len(), self.n);
        out.fill(0.0);
        out[index_of(x[0], self.n)] = 1.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indicator() {
        let b = OneHotBasis::new(4).unwrap();
        assert_eq!((b.input_dim(), b.dim(), b.n_states()), (1, 4, 4));
        let mut out = [9.0; 4];
        b.eval(&[2.0], &mut out);
        assert_eq!(out, [0.0, 0.0, 1.0, 0.0]);
        b.eval(&[0.0], &mut out);
        assert_eq!(out, [1.0, 0.0, 0.0, 0.0]);
        assert!(matches!(
            OneHotBasis::new(0),
            Err(crate::PolicyError::InvalidArgument { name: "n_states", .. })
        ));
    }
}
