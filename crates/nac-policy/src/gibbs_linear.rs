//! The Gibbs (softmax) policy over linear state–action features.

use crate::error::{check_vec, invalid};
use crate::policy::index_of;
use crate::{Policy, PolicyError, StateActionFeatures};
use rand::RngExt;

/// Gibbs policy over linear features, `π(a|x) = exp(θᵀφ(x,a)) / Σ_b exp(θᵀφ(x,b))`.
///
/// * State: `x` of length `features.state_dim()` (continuous or a discrete index).
/// * Action: `u = [a]`, the action index as an `f64`.
/// * Parameters: θ of length `features.dim()`.
///
/// Score `ψ = φ(x,a) − Σ_b π(b|x) φ(x,b)`; point Fisher
/// `F(θ, x) = Σ_b π(b|x) (φ_b − φ̄)(φ_b − φ̄)ᵀ` with `φ̄ = Σ_b π(b|x) φ_b`.
///
/// **Scratch without allocation.** The policy is immutable on the hot path (it must be
/// `Sync` for parallel trials, so no interior-mutable scratch), and the number of actions is
/// not bounded. Each method therefore recomputes the features per pass instead of storing
/// them: one pass finds `log Σ_b exp(θᵀφ_b)` by a running (online) log-sum-exp, and later
/// passes re-evaluate `φ_b`. The one or two feature vectors needed at a time live in
/// fixed stack arrays of [`GibbsLinear::MAX_FEATURES`] entries, which bounds `features.dim()`
/// (checked at construction). Costs: `score` 2 passes, `all_action_fisher` 3 passes over the
/// actions.
#[derive(Debug, Clone, PartialEq)]
pub struct GibbsLinear<F> {
    features: F,
    theta: Vec<f64>,
}

/// Length of the stack scratch arrays (see [`GibbsLinear::MAX_FEATURES`]).
const SCRATCH: usize = 256;

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl<F: StateActionFeatures> GibbsLinear<F> {
    /// The largest supported `features.dim()` (the size of the stack scratch arrays).
    pub const MAX_FEATURES: usize = SCRATCH;

    /// A policy over `features` with parameters `theta` (length `features.dim()`).
    ///
    /// Errors: no actions, no features or more than [`Self::MAX_FEATURES`]
    /// ([`PolicyError::InvalidArgument`]), wrong length or non-finite `theta`.
    pub fn new(features: F, theta: &[f64]) -> Result<Self, PolicyError> {
        if features.n_actions() == 0 {
            return Err(invalid("features", "has no actions"));
        }
        let d = features.dim();
        if d == 0 || d > Self::MAX_FEATURES {
            return Err(invalid("features", format!("dim = {d} must be in 1..={}", Self::MAX_FEATURES)));
        }
        check_vec("theta", theta, d)?;
        Ok(Self { features, theta: theta.to_vec() })
    }

    /// A policy with θ = 0 (uniform over actions).
    pub fn zeros(features: F) -> Result<Self, PolicyError> {
        let d = features.dim();
        Self::new(features, &vec![0.0; d])
    }

    /// The features.
    pub fn features(&self) -> &F {
        &self.features
    }

    /// Writes `π(·|x)` into `out` (length `n_actions`). Allocation-free.
    ///
    /// Panics if `out.len() != n_actions`.
    pub fn probs(&self, x: &[f64], out: &mut [f64]) {
        assert_eq!(out.len(), self.features.n_actions(), "probs: out has the wrong length");
        let mut buf = [0.0; SCRATCH];
        let phi = &mut buf[..self.theta.len()];
        let lse = self.log_normalizer(x, phi);
        for (b, p) in out.iter_mut().enumerate() {
            self.features.eval(x, b, phi);
            *p = (dot(&self.theta, phi) - lse).exp();
        }
    }

    /// `log Σ_b exp(θᵀφ(x,b))` by a running log-sum-exp; `phi` is scratch of length `dim`.
    #[inline]
    fn log_normalizer(&self, x: &[f64], phi: &mut [f64]) -> f64 {
        let mut m = f64::NEG_INFINITY;
        let mut s = 0.0;
        for b in 0..self.features.n_actions() {
            self.features.eval(x, b, phi);
            let l = dot(&self.theta, phi);
            if l > m {
                s = s * (m - l).exp() + 1.0;
                m = l;
            } else {
                s += (l - m).exp();
            }
        }
        m + s.ln()
    }
}

impl<F: StateActionFeatures> Policy for GibbsLinear<F> {
    fn state_dim(&self) -> usize {
        self.features.state_dim()
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn num_params(&self) -> usize {
        self.theta.len()
    }
    fn params(&self) -> &[f64] {
        &self.theta
    }
    fn set_params(&mut self, theta: &[f64]) -> Result<(), PolicyError> {
        check_vec("theta", theta, self.theta.len())?;
        self.theta.copy_from_slice(theta);
        Ok(())
    }

    /// `(None, n_actions)`: the actions of the features; the state is a general vector.
    fn discrete_sizes(&self) -> Option<(Option<usize>, usize)> {
        Some((None, self.features.n_actions()))
    }

    fn sample<R: rand::Rng + ?Sized>(&self, x: &[f64], rng: &mut R, u: &mut [f64]) {
        debug_assert_eq!(u.len(), 1);
        let mut buf = [0.0; SCRATCH];
        let phi = &mut buf[..self.theta.len()];
        let lse = self.log_normalizer(x, phi);
        let v: f64 = rng.random();
        let mut cum = 0.0;
        let mut last_positive = 0;
        for b in 0..self.features.n_actions() {
            self.features.eval(x, b, phi);
            let p = (dot(&self.theta, phi) - lse).exp();
            if p > 0.0 {
                last_positive = b;
            }
            cum += p;
            if v < cum {
                u[0] = b as f64;
                return;
            }
        }
        u[0] = last_positive as f64;
    }

    fn log_prob(&self, x: &[f64], u: &[f64]) -> f64 {
        debug_assert_eq!(u.len(), 1);
        let a = index_of(u[0], self.features.n_actions());
        let mut buf = [0.0; SCRATCH];
        let phi = &mut buf[..self.theta.len()];
        let lse = self.log_normalizer(x, phi);
        self.features.eval(x, a, phi);
        dot(&self.theta, phi) - lse
    }

    fn score(&self, x: &[f64], u: &[f64], psi: &mut [f64]) {
        debug_assert_eq!(u.len(), 1);
        debug_assert_eq!(psi.len(), self.theta.len());
        let a = index_of(u[0], self.features.n_actions());
        let mut buf = [0.0; SCRATCH];
        let phi = &mut buf[..self.theta.len()];
        let lse = self.log_normalizer(x, phi);
        psi.fill(0.0);
        for b in 0..self.features.n_actions() {
            self.features.eval(x, b, phi);
            let p = (dot(&self.theta, phi) - lse).exp();
            let ind = if b == a { 1.0 } else { 0.0 };
            let c = ind - p;
            for (s, f) in psi.iter_mut().zip(phi.iter()) {
                *s += c * f;
            }
        }
    }

    fn all_action_fisher(&self, x: &[f64], out: &mut [f64]) {
        let d = self.theta.len();
        debug_assert_eq!(out.len(), d * d);
        let mut buf = [0.0; SCRATCH];
        let mut mean_buf = [0.0; SCRATCH];
        let phi = &mut buf[..d];
        let mean = &mut mean_buf[..d];
        let lse = self.log_normalizer(x, phi);
        for b in 0..self.features.n_actions() {
            self.features.eval(x, b, phi);
            let p = (dot(&self.theta, phi) - lse).exp();
            for (m, f) in mean.iter_mut().zip(phi.iter()) {
                *m += p * f;
            }
        }
        // Centered form: symmetric positive semidefinite by construction.
        out.fill(0.0);
        for b in 0..self.features.n_actions() {
            self.features.eval(x, b, phi);
            let p = (dot(&self.theta, phi) - lse).exp();
            for (f, m) in phi.iter_mut().zip(mean.iter()) {
                *f -= m;
            }
            for k in 0..d {
                let pk = p * phi[k];
                if pk != 0.0 {
                    for (o, f) in out[k * d..(k + 1) * d].iter_mut().zip(phi.iter()) {
                        *o += pk * f;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::*;
    use crate::{GaussianRbfBasis, GibbsTabular, OneHotActionFeatures, OneHotBasis, QuadraticBasis};
    use proptest::prelude::*;

    type Rbf = OneHotActionFeatures<GaussianRbfBasis>;

    /// A Gibbs policy on a 2-D continuous state with RBF features per action, and a state.
    fn policy() -> impl Strategy<Value = (GibbsLinear<Rbf>, Vec<f64>)> {
        (1usize..5, any::<bool>()).prop_flat_map(|(na, normalized)| {
            let basis = GaussianRbfBasis::grid(&[-1.0, -1.0], &[1.0, 1.0], &[2, 2], normalized).unwrap();
            let f = OneHotActionFeatures::new(basis, na).unwrap();
            let d = f.dim();
            (proptest::collection::vec(-3.0f64..3.0, d), proptest::collection::vec(-1.5f64..1.5, 2))
                .prop_map(move |(theta, x)| (GibbsLinear::new(f.clone(), &theta).unwrap(), x))
        })
    }

    proptest! {
        #[test]
        fn score_matches_finite_difference((pi, x) in policy()) {
            for a in 0..pi.features().n_actions() {
                check_score_fd(&pi, &x, &[a as f64], 1e-6);
            }
        }

        #[test]
        fn score_has_mean_zero_exactly((pi, x) in policy()) {
            check_discrete_mean_zero(&pi, &x, pi.features().n_actions(), 1e-12);
        }

        #[test]
        fn fisher_is_expected_outer_product_and_negative_hessian((pi, x) in policy()) {
            check_discrete_fisher(&pi, &x, pi.features().n_actions(), 1e-12, 1e-6);
        }

        #[test]
        fn sampling_matches_probs((pi, x) in policy(), seed in any::<u64>()) {
            let mut p = vec![0.0; pi.features().n_actions()];
            pi.probs(&x, &mut p);
            prop_assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            check_discrete_sampling(&pi, &x, &p, seed);
        }

        /// With one-hot state features the linear Gibbs policy is the tabular one (θ stored
        /// action-major instead of state-major).
        #[test]
        fn one_hot_features_give_the_tabular_policy(
            ns in 1usize..4, na in 1usize..4,
            t in proptest::collection::vec(-3.0f64..3.0, 16),
        ) {
            let tab: Vec<f64> = t[..ns * na].to_vec();
            let g = GibbsTabular::new(ns, na, &tab).unwrap();
            let mut lin_theta = vec![0.0; ns * na];
            for s in 0..ns {
                for a in 0..na {
                    lin_theta[a * ns + s] = tab[s * na + a];
                }
            }
            let f = OneHotActionFeatures::new(OneHotBasis::new(ns).unwrap(), na).unwrap();
            let l = GibbsLinear::new(f, &lin_theta).unwrap();
            let p = ns * na;
            let (mut psi_g, mut psi_l) = (vec![0.0; p], vec![0.0; p]);
            let (mut f_g, mut f_l) = (vec![0.0; p * p], vec![0.0; p * p]);
            for s in 0..ns {
                let x = [s as f64];
                g.all_action_fisher(&x, &mut f_g);
                l.all_action_fisher(&x, &mut f_l);
                for a in 0..na {
                    let u = [a as f64];
                    assert_close(l.log_prob(&x, &u), g.log_prob(&x, &u), 1e-12, "log_prob");
                    g.score(&x, &u, &mut psi_g);
                    l.score(&x, &u, &mut psi_l);
                    for s2 in 0..ns {
                        for b in 0..na {
                            assert_close(psi_l[b * ns + s2], psi_g[s2 * na + b], 1e-12, "score");
                            for s3 in 0..ns {
                                for c in 0..na {
                                    assert_close(
                                        f_l[(b * ns + s2) * p + c * ns + s3],
                                        f_g[(s2 * na + b) * p + s3 * na + c],
                                        1e-12,
                                        "fisher",
                                    );
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn stable_for_huge_logits() {
        let f = OneHotActionFeatures::new(QuadraticBasis::new(1, 1.0).unwrap(), 2).unwrap();
        // logits 1000·x² + 0 vs −1000·x²: at x = 1 action 0 has all the mass
        let pi = GibbsLinear::new(f, &[1000.0, 0.0, -1000.0, 0.0]).unwrap();
        let mut p = [0.0; 2];
        pi.probs(&[1.0], &mut p);
        assert_eq!(p, [1.0, 0.0]);
        assert_eq!(pi.log_prob(&[1.0], &[0.0]), 0.0);
        assert!((pi.log_prob(&[1.0], &[1.0]) + 2000.0).abs() < 1e-9);
        let mut psi = [0.0; 4];
        pi.score(&[1.0], &[1.0], &mut psi);
        assert_eq!(psi, [-1.0, -1.0, 1.0, 1.0]);
    }

    #[test]
    fn invalid_parameters_give_typed_errors() {
        let f = OneHotActionFeatures::new(QuadraticBasis::new(2, 1.0).unwrap(), 2).unwrap();
        assert_eq!(
            GibbsLinear::new(f.clone(), &[0.0; 7]),
            Err(PolicyError::WrongLength { what: "theta", expected: 8, found: 7 })
        );
        let mut pi = GibbsLinear::zeros(f.clone()).unwrap();
        assert_eq!(pi.state_dim(), 2);
        let mut bad = [0.0; 8];
        bad[5] = f64::NAN;
        assert_eq!(pi.set_params(&bad), Err(PolicyError::NonFinite { what: "theta", index: 5 }));
        assert_eq!(pi.params(), &[0.0; 8]);
        let big = OneHotActionFeatures::new(QuadraticBasis::new(10, 1.0).unwrap(), 5).unwrap();
        assert!(matches!(
            GibbsLinear::zeros(big),
            Err(PolicyError::InvalidArgument { name: "features", .. })
        ));
    }
}
