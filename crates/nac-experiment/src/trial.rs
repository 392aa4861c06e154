//! One trial of each algorithm: build the learner, run it within the limits, record the
//! learning curve with the oracle's `J` after every recorded update.

use crate::build::{AnyBasis, AnyEnv, AnyPolicy, Oracle};
use crate::plan::{AlgoPlan, Prepared};
use crate::seed::rng_for;
use nac_algo::prelude::*;
use nac_algo::{
    ActorCritic, BradtkeIteration, BradtkeLearner, ExactAscent, ExactAscentUpdate, Sarsa, TabularNatural,
};
use nac_env::{DiscreteMdp, Environment, Lqr};
use nac_policy::{LinearGaussian, Policy};
use rand_pcg::Pcg64;
use serde_json::{Map, Value};
use std::sync::atomic::{AtomicBool, Ordering};

/// Stream tags of the per-trial generators (initial policy; learning).
const INIT_TAG: &str = "xtask-run/init";
const LEARN_TAG: &str = "xtask-run/learn";

/// One row of a learning curve: the state after a recorded update (row `update = 0` is the
/// initial policy). The rows of `curve.csv`, and what a trial's observer is shown.
#[derive(Debug, Clone, PartialEq)]
pub struct UpdateRow {
    /// Updates so far (steps for the step-wise actor-critic).
    pub update: usize,
    /// Environment steps so far (0 for the exact, sample-free learners).
    pub steps: u64,
    /// The oracle's `J` of the current policy (`−∞` when unstable; `None` without oracle).
    pub j: Option<f64>,
    /// The learner's own estimate of `J`, when it has one.
    pub j_estimate: Option<f64>,
    /// The norm of the parameter step of this update (`‖αw‖` for NAC), when the learner
    /// reports one (`None` for the initial row and a final row that is no update).
    pub step_norm: Option<f64>,
}

/// What one trial produced.
#[derive(Debug, Clone)]
pub struct TrialOutcome {
    /// The trial's index.
    pub trial: usize,
    /// Why it ended (`step_budget`, `update_budget`, `converged`, `sigma_below`,
    /// `gain_settled`, `greedy_stable`, `diverged`, `error`; `stopped` when the caller's
    /// observer stopped it).
    pub termination: &'static str,
    /// The reason of a divergence or the message of an error.
    pub detail: Option<String>,
    /// Environment steps taken.
    pub steps: u64,
    /// Updates made.
    pub updates: usize,
    /// Initial parameters θ.
    pub initial_params: Vec<f64>,
    /// Final parameters θ.
    pub final_params: Vec<f64>,
    /// The learning curve (the initial policy first).
    pub curve: Vec<UpdateRow>,
    /// Algorithm-specific diagnostics (a JSON object).
    pub diagnostics: Map<String, Value>,
    /// Whether the final policy is stable by the environment's oracle (discounted spectral
    /// radius of the closed loop below 1; `None` without an oracle). An unstable final
    /// policy ends the trial `diverged` whatever the budget (the library's executor).
    pub final_policy_stable: Option<bool>,
}

impl TrialOutcome {
    /// The oracle's `J` at the end of the trial.
    pub fn final_j(&self) -> Option<f64> {
        self.curve.last().and_then(|p| p.j)
    }

    /// A trial that ended with an error before it could run (`termination = "error"`).
    pub(crate) fn failed(trial: usize, message: String) -> Self {
        Self {
            trial,
            termination: "error",
            detail: Some(message),
            steps: 0,
            updates: 0,
            initial_params: Vec::new(),
            final_params: Vec::new(),
            curve: Vec::new(),
            diagnostics: Map::new(),
            final_policy_stable: None,
        }
    }
}

/// A JSON number, or the strings `"inf"`, `"-inf"`, `"nan"` (JSON has no non-finite numbers).
pub fn num(v: f64) -> Value {
    serde_json::Number::from_f64(v).map_or_else(|| Value::String(crate::output::fmt_num(v)), Value::Number)
}

/// A caller's per-row callback: sees every row as it is recorded and returns `false` to
/// stop the trial (which then ends with termination `stopped`).
pub type Observer<'a> = &'a mut dyn FnMut(&UpdateRow) -> bool;

/// Records every `every`-th update, and always the last one, showing each row to the
/// caller's observer.
struct Curve<'a, 'o> {
    points: Vec<UpdateRow>,
    every: usize,
    oracle: &'a Oracle,
    observer: Option<Observer<'o>>,
    /// Whether the observer asked to stop.
    stopped: bool,
    /// Set from another thread to stop the trial at its next update (Ctrl-C from Python).
    cancel: Option<&'o AtomicBool>,
}

impl<'a, 'o> Curve<'a, 'o> {
    fn new(oracle: &'a Oracle, every: usize, j0: Option<f64>, observer: Option<Observer<'o>>) -> Self {
        let mut c = Self { points: Vec::new(), every, oracle, observer, stopped: false, cancel: None };
        c.push(UpdateRow { update: 0, steps: 0, j: j0, j_estimate: None, step_norm: None });
        c
    }

    /// Records `row` and shows it to the observer; `false` when the observer asks to stop.
    fn push(&mut self, row: UpdateRow) -> bool {
        let go = self.observer.as_mut().is_none_or(|f| f(&row));
        self.points.push(row);
        self.stopped |= !go;
        go
    }

    /// Adds the final state unless the last recorded point already is it.
    fn finish(&mut self, update: usize, steps: u64, j: Option<f64>) {
        if self.points.last().is_none_or(|p| p.update != update) {
            // the trial has ended: the observer's answer no longer matters
            let stopped = self.stopped;
            self.push(UpdateRow { update, steps, j, j_estimate: None, step_norm: None });
            self.stopped = stopped;
        }
    }
}

fn trial_rngs(p: &Prepared, trial: usize) -> (Pcg64, Pcg64) {
    (rng_for(p.config.seed, INIT_TAG, trial as u64), rng_for(p.config.seed, LEARN_TAG, trial as u64))
}

/// Per-update counters some learners report in `diagnostics`.
#[derive(Debug, Clone, Copy)]
struct Tally {
    projected: usize,
    failed_solves: usize,
    condition: f64,
}

/// What a trial needs of a learner beyond [`Learner`]: how the oracle scores its policy,
/// what parameters it ends with, and its own diagnostics. Each learner states only these
/// facts; the loop is the library's [`Executor`].
trait TrialLearner<E: ?Sized>: Learner<E> {
    /// Whether the trial stops (as a divergence) when the oracle sees the gain leave the
    /// discounted-stable set; then `J` is computed after every update.
    const STOP_WHEN_UNSTABLE: bool = false;
    /// The oracle's `J` of the current policy.
    fn j(&self, oracle: &Oracle) -> Option<f64>;
    /// The learned parameters (θ, the gain or the Q-table).
    fn final_params(&self) -> Vec<f64>;
    /// Adds the update to the counters.
    fn tally(_update: &Self::Update, _t: &mut Tally) {}
    /// Writes the learner's diagnostics.
    fn diagnostics(&self, _t: &Tally, _diag: &mut Map<String, Value>) {}
}

type NacLearner = Nac<AnyPolicy, AnyBasis>;

impl TrialLearner<AnyEnv> for NacLearner {
    fn j(&self, oracle: &Oracle) -> Option<f64> {
        oracle.j(self.policy())
    }
    fn final_params(&self) -> Vec<f64> {
        self.policy().params().to_vec()
    }
    fn tally(u: &NacUpdate, t: &mut Tally) {
        t.projected += usize::from(u.projected);
        t.failed_solves += u.failed_solves;
        t.condition = u.critic_condition;
    }
    fn diagnostics(&self, t: &Tally, diag: &mut Map<String, Value>) {
        diag.insert("projected_updates".into(), t.projected.into());
        diag.insert("failed_critic_solves".into(), (t.failed_solves + self.failed_solves()).into());
        diag.insert("last_critic_condition".into(), num(t.condition));
    }
}

impl TrialLearner<Lqr> for ExactAscent {
    fn j(&self, oracle: &Oracle) -> Option<f64> {
        let p = Learner::<Lqr>::policy(self);
        let mut sigma = vec![0.0; p.action_dim()];
        p.sigmas(&mut sigma);
        oracle.j_gain(p.gain(), &sigma)
    }
    fn final_params(&self) -> Vec<f64> {
        Learner::<Lqr>::policy(self).params().to_vec()
    }
    fn tally(u: &ExactAscentUpdate, t: &mut Tally) {
        t.projected += usize::from(u.projected);
    }
    fn diagnostics(&self, t: &Tally, diag: &mut Map<String, Value>) {
        diag.insert("projected_updates".into(), t.projected.into());
    }
}

macro_rules! batch_learner {
    ($ty:ty) => {
        impl TrialLearner<AnyEnv> for $ty {
            const STOP_WHEN_UNSTABLE: bool = true;
            fn j(&self, oracle: &Oracle) -> Option<f64> {
                oracle.j(self.policy())
            }
            fn final_params(&self) -> Vec<f64> {
                self.policy().params().to_vec()
            }
            fn tally(u: &Self::Update, t: &mut Tally) {
                t.projected += usize::from(u.projected());
            }
            fn diagnostics(&self, t: &Tally, diag: &mut Map<String, Value>) {
                diag.insert("projected_updates".into(), t.projected.into());
            }
        }
    };
}
batch_learner!(PolicyGradientAscent<AnyPolicy>);
batch_learner!(EpisodicNac<AnyPolicy>);

fn greedy(actions: Vec<usize>) -> Value {
    Value::Array(actions.into_iter().map(Value::from).collect())
}

impl TrialLearner<AnyEnv> for ActorCritic<AnyPolicy> {
    fn j(&self, oracle: &Oracle) -> Option<f64> {
        oracle.j(self.policy())
    }
    fn final_params(&self) -> Vec<f64> {
        self.policy().params().to_vec()
    }
    fn diagnostics(&self, _: &Tally, diag: &mut Map<String, Value>) {
        diag.insert("greedy_actions".into(), greedy(self.greedy_actions()));
    }
}

impl TrialLearner<AnyEnv> for Sarsa {
    fn j(&self, oracle: &Oracle) -> Option<f64> {
        oracle.j_tabular(self.policy())
    }
    fn final_params(&self) -> Vec<f64> {
        self.q().to_vec()
    }
    fn diagnostics(&self, _: &Tally, diag: &mut Map<String, Value>) {
        diag.insert("greedy_actions".into(), greedy(self.greedy_actions()));
    }
}

impl TrialLearner<DiscreteMdp> for TabularNatural<AnyPolicy> {
    fn j(&self, oracle: &Oracle) -> Option<f64> {
        oracle.j(Learner::<DiscreteMdp>::policy(self))
    }
    fn final_params(&self) -> Vec<f64> {
        Learner::<DiscreteMdp>::policy(self).params().to_vec()
    }
}

impl TrialLearner<AnyEnv> for BradtkeLearner {
    /// The greedy gain's noise-free `J` (Bradtke's σ is exploration only).
    fn j(&self, oracle: &Oracle) -> Option<f64> {
        let p = Learner::<AnyEnv>::policy(self);
        oracle.j_gain(self.gain(), &vec![0.0; p.action_dim()])
    }
    fn final_params(&self) -> Vec<f64> {
        self.gain().to_vec()
    }
    fn tally(u: &BradtkeIteration, t: &mut Tally) {
        t.condition = u.critic_condition;
    }
    fn diagnostics(&self, t: &Tally, diag: &mut Map<String, Value>) {
        diag.insert("last_critic_condition".into(), num(t.condition));
    }
}

/// What [`drive`] returns: the end, the counts, the final parameters.
struct Driven {
    reason: Termination,
    steps: usize,
    updates: usize,
    final_params: Vec<f64>,
    final_policy_stable: Option<bool>,
}

/// The one trial loop: the library's executor with two observers, one recording the curve
/// every `record_every` updates, one keeping the diagnostics (and, for the batch learners,
/// stopping when the gain leaves the stable set).
fn drive<E: ?Sized, L: TrialLearner<E>>(
    learner: &mut L,
    env: &E,
    rng: &mut Pcg64,
    budget: Budget,
    curve: &mut Curve<'_, '_>,
    diag: &mut Map<String, Value>,
) -> Driven {
    let oracle = curve.oracle;
    let every = curve.every;
    let cancel = curve.cancel;
    let mut tally = Tally { projected: 0, failed_solves: 0, condition: f64::NAN };
    let summary = {
        let tally = &mut tally;
        let curve = &mut *curve;
        Executor::new(budget)
            .observe_every(1, move |l: &L, u: &L::Update| {
                L::tally(u, tally);
                if cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
                    return false;
                }
                !L::STOP_WHEN_UNSTABLE || l.j(oracle) != Some(f64::NEG_INFINITY)
            })
            .observe_every(every, move |l: &L, u: &L::Update| {
                // one call per update: each update index is pushed once
                let p = l.progress();
                curve.push(UpdateRow {
                    update: p.updates,
                    steps: p.steps as u64,
                    j: l.j(oracle),
                    j_estimate: u.estimated_j(),
                    step_norm: u.step_norm(),
                })
            })
            .run(learner, env, rng)
    };
    curve.finish(summary.updates, summary.steps as u64, learner.j(oracle));
    learner.diagnostics(&tally, diag);
    Driven {
        reason: summary.reason,
        steps: summary.steps,
        updates: summary.updates,
        final_params: learner.final_params(),
        final_policy_stable: summary.final_policy_stable,
    }
}

fn missing(what: &'static str) -> AlgoError {
    AlgoError::InvalidHyperparameter { name: what, reason: "missing".into() }
}

fn gaussian(policy: AnyPolicy) -> Result<LinearGaussian, AlgoError> {
    match policy {
        AnyPolicy::Gaussian(lg) => Ok(lg),
        _ => Err(missing("linear_gaussian policy")),
    }
}

/// Builds the learner of the plan for `policy` and runs it (`run = false`: only builds it,
/// the library's own checks).
fn build_and_drive(
    p: &Prepared,
    policy: AnyPolicy,
    rng: &mut Pcg64,
    curve: &mut Curve<'_, '_>,
    diag: &mut Map<String, Value>,
    run: bool,
) -> Result<Option<Driven>, AlgoError> {
    let lim = p.limits;
    let budget =
        Budget { max_steps: lim.max_steps, max_updates: lim.max_updates, min_step_norm: lim.min_step_norm };
    macro_rules! go {
        ($learner:expr, $env:expr) => {{
            let mut l = $learner;
            Ok(run.then(|| drive(&mut l, $env, rng, budget, curve, diag)))
        }};
    }
    match &p.algo {
        AlgoPlan::Nac(c) => {
            let basis = p.basis.clone().ok_or_else(|| missing("basis"))?;
            go!(Nac::new(*c, &p.env, policy, basis)?, &p.env)
        }
        AlgoPlan::TrueGradient(c) => {
            let lqr = p.env.lqr().ok_or_else(|| missing("LQR oracle"))?;
            go!(ExactAscent::new(*c, lqr, gaussian(policy)?)?, lqr)
        }
        AlgoPlan::PolicyGradient(c) => go!(PolicyGradientAscent::new(*c, &p.env, policy)?, &p.env),
        AlgoPlan::EpisodicNac(c) => go!(EpisodicNac::new(*c, &p.env, policy)?, &p.env),
        AlgoPlan::ActorCritic(c) => go!(ActorCritic::new(*c, &p.env, policy)?, &p.env),
        AlgoPlan::Sarsa(c) => go!(Sarsa::with_q(*c, &p.env, policy.params())?, &p.env),
        AlgoPlan::TabularNatural(c) => {
            let mdp = p.env.mdp().ok_or_else(|| missing("discrete environment"))?;
            go!(TabularNatural::new(*c, mdp, policy)?, mdp)
        }
        AlgoPlan::Bradtke(c) => {
            let lg = gaussian(policy)?;
            go!(BradtkeLearner::new(c.clone(), &p.env, lg.gain())?, &p.env)
        }
    }
}

/// Why [`dry_run`] could not build trial 0 ([`prepare`](crate::prepare::prepare) places
/// each in the configuration).
#[derive(Debug, Clone, PartialEq)]
pub enum DryRunError {
    /// The initial policy could not be drawn or built (the message says why).
    Policy(String),
    /// The library refused the learner.
    Algo(AlgoError),
}

/// Builds trial 0's initial policy and learner: the library's own checks, run once before
/// any trial.
pub fn dry_run(p: &Prepared) -> Result<(), DryRunError> {
    let (mut init, mut rng) = trial_rngs(p, 0);
    let policy = p.policy.initial(&p.oracle, &mut init).map_err(DryRunError::Policy)?;
    let mut curve = Curve::new(&p.oracle, 1, None, None);
    build_and_drive(p, policy, &mut rng, &mut curve, &mut Map::new(), false)
        .map(|_| ())
        .map_err(DryRunError::Algo)
}

/// Why a trial whose gain left the discounted-stable set (the oracle's `J = −∞`) ended.
const LEFT_STABLE_SET: &str = "the gain left the discounted-stable set";

/// A run's end as the trial reports it. The trials' observers stop a run only when the
/// oracle sees the gain leave the discounted-stable set, so `Stopped` is that divergence.
fn reason(t: &Termination) -> (&'static str, Option<String>) {
    match t {
        Termination::Stopped => ("diverged", Some(LEFT_STABLE_SET.into())),
        t => (t.name(), t.detail()),
    }
}

/// Why a trial that its observer stopped ended.
const STOPPED_BY_OBSERVER: &str = "the caller's observer stopped the trial";

/// Runs trial `trial` of the prepared experiment. Never panics on a numerical failure: it
/// ends the trial with `termination = "error"` or `"diverged"` and the reason.
pub fn run_trial(p: &Prepared, trial: usize) -> TrialOutcome {
    run_trial_observed(p, trial, None)
}

/// [`run_trial`], showing every recorded row of the curve to `observer` as it is recorded
/// (the initial policy's row first, the final state last); when the observer returns
/// `false` the trial stops there with termination `stopped`. The observer only watches: the
/// trial's numbers are the same bits with or without it.
pub fn run_trial_observed(p: &Prepared, trial: usize, observer: Option<Observer<'_>>) -> TrialOutcome {
    run_trial_with(p, trial, observer, None)
}

/// [`run_trial`] that stops at its next update once `cancel` is set (termination
/// `stopped`, detail "cancelled"); the caller discards such a trial.
pub fn run_trial_cancellable(p: &Prepared, trial: usize, cancel: &AtomicBool) -> TrialOutcome {
    run_trial_with(p, trial, None, Some(cancel))
}

fn run_trial_with<'o>(
    p: &Prepared,
    trial: usize,
    observer: Option<Observer<'o>>,
    cancel: Option<&'o AtomicBool>,
) -> TrialOutcome {
    let (mut init, mut rng) = trial_rngs(p, trial);
    let policy = match p.policy.initial(&p.oracle, &mut init) {
        Ok(pol) => pol,
        Err(e) => return TrialOutcome::failed(trial, e),
    };
    let initial_params = policy.params().to_vec();
    let oracle = &p.oracle;
    let j0 = match &p.algo {
        AlgoPlan::Bradtke(_) => oracle.j_gain(&gain_of(&policy), &vec![0.0; p.env.action_dim()]),
        _ => oracle.j(&policy),
    };
    let mut curve = Curve::new(oracle, p.limits.record_every, j0, observer);
    curve.cancel = cancel;
    if curve.stopped {
        return TrialOutcome {
            trial,
            termination: "stopped",
            detail: Some(STOPPED_BY_OBSERVER.into()),
            steps: 0,
            updates: 0,
            final_params: initial_params.clone(),
            initial_params,
            curve: curve.points,
            diagnostics: Map::new(),
            final_policy_stable: None,
        };
    }
    let mut diag = Map::new();
    let driven = match build_and_drive(p, policy, &mut rng, &mut curve, &mut diag, true) {
        Ok(Some(d)) => d,
        Ok(None) => return TrialOutcome::failed(trial, "internal: the learner did not run".into()),
        Err(e) => return TrialOutcome::failed(trial, e.to_string()),
    };
    let (termination, detail) = match driven.reason {
        Termination::Stopped if curve.stopped => ("stopped", Some(STOPPED_BY_OBSERVER.to_string())),
        Termination::Stopped if cancel.is_some_and(|c| c.load(Ordering::Relaxed)) => {
            ("stopped", Some("cancelled".to_string()))
        }
        ref t => reason(t),
    };
    TrialOutcome {
        trial,
        termination,
        detail,
        steps: driven.steps as u64,
        updates: driven.updates,
        initial_params,
        final_params: driven.final_params,
        curve: curve.points,
        diagnostics: diag,
        final_policy_stable: driven.final_policy_stable,
    }
}

fn gain_of(policy: &AnyPolicy) -> Vec<f64> {
    match policy {
        AnyPolicy::Gaussian(g) => g.gain().to_vec(),
        _ => Vec::new(),
    }
}
