//! The ε-soft (Boltzmann) policy over a Q-table of Section 4.1 (ε-soft SARSA).

use crate::softmax::SoftmaxTable;
use crate::{Policy, PolicyError};

/// Boltzmann policy over a Q-table, `π(a|s) = exp(Q(s,a)/ε) / Σ_b exp(Q(s,b)/ε)`
/// (Section 4.1).
///
/// * State `x = [s]`, action `u = [a]`, indices stored as `f64`.
/// * Parameters θ = the Q-table, row-major `|S| × |A|`: `θ[s·|A| + a] = Q(s, a)`.
/// * The temperature `ε > 0` is a fixed hyperparameter, not part of θ.
///
/// Score: `ψ_{s'b}(s, a) = 1[s' = s] (1[b = a] − π(b|s)) / ε`; point Fisher
/// `(diag π − ππᵀ)/ε²` on the block of `s`. Since `∇J = F w` with `F` scaled by `1/ε²` and ψ by
/// `1/ε`, the natural gradient in Q-coordinates is `w = ε A(s, a)` (up to a per-state constant),
/// which is what the SARSA update approximates.
///
/// ```
/// use nac_policy::{EpsilonSoft, Policy};
/// let pi = EpsilonSoft::new(1, 2, &[0.0, 1.0], 0.5).unwrap();
/// // log π(1) − log π(0) = (Q(0,1) − Q(0,0))/ε = 2
/// assert!((pi.log_prob(&[0.0], &[1.0]) - pi.log_prob(&[0.0], &[0.0]) - 2.0).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct EpsilonSoft {
    table: SoftmaxTable,
    epsilon: f64,
}

fn check_epsilon(epsilon: f64) -> Result<(), PolicyError> {
    if !(epsilon.is_finite() && epsilon > 0.0) {
        return Err(PolicyError::NonPositiveTemperature { value: epsilon });
    }
    if !(1.0 / epsilon).is_finite() {
        // A subnormal ε: β = 1/ε = inf would make every probability NaN.
        return Err(crate::error::invalid(
            "epsilon",
            format!("the inverse temperature 1/epsilon overflows for epsilon = {epsilon:e}"),
        ));
    }
    Ok(())
}

impl EpsilonSoft {
    /// A policy over the row-major `n_states × n_actions` table `q` with temperature `epsilon`.
    ///
    /// Errors: zero sizes, wrong length or non-finite `q`
    /// ([`PolicyError::WrongLength`], [`PolicyError::NonFinite`] with `what = "q"`),
    /// `ε` not finite and positive ([`PolicyError::NonPositiveTemperature`]), `1/ε` or some
    /// `Q(s,a)/ε` overflowing ([`PolicyError::InvalidArgument`] naming `epsilon` or `q`).
    pub fn new(n_states: usize, n_actions: usize, q: &[f64], epsilon: f64) -> Result<Self, PolicyError> {
        check_epsilon(epsilon)?;
        let table = SoftmaxTable::new(n_states, n_actions, q, "q", 1.0 / epsilon)?;
        Ok(Self { table, epsilon })
    }

    /// Number of states `|S|`.
    pub fn n_states(&self) -> usize {
        self.table.n_states
    }

    /// Number of actions `|A|`.
    pub fn n_actions(&self) -> usize {
        self.table.n_actions
    }

    /// The temperature `ε`.
    pub fn epsilon(&self) -> f64 {
        self.epsilon
    }

    /// Changes the temperature; `ε` must be finite and positive with `1/ε` and every
    /// `Q(s,a)/ε` finite (unchanged on error).
    pub fn set_epsilon(&mut self, epsilon: f64) -> Result<(), PolicyError> {
        check_epsilon(epsilon)?;
        crate::softmax::check_scaled("epsilon", &self.table.table, 1.0 / epsilon)?;
        self.epsilon = epsilon;
        Ok(())
    }

    /// The Q-table (the same slice as [`Policy::params`]).
    pub fn q(&self) -> &[f64] {
        &self.table.table
    }

    /// Writes `π(·|s)` into `out` (length `|A|`), computed by a max-subtracted softmax.
    ///
    /// Panics if `s ≥ |S|` or `out.len() != |A|`.
    pub fn probs(&self, s: usize, out: &mut [f64]) {
        assert_eq!(out.len(), self.table.n_actions, "probs: out has the wrong length");
        crate::softmax::probs(self.table.row(s), 1.0 / self.epsilon, out);
    }

    fn beta(&self) -> f64 {
        1.0 / self.epsilon
    }
}

impl Policy for EpsilonSoft {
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
    /// Errors: wrong length or non-finite entries, and [`PolicyError::InvalidArgument`]
    /// (`theta`) when some `Q(s,a)/ε` overflows.
    fn set_params(&mut self, theta: &[f64]) -> Result<(), PolicyError> {
        self.table.set(theta, self.beta())
    }
    fn sample<R: rand::Rng + ?Sized>(&self, x: &[f64], rng: &mut R, u: &mut [f64]) {
        self.table.sample(self.beta(), x, rng, u);
    }
    fn log_prob(&self, x: &[f64], u: &[f64]) -> f64 {
        self.table.log_prob(self.beta(), x, u)
    }
    fn score(&self, x: &[f64], u: &[f64], psi: &mut [f64]) {
        self.table.score(self.beta(), x, u, psi);
    }
    fn all_action_fisher(&self, x: &[f64], out: &mut [f64]) {
        self.table.all_action_fisher(self.beta(), x, out);
    }
    fn discrete_sizes(&self) -> Option<(Option<usize>, usize)> {
        self.table.discrete_sizes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::GibbsTabular;
    use crate::testutil::*;
    use proptest::prelude::*;

    fn policy() -> impl Strategy<Value = (EpsilonSoft, usize)> {
        (1usize..4, 1usize..5, 0.05f64..5.0).prop_flat_map(|(ns, na, eps)| {
            (proptest::collection::vec(-3.0f64..3.0, ns * na), 0..ns)
                .prop_map(move |(q, s)| (EpsilonSoft::new(ns, na, &q, eps).unwrap(), s))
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
        fn sampling_matches_probs((pi, s) in policy(), seed in any::<u64>()) {
            let mut p = vec![0.0; pi.n_actions()];
            pi.probs(s, &mut p);
            check_discrete_sampling(&pi, &[s as f64], &p, seed);
        }

        /// At ε = 1 the ε-soft policy is the tabular Gibbs policy; at ε it is Gibbs on Q/ε with
        /// the score scaled by 1/ε.
        #[test]
        fn relation_to_gibbs((pi, s) in policy()) {
            let eps = pi.epsilon();
            let scaled: Vec<f64> = pi.q().iter().map(|q| q / eps).collect();
            let g = GibbsTabular::new(pi.n_states(), pi.n_actions(), &scaled).unwrap();
            let p = pi.num_params();
            let (mut a, mut b) = (vec![0.0; p], vec![0.0; p]);
            for act in 0..pi.n_actions() {
                let (x, u) = ([s as f64], [act as f64]);
                assert_close(pi.log_prob(&x, &u), g.log_prob(&x, &u), 1e-12, "log_prob");
                pi.score(&x, &u, &mut a);
                g.score(&x, &u, &mut b);
                for k in 0..p {
                    assert_close(a[k] * eps, b[k], 1e-12, "score");
                }
            }
        }
    }

    #[test]
    fn invalid_temperature_and_table() {
        for eps in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = EpsilonSoft::new(1, 2, &[0.0, 0.0], eps).unwrap_err();
            assert!(matches!(e, PolicyError::NonPositiveTemperature { .. }), "{e}");
        }
        let mut pi = EpsilonSoft::new(1, 2, &[0.0, 0.0], 0.1).unwrap();
        assert_eq!(pi.set_epsilon(-0.5), Err(PolicyError::NonPositiveTemperature { value: -0.5 }));
        assert_eq!(pi.epsilon(), 0.1);
        assert_eq!(
            EpsilonSoft::new(1, 2, &[0.0, f64::NAN], 0.1),
            Err(PolicyError::NonFinite { what: "q", index: 1 })
        );
        assert_eq!(
            EpsilonSoft::new(2, 2, &[0.0; 2], 0.1),
            Err(PolicyError::WrongLength { what: "q", expected: 4, found: 2 })
        );
        assert_eq!(
            pi.set_params(&[1.0, f64::NEG_INFINITY]),
            Err(PolicyError::NonFinite { what: "theta", index: 1 })
        );
        assert_eq!(pi.params(), &[0.0, 0.0]);
        pi.set_epsilon(2.0).unwrap();
        assert_eq!(pi.epsilon(), 2.0);
    }

    #[test]
    fn subnormal_temperatures_and_overflowing_scaled_tables_are_refused() {
        let tiny = f64::MIN_POSITIVE / 4.0; // subnormal: 1/ε = inf
        assert!(tiny > 0.0 && (1.0 / tiny).is_infinite());
        let e = EpsilonSoft::new(1, 2, &[0.0, 0.0], tiny).unwrap_err();
        assert!(matches!(e, PolicyError::InvalidArgument { name: "epsilon", .. }), "{e}");
        let e = EpsilonSoft::new(1, 2, &[0.0, 1e300], 1e-10).unwrap_err();
        assert!(matches!(e, PolicyError::InvalidArgument { name: "q", .. }), "{e}");
        let mut pi = EpsilonSoft::new(1, 2, &[0.0, 1e300], 0.5).unwrap();
        let e = pi.set_epsilon(1e-10).unwrap_err();
        assert!(matches!(e, PolicyError::InvalidArgument { name: "epsilon", .. }), "{e}");
        assert_eq!(pi.epsilon(), 0.5);
        let e = pi.set_params(&[0.0, f64::MAX]).unwrap_err();
        assert!(matches!(e, PolicyError::InvalidArgument { name: "theta", .. }), "{e}");
        assert_eq!(pi.params(), &[0.0, 1e300]);
        // What is accepted gives finite probabilities.
        let mut p = [0.0; 2];
        pi.probs(0, &mut p);
        assert!(p.iter().all(|v| v.is_finite()) && p[1] == 1.0);
        assert_eq!(pi.discrete_sizes(), Some((Some(1), 2)));
    }

    #[test]
    fn small_temperature_is_greedy() {
        let pi = EpsilonSoft::new(1, 3, &[0.0, 1.0, 0.5], 1e-3).unwrap();
        let mut p = [0.0; 3];
        pi.probs(0, &mut p);
        assert!(p[1] == 1.0 && p[0] == 0.0 && p[2] < 1e-200 && p[2] > 0.0);
    }
}
