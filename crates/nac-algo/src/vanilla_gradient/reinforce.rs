//! Sample-based vanilla policy gradients: episodic REINFORCE and GPOMDP, each with and
//! without the variance-optimal baseline (Peters & Schaal 2008, "Reinforcement learning of
//! motor skills with policy gradients", Neural Networks 21, Eq. 12–16; Williams 1992;
//! Baxter & Bartlett 2001), and a learner that ascends the estimate.
//!
//! # What is estimated
//!
//! The gradient `∇_θ J` of the **unnormalized** return `J = E Σ_t γ^t r_t` (multiply by
//! `1 − γ` for the paper's `∇J_norm`, Eq. 2 and 4), the quantity `nac_env`'s LQR oracle calls
//! `grad_j`. Rollouts start from `env.reset` and follow the policy; a
//! [`Horizon`] says when they stop and how rewards are weighted:
//!
//! - [`Horizon::Geometric`]: after every step the rollout stops with probability `1 − γ`
//!   (independently of everything else), and rewards are summed **undiscounted**,
//!   `R = Σ_{t<T} r_t`. Since `P(T > t) = γ^t`, `E[R] = J` exactly, and because the stopping
//!   does not depend on θ, the likelihood-ratio estimators below are **exactly unbiased** for
//!   `∇J` (up to the cap `max_steps`, which biases by at most a `γ^max_steps` tail). This is
//!   the default to prefer.
//! - [`Horizon::Fixed`]`(H)`: `H` steps with discounted rewards `R = Σ_{t<H} γ^t r_t`. This
//!   estimates the gradient of the truncated objective `J_H`; the bias relative to `∇J` is
//!   the gradient of the tail `γ^H E[V(x_H)]`, of order `γ^H`: choose `H` with `γ^H` far below
//!   the standard error.
//!
//! In both cases write `ω_t` for the reward weight (`1` or `γ^t`), `ψ_t = ∇_θ log π(u_t|x_t)`
//! for the score, `s = Σ_{t<T} ψ_t` for the summed score, `c_t = Σ_{s≤t} ψ_s` for the
//! cumulative one, and let `e = 1…N` index rollouts. Per component `k`:
//!
//! - REINFORCE: `g_k = ⟨s_k (R − b_k)⟩`; variance-optimal constant baseline
//!   `b_k = ⟨s_k² R⟩ / ⟨s_k²⟩` (Peters & Schaal 2008, Eq. 13–14).
//! - GPOMDP: `g_k = ⟨Σ_t c_{t,k} (ω_t r_t − b_{t,k})⟩`; variance-optimal time-dependent
//!   baseline `b_{t,k} = ⟨c_{t,k}² ω_t r_t⟩ / ⟨c_{t,k}²⟩`, the averages taken over the rollouts
//!   still running at `t` (Peters & Schaal 2008, Eq. 15–16). A rollout stopped before `t`
//!   contributes neither `r_t` nor `b_t`.
//!
//! `⟨·⟩` is the average over the batch. The baselines are estimated from the same batch (as
//! in the paper), which adds an `O(1/N)` bias, small against the `O(1/√N)` standard error.
//! Standard errors are per component, `sd_e(g_{e,k})/√N` over the per-rollout terms with the
//! baseline held at its estimate.
//!
//! # Rollouts
//!
//! A termination ends the rollout (no reward follows). A truncation (e.g. the cart-pole
//! leaving its admissible region) is part of the continuing process: the state is redrawn by
//! `env.reset` and the rollout goes on, matching the objective of the continuing task. The
//! per-step loop does not allocate: every buffer is sized at construction.

use crate::error::{AlgoError, check_dim, check_discrete_fit, check_positive};
use nac_env::Environment;
use nac_linalg::norm2;
use nac_policy::Policy;
use rand::{Rng, RngExt};

/// When a rollout stops and how its rewards are weighted (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Horizon {
    /// Exactly `H` steps (fewer on a termination), rewards weighted by `γ^t`: unbiased for
    /// the truncated objective `J_H`, biased by `O(γ^H)` for `J`.
    Fixed(usize),
    /// Stop with probability `1 − γ` after every step, rewards unweighted: unbiased for `J`.
    /// `max_steps` caps the length (a rollout reaching it is counted as capped); the bias is
    /// below the tail `γ^max_steps`.
    Geometric {
        /// The cap on a rollout's length (≥ 1).
        max_steps: usize,
    },
}

impl Horizon {
    /// The longest a rollout can be.
    pub fn max_len(&self) -> usize {
        match *self {
            Horizon::Fixed(h) => h,
            Horizon::Geometric { max_steps } => max_steps,
        }
    }

    /// The expected length of a rollout when nothing terminates it: `H`, or
    /// `min(max_steps, 1/(1 − γ))` for geometric rollouts (`max_steps` when `γ ≥ 1`, which
    /// never stops a rollout early).
    pub fn expected_len(&self, gamma: f64) -> f64 {
        match *self {
            Horizon::Fixed(h) => h as f64,
            Horizon::Geometric { max_steps } if gamma < 1.0 => (1.0 / (1.0 - gamma)).min(max_steps as f64),
            Horizon::Geometric { max_steps } => max_steps as f64,
        }
    }

    /// Checks `H ≥ 1` or `max_steps ≥ 1`.
    pub fn validate(&self) -> Result<(), AlgoError> {
        if self.max_len() == 0 {
            return Err(AlgoError::InvalidHyperparameter {
                name: "horizon",
                reason: "must be at least 1 step".into(),
            });
        }
        Ok(())
    }
}

/// The largest `max_len · dim θ` that GPOMDP with the variance-optimal baseline may
/// preallocate for its per-step scores (`2^24` entries: 512 MiB for the per-time sums, 128
/// MiB for the trajectory; e.g. `max_steps = 10⁶` with `dim θ = 16`). Larger horizons are
/// refused at construction instead of overflowing or exhausting memory.
pub const MAX_PER_STEP_SCORES: usize = 1 << 24;

/// What a finished rollout reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct RolloutEnd {
    /// Number of steps taken.
    pub len: usize,
    /// Whether a geometric rollout was cut by `max_steps`.
    pub capped: bool,
}

/// Caller-owned buffers for [`rollout`].
#[derive(Debug, Clone)]
pub(crate) struct RolloutScratch {
    x: Vec<f64>,
    x_next: Vec<f64>,
    u: Vec<f64>,
    psi: Vec<f64>,
}

impl RolloutScratch {
    pub(crate) fn new(state_dim: usize, action_dim: usize, num_params: usize) -> Self {
        Self {
            x: vec![0.0; state_dim],
            x_next: vec![0.0; state_dim],
            u: vec![0.0; action_dim],
            psi: vec![0.0; num_params],
        }
    }
}

/// Runs one rollout of `policy` on `env`, calling `on_step(t, ω_t, ψ_t, r_t)` after every
/// step (`ω_t = γ^t` for a fixed horizon, 1 for a geometric one). Allocation-free.
///
/// Errors: [`AlgoError::NonFinite`] if a start state, a reward, a next state or the score is
/// not finite (a state that blew up under an unstable gain, a user environment returning NaN).
pub(crate) fn rollout<E, P, R, F>(
    env: &E,
    policy: &P,
    horizon: Horizon,
    scratch: &mut RolloutScratch,
    rng: &mut R,
    mut on_step: F,
) -> Result<RolloutEnd, AlgoError>
where
    E: Environment + ?Sized,
    P: Policy + ?Sized,
    R: Rng + ?Sized,
    F: FnMut(usize, f64, &[f64], f64),
{
    let gamma = env.discount();
    let RolloutScratch { x, x_next, u, psi } = scratch;
    let start_finite = |x: &[f64]| match x.iter().all(|v| v.is_finite()) {
        true => Ok(()),
        false => Err(AlgoError::NonFinite { what: "start state of a rollout" }),
    };
    env.reset(rng, x);
    start_finite(x)?;
    let mut weight = 1.0;
    let mut t = 0;
    loop {
        policy.sample(x, rng, u);
        policy.score(x, u, psi);
        let step = env.step(x, u, rng, x_next);
        if !step.reward.is_finite() {
            return Err(AlgoError::NonFinite { what: "reward of a rollout step" });
        }
        if !step.terminated && x_next.iter().any(|v| !v.is_finite()) {
            return Err(AlgoError::NonFinite { what: "next state of a rollout step" });
        }
        if psi.iter().any(|p| !p.is_finite()) {
            return Err(AlgoError::NonFinite { what: "score of a rollout step" });
        }
        on_step(t, weight, psi, step.reward);
        t += 1;
        if step.terminated {
            return Ok(RolloutEnd { len: t, capped: false });
        }
        if step.truncated {
            env.reset(rng, x);
            start_finite(x)?;
        } else {
            std::mem::swap(x, x_next);
        }
        match horizon {
            Horizon::Fixed(h) => {
                if t >= h {
                    return Ok(RolloutEnd { len: t, capped: false });
                }
                weight *= gamma;
            }
            Horizon::Geometric { max_steps } => {
                if rng.random::<f64>() >= gamma {
                    return Ok(RolloutEnd { len: t, capped: false });
                }
                if t >= max_steps {
                    return Ok(RolloutEnd { len: t, capped: true });
                }
            }
        }
    }
}

/// Refuses, before it starts, an update whose batch of `rollouts` rollouts is expected to
/// take more environment steps than the whole step budget, `taken + max_steps` (the
/// executor passes what is left of the budget as `max_steps`). A batch smaller than the
/// budget may overrun its last part by less than one batch.
///
/// Errors: [`AlgoError::InvalidHyperparameter`] naming `rollouts_per_update`, with the
/// batch's expected size and the budget.
pub(crate) fn check_batch_fits(
    horizon: Horizon,
    gamma: f64,
    rollouts: usize,
    taken: usize,
    max_steps: usize,
) -> Result<(), AlgoError> {
    let budget = taken.saturating_add(max_steps);
    if budget == usize::MAX {
        return Ok(());
    }
    let expected = rollouts as f64 * horizon.expected_len(gamma);
    if expected > budget as f64 {
        return Err(AlgoError::InvalidHyperparameter {
            name: "rollouts_per_update",
            reason: format!(
                "one update takes about {expected:.0} steps ({rollouts} rollouts of about {:.0} steps, \
                 horizon {horizon:?}, gamma {gamma}), more than the whole step budget of {budget}: \
                 give a larger budget, fewer rollouts or a shorter horizon",
                horizon.expected_len(gamma)
            ),
        });
    }
    Ok(())
}

/// What the batch estimators (REINFORCE/GPOMDP here, [episodic NAC](crate::episodic_nac))
/// share: the horizon, the dimensions fixed at construction, the rollout buffers and the
/// step counts of the current batch.
#[derive(Debug, Clone)]
pub(crate) struct RolloutBatch {
    horizon: Horizon,
    state_dim: usize,
    action_dim: usize,
    d: usize,
    scratch: RolloutScratch,
    /// Environment steps of the batch so far.
    pub(crate) steps: usize,
    /// Geometric rollouts of the batch cut by `max_steps`.
    pub(crate) capped: usize,
}

impl RolloutBatch {
    /// Validates the horizon and the policy's dimensions against `env`, and sizes the buffers.
    pub(crate) fn new<E, P>(horizon: Horizon, env: &E, policy: &P) -> Result<Self, AlgoError>
    where
        E: Environment + ?Sized,
        P: Policy + ?Sized,
    {
        horizon.validate()?;
        check_dim("policy state dimension", env.state_dim(), policy.state_dim())?;
        check_dim("policy action dimension", env.action_dim(), policy.action_dim())?;
        check_discrete_fit(env, policy)?;
        let d = policy.num_params();
        Ok(Self {
            horizon,
            state_dim: env.state_dim(),
            action_dim: env.action_dim(),
            d,
            scratch: RolloutScratch::new(env.state_dim(), env.action_dim(), d),
            steps: 0,
            capped: 0,
        })
    }

    /// `dim θ`.
    pub(crate) fn num_params(&self) -> usize {
        self.d
    }

    /// Starts a batch: checks that `env` and the policy have the dimensions of construction
    /// (state, action, θ, and on a discrete environment the same actions and states), and
    /// zeroes the step counts. `O(1)`.
    pub(crate) fn begin<E, P>(&mut self, env: &E, policy: &P) -> Result<(), AlgoError>
    where
        E: Environment + ?Sized,
        P: Policy + ?Sized,
    {
        check_dim("environment state dimension", self.state_dim, env.state_dim())?;
        check_dim("environment action dimension", self.action_dim, env.action_dim())?;
        check_dim("policy parameters", self.d, policy.num_params())?;
        self.check_policy_dims(policy)?;
        check_discrete_fit(env, policy)?;
        (self.steps, self.capped) = (0, 0);
        Ok(())
    }

    /// Checks the policy's state and action dimensions against construction.
    pub(crate) fn check_policy_dims<P: Policy + ?Sized>(&self, policy: &P) -> Result<(), AlgoError> {
        check_dim("policy state dimension", self.state_dim, policy.state_dim())?;
        check_dim("policy action dimension", self.action_dim, policy.action_dim())
    }

    /// One [`rollout`] of the batch; returns its return `R = Σ_t ω_t r_t` (accumulated before
    /// `on_step` sees each step) and its end, and adds it to the step counts.
    ///
    /// Errors: those of [`rollout`]; a non-finite return.
    pub(crate) fn rollout<E, P, R, F>(
        &mut self,
        env: &E,
        policy: &P,
        rng: &mut R,
        mut on_step: F,
    ) -> Result<(f64, RolloutEnd), AlgoError>
    where
        E: Environment + ?Sized,
        P: Policy + ?Sized,
        R: Rng + ?Sized,
        F: FnMut(usize, f64, &[f64], f64),
    {
        let mut ret = 0.0;
        let end = rollout(env, policy, self.horizon, &mut self.scratch, rng, |t, w, psi, r| {
            ret += w * r;
            on_step(t, w, psi, r);
        })?;
        if !ret.is_finite() {
            return Err(AlgoError::NonFinite { what: "rollout return" });
        }
        self.steps += end.len;
        self.capped += usize::from(end.capped);
        Ok((ret, end))
    }
}

/// Checks `rollouts_per_update ≥ min` for the batch learners.
pub(crate) fn check_rollouts_per_update(n: usize, min: usize) -> Result<(), AlgoError> {
    if n < min {
        return Err(AlgoError::InvalidHyperparameter {
            name: "rollouts_per_update",
            reason: format!("must be at least {min}, got {n:?}"),
        });
    }
    Ok(())
}

/// The actor step of the batch learners, `θ ← Π(θ + step · direction)` with `Π` the
/// policy's projection, through the preallocated `theta`; returns whether the projection
/// changed the step.
///
/// Errors: the policy's `set_params` (the policy is then unchanged).
pub(crate) fn ascend<P: Policy + ?Sized>(
    policy: &mut P,
    theta: &mut [f64],
    step: f64,
    direction: &[f64],
) -> Result<bool, AlgoError> {
    theta.copy_from_slice(policy.params());
    for (t, g) in theta.iter_mut().zip(direction) {
        *t += step * g;
    }
    let projected = policy.project_params(theta);
    policy.set_params(theta)?;
    Ok(projected)
}

/// The two likelihood-ratio estimators (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Estimator {
    /// Episodic REINFORCE (Williams 1992): `⟨(Σ_t ψ_t)(R − b)⟩`.
    Reinforce,
    /// GPOMDP / policy-gradient theorem form (Baxter & Bartlett 2001):
    /// `⟨Σ_t (Σ_{s≤t} ψ_s)(ω_t r_t − b_t)⟩`.
    Gpomdp,
}

/// Baseline choice (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Baseline {
    /// `b = 0`.
    None,
    /// The per-component variance-optimal baseline (per time step for GPOMDP), estimated
    /// from the batch (Peters & Schaal 2008, Eq. 13–16).
    VarianceOptimal,
}

/// Hyperparameters of a [`PolicyGradientEstimator`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct PolicyGradientEstimatorConfig {
    /// REINFORCE or GPOMDP.
    pub estimator: Estimator,
    /// With or without the variance-optimal baseline.
    pub baseline: Baseline,
    /// Rollout length and weighting.
    pub horizon: Horizon,
}

/// A sample estimate of `∇_θ J` (unnormalized `J`).
#[derive(Debug, Clone, PartialEq)]
pub struct GradientEstimate {
    /// The estimate of `∇_θ J`, in the policy's parameter layout.
    pub grad: Vec<f64>,
    /// Per-component standard error of [`grad`](Self::grad).
    pub std_err: Vec<f64>,
    /// The baseline used, per component (for GPOMDP: its average over the time steps,
    /// weighted by `⟨c_t²⟩`); zeros without a baseline.
    pub baseline: Vec<f64>,
    /// `⟨R⟩`, an unbiased estimate of `J` for a geometric horizon (of `J_H` for a fixed one).
    pub mean_return: f64,
    /// The standard error of [`mean_return`](Self::mean_return).
    pub return_std_err: f64,
    /// Number of rollouts.
    pub n_rollouts: usize,
    /// Total environment steps.
    pub steps: usize,
    /// Geometric rollouts cut by `max_steps`.
    pub capped_rollouts: usize,
}

/// Sample-based REINFORCE / GPOMDP gradient estimator with buffers sized at construction.
///
/// ```
/// use nac_algo::reinforce::{Baseline, Estimator, Horizon, PolicyGradientEstimatorConfig, PolicyGradientEstimator};
/// use nac_env::{Lqr, LqrParams};
/// use nac_linalg::Matrix;
/// use nac_policy::{LinearGaussian, SigmaParam};
/// use rand_pcg::Pcg64;
/// let one = |v: f64| Matrix::from_diag(&[v]);
/// let mut p = LqrParams::new(one(1.0), one(1.0), one(0.5), one(0.05), 0.95);
/// p.mu0 = Some(vec![0.3]);
/// let lqr = Lqr::new(p).unwrap();
/// let pi = LinearGaussian::new(1, 1, &[-0.5], &[0.3], SigmaParam::Direct).unwrap();
/// let cfg = PolicyGradientEstimatorConfig {
///     estimator: Estimator::Gpomdp,
///     baseline: Baseline::VarianceOptimal,
///     horizon: Horizon::Geometric { max_steps: 2000 },
/// };
/// let mut est = PolicyGradientEstimator::new(cfg, &lqr, &pi).unwrap();
/// let g = est.estimate_gradient(&lqr, &pi, 2000, &mut Pcg64::new(1, 1)).unwrap();
/// let exact = lqr.evaluate(&one(-0.5), &[0.3]).unwrap();
/// assert!((g.grad[1] - exact.grad_j()[1]).abs() < 5.0 * g.std_err[1]);
/// ```
#[derive(Debug, Clone)]
pub struct PolicyGradientEstimator {
    config: PolicyGradientEstimatorConfig,
    batch: RolloutBatch,
    /// Current rollout: summed score `s` (REINFORCE) or cumulative score `c_t` (GPOMDP).
    score_sum: Vec<f64>,
    /// Current rollout, GPOMDP: `Σ_t c_t ω_t r_t`.
    gp_sum: Vec<f64>,
    /// Batch sums over rollouts, per component (meaning depends on the variant).
    acc: Vec<[f64; 5]>,
    /// GPOMDP with baseline: per (t, k) the sums `Σ c² ω r`, `Σ c²`, `Σ c` over rollouts.
    per_time: Vec<[f64; 3]>,
    /// GPOMDP with baseline: the batch's cumulative scores, rollout after rollout (`len × d`),
    /// appended after each rollout; capacity is kept across calls.
    batch_c: Vec<f64>,
    /// GPOMDP with baseline: per rollout `(len, Σ_t c_t ω_t r_t)` (the latter `d` long, in
    /// `batch_a`).
    batch_len: Vec<usize>,
    batch_a: Vec<f64>,
    /// GPOMDP with baseline: the current rollout's cumulative scores (`max_len × d`).
    traj_c: Vec<f64>,
}

impl PolicyGradientEstimator {
    /// An estimator for `policy` on `env`. Validates the horizon and the dimensions and sizes
    /// every buffer (for GPOMDP with the baseline, `O(max_len · dim θ)`).
    ///
    /// Errors: a zero horizon, or for GPOMDP with the variance-optimal baseline
    /// `max_len · dim θ` above [`MAX_PER_STEP_SCORES`] or overflowing
    /// ([`AlgoError::InvalidHyperparameter`]); dimensions that differ, or on a discrete
    /// environment a policy over other actions or states ([`AlgoError::DimensionMismatch`]).
    pub fn new<E, P>(config: PolicyGradientEstimatorConfig, env: &E, policy: &P) -> Result<Self, AlgoError>
    where
        E: Environment + ?Sized,
        P: Policy + ?Sized,
    {
        let batch = RolloutBatch::new(config.horizon, env, policy)?;
        let d = batch.num_params();
        let per_step =
            matches!((config.estimator, config.baseline), (Estimator::Gpomdp, Baseline::VarianceOptimal));
        let len = if per_step { config.horizon.max_len() } else { 0 };
        let per_time_len = len.checked_mul(d).filter(|&n| n <= MAX_PER_STEP_SCORES).ok_or_else(|| {
            AlgoError::InvalidHyperparameter {
                name: "horizon",
                reason: format!(
                    "GPOMDP with the variance-optimal baseline stores max_len x dim theta = {len} x {d} \
                     per-step scores; at most {MAX_PER_STEP_SCORES} are allowed (lower max_steps)"
                ),
            }
        })?;
        Ok(Self {
            config,
            batch,
            score_sum: vec![0.0; d],
            gp_sum: vec![0.0; d],
            acc: vec![[0.0; 5]; d],
            per_time: vec![[0.0; 3]; per_time_len],
            batch_c: Vec::new(),
            batch_len: Vec::new(),
            batch_a: Vec::new(),
            traj_c: vec![0.0; per_time_len],
        })
    }

    /// The config.
    pub fn config(&self) -> &PolicyGradientEstimatorConfig {
        &self.config
    }

    /// Estimates `∇_θ J` (unnormalized) from `n_rollouts ≥ 2` fresh rollouts (module docs for
    /// the four variants and their formulas).
    ///
    /// Errors: `n_rollouts < 2` ([`AlgoError::InvalidHyperparameter`]); an environment or
    /// policy of other dimensions than at construction; a non-finite reward or score.
    pub fn estimate_gradient<E, P, R>(
        &mut self,
        env: &E,
        policy: &P,
        n_rollouts: usize,
        rng: &mut R,
    ) -> Result<GradientEstimate, AlgoError>
    where
        E: Environment + ?Sized,
        P: Policy + ?Sized,
        R: Rng + ?Sized,
    {
        if n_rollouts < 2 {
            return Err(AlgoError::InvalidHyperparameter {
                name: "n_rollouts",
                reason: format!("need at least 2 rollouts for a standard error, got {n_rollouts:?}"),
            });
        }
        self.batch.begin(env, policy)?;
        let d = self.batch.num_params();
        self.acc.iter_mut().for_each(|a| *a = [0.0; 5]);
        self.per_time.iter_mut().for_each(|a| *a = [0.0; 3]);
        self.batch_c.clear();
        self.batch_len.clear();
        self.batch_a.clear();
        let (mut sum_r, mut sum_r2) = (0.0, 0.0);
        for _ in 0..n_rollouts {
            self.score_sum.fill(0.0);
            self.gp_sum.fill(0.0);
            let (ret, end) = match (self.config.estimator, self.config.baseline) {
                (Estimator::Reinforce, _) => {
                    let s = &mut self.score_sum;
                    self.batch.rollout(env, policy, rng, |_, _, psi, _| {
                        s.iter_mut().zip(psi).for_each(|(a, p)| *a += p);
                    })?
                }
                (Estimator::Gpomdp, Baseline::None) => {
                    let (c, g) = (&mut self.score_sum, &mut self.gp_sum);
                    self.batch.rollout(env, policy, rng, |_, w, psi, r| {
                        for k in 0..d {
                            c[k] += psi[k];
                            g[k] += c[k] * w * r;
                        }
                    })?
                }
                (Estimator::Gpomdp, Baseline::VarianceOptimal) => {
                    let (c, g, pt, tc) =
                        (&mut self.score_sum, &mut self.gp_sum, &mut self.per_time, &mut self.traj_c);
                    self.batch.rollout(env, policy, rng, |t, w, psi, r| {
                        let wr = w * r;
                        for k in 0..d {
                            c[k] += psi[k];
                            g[k] += c[k] * wr;
                            let a = &mut pt[t * d + k];
                            a[0] += c[k] * c[k] * wr;
                            a[1] += c[k] * c[k];
                            a[2] += c[k];
                            tc[t * d + k] = c[k];
                        }
                    })?
                }
            };
            sum_r += ret;
            sum_r2 += ret * ret;
            match (self.config.estimator, self.config.baseline) {
                (Estimator::Reinforce, _) => {
                    // sums of s, s², sR, s²R, s²R² per component
                    for k in 0..d {
                        let s = self.score_sum[k];
                        let a = &mut self.acc[k];
                        a[0] += s;
                        a[1] += s * s;
                        a[2] += s * ret;
                        a[3] += s * s * ret;
                        a[4] += s * s * ret * ret;
                    }
                }
                (Estimator::Gpomdp, Baseline::None) => {
                    for k in 0..d {
                        let g = self.gp_sum[k];
                        self.acc[k][0] += g;
                        self.acc[k][1] += g * g;
                    }
                }
                (Estimator::Gpomdp, Baseline::VarianceOptimal) => {
                    // between rollouts, never inside the per-step loop
                    self.batch_c.extend_from_slice(&self.traj_c[..end.len * d]);
                    self.batch_len.push(end.len);
                    self.batch_a.extend_from_slice(&self.gp_sum);
                }
            }
        }
        let nf = n_rollouts as f64;
        let mut grad = vec![0.0; d];
        let mut std_err = vec![0.0; d];
        let mut baseline = vec![0.0; d];
        // per-rollout terms g_e: mean and standard error from Σg and Σg²
        let finish = |sum: f64, sum2: f64| -> (f64, f64) {
            let mean = sum / nf;
            let var = ((sum2 - nf * mean * mean) / (nf - 1.0)).max(0.0);
            (mean, (var / nf).sqrt())
        };
        match (self.config.estimator, self.config.baseline) {
            (Estimator::Reinforce, Baseline::None) => {
                for k in 0..d {
                    // g_e = s R: Σ g = Σ sR, Σ g² = Σ s²R²
                    (grad[k], std_err[k]) = finish(self.acc[k][2], self.acc[k][4]);
                }
            }
            (Estimator::Reinforce, Baseline::VarianceOptimal) => {
                for k in 0..d {
                    let [s, s2, sr, s2r, s2r2] = self.acc[k];
                    let b = if s2 > 0.0 { s2r / s2 } else { 0.0 };
                    baseline[k] = b;
                    // g_e = s (R − b): Σ g = ΣsR − bΣs, Σ g² = Σs²R² − 2bΣs²R + b²Σs²
                    (grad[k], std_err[k]) = finish(sr - b * s, s2r2 - 2.0 * b * s2r + b * b * s2);
                }
            }
            (Estimator::Gpomdp, Baseline::None) => {
                for k in 0..d {
                    (grad[k], std_err[k]) = finish(self.acc[k][0], self.acc[k][1]);
                }
            }
            (Estimator::Gpomdp, Baseline::VarianceOptimal) => {
                let max_len = self.batch_len.iter().copied().max().unwrap_or(0);
                // b_{t,k} stored in place of Σc²ωr; the weights ⟨c_t²⟩ give the summary
                let mut weight = vec![0.0; d];
                for t in 0..max_len {
                    for k in 0..d {
                        let a = &mut self.per_time[t * d + k];
                        let b = if a[1] > 0.0 { a[0] / a[1] } else { 0.0 };
                        baseline[k] += b * a[1];
                        weight[k] += a[1];
                        a[0] = b;
                    }
                }
                for k in 0..d {
                    if weight[k] > 0.0 {
                        baseline[k] /= weight[k];
                    }
                }
                // second pass: g_e = A_e − Σ_t b_t ∘ c_{e,t}
                let (mut sum, mut sum2) = (vec![0.0; d], vec![0.0; d]);
                let mut offset = 0;
                for (e, &len) in self.batch_len.iter().enumerate() {
                    for k in 0..d {
                        let mut g = self.batch_a[e * d + k];
                        for t in 0..len {
                            g -= self.per_time[t * d + k][0] * self.batch_c[offset + t * d + k];
                        }
                        sum[k] += g;
                        sum2[k] += g * g;
                    }
                    offset += len * d;
                }
                for k in 0..d {
                    (grad[k], std_err[k]) = finish(sum[k], sum2[k]);
                }
            }
        }
        let (mean_return, return_std_err) = finish(sum_r, sum_r2);
        if grad.iter().chain(&std_err).any(|v| !v.is_finite()) {
            return Err(AlgoError::NonFinite { what: "gradient estimate" });
        }
        Ok(GradientEstimate {
            grad,
            std_err,
            baseline,
            mean_return,
            return_std_err,
            n_rollouts,
            steps: self.batch.steps,
            capped_rollouts: self.batch.capped,
        })
    }
}

/// One-shot convenience: builds a [`PolicyGradientEstimator`] and estimates `∇_θ J` once.
pub fn estimate_gradient<E, P, R>(
    env: &E,
    policy: &P,
    config: PolicyGradientEstimatorConfig,
    n_rollouts: usize,
    rng: &mut R,
) -> Result<GradientEstimate, AlgoError>
where
    E: Environment + ?Sized,
    P: Policy + ?Sized,
    R: Rng + ?Sized,
{
    PolicyGradientEstimator::new(config, env, policy)?.estimate_gradient(env, policy, n_rollouts, rng)
}

/// Hyperparameters of a [`PolicyGradientAscent`], checked by [`PolicyGradientAscent::new`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyGradientParams {
    /// The estimator.
    pub estimator: PolicyGradientEstimatorConfig,
    /// Step size `α > 0` of `θ ← θ + α ĝ` (Eq. 4 with a sample gradient).
    pub alpha: f64,
    /// `true`: step along `(1 − γ)ĝ`, the estimate of `∇J_norm` (Eq. 2); `false`: along `ĝ`.
    pub normalized: bool,
    /// Rollouts per update (≥ 2).
    pub rollouts_per_update: usize,
}

impl Default for PolicyGradientParams {
    /// GPOMDP with the variance-optimal baseline over geometric rollouts (unbiased for `J`
    /// whatever the discount, capped at 10⁴ steps), `α = 0.01` on `∇J_norm`, 20 rollouts per
    /// update. A vanilla gradient's scale is the problem's: `α` has to be tuned per system
    /// (the natural-gradient learners' KL-bounded step does not).
    fn default() -> Self {
        Self {
            estimator: PolicyGradientEstimatorConfig {
                estimator: Estimator::Gpomdp,
                baseline: Baseline::VarianceOptimal,
                horizon: Horizon::Geometric { max_steps: 10_000 },
            },
            alpha: 0.01,
            normalized: true,
            rollouts_per_update: 20,
        }
    }
}

/// What one sample-based update did.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyGradientUpdate {
    /// Updates so far, this one included.
    pub update: usize,
    /// The estimate the step used (of `∇J`, unnormalized, before the `α` and `1 − γ` factors).
    pub estimate: GradientEstimate,
    /// Norm of the step direction (after the `1 − γ` factor, before `α`).
    pub direction_norm: f64,
    /// The step size `α`.
    pub alpha: f64,
    /// Whether the projection into the admissible set changed the step.
    pub projected: bool,
}

impl crate::learner::UpdateReport for PolicyGradientUpdate {
    /// `α‖(1 − γ)ĝ‖` (or `α‖ĝ‖`).
    fn step_norm(&self) -> Option<f64> {
        Some(self.alpha * self.direction_norm)
    }
    /// The batch's mean return.
    fn estimated_j(&self) -> Option<f64> {
        Some(self.estimate.mean_return)
    }
    fn projected(&self) -> bool {
        self.projected
    }
}

/// Vanilla policy-gradient ascent `θ ← Π(θ + α ĝ)` with a sample estimate `ĝ` of `∇J` (or of
/// `∇J_norm`), `Π` the policy's projection (Eq. 4 with a Monte Carlo gradient): REINFORCE or
/// GPOMDP by [`PolicyGradientEstimatorConfig::estimator`]. A [`Learner`](crate::Learner):
/// one update per batch of `rollouts_per_update` rollouts.
#[derive(Debug, Clone)]
pub struct PolicyGradientAscent<P: Policy> {
    policy: P,
    estimator: PolicyGradientEstimator,
    params: PolicyGradientParams,
    updates: usize,
    steps: usize,
    theta: Vec<f64>,
}

impl<P: Policy> PolicyGradientAscent<P> {
    /// Validates the params (`α > 0`, `rollouts_per_update ≥ 2`, the horizon) and the
    /// dimensions; `normalized = true` needs a discount below 1 (with `γ = 1`, e.g. the arm's
    /// finite-horizon tasks, the factor `1 − γ` would make every step zero).
    pub fn new<E: Environment + ?Sized>(
        params: PolicyGradientParams,
        env: &E,
        policy: P,
    ) -> Result<Self, AlgoError> {
        check_positive("alpha", params.alpha)?;
        if params.normalized && (env.discount().is_nan() || env.discount() >= 1.0) {
            return Err(AlgoError::InvalidHyperparameter {
                name: "normalized",
                reason: format!(
                    "steps along (1 - gamma) * gradient are zero for the environment's gamma = {}: \
                     use normalized = false",
                    env.discount()
                ),
            });
        }
        check_rollouts_per_update(params.rollouts_per_update, 2)?;
        let estimator = PolicyGradientEstimator::new(params.estimator, env, &policy)?;
        let theta = vec![0.0; policy.num_params()];
        Ok(Self { policy, estimator, params, updates: 0, steps: 0, theta })
    }

    /// The current policy.
    pub fn policy(&self) -> &P {
        &self.policy
    }

    /// The hyperparameters.
    pub fn params(&self) -> &PolicyGradientParams {
        &self.params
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

impl<E: Environment + ?Sized, P: Policy> crate::learner::Learner<E> for PolicyGradientAscent<P> {
    type Policy = P;
    type Update = PolicyGradientUpdate;

    /// One update from `rollouts_per_update` fresh rollouts (the step allowance is not
    /// checked mid-batch, so the last batch may overrun the budget by less than a batch).
    ///
    /// Errors: an update whose batch is expected to exceed the whole step budget is refused
    /// before it starts ([`AlgoError::InvalidHyperparameter`] naming `rollouts_per_update`);
    /// those of [`PolicyGradientEstimator::estimate_gradient`] and of the policy's
    /// `set_params` (the policy is then unchanged).
    fn next_update<R: Rng + ?Sized>(
        &mut self,
        env: &E,
        rng: &mut R,
        max_steps: usize,
    ) -> Result<crate::learner::Iteration<PolicyGradientUpdate>, AlgoError> {
        // Episodic NAC's update shares the rollouts and `ascend`; the direction (a vanilla
        // gradient estimate) and the fixed step `α(1 − γ)` are this learner's own.
        let horizon = self.params.estimator.horizon;
        check_batch_fits(horizon, env.discount(), self.params.rollouts_per_update, self.steps, max_steps)?;
        let estimate =
            self.estimator.estimate_gradient(env, &self.policy, self.params.rollouts_per_update, rng)?;
        let c = if self.params.normalized { 1.0 - env.discount() } else { 1.0 };
        let alpha = self.params.alpha;
        let projected = ascend(&mut self.policy, &mut self.theta, alpha * c, &estimate.grad)?;
        self.updates += 1;
        self.steps += estimate.steps;
        let direction_norm = c * norm2(&estimate.grad);
        Ok(crate::learner::Iteration::updated(PolicyGradientUpdate {
            update: self.updates,
            estimate,
            direction_norm,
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
    /// A normalized step on a task with `γ = 1` would be zero: refused by name.
    #[test]
    fn a_normalized_step_needs_a_discount_below_one() {
        let task = nac_env::ReachingTask::new(nac_env::ReachParams::reaching(1)).unwrap();
        let pi =
            nac_policy::LinearGaussian::new(3, 1, &[0.0, 0.0, 0.0], &[0.1], nac_policy::SigmaParam::Direct)
                .unwrap();
        let mut params = PolicyGradientParams::default();
        params.estimator.horizon = Horizon::Fixed(100);
        let err = PolicyGradientAscent::new(params, &task, pi.clone()).unwrap_err();
        assert!(matches!(err, AlgoError::InvalidHyperparameter { name: "normalized", .. }), "{err}");
        params.normalized = false;
        assert!(PolicyGradientAscent::new(params, &task, pi).is_ok());
    }

    use super::*;
    use nac_env::{Lqr, LqrParams};
    use nac_linalg::Matrix;
    use nac_policy::{LinearGaussian, SigmaParam};
    use rand_pcg::Pcg64;

    fn one(v: f64) -> Matrix {
        Matrix::from_diag(&[v])
    }

    /// Fig. 1's system with a wider start distribution, so that the score of the gain is not
    /// tied to one start state.
    fn lqr1() -> Lqr {
        let mut p = LqrParams::new(one(1.0), one(1.0), one(0.5), one(0.05), 0.95);
        p.mu0 = Some(vec![0.3]);
        p.s0 = Some(one(0.04));
        Lqr::new(p).unwrap()
    }

    /// A 2-state, 1-input LQR with transition noise and a bounded σ (NC-2008's form).
    fn lqr2() -> Lqr {
        let a = Matrix::from_rows(&[vec![1.0, 0.1], vec![0.0, 0.9]]).unwrap();
        let b = Matrix::from_rows(&[vec![0.0], vec![0.2]]).unwrap();
        let mut p = LqrParams::new(a, b, Matrix::identity(2), one(0.1), 0.9);
        p.w = Some(Matrix::from_diag(&[1e-3, 1e-3]));
        p.mu0 = Some(vec![0.5, -0.2]);
        p.s0 = Some(Matrix::from_diag(&[0.01, 0.01]));
        Lqr::new(p).unwrap()
    }

    const VARIANTS: [(Estimator, Baseline); 4] = [
        (Estimator::Reinforce, Baseline::None),
        (Estimator::Reinforce, Baseline::VarianceOptimal),
        (Estimator::Gpomdp, Baseline::None),
        (Estimator::Gpomdp, Baseline::VarianceOptimal),
    ];

    fn cfg(estimator: Estimator, baseline: Baseline, horizon: Horizon) -> PolicyGradientEstimatorConfig {
        PolicyGradientEstimatorConfig { estimator, baseline, horizon }
    }

    /// All four variants with a geometric horizon are unbiased for the oracle's `∇J`: every
    /// component within 4 standard errors, on two systems and two σ parameterizations.
    /// A per-step buffer of `max_len · dim θ` scores beyond [`MAX_PER_STEP_SCORES`] (or
    /// overflowing) is refused at construction instead of panicking or exhausting memory;
    /// other variants keep no per-step buffer and accept any horizon.
    #[test]
    fn huge_horizons_are_refused_for_the_per_step_baseline() {
        let mut p = LqrParams::new(
            Matrix::from_diag(&[1.0]),
            Matrix::from_diag(&[1.0]),
            Matrix::from_diag(&[0.5]),
            Matrix::from_diag(&[0.05]),
            0.95,
        );
        p.mu0 = Some(vec![0.3]);
        let lqr = Lqr::new(p).unwrap();
        let pi = LinearGaussian::new(1, 1, &[-0.5], &[0.3], SigmaParam::Direct).unwrap();
        for max_steps in [usize::MAX, 100_000_000, MAX_PER_STEP_SCORES / 2 + 1] {
            let cfg = PolicyGradientEstimatorConfig {
                estimator: Estimator::Gpomdp,
                baseline: Baseline::VarianceOptimal,
                horizon: Horizon::Geometric { max_steps },
            };
            let e = PolicyGradientEstimator::new(cfg, &lqr, &pi).unwrap_err();
            assert!(
                matches!(e, AlgoError::InvalidHyperparameter { name: "horizon", .. }),
                "{max_steps}: {e}"
            );
            let cfg = PolicyGradientEstimatorConfig { baseline: Baseline::None, ..cfg };
            assert!(PolicyGradientEstimator::new(cfg, &lqr, &pi).is_ok());
        }
        let cfg = PolicyGradientEstimatorConfig {
            estimator: Estimator::Gpomdp,
            baseline: Baseline::VarianceOptimal,
            horizon: Horizon::Geometric { max_steps: 1000 },
        };
        assert!(PolicyGradientEstimator::new(cfg, &lqr, &pi).is_ok());
        // a policy over more actions than a discrete environment has
        let mdp = nac_env::DiscreteMdp::two_state(0.9).unwrap();
        let wide = nac_policy::GibbsTabular::uniform(2, 3).unwrap();
        let cfg = PolicyGradientEstimatorConfig { horizon: Horizon::Fixed(10), ..cfg };
        let e = PolicyGradientEstimator::new(cfg, &mdp, &wide).unwrap_err();
        assert!(matches!(e, AlgoError::DimensionMismatch { expected: 2, found: 3, .. }), "{e}");
    }

    #[test]
    fn geometric_estimates_are_unbiased() {
        let cases: [(Lqr, LinearGaussian); 2] = [
            (lqr1(), LinearGaussian::new(1, 1, &[-0.5], &[0.3], SigmaParam::Direct).unwrap()),
            (lqr2(), LinearGaussian::new(2, 1, &[-1.0, -1.5], &[0.5], SigmaParam::nc2008()).unwrap()),
        ];
        for (ci, (lqr, pi)) in cases.iter().enumerate() {
            let gain = Matrix::from_row_major(1, lqr.n(), pi.gain().to_vec()).unwrap();
            let exact = lqr.evaluate(&gain, &[pi.sigma(0)]).unwrap();
            let want = exact.grad_in_param(&[pi.dsigma_dparam(0)]).unwrap();
            for (vi, &(e, b)) in VARIANTS.iter().enumerate() {
                let mut rng = Pcg64::new(100 + ci as u128, vi as u128);
                let c = cfg(e, b, Horizon::Geometric { max_steps: 5000 });
                let g = estimate_gradient(lqr, pi, c, 20_000, &mut rng).unwrap();
                assert_eq!(g.capped_rollouts, 0);
                for k in 0..want.len() {
                    let z = (g.grad[k] - want[k]) / g.std_err[k];
                    assert!(
                        z.abs() < 4.0,
                        "case {ci} {e:?}/{b:?} k={k}: {} vs {} (z = {z:.2})",
                        g.grad[k],
                        want[k]
                    );
                }
                let zj = (g.mean_return - exact.j()) / g.return_std_err;
                assert!(zj.abs() < 4.0, "case {ci}: mean return {} vs J {}", g.mean_return, exact.j());
            }
        }
    }

    /// A fixed horizon with γ^H far below the standard error: unbiased as well.
    #[test]
    fn fixed_horizon_estimates_are_unbiased_when_the_tail_is_negligible() {
        let lqr = lqr1();
        let pi = LinearGaussian::new(1, 1, &[-0.5], &[0.3], SigmaParam::Log).unwrap();
        let want = lqr.evaluate(&one(-0.5), &[0.3]).unwrap().grad_in_param(&[pi.dsigma_dparam(0)]).unwrap();
        let h = 400; // 0.95^400 ≈ 1e-9
        for (vi, &(e, b)) in VARIANTS.iter().enumerate() {
            let mut rng = Pcg64::new(7, vi as u128);
            let g = estimate_gradient(&lqr, &pi, cfg(e, b, Horizon::Fixed(h)), 5_000, &mut rng).unwrap();
            assert_eq!(g.steps, 5_000 * h);
            for k in 0..2 {
                let z = (g.grad[k] - want[k]) / g.std_err[k];
                assert!(z.abs() < 4.0, "{e:?}/{b:?} k={k}: {} vs {} (z = {z:.2})", g.grad[k], want[k]);
            }
        }
    }

    /// A short fixed horizon is visibly biased (the test above can fail): H = 5 on γ = 0.95.
    #[test]
    fn short_fixed_horizon_is_biased() {
        let lqr = lqr1();
        let pi = LinearGaussian::new(1, 1, &[-0.5], &[0.3], SigmaParam::Direct).unwrap();
        let want = lqr.evaluate(&one(-0.5), &[0.3]).unwrap().grad_j().to_vec();
        let mut rng = Pcg64::new(8, 0);
        let c = cfg(Estimator::Gpomdp, Baseline::VarianceOptimal, Horizon::Fixed(5));
        let g = estimate_gradient(&lqr, &pi, c, 20_000, &mut rng).unwrap();
        let z = (g.grad[1] - want[1]) / g.std_err[1];
        assert!(z.abs() > 10.0, "z = {z}");
    }

    /// The baselines reduce the variance: the empirical variance over 200 independent batches
    /// (not the estimators' own standard errors) is at least halved, per component, and the
    /// reported standard errors agree with the empirical spread.
    #[test]
    fn baselines_reduce_variance() {
        let lqr = lqr1();
        let pi = LinearGaussian::new(1, 1, &[-0.5], &[0.3], SigmaParam::Direct).unwrap();
        let (batches, n) = (200, 100);
        let mut var = [[0.0; 2]; 4];
        for (vi, &(e, b)) in VARIANTS.iter().enumerate() {
            let mut est =
                PolicyGradientEstimator::new(cfg(e, b, Horizon::Geometric { max_steps: 5000 }), &lqr, &pi)
                    .unwrap();
            let mut rng = Pcg64::new(9, vi as u128);
            let (mut s1, mut s2, mut se2) = ([0.0; 2], [0.0; 2], [0.0; 2]);
            for _ in 0..batches {
                let g = est.estimate_gradient(&lqr, &pi, n, &mut rng).unwrap();
                for k in 0..2 {
                    s1[k] += g.grad[k];
                    s2[k] += g.grad[k] * g.grad[k];
                    se2[k] += g.std_err[k] * g.std_err[k];
                }
            }
            for k in 0..2 {
                let m = s1[k] / batches as f64;
                var[vi][k] = (s2[k] - batches as f64 * m * m) / (batches as f64 - 1.0);
                // mean reported SE² vs empirical variance of the batch estimates: within 30%
                let ratio = (se2[k] / batches as f64) / var[vi][k];
                assert!((0.7..1.3).contains(&ratio), "{e:?}/{b:?} k={k}: SE²/var = {ratio}");
            }
        }
        for k in 0..2 {
            assert!(var[1][k] < 0.5 * var[0][k], "REINFORCE k={k}: {:?}", var.map(|v| v[k]));
            assert!(var[3][k] < 0.5 * var[2][k], "GPOMDP k={k}: {:?}", var.map(|v| v[k]));
        }
    }

    #[test]
    fn errors_are_typed() {
        let lqr = lqr1();
        let pi = LinearGaussian::new(1, 1, &[-0.5], &[0.3], SigmaParam::Direct).unwrap();
        let c = cfg(Estimator::Reinforce, Baseline::None, Horizon::Fixed(0));
        assert!(matches!(
            PolicyGradientEstimator::new(c, &lqr, &pi),
            Err(AlgoError::InvalidHyperparameter { .. })
        ));
        let c = cfg(Estimator::Reinforce, Baseline::None, Horizon::Fixed(10));
        let mut rng = Pcg64::new(1, 1);
        assert!(matches!(
            estimate_gradient(&lqr, &pi, c, 1, &mut rng),
            Err(AlgoError::InvalidHyperparameter { name: "n_rollouts", .. })
        ));
        let pi2 = LinearGaussian::new(2, 1, &[0.0, 0.0], &[0.3], SigmaParam::Direct).unwrap();
        assert!(matches!(
            PolicyGradientEstimator::new(c, &lqr, &pi2),
            Err(AlgoError::DimensionMismatch { .. })
        ));
        // an exploding (unstable) gain over a long horizon: a typed NonFinite, never NaN
        let wild = LinearGaussian::new(1, 1, &[3.0], &[0.3], SigmaParam::Direct).unwrap();
        let c = cfg(Estimator::Gpomdp, Baseline::None, Horizon::Fixed(2000));
        assert!(matches!(estimate_gradient(&lqr, &wild, c, 2, &mut rng), Err(AlgoError::NonFinite { .. })));
        let bad =
            PolicyGradientParams { estimator: c, alpha: 0.0, normalized: true, rollouts_per_update: 10 };
        assert!(matches!(
            PolicyGradientAscent::new(bad, &lqr, pi.clone()),
            Err(AlgoError::InvalidHyperparameter { name: "alpha", .. })
        ));
        assert!(PolicyGradientAscent::new(PolicyGradientParams::default(), &lqr, pi.clone()).is_ok());
    }

    /// The learner improves the return on the Fig. 1 system.
    #[test]
    fn ascent_improves_the_return() {
        let lqr = lqr1();
        let pi = LinearGaussian::new(1, 1, &[-0.1], &[0.5], SigmaParam::Log).unwrap();
        let c = PolicyGradientParams {
            estimator: cfg(
                Estimator::Gpomdp,
                Baseline::VarianceOptimal,
                Horizon::Geometric { max_steps: 5000 },
            ),
            alpha: 0.05, // ∇J_norm ≈ (−3.9, −1.1) at the start; 0.5 leaves the stable set
            normalized: true,
            rollouts_per_update: 200,
        };
        let j = |p: &LinearGaussian| lqr.expected_return(&one(p.gain()[0]), &[p.sigma(0)]).unwrap();
        let j0 = j(&pi);
        let mut learner = PolicyGradientAscent::new(c, &lqr, pi).unwrap();
        let mut rng = Pcg64::new(10, 0);
        let s = crate::learner::run(&mut learner, &lqr, &mut rng, crate::learner::Budget::updates(100));
        assert_eq!(s.reason, crate::learner::Termination::UpdateBudget);
        let j1 = j(learner.policy());
        let j_star = lqr.optimal().unwrap().j;
        assert!(j_star - j1 < 0.5 * (j_star - j0), "J0 {j0}, J1 {j1}, J* {j_star}");
        assert_eq!(learner.updates(), 100);
    }
}
