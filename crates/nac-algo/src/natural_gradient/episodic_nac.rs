//! Episodic Natural Actor-Critic (Peters & Schaal, *Natural Actor-Critic*, Neurocomputing 71,
//! 2008, "NC-2008", Table 2).
//!
//! # The regression
//!
//! Per rollout `e`, with the reward weight `ω_t` of the [`Horizon`] (`γ^t` for
//! [`Horizon::Fixed`], 1 for [`Horizon::Geometric`]):
//!
//! ```text
//! φ_e = [Σ_t ω_t ψ(x_t, u_t); 1],    R_e = Σ_t ω_t r_t,
//! [w; J] = argmin Σ_e (φ_eᵀ[w; J] − R_e)²          (kernel least squares, nac_linalg::lstsq)
//! ```
//!
//! Summing the advantage form of the Bellman equation along a rollout gives
//! `Σ_t γ^t A(x_t,u_t) = −V(x₀) + Σ_t γ^t r_t + γ^H V(x_H)` (NC-2008's Eq. 11 prints both `V`
//! terms with flipped signs), and the compatible approximation `A ≈ ψᵀw` (Eq. 5) turns it into
//! the linear model above, with `J` absorbing `E[V(x₀)]`.
//!
//! # What `w` estimates, and its scale
//!
//! `w` estimates the natural gradient **`w = F⁻¹∇J_norm` itself, with no factor `1 − γ`**,
//! `F` the all-action matrix of Eq. 6 over the normalized `d^π` (the oracle's
//! `natural_gradient`): the regression fits the advantage's compatible representation, which
//! does not depend on how `J` is normalized.
//!
//! - [`Horizon::Geometric`] (rollouts stop with probability `1 − γ` per step, unweighted
//!   sums): by Endnote 1, `E[s sᵀ] = F/(1 − γ)` for the summed score `s = Σ_{t<T} ψ_t`, and by
//!   the likelihood-ratio identity `E[s R] = ∇J = ∇J_norm/(1 − γ)`; with `E[s] = 0` the
//!   constant regressor does not change the population solution, so
//!   `w = (F/(1−γ))⁻¹ ∇J_norm/(1−γ) = F⁻¹∇J_norm` **exactly** (for any policy), and the
//!   `J` coefficient estimates the unnormalized `J`.
//! - [`Horizon::Fixed`]`(H)` (NC-2008's discounted sums): the cross terms of `E[φφᵀ]` vanish
//!   as well, but the weights are `γ^{2t}`: `E[φφᵀ] = Σ_t γ^{2t} E[F(x_t)]` and
//!   `E[φR] = Σ_t γ^{2t} E[ψ_t A(x_t,u_t)] + O(γ^H)`. The population `w` is therefore the
//!   best compatible fit of `A` under the `γ²`-discounted state distribution instead of `d^π`.
//!   It equals `F⁻¹∇J_norm` whenever the compatible features represent the advantage up to a
//!   residual orthogonal to `ψ` at every state — which holds for every LQR with a
//!   linear-Gaussian policy (the residual `Σ_{i≠j} ε_iε_j (H_uu)_ij` has zero correlation with
//!   `ψ` under `π(·|x)`) — up to the truncation bias `O(γ^H)`. On other problems the two
//!   weightings differ; prefer the geometric horizon when the exact natural gradient matters.
//!
//! With deterministic transitions and a fixed start the LQR residual vanishes and
//! `dim θ + 1` rollouts give `w` to rounding; noise in the start state and the transitions
//! adds zero-mean residuals uncorrelated with `φ`, so the estimate converges like `1/√N`.
//!
//! # Baseline
//!
//! The constant regressor is NC-2008's variance-optimal baseline (Table 2's closed form
//! `b = Q(R̄ − ψ̄ᵀF⁻¹g)` is the block solution of the same least squares):
//! [`EpisodicNacCriticConfig::baseline`] `= true` (the default). Without it, the regression runs
//! through the origin (`b = 0`): consistent for the same `w` (the summed scores have mean
//! zero) but with the whole return as residual, hence far noisier.

use crate::error::AlgoError;
use crate::reinforce::{Horizon, RolloutBatch, ascend, check_rollouts_per_update};
use crate::step_rule::StepRule;
use nac_env::Environment;
use nac_linalg::{Matrix, add_outer, inverse, lstsq, norm2, quadratic_form};
use nac_policy::Policy;
use rand::Rng;

/// Hyperparameters of an [`EpisodicNacCritic`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct EpisodicNacCriticConfig {
    /// Rollout length and weighting (module docs for what each implies for `w`).
    pub horizon: Horizon,
    /// `true`: regress on `[Σ ω_t ψ_t; 1]` (NC-2008 Table 2, the variance-optimal baseline);
    /// `false`: on `Σ ω_t ψ_t` alone (`b = 0`).
    pub baseline: bool,
}

/// One episodic-NAC estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodicNacEstimate {
    /// The natural gradient estimate `w ≈ F⁻¹∇J_norm` (module docs), in the policy's layout.
    pub w: Vec<f64>,
    /// The regression's `J` (the baseline: unnormalized return); `None` without the constant.
    pub j: Option<f64>,
    /// Standard errors of `w` from the regression, `√(s²(XᵀX)⁻¹)_kk` with
    /// `s² = RSS/(N − p)` (homoscedastic least-squares errors; `p` = number of regressors).
    pub w_std_err: Vec<f64>,
    /// The 2-norm condition number of the design matrix.
    pub condition: f64,
    /// `⟨R⟩` over the rollouts.
    pub mean_return: f64,
    /// Number of rollouts.
    pub n_rollouts: usize,
    /// Total environment steps.
    pub steps: usize,
    /// Geometric rollouts cut by `max_steps`.
    pub capped_rollouts: usize,
    /// `wᵀF̂w`, `F̂` the mean of `ψψᵀ` over every step of the batch (the mean squared
    /// compatible advantage `(ψᵀw)²`): what the KL-bounded [`StepRule`] divides by; NaN when
    /// the critic's estimate is off ([`EpisodicNacCritic::set_fisher_estimate`]).
    pub w_fisher_w: f64,
}

/// The episodic NAC critic: rollouts, then one least-squares solve (NC-2008 Table 2).
///
/// ```
/// use nac_algo::episodic_nac::{EpisodicNacCriticConfig, EpisodicNacCritic};
/// use nac_algo::reinforce::Horizon;
/// use nac_env::{Lqr, LqrParams};
/// use nac_linalg::Matrix;
/// use nac_policy::{LinearGaussian, SigmaParam};
/// use rand_pcg::Pcg64;
/// let one = |v: f64| Matrix::from_diag(&[v]);
/// // deterministic transitions, fixed start: the regression is exact after dim θ + 1 rollouts
/// let mut p = LqrParams::new(one(1.0), one(1.0), one(0.5), one(0.05), 0.95);
/// p.mu0 = Some(vec![0.3]);
/// let lqr = Lqr::new(p).unwrap();
/// let pi = LinearGaussian::new(1, 1, &[-0.5], &[0.3], SigmaParam::Direct).unwrap();
/// let cfg = EpisodicNacCriticConfig { horizon: Horizon::Fixed(600), baseline: true };
/// let mut critic = EpisodicNacCritic::new(cfg, &lqr, &pi).unwrap();
/// let est = critic.estimate(&lqr, &pi, 10, &mut Pcg64::new(3, 0)).unwrap();
/// let w = lqr.evaluate(&one(-0.5), &[0.3]).unwrap().natural_gradient().unwrap();
/// assert!((est.w[0] - w[0]).abs() < 1e-8 && (est.w[1] - w[1]).abs() < 1e-8);
/// ```
#[derive(Debug, Clone)]
pub struct EpisodicNacCritic {
    config: EpisodicNacCriticConfig,
    batch: RolloutBatch,
    phi: Vec<f64>,
    /// The design matrix's storage, row-major `N × p`, reused across calls.
    design: Vec<f64>,
    returns: Vec<f64>,
    /// `Σ ψψᵀ` over the batch's steps, row-major `dim θ × dim θ` (empty when off).
    fisher_sum: Vec<f64>,
}

impl EpisodicNacCritic {
    /// A critic for `policy` on `env`; validates the horizon and the dimensions.
    pub fn new<E, P>(config: EpisodicNacCriticConfig, env: &E, policy: &P) -> Result<Self, AlgoError>
    where
        E: Environment + ?Sized,
        P: Policy + ?Sized,
    {
        let batch = RolloutBatch::new(config.horizon, env, policy)?;
        let d = batch.num_params();
        Ok(Self {
            config,
            batch,
            phi: vec![0.0; d],
            design: Vec::new(),
            returns: Vec::new(),
            fisher_sum: vec![0.0; d * d],
        })
    }

    /// Whether [`estimate`](Self::estimate) computes [`EpisodicNacEstimate::w_fisher_w`]
    /// (on by default; `O(dim θ²)` per step). [`EpisodicNac`] turns it off unless its step
    /// rule needs it ([`StepRule::needs_fisher`]).
    pub fn set_fisher_estimate(&mut self, on: bool) {
        let d = self.batch.num_params();
        self.fisher_sum = if on { vec![0.0; d * d] } else { Vec::new() };
    }

    /// The config.
    pub fn config(&self) -> &EpisodicNacCriticConfig {
        &self.config
    }

    /// Number of regressors `p = dim θ + 1` (with the baseline) or `dim θ`.
    pub fn num_regressors(&self) -> usize {
        self.batch.num_params() + usize::from(self.config.baseline)
    }

    /// The least number of rollouts that can determine `[w; J]`: `p + 1` (one more than the
    /// regressors, so that the standard errors exist).
    pub fn min_rollouts(&self) -> usize {
        self.num_regressors() + 1
    }

    /// Runs `n_rollouts` rollouts and solves the least squares for `[w; J]`.
    ///
    /// Errors: `n_rollouts < min_rollouts()` ([`AlgoError::InvalidHyperparameter`]); a rank
    /// deficient or too ill-conditioned design ([`AlgoError::Critic`] with the kernel's
    /// `Singular` / `IllConditioned`, e.g. a score entry that vanishes on every rollout);
    /// dimension mismatches; non-finite rewards or scores.
    pub fn estimate<E, P, R>(
        &mut self,
        env: &E,
        policy: &P,
        n_rollouts: usize,
        rng: &mut R,
    ) -> Result<EpisodicNacEstimate, AlgoError>
    where
        E: Environment + ?Sized,
        P: Policy + ?Sized,
        R: Rng + ?Sized,
    {
        let p = self.num_regressors();
        if n_rollouts < self.min_rollouts() {
            return Err(AlgoError::InvalidHyperparameter {
                name: "n_rollouts",
                reason: format!(
                    "episodic NAC needs at least dim theta + {} = {} rollouts, got {n_rollouts:?}",
                    self.min_rollouts() - self.batch.num_params(),
                    self.min_rollouts()
                ),
            });
        }
        self.batch.begin(env, policy)?;
        let mut design = std::mem::take(&mut self.design);
        design.clear();
        self.returns.clear();
        self.fisher_sum.fill(0.0);
        for _ in 0..n_rollouts {
            self.phi.fill(0.0);
            let phi = &mut self.phi;
            let fisher = &mut self.fisher_sum;
            let (ret, _) = self.batch.rollout(env, policy, rng, |_, w, psi, _| {
                phi.iter_mut().zip(psi).for_each(|(a, p)| *a += w * p);
                // a no-op on the empty buffer when the estimate is off
                add_outer(fisher, psi);
            })?;
            design.extend_from_slice(&self.phi);
            if self.config.baseline {
                design.push(1.0);
            }
            self.returns.push(ret);
        }
        let x = Matrix::from_row_major(n_rollouts, p, design).map_err(AlgoError::Critic)?;
        let sol = lstsq(&x, &self.returns);
        let result = sol.and_then(|sol| {
            // s² (XᵀX)⁻¹ for the standard errors
            let xtx = x.transpose().matmul(&x)?;
            let inv = inverse(&xtx)?;
            Ok((sol, inv))
        });
        self.design = x.into_vec();
        let (sol, inv) = result?;
        let dof = (n_rollouts - p) as f64;
        let s2 = sol.residual_norm * sol.residual_norm / dof;
        let w_std_err: Vec<f64> =
            (0..self.batch.num_params()).map(|k| (s2 * inv.get(k, k)).max(0.0).sqrt()).collect();
        let mut w = sol.x;
        let j = if self.config.baseline { w.pop() } else { None };
        let mean_return = self.returns.iter().sum::<f64>() / n_rollouts as f64;
        let w_fisher_w = if self.fisher_sum.is_empty() {
            f64::NAN
        } else {
            quadratic_form(&self.fisher_sum, &w) / self.batch.steps.max(1) as f64
        };
        Ok(EpisodicNacEstimate {
            w,
            j,
            w_std_err,
            condition: sol.condition,
            mean_return,
            n_rollouts,
            steps: self.batch.steps,
            capped_rollouts: self.batch.capped,
            w_fisher_w,
        })
    }
}

/// The default number of rollouts per update, as a multiple of the least number
/// ([`EpisodicNacCritic::min_rollouts`]): with twice the least number, the regression's `w`
/// on a scalar LQR with random starts was noise-dominated (`‖w‖` up to 6·10⁴ against an
/// exact 1) and the gain walked off into instability; ten times keeps it near `K*`.
pub const DEFAULT_ROLLOUTS_PER_REGRESSOR: usize = 10;

/// Hyperparameters of an [`EpisodicNac`] learner, checked by [`EpisodicNac::new`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodicNacParams {
    /// The critic.
    pub critic: EpisodicNacCriticConfig,
    /// How `w` becomes the actor step `θ ← θ + αw` (Eq. 7).
    pub step: StepRule,
    /// Rollouts per update (at least [`EpisodicNacCritic::min_rollouts`]); `None`:
    /// [`DEFAULT_ROLLOUTS_PER_REGRESSOR`] times that minimum, `10(dim θ + 2)` with the
    /// baseline.
    pub rollouts_per_update: Option<usize>,
}

impl Default for EpisodicNacParams {
    /// Geometric rollouts capped at 10⁴ steps (for which `w` is exactly `F⁻¹∇J_norm`, module
    /// docs), the baseline, the KL-bounded step of [`StepRule::default`], and
    /// `10(dim θ + 2)` rollouts per update.
    fn default() -> Self {
        Self {
            critic: EpisodicNacCriticConfig {
                horizon: Horizon::Geometric { max_steps: 10_000 },
                baseline: true,
            },
            step: StepRule::default(),
            rollouts_per_update: None,
        }
    }
}

/// What one episodic NAC update did.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodicNacUpdate {
    /// Updates so far, this one included.
    pub update: usize,
    /// The critic's estimate the step used.
    pub estimate: EpisodicNacEstimate,
    /// `‖w‖`.
    pub w_norm: f64,
    /// The step size `α` used.
    pub alpha: f64,
    /// Whether the projection into the admissible set changed the step.
    pub projected: bool,
}

impl crate::learner::UpdateReport for EpisodicNacUpdate {
    /// `α‖w‖`.
    fn step_norm(&self) -> Option<f64> {
        Some(self.alpha * self.w_norm)
    }
    /// The regression's `J` coefficient (with the baseline), else the batch's mean return.
    fn estimated_j(&self) -> Option<f64> {
        self.estimate.j.or(Some(self.estimate.mean_return))
    }
    fn projected(&self) -> bool {
        self.projected
    }
}

/// Episodic NAC: per update, a batch of rollouts, the critic's `w`, and `θ ← Π(θ + αw)`
/// (NC-2008 Table 2; `Π` the policy's projection). A [`Learner`](crate::Learner): one
/// update per batch.
#[derive(Debug, Clone)]
pub struct EpisodicNac<P: Policy> {
    policy: P,
    critic: EpisodicNacCritic,
    params: EpisodicNacParams,
    rollouts_per_update: usize,
    updates: usize,
    steps: usize,
    theta: Vec<f64>,
}

impl<P: Policy> EpisodicNac<P> {
    /// Validates the step rule, the critic and `rollouts_per_update ≥ dim θ + 2` (with the
    /// baseline; `dim θ + 1` without).
    pub fn new<E: Environment + ?Sized>(
        params: EpisodicNacParams,
        env: &E,
        policy: P,
    ) -> Result<Self, AlgoError> {
        params.step.validate()?;
        let mut critic = EpisodicNacCritic::new(params.critic, env, &policy)?;
        critic.set_fisher_estimate(params.step.needs_fisher());
        let rollouts_per_update =
            params.rollouts_per_update.unwrap_or(DEFAULT_ROLLOUTS_PER_REGRESSOR * critic.min_rollouts());
        check_rollouts_per_update(rollouts_per_update, critic.min_rollouts())?;
        let theta = vec![0.0; policy.num_params()];
        Ok(Self { policy, critic, params, rollouts_per_update, updates: 0, steps: 0, theta })
    }

    /// The current policy.
    pub fn policy(&self) -> &P {
        &self.policy
    }

    /// The hyperparameters.
    pub fn params(&self) -> &EpisodicNacParams {
        &self.params
    }

    /// Rollouts per update (the given number or the default's).
    pub fn rollouts_per_update(&self) -> usize {
        self.rollouts_per_update
    }

    /// Updates so far.
    pub fn updates(&self) -> usize {
        self.updates
    }

    /// Environment steps so far (over every rollout of every update).
    pub fn steps(&self) -> usize {
        self.steps
    }
}

impl<E: Environment + ?Sized, P: Policy> crate::learner::Learner<E> for EpisodicNac<P> {
    type Policy = P;
    type Update = EpisodicNacUpdate;

    /// One update from `rollouts_per_update` fresh rollouts (the step allowance is not
    /// checked mid-batch, so the last batch may overrun the budget by less than a batch).
    ///
    /// Errors: an update whose batch is expected to exceed the whole step budget is refused
    /// before it starts ([`AlgoError::InvalidHyperparameter`] naming `rollouts_per_update`:
    /// e.g. the default geometric rollouts at `γ = 1` run to their cap of 10⁴ steps each);
    /// those of [`EpisodicNacCritic::estimate`] and of the policy's `set_params` (the policy
    /// is then unchanged).
    fn next_update<R: Rng + ?Sized>(
        &mut self,
        env: &E,
        rng: &mut R,
        max_steps: usize,
    ) -> Result<crate::learner::Iteration<EpisodicNacUpdate>, AlgoError> {
        // The rollouts (`RolloutBatch`) and the actor step (`ascend`) are the ones of
        // `PolicyGradientAscent`: the same algorithm step, one implementation. What stays
        // apart differs in meaning: the direction is the regression's natural gradient `w`
        // (not a likelihood-ratio estimate of `∇J`), and its step size comes from the step
        // rule on `wᵀF̂w` (not a fixed `α(1 − γ)`).
        let horizon = self.params.critic.horizon;
        crate::reinforce::check_batch_fits(
            horizon,
            env.discount(),
            self.rollouts_per_update,
            self.steps,
            max_steps,
        )?;
        let estimate = self.critic.estimate(env, &self.policy, self.rollouts_per_update, rng)?;
        let alpha = self.params.step.alpha(estimate.w_fisher_w);
        let projected = ascend(&mut self.policy, &mut self.theta, alpha, &estimate.w)?;
        self.updates += 1;
        self.steps += estimate.steps;
        let w_norm = norm2(&estimate.w);
        Ok(crate::learner::Iteration::updated(EpisodicNacUpdate {
            update: self.updates,
            estimate,
            w_norm,
            alpha,
            projected,
        }))
    }

    fn progress(&self) -> crate::learner::Progress {
        crate::learner::Progress { steps: self.steps, updates: self.updates }
    }

    fn policy(&self) -> &P {
        &self.policy
    }

    fn final_radius(&self, env: &E) -> Option<f64> {
        crate::learner::radius_of(env, &self.policy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nac_env::{Lqr, LqrParams};
    use nac_linalg::LinalgError;
    use nac_policy::{LinearGaussian, SigmaParam};
    use rand_pcg::Pcg64;

    fn one(v: f64) -> Matrix {
        Matrix::from_diag(&[v])
    }

    /// 2 states, 1 input, transition noise `W = 1e-4 I`, random start `S0 = 1e-4 I`, γ = 0.9.
    fn noisy_lqr() -> Lqr {
        let a = Matrix::from_rows(&[vec![1.0, 0.1], vec![0.0, 0.9]]).unwrap();
        let b = Matrix::from_rows(&[vec![0.0], vec![0.2]]).unwrap();
        let mut p = LqrParams::new(a, b, Matrix::identity(2), one(0.1), 0.9);
        p.w = Some(Matrix::from_diag(&[1e-4, 1e-4]));
        p.mu0 = Some(vec![0.5, -0.2]);
        p.s0 = Some(Matrix::from_diag(&[1e-4, 1e-4]));
        Lqr::new(p).unwrap()
    }

    /// 2 states, 2 inputs with a coupled action cost (the compatible features miss the
    /// `ε₁ε₂` term of the advantage).
    fn two_input_lqr() -> Lqr {
        let a = Matrix::from_rows(&[vec![0.9, 0.2], vec![-0.1, 0.8]]).unwrap();
        let b = Matrix::from_rows(&[vec![1.0, 0.3], vec![0.2, 0.7]]).unwrap();
        let r = Matrix::from_rows(&[vec![0.2, 0.1], vec![0.1, 0.3]]).unwrap();
        let mut p = LqrParams::new(a, b, Matrix::identity(2), r, 0.9);
        p.w = Some(Matrix::from_diag(&[1e-4, 1e-4]));
        p.mu0 = Some(vec![0.5, -0.5]);
        p.s0 = Some(Matrix::from_diag(&[1e-4, 1e-4]));
        Lqr::new(p).unwrap()
    }

    fn oracle_w(lqr: &Lqr, pi: &LinearGaussian) -> Vec<f64> {
        let (n, m) = (lqr.n(), lqr.m());
        let k = Matrix::from_row_major(m, n, pi.gain().to_vec()).unwrap();
        let mut s = vec![0.0; m];
        pi.sigmas(&mut s);
        let d: Vec<f64> = (0..m).map(|i| pi.dsigma_dparam(i)).collect();
        lqr.evaluate(&k, &s).unwrap().natural_gradient_in_param(&d).unwrap()
    }

    fn rel_err(a: &[f64], b: &[f64]) -> f64 {
        let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
        norm2(&d) / norm2(b)
    }

    /// The estimate converges to the oracle's natural gradient `F⁻¹∇J_norm` (scale 1, no
    /// factor 1 − γ) on a noisy LQR, for both horizons: each component within 4 regression
    /// standard errors, the relative error below a bound `4‖SE‖/‖w‖` that shrinks like
    /// `1/√N`, and below 5% for the largest N.
    /// A policy with θ of the construction's length but other state/action dimensions is
    /// refused by `estimate` (as by the REINFORCE/GPOMDP estimator), not rolled out.
    #[test]
    fn estimate_checks_the_policy_dimensions() {
        let lqr = noisy_lqr();
        let pi = LinearGaussian::new(2, 1, &[-0.5, -0.5], &[0.3], SigmaParam::Direct).unwrap();
        let cfg = EpisodicNacCriticConfig { horizon: Horizon::Fixed(20), baseline: true };
        let mut critic = EpisodicNacCritic::new(cfg, &lqr, &pi).unwrap();
        let other = nac_policy::GibbsTabular::uniform(1, 3).unwrap(); // also 3 parameters
        assert_eq!(other.num_params(), pi.num_params());
        let e = critic.estimate(&lqr, &other, 10, &mut Pcg64::new(1, 1)).unwrap_err();
        assert_eq!(e, AlgoError::DimensionMismatch { what: "policy state dimension", expected: 2, found: 1 });
        // on a discrete environment: the policy's actions and states must be the MDP's
        let mdp = nac_env::DiscreteMdp::two_state(0.9).unwrap();
        let wide = nac_policy::GibbsTabular::uniform(2, 3).unwrap();
        let e = EpisodicNacCritic::new(cfg, &mdp, &wide).unwrap_err();
        assert_eq!(
            e,
            AlgoError::DimensionMismatch {
                what: "policy actions vs environment actions |A|",
                expected: 2,
                found: 3
            }
        );
        let fits = nac_policy::GibbsTabular::uniform(2, 2).unwrap();
        let mut critic = EpisodicNacCritic::new(cfg, &mdp, &fits).unwrap();
        let small = nac_policy::GibbsTabular::uniform(1, 4).unwrap(); // 4 parameters as well
        let e = critic.estimate(&mdp, &small, 10, &mut Pcg64::new(1, 1)).unwrap_err();
        assert_eq!(
            e,
            AlgoError::DimensionMismatch {
                what: "policy actions vs environment actions |A|",
                expected: 2,
                found: 4
            }
        );
    }

    #[test]
    fn w_converges_to_the_natural_gradient() {
        let lqr = noisy_lqr();
        let pi = LinearGaussian::new(2, 1, &[-1.0, -1.5], &[0.5], SigmaParam::nc2008()).unwrap();
        let want = oracle_w(&lqr, &pi);
        let cases = [
            (Horizon::Fixed(250), [200usize, 2_000, 20_000]),
            // the random length makes the returns noisier: 10x more rollouts (≈10 steps each)
            (Horizon::Geometric { max_steps: 5000 }, [2_000, 20_000, 200_000]),
        ];
        for (hi, (horizon, ns)) in cases.into_iter().enumerate() {
            let mut critic =
                EpisodicNacCritic::new(EpisodicNacCriticConfig { horizon, baseline: true }, &lqr, &pi)
                    .unwrap();
            let mut bounds = Vec::new();
            for (ni, n) in ns.into_iter().enumerate() {
                let mut rng = Pcg64::new(40 + hi as u128, ni as u128);
                let est = critic.estimate(&lqr, &pi, n, &mut rng).unwrap();
                for k in 0..want.len() {
                    let z = (est.w[k] - want[k]) / est.w_std_err[k];
                    assert!(
                        z.abs() < 4.0,
                        "{horizon:?} N={n} k={k}: {} vs {} (z = {z:.2})",
                        est.w[k],
                        want[k]
                    );
                }
                let err = rel_err(&est.w, &want);
                let bound = 4.0 * norm2(&est.w_std_err) / norm2(&want);
                assert!(err < bound, "{horizon:?} N={n}: relative error {err} above {bound}");
                bounds.push(bound);
                if ni == 2 {
                    assert!(err < 0.05, "{horizon:?} N={n}: relative error {err}");
                }
            }
            // the bound itself shrinks like 1/√N (factor √10 ≈ 3.2 per step, allow 2.5)
            assert!(bounds[1] < bounds[0] / 2.5 && bounds[2] < bounds[1] / 2.5, "{horizon:?}: {bounds:?}");
        }
    }

    /// Deterministic transitions and a fixed start: exact after `dim θ + 2` rollouts
    /// (with the baseline), both σ parameterizations.
    #[test]
    fn exact_when_the_residual_vanishes() {
        let a = Matrix::from_rows(&[vec![1.0, 0.1], vec![0.0, 0.9]]).unwrap();
        let b = Matrix::from_rows(&[vec![0.0], vec![0.2]]).unwrap();
        let mut p = LqrParams::new(a, b, Matrix::identity(2), one(0.1), 0.9);
        p.mu0 = Some(vec![0.5, -0.2]);
        let lqr = Lqr::new(p).unwrap();
        for param in [SigmaParam::Direct, SigmaParam::nc2008()] {
            let pi = LinearGaussian::new(2, 1, &[-1.0, -1.5], &[0.4], param).unwrap();
            let want = oracle_w(&lqr, &pi);
            let cfg = EpisodicNacCriticConfig { horizon: Horizon::Fixed(400), baseline: true };
            let mut critic = EpisodicNacCritic::new(cfg, &lqr, &pi).unwrap();
            let est = critic.estimate(&lqr, &pi, critic.min_rollouts(), &mut Pcg64::new(5, 5)).unwrap();
            assert!(rel_err(&est.w, &want) < 1e-8, "{param:?}: {:?} vs {want:?}", est.w);
            let j = lqr
                .expected_return(&Matrix::from_row_major(1, 2, vec![-1.0, -1.5]).unwrap(), &[0.4])
                .unwrap();
            assert!((est.j.unwrap() - j).abs() < 1e-8 * j.abs());
        }
    }

    /// Two inputs: the geometric form is exact in population, and so is the discounted form
    /// on an LQR (the missed ε₁ε₂ term is orthogonal to ψ at every state).
    #[test]
    fn two_inputs_converge_too() {
        let lqr = two_input_lqr();
        let pi = LinearGaussian::new(2, 2, &[-0.5, -0.1, 0.0, -0.5], &[0.3, 0.4], SigmaParam::Log).unwrap();
        let want = oracle_w(&lqr, &pi);
        for (horizon, n) in [(Horizon::Fixed(250), 20_000), (Horizon::Geometric { max_steps: 5000 }, 200_000)]
        {
            let mut critic =
                EpisodicNacCritic::new(EpisodicNacCriticConfig { horizon, baseline: true }, &lqr, &pi)
                    .unwrap();
            let est = critic.estimate(&lqr, &pi, n, &mut Pcg64::new(6, 0)).unwrap();
            for k in 0..want.len() {
                let z = (est.w[k] - want[k]) / est.w_std_err[k];
                assert!(z.abs() < 4.0, "{horizon:?} k={k}: {} vs {} (z = {z:.2})", est.w[k], want[k]);
            }
            let err = rel_err(&est.w, &want);
            assert!(err < 4.0 * norm2(&est.w_std_err) / norm2(&want), "{horizon:?}: {:?} vs {want:?}", est.w);
            assert!(err < 0.05, "{horizon:?}: {:?} vs {want:?} ({err})", est.w);
        }
    }

    /// The constant regressor (NC-2008's optimal baseline) equals Table 2's closed form and
    /// reduces the error against the regression through the origin.
    #[test]
    fn baseline_is_table2_and_reduces_variance() {
        let lqr = noisy_lqr();
        let pi = LinearGaussian::new(2, 1, &[-1.0, -1.5], &[0.5], SigmaParam::Direct).unwrap();
        let want = oracle_w(&lqr, &pi);
        let horizon = Horizon::Fixed(250);
        let n = 200;
        let (mut se_with, mut se_without, mut err_with, mut err_without) = (0.0, 0.0, 0.0, 0.0);
        for rep in 0..20u128 {
            let mut with =
                EpisodicNacCritic::new(EpisodicNacCriticConfig { horizon, baseline: true }, &lqr, &pi)
                    .unwrap();
            let mut without =
                EpisodicNacCritic::new(EpisodicNacCriticConfig { horizon, baseline: false }, &lqr, &pi)
                    .unwrap();
            let a = with.estimate(&lqr, &pi, n, &mut Pcg64::new(11, rep)).unwrap();
            let b = without.estimate(&lqr, &pi, n, &mut Pcg64::new(11, rep)).unwrap();
            assert!(b.j.is_none());
            se_with += norm2(&a.w_std_err);
            se_without += norm2(&b.w_std_err);
            err_with += rel_err(&a.w, &want).powi(2);
            err_without += rel_err(&b.w, &want).powi(2);
            if rep == 0 {
                // Table 2: F = ΦᵀΦ, g = ΦᵀR, ψ̄ = Φᵀ1, R̄ = Σ R, Q = N⁻¹(1 + ψ̄ᵀ(NF − ψ̄ψ̄ᵀ)⁻¹ψ̄),
                // b = Q(R̄ − ψ̄ᵀF⁻¹g), w = F⁻¹(g − ψ̄b), from the same rollouts (same seed)
                let phi = &without.design; // Φ (N × d), the same rollouts as `with`
                let d = 3;
                let phim = Matrix::from_row_major(n, d, phi.clone()).unwrap();
                let f = phim.transpose().matmul(&phim).unwrap();
                let rets = &without.returns;
                let g = phim.transpose().matvec(rets).unwrap();
                let psibar: Vec<f64> = (0..d).map(|k| (0..n).map(|e| phi[e * d + k]).sum()).collect();
                let rbar: f64 = rets.iter().sum();
                let mut nf = f.scaled(n as f64);
                for i in 0..d {
                    for j in 0..d {
                        nf[(i, j)] -= psibar[i] * psibar[j];
                    }
                }
                let q =
                    (1.0 + nac_linalg::dot(&psibar, &nac_linalg::solve(&nf, &psibar).unwrap())) / n as f64;
                let fg = nac_linalg::solve(&f, &g).unwrap();
                let bl = q * (rbar - nac_linalg::dot(&psibar, &fg));
                let rhs: Vec<f64> = g.iter().zip(&psibar).map(|(g, p)| g - p * bl).collect();
                let w2 = nac_linalg::solve(&f, &rhs).unwrap();
                assert!(rel_err(&a.w, &w2) < 1e-9, "{:?} vs {w2:?}", a.w);
                assert!((a.j.unwrap() - bl).abs() < 1e-9 * bl.abs());
            }
        }
        assert!(se_with < 0.5 * se_without, "SE {se_with} vs {se_without}");
        assert!(err_with < 0.5 * err_without, "MSE {err_with} vs {err_without}");
    }

    #[test]
    fn errors_are_typed() {
        let lqr = noisy_lqr();
        let pi = LinearGaussian::new(2, 1, &[-1.0, -1.5], &[0.5], SigmaParam::Direct).unwrap();
        let cfg = EpisodicNacCriticConfig { horizon: Horizon::Fixed(50), baseline: true };
        let mut critic = EpisodicNacCritic::new(cfg, &lqr, &pi).unwrap();
        assert_eq!(critic.min_rollouts(), 5);
        let mut rng = Pcg64::new(1, 2);
        assert!(matches!(
            critic.estimate(&lqr, &pi, 4, &mut rng),
            Err(AlgoError::InvalidHyperparameter { name: "n_rollouts", .. })
        ));
        // a rank-deficient design: the second state coordinate never moves from 0 and its
        // gain's score entry vanishes on every rollout
        let a = Matrix::from_rows(&[vec![0.9, 0.0], vec![0.0, 0.5]]).unwrap();
        let b = Matrix::from_rows(&[vec![1.0], vec![0.0]]).unwrap();
        let mut p = LqrParams::new(a, b, Matrix::identity(2), one(0.1), 0.9);
        p.mu0 = Some(vec![1.0, 0.0]);
        let flat = Lqr::new(p).unwrap();
        let mut critic = EpisodicNacCritic::new(cfg, &flat, &pi).unwrap();
        assert!(matches!(
            critic.estimate(&flat, &pi, 50, &mut rng),
            Err(AlgoError::Critic(LinalgError::Singular { .. } | LinalgError::IllConditioned { .. }))
        ));
        let bad = EpisodicNacParams {
            critic: cfg,
            step: StepRule::Fixed { alpha: 0.1 },
            rollouts_per_update: Some(4),
        };
        assert!(matches!(
            EpisodicNac::new(bad, &lqr, pi.clone()),
            Err(AlgoError::InvalidHyperparameter { .. })
        ));
        let bad = EpisodicNacParams {
            critic: cfg,
            step: StepRule::Fixed { alpha: -1.0 },
            rollouts_per_update: Some(40),
        };
        assert!(matches!(
            EpisodicNac::new(bad, &lqr, pi.clone()),
            Err(AlgoError::InvalidHyperparameter { name: "alpha", .. })
        ));
        // the defaults fit: rollouts per update from dim θ
        let l = EpisodicNac::new(EpisodicNacParams::default(), &lqr, pi).unwrap();
        assert_eq!(l.rollouts_per_update(), DEFAULT_ROLLOUTS_PER_REGRESSOR * (3 + 2));
    }

    /// The KL-bounded step's `wᵀF̂w` is the batch's estimate of the exact `wᵀFw` (the
    /// oracle's Fisher matrix in the policy's parameters): geometric rollouts sample the
    /// discounted state distribution, so the two agree within Monte Carlo error.
    #[test]
    fn fisher_quadratic_form_matches_the_oracle() {
        let lqr = noisy_lqr();
        let pi = LinearGaussian::new(2, 1, &[-1.0, -1.5], &[0.5], SigmaParam::Direct).unwrap();
        let cfg =
            EpisodicNacCriticConfig { horizon: Horizon::Geometric { max_steps: 10_000 }, baseline: true };
        let mut critic = EpisodicNacCritic::new(cfg, &lqr, &pi).unwrap();
        let est = critic.estimate(&lqr, &pi, 4_000, &mut Pcg64::new(5, 5)).unwrap();
        let ev = lqr.evaluate(&Matrix::from_row_major(1, 2, vec![-1.0, -1.5]).unwrap(), &[0.5]).unwrap();
        let f = ev.fisher().unwrap();
        let w = &est.w;
        let exact: f64 = (0..3).map(|i| w[i] * (0..3).map(|j| f.get(i, j) * w[j]).sum::<f64>()).sum();
        let rel = (est.w_fisher_w - exact).abs() / exact;
        assert!(rel < 0.05, "wᵀF̂w {} vs exact {exact} (rel {rel})", est.w_fisher_w);
    }

    /// The learner reaches the optimal gain of Fig. 1's system (the natural gradient does not
    /// stall on the σ plateau): within 3% of k* after 100 updates.
    #[test]
    fn learner_reaches_the_optimal_gain() {
        let mut p = LqrParams::new(one(1.0), one(1.0), one(0.5), one(0.05), 0.95);
        p.mu0 = Some(vec![0.3]);
        p.s0 = Some(one(1e-4));
        let lqr = Lqr::new(p).unwrap();
        let k_star = lqr.optimal().unwrap().k.get(0, 0);
        let pi = LinearGaussian::new(1, 1, &[-0.1], &[0.9], SigmaParam::nc2008()).unwrap();
        let cfg = EpisodicNacParams {
            critic: EpisodicNacCriticConfig { horizon: Horizon::Fixed(200), baseline: true },
            step: StepRule::Fixed { alpha: 0.3 },
            rollouts_per_update: Some(20),
        };
        let mut learner = EpisodicNac::new(cfg, &lqr, pi).unwrap();
        let mut rng = Pcg64::new(12, 0);
        let s = crate::learner::run(&mut learner, &lqr, &mut rng, crate::learner::Budget::updates(100));
        assert_eq!(s.reason, crate::learner::Termination::UpdateBudget);
        let k = learner.policy().gain()[0];
        assert!((k - k_star).abs() < 0.03 * k_star.abs(), "k = {k}, k* = {k_star}");
        assert_eq!(learner.updates(), 100);
    }
}
