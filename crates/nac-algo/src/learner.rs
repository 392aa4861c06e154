//! The one learner interface: a [`Learner`] performs one update per call, an [`Executor`]
//! owns the loop around it.
//!
//! The split is argmin's solver/executor split. A learner knows how to make *one* update
//! (an actor step of NAC, a batch of rollouts of REINFORCE, a policy-iteration step of
//! Bradtke's Q-learning, one transition of Sutton's actor-critic) against an environment
//! passed by reference, and says what it concluded (converged, gain settled, greedy policy
//! stable, diverged). The executor owns everything around it: the step and update
//! [`Budget`], observers called every `k` updates that may stop the run, and the result, one
//! [`RunSummary`] with one [`Termination`] for every learner.
//!
//! ```
//! use nac_algo::prelude::*;
//! use nac_env::prelude::*;
//! use nac_policy::prelude::*;
//!
//! let m = |v: f64| Matrix::from_diag(&[v]);
//! let mut p = LqrParams::new(m(1.0), m(1.0), m(1.0), m(0.1), 0.9);
//! p.s0 = Some(m(1.0));
//! let env = Lqr::new(p).unwrap();
//! let policy = LinearGaussian::new(1, 1, &[-0.3], &[0.5], SigmaParam::nc2008()).unwrap();
//! let basis = QuadraticBasis::new(1, 1.0).unwrap();
//! let mut nac = Nac::new(NacParams::default(), &env, policy, basis).unwrap();
//! let summary = Executor::new(Budget::steps(5_000))
//!     .observe_every(1, |_, u: &NacUpdate| u.w_norm.is_finite())
//!     .run(&mut nac, &env, &mut Pcg64::new(1, 1));
//! assert_eq!(summary.reason, Termination::StepBudget);
//! assert!(summary.updates > 0);
//! ```

use crate::error::AlgoError;
use nac_env::Environment;
use rand::Rng;

/// What a learner concluded from an update, beyond having made it.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Conclusion {
    /// The learner's own convergence test passed (e.g. an exact gradient's norm below its
    /// tolerance).
    Converged,
    /// Every exploration standard deviation fell below the learner's threshold (Fig. 1's
    /// stopping rule).
    SigmaBelow,
    /// A policy-iteration learner's gain changed less than its tolerance.
    GainSettled,
    /// No state's greedy action changed for the learner's window of steps.
    GreedyStable,
    /// The update left the region where the learner's objective is finite.
    Diverged(String),
}

/// The result of one call of [`Learner::next_update`].
#[derive(Debug, Clone, PartialEq)]
pub struct Iteration<U> {
    /// The update's diagnostics, or `None` when the call used up its step allowance before
    /// the learner was ready to update (only step-wise learners such as [`Nac`](crate::Nac)
    /// do this).
    pub update: Option<U>,
    /// What the learner concluded (`None`: nothing, keep going).
    pub conclusion: Option<Conclusion>,
}

impl<U> Iteration<U> {
    /// An update with no conclusion.
    pub fn updated(update: U) -> Self {
        Self { update: Some(update), conclusion: None }
    }
}

/// Counters over a learner's life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct Progress {
    /// Environment steps taken (0 for the exact, sample-free learners).
    pub steps: usize,
    /// Updates made.
    pub updates: usize,
}

/// What every update's diagnostics tell the executor and generic callers.
pub trait UpdateReport {
    /// Euclidean norm of the parameter step actually taken (after the step size), when the
    /// learner knows it; the executor's [`Budget::min_step_norm`] compares with it.
    fn step_norm(&self) -> Option<f64>;
    /// The learner's own estimate of the unnormalized return `J`, when it makes one.
    fn estimated_j(&self) -> Option<f64> {
        None
    }
    /// Whether the step was projected into the policy's admissible set.
    fn projected(&self) -> bool {
        false
    }
}

/// A learning algorithm, one update per call, against an environment passed by reference.
///
/// Implemented by every learner of the crate: [`Nac`](crate::Nac),
/// [`EpisodicNac`](crate::EpisodicNac), [`ExactAscent`](crate::ExactAscent),
/// [`PolicyGradientAscent`](crate::PolicyGradientAscent) (REINFORCE and GPOMDP),
/// [`ActorCritic`](crate::ActorCritic), [`Sarsa`](crate::Sarsa),
/// [`TabularNatural`](crate::TabularNatural) and [`BradtkeLearner`](crate::BradtkeLearner).
/// Run it with an [`Executor`].
pub trait Learner<E: ?Sized> {
    /// The policy being learned.
    type Policy;
    /// Diagnostics of one update.
    type Update: UpdateReport;

    /// Performs one update, taking at most `max_steps` environment steps where the learner
    /// can stop mid-way (a step-wise learner that reaches the allowance returns
    /// `update: None`); batch learners finish their batch and may overrun it.
    ///
    /// Errors: [`AlgoError::Diverged`] when the learner left its admissible region (the
    /// executor ends the run as [`Termination::Diverged`]), any other [`AlgoError`] for a
    /// failure (a non-finite reward, a singular critic, an environment of other dimensions
    /// than the learner was built for).
    fn next_update<R: Rng + ?Sized>(
        &mut self,
        env: &E,
        rng: &mut R,
        max_steps: usize,
    ) -> Result<Iteration<Self::Update>, AlgoError>;

    /// Steps and updates over the learner's life.
    fn progress(&self) -> Progress;

    /// The current policy.
    fn policy(&self) -> &Self::Policy;

    /// Whether an update takes environment steps (`false` for the exact, sample-free
    /// learners: their step count stays 0, so only an update budget can end their run).
    fn samples_environment(&self) -> bool {
        true
    }

    /// The discounted spectral radius `√γ·ρ(A + BK)` of the current policy's closed loop,
    /// where the environment has a linear oracle and the policy a linear gain
    /// ([`Environment::gain_radius`], [`Policy::linear_gain`](nac_policy::Policy::linear_gain));
    /// `None` (the default) otherwise. The [`Executor`] reads it when a run ends: a radius
    /// `≥ 1` is an unstable final policy, which no budget or convergence test may report
    /// as a success ([`RunSummary::final_policy_stable`]).
    fn final_radius(&self, _env: &E) -> Option<f64> {
        None
    }
}

/// [`Learner::final_radius`] of a learner whose policy is `policy`.
pub(crate) fn radius_of<E: Environment + ?Sized, P: nac_policy::Policy>(env: &E, policy: &P) -> Option<f64> {
    env.gain_radius(policy.linear_gain()?)
}

/// Limits of a run, counted over the learner's life (a second run continues the count).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Budget {
    /// Maximum environment steps: a step-wise learner stops at it; a batch learner is given
    /// what is left before each update and refuses, with an error, an update whose batch
    /// alone is larger than the whole budget, so a run exceeds it by less than one batch.
    pub max_steps: usize,
    /// Maximum updates.
    pub max_updates: usize,
    /// The run ends [`Termination::Converged`] when a parameter step
    /// ([`UpdateReport::step_norm`]) falls below this (0 = never). A test for fixed step
    /// sizes: a KL-bounded step ([`StepRule::KlBounded`](crate::StepRule::KlBounded)) has
    /// `α‖w‖ = sqrt(2ε)‖w‖/sqrt(wᵀF̂w)`, which does not shrink with `w`.
    pub min_step_norm: f64,
}

impl Budget {
    /// A budget of environment steps only.
    pub fn steps(max_steps: usize) -> Self {
        Self { max_steps, max_updates: usize::MAX, min_step_norm: 0.0 }
    }

    /// A budget of updates only.
    pub fn updates(max_updates: usize) -> Self {
        Self { max_steps: usize::MAX, max_updates, min_step_norm: 0.0 }
    }

    /// This budget with at most `max_updates` updates as well.
    pub fn with_max_updates(self, max_updates: usize) -> Self {
        Self { max_updates, ..self }
    }

    /// This budget with at most `max_steps` environment steps as well.
    pub fn with_max_steps(self, max_steps: usize) -> Self {
        Self { max_steps, ..self }
    }

    /// This budget with the convergence threshold `min_step_norm`.
    pub fn with_min_step_norm(self, min_step_norm: f64) -> Self {
        Self { min_step_norm, ..self }
    }
}

impl Default for Budget {
    /// No limit at all: give at least one.
    fn default() -> Self {
        Self { max_steps: usize::MAX, max_updates: usize::MAX, min_step_norm: 0.0 }
    }
}

/// Why a run ended: the one vocabulary of every learner.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Termination {
    /// The step budget was used up.
    StepBudget,
    /// The update budget was used up.
    UpdateBudget,
    /// A parameter step fell below the budget's `min_step_norm`, or the learner's own
    /// convergence test passed.
    Converged,
    /// Every exploration σ fell below the learner's threshold.
    SigmaBelow,
    /// A policy-iteration learner's gain settled.
    GainSettled,
    /// A tabular learner's greedy policy stopped changing.
    GreedyStable,
    /// An observer asked to stop.
    Stopped,
    /// The run diverged (a state blew up, a gain left the stable set, a table exceeded its
    /// threshold), with what was observed.
    Diverged(String),
    /// An error stopped the run.
    Error(AlgoError),
}

impl Termination {
    /// Whether the run ended by a budget, a convergence test or a learner's own stopping
    /// rule: the ends an unstable final policy overrides (the executor reports those as
    /// [`Termination::Diverged`]).
    fn is_budget_or_success(&self) -> bool {
        matches!(
            self,
            Self::StepBudget
                | Self::UpdateBudget
                | Self::Converged
                | Self::SigmaBelow
                | Self::GainSettled
                | Self::GreedyStable
        )
    }

    /// A short snake-case name (`step_budget`, `update_budget`, `converged`, `sigma_below`,
    /// `gain_settled`, `greedy_stable`, `stopped`, `diverged`, `error`).
    pub fn name(&self) -> &'static str {
        match self {
            Self::StepBudget => "step_budget",
            Self::UpdateBudget => "update_budget",
            Self::Converged => "converged",
            Self::SigmaBelow => "sigma_below",
            Self::GainSettled => "gain_settled",
            Self::GreedyStable => "greedy_stable",
            Self::Stopped => "stopped",
            Self::Diverged(_) => "diverged",
            Self::Error(_) => "error",
        }
    }

    /// The reason of a divergence or the message of an error.
    pub fn detail(&self) -> Option<String> {
        match self {
            Self::Diverged(r) => Some(r.clone()),
            Self::Error(e) => Some(e.to_string()),
            _ => None,
        }
    }

    fn from_conclusion(c: Conclusion) -> Self {
        match c {
            Conclusion::Converged => Self::Converged,
            Conclusion::SigmaBelow => Self::SigmaBelow,
            Conclusion::GainSettled => Self::GainSettled,
            Conclusion::GreedyStable => Self::GreedyStable,
            Conclusion::Diverged(r) => Self::Diverged(r),
        }
    }
}

/// A sentence saying why the run ended, e.g. "the run used up its step budget" or "the
/// run diverged: the final policy is unstable (…)".
impl std::fmt::Display for Termination {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::StepBudget => f.write_str("the run used up its step budget"),
            Self::UpdateBudget => f.write_str("the run used up its update budget"),
            Self::Converged => f.write_str(
                "the run converged: a step or the learner's convergence test fell below its threshold",
            ),
            Self::SigmaBelow => f.write_str(
                "the run ended because every exploration standard deviation fell below the threshold",
            ),
            Self::GainSettled => f.write_str("the run ended because the policy-iteration gain settled"),
            Self::GreedyStable => f.write_str("the run ended because the greedy policy stopped changing"),
            Self::Stopped => f.write_str("an observer stopped the run"),
            Self::Diverged(r) => write!(f, "the run diverged: {r}"),
            Self::Error(e) => write!(f, "the run failed with an error: {e}"),
        }
    }
}

/// The outcome of a run. Check it: a run that failed or diverged still returns one, with
/// the error or the reason in [`reason`](Self::reason); [`into_result`](Self::into_result)
/// turns those into an `Err` for the `?` operator.
///
/// ```
/// use nac_algo::prelude::*;
/// use nac_env::prelude::*;
/// use nac_policy::prelude::*;
/// # fn main() -> Result<(), AlgoError> {
/// let env = CartPoleLinear::peters2003();
/// let k_star = env.lqr().optimal().unwrap().k;
/// let k0: Vec<f64> = k_star.as_slice().iter().map(|k| 0.9 * k).collect();
/// let policy = LinearGaussian::new(4, 1, &k0, &[0.5], SigmaParam::nc2008())?;
/// let mut nac = Nac::new(NacParams::default(), &env, policy, default_quadratic_basis(&env))?;
/// let summary = run(&mut nac, &env, &mut Pcg64::new(1, 1), Budget::steps(2_000)).into_result()?;
/// assert_eq!(summary.final_policy_stable, Some(true)); // the cart-pole has an oracle
/// println!("{}", summary.reason); // "the run used up its step budget"
/// # Ok(())
/// # }
/// ```
///
/// Dropping the summary unread is a warning (`#[must_use]`), an error under
/// `#![deny(unused_must_use)]`:
///
/// ```compile_fail
/// #![deny(unused_must_use)]
/// use nac_algo::prelude::*;
/// use nac_env::prelude::*;
/// use nac_policy::prelude::*;
/// let env = CartPoleLinear::peters2003();
/// let policy = LinearGaussian::new(4, 1, &[0.0; 4], &[1.0], SigmaParam::nc2008()).unwrap();
/// let mut nac = Nac::new(NacParams::default(), &env, policy, default_quadratic_basis(&env)).unwrap();
/// run(&mut nac, &env, &mut Pcg64::new(1, 1), Budget::steps(2_000)); // the summary is dropped
/// ```
#[derive(Debug, Clone, PartialEq)]
#[must_use = "a run that failed or diverged says so only in its RunSummary: check `reason` or call `into_result()`"]
pub struct RunSummary {
    /// Why the run ended.
    pub reason: Termination,
    /// Environment steps over the learner's life at the end.
    pub steps: usize,
    /// Updates over the learner's life at the end.
    pub updates: usize,
    /// Whether the final policy is stable (discounted spectral radius `√γ·ρ(A + BK) < 1`),
    /// where the environment has a linear oracle and the policy a linear gain
    /// ([`Learner::final_radius`]); `None` otherwise. `Some(false)` always comes with
    /// [`Termination::Diverged`] (or [`Termination::Stopped`] / [`Termination::Error`]).
    pub final_policy_stable: Option<bool>,
}

impl RunSummary {
    /// `Ok(self)` for a run that ended by a budget, a convergence test, a learner's own
    /// stopping rule or an observer; `Err` for a run that diverged
    /// ([`AlgoError::Diverged`], which includes an unstable final policy) or failed (the
    /// learner's error).
    pub fn into_result(self) -> Result<Self, AlgoError> {
        match self.reason {
            Termination::Error(e) => Err(e),
            Termination::Diverged(reason) => Err(AlgoError::Diverged { reason }),
            _ => Ok(self),
        }
    }
}

type ObserverFn<'o, L, U> = Box<dyn FnMut(&L, &U) -> bool + 'o>;

/// Owns the outer loop of every learner: budgets, observers and the termination.
///
/// A sample-free learner ([`Learner::samples_environment`] `false`) needs an update budget:
/// without one the run ends at once with [`Termination::Error`] naming `max_updates`.
///
/// When the run ends, the learner's [`Learner::final_radius`] (where the environment has an
/// oracle) fills [`RunSummary::final_policy_stable`]; an unstable final policy turns an end
/// by a budget, a convergence test or a stopping rule into [`Termination::Diverged`].
///
/// Per iteration: stop at the step or update budget; otherwise one
/// [`Learner::next_update`]; after an update, every observer whose period divides the
/// learner's update count is called with the learner and the update (returning `false`
/// stops the run as [`Termination::Stopped`]); then the learner's [`Conclusion`]; then the
/// budget's `min_step_norm`. An `Err` ends the run ([`AlgoError::Diverged`] as
/// [`Termination::Diverged`], anything else as [`Termination::Error`]).
pub struct Executor<'o, L, U> {
    budget: Budget,
    observers: Vec<(usize, ObserverFn<'o, L, U>)>,
}

impl<'o, L, U> Executor<'o, L, U> {
    /// An executor with the given budget and no observer.
    pub fn new(budget: Budget) -> Self {
        Self { budget, observers: Vec::new() }
    }

    /// Adds an observer called after every `every`-th update (`every = 0` is taken as 1)
    /// with the learner and the update's diagnostics; it returns `false` to stop the run.
    pub fn observe_every(mut self, every: usize, observer: impl FnMut(&L, &U) -> bool + 'o) -> Self {
        self.observers.push((every.max(1), Box::new(observer)));
        self
    }

    /// The budget.
    pub fn budget(&self) -> Budget {
        self.budget
    }

    /// Runs `learner` on `env` until the budget, an observer, a conclusion, convergence, a
    /// divergence or an error ends it. Never panics on a numerical failure.
    pub fn run<E, R>(mut self, learner: &mut L, env: &E, rng: &mut R) -> RunSummary
    where
        E: ?Sized,
        L: Learner<E, Update = U>,
        U: UpdateReport,
        R: Rng + ?Sized,
    {
        let budget = self.budget;
        if !learner.samples_environment() && budget.max_updates == usize::MAX {
            let reason = Termination::Error(AlgoError::InvalidHyperparameter {
                name: "max_updates",
                reason: "the learner takes no environment step, so a step budget cannot end its run: \
                         give an update budget"
                    .into(),
            });
            let Progress { steps, updates } = learner.progress();
            let final_policy_stable = learner.final_radius(env).map(|r| r < 1.0);
            return RunSummary { reason, steps, updates, final_policy_stable };
        }
        let reason = loop {
            let Progress { steps, updates } = learner.progress();
            if steps >= budget.max_steps {
                break Termination::StepBudget;
            }
            if updates >= budget.max_updates {
                break Termination::UpdateBudget;
            }
            let it = match learner.next_update(env, rng, budget.max_steps - steps) {
                Ok(it) => it,
                Err(AlgoError::Diverged { reason }) => break Termination::Diverged(reason),
                Err(e) => break Termination::Error(e),
            };
            let Some(update) = it.update else {
                if let Some(c) = it.conclusion {
                    break Termination::from_conclusion(c);
                }
                continue;
            };
            let n = learner.progress().updates;
            let mut stop = false;
            for (every, obs) in &mut self.observers {
                if n.is_multiple_of(*every) && !obs(learner, &update) {
                    stop = true;
                }
            }
            if stop {
                break Termination::Stopped;
            }
            if let Some(c) = it.conclusion {
                break Termination::from_conclusion(c);
            }
            if update.step_norm().is_some_and(|s| s < budget.min_step_norm) {
                break Termination::Converged;
            }
        };
        let Progress { steps, updates } = learner.progress();
        let radius = learner.final_radius(env);
        let reason = match radius {
            Some(r) if r >= 1.0 && reason.is_budget_or_success() => Termination::Diverged(format!(
                "the final policy is unstable (discounted spectral radius {r:.4} >= 1) after the run \
                 ended by `{}`; a safety region that truncates episodes can hide an unstable gain",
                reason.name()
            )),
            _ => reason,
        };
        RunSummary { reason, steps, updates, final_policy_stable: radius.map(|r| r < 1.0) }
    }
}

/// Runs `learner` on `env` within `budget`, with no observer: the shortest way to train.
pub fn run<E, L, R>(learner: &mut L, env: &E, rng: &mut R, budget: Budget) -> RunSummary
where
    E: ?Sized,
    L: Learner<E>,
    R: Rng + ?Sized,
{
    Executor::<L, L::Update>::new(budget).run(learner, env, rng)
}

/// Checks, in `O(1)`, that an environment has the dimensions a learner was built for.
///
/// Errors: [`AlgoError::DimensionMismatch`].
pub(crate) fn check_env_dims<E: Environment + ?Sized>(env: &E, n: usize, m: usize) -> Result<(), AlgoError> {
    crate::error::check_dim("environment state dimension (vs construction)", n, env.state_dim())?;
    crate::error::check_dim("environment action dimension (vs construction)", m, env.action_dim())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episodic_nac::{EpisodicNacCriticConfig, EpisodicNacParams, EpisodicNacUpdate};
    use crate::reinforce::{
        Baseline, Estimator, Horizon, PolicyGradientEstimatorConfig, PolicyGradientParams,
        PolicyGradientUpdate,
    };
    use crate::step_rule::StepRule;
    use crate::{EpisodicNac, PolicyGradientAscent};
    use nac_env::{Environment, Lqr, LqrParams, Step};
    use nac_linalg::Matrix;
    use nac_policy::{LinearGaussian, Policy, SigmaParam};
    use rand::Rng;
    use rand_pcg::Pcg64;

    fn lqr() -> Lqr {
        let one = |v: f64| Matrix::from_diag(&[v]);
        let mut p = LqrParams::new(one(1.0), one(1.0), one(0.5), one(0.05), 0.95);
        p.mu0 = Some(vec![0.3]);
        p.s0 = Some(one(0.04));
        Lqr::new(p).unwrap()
    }

    fn policy() -> LinearGaussian {
        LinearGaussian::new(1, 1, &[-0.3], &[0.5], SigmaParam::nc2008()).unwrap()
    }

    fn pg() -> PolicyGradientAscent<LinearGaussian> {
        let c = PolicyGradientParams {
            estimator: PolicyGradientEstimatorConfig {
                estimator: Estimator::Gpomdp,
                baseline: Baseline::VarianceOptimal,
                horizon: Horizon::Fixed(50),
            },
            alpha: 0.05,
            normalized: true,
            rollouts_per_update: 10,
        };
        PolicyGradientAscent::new(c, &lqr(), policy()).unwrap()
    }

    fn enac() -> EpisodicNac<LinearGaussian> {
        let c = EpisodicNacParams {
            critic: EpisodicNacCriticConfig { horizon: Horizon::Fixed(50), baseline: true },
            step: StepRule::Fixed { alpha: 0.1 },
            rollouts_per_update: Some(10),
        };
        EpisodicNac::new(c, &lqr(), policy()).unwrap()
    }

    fn budget(max_steps: usize, max_updates: usize, min_step_norm: f64) -> Budget {
        Budget { max_steps, max_updates, min_step_norm }
    }

    /// The executor with no observer, or with one that always continues.
    fn go<L: Learner<E>, E: ?Sized>(l: &mut L, env: &E, rng: &mut Pcg64, b: Budget) -> RunSummary {
        run(l, env, rng, b)
    }

    /// A system whose reward turns NaN after a few steps (a user's faulty environment).
    #[derive(Debug, Clone)]
    struct NanAfter(Lqr);
    impl Environment for NanAfter {
        fn state_dim(&self) -> usize {
            1
        }
        fn action_dim(&self) -> usize {
            1
        }
        fn discount(&self) -> f64 {
            self.0.discount()
        }
        fn reset<R: Rng + ?Sized>(&self, rng: &mut R, x: &mut [f64]) {
            self.0.reset(rng, x)
        }
        fn step<R: Rng + ?Sized>(&self, x: &[f64], u: &[f64], rng: &mut R, next: &mut [f64]) -> Step {
            let mut s = self.0.step(x, u, rng, next);
            if x[0].abs() < 0.25 {
                s.reward = f64::NAN;
            }
            s
        }
    }

    #[test]
    fn the_executor_ends_batch_learners_for_every_reason_and_counts_steps() {
        let env = lqr();
        let mut rng = Pcg64::new(3, 5);
        // update budget: 4 updates of 10 rollouts × 50 steps
        let mut l = pg();
        let s = go(&mut l, &env, &mut rng, budget(usize::MAX, 4, 0.0));
        assert_eq!((s.reason, s.updates, s.steps), (Termination::UpdateBudget, 4, 2000));
        assert_eq!((l.updates(), l.steps()), (4, 2000));
        // a second call continues the count: the budget is over the learner's life
        let s = go(&mut l, &env, &mut rng, budget(usize::MAX, 6, 0.0));
        assert_eq!((s.reason, s.updates, s.steps), (Termination::UpdateBudget, 6, 3000));
        // step budget: checked before each update, so one batch may overrun it
        let mut e = enac();
        let s = go(&mut e, &env, &mut rng, budget(1200, usize::MAX, 0.0));
        assert_eq!((s.reason, s.updates, s.steps), (Termination::StepBudget, 3, 1500));
        // the observer stops the run; it sees the learner after the update
        let mut seen = Vec::new();
        let s = Executor::new(budget(usize::MAX, 100, 0.0))
            .observe_every(1, |l: &PolicyGradientAscent<LinearGaussian>, u: &PolicyGradientUpdate| {
                assert_eq!(l.updates(), u.update);
                seen.push(u.update);
                u.update < 3
            })
            .run(&mut pg(), &env, &mut rng);
        assert_eq!((s.reason, s.updates, seen), (Termination::Stopped, 3, vec![1, 2, 3]));
        // converged: every real step is below an enormous threshold
        for s in [
            go(&mut pg(), &env, &mut rng, budget(usize::MAX, 100, 1e9)),
            go(&mut enac(), &env, &mut rng, budget(usize::MAX, 100, 1e9)),
        ] {
            assert_eq!((s.reason, s.updates), (Termination::Converged, 1));
        }
        // and never below a zero threshold
        let s = go(&mut enac(), &env, &mut rng, budget(usize::MAX, 5, 0.0));
        assert_eq!(s.reason, Termination::UpdateBudget);
        // observers run every k updates, and several may watch one run
        let (mut every1, mut every3) = (Vec::new(), Vec::new());
        let s = Executor::new(budget(usize::MAX, 7, 0.0))
            .observe_every(1, |_: &EpisodicNac<LinearGaussian>, u: &EpisodicNacUpdate| {
                every1.push(u.update);
                true
            })
            .observe_every(3, |_, u| {
                every3.push(u.update);
                true
            })
            .run(&mut enac(), &env, &mut rng);
        assert_eq!((s.reason, s.updates), (Termination::UpdateBudget, 7));
        assert_eq!((every1, every3), ((1..=7).collect::<Vec<_>>(), vec![3, 6]));
    }

    #[test]
    fn a_sample_free_learner_needs_an_update_budget() {
        use crate::true_gradient::{AscentKind, ExactAscent, ExactAscentParams};
        let env = lqr();
        let mut asc =
            ExactAscent::new(ExactAscentParams::new(AscentKind::Natural, 0.1), &env, policy()).unwrap();
        let s = go(&mut asc, &env, &mut Pcg64::new(1, 1), Budget::steps(10));
        assert!(
            matches!(
                s.reason,
                Termination::Error(AlgoError::InvalidHyperparameter { name: "max_updates", .. })
            ),
            "{s:?}"
        );
        assert_eq!(s.updates, 0);
        let s = go(&mut asc, &env, &mut Pcg64::new(1, 1), Budget::steps(10).with_max_updates(3));
        assert_eq!((s.reason, s.updates, s.steps), (Termination::UpdateBudget, 3, 0));
    }

    #[test]
    fn a_faulty_environment_ends_the_run_with_a_typed_error() {
        let env = NanAfter(lqr());
        let mut rng = Pcg64::new(3, 6);
        let mut l = PolicyGradientAscent::new(
            PolicyGradientParams {
                estimator: PolicyGradientEstimatorConfig {
                    estimator: Estimator::Reinforce,
                    baseline: Baseline::None,
                    horizon: Horizon::Fixed(50),
                },
                alpha: 0.05,
                normalized: true,
                rollouts_per_update: 10,
            },
            &env,
            policy(),
        )
        .unwrap();
        let theta0 = l.policy().params().to_vec();
        let s = go(&mut l, &env, &mut rng, budget(usize::MAX, 10, 0.0));
        assert!(matches!(s.reason, Termination::Error(AlgoError::NonFinite { .. })), "{:?}", s.reason);
        assert_eq!(s.updates, 0);
        assert_eq!(l.policy().params(), &theta0[..], "parameters changed by a failed update");
        let mut e = EpisodicNac::new(
            EpisodicNacParams {
                critic: EpisodicNacCriticConfig { horizon: Horizon::Fixed(50), baseline: true },
                step: StepRule::Fixed { alpha: 0.1 },
                rollouts_per_update: Some(10),
            },
            &env,
            policy(),
        )
        .unwrap();
        let s = go(&mut e, &env, &mut rng, budget(usize::MAX, 10, 0.0));
        assert!(matches!(s.reason, Termination::Error(AlgoError::NonFinite { .. })), "{:?}", s.reason);
        assert!(e.policy().params().iter().all(|v| v.is_finite()));
    }
}
