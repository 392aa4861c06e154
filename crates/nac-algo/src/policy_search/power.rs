//! PoWER, Policy learning by Weighting Exploration with the Returns (Kober & Peters, *Policy
//! search for motor primitives in robotics*, NIPS 2008; Machine Learning 84, 2011), in its
//! parameter-space form: one Gaussian perturbation of the parameter vector per episode.
//!
//! # The update
//!
//! PoWER is an EM-style (reward-weighted) update: the new mean is the average of the
//! explored parameters weighted by (non-negative) returns, over the best rollouts seen so far.
//! Per update, with the policy `θ̃ ~ N(μ, diag σ²)` ([`GaussianParameters`]):
//!
//! 1. draw `rollouts_per_update` perturbations `θ̃_e = μ + σ ∘ z_e` and evaluate each by one
//!    episode (return `R_e`, undiscounted);
//! 2. add them to a memory and keep the `n_best` episodes with the highest returns seen so
//!    far (Kober & Peters' importance sampling over past rollouts: old rollouts stay in play as
//!    long as they rank among the best);
//! 3. re-express every kept rollout relative to the *current* mean, `ε_e = θ̃_e − μ`, weight it
//!    by `q_e = T(R_e) ≥ 0` and step
//!    ```text
//!    μ ← μ + Σ_e q_e ε_e / Σ_e q_e                      (MLJ 2011, Eq. 9 with diagonal Σ)
//!    σ_i² ← Σ_e q_e ε_{e,i}² / Σ_e q_e   (optional, the reward-weighted variance; ≥ sigma_min²)
//!    ```
//!
//! # Why the returns are transformed
//!
//! The EM derivation treats the return as an improper probability: it needs `q ≥ 0`, and
//! the update is only as good as the weights' *relative* sizes. Motor-task returns are negative
//! costs, so they are mapped by a [`ReturnTransform`] over the kept rollouts:
//!
//! - [`ReturnTransform::Exponential`] (the default): `q = exp(β (R − R_max)/(R_max − R_min))`
//!   — positive, 1 for the best rollout and `e^{−β}` for the worst kept one, invariant to any
//!   positive affine change of the returns (so one `β` fits tasks whose costs differ by orders
//!   of magnitude); the softmax weighting of the later reward-weighted methods (PI², the
//!   "exponential transformation" Kober & Peters use on the ball-in-a-cup task).
//! - [`ReturnTransform::Shift`]: `q = R − R_min` — PoWER's linear weighting made non-negative
//!   (the worst kept rollout gets weight 0); invariant to a shift of the returns, scaled with
//!   them.
//!
//! If every kept return is equal, every weight is 1 (the plain average).
//!
//! ```
//! use nac_algo::{Learner, Pcg64, Power, PowerParams};
//! use nac_env::{BlackBox, TestFunction};
//! use nac_policy::{GaussianParameters, SigmaMode};
//! let env = BlackBox::new(TestFunction::Sphere, 3).unwrap();
//! let policy = GaussianParameters::new(1, &[1.0; 3], &[0.3; 3], SigmaMode::Fixed).unwrap();
//! let mut power = Power::new(PowerParams::default(), &env, policy).unwrap();
//! let mut rng = Pcg64::new(2, 2);
//! for _ in 0..30 {
//!     power.next_update(&env, &mut rng, usize::MAX).unwrap();
//! }
//! assert!(env.value(power.mean()) < 0.1 * env.value(&[1.0; 3]));
//! ```

use crate::error::{AlgoError, check_positive};
use crate::learner::{Iteration, Learner, Progress, UpdateReport, check_env_dims};
use nac_env::Environment;
use nac_linalg::norm2;
use nac_policy::{GaussianParameters, Policy};
use rand::Rng;

/// How PoWER turns returns into non-negative weights (module docs for why).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ReturnTransform {
    /// `q = exp(β (R − R_max)/(R_max − R_min))` over the kept rollouts.
    Exponential {
        /// The selectivity `β > 0` (the worst kept rollout weighs `e^{−β}`).
        beta: f64,
    },
    /// `q = R − R_min` over the kept rollouts.
    Shift,
}

impl Default for ReturnTransform {
    /// `Exponential { beta: 5.0 }`.
    fn default() -> Self {
        Self::Exponential { beta: 5.0 }
    }
}

/// Hyperparameters of [`Power`], checked by [`Power::new`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PowerParams {
    /// New rollouts (perturbations) per update (≥ 1).
    pub rollouts_per_update: usize,
    /// The number of best rollouts kept over the run and used in the update (≥ 1).
    pub n_best: usize,
    /// The returns' transform to non-negative weights.
    pub transform: ReturnTransform,
    /// Whether σ follows the reward-weighted variance (else σ stays the policy's).
    pub adapt_sigma: bool,
    /// The floor of an adapted σ (> 0).
    pub sigma_min: f64,
    /// The longest episode (steps per evaluation, ≥ 1): an evaluation stops at a termination,
    /// a truncation or this many steps.
    pub max_episode_steps: usize,
}

impl Default for PowerParams {
    /// 10 rollouts per update, the best 10 kept, the exponential transform with `β = 5`, σ
    /// fixed, `sigma_min = 1e-8`, episodes of at most 10⁶ steps.
    fn default() -> Self {
        Self {
            rollouts_per_update: 10,
            n_best: 10,
            transform: ReturnTransform::default(),
            adapt_sigma: false,
            sigma_min: 1e-8,
            max_episode_steps: 1_000_000,
        }
    }
}

impl PowerParams {
    /// Checks every field.
    ///
    /// Errors: [`AlgoError::InvalidHyperparameter`] naming `rollouts_per_update`, `n_best`,
    /// `beta`, `sigma_min` or `max_episode_steps`.
    pub fn validate(&self) -> Result<(), AlgoError> {
        for (name, v) in [("rollouts_per_update", self.rollouts_per_update), ("n_best", self.n_best)] {
            if v == 0 {
                return Err(AlgoError::InvalidHyperparameter { name, reason: "must be at least 1".into() });
            }
        }
        if let ReturnTransform::Exponential { beta } = self.transform {
            check_positive("beta", beta)?;
        }
        check_positive("sigma_min", self.sigma_min)?;
        check_max_episode_steps(self.max_episode_steps)
    }
}

/// What one PoWER update did.
#[derive(Debug, Clone, PartialEq)]
pub struct PowerUpdate {
    /// Updates so far, this one included.
    pub update: usize,
    /// The mean return of this update's new rollouts.
    pub mean_return: f64,
    /// The best return seen so far (the top of the memory).
    pub best_return: f64,
    /// `‖μ_new − μ_old‖`.
    pub mean_step: f64,
    /// Rollouts in the update (`min(n_best, rollouts seen)`).
    pub kept: usize,
    /// Evaluations (episodes) so far.
    pub evaluations: usize,
}

impl UpdateReport for PowerUpdate {
    /// `‖Δμ‖`.
    fn step_norm(&self) -> Option<f64> {
        Some(self.mean_step)
    }
    /// The mean return of the update's new rollouts.
    fn estimated_j(&self) -> Option<f64> {
        Some(self.mean_return)
    }
}

/// PoWER over a [`GaussianParameters`] policy on any environment whose action is the
/// parameter vector (module docs). A [`Learner`]: one update per batch of rollouts.
#[derive(Debug, Clone)]
pub struct Power {
    params: PowerParams,
    policy: GaussianParameters,
    d: usize,
    /// The memory: `cap` parameter vectors (row-major) and their returns, the first `len`
    /// in use, best first after an update.
    memory: Vec<f64>,
    spare: Vec<f64>,
    returns: Vec<f64>,
    spare_returns: Vec<f64>,
    len: usize,
    order: Vec<usize>,
    weights: Vec<f64>,
    theta: Vec<f64>,
    new_mean: Vec<f64>,
    new_sigma: Vec<f64>,
    episode: EpisodeBuffers,
    updates: usize,
    steps: usize,
    evaluations: usize,
    #[cfg(test)]
    flip_returns: bool,
}

impl Power {
    /// PoWER from `policy` (its mean and σ are the start) on `env`.
    ///
    /// Errors: invalid params ([`PowerParams::validate`]); a policy of other state or action
    /// dimensions than the environment ([`AlgoError::DimensionMismatch`]).
    pub fn new<E: Environment + ?Sized>(
        params: PowerParams,
        env: &E,
        policy: GaussianParameters,
    ) -> Result<Self, AlgoError> {
        params.validate()?;
        crate::error::check_dim("policy state dimension", env.state_dim(), policy.state_dim())?;
        crate::error::check_dim("policy action dimension", env.action_dim(), policy.action_dim())?;
        let d = policy.action_dim();
        let cap = params.n_best + params.rollouts_per_update;
        Ok(Self {
            params,
            d,
            memory: vec![0.0; cap * d],
            spare: vec![0.0; cap * d],
            returns: vec![0.0; cap],
            spare_returns: vec![0.0; cap],
            len: 0,
            order: (0..cap).collect(),
            weights: vec![0.0; cap],
            theta: vec![0.0; d],
            new_mean: vec![0.0; d],
            new_sigma: policy.sigmas().to_vec(),
            episode: EpisodeBuffers::new(env),
            policy,
            updates: 0,
            steps: 0,
            evaluations: 0,
            #[cfg(test)]
            flip_returns: false,
        })
    }

    /// The current mean `μ`.
    pub fn mean(&self) -> &[f64] {
        self.policy.mean()
    }

    /// The current exploration σ.
    pub fn sigmas(&self) -> &[f64] {
        self.policy.sigmas()
    }

    /// The hyperparameters.
    pub fn params(&self) -> &PowerParams {
        &self.params
    }

    /// Updates so far.
    pub fn updates(&self) -> usize {
        self.updates
    }

    /// The kept rollouts' returns, best first.
    pub fn kept_returns(&self) -> &[f64] {
        &self.returns[..self.len]
    }

    /// A fault for the test that shows the improvement check can fail: the returns' sign
    /// flipped in the weights (the update then seeks the worst rollouts).
    #[cfg(test)]
    pub(crate) fn flip_returns(&mut self) {
        self.flip_returns = true;
    }

    fn ranked_return(&self, r: f64) -> f64 {
        #[cfg(test)]
        if self.flip_returns {
            return -r;
        }
        r
    }
}

impl<E: Environment + ?Sized> Learner<E> for Power {
    type Policy = GaussianParameters;
    type Update = PowerUpdate;

    /// One update from `rollouts_per_update` new rollouts and the memory (module docs); the
    /// step allowance is not checked mid-batch.
    ///
    /// Errors: the environment's dimensions differ from construction
    /// ([`AlgoError::DimensionMismatch`]); a non-finite reward, return or next state
    /// ([`AlgoError::NonFinite`]; the memory and policy are unchanged then).
    fn next_update<R: Rng + ?Sized>(
        &mut self,
        env: &E,
        rng: &mut R,
        _max_steps: usize,
    ) -> Result<Iteration<PowerUpdate>, AlgoError> {
        let d = self.d;
        check_env_dims(env, self.episode.state_dim(), d)?;
        let (start, batch) = (self.len, self.params.rollouts_per_update);
        let mut steps = 0;
        let mut batch_sum = 0.0;
        for e in start..start + batch {
            self.policy.sample(&self.episode.x[..], rng, &mut self.theta);
            let (ret, len) =
                episode_return(env, rng, &self.theta, self.params.max_episode_steps, &mut self.episode)?;
            self.memory[e * d..(e + 1) * d].copy_from_slice(&self.theta);
            self.returns[e] = ret;
            batch_sum += ret;
            steps += len;
        }
        self.steps += steps;
        self.evaluations += batch;
        // rank everything seen and keep the best n_best, best first
        let total = start + batch;
        let keep = total.min(self.params.n_best);
        let order = &mut self.order[..total];
        for (i, o) in order.iter_mut().enumerate() {
            *o = i;
        }
        {
            let returns = &self.returns;
            #[cfg(test)]
            let flip = self.flip_returns;
            #[cfg(not(test))]
            let flip = false;
            let key = |i: usize| if flip { -returns[i] } else { returns[i] };
            order.sort_unstable_by(|&a, &b| key(b).total_cmp(&key(a)).then(a.cmp(&b)));
        }
        for (slot, &i) in order[..keep].iter().enumerate() {
            self.spare[slot * d..(slot + 1) * d].copy_from_slice(&self.memory[i * d..(i + 1) * d]);
            self.spare_returns[slot] = self.returns[i];
        }
        std::mem::swap(&mut self.memory, &mut self.spare);
        std::mem::swap(&mut self.returns, &mut self.spare_returns);
        self.len = keep;
        // weights over the kept rollouts
        let r_max = self.ranked_return(self.returns[0]);
        let r_min = self.ranked_return(self.returns[keep - 1]);
        let range = r_max - r_min;
        for k in 0..keep {
            let r = self.ranked_return(self.returns[k]);
            self.weights[k] = if range > 0.0 {
                match self.params.transform {
                    ReturnTransform::Exponential { beta } => (beta * (r - r_max) / range).exp(),
                    ReturnTransform::Shift => r - r_min,
                }
            } else {
                1.0
            };
        }
        let q_sum: f64 = self.weights[..keep].iter().sum();
        // μ ← μ + Σ q ε / Σ q, σ² ← Σ q ε² / Σ q, with ε relative to the current mean
        let mean = self.policy.mean();
        self.new_mean.fill(0.0);
        self.new_sigma.fill(0.0);
        for k in 0..keep {
            let q = self.weights[k] / q_sum;
            for i in 0..d {
                let eps = self.memory[k * d + i] - mean[i];
                self.new_mean[i] += q * eps;
                self.new_sigma[i] += q * eps * eps;
            }
        }
        let mean_step = norm2(&self.new_mean);
        for i in 0..d {
            self.new_mean[i] += mean[i];
        }
        self.policy.set_mean(&self.new_mean)?;
        if self.params.adapt_sigma {
            for s in self.new_sigma.iter_mut() {
                *s = s.sqrt().clamp(self.params.sigma_min, nac_policy::MAX_SIGMA);
            }
            self.policy.set_sigmas(&self.new_sigma)?;
        }
        self.updates += 1;
        Ok(Iteration::updated(PowerUpdate {
            update: self.updates,
            mean_return: batch_sum / batch as f64,
            best_return: self.returns[0],
            mean_step,
            kept: keep,
            evaluations: self.evaluations,
        }))
    }

    fn progress(&self) -> Progress {
        Progress { steps: self.steps, updates: self.updates }
    }

    fn policy(&self) -> &GaussianParameters {
        &self.policy
    }
}

/// The state buffers of one evaluation, sized at construction.
#[derive(Debug, Clone)]
pub(crate) struct EpisodeBuffers {
    x: Vec<f64>,
    x_next: Vec<f64>,
}

impl EpisodeBuffers {
    pub(crate) fn new<E: Environment + ?Sized>(env: &E) -> Self {
        Self { x: vec![0.0; env.state_dim()], x_next: vec![0.0; env.state_dim()] }
    }

    pub(crate) fn state_dim(&self) -> usize {
        self.x.len()
    }
}

/// One evaluation of the parameter vector `theta` (the action of every step): `env.reset`,
/// then steps until a termination, a truncation or `max_steps`; returns the undiscounted
/// return `Σ r_t` and the number of steps. Allocation-free.
///
/// Errors: [`AlgoError::NonFinite`] for a non-finite start state, reward, next state or
/// return (e.g. a NaN action).
pub(crate) fn episode_return<E, R>(
    env: &E,
    rng: &mut R,
    theta: &[f64],
    max_steps: usize,
    buf: &mut EpisodeBuffers,
) -> Result<(f64, usize), AlgoError>
where
    E: Environment + ?Sized,
    R: Rng + ?Sized,
{
    let EpisodeBuffers { x, x_next } = buf;
    env.reset(rng, x);
    if x.iter().any(|v| !v.is_finite()) {
        return Err(AlgoError::NonFinite { what: "start state of an evaluation" });
    }
    let (mut ret, mut t) = (0.0, 0);
    loop {
        let step = env.step(x, theta, rng, x_next);
        if !step.reward.is_finite() {
            return Err(AlgoError::NonFinite { what: "reward of an evaluation step" });
        }
        ret += step.reward;
        t += 1;
        if step.terminated || step.truncated || t >= max_steps {
            break;
        }
        if x_next.iter().any(|v| !v.is_finite()) {
            return Err(AlgoError::NonFinite { what: "next state of an evaluation step" });
        }
        std::mem::swap(x, x_next);
    }
    if !ret.is_finite() {
        return Err(AlgoError::NonFinite { what: "return of an evaluation" });
    }
    Ok((ret, t))
}

/// Checks `max_episode_steps ≥ 1`.
pub(crate) fn check_max_episode_steps(v: usize) -> Result<(), AlgoError> {
    if v == 0 {
        return Err(AlgoError::InvalidHyperparameter {
            name: "max_episode_steps",
            reason: "must be at least 1".into(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests;
