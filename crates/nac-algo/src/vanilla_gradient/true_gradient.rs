//! Exact ("true") gradient ascent on the LQR oracle: the paper's vanilla baseline (Fig. 1,
//! Fig. 2) and its natural-gradient counterpart, plus the learning-rate search of the spec.
//!
//! No sampling happens here. Each update ([`Learner::next_update`] of [`ExactAscent`]) asks
//! the oracle of `nac_env::Lqr` for the exact gradient of the current linear-Gaussian policy
//! `u ~ N(Kx, diag σ²)` and steps
//!
//! - [`AscentKind::Vanilla`]: `θ ← θ + α ∇_θ J` (Eq. 4, the policy-gradient theorem), or
//! - [`AscentKind::Natural`]: `θ ← θ + α F⁻¹∇_θ J` (Eq. 3 and 7, `F` the all-action matrix
//!   of Eq. 6 with the normalized `d^π`).
//!
//! Which objective is ascended is the params' [`normalized`](ExactAscentParams::normalized)
//! flag: `true` ascends the paper's `J_norm = (1 − γ)J` of Eq. 2 (then the natural direction
//! is the spec's `w = F⁻¹∇J_norm`, the `w` of LSTD-Q and episodic NAC), `false` ascends the
//! unnormalized `J = E Σ_t γ^t r_t` (vanilla `∇J = ∇J_norm/(1 − γ)`, natural `F⁻¹∇J =
//! w/(1 − γ)`). Fig. 1 uses `normalized = true` with `α = 0.025`; the spec's cart-pole rate
//! 0.03 is on the unnormalized `J` (`normalized = false`; ×1/(1 − γ) = ×100 on `J_norm`).
//!
//! The oracle's gradient and natural gradient are in σ itself; the policy's own σ
//! parameterization (`nac_policy::SigmaParam`: direct, log, bounded η) enters through the
//! oracle's chain-rule methods `∂J/∂p = (dσ/dp)∂J/∂σ` and `w_p = w_σ/(dσ/dp)`, with `dσ/dp`
//! from the policy. After each step the parameters are projected into the policy's
//! admissible set ([`nac_policy::Policy::project_params`]: e.g. `|η| ≤ η_max`).
//!
//! The learner runs under the crate's [`Executor`] like every other; the
//! update budget is the executor's [`Budget`], and the learner's own stopping rules
//! (direction norm below `gradient_tol`, every σ below `sigma_stop`, a gain that left the
//! discounted-stable set) are its [`Conclusion`]s.

use crate::error::{AlgoError, check_positive};
use crate::learner::{Budget, Conclusion, Executor, Iteration, Learner, Progress, Termination, UpdateReport};
use nac_env::{EnvError, Lqr, LqrEvaluation};
use nac_linalg::{Matrix, norm2};
use nac_policy::{LinearGaussian, Policy};
use rand::Rng;

/// Which exact direction an [`ExactAscent`] follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum AscentKind {
    /// The vanilla gradient `∇_θ J` (Eq. 4).
    Vanilla,
    /// The natural gradient `F⁻¹∇_θ J` (Eq. 7); undefined at σ = 0.
    Natural,
}

/// Hyperparameters of an [`ExactAscent`], validated once by [`ExactAscent::new`].
///
/// There is no `Default`: no fixed step size `α` is safe on every LQR (the largest stable
/// rate depends on the system's scale, see [`largest_convergent_rate`]). The budget (how many
/// updates) is the executor's [`Budget`], not a hyperparameter.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExactAscentParams {
    /// Vanilla or natural direction.
    pub kind: AscentKind,
    /// The step size `α > 0` of `θ ← θ + α·direction` (Eq. 3).
    pub alpha: f64,
    /// `true`: ascend `J_norm = (1 − γ)J` (Eq. 2; Fig. 1's convention); `false`: ascend the
    /// unnormalized `J` (the spec's cart-pole rate 0.03). See the module docs.
    pub normalized: bool,
    /// An update whose direction (in the policy's parameterization, before scaling by `α`)
    /// had a Euclidean norm below this concludes [`Conclusion::Converged`]. `0` disables the
    /// test.
    pub gradient_tol: f64,
    /// Fig. 1's stopping rule: an update after which every `σ_i` is below this concludes
    /// [`Conclusion::SigmaBelow`]. `None` disables it.
    pub sigma_stop: Option<f64>,
}

impl ExactAscentParams {
    /// Params with the given direction and rate, ascending `J_norm`, with no convergence or
    /// σ stopping test.
    pub fn new(kind: AscentKind, alpha: f64) -> Self {
        Self { kind, alpha, normalized: true, gradient_tol: 0.0, sigma_stop: None }
    }

    /// Checks every field: `α > 0` finite, `gradient_tol ≥ 0` finite, `sigma_stop > 0`
    /// finite when given.
    ///
    /// Errors: [`AlgoError::InvalidHyperparameter`] naming the field (`alpha`,
    /// `gradient_tol`, `sigma_stop`).
    pub fn validate(&self) -> Result<(), AlgoError> {
        check_positive("alpha", self.alpha)?;
        if !(self.gradient_tol.is_finite() && self.gradient_tol >= 0.0) {
            return Err(AlgoError::InvalidHyperparameter {
                name: "gradient_tol",
                reason: format!("must be finite and >= 0, got {:?}", self.gradient_tol),
            });
        }
        if let Some(s) = self.sigma_stop {
            check_positive("sigma_stop", s)?;
        }
        Ok(())
    }
}

/// What one exact update did.
#[derive(Debug, Clone, PartialEq)]
pub struct ExactAscentUpdate {
    /// Number of updates performed so far, this one included (1 after the first).
    pub update: usize,
    /// The unnormalized `J` at the parameters the direction was computed at.
    pub j_before: f64,
    /// The unnormalized `J` after the update; `−∞` if the new gain is not discounted-stable.
    pub j: f64,
    /// `(1 − γ)` times [`j`](Self::j) (Eq. 2).
    pub j_norm: f64,
    /// Euclidean norm of the direction (the gradient or natural gradient of the ascended
    /// objective, in the policy's parameterization) before scaling by `α`.
    pub direction_norm: f64,
    /// Euclidean norm of the parameter step actually taken, `‖θ_new − θ_old‖` (after `α`
    /// and the projection).
    pub step_norm: f64,
    /// The parameters θ after the update (after projection).
    pub theta: Vec<f64>,
    /// σ of each action after the update.
    pub sigma: Vec<f64>,
    /// Whether the projection into the admissible set changed the step.
    pub projected: bool,
}

impl ExactAscentUpdate {
    /// Whether the updated policy is discounted-stable (`J > −∞`).
    pub fn stable(&self) -> bool {
        self.j > f64::NEG_INFINITY
    }
}

/// No [`UpdateReport::estimated_j`]: the learner estimates nothing, its `J` is the oracle's
/// ([`ExactAscentUpdate::j`]).
impl UpdateReport for ExactAscentUpdate {
    /// `‖θ_new − θ_old‖` ([`step_norm`](ExactAscentUpdate::step_norm)).
    fn step_norm(&self) -> Option<f64> {
        Some(self.step_norm)
    }
    fn projected(&self) -> bool {
        self.projected
    }
}

/// The reason of the [`Conclusion::Diverged`] of an update that left the stable set.
const LEFT_STABLE_SET: &str = "the gain left the discounted-stable set";

/// Exact vanilla or natural gradient ascent of a linear-Gaussian policy on an LQR (the
/// paper's "true" gradient baseline; Eq. 3, 4, 7): a [`Learner`] of the [`Lqr`] whose oracle
/// it ascends, sample-free ([`Progress::steps`] stays 0, the random generator is unused).
///
/// Each [`next_update`](Learner::next_update) makes one update `θ ← Π(θ + α·direction)` and
/// concludes, checked in this order: [`Conclusion::Diverged`] if the new gain is not
/// discounted-stable (`J = −∞`; the update is still applied and reported), else
/// [`Conclusion::SigmaBelow`] if every σ is below `sigma_stop`, else
/// [`Conclusion::Converged`] if the direction's norm was below `gradient_tol`.
///
/// ```
/// use nac_algo::prelude::*;
/// use nac_algo::true_gradient::{AscentKind, ExactAscent, ExactAscentParams};
/// use nac_env::{Lqr, LqrParams};
/// use nac_linalg::Matrix;
/// use nac_policy::{LinearGaussian, SigmaParam};
/// let one = |v: f64| Matrix::from_diag(&[v]);
/// // Fig. 1: x' = x + u, Q = 0.5, R = 0.05, γ = 0.95, x₀ ~ N(0.3, 1e-4)
/// let mut p = LqrParams::new(one(1.0), one(1.0), one(0.5), one(0.05), 0.95);
/// p.mu0 = Some(vec![0.3]);
/// p.s0 = Some(one(1e-4));
/// let lqr = Lqr::new(p).unwrap();
/// let pi = LinearGaussian::new(1, 1, &[-0.1], &[0.9], SigmaParam::Direct).unwrap();
/// let mut params = ExactAscentParams::new(AscentKind::Vanilla, 0.025);
/// params.sigma_stop = Some(0.1);
/// let mut asc = ExactAscent::new(params, &lqr, pi).unwrap();
/// let out = run(&mut asc, &lqr, &mut Pcg64::new(0, 0), Budget::updates(10_000));
/// assert_eq!(out.reason, Termination::SigmaBelow);
/// assert_eq!(out.updates, 64); // premature: k ≈ −0.588, far from k* ≈ −0.912
/// ```
#[derive(Debug, Clone)]
pub struct ExactAscent {
    policy: LinearGaussian,
    params: ExactAscentParams,
    /// The system the learner was built for: its dimensions are checked at every update,
    /// and it tags the cached evaluation.
    built_for: Lqr,
    updates: usize,
    gain: Matrix,
    sigma: Vec<f64>,
    dsigma: Vec<f64>,
    theta: Vec<f64>,
    /// The oracle's evaluation at the current parameters on `built_for`, kept from the end
    /// of the last update so the next direction does not evaluate twice. It is reused only
    /// when the system passed in equals `built_for` (compared in `O(n²)`, against the
    /// oracle's `O(n⁶)`), so no other system can ever see it.
    cached: Option<Result<LqrEvaluation, EnvError>>,
    /// The vanilla ascent's evaluation, `J` with `∇J` in `grad`, from the oracle's
    /// allocation-free entry point ([`Lqr::value_and_gradient_into`]); cached like `cached`.
    cached_vanilla: Option<Result<f64, EnvError>>,
    /// `∇J` (`[vec(K), σ]`) of `cached_vanilla`.
    grad: Vec<f64>,
}

fn check_fits(lqr: &Lqr, policy: &LinearGaussian) -> Result<(), AlgoError> {
    crate::error::check_dim("policy state dimension", lqr.n(), policy.state_dim())?;
    crate::error::check_dim("policy action dimension", lqr.m(), policy.action_dim())
}

impl ExactAscent {
    /// A learner of `lqr` starting from `policy`. Validates the params and the dimensions.
    ///
    /// Errors: as [`ExactAscentParams::validate`]; [`AlgoError::DimensionMismatch`] for a
    /// policy of other dimensions than `lqr`.
    pub fn new(params: ExactAscentParams, lqr: &Lqr, policy: LinearGaussian) -> Result<Self, AlgoError> {
        params.validate()?;
        check_fits(lqr, &policy)?;
        let (n, m) = (lqr.n(), lqr.m());
        let p = policy.num_params();
        Ok(Self {
            policy,
            params,
            built_for: lqr.clone(),
            updates: 0,
            gain: Matrix::zeros(m, n),
            sigma: vec![0.0; m],
            dsigma: vec![0.0; m],
            theta: vec![0.0; p],
            cached: None,
            cached_vanilla: None,
            grad: vec![0.0; m * n + m],
        })
    }

    /// The current policy.
    pub fn policy(&self) -> &LinearGaussian {
        &self.policy
    }

    /// The validated params.
    pub fn params(&self) -> &ExactAscentParams {
        &self.params
    }

    /// Number of updates performed so far.
    pub fn updates(&self) -> usize {
        self.updates
    }

    fn check_env(&self, lqr: &Lqr) -> Result<(), AlgoError> {
        crate::learner::check_env_dims(lqr, self.built_for.n(), self.built_for.m())
    }

    fn load_policy(&mut self) {
        self.gain.as_mut_slice().copy_from_slice(self.policy.gain());
        self.policy.sigmas(&mut self.sigma);
        for i in 0..self.sigma.len() {
            self.dsigma[i] = self.policy.dsigma_dparam(i);
        }
    }

    /// The exact `J` (unnormalized) of the current policy on `lqr`, `−∞` if it is not
    /// discounted-stable.
    ///
    /// Errors: [`AlgoError::DimensionMismatch`] for an `lqr` of other dimensions than at
    /// construction; [`AlgoError::Env`] for an oracle refusal.
    pub fn expected_return(&mut self, lqr: &Lqr) -> Result<f64, AlgoError> {
        self.check_env(lqr)?;
        self.load_policy();
        Ok(lqr.expected_return(&self.gain, &self.sigma)?)
    }

    /// The exact ascent direction at the current parameters on `lqr`, in the policy's
    /// parameterization, and the current `J`: vanilla `(1 − γ)∇_p J = ∇_p J_norm`
    /// (`normalized`) or `∇_p J` (Eq. 4); natural `w_p = F_p⁻¹∇_p J_norm` (`normalized`) or
    /// `w_p/(1 − γ)` (Eq. 7; module docs).
    ///
    /// Errors: [`AlgoError::DimensionMismatch`] for an `lqr` of other dimensions than at
    /// construction; [`AlgoError::Diverged`] if the current policy is not discounted-stable,
    /// [`AlgoError::Env`] for other oracle refusals (e.g. the natural gradient at σ = 0).
    pub fn direction(&mut self, lqr: &Lqr) -> Result<(Vec<f64>, f64), AlgoError> {
        self.check_env(lqr)?;
        self.load_policy();
        let gamma = lqr.gamma();
        if self.params.kind == AscentKind::Vanilla {
            return self.vanilla_direction(lqr);
        }
        let evaluated = match self.cached.take() {
            Some(cached) if *lqr == self.built_for => cached,
            _ => lqr.evaluate(&self.gain, &self.sigma),
        };
        let ev = match evaluated {
            Ok(ev) => ev,
            Err(EnvError::UnstablePolicy { scaled_radius }) => {
                return Err(AlgoError::Diverged {
                    reason: format!("gain not discounted-stable: sqrt(gamma) rho(A + BK) = {scaled_radius}"),
                });
            }
            Err(e) => return Err(e.into()),
        };
        // grad_in_param is ∇J (unnormalized); natural_gradient_in_param is F⁻¹∇J_norm.
        let (mut dir, scale) = match (self.params.kind, self.params.normalized) {
            (AscentKind::Vanilla, true) => (ev.grad_in_param(&self.dsigma)?, 1.0 - gamma),
            (AscentKind::Vanilla, false) => (ev.grad_in_param(&self.dsigma)?, 1.0),
            (AscentKind::Natural, true) => (ev.natural_gradient_in_param(&self.dsigma)?, 1.0),
            (AscentKind::Natural, false) => {
                (ev.natural_gradient_in_param(&self.dsigma)?, 1.0 / (1.0 - gamma))
            }
        };
        if scale != 1.0 {
            dir.iter_mut().for_each(|d| *d *= scale);
        }
        Ok((dir, ev.j()))
    }

    /// The vanilla direction from `J` and `∇J` alone ([`Lqr::value_and_gradient_into`]): the
    /// same numbers as [`LqrEvaluation::grad_in_param`] of a full evaluation, without one.
    fn vanilla_direction(&mut self, lqr: &Lqr) -> Result<(Vec<f64>, f64), AlgoError> {
        let evaluated = match self.cached_vanilla.take() {
            Some(cached) if *lqr == self.built_for => cached,
            _ => lqr.value_and_gradient_into(&self.gain, &self.sigma, &mut self.grad),
        };
        let j = match evaluated {
            Ok(j) => j,
            Err(EnvError::UnstablePolicy { scaled_radius }) => {
                return Err(AlgoError::Diverged {
                    reason: format!("gain not discounted-stable: sqrt(gamma) rho(A + BK) = {scaled_radius}"),
                });
            }
            Err(e) => return Err(e.into()),
        };
        // the chain rule of `LqrEvaluation::grad_in_param`, with its checks
        if self.dsigma.iter().any(|d| !d.is_finite()) {
            return Err(EnvError::NonFinite { what: "dsigma_dparam" }.into());
        }
        let mn = self.gain.rows() * self.gain.cols();
        let mut dir = self.grad.clone();
        for (gi, d) in dir[mn..].iter_mut().zip(&self.dsigma) {
            *gi *= d;
        }
        if dir[mn..].iter().any(|v| !v.is_finite()) {
            return Err(EnvError::NonFinite { what: "gradient in the policy's parameterization" }.into());
        }
        if self.params.normalized {
            let scale = 1.0 - lqr.gamma();
            dir.iter_mut().for_each(|d| *d *= scale);
        }
        Ok((dir, j))
    }

    /// One update `θ ← Π(θ + α·direction)` (`Π` the policy's projection), reporting `J`
    /// before and after.
    fn update(&mut self, lqr: &Lqr) -> Result<ExactAscentUpdate, AlgoError> {
        let (dir, j_before) = self.direction(lqr)?;
        let alpha = self.params.alpha;
        self.theta.copy_from_slice(self.policy.params());
        for (t, d) in self.theta.iter_mut().zip(&dir) {
            *t += alpha * d;
        }
        let projected = self.policy.project_params(&mut self.theta);
        let step_norm =
            self.theta.iter().zip(self.policy.params()).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
        self.policy.set_params(&self.theta)?;
        self.updates += 1;
        self.load_policy();
        let j = if self.params.kind == AscentKind::Vanilla {
            let evaluated = lqr.value_and_gradient_into(&self.gain, &self.sigma, &mut self.grad);
            let j = match &evaluated {
                Ok(j) => *j,
                Err(EnvError::UnstablePolicy { .. }) => f64::NEG_INFINITY,
                Err(e) => return Err(e.clone().into()),
            };
            self.cached_vanilla = (*lqr == self.built_for).then_some(evaluated);
            j
        } else {
            let evaluated = lqr.evaluate(&self.gain, &self.sigma);
            let j = match &evaluated {
                Ok(ev) => ev.j(),
                Err(EnvError::UnstablePolicy { .. }) => f64::NEG_INFINITY,
                Err(e) => return Err(e.clone().into()),
            };
            // cached only for the system it was built for: another one is evaluated afresh
            self.cached = (*lqr == self.built_for).then_some(evaluated);
            j
        };
        Ok(ExactAscentUpdate {
            update: self.updates,
            j_before,
            j,
            j_norm: (1.0 - lqr.gamma()) * j,
            direction_norm: norm2(&dir),
            step_norm,
            theta: self.theta.clone(),
            sigma: self.sigma.clone(),
            projected,
        })
    }
}

impl Learner<Lqr> for ExactAscent {
    type Policy = LinearGaussian;
    type Update = ExactAscentUpdate;

    /// One exact update on `env` (the generator and `max_steps` are unused: no sampling).
    /// An update that lands on an unstable gain is applied and reported with `j = −∞`
    /// ([`ExactAscentUpdate::stable`] is false) and concludes
    /// `Conclusion::Diverged("the gain left the discounted-stable set")`; a further update
    /// then fails with [`AlgoError::Diverged`]. Otherwise [`Conclusion::SigmaBelow`] when
    /// every σ is below `sigma_stop`, then [`Conclusion::Converged`] when the direction's
    /// norm was below `gradient_tol`.
    ///
    /// Errors: as [`direction`](ExactAscent::direction); [`AlgoError::Policy`] if the policy
    /// refuses the projected parameters (it is then unchanged).
    fn next_update<R: Rng + ?Sized>(
        &mut self,
        env: &Lqr,
        _rng: &mut R,
        _max_steps: usize,
    ) -> Result<Iteration<ExactAscentUpdate>, AlgoError> {
        let info = self.update(env)?;
        let conclusion = if !info.stable() {
            Some(Conclusion::Diverged(LEFT_STABLE_SET.into()))
        } else if self.params.sigma_stop.is_some_and(|s| info.sigma.iter().all(|&si| si < s)) {
            Some(Conclusion::SigmaBelow)
        } else if info.direction_norm < self.params.gradient_tol {
            Some(Conclusion::Converged)
        } else {
            None
        };
        Ok(Iteration { update: Some(info), conclusion })
    }

    /// `false`: sample-free, the executor asks for an update budget.
    fn samples_environment(&self) -> bool {
        false
    }

    /// `steps = 0` (sample-free), `updates` so far.
    fn progress(&self) -> Progress {
        Progress { steps: 0, updates: self.updates }
    }

    fn policy(&self) -> &LinearGaussian {
        &self.policy
    }

    fn final_radius(&self, env: &Lqr) -> Option<f64> {
        crate::learner::radius_of(env, &self.policy)
    }
}

/// How one initial policy fared at one rate of a [`largest_convergent_rate`] search.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyRun {
    /// Index into the `initial_policies` slice.
    pub policy: usize,
    /// How its run ended.
    pub reason: Termination,
    /// Updates performed.
    pub updates: usize,
    /// The last reported unnormalized `J` (`−∞` after a divergence; `J` of the initial
    /// policy if no update was made).
    pub j: f64,
}

/// The outcome at one grid rate.
#[derive(Debug, Clone, PartialEq)]
pub struct RateTrial {
    /// The learning rate tried.
    pub rate: f64,
    /// `true` iff no initial policy diverged or failed within the budget.
    pub passed: bool,
    /// The runs made, in policy order. A failing rate stops at the first failure, so its
    /// last entry is the policy that diverged (or errored).
    pub runs: Vec<PolicyRun>,
}

/// The result of [`largest_convergent_rate`].
#[derive(Debug, Clone, PartialEq)]
pub struct RateSearchResult {
    /// The largest grid rate at which no initial policy diverged; `None` if every rate failed.
    pub rate: Option<f64>,
    /// The rates tried, largest first (the search stops at the first passing rate).
    pub trials: Vec<RateTrial>,
}

/// The spec's rule for "the largest learning rate at which the true gradient still
/// converges": the largest rate on the fixed `grid` at which **no** initial policy diverges
/// (leaves the discounted-stable set, `J = −∞`) within `budget` (e.g.
/// [`Budget::updates`]`(300)`).
///
/// The grid is tried from the largest rate down; at each rate every initial policy is run
/// by an [`Executor`] with `params` (its `alpha` replaced by the grid rate) until its own
/// termination (budget, convergence, σ test); the first divergence (or oracle error, counted
/// as a failure) rejects the rate at once, and the first rate that every policy survives is
/// the answer. Runs that end by the budget without diverging count as convergent: the rule
/// is about staying admissible, not about reaching a target within the budget (report the
/// latter separately from [`RateTrial::runs`]).
///
/// Errors: an empty grid or a rate that is not finite and positive, an empty
/// `initial_policies`, an initial policy that is not discounted-stable or does not fit the
/// LQR ([`AlgoError::InvalidHyperparameter`], [`AlgoError::DimensionMismatch`]), invalid
/// `params`, a `budget` that allows no update (`max_updates` or `max_steps` zero, named so).
pub fn largest_convergent_rate(
    lqr: &Lqr,
    grid: &[f64],
    initial_policies: &[LinearGaussian],
    params: &ExactAscentParams,
    budget: Budget,
) -> Result<RateSearchResult, AlgoError> {
    params.validate()?;
    if budget.max_updates == 0 {
        return Err(AlgoError::InvalidHyperparameter {
            name: "max_updates",
            reason: "must be at least 1".into(),
        });
    }
    if budget.max_steps == 0 {
        return Err(AlgoError::InvalidHyperparameter {
            name: "max_steps",
            reason: "must be at least 1".into(),
        });
    }
    if grid.is_empty() {
        return Err(AlgoError::InvalidHyperparameter { name: "grid", reason: "is empty".into() });
    }
    for &r in grid {
        check_positive("grid", r)?;
    }
    if initial_policies.is_empty() {
        return Err(AlgoError::InvalidHyperparameter { name: "initial_policies", reason: "is empty".into() });
    }
    for (i, p) in initial_policies.iter().enumerate() {
        let mut probe = ExactAscent::new(*params, lqr, p.clone())?;
        if probe.expected_return(lqr)? == f64::NEG_INFINITY {
            return Err(AlgoError::InvalidHyperparameter {
                name: "initial_policies",
                reason: format!("policy {i} is not discounted-stable"),
            });
        }
    }
    let mut rates = grid.to_vec();
    rates.sort_by(|a, b| b.total_cmp(a));
    rates.dedup();
    let mut trials = Vec::new();
    // the generator is never drawn from: the exact ascent is sample-free
    let mut rng = rand_pcg::Pcg64::new(0, 0);
    for rate in rates {
        let cfg = ExactAscentParams { alpha: rate, ..*params };
        let mut runs = Vec::with_capacity(initial_policies.len());
        let mut passed = true;
        for (i, p) in initial_policies.iter().enumerate() {
            let mut asc = ExactAscent::new(cfg, lqr, p.clone())?;
            let mut j = asc.expected_return(lqr).unwrap_or(f64::NAN);
            let out = Executor::new(budget)
                .observe_every(1, |_, u: &ExactAscentUpdate| {
                    j = u.j;
                    true
                })
                .run(&mut asc, lqr, &mut rng);
            let failed = matches!(out.reason, Termination::Diverged(_) | Termination::Error(_));
            runs.push(PolicyRun { policy: i, reason: out.reason, updates: out.updates, j });
            if failed {
                passed = false;
                break;
            }
        }
        trials.push(RateTrial { rate, passed, runs });
        if passed {
            return Ok(RateSearchResult { rate: Some(rate), trials });
        }
    }
    Ok(RateSearchResult { rate: None, trials })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learner::{RunSummary, run};
    use nac_env::LqrParams;
    use nac_policy::SigmaParam;
    use rand_pcg::Pcg64;

    fn one(v: f64) -> Matrix {
        Matrix::from_diag(&[v])
    }

    /// The Fig. 1 system of the spec (toolbox variant): x' = x + u, Q = 0.5, R = 0.05,
    /// γ = 0.95, x₀ ~ N(0.3, 1e-4).
    fn fig1() -> Lqr {
        let mut p = LqrParams::new(one(1.0), one(1.0), one(0.5), one(0.05), 0.95);
        p.mu0 = Some(vec![0.3]);
        p.s0 = Some(one(1e-4));
        Lqr::new(p).unwrap()
    }

    /// The exact ascent never draws from the generator; any will do.
    fn rng() -> Pcg64 {
        Pcg64::new(0, 0)
    }

    /// Runs `asc` on `lqr` within `budget`, returning the summary and the last reported `J`
    /// (the initial `J` if no update was made).
    fn run_tracking_j(asc: &mut ExactAscent, lqr: &Lqr, budget: Budget) -> (RunSummary, f64) {
        let mut j = asc.expected_return(lqr).unwrap_or(f64::NAN);
        let out = Executor::new(budget)
            .observe_every(1, |_, u: &ExactAscentUpdate| {
                j = u.j;
                true
            })
            .run(asc, lqr, &mut rng());
        (out, j)
    }

    fn fig1_run(kind: AscentKind) -> (RunSummary, LinearGaussian) {
        let lqr = fig1();
        let pi = LinearGaussian::new(1, 1, &[-0.1], &[0.9], SigmaParam::Direct).unwrap();
        let mut params = ExactAscentParams::new(kind, 0.025);
        params.sigma_stop = Some(0.1);
        let mut asc = ExactAscent::new(params, &lqr, pi).unwrap();
        let out = run(&mut asc, &lqr, &mut rng(), Budget::updates(10_000));
        (out, asc.policy().clone())
    }

    /// Spec, Fig. 1: vanilla stops after 64 steps at k = −0.588, σ = 0.098.
    #[test]
    fn fig1_vanilla_stops_prematurely() {
        let (out, pi) = fig1_run(AscentKind::Vanilla);
        assert_eq!(out.reason, Termination::SigmaBelow);
        assert!(out.updates.abs_diff(64) <= 2, "updates {}", out.updates);
        assert!((pi.gain()[0] + 0.588).abs() < 0.005, "k = {}", pi.gain()[0]);
        assert!((pi.sigma(0) - 0.098).abs() < 0.002, "sigma = {}", pi.sigma(0));
    }

    /// Spec, Fig. 1: natural stops after 3 445 steps at k = −0.903 (k* ≈ −0.912).
    #[test]
    fn fig1_natural_reaches_the_optimum() {
        let (out, pi) = fig1_run(AscentKind::Natural);
        assert_eq!(out.reason, Termination::SigmaBelow);
        assert!(out.updates.abs_diff(3445) <= 2, "updates {}", out.updates);
        assert!((pi.gain()[0] + 0.903).abs() < 0.005, "k = {}", pi.gain()[0]);
        let k_star = fig1().optimal().unwrap().k.get(0, 0);
        assert!((k_star + 0.912).abs() < 1e-3);
    }

    /// One update equals θ + α·(oracle direction) in the policy's parameterization (chain
    /// rule through dσ/dη for the bounded σ), for both kinds and both normalizations.
    #[test]
    fn step_follows_the_oracle_in_the_policy_parameterization() {
        let lqr = fig1();
        let gamma = lqr.gamma();
        for param in [SigmaParam::Direct, SigmaParam::Log, SigmaParam::nc2008()] {
            for kind in [AscentKind::Vanilla, AscentKind::Natural] {
                for normalized in [true, false] {
                    let pi = LinearGaussian::new(1, 1, &[-0.4], &[0.5], param).unwrap();
                    let ev = lqr.evaluate(&one(-0.4), &[0.5]).unwrap();
                    let d = [pi.dsigma_dparam(0)];
                    let theta0 = pi.params().to_vec();
                    let mut params = ExactAscentParams::new(kind, 1e-3);
                    params.normalized = normalized;
                    let mut asc = ExactAscent::new(params, &lqr, pi).unwrap();
                    let it = asc.next_update(&lqr, &mut rng(), usize::MAX).unwrap();
                    assert_eq!(it.conclusion, None);
                    let info = it.update.unwrap();
                    let expected = match kind {
                        AscentKind::Vanilla => {
                            let c = if normalized { 1.0 - gamma } else { 1.0 };
                            ev.grad_in_param(&d).unwrap().iter().map(|g| c * g).collect::<Vec<_>>()
                        }
                        AscentKind::Natural => {
                            let c = if normalized { 1.0 } else { 1.0 / (1.0 - gamma) };
                            ev.natural_gradient_in_param(&d).unwrap().iter().map(|g| c * g).collect()
                        }
                    };
                    for i in 0..2 {
                        let want = theta0[i] + 1e-3 * expected[i];
                        assert!(
                            (info.theta[i] - want).abs() <= 1e-14 * (1.0 + want.abs()),
                            "{param:?} {kind:?} {normalized}: {} vs {want}",
                            info.theta[i]
                        );
                    }
                    assert!(info.j > info.j_before, "an ascent step with a small rate improves J");
                    assert!((info.j_norm - (1.0 - gamma) * info.j).abs() < 1e-12);
                    // the reported step is the one taken: ‖θ_new − θ_old‖ = α‖direction‖ here
                    let taken = norm2(&[info.theta[0] - theta0[0], info.theta[1] - theta0[1]]);
                    assert_eq!(info.step_norm().unwrap(), taken);
                    assert!((taken - 1e-3 * info.direction_norm).abs() <= 1e-12 * taken);
                    // exact, not estimated: the update carries it as `j`
                    assert_eq!(info.estimated_j(), None);
                    assert_eq!(asc.progress(), Progress { steps: 0, updates: 1 });
                }
            }
        }
    }

    #[test]
    fn terminations_are_explicit() {
        let lqr = fig1();
        let pi = || LinearGaussian::new(1, 1, &[-0.5], &[0.3], SigmaParam::Direct).unwrap();
        // budget
        let params = ExactAscentParams::new(AscentKind::Vanilla, 0.01);
        let out =
            run(&mut ExactAscent::new(params, &lqr, pi()).unwrap(), &lqr, &mut rng(), Budget::updates(5));
        assert_eq!((out.reason, out.updates), (Termination::UpdateBudget, 5));
        // converged: vanilla on J_norm with direct σ goes to (k*, σ floor) where ∇J → 0
        let mut params = ExactAscentParams::new(AscentKind::Vanilla, 0.5);
        params.gradient_tol = 5e-6; // above the σ entry −2σH_uu(…) left at the σ floor 1e-6
        let mut asc = ExactAscent::new(params, &lqr, pi()).unwrap();
        let out = run(&mut asc, &lqr, &mut rng(), Budget::updates(100_000));
        assert_eq!(out.reason, Termination::Converged, "{out:?}");
        let theta = asc.policy().params();
        assert!((theta[0] - lqr.optimal().unwrap().k.get(0, 0)).abs() < 1e-3, "{out:?} {theta:?}");
        // diverged: a large rate throws the gain out of the stable set (|1 + k| < 1/√γ)
        let params = ExactAscentParams::new(AscentKind::Vanilla, 50.0);
        let mut asc = ExactAscent::new(params, &lqr, pi()).unwrap();
        let (out, j) = run_tracking_j(&mut asc, &lqr, Budget::updates(10_000));
        assert_eq!(
            out.reason,
            Termination::Diverged("the gain left the discounted-stable set".into()),
            "{out:?}"
        );
        assert_eq!(j, f64::NEG_INFINITY);
        // a further update on the unstable gain is an error, a divergence by name
        assert!(matches!(asc.next_update(&lqr, &mut rng(), 1), Err(AlgoError::Diverged { .. })));
        // a policy that does not fit the LQR is refused at construction
        let two = LinearGaussian::new(2, 1, &[0.0, 0.0], &[1.0], SigmaParam::Direct).unwrap();
        assert!(matches!(
            ExactAscent::new(ExactAscentParams::new(AscentKind::Vanilla, 0.1), &lqr, two),
            Err(AlgoError::DimensionMismatch { .. })
        ));
        // and an LQR of other dimensions than at construction is refused by next_update
        let mut p2 = LqrParams::new(
            Matrix::identity(2).scaled(0.5),
            Matrix::from_rows(&[vec![1.0], vec![0.0]]).unwrap(),
            Matrix::identity(2),
            one(1.0),
            0.9,
        );
        p2.s0 = Some(Matrix::identity(2));
        let lqr2 = Lqr::new(p2).unwrap();
        let mut asc = ExactAscent::new(ExactAscentParams::new(AscentKind::Vanilla, 0.1), &lqr, pi()).unwrap();
        assert!(matches!(asc.next_update(&lqr2, &mut rng(), 1), Err(AlgoError::DimensionMismatch { .. })));
        assert_eq!(asc.updates(), 0);
    }

    #[test]
    fn params_validation_is_typed() {
        let lqr = fig1();
        let pi = LinearGaussian::new(1, 1, &[-0.5], &[0.3], SigmaParam::Direct).unwrap();
        let bad = [
            (ExactAscentParams { alpha: 0.0, ..ExactAscentParams::new(AscentKind::Vanilla, 1.0) }, "alpha"),
            (
                ExactAscentParams { alpha: f64::NAN, ..ExactAscentParams::new(AscentKind::Vanilla, 1.0) },
                "alpha",
            ),
            (
                ExactAscentParams { gradient_tol: -1.0, ..ExactAscentParams::new(AscentKind::Vanilla, 1.0) },
                "gradient_tol",
            ),
            (
                ExactAscentParams {
                    sigma_stop: Some(0.0),
                    ..ExactAscentParams::new(AscentKind::Vanilla, 1.0)
                },
                "sigma_stop",
            ),
        ];
        for (cfg, field) in bad {
            assert!(
                matches!(
                    ExactAscent::new(cfg, &lqr, pi.clone()),
                    Err(AlgoError::InvalidHyperparameter { name, .. }) if name == field
                ),
                "{cfg:?}"
            );
        }
        // the update budget is the executor's: a search whose budget allows no update is refused
        let ok = ExactAscentParams::new(AscentKind::Vanilla, 1.0);
        assert!(matches!(
            largest_convergent_rate(&lqr, &[0.1], std::slice::from_ref(&pi), &ok, Budget::updates(0)),
            Err(AlgoError::InvalidHyperparameter { name: "max_updates", .. })
        ));
        assert!(matches!(
            largest_convergent_rate(&lqr, &[0.1], &[pi], &ok, Budget::updates(5).with_max_steps(0)),
            Err(AlgoError::InvalidHyperparameter { name: "max_steps", .. })
        ));
    }

    /// The search returns the largest grid rate at which no initial policy diverges, and the
    /// next larger grid rate really makes one diverge.
    #[test]
    fn rate_search_finds_the_largest_admissible_rate() {
        let lqr = fig1();
        let inits: Vec<_> = [(-0.2, 0.5), (-0.9, 0.3), (-1.8, 0.2)]
            .iter()
            .map(|&(k, s)| LinearGaussian::new(1, 1, &[k], &[s], SigmaParam::Direct).unwrap())
            .collect();
        let cfg = ExactAscentParams::new(AscentKind::Vanilla, 1.0);
        let budget = Budget::updates(300);
        let grid = [0.1, 0.3, 1.0, 3.0, 10.0, 30.0];
        let res = largest_convergent_rate(&lqr, &grid, &inits, &cfg, budget).unwrap();
        let rate = res.rate.expect("some rate converges");
        let pos = grid.iter().position(|&g| g == rate).unwrap();
        assert!(pos + 1 < grid.len(), "the test needs a failing rate above the answer");
        // independently: every policy survives `rate`, some policy diverges at every larger rate
        for &r in &grid[pos..] {
            let any_diverged = inits.iter().any(|p| {
                let c = ExactAscentParams { alpha: r, ..cfg };
                let mut asc = ExactAscent::new(c, &lqr, p.clone()).unwrap();
                matches!(run(&mut asc, &lqr, &mut rng(), budget).reason, Termination::Diverged(_))
            });
            assert_eq!(any_diverged, r > rate, "rate {r}");
        }
        assert!(res.trials.iter().all(|t| t.passed == (t.rate == rate)));
        assert_eq!(res.trials.last().unwrap().runs.len(), inits.len());
        // a failing rate's last run is the diverged one, with J = −∞
        for t in res.trials.iter().filter(|t| !t.passed) {
            let last = t.runs.last().unwrap();
            assert!(matches!(last.reason, Termination::Diverged(_)), "{last:?}");
            assert_eq!(last.j, f64::NEG_INFINITY);
        }
        // an unstable initial policy is refused
        let unstable = LinearGaussian::new(1, 1, &[0.5], &[0.3], SigmaParam::Direct).unwrap();
        assert!(matches!(
            largest_convergent_rate(&lqr, &grid, &[unstable], &cfg, budget),
            Err(AlgoError::InvalidHyperparameter { name: "initial_policies", .. })
        ));
    }

    /// Any learner of an `Lqr`, trained through the generic executor.
    fn train<L: Learner<Lqr>>(learner: &mut L, lqr: &Lqr, budget: Budget) -> RunSummary {
        run(learner, lqr, &mut rng(), budget)
    }

    /// Through the generic `run`: vanilla ascent of `J_norm` on a 2-state, 1-input system
    /// converges (by the direction test) to the Riccati gain of the oracle, and every
    /// observed update improves `J`.
    #[test]
    fn generic_run_reaches_the_riccati_gain() {
        let mut p = LqrParams::new(
            Matrix::from_rows(&[vec![0.9, 0.2], vec![0.0, 0.8]]).unwrap(),
            Matrix::from_rows(&[vec![0.0], vec![1.0]]).unwrap(),
            Matrix::identity(2),
            one(0.1),
            0.9,
        );
        p.s0 = Some(Matrix::identity(2));
        let lqr = Lqr::new(p).unwrap();
        let k_star = lqr.optimal().unwrap().k;
        let pi = LinearGaussian::new(2, 1, &[0.0, 0.0], &[0.5], SigmaParam::Direct).unwrap();
        let mut params = ExactAscentParams::new(AscentKind::Vanilla, 0.05);
        params.gradient_tol = 1e-5;
        let mut asc = ExactAscent::new(params, &lqr, pi).unwrap();
        let out = train(&mut asc, &lqr, Budget::updates(200_000));
        assert_eq!(out.reason, Termination::Converged, "{out:?}");
        assert_eq!(out.steps, 0);
        let k = asc.policy().gain();
        let err = norm2(&[k[0] - k_star.get(0, 0), k[1] - k_star.get(0, 1)]);
        eprintln!("exact ascent, 2-D: {} updates, |K - K*| = {err:e}", out.updates);
        assert!(err < 1e-3, "{k:?} vs {k_star:?}");
        // the same through an Executor with an observer: J never decreases
        let mut params = ExactAscentParams::new(AscentKind::Natural, 0.1);
        params.sigma_stop = Some(0.05);
        let pi = LinearGaussian::new(2, 1, &[0.0, 0.0], &[0.5], SigmaParam::Direct).unwrap();
        let mut asc = ExactAscent::new(params, &lqr, pi).unwrap();
        let mut monotone = true;
        let out = Executor::new(Budget::updates(100_000))
            .observe_every(1, |_, u: &ExactAscentUpdate| {
                monotone &= u.j >= u.j_before;
                true
            })
            .run(&mut asc, &lqr, &mut rng());
        assert_eq!(out.reason, Termination::SigmaBelow, "{out:?}");
        assert!(monotone);
    }
}
