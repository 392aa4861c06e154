//! One trial of each algorithm: build the learner, run it within the limits, record the
//! learning curve with the oracle's `J` after every recorded update.

use super::build::{AnyEnv, AnyPolicy, Oracle};
use super::prepare::{AlgoPlan, ConfigError, Limits, Prepared, algo_error};
use crate::reproduce::rng_for;
use nac_algo::AlgoError;
use nac_algo::actor_critic::{ActorCritic, StopReason};
use nac_algo::bradtke::BradtkeLearner;
use nac_algo::episodic_nac::EpisodicNac;
use nac_algo::nac::{Budget, Nac, Termination};
use nac_algo::reinforce::PolicyGradientAscent;
use nac_algo::sarsa::Sarsa;
use nac_algo::tabular_natural::natural_gradient;
use nac_algo::true_gradient::{AscentTermination, ExactAscent};
use nac_env::Environment;
use nac_policy::Policy;
use rand_pcg::Pcg64;
use serde_json::{Map, Value};

/// Stream tags of the per-trial generators (initial policy; learning).
const INIT_TAG: &str = "xtask-run/init";
const LEARN_TAG: &str = "xtask-run/learn";

/// One point of a learning curve.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// Updates so far (steps for the step-wise actor-critic).
    pub update: usize,
    /// Environment steps so far (0 for the exact, sample-free learners).
    pub steps: u64,
    /// The oracle's `J` of the current policy (`−∞` when unstable; `None` without oracle).
    pub j: Option<f64>,
    /// The learner's own estimate of `J`, when it has one.
    pub j_estimate: Option<f64>,
}

/// What one trial produced.
#[derive(Debug, Clone)]
pub struct TrialOutcome {
    /// The trial's index.
    pub trial: usize,
    /// Why it ended (`step_budget`, `update_budget`, `converged`, `sigma_below`,
    /// `gain_settled`, `greedy_stable`, `diverged`, `error`).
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
    pub curve: Vec<Point>,
    /// Algorithm-specific diagnostics (a JSON object).
    pub diagnostics: Map<String, Value>,
}

impl TrialOutcome {
    /// The oracle's `J` at the end of the trial.
    pub fn final_j(&self) -> Option<f64> {
        self.curve.last().and_then(|p| p.j)
    }

    fn failed(trial: usize, message: String) -> Self {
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
        }
    }
}

/// A JSON number, or the strings `"inf"`, `"-inf"`, `"nan"` (JSON has no non-finite numbers).
pub fn num(v: f64) -> Value {
    serde_json::Number::from_f64(v)
        .map_or_else(|| Value::String(crate::reproduce::output::fmt_num(v)), Value::Number)
}

/// Records every `every`-th update, and always the last one.
struct Curve<'a> {
    points: Vec<Point>,
    every: usize,
    oracle: &'a Oracle,
}

impl<'a> Curve<'a> {
    fn new(oracle: &'a Oracle, every: usize, j0: Option<f64>) -> Self {
        Self { points: vec![Point { update: 0, steps: 0, j: j0, j_estimate: None }], every, oracle }
    }

    fn due(&self, update: usize) -> bool {
        update.is_multiple_of(self.every)
    }

    fn push(&mut self, update: usize, steps: u64, j: Option<f64>, j_estimate: Option<f64>) {
        if self.points.last().is_some_and(|p| p.update == update) {
            self.points.pop();
        }
        self.points.push(Point { update, steps, j, j_estimate });
    }

    /// Adds the final state unless the last recorded point already is it.
    fn finish(&mut self, update: usize, steps: u64, j: Option<f64>) {
        if self.points.last().is_none_or(|p| p.update != update) {
            self.points.push(Point { update, steps, j, j_estimate: None });
        }
    }
}

fn trial_rngs(p: &Prepared, trial: usize) -> (Pcg64, Pcg64) {
    (rng_for(p.config.seed, INIT_TAG, trial as u64), rng_for(p.config.seed, LEARN_TAG, trial as u64))
}

/// The learner of each algorithm, built but not run.
enum Learner<'a> {
    Nac(Box<Nac<AnyEnv, AnyPolicy, super::build::AnyBasis>>),
    Exact(Box<ExactAscent<'a>>),
    Pg(Box<PolicyGradientAscent<AnyPolicy>>),
    Ac(Box<ActorCritic<AnyPolicy>>),
    Enac(Box<EpisodicNac<AnyPolicy>>),
    Sarsa(Box<Sarsa>),
    Tabular(AnyPolicy),
    Bradtke(Box<BradtkeLearner>),
}

fn build<'a>(p: &'a Prepared, policy: AnyPolicy) -> Result<Learner<'a>, AlgoError> {
    let lim = p.limits;
    let missing =
        |what: &'static str| AlgoError::InvalidHyperparameter { name: what, reason: "missing".into() };
    Ok(match &p.algo {
        AlgoPlan::Nac(c, max_condition) => {
            let basis = p.basis.clone().ok_or_else(|| missing("basis"))?;
            let mut nac = Nac::new(p.env.clone(), policy, basis, *c)?;
            nac.set_critic_max_condition(*max_condition)?;
            Learner::Nac(Box::new(nac))
        }
        AlgoPlan::TrueGradient(c) => {
            let lqr = p.env.lqr().ok_or_else(|| missing("LQR oracle"))?;
            let AnyPolicy::Gaussian(lg) = policy else { return Err(missing("linear_gaussian policy")) };
            let mut c = *c;
            c.max_updates = lim.max_updates;
            Learner::Exact(Box::new(ExactAscent::new(lqr, lg, c)?))
        }
        AlgoPlan::PolicyGradient(c) => Learner::Pg(Box::new(PolicyGradientAscent::new(*c, &p.env, policy)?)),
        AlgoPlan::ActorCritic(c) => {
            let mdp = p.env.mdp().ok_or_else(|| missing("discrete environment"))?;
            Learner::Ac(Box::new(ActorCritic::new(*c, policy, mdp.n_states(), mdp.n_actions())?))
        }
        AlgoPlan::TabularNatural { .. } => Learner::Tabular(policy),
        AlgoPlan::EpisodicNac(c) => Learner::Enac(Box::new(EpisodicNac::new(*c, &p.env, policy)?)),
        AlgoPlan::Sarsa(c) => {
            let mdp = p.env.mdp().ok_or_else(|| missing("discrete environment"))?;
            Learner::Sarsa(Box::new(Sarsa::with_q(*c, mdp.n_states(), mdp.n_actions(), policy.params())?))
        }
        AlgoPlan::Bradtke(c) => {
            let AnyPolicy::Gaussian(lg) = policy else { return Err(missing("linear_gaussian policy")) };
            let mut c = c.clone();
            c.max_iterations = lim.max_updates;
            Learner::Bradtke(Box::new(BradtkeLearner::new(c, &p.env, lg.gain())?))
        }
    })
}

/// Builds trial 0's initial policy and learner (the library's own checks), mapping failures
/// to config errors.
pub fn dry_run(p: &Prepared) -> Result<(), ConfigError> {
    let (mut init, _) = trial_rngs(p, 0);
    let policy = p.policy.initial(&p.oracle, &mut init).map_err(|message| ConfigError {
        path: "policy".into(),
        message,
        span: None,
    })?;
    build(p, policy).map(|_| ()).map_err(|e| algo_error(&e, &p.config.algorithm))
}

/// Why a trial whose gain left the discounted-stable set (the oracle's `J = −∞`) ended.
const LEFT_STABLE_SET: &str = "the gain left the discounted-stable set";

/// A library run's end. The trials' observers stop a run only when the oracle sees the gain
/// leave the discounted-stable set, so `Stopped` is that divergence.
fn nac_reason(t: Termination) -> (&'static str, Option<String>) {
    match t {
        Termination::StepBudget => ("step_budget", None),
        Termination::UpdateBudget => ("update_budget", None),
        Termination::Converged => ("converged", None),
        Termination::Stopped => ("diverged", Some(LEFT_STABLE_SET.into())),
        Termination::Diverged(r) => ("diverged", Some(r)),
        Termination::Error(e) => ("error", Some(e.to_string())),
    }
}

/// The batch learners' budget: steps and updates, no convergence threshold (`min_step_norm`
/// is NAC's).
fn batch_budget(lim: &Limits) -> Budget {
    Budget { max_steps: lim.max_steps, max_updates: lim.max_updates, min_step_norm: 0.0 }
}

/// Runs trial `trial` of the prepared experiment. Never panics on a numerical failure: it
/// ends the trial with `termination = "error"` or `"diverged"` and the reason.
pub fn run_trial(p: &Prepared, trial: usize) -> TrialOutcome {
    let (mut init, mut rng) = trial_rngs(p, trial);
    let policy = match p.policy.initial(&p.oracle, &mut init) {
        Ok(pol) => pol,
        Err(e) => return TrialOutcome::failed(trial, e),
    };
    let initial_params = policy.params().to_vec();
    let oracle = &p.oracle;
    let lim = p.limits;
    let j0 = match &p.algo {
        AlgoPlan::Bradtke(_) => oracle.j_gain(&gain_of(&policy), &vec![0.0; p.env.action_dim()]),
        _ => oracle.j(&policy),
    };
    let mut curve = Curve::new(oracle, lim.record_every, j0);
    let mut diag = Map::new();
    let learner = match build(p, policy) {
        Ok(l) => l,
        Err(e) => return TrialOutcome::failed(trial, e.to_string()),
    };
    let (termination, detail, steps, updates, final_params) = match learner {
        Learner::Nac(mut nac) => {
            let budget = Budget { min_step_norm: lim.min_step_norm, ..batch_budget(&lim) };
            let (mut projected, mut failed, mut cond) = (0usize, 0usize, f64::NAN);
            let summary = nac.run(&mut rng, budget, |n, d| {
                if curve.due(d.update) {
                    let j = curve.oracle.j(n.policy());
                    curve.push(d.update, d.step as u64, j, Some(d.estimated_j));
                }
                projected += usize::from(d.projected);
                failed += d.failed_solves;
                cond = d.critic_condition;
                true
            });
            curve.finish(summary.updates, summary.steps as u64, oracle.j(nac.policy()));
            diag.insert("projected_updates".into(), projected.into());
            diag.insert("failed_critic_solves".into(), (failed + nac.failed_solves()).into());
            diag.insert("last_critic_condition".into(), num(cond));
            let (t, d) = nac_reason(summary.reason);
            (t, d, summary.steps as u64, summary.updates, nac.policy().params().to_vec())
        }
        Learner::Exact(mut asc) => {
            let mut projected = 0usize;
            let out = asc.run_observed(|info| {
                if curve.due(info.update) {
                    curve.push(info.update, 0, Some(info.j), None);
                }
                projected += usize::from(info.projected);
            });
            curve.finish(out.updates, 0, Some(out.j));
            diag.insert("projected_updates".into(), projected.into());
            let (t, d) = match out.reason {
                AscentTermination::Budget => ("update_budget", None),
                AscentTermination::Converged => ("converged", None),
                AscentTermination::SigmaBelow => ("sigma_below", None),
                AscentTermination::Diverged => ("diverged", Some(LEFT_STABLE_SET.into())),
                AscentTermination::Error(e) => ("error", Some(e.to_string())),
            };
            (t, d, 0, out.updates, out.theta)
        }
        Learner::Pg(mut pg) => {
            let mut projected = 0usize;
            let summary = pg.run(&p.env, &mut rng, batch_budget(&lim), |l, u| {
                projected += usize::from(u.projected);
                let j = oracle.j(l.policy());
                if curve.due(u.update) {
                    curve.push(u.update, l.steps() as u64, j, Some(u.estimate.mean_return));
                }
                j != Some(f64::NEG_INFINITY)
            });
            let (t, d) = nac_reason(summary.reason);
            curve.finish(summary.updates, summary.steps as u64, oracle.j(pg.policy()));
            diag.insert("projected_updates".into(), projected.into());
            (t, d, summary.steps as u64, summary.updates, pg.policy().params().to_vec())
        }
        Learner::Ac(mut ac) => {
            let mut steps = 0u64;
            let max = lim.max_steps as u64;
            let (t, d) = loop {
                if steps >= max {
                    break ("step_budget", None);
                }
                let chunk = (lim.record_every as u64).min(max - steps);
                match ac.run(&p.env, chunk, &mut rng) {
                    Ok(rep) => {
                        steps = ac.total_steps();
                        curve.push(steps as usize, steps, oracle.j(ac.policy()), None);
                        if let Some(end) = tabular_end(rep.stop) {
                            break end;
                        }
                    }
                    Err(e) => break ("error", Some(e.to_string())),
                }
            };
            curve.finish(steps as usize, steps, oracle.j(ac.policy()));
            diag.insert(
                "greedy_actions".into(),
                Value::Array(ac.greedy_actions().into_iter().map(Value::from).collect()),
            );
            (t, d, steps, steps as usize, ac.policy().params().to_vec())
        }
        Learner::Enac(mut en) => {
            let mut projected = 0usize;
            let summary = en.run(&p.env, &mut rng, batch_budget(&lim), |l, u| {
                projected += usize::from(u.projected);
                let j = oracle.j(l.policy());
                if curve.due(u.update) {
                    curve.push(u.update, l.steps() as u64, j, u.estimate.j.or(Some(u.estimate.mean_return)));
                }
                j != Some(f64::NEG_INFINITY)
            });
            let (t, d) = nac_reason(summary.reason);
            curve.finish(summary.updates, summary.steps as u64, oracle.j(en.policy()));
            diag.insert("projected_updates".into(), projected.into());
            (t, d, summary.steps as u64, summary.updates, en.policy().params().to_vec())
        }
        Learner::Sarsa(mut sa) => {
            let mut steps = 0u64;
            let max = lim.max_steps as u64;
            let (t, d) = loop {
                if steps >= max {
                    break ("step_budget", None);
                }
                let chunk = (lim.record_every as u64).min(max - steps);
                match sa.run(&p.env, chunk, &mut rng) {
                    Ok(rep) => {
                        steps = sa.total_steps();
                        curve.push(steps as usize, steps, oracle.j_tabular(sa.policy()), None);
                        if let Some(end) = tabular_end(rep.stop) {
                            break end;
                        }
                    }
                    Err(e) => break ("error", Some(e.to_string())),
                }
            };
            curve.finish(steps as usize, steps, oracle.j_tabular(sa.policy()));
            diag.insert(
                "greedy_actions".into(),
                Value::Array(sa.greedy_actions().into_iter().map(Value::from).collect()),
            );
            (t, d, steps, steps as usize, sa.q().to_vec())
        }
        Learner::Tabular(mut pol) => {
            let AlgoPlan::TabularNatural { learning_rate, solve } = p.algo else {
                return TrialOutcome::failed(trial, "internal: tabular learner without its plan".into());
            };
            let mdp = match p.env.mdp() {
                Some(m) => m,
                None => {
                    return TrialOutcome::failed(
                        trial,
                        "tabular_natural needs a discrete environment".into(),
                    );
                }
            };
            let mut updates = 0;
            let mut theta = pol.params().to_vec();
            let (t, d) = loop {
                if updates >= lim.max_updates {
                    break ("update_budget", None);
                }
                let ng = match natural_gradient(mdp, &pol, solve) {
                    Ok(ng) => ng,
                    Err(e) => break ("error", Some(e.to_string())),
                };
                theta.copy_from_slice(pol.params());
                for (t, w) in theta.iter_mut().zip(&ng.w) {
                    *t += learning_rate * w;
                }
                if let Err(e) = pol.set_params(&theta) {
                    break ("error", Some(e.to_string()));
                }
                updates += 1;
                if curve.due(updates) {
                    curve.push(updates, 0, oracle.j(&pol), None);
                }
            };
            curve.finish(updates, 0, oracle.j(&pol));
            (t, d, 0, updates, pol.params().to_vec())
        }
        Learner::Bradtke(mut learner) => {
            let zero = vec![0.0; p.env.action_dim()];
            let tolerance = match &p.algo {
                AlgoPlan::Bradtke(c) => c.gain_tolerance,
                _ => 0.0,
            };
            let mut updates = 0;
            let mut cond = f64::NAN;
            let (t, d) = loop {
                if updates >= lim.max_updates {
                    break ("update_budget", None);
                }
                if learner.total_steps() >= lim.max_steps {
                    break ("step_budget", None);
                }
                match learner.iterate(&p.env, &mut rng) {
                    Ok(it) => {
                        updates = it.iteration;
                        cond = it.critic_condition;
                        if curve.due(updates) {
                            curve.push(updates, it.total_steps as u64, oracle.j_gain(&it.gain, &zero), None);
                        }
                        if it.gain_change < tolerance {
                            break ("gain_settled", None);
                        }
                    }
                    Err(AlgoError::Diverged { reason }) => break ("diverged", Some(reason)),
                    Err(e) => break ("error", Some(e.to_string())),
                }
            };
            let steps = learner.total_steps() as u64;
            curve.finish(updates, steps, oracle.j_gain(learner.gain(), &zero));
            diag.insert("last_critic_condition".into(), num(cond));
            (t, d, steps, updates, learner.gain().to_vec())
        }
    };
    TrialOutcome {
        trial,
        termination,
        detail,
        steps,
        updates,
        initial_params,
        final_params,
        curve: curve.points,
        diagnostics: diag,
    }
}

fn gain_of(policy: &AnyPolicy) -> Vec<f64> {
    match policy {
        AnyPolicy::Gaussian(g) => g.gain().to_vec(),
        _ => Vec::new(),
    }
}

/// How a chunk of a tabular learner's run ended: `None` to keep going (the chunk's budget),
/// otherwise the trial's termination and its reason.
fn tabular_end(stop: StopReason) -> Option<(&'static str, Option<String>)> {
    match stop {
        StopReason::Budget => None,
        StopReason::GreedyStable { .. } => Some(("greedy_stable", None)),
        StopReason::Diverged { what, value } => {
            Some(("diverged", Some(format!("|{what}| = {value:e} above divergence_threshold"))))
        }
    }
}
