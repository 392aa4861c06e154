//! The tabular Gibbs (softmax) policy of Sutton's actor-critic (Section 4.1).

use crate::softmax::SoftmaxTable;
use crate::{Policy, PolicyError};

/// Tabular Gibbs policy `π(a|s) = exp(θ_sa) / Σ_b exp(θ_sb)` (Section 4.1).
///
/// * State: `x = [s]`, the state index as an `f64` (`state_dim() == 1`).
/// * Action: `u = [a]`, the action index as an `f64` (`action_dim() == 1`).
/// * Parameters: θ row-major `|S| × |A|`, `θ[s·|A| + a] = θ_sa`.
///
/// Score: `ψ_{s'b}(s, a) = 1[s' = s] (1[b = a] − π(b|s))`. It sums to zero over each state's
/// actions under π (Eq. 8), and because π is invariant to adding a constant to a state's row,
/// `F(θ, s) = diag π(·|s) − π πᵀ` (on the block of `s`, zero elsewhere) is singular: the
/// all-action matrix has rank at most `|S|(|A| − 1)`.
///
/// ```
/// use nac_policy::{GibbsTabular, Policy};
/// let pi = GibbsTabular::new(2, 3, &[0.0, 1.0, 2.0, 0.0, 0.0, 0.0]).unwrap();
/// let mut p = [0.0; 3];
/// pi.probs(1, &mut p);
/// assert!((p[0] - 1.0 / 3.0).abs() < 1e-15);
/// assert!((pi.log_prob(&[0.0], &[2.0]) - pi.log_prob(&[0.0], &[1.0]) - 1.0).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct GibbsTabular {
    table: SoftmaxTable,
}

impl GibbsTabular {
    /// A policy with `n_states × n_actions` preferences `theta` (row-major).
    ///
    /// Errors: zero sizes ([`PolicyError::InvalidArgument`]), wrong length or non-finite
    /// entries of `theta`.
    pub fn new(n_states: usize, n_actions: usize, theta: &[f64]) -> Result<Self, PolicyError> {
        Ok(Self { table: SoftmaxTable::new(n_states, n_actions, theta, "theta", 1.0)? })
    }

    /// The uniform policy (θ = 0).
    pub fn uniform(n_states: usize, n_actions: usize) -> Result<Self, PolicyError> {
        let len = n_states
            .checked_mul(n_actions)
            .ok_or_else(|| crate::error::invalid("n_states", "|S|·|A| overflows usize"))?;
        Self::new(n_states, n_actions, &vec![0.0; len])
    }

    /// Number of states `|S|`.
    pub fn n_states(&self) -> usize {
        self.table.n_states
    }

    /// Number of actions `|A|`.
    pub fn n_actions(&self) -> usize {
        self.table.n_actions
    }

    /// Writes `π(·|s)` into `out` (length `|A|`), computed by a max-subtracted softmax.
    ///
    /// Panics if `s ≥ |S|` or `out.len() != |A|`.
    pub fn probs(&self, s: usize, out: &mut [f64]) {
        assert_eq!(out.len(), self.table.n_actions, "probs: out has the wrong length");
        crate::softmax::probs(self.table.row(s), 1.0, out);
    }
}

impl Policy for GibbsTabular {
    fn state_dim(&self) -> usize {
        1
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn num_params(&self) -> usize {
        self.table.table.len()
    }
    fn params(&self) -> &[f64] {
        &self.table.table
    }
    fn set_params(&mut self, theta: &[f64]) -> Result<(), PolicyError> {
        self.table.set(theta, 1.0)
    }
    fn sample<R: rand::Rng + ?Sized>(&self, x: &[f64], rng: &mut R, u: &mut [f64]) {
        self.table.sample(1.0, x, rng, u);
    }
    fn log_prob(&self, x: &[f64], u: &[f64]) -> f64 {
        self.table.log_prob(1.0, x, u)
    }
    fn score(&self, x: &[f64], u: &[f64], psi: &mut [f64]) {
        self.table.score(1.0, x, u, psi);
    }
    fn all_action_fisher(&self, x: &[f64], out: &mut [f64]) {
        self.table.all_action_fisher(1.0, x, out);
    }
    fn discrete_sizes(&self) -> Option<(Option<usize>, usize)> {
        self.table.discrete_sizes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::*;
    use proptest::prelude::*;

    fn policy() -> impl Strategy<Value = (GibbsTabular, usize)> {
        (1usize..4, 1usize..5).prop_flat_map(|(ns, na)| {
            (proptest::collection::vec(-3.0f64..3.0, ns * na), 0..ns)
                .prop_map(move |(theta, s)| (GibbsTabular::new(ns, na, &theta).unwrap(), s))
        })
    }

    proptest! {
        #[test]
        fn score_matches_finite_difference((pi, s) in policy()) {
            for a in 0..pi.n_actions() {
                check_score_fd(&pi, &[s as f64], &[a as f64], 1e-6);
            }
        }

        #[test]
        fn score_has_mean_zero_exactly((pi, s) in policy()) {
            check_discrete_mean_zero(&pi, &[s as f64], pi.n_actions(), 1e-12);
        }

        #[test]
        fn fisher_is_expected_outer_product_and_negative_hessian((pi, s) in policy()) {
            check_discrete_fisher(&pi, &[s as f64], pi.n_actions(), 1e-12, 1e-6);
        }

        #[test]
        fn probs_sum_to_one_and_match_log_prob((pi, s) in policy()) {
            let mut p = vec![0.0; pi.n_actions()];
            pi.probs(s, &mut p);
            prop_assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            for (a, &pa) in p.iter().enumerate() {
                prop_assert!((pa.ln() - pi.log_prob(&[s as f64], &[a as f64])).abs() < 1e-12);
            }
        }

        #[test]
        fn sampling_matches_probs((pi, s) in policy(), seed in any::<u64>()) {
            let mut p = vec![0.0; pi.n_actions()];
            pi.probs(s, &mut p);
            check_discrete_sampling(&pi, &[s as f64], &p, seed);
        }
    }

    #[test]
    fn softmax_is_stable_for_huge_logits() {
        let pi = GibbsTabular::new(1, 3, &[1000.0, 1000.0, -1000.0]).unwrap();
        let mut p = [0.0; 3];
        pi.probs(0, &mut p);
        // lse = 1000 + ln 2 carries an absolute rounding error of ~1e-13, hence the tolerance.
        assert!((p[0] - 0.5).abs() < 1e-12 && (p[1] - 0.5).abs() < 1e-12 && p[2] == 0.0);
        assert!((pi.log_prob(&[0.0], &[0.0]) + 2f64.ln()).abs() < 1e-12);
        assert!(pi.log_prob(&[0.0], &[2.0]) < -1999.0);
    }

    #[test]
    fn invalid_parameters_give_typed_errors() {
        assert!(matches!(
            GibbsTabular::new(0, 2, &[]),
            Err(PolicyError::InvalidArgument { name: "n_states", .. })
        ));
        assert!(matches!(
            GibbsTabular::new(2, 0, &[]),
            Err(PolicyError::InvalidArgument { name: "n_actions", .. })
        ));
        assert_eq!(
            GibbsTabular::new(2, 2, &[0.0; 3]),
            Err(PolicyError::WrongLength { what: "theta", expected: 4, found: 3 })
        );
        let mut pi = GibbsTabular::uniform(2, 2).unwrap();
        assert_eq!(
            pi.set_params(&[0.0, 1.0, f64::NAN, 0.0]),
            Err(PolicyError::NonFinite { what: "theta", index: 2 })
        );
        assert_eq!(
            pi.set_params(&[0.0, f64::INFINITY, 0.0, 0.0]),
            Err(PolicyError::NonFinite { what: "theta", index: 1 })
        );
        assert_eq!(
            pi.set_params(&[0.0; 5]),
            Err(PolicyError::WrongLength { what: "theta", expected: 4, found: 5 })
        );
        // State unchanged on error.
        assert_eq!(pi.params(), &[0.0; 4]);
        assert_eq!(GibbsTabular::uniform(3, 2).unwrap().discrete_sizes(), Some((Some(3), 2)));
        pi.set_params(&[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!(pi.params(), &[1.0, 2.0, 3.0, 4.0]);
    }
}
