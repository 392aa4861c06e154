//! Bradtke's LQR Q-learning by policy iteration (Section 4.2), and its exact equivalence
//! with one natural-gradient step.
//!
//! Policy iteration on a linear-quadratic problem (Bradtke, Ydstie & Barto 1994; the paper's
//! Eq. 13): evaluate the current gain `K` by least-squares temporal differences on the
//! quadratic Q-function `Q^K(x,u) = −([x;u]ᵀH[x;u] + c)`, then improve greedily,
//! `K ← −H_uu⁻¹H_ux`, and repeat until the gain settles. Full notes, including which fixed
//! point LSTD(0) finds and why, in `docs/algorithms-bradtke.md`.
//!
//! - [`BradtkeLearner`]: the sample-based learner ([`BradtkeParams`]); a [`Learner`] whose
//!   [`next_update`](Learner::next_update) is one policy-iteration step, run by the crate's
//!   [`Executor`](crate::Executor) (the iteration budget is its
//!   [`Budget`](crate::Budget); a settled gain concludes [`Conclusion::GainSettled`]).
//! - [`bradtke_step_from_natural_gradient`] and [`greedy_gain`]: with the LQR oracle's exact
//!   natural gradient and `α = 1/(2σ²h)`, `h = R + γbᵀPb`, one NAC step `k + αw_k` *is*
//!   Bradtke's greedy gain `−h⁻¹γbᵀPA` (single input; Eq. 14 with the errata of
//!   `paper-in-brief.md`: with our un-halved cost `w_k = −2σ²(γAᵀPb + hk)`).

use crate::error::{AlgoError, check_dim, check_discount, check_discrete_fit, check_positive};
use crate::learner::{Conclusion, Iteration, Learner, Progress, UpdateReport};
use nac_env::{Environment, Lqr, LqrEvaluation};
use nac_linalg::{Lu, Matrix, RecursiveInverse, SolveOptions, optimal_gain};
use nac_policy::{Basis, LinearGaussian, Policy, QuadraticBasis, SigmaParam};
use rand::Rng;

/// Which action the LSTD(0) target `r + γφ(x', u')ᵀθ` uses at the next state.
///
/// Both choices have the same fixed-point matrix `H` (exploration noise on the action only
/// adds a constant to the value of a linear policy), hence the same greedy gain; they differ
/// in the constant `c` and in the variance of the estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum TargetAction {
    /// `u' = Kx'`, the current deterministic gain (Bradtke, Ydstie & Barto 1994): LSTD(0)
    /// evaluates `Q^K` of the deterministic policy from exploratory data (off-policy, but the
    /// quadratic basis represents `Q^K` exactly, so the fixed point is exact for any data
    /// distribution). With deterministic transitions every sample satisfies the Bellman
    /// equation exactly and `H` is found to rounding after `dim φ` exciting samples. The
    /// constant is `c = γ tr(PW)/(1 − γ)` (zero without process noise).
    CurrentGain,
    /// SARSA: `u'` is the next action actually taken, `u' ~ N(Kx', σ²)`. LSTD(0) then
    /// evaluates the exploring policy `Q^π`: the same `H`, but the constant also carries the
    /// exploration cost (`c = γ(tr(PW) + c_V(σ))`), and the sampled next action adds variance
    /// even when transitions are deterministic.
    Sampled,
}

/// How the least-squares system of the Q-critic is solved.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum QCritic {
    /// Accumulate `A = Σ φ(φ − γφ')ᵀ`, `b = Σ φr` and solve once per iteration by a checked
    /// LU (condition number limited by `max_condition` of [`BradtkeParams`]).
    Exact,
    /// Recursive least squares as in Bradtke's paper: a Sherman–Morrison inverse of
    /// `A = δI + Σ φ(φ − γφ')ᵀ`, restarted at `δI` every iteration. `δ > 0` is a
    /// regularization (a bias of relative size `δ/‖A‖`), visible here on purpose.
    Recursive {
        /// The initial regularization `A₀ = δI`.
        delta: f64,
    },
}

/// Hyperparameters of [`BradtkeLearner`], validated once by [`BradtkeLearner::new`].
///
/// The discount is the environment's ([`Environment::discount`]), checked to lie in `[0, 1)`.
/// The number of policy improvements is the executor's [`Budget`](crate::Budget), not a
/// hyperparameter.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BradtkeParams {
    /// Exploration standard deviation `σ > 0`: actions `u = Kx + σε`, `ε ~ N(0, I)`. Without
    /// exploration `u` is a linear function of `x` and the Q-features are collinear.
    pub sigma_explore: f64,
    /// Transitions per policy evaluation; at least the number of features
    /// `(n+m)(n+m+1)/2 + 1`, otherwise the least-squares system is singular.
    pub samples_per_iteration: usize,
    /// An update concludes [`Conclusion::GainSettled`] when
    /// `‖K_new − K‖_F / ‖K‖_F < gain_tolerance`.
    pub gain_tolerance: f64,
    /// The state is redrawn from the start distribution after this many steps (a truncation:
    /// the last transition still bootstraps). Keeps the data near the start distribution and
    /// bounds the growth under a gain that is discounted-stable but not stable.
    pub rollout_length: usize,
    /// A state with `max_i |x_i|` above this is reported as divergence (an unstable gain or
    /// an uncontrollable unstable mode), not carried on to overflow.
    pub divergence_threshold: f64,
    /// Per-coordinate scales `s` of `z = [x; u]` inside the quadratic basis (features
    /// `z_i z_j/(s_i s_j)`), length `n + m`; `None` means all ones. Scale the features to order
    /// one to keep the least-squares system well conditioned (e.g. `0.1` for the cart-pole's
    /// states).
    pub feature_scales: Option<Vec<f64>>,
    /// Largest accepted condition number of the exact critic's system.
    pub max_condition: f64,
    /// The next action of the LSTD(0) target.
    pub target_action: TargetAction,
    /// The least-squares solver.
    pub critic: QCritic,
}

impl Default for BradtkeParams {
    /// `σ = 0.5`, 200 samples per iteration, tolerance `10⁻⁶`, rollouts of
    /// 100 steps, divergence at `|x_i| > 10⁶`, unit scales, `κ ≤ 10¹²`, Bradtke's target
    /// ([`TargetAction::CurrentGain`]), exact critic.
    fn default() -> Self {
        Self {
            sigma_explore: 0.5,
            samples_per_iteration: 200,
            gain_tolerance: 1e-6,
            rollout_length: 100,
            divergence_threshold: 1e6,
            feature_scales: None,
            max_condition: nac_linalg::DEFAULT_MAX_CONDITION,
            target_action: TargetAction::CurrentGain,
            critic: QCritic::Exact,
        }
    }
}

/// Diagnostics of one policy-iteration step (evaluation + greedy improvement).
#[derive(Debug, Clone, PartialEq)]
pub struct BradtkeIteration {
    /// 1-based index of the policy improvement.
    pub iteration: usize,
    /// The improved gain `K_new = −H_uu⁻¹H_ux`, row-major `m × n`.
    pub gain: Vec<f64>,
    /// `‖K_new − K‖_F / ‖K‖_F` (the change relative to the gain that was evaluated).
    pub gain_change: f64,
    /// The estimated Q-matrix `H` over `z = [x; u]`, row-major `(n+m) × (n+m)`.
    pub h: Vec<f64>,
    /// The estimated constant `c` of `Q(x,u) = −(zᵀHz + c)`.
    pub q_constant: f64,
    /// Condition number of the critic's system (exact: 1-norm condition from the LU;
    /// recursive: `‖A‖₁‖A⁻¹‖₁` from the maintained matrices).
    pub critic_condition: f64,
    /// Mean reward of this iteration's samples.
    pub mean_reward: f64,
    /// Environment steps taken so far, in total.
    pub total_steps: usize,
    /// `‖K_new − K‖_F`, the Euclidean norm of the parameter step (σ stays fixed).
    pub step_norm: f64,
}

impl UpdateReport for BradtkeIteration {
    /// `‖K_new − K‖_F` ([`step_norm`](BradtkeIteration::step_norm)).
    fn step_norm(&self) -> Option<f64> {
        Some(self.step_norm)
    }
}

/// Bradtke's policy iteration with LSTD(0)/RLS Q-evaluation on a quadratic basis over
/// `z = [x; u]` (Section 4.2, Eq. 13).
///
/// Each [`next_update`](Learner::next_update) (one policy-iteration step) collects
/// `samples_per_iteration` transitions with the
/// exploring policy `u ~ N(Kx, σ²I)`, solves the LSTD(0) equations
/// `Σ φ(z)(φ(z) − γφ(z'))ᵀ θ = Σ φ(z) r` with `φ` the upper-triangle monomials of `zzᵀ`
/// plus a constant, reads `H` off `θ` (`Q(x,u) = θᵀφ(z) = −(zᵀHz + c)`) and sets
/// `K ← −H_uu⁻¹H_ux`. The per-step loop is allocation-free (buffers are allocated here).
/// The update concludes [`Conclusion::GainSettled`] when the relative gain change is below
/// `gain_tolerance`.
///
/// ```
/// use nac_algo::prelude::*;
/// use nac_env::{Lqr, LqrParams};
/// use nac_linalg::Matrix;
/// let one = |v: f64| Matrix::from_diag(&[v]);
/// let mut p = LqrParams::new(one(1.0), one(1.0), one(1.0), one(0.1), 0.95);
/// p.s0 = Some(one(1.0));
/// let lqr = Lqr::new(p).unwrap();
/// let params = BradtkeParams { samples_per_iteration: 20, rollout_length: 10, ..Default::default() };
/// let mut learner = BradtkeLearner::new(params, &lqr, &[-0.3]).unwrap();
/// let run = run(&mut learner, &lqr, &mut Pcg64::new(1, 1), Budget::updates(50));
/// assert_eq!(run.reason, Termination::GainSettled);
/// let k_star = lqr.optimal().unwrap().k.get(0, 0);
/// assert!((learner.gain()[0] - k_star).abs() < 1e-8 * k_star.abs());
/// ```
#[derive(Debug, Clone)]
pub struct BradtkeLearner {
    params: BradtkeParams,
    n: usize,
    m: usize,
    gamma: f64,
    basis: QuadraticBasis,
    /// `s` of `y = z/s` in the basis.
    scales: Vec<f64>,
    policy: LinearGaussian,
    /// θ buffer of the policy: `[vec(K), σ]`.
    theta: Vec<f64>,
    recursive: Option<RecursiveInverse>,
    // per-step buffers
    x: Vec<f64>,
    x_next: Vec<f64>,
    u: Vec<f64>,
    u_next: Vec<f64>,
    z: Vec<f64>,
    phi: Vec<f64>,
    phi_next: Vec<f64>,
    diff: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
    weights: Vec<f64>,
    // rollout state
    needs_reset: bool,
    has_pending_action: bool,
    steps_in_rollout: usize,
    total_steps: usize,
    iterations: usize,
    h: Vec<f64>,
    q_constant: f64,
}

fn invalid(name: &'static str, reason: String) -> AlgoError {
    AlgoError::InvalidHyperparameter { name, reason }
}

fn frobenius(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

impl BradtkeLearner {
    /// Validates `params` against the environment and the initial gain `k0` (row-major
    /// `m × n`) and allocates every buffer. The exploring policy is
    /// `u ~ N(Kx, σ²I)`, `σ = sigma_explore`, with `K = k0`.
    ///
    /// Errors ([`AlgoError::InvalidHyperparameter`] unless noted): `sigma_explore`,
    /// `gain_tolerance`, `divergence_threshold`, `max_condition` not finite and positive;
    /// `samples_per_iteration` below the number of features `(n+m)(n+m+1)/2 + 1`;
    /// `rollout_length` zero; the environment's discount outside
    /// `[0, 1)` (name `"gamma"`); `feature_scales` of the wrong length
    /// ([`AlgoError::DimensionMismatch`]) or not finite and positive; `δ` of a recursive
    /// critic not finite and positive; `k0` of the wrong length
    /// ([`AlgoError::DimensionMismatch`]) or not finite ([`AlgoError::Policy`]); a discrete
    /// environment ([`AlgoError::DimensionMismatch`]: it cannot take Gaussian actions).
    pub fn new<E: Environment + ?Sized>(
        params: BradtkeParams,
        env: &E,
        k0: &[f64],
    ) -> Result<Self, AlgoError> {
        let (n, m) = (env.state_dim(), env.action_dim());
        if n == 0 || m == 0 {
            return Err(AlgoError::DimensionMismatch {
                what: "environment state and action dimensions (must be >= 1)",
                expected: 1,
                found: n.min(m),
            });
        }
        let gamma = env.discount();
        check_discount("gamma", gamma)?;
        check_positive("sigma_explore", params.sigma_explore)?;
        check_positive("gain_tolerance", params.gain_tolerance)?;
        check_positive("divergence_threshold", params.divergence_threshold)?;
        check_positive("max_condition", params.max_condition)?;
        if params.rollout_length == 0 {
            return Err(invalid("rollout_length", "must be at least 1".into()));
        }
        if let QCritic::Recursive { delta } = params.critic {
            check_positive("delta", delta)?;
        }
        let nz = n + m;
        let scales = match &params.feature_scales {
            None => vec![1.0; nz],
            Some(s) => {
                check_dim("feature_scales", nz, s.len())?;
                for &v in s {
                    check_positive("feature_scales", v)?;
                }
                s.clone()
            }
        };
        let basis = QuadraticBasis::with_scales(&scales)?;
        let d = basis.dim();
        if params.samples_per_iteration < d {
            return Err(invalid(
                "samples_per_iteration",
                format!("must be at least the number of features {d}, got {}", params.samples_per_iteration),
            ));
        }
        check_dim("initial gain (m*n entries)", m * n, k0.len())?;
        let policy = LinearGaussian::new(n, m, k0, &vec![params.sigma_explore; m], SigmaParam::Direct)?;
        // A discrete environment cannot take Gaussian actions.
        check_discrete_fit(env, &policy)?;
        let theta = policy.params().to_vec();
        let recursive = match params.critic {
            QCritic::Exact => None,
            QCritic::Recursive { delta } => Some(RecursiveInverse::new(d, delta)?),
        };
        Ok(Self {
            params,
            n,
            m,
            gamma,
            basis,
            scales,
            policy,
            theta,
            recursive,
            x: vec![0.0; n],
            x_next: vec![0.0; n],
            u: vec![0.0; m],
            u_next: vec![0.0; m],
            z: vec![0.0; nz],
            phi: vec![0.0; d],
            phi_next: vec![0.0; d],
            diff: vec![0.0; d],
            a: vec![0.0; d * d],
            b: vec![0.0; d],
            weights: vec![0.0; d],
            needs_reset: true,
            has_pending_action: false,
            steps_in_rollout: 0,
            total_steps: 0,
            iterations: 0,
            h: vec![0.0; nz * nz],
            q_constant: 0.0,
        })
    }

    /// The validated params.
    pub fn params(&self) -> &BradtkeParams {
        &self.params
    }

    /// The current gain `K`, row-major `m × n`.
    pub fn gain(&self) -> &[f64] {
        self.policy.gain()
    }

    /// Number of Q-features `(n+m)(n+m+1)/2 + 1`.
    pub fn num_features(&self) -> usize {
        self.basis.dim()
    }

    /// The last estimated Q-matrix `H` over `z = [x; u]` (row-major `(n+m)×(n+m)`; zero
    /// before the first iteration).
    pub fn q_matrix(&self) -> &[f64] {
        &self.h
    }

    /// The last estimated constant `c` of `Q(x,u) = −(zᵀHz + c)`.
    pub fn q_constant(&self) -> f64 {
        self.q_constant
    }

    /// Environment steps taken so far.
    pub fn total_steps(&self) -> usize {
        self.total_steps
    }

    /// Policy improvements made so far.
    pub fn iterations(&self) -> usize {
        self.iterations
    }

    fn check_env<E: Environment + ?Sized>(&self, env: &E) -> Result<(), AlgoError> {
        check_dim("environment state_dim", self.n, env.state_dim())?;
        check_dim("environment action_dim", self.m, env.action_dim())?;
        check_discrete_fit(env, &self.policy)?;
        if env.discount() != self.gamma {
            return Err(invalid("gamma", "the environment's discount changed since construction".into()));
        }
        Ok(())
    }

    /// `φ([x; u])` into `out`, allocation-free.
    fn features(basis: &QuadraticBasis, z: &mut [f64], x: &[f64], u: &[f64], out: &mut [f64]) {
        let n = x.len();
        z[..n].copy_from_slice(x);
        z[n..].copy_from_slice(u);
        basis.eval(z, out);
    }

    /// One transition and its LSTD(0) statistics (allocation-free).
    fn sample_step<E: Environment + ?Sized, R: Rng + ?Sized>(
        &mut self,
        env: &E,
        rng: &mut R,
        reward_sum: &mut f64,
    ) -> Result<(), AlgoError> {
        if self.needs_reset || self.steps_in_rollout >= self.params.rollout_length {
            env.reset(rng, &mut self.x);
            if self.x.iter().any(|v| !v.is_finite()) {
                return Err(AlgoError::NonFinite { what: "start state" });
            }
            self.needs_reset = false;
            self.has_pending_action = false;
            self.steps_in_rollout = 0;
        }
        if self.has_pending_action {
            self.u.copy_from_slice(&self.u_next);
        } else {
            self.policy.sample(&self.x, rng, &mut self.u);
        }
        self.has_pending_action = false;
        let step = env.step(&self.x, &self.u, rng, &mut self.x_next);
        if !step.reward.is_finite() {
            return Err(AlgoError::NonFinite { what: "reward" });
        }
        // NaN is a fault of the environment, not a divergence (±inf still counts as one)
        if self.x_next.iter().any(|v| v.is_nan()) {
            return Err(AlgoError::NonFinite { what: "next state" });
        }
        let size = self.x_next.iter().fold(
            0.0f64,
            |acc, v| {
                if v.is_nan() { f64::INFINITY } else { acc.max(v.abs()) }
            },
        );
        if size > self.params.divergence_threshold {
            return Err(AlgoError::Diverged {
                reason: format!(
                    "state left the divergence threshold (max |x_i| = {size:e} > {:e}) after {} steps of a rollout",
                    self.params.divergence_threshold,
                    self.steps_in_rollout + 1
                ),
            });
        }
        *reward_sum += step.reward;
        Self::features(&self.basis, &mut self.z, &self.x, &self.u, &mut self.phi);
        if step.terminated {
            self.phi_next.fill(0.0);
        } else {
            match self.params.target_action {
                TargetAction::CurrentGain => self.policy.mean(&self.x_next, &mut self.u_next),
                TargetAction::Sampled => {
                    self.policy.sample(&self.x_next, rng, &mut self.u_next);
                    self.has_pending_action = true;
                }
            }
            Self::features(&self.basis, &mut self.z, &self.x_next, &self.u_next, &mut self.phi_next);
        }
        for ((d, &p), &q) in self.diff.iter_mut().zip(&self.phi).zip(&self.phi_next) {
            *d = p - self.gamma * q;
        }
        for (bi, &p) in self.b.iter_mut().zip(&self.phi) {
            *bi += p * step.reward;
        }
        match &mut self.recursive {
            Some(rec) => rec.rank_one_update(&self.phi, &self.diff)?,
            None => {
                let d = self.phi.len();
                for (i, &p) in self.phi.iter().enumerate() {
                    if p != 0.0 {
                        for (aij, &dj) in self.a[i * d..(i + 1) * d].iter_mut().zip(&self.diff) {
                            *aij += p * dj;
                        }
                    }
                }
            }
        }
        std::mem::swap(&mut self.x, &mut self.x_next);
        self.steps_in_rollout += 1;
        self.total_steps += 1;
        if step.terminated || step.truncated {
            self.needs_reset = true;
        }
        Ok(())
    }

    /// One policy-iteration step (Eq. 13): see [`Learner::next_update`].
    fn iterate<E: Environment + ?Sized, R: Rng + ?Sized>(
        &mut self,
        env: &E,
        rng: &mut R,
    ) -> Result<BradtkeIteration, AlgoError> {
        self.check_env(env)?;
        self.a.fill(0.0);
        self.b.fill(0.0);
        if let Some(rec) = &mut self.recursive {
            rec.reset();
        }
        let mut reward_sum = 0.0;
        for _ in 0..self.params.samples_per_iteration {
            self.sample_step(env, rng, &mut reward_sum)?;
        }
        let d = self.basis.dim();
        let critic_condition = match &mut self.recursive {
            Some(rec) => {
                rec.solve_into(&self.b, &mut self.weights);
                rec.condition_estimate()
            }
            None => {
                let a = Matrix::from_row_major(d, d, self.a.clone())?;
                let lu = Lu::new(&a, SolveOptions { max_condition: self.params.max_condition })?;
                self.weights.copy_from_slice(&lu.solve(&self.b)?);
                lu.condition()
            }
        };
        if self.weights.iter().any(|w| !w.is_finite()) {
            return Err(AlgoError::NonFinite { what: "Q-critic weights" });
        }
        // θ_ii = −H_ii s_i², θ_ij = −2H_ij s_i s_j (i < j), θ_const = −c
        let nz = self.n + self.m;
        for i in 0..nz {
            for j in i..nz {
                let w = self.weights[self.basis.monomial_index(i, j)];
                let s = self.scales[i] * self.scales[j];
                let hij = if i == j { -w / s } else { -0.5 * w / s };
                self.h[i * nz + j] = hij;
                self.h[j * nz + i] = hij;
            }
        }
        self.q_constant = -self.weights[d - 1];
        let h = Matrix::from_row_major(nz, nz, self.h.clone())?;
        let new_gain = greedy_gain_from_q_matrix(&h, self.n)?;
        let old = self.policy.gain();
        let change = frobenius(&new_gain.as_slice().iter().zip(old).map(|(a, b)| a - b).collect::<Vec<_>>());
        let gain_change = change / frobenius(old).max(f64::MIN_POSITIVE);
        let mn = self.m * self.n;
        self.theta[..mn].copy_from_slice(new_gain.as_slice());
        self.policy.set_params(&self.theta)?;
        self.iterations += 1;
        Ok(BradtkeIteration {
            iteration: self.iterations,
            gain: new_gain.into_vec(),
            gain_change,
            h: self.h.clone(),
            q_constant: self.q_constant,
            critic_condition,
            mean_reward: reward_sum / self.params.samples_per_iteration as f64,
            total_steps: self.total_steps,
            step_norm: change,
        })
    }
}

impl<E: Environment + ?Sized> Learner<E> for BradtkeLearner {
    type Policy = LinearGaussian;
    type Update = BradtkeIteration;

    /// One policy-iteration step: evaluate the current gain from `samples_per_iteration`
    /// exploratory transitions (LSTD(0) on the quadratic Q-basis), then improve greedily,
    /// `K ← −H_uu⁻¹H_ux` (Eq. 13). Concludes [`Conclusion::GainSettled`] when
    /// `gain_change < gain_tolerance`. A whole evaluation is always collected (the last
    /// iteration of a step budget may overrun it by less than one evaluation); an
    /// evaluation larger than the whole step budget is refused before it starts
    /// ([`AlgoError::InvalidHyperparameter`] naming `samples_per_iteration`).
    ///
    /// Errors: [`AlgoError::Diverged`] when the state leaves `divergence_threshold`, when the
    /// estimated `H_uu` is not positive definite (the evaluated gain was not stabilizing, so
    /// its Q-function is not a concave quadratic) or when the new gain is not finite;
    /// [`AlgoError::Critic`] for a singular or too ill-conditioned least-squares system
    /// (e.g. an uncontrollable mode that the data never excites);
    /// [`AlgoError::NonFinite`] for a non-finite reward; [`AlgoError::DimensionMismatch`]
    /// for an environment of other dimensions than at construction. The gain is unchanged
    /// after an error.
    fn next_update<R: Rng + ?Sized>(
        &mut self,
        env: &E,
        rng: &mut R,
        max_steps: usize,
    ) -> Result<Iteration<BradtkeIteration>, AlgoError> {
        let budget = self.total_steps.saturating_add(max_steps);
        if budget != usize::MAX && self.params.samples_per_iteration > budget {
            return Err(AlgoError::InvalidHyperparameter {
                name: "samples_per_iteration",
                reason: format!(
                    "one evaluation takes {} steps, more than the whole step budget of {budget}",
                    self.params.samples_per_iteration
                ),
            });
        }
        let it = self.iterate(env, rng)?;
        let settled = it.gain_change < self.params.gain_tolerance;
        Ok(Iteration { update: Some(it), conclusion: settled.then_some(Conclusion::GainSettled) })
    }

    /// Environment steps and policy improvements so far.
    fn progress(&self) -> Progress {
        Progress { steps: self.total_steps, updates: self.iterations }
    }

    /// The exploring policy `u ~ N(Kx, σ²I)`.
    fn policy(&self) -> &LinearGaussian {
        &self.policy
    }

    fn final_radius(&self, env: &E) -> Option<f64> {
        crate::learner::radius_of(env, &self.policy)
    }
}

/// The greedy gain of a Q-function matrix `H` over `[x; u]` (`x ∈ ℝⁿ`):
/// `K = −H_uu⁻¹H_ux`, the maximizer of `Q(x,u) = −([x;u]ᵀH[x;u] + c)` over `u` (Eq. 13).
///
/// Errors: [`AlgoError::DimensionMismatch`] for a non-square `H` or `n ≥ dim H`;
/// [`AlgoError::Diverged`] when `H_uu` is not positive definite (no maximizer: the evaluated
/// gain was not stabilizing) or the gain is not finite; [`AlgoError::Critic`] when `H_uu` is
/// singular.
pub fn greedy_gain_from_q_matrix(h: &Matrix, n: usize) -> Result<Matrix, AlgoError> {
    let nz = h.rows();
    check_dim("Q-matrix columns", nz, h.cols())?;
    if n >= nz {
        return Err(AlgoError::DimensionMismatch {
            what: "Q-matrix size (n + m, m >= 1)",
            expected: n + 1,
            found: nz,
        });
    }
    let m = nz - n;
    let mut h_uu = Matrix::zeros(m, m);
    let mut h_ux = Matrix::zeros(m, n);
    for i in 0..m {
        for j in 0..m {
            h_uu[(i, j)] = h.get(n + i, n + j);
        }
        for j in 0..n {
            h_ux[(i, j)] = h.get(n + i, j);
        }
    }
    if !h_uu.is_finite() || !nac_linalg::is_positive_definite(&h_uu) {
        return Err(AlgoError::Diverged {
            reason: "H_uu is not positive definite: the evaluated gain is not stabilizing (its \
                     Q-function is not a concave quadratic in u)"
                .into(),
        });
    }
    let k = Lu::new(&h_uu, SolveOptions::default())?.solve_matrix(&h_ux)?.scaled(-1.0);
    if !k.is_finite() {
        return Err(AlgoError::Diverged { reason: "the greedy gain is not finite".into() });
    }
    Ok(k)
}

/// Bradtke's greedy gain for the policy the oracle evaluated:
/// `K_{i+1} = −(R + γBᵀPB)⁻¹γBᵀPA` (Eq. 13) with `P` the value matrix of the evaluated gain
/// (from the oracle, [`LqrEvaluation::p`]), by the kernel's [`optimal_gain`].
///
/// Errors: [`AlgoError::DimensionMismatch`] if the evaluation does not belong to `lqr`'s
/// dimensions; [`AlgoError::Critic`] if `R + γBᵀPB` is singular.
pub fn greedy_gain(lqr: &Lqr, evaluation: &LqrEvaluation) -> Result<Matrix, AlgoError> {
    check_dim("evaluation state dimension", lqr.n(), evaluation.p().rows())?;
    check_dim("evaluation action dimension", lqr.m(), evaluation.k().rows())?;
    Ok(optimal_gain(lqr.a(), lqr.b(), lqr.r(), evaluation.p(), lqr.gamma())?)
}

/// The step size `α = 1/(2σ²h)`, `h = R + γbᵀPb` ([`LqrEvaluation::h_uu`]), that turns one
/// natural-gradient step into Bradtke's greedy improvement (single input).
///
/// With our un-halved cost the exact natural gradient is `w_k = −2σ²(γAᵀPb + hk)`, twice the
/// paper's Eq. 14, so `k + αw_k = −h⁻¹γbᵀPA` (the paper's `α = 1/|J|` belongs to its halved
/// `w` and to `x₀ = 0`; see `paper-in-brief.md`).
///
/// Errors: [`AlgoError::DimensionMismatch`] for more than one input (with `m > 1` a scalar
/// step reproduces the greedy gain only if `H_uu Σ_σ` is a multiple of the identity);
/// [`AlgoError::InvalidHyperparameter`] for `σ = 0` (no natural gradient) or `h ≤ 0`;
/// [`AlgoError::NonFinite`] when `2σ²h` underflows so that `α` would be infinite.
pub fn bradtke_step_size(evaluation: &LqrEvaluation) -> Result<f64, AlgoError> {
    check_dim("action dimension (Bradtke equivalence is single-input)", 1, evaluation.sigma().len())?;
    let sigma = evaluation.sigma()[0];
    check_positive("sigma", sigma)?;
    let h = evaluation.h_uu().get(0, 0);
    check_positive("h = R + gamma b'Pb", h)?;
    let alpha = 1.0 / (2.0 * sigma * sigma * h);
    if !alpha.is_finite() {
        // σ²h underflows to 0 (a tiny σ): the step would be infinite.
        return Err(AlgoError::NonFinite { what: "Bradtke step size 1/(2 sigma^2 h)" });
    }
    Ok(alpha)
}

/// One NAC actor step along the oracle's exact natural gradient (Eq. 7,
/// [`LqrEvaluation::natural_gradient`], θ = `[k, σ]` with σ itself) with Bradtke's step size
/// `α = 1/(2σ²h)` ([`bradtke_step_size`]): returns the new gain `k + αw_k` (`1 × n`).
///
/// It equals [`greedy_gain`] of the same evaluation to rounding (Section 4.2).
///
/// ```
/// use nac_algo::bradtke::{bradtke_step_from_natural_gradient, greedy_gain};
/// use nac_env::{Lqr, LqrParams};
/// use nac_linalg::Matrix;
/// let one = |v: f64| Matrix::from_diag(&[v]);
/// let mut p = LqrParams::new(one(1.0), one(1.0), one(0.5), one(0.05), 0.95);
/// p.s0 = Some(one(1e-4));
/// let lqr = Lqr::new(p).unwrap();
/// let ev = lqr.evaluate(&one(-0.3), &[0.4]).unwrap();
/// let nac = bradtke_step_from_natural_gradient(&ev).unwrap();
/// let greedy = greedy_gain(&lqr, &ev).unwrap();
/// assert!((nac.get(0, 0) - greedy.get(0, 0)).abs() < 1e-12);
/// ```
///
/// Errors: as [`bradtke_step_size`]; [`AlgoError::Env`] when the oracle refuses the natural
/// gradient (e.g. a singular state second moment).
pub fn bradtke_step_from_natural_gradient(evaluation: &LqrEvaluation) -> Result<Matrix, AlgoError> {
    let alpha = bradtke_step_size(evaluation)?;
    let w = evaluation.natural_gradient()?;
    let k = evaluation.k();
    let n = k.cols();
    let mut out = k.clone();
    for j in 0..n {
        out[(0, j)] += alpha * w[j];
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learner::{Budget, Executor, Termination};
    use nac_env::{CartPoleLinear, EnvError, LqrParams};
    use proptest::prelude::*;
    use rand_pcg::Pcg64;

    /// The 50 policy improvements of the former default budget.
    fn budget() -> Budget {
        Budget::updates(50)
    }

    /// A run with every iteration collected by an observer.
    struct Outcome {
        reason: Termination,
        /// The final gain (the last successfully improved one).
        gain: Vec<f64>,
        history: Vec<BradtkeIteration>,
    }

    fn run_collecting<E: Environment>(
        l: &mut BradtkeLearner,
        env: &E,
        rng: &mut Pcg64,
        budget: Budget,
    ) -> Outcome {
        let mut history = Vec::new();
        let summary = Executor::new(budget)
            .observe_every(1, |_, it: &BradtkeIteration| {
                history.push(it.clone());
                true
            })
            .run(l, env, rng);
        assert_eq!(summary.updates, history.len());
        Outcome { reason: summary.reason, gain: l.gain().to_vec(), history }
    }

    fn one(v: f64) -> Matrix {
        Matrix::from_diag(&[v])
    }

    fn mat(rows: &[&[f64]]) -> Matrix {
        Matrix::from_rows(&rows.iter().map(|r| r.to_vec()).collect::<Vec<_>>()).unwrap()
    }

    fn rel_err(k: &[f64], k_star: &Matrix) -> f64 {
        let d: Vec<f64> = k.iter().zip(k_star.as_slice()).map(|(a, b)| a - b).collect();
        frobenius(&d) / frobenius(k_star.as_slice())
    }

    fn scalar_lqr() -> Lqr {
        let mut p = LqrParams::new(one(1.0), one(1.0), one(1.0), one(0.1), 0.95);
        p.s0 = Some(one(1.0));
        Lqr::new(p).unwrap()
    }

    fn double_integrator(w: Option<Matrix>) -> Lqr {
        let mut p = LqrParams::new(
            mat(&[&[1.0, 0.1], &[0.0, 1.0]]),
            mat(&[&[0.005], &[0.1]]),
            Matrix::identity(2),
            one(0.1),
            0.95,
        );
        p.s0 = Some(Matrix::identity(2));
        p.w = w;
        Lqr::new(p).unwrap()
    }

    #[test]
    fn converges_to_riccati_gain_scalar_2d() {
        let lqr = scalar_lqr();
        let k_star = lqr.optimal().unwrap().k;
        let cfg = BradtkeParams { samples_per_iteration: 20, rollout_length: 10, ..Default::default() };
        let mut l = BradtkeLearner::new(cfg, &lqr, &[-0.2]).unwrap();
        let run = run_collecting(&mut l, &lqr, &mut Pcg64::new(3, 5), budget());
        eprintln!("scalar: {} iterations, rel err {:e}", run.history.len(), rel_err(&run.gain, &k_star));
        assert_eq!(run.reason, Termination::GainSettled);
        assert!(rel_err(&run.gain, &k_star) <= 1e-3, "{:?} vs {:?}", run.gain, k_star);
        assert!(run.history.len() < 15);

        let lqr = double_integrator(None);
        let k_star = lqr.optimal().unwrap().k;
        let k0 = [-1.0, -1.0];
        assert!(lqr.scaled_radius(&mat(&[&k0])).unwrap() < 1.0);
        let cfg = BradtkeParams { samples_per_iteration: 60, rollout_length: 20, ..Default::default() };
        let mut l = BradtkeLearner::new(cfg, &lqr, &k0).unwrap();
        let run = run_collecting(&mut l, &lqr, &mut Pcg64::new(4, 5), budget());
        eprintln!("2-D: {} iterations, rel err {:e}", run.history.len(), rel_err(&run.gain, &k_star));
        assert_eq!(run.reason, Termination::GainSettled);
        assert!(rel_err(&run.gain, &k_star) <= 1e-3, "{:?} vs {:?}", run.gain, k_star);
    }

    /// Any learner, trained through the generic `run` of the crate.
    fn train<E: Environment, L: Learner<E>>(
        learner: &mut L,
        env: &E,
        seed: u128,
    ) -> crate::learner::RunSummary {
        crate::learner::run(
            learner,
            env,
            &mut Pcg64::new(seed, 7),
            Budget::updates(50).with_max_steps(1_000_000),
        )
    }

    /// Through the generic `crate::learner::run` on the 2-D double integrator: the gain
    /// settles on the oracle's Riccati gain; the progress counts the steps (whole
    /// evaluations) and the improvements; the last iteration is the one that concluded.
    #[test]
    fn generic_run_reaches_the_riccati_gain() {
        let lqr = double_integrator(None);
        let k_star = lqr.optimal().unwrap().k;
        let params = BradtkeParams { samples_per_iteration: 60, rollout_length: 20, ..Default::default() };
        let mut l = BradtkeLearner::new(params.clone(), &lqr, &[-1.0, -1.0]).unwrap();
        let out = train(&mut l, &lqr, 21);
        eprintln!("generic 2-D: {out:?}, rel err {:e}", rel_err(l.gain(), &k_star));
        assert_eq!(out.reason, Termination::GainSettled);
        assert!(rel_err(l.gain(), &k_star) <= 1e-3, "{:?} vs {:?}", l.gain(), k_star);
        assert_eq!(out.steps, out.updates * params.samples_per_iteration);
        assert_eq!(Learner::<Lqr>::progress(&l), Progress { steps: out.steps, updates: out.updates });
        assert_eq!(Learner::<Lqr>::policy(&l).gain(), l.gain());
        assert_eq!(Learner::<Lqr>::policy(&l).sigma(0), params.sigma_explore);
        // step by step: the same seed gives the same gains, and only the last update concludes
        let mut m = BradtkeLearner::new(params.clone(), &lqr, &[-1.0, -1.0]).unwrap();
        let mut rng = Pcg64::new(21, 7);
        for i in 1..=out.updates {
            let it = m.next_update(&lqr, &mut rng, usize::MAX).unwrap();
            let u = it.update.unwrap();
            assert_eq!(u.iteration, i);
            assert!(u.step_norm().unwrap() > 0.0);
            assert_eq!(it.conclusion.is_some(), i == out.updates, "iteration {i}");
        }
        assert_eq!(m.gain(), l.gain());
    }

    /// A gain `K*·(1 + f)` that the test checks to be discounted-stable.
    fn perturbed(lqr: &Lqr, factors: &[f64]) -> Vec<f64> {
        let k_star = lqr.optimal().unwrap().k;
        let k: Vec<f64> = k_star.as_slice().iter().zip(factors).map(|(k, f)| k * (1.0 + f)).collect();
        let km = Matrix::from_row_major(k_star.rows(), k_star.cols(), k.clone()).unwrap();
        assert!(lqr.scaled_radius(&km).unwrap() < 1.0);
        k
    }

    fn cartpole_params() -> BradtkeParams {
        BradtkeParams {
            sigma_explore: 0.5,
            samples_per_iteration: 200,
            rollout_length: 100,
            feature_scales: Some(vec![0.1, 0.1, 0.1, 0.1, 1.0]),
            ..Default::default()
        }
    }

    #[test]
    fn converges_to_riccati_gain_cartpole() {
        let cp = CartPoleLinear::peters2003();
        let k_star = cp.lqr().optimal().unwrap().k;
        let k0 = perturbed(cp.lqr(), &[0.3, -0.3, 0.3, 0.3]);
        let mut l = BradtkeLearner::new(cartpole_params(), &cp, &k0).unwrap();
        let run = run_collecting(&mut l, &cp, &mut Pcg64::new(11, 3), budget());
        let e = rel_err(&run.gain, &k_star);
        eprintln!("cart-pole: {:?} iterations {} rel err {e:e}", run.reason, run.history.len());
        assert_eq!(run.reason, Termination::GainSettled);
        assert!(e <= 1e-3, "{:?} vs {:?}", run.gain, k_star);
    }

    /// The critic's `H` and `c` after one evaluation of a fixed gain, read before the
    /// improvement.
    fn evaluate_once<E: Environment>(cfg: BradtkeParams, env: &E, k: &[f64], seed: u128) -> (Vec<f64>, f64) {
        let mut l = BradtkeLearner::new(cfg, env, k).unwrap();
        l.next_update(env, &mut Pcg64::new(seed, 17), usize::MAX).unwrap();
        (l.q_matrix().to_vec(), l.q_constant())
    }

    fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
    }

    /// Deterministic transitions: Bradtke's target (`u' = Kx'`) gives the oracle's `Q^K` of
    /// the deterministic gain (σ = 0) to rounding, with constant 0; on the cart-pole too
    /// (whose truncations bootstrap from the real next state).
    #[test]
    fn critic_matches_oracle_q_function_deterministic() {
        let lqr = double_integrator(None);
        let k = [-1.0, -1.5];
        let cfg = BradtkeParams { samples_per_iteration: 40, rollout_length: 20, ..Default::default() };
        let (h, c) = evaluate_once(cfg, &lqr, &k, 1);
        let ev = lqr.evaluate(&mat(&[&k]), &[0.0]).unwrap();
        assert!(max_abs_diff(&h, ev.h().as_slice()) <= 1e-9 * ev.h().max_abs(), "{h:?} vs {:?}", ev.h());
        assert_eq!(ev.q0(), 0.0);
        assert!(c.abs() <= 1e-9 * ev.h().max_abs(), "c = {c}");

        let cp = CartPoleLinear::peters2003();
        let k = perturbed(cp.lqr(), &[0.2, 0.2, -0.1, 0.1]);
        let (h, _) = evaluate_once(cartpole_params(), &cp, &k, 2);
        let ev = cp.lqr().evaluate(&mat(&[&k]), &[0.0]).unwrap();
        let err = max_abs_diff(&h, ev.h().as_slice()) / ev.h().max_abs();
        eprintln!("cart-pole critic: relative max error of H {err:e}");
        assert!(err <= 1e-8);
    }

    /// Mean and sample standard error of each column of `rows`.
    fn mean_se(rows: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
        let r = rows.len() as f64;
        let d = rows[0].len();
        let mean: Vec<f64> = (0..d).map(|j| rows.iter().map(|x| x[j]).sum::<f64>() / r).collect();
        let se = (0..d)
            .map(|j| (rows.iter().map(|x| (x[j] - mean[j]).powi(2)).sum::<f64>() / (r - 1.0) / r).sqrt())
            .collect();
        (mean, se)
    }

    /// With process noise, each target finds its own fixed point: `u' = Kx'` gives the
    /// deterministic gain's `Q^K` (oracle at σ = 0), the SARSA target the exploring policy's
    /// `Q^π` (oracle at σ): the same `H`, different constants. Checked on the mean of 24
    /// independent evaluations against 4 sample standard errors; the two constants differ by
    /// far more than that, so swapping the targets fails.
    #[test]
    fn each_target_has_its_fixed_point_under_noise() {
        let mut p = LqrParams::new(one(0.9), one(1.0), one(1.0), one(0.1), 0.9);
        p.s0 = Some(one(1.0));
        p.w = Some(one(0.04));
        let lqr = Lqr::new(p).unwrap();
        let (k, sigma) = (-0.4, 0.5);
        for (target, oracle_sigma) in [(TargetAction::CurrentGain, 0.0), (TargetAction::Sampled, sigma)] {
            let cfg = BradtkeParams {
                sigma_explore: sigma,
                samples_per_iteration: 4000,
                rollout_length: 50,
                target_action: target,
                ..Default::default()
            };
            let rows: Vec<Vec<f64>> = (0..24)
                .map(|seed| {
                    let (h, c) = evaluate_once(cfg.clone(), &lqr, &[k], 100 + seed);
                    vec![h[0], h[1], h[3], c]
                })
                .collect();
            let (mean, se) = mean_se(&rows);
            let ev = lqr.evaluate(&one(k), &[oracle_sigma]).unwrap();
            let h = ev.h();
            let truth = [h.get(0, 0), h.get(0, 1), h.get(1, 1), ev.q0()];
            for j in 0..4 {
                eprintln!("{target:?} [{j}]: mean {:.5} se {:.2e} oracle {:.5}", mean[j], se[j], truth[j]);
                assert!((mean[j] - truth[j]).abs() <= 4.0 * se[j], "{target:?} entry {j}");
            }
            let other = lqr.evaluate(&one(k), &[sigma - oracle_sigma]).unwrap().q0();
            assert!((mean[3] - other).abs() > 20.0 * se[3], "the two constants must be distinguishable");
        }
    }

    /// Process noise `W = 0.01² I` on the 2-D system (σ = 1): the final gains of 16
    /// independent runs (6 improvements of 5000 samples each) are centred on `K*` within 4
    /// sample standard errors, and every run is within the documented tolerance of 5%
    /// (relative Frobenius error; the worst of the 16 measured 2.8%, the per-run standard
    /// error of a gain entry is ≈ 0.03 on `|K*| ≈ 3.6`).
    #[test]
    fn converges_under_process_noise() {
        let lqr = double_integrator(Some(Matrix::identity(2).scaled(0.01 * 0.01)));
        let k_star = lqr.optimal().unwrap().k;
        let cfg = BradtkeParams {
            sigma_explore: 1.0,
            samples_per_iteration: 5000,
            rollout_length: 50,
            gain_tolerance: 1e-12,
            ..Default::default()
        };
        let mut worst = 0.0f64;
        let gains: Vec<Vec<f64>> = (0..16)
            .map(|seed| {
                let mut l = BradtkeLearner::new(cfg.clone(), &lqr, &[-1.0, -1.0]).unwrap();
                let run = run_collecting(&mut l, &lqr, &mut Pcg64::new(500 + seed, 9), Budget::updates(6));
                assert_eq!(run.reason, Termination::UpdateBudget);
                worst = worst.max(rel_err(&run.gain, &k_star));
                run.gain
            })
            .collect();
        let (mean, se) = mean_se(&gains);
        eprintln!("noisy 2-D: mean {mean:?} se {se:?} K* {:?} worst rel err {worst:e}", k_star.as_slice());
        for j in 0..2 {
            assert!((mean[j] - k_star.as_slice()[j]).abs() <= 4.0 * se[j]);
        }
        assert!(worst <= 5e-2);
    }

    /// The recursive (RLS) critic agrees with the exact one on the same data up to a
    /// difference set by its regularization δ: negligible at δ = 1e-9, visible at δ = 10³.
    #[test]
    fn recursive_critic_agrees_with_exact_within_regularization() {
        let lqr = double_integrator(None);
        let k = [-1.0, -1.5];
        let base = BradtkeParams { samples_per_iteration: 100, rollout_length: 20, ..Default::default() };
        let (h_exact, _) = evaluate_once(base.clone(), &lqr, &k, 8);
        let scale = h_exact.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut diffs = Vec::new();
        for delta in [1e-9, 1e3] {
            let cfg = BradtkeParams { critic: QCritic::Recursive { delta }, ..base.clone() };
            let (h_rec, _) = evaluate_once(cfg, &lqr, &k, 8);
            diffs.push(max_abs_diff(&h_rec, &h_exact) / scale);
        }
        eprintln!("recursive vs exact, relative H difference at delta 1e-9, 1e3: {diffs:?}");
        assert!(diffs[0] <= 1e-6);
        assert!(diffs[1] >= 1e-3);
        // and the recursive learner converges to K* as well
        let cfg = BradtkeParams { critic: QCritic::Recursive { delta: 1e-9 }, ..base };
        let mut l = BradtkeLearner::new(cfg, &lqr, &k).unwrap();
        let run = run_collecting(&mut l, &lqr, &mut Pcg64::new(9, 9), budget());
        assert_eq!(run.reason, Termination::GainSettled);
        assert!(rel_err(&run.gain, &lqr.optimal().unwrap().k) <= 1e-3);
    }

    #[test]
    fn invalid_configs_are_typed_errors() {
        let lqr = double_integrator(None);
        let ok = BradtkeParams::default();
        assert!(BradtkeLearner::new(ok.clone(), &lqr, &[-1.0, -1.0]).is_ok());
        let name_of = |cfg: BradtkeParams| match BradtkeLearner::new(cfg, &lqr, &[-1.0, -1.0]) {
            Err(AlgoError::InvalidHyperparameter { name, .. }) => name,
            other => panic!("expected an invalid hyperparameter, got {other:?}"),
        };
        assert_eq!(name_of(BradtkeParams { sigma_explore: 0.0, ..ok.clone() }), "sigma_explore");
        assert_eq!(name_of(BradtkeParams { sigma_explore: -1.0, ..ok.clone() }), "sigma_explore");
        assert_eq!(name_of(BradtkeParams { sigma_explore: f64::NAN, ..ok.clone() }), "sigma_explore");
        // 3 coordinates of z: 6 monomials + 1 constant = 7 features
        assert_eq!(
            name_of(BradtkeParams { samples_per_iteration: 6, ..ok.clone() }),
            "samples_per_iteration"
        );
        assert!(
            BradtkeLearner::new(BradtkeParams { samples_per_iteration: 7, ..ok.clone() }, &lqr, &[0.0, 0.0])
                .is_ok()
        );
        // The iteration budget is the executor's: a zero budget makes no iteration.
        let mut none = BradtkeLearner::new(ok.clone(), &lqr, &[-1.0, -1.0]).unwrap();
        let run = run_collecting(&mut none, &lqr, &mut Pcg64::new(1, 2), Budget::updates(0));
        assert_eq!(run.reason, Termination::UpdateBudget);
        assert!(run.history.is_empty());
        assert_eq!(Learner::<Lqr>::progress(&none), Progress { steps: 0, updates: 0 });
        // An unlimited budget (no capacity reserved up front): the gain settles at once.
        let mut huge =
            BradtkeLearner::new(BradtkeParams { gain_tolerance: 1e300, ..ok.clone() }, &lqr, &[-1.0, -1.0])
                .unwrap();
        let run = run_collecting(&mut huge, &lqr, &mut rand_pcg::Pcg64::new(1, 2), Budget::default());
        assert_eq!(run.reason, Termination::GainSettled);
        assert_eq!(run.history.len(), 1);
        // A discrete environment cannot take Gaussian actions.
        let mdp = nac_env::DiscreteMdp::two_state(0.9).unwrap();
        assert!(matches!(
            BradtkeLearner::new(ok.clone(), &mdp, &[0.0]),
            Err(AlgoError::DimensionMismatch { found: 0, .. })
        ));
        assert_eq!(name_of(BradtkeParams { rollout_length: 0, ..ok.clone() }), "rollout_length");
        assert_eq!(name_of(BradtkeParams { gain_tolerance: 0.0, ..ok.clone() }), "gain_tolerance");
        assert_eq!(
            name_of(BradtkeParams { divergence_threshold: -1.0, ..ok.clone() }),
            "divergence_threshold"
        );
        assert_eq!(name_of(BradtkeParams { max_condition: f64::INFINITY, ..ok.clone() }), "max_condition");
        assert_eq!(
            name_of(BradtkeParams { critic: QCritic::Recursive { delta: 0.0 }, ..ok.clone() }),
            "delta"
        );
        assert_eq!(
            name_of(BradtkeParams { feature_scales: Some(vec![1.0, 0.0, 1.0]), ..ok.clone() }),
            "feature_scales"
        );
        assert!(matches!(
            BradtkeLearner::new(
                BradtkeParams { feature_scales: Some(vec![1.0; 2]), ..ok.clone() },
                &lqr,
                &[0.0; 2]
            ),
            Err(AlgoError::DimensionMismatch { what: "feature_scales", expected: 3, found: 2 })
        ));
        assert!(matches!(
            BradtkeLearner::new(ok.clone(), &lqr, &[0.0; 3]),
            Err(AlgoError::DimensionMismatch { expected: 2, found: 3, .. })
        ));
        assert!(matches!(BradtkeLearner::new(ok.clone(), &lqr, &[0.0, f64::NAN]), Err(AlgoError::Policy(_))));
        // γ ∈ [0, 1): the environment's discount is checked (γ = 0 is admissible)
        let mut p = LqrParams::new(one(1.0), one(1.0), one(1.0), one(0.1), 0.0);
        p.s0 = Some(one(1.0));
        let myopic = Lqr::new(p).unwrap();
        assert!(BradtkeLearner::new(ok.clone(), &myopic, &[0.0]).is_ok());
        struct Undiscounted;
        impl Environment for Undiscounted {
            fn state_dim(&self) -> usize {
                1
            }
            fn action_dim(&self) -> usize {
                1
            }
            fn discount(&self) -> f64 {
                1.0
            }
            fn reset<R: Rng + ?Sized>(&self, _: &mut R, x: &mut [f64]) {
                x[0] = 1.0;
            }
            fn step<R: Rng + ?Sized>(
                &self,
                x: &[f64],
                u: &[f64],
                _: &mut R,
                xn: &mut [f64],
            ) -> nac_env::Step {
                xn[0] = x[0] + u[0];
                nac_env::Step { reward: -x[0] * x[0], terminated: false, truncated: false }
            }
        }
        assert!(matches!(
            BradtkeLearner::new(ok, &Undiscounted, &[0.0]),
            Err(AlgoError::InvalidHyperparameter { name: "gamma", .. })
        ));
    }

    /// Bad starts end with a reason, never a panic: an unstable initial gain, and a system
    /// whose unstable mode no input reaches.
    #[test]
    fn unstable_or_uncontrollable_starts_diverge_by_name() {
        let lqr = double_integrator(None);
        let k_bad = [1.0, 1.0];
        assert!(lqr.scaled_radius(&mat(&[&k_bad])).unwrap() > 1.0);
        assert!(matches!(lqr.evaluate(&mat(&[&k_bad]), &[0.0]), Err(EnvError::UnstablePolicy { .. })));
        let mut l = BradtkeLearner::new(BradtkeParams::default(), &lqr, &k_bad).unwrap();
        let run = run_collecting(&mut l, &lqr, &mut Pcg64::new(1, 1), budget());
        assert!(matches!(run.reason, Termination::Diverged(_)), "{:?}", run.reason);
        assert!(run.history.is_empty());
        assert_eq!(run.gain, k_bad);

        // x₀' = 1.2 x₀ is not reachable from u: the Riccati equation has no stabilizing
        // solution, and the learner reports divergence instead of a gain.
        let mut p = LqrParams::new(
            mat(&[&[1.2, 0.0], &[0.0, 0.5]]),
            mat(&[&[0.0], &[1.0]]),
            Matrix::identity(2),
            one(0.1),
            0.95,
        );
        p.s0 = Some(Matrix::identity(2));
        let unc = Lqr::new(p).unwrap();
        assert!(unc.optimal().is_err());
        let mut l = BradtkeLearner::new(BradtkeParams::default(), &unc, &[0.0, -0.3]).unwrap();
        let run = run_collecting(&mut l, &unc, &mut Pcg64::new(2, 1), budget());
        assert!(matches!(run.reason, Termination::Diverged(_)), "{:?}", run.reason);

        // an uncontrollable but stable mode that the data cannot excite (fixed start, no
        // noise on it): the critic's system is singular, reported as a critic error
        let mut p = LqrParams::new(
            mat(&[&[0.5, 0.0], &[0.0, 0.5]]),
            mat(&[&[0.0], &[1.0]]),
            Matrix::identity(2),
            one(0.1),
            0.95,
        );
        p.mu0 = Some(vec![0.0, 1.0]);
        let unexcited = Lqr::new(p).unwrap();
        let mut l = BradtkeLearner::new(BradtkeParams::default(), &unexcited, &[0.0, -0.3]).unwrap();
        let run = run_collecting(&mut l, &unexcited, &mut Pcg64::new(3, 1), budget());
        assert!(matches!(run.reason, Termination::Error(AlgoError::Critic(_))), "{:?}", run.reason);
    }

    /// **An identity of the LQR oracle** on the cart-pole (see the proptest below): one step
    /// along the oracle's exact natural gradient with `α = 1/(2σ²h)` is the oracle's greedy
    /// gain, both built from the same `P`.
    #[test]
    fn identity_nac_step_equals_greedy_gain_cartpole() {
        let cp = CartPoleLinear::peters2003();
        let mut worst = 0.0f64;
        for (factors, sigma) in [([0.3, -0.3, 0.3, 0.3], 0.5), ([-0.2, 0.1, 0.4, -0.1], 0.1), ([0.0; 4], 1.0)]
        {
            let k = perturbed(cp.lqr(), &factors);
            let ev = cp.lqr().evaluate(&mat(&[&k]), &[sigma]).unwrap();
            let nac = bradtke_step_from_natural_gradient(&ev).unwrap();
            let greedy = greedy_gain(cp.lqr(), &ev).unwrap();
            worst = worst.max(max_abs_diff(nac.as_slice(), greedy.as_slice()));
        }
        eprintln!("cart-pole: max |k + alpha w_k - greedy| = {worst:e}");
        assert!(worst <= 1e-8);
        // σ = 0 has no natural gradient; multi-input is refused by name
        let ev = cp.lqr().evaluate(&mat(&[&perturbed(cp.lqr(), &[0.0; 4])]), &[0.0]).unwrap();
        assert!(matches!(
            bradtke_step_from_natural_gradient(&ev),
            Err(AlgoError::InvalidHyperparameter { name: "sigma", .. })
        ));
        // a σ so small that 2σ²h underflows: the step would be infinite
        if let Ok(ev) = cp.lqr().evaluate(&mat(&[&perturbed(cp.lqr(), &[0.0; 4])]), &[1e-200]) {
            assert_eq!(
                bradtke_step_size(&ev),
                Err(AlgoError::NonFinite { what: "Bradtke step size 1/(2 sigma^2 h)" })
            );
        }
        let lqr2 = Lqr::new(LqrParams::new(
            Matrix::identity(2).scaled(0.5),
            Matrix::identity(2),
            Matrix::identity(2),
            Matrix::identity(2),
            0.9,
        ))
        .unwrap();
        let ev = lqr2.evaluate(&Matrix::zeros(2, 2), &[0.3, 0.3]).unwrap();
        assert!(matches!(bradtke_step_size(&ev), Err(AlgoError::DimensionMismatch { .. })));
    }

    /// A random single-input system `(A, b)` with `A` of spectral radius below 1 (scaled),
    /// `Q = diag(q)`, `R = r`, a random gain `k` kept only if discounted-stable.
    fn random_system() -> impl Strategy<Value = (Lqr, Vec<f64>, f64)> {
        (1usize..=4).prop_flat_map(|n| {
            (
                proptest::collection::vec(-1.0f64..1.0, n * n),
                proptest::collection::vec(-1.0f64..1.0, n),
                proptest::collection::vec(0.1f64..2.0, n),
                0.05f64..2.0,
                0.5f64..0.99,
                proptest::collection::vec(-0.5f64..0.5, n),
                0.05f64..1.5,
            )
                .prop_filter_map("discounted-stable gain", move |(a, b, q, r, g, k, sigma)| {
                    let mut a = Matrix::from_row_major(n, n, a).ok()?;
                    let rho = nac_linalg::spectral_radius(&a).ok()?;
                    if rho > 0.9 {
                        a = a.scaled(0.9 / rho);
                    }
                    let b = Matrix::from_row_major(n, 1, b).ok()?;
                    let mut p = LqrParams::new(a, b, Matrix::from_diag(&q), one(r), g);
                    p.s0 = Some(Matrix::identity(n));
                    let lqr = Lqr::new(p).ok()?;
                    let km = Matrix::from_row_major(1, n, k.clone()).ok()?;
                    (lqr.scaled_radius(&km).ok()? < 0.98).then_some((lqr, k, sigma))
                })
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        /// **An identity of the LQR oracle**, not a measurement: `k + αw_k` with
        /// `α = 1/(2σ²h)` and the oracle's `w_k = −2σ²(γAᵀPb + hk)` equals the oracle's greedy
        /// gain `−h⁻¹γbᵀPA` by algebra (both are built from the same `P`), so this checks the
        /// two code paths agree to rounding on random stable single-input systems. The
        /// measured Section 4.2 claim compares *sampled* estimates (`sec4.bradtke_step` of
        /// `cargo xtask reproduce`).
        #[test]
        fn identity_nac_step_equals_greedy_gain_in_the_oracle((lqr, k, sigma) in random_system()) {
            let km = Matrix::from_row_major(1, k.len(), k.clone()).unwrap();
            let ev = lqr.evaluate(&km, &[sigma]).unwrap();
            let nac = bradtke_step_from_natural_gradient(&ev).unwrap();
            let greedy = greedy_gain(&lqr, &ev).unwrap();
            let diff = max_abs_diff(nac.as_slice(), greedy.as_slice());
            prop_assert!(diff <= 1e-8, "diff {diff:e}: {:?} vs {:?}", nac, greedy);
            // the step is not trivial: it moves k by as much as k's distance to the optimum's
            // greedy improvement, unless k is already (nearly) optimal
            let k_star = lqr.optimal().unwrap().k;
            let off = max_abs_diff(&k, k_star.as_slice());
            let moved = max_abs_diff(&k, nac.as_slice());
            prop_assert!(off < 1e-6 || moved > 1e-3 * off, "moved {moved:e} with k {off:e} from k*");
        }
    }
}
