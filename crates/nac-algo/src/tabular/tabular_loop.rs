//! The per-transition skeleton shared by the tabular TD learners ([`ActorCritic`] and
//! [`Sarsa`]).
//!
//! [`TabularCore`] owns what the two have in common: the state and action buffers, the reset
//! flag, the schedules' step counter, the greedy actions, the stability counter and the
//! lifetime [`RunStats`]. Its [`step`](TabularCore::step) does the reset/restart handling,
//! the index and finiteness checks, the greedy bookkeeping and the statistics, and asks a
//! [`TabularRule`] for what differs (when the action is drawn, the TD error and the update);
//! [`next_update`](TabularCore::next_update) is one step as a [`Learner`](crate::Learner)
//! update, with the divergence and greedy-stability tests as its [`Conclusion`].
//!
//! What the loop reports lives here too: one [`Transition`] per step and the lifetime
//! [`RunStats`], and the checks of the loop's own hyperparameters (restart probability,
//! divergence threshold, greedy-stability window) that both learners' params validate.
//!
//! [`ActorCritic`]: crate::actor_critic::ActorCritic
//! [`Sarsa`]: crate::sarsa::Sarsa

use super::table::{argmax, check_env, index};
use crate::error::{AlgoError, check_dim, check_positive, check_unit_interval};
use crate::learner::{Conclusion, Iteration, Progress, UpdateReport};
use nac_env::{Environment, Step};
use rand::{Rng, RngExt};

/// What a tabular learner adds to the shared loop of [`TabularCore`].
pub(crate) trait TabularRule {
    /// Name of the table checked by the divergence stop (`"actor"`, `"q"`).
    const TABLE: &'static str;

    /// Called first in every step, after the environment check (SARSA sets `ε(t)` here).
    fn begin_step(&mut self, _core: &TabularCore) -> Result<(), AlgoError> {
        Ok(())
    }

    /// Called right after a reset to `x` (SARSA draws its first action here).
    fn on_reset<R: Rng + ?Sized>(&mut self, _x: &[f64], _rng: &mut R, _u: &mut [f64]) {}

    /// Called at every step once the state index is checked, before the action index is
    /// (the actor-critic draws `u_t ~ π(·|x_t)` here).
    fn act<R: Rng + ?Sized>(&mut self, _x: &[f64], _rng: &mut R, _u: &mut [f64]) {}

    /// The TD error `δ_t` of the transition `tr` (checked for finiteness by the caller).
    /// `core.x_next` holds the next state.
    fn td_error<R: Rng + ?Sized>(
        &mut self,
        core: &TabularCore,
        tr: &Visit,
        rng: &mut R,
    ) -> Result<f64, AlgoError>;

    /// Applies the update of step `core.t` with the TD error `delta`; returns the magnitude
    /// `|Δθ|` of the change of the one table entry it moved.
    fn update(&mut self, core: &TabularCore, s: usize, a: usize, delta: f64) -> Result<f64, AlgoError>;

    /// The table, row-major `[x][u]`, whose rows give the greedy actions and whose entry of
    /// the visited pair is checked by the divergence stop.
    fn table(&self) -> &[f64];

    /// A further value of the visited state checked by the divergence stop (the critic's).
    fn extra_value(&self, _s: usize) -> Option<(&'static str, f64)> {
        None
    }

    /// Called when the rollout continues from `x_next` (SARSA moves `u'` into `u`).
    fn advance(&mut self, _u: &mut [f64]) {}
}

/// One transition `s --a--> s_next` as the TD error of a [`TabularRule`] sees it.
pub(crate) struct Visit {
    /// State index `x_t`.
    pub(crate) s: usize,
    /// Action index `u_t`.
    pub(crate) a: usize,
    /// Next-state index `x_{t+1}`.
    pub(crate) s_next: usize,
    /// What the environment returned.
    pub(crate) step: Step,
    /// The environment's `γ`.
    pub(crate) discount: f64,
}

/// The state shared by the tabular learners (module docs).
#[derive(Debug, Clone)]
pub(crate) struct TabularCore {
    pub(crate) n_states: usize,
    pub(crate) n_actions: usize,
    greedy: Vec<usize>,
    x: [f64; 1],
    pub(crate) x_next: [f64; 1],
    u: [f64; 1],
    needs_reset: bool,
    pub(crate) t: u64,
    since_greedy_change: u64,
    stats: RunStats,
}

impl TabularCore {
    /// A core for `n_states × n_actions` tables, the greedy actions those of `table`.
    pub(crate) fn new(n_states: usize, n_actions: usize, table: &[f64]) -> Self {
        Self {
            n_states,
            n_actions,
            greedy: table.chunks_exact(n_actions).map(argmax).collect(),
            x: [0.0],
            x_next: [0.0],
            u: [0.0],
            needs_reset: true,
            t: 0,
            since_greedy_change: 0,
            stats: RunStats::default(),
        }
    }

    /// `steps = updates =` transitions so far (one update per transition).
    pub(crate) fn progress(&self) -> Progress {
        let t = self.t as usize;
        Progress { steps: t, updates: t }
    }

    /// The statistics over the learner's life.
    pub(crate) fn stats(&self) -> &RunStats {
        &self.stats
    }

    /// The greedy action of every state.
    pub(crate) fn greedy_actions(&self) -> Vec<usize> {
        self.greedy.clone()
    }

    /// Forces a reset from `p(x₀)` before the next step.
    pub(crate) fn restart(&mut self) {
        self.needs_reset = true;
    }

    /// The step counter of the last step taken (`0` before any).
    pub(crate) fn last_t(&self) -> u64 {
        self.t.saturating_sub(1)
    }

    /// One transition: reset if needed, act, step the environment, let `rule` compute the TD
    /// error and update, track the greedy action of `x_t`, then move on or reset (after a
    /// termination, a truncation or a restart drawn with `restart_probability`), and record
    /// the transition in the lifetime statistics.
    ///
    /// A discrete environment must have exactly the tables' states and actions
    /// ([`Environment::discrete_sizes`], checked in `O(1)` first); every index read from
    /// a buffer is checked too, so an environment that reports no sizes is caught at its
    /// first index out of range ([`AlgoError::DimensionMismatch`] either way).
    pub(crate) fn step<T, E, R>(
        &mut self,
        rule: &mut T,
        env: &E,
        rng: &mut R,
        restart_probability: f64,
    ) -> Result<Transition, AlgoError>
    where
        T: TabularRule,
        E: Environment + ?Sized,
        R: Rng + ?Sized,
    {
        check_env(env)?;
        if let Some((n_states, n_actions)) = env.discrete_sizes() {
            check_dim("environment states vs table states |S|", self.n_states, n_states)?;
            check_dim("environment actions vs table actions |A|", self.n_actions, n_actions)?;
        }
        rule.begin_step(self)?;
        if self.needs_reset {
            env.reset(rng, &mut self.x);
            // Checked before `on_reset`, which may already use the state (SARSA samples
            // its first action there).
            index("state index", self.x[0], self.n_states)?;
            rule.on_reset(&self.x, rng, &mut self.u);
            self.needs_reset = false;
        }
        let s = index("state index", self.x[0], self.n_states)?;
        rule.act(&self.x, rng, &mut self.u);
        let a = index("action index", self.u[0], self.n_actions)?;
        let step = env.step(&self.x, &self.u, rng, &mut self.x_next);
        if !step.reward.is_finite() {
            return Err(AlgoError::NonFinite { what: "reward" });
        }
        let s_next = index("next state index", self.x_next[0], self.n_states)?;
        let visit = Visit { s, a, s_next, step, discount: env.discount() };
        let delta = rule.td_error(self, &visit, rng)?;
        if !delta.is_finite() {
            return Err(AlgoError::NonFinite { what: "TD error" });
        }
        let step_norm = rule.update(self, s, a, delta)?;
        let best = argmax(&rule.table()[s * self.n_actions..(s + 1) * self.n_actions]);
        let greedy_changed = best != self.greedy[s];
        self.greedy[s] = best;
        self.since_greedy_change = if greedy_changed { 0 } else { self.since_greedy_change + 1 };

        let restarted = !step.terminated
            && !step.truncated
            && restart_probability > 0.0
            && rng.random::<f64>() < restart_probability;
        if step.terminated || step.truncated || restarted {
            self.needs_reset = true;
        } else {
            self.x = self.x_next;
            rule.advance(&mut self.u);
        }
        self.t += 1;
        let tr = Transition {
            state: s,
            action: a,
            next_state: s_next,
            reward: step.reward,
            td_error: delta,
            step_norm,
            terminated: step.terminated,
            truncated: step.truncated,
            restarted,
            greedy_changed,
        };
        self.stats.record(&tr);
        Ok(tr)
    }

    /// One transition of [`step`](Self::step) as a learner update (none if `max_steps` is
    /// 0), concluding [`Conclusion::Diverged`] when the visited entry of `rule`'s table (or
    /// its extra value) exceeds `params.divergence_threshold` in magnitude, and
    /// [`Conclusion::GreedyStable`] when no greedy action has changed for
    /// `params.greedy_stable_steps` steps.
    pub(crate) fn next_update<T, E, R>(
        &mut self,
        rule: &mut T,
        env: &E,
        rng: &mut R,
        max_steps: usize,
        params: LoopParams,
    ) -> Result<Iteration<Transition>, AlgoError>
    where
        T: TabularRule,
        E: Environment + ?Sized,
        R: Rng + ?Sized,
    {
        if max_steps == 0 {
            return Ok(Iteration { update: None, conclusion: None });
        }
        let LoopParams { restart_probability, divergence_threshold, greedy_stable_steps } = params;
        let tr = self.step(rule, env, rng, restart_probability)?;
        let diverged = |what: &str, value: f64| {
            Some(Conclusion::Diverged(format!("|{what}| = {value:e} above divergence_threshold")))
        };
        let value = rule.table()[tr.state * self.n_actions + tr.action];
        let conclusion = if value.abs() > divergence_threshold {
            diverged(T::TABLE, value)
        } else if let Some((what, value)) = rule.extra_value(tr.state)
            && value.abs() > divergence_threshold
        {
            diverged(what, value)
        } else if let Some(window) = greedy_stable_steps
            && self.since_greedy_change >= window
        {
            Some(Conclusion::GreedyStable)
        } else {
            None
        };
        Ok(Iteration { update: Some(tr), conclusion })
    }
}

/// The shared loop's own hyperparameters: the same three fields, with the same meaning, in
/// [`ActorCriticParams`](crate::ActorCriticParams) and [`SarsaParams`](crate::SarsaParams)
/// (each learner hands them over with its `loop_params`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LoopParams {
    /// Probability in `[0, 1)` of restarting from `p(x₀)` after a step.
    pub(crate) restart_probability: f64,
    /// The divergence stop on the visited table entry (and extra value).
    pub(crate) divergence_threshold: f64,
    /// The greedy-stability window, if any.
    pub(crate) greedy_stable_steps: Option<u64>,
}

impl LoopParams {
    /// Checks the three, in this order (the error names the first bad one).
    pub(crate) fn validate(&self) -> Result<(), AlgoError> {
        check_restart(self.restart_probability)?;
        check_threshold(self.divergence_threshold)?;
        check_stable(self.greedy_stable_steps)
    }
}

fn check_restart(p: f64) -> Result<(), AlgoError> {
    check_unit_interval("restart_probability", p)?;
    if p >= 1.0 {
        return Err(AlgoError::InvalidHyperparameter {
            name: "restart_probability",
            reason: "must be < 1 (a restart after every step learns nothing beyond x0)".into(),
        });
    }
    Ok(())
}

fn check_threshold(v: f64) -> Result<(), AlgoError> {
    check_positive("divergence_threshold", v)
}

fn check_stable(v: Option<u64>) -> Result<(), AlgoError> {
    if v == Some(0) {
        return Err(AlgoError::InvalidHyperparameter {
            name: "greedy_stable_steps",
            reason: "must be at least 1 (use None to disable)".into(),
        });
    }
    Ok(())
}

/// What one transition of a tabular learner ([`ActorCritic`](crate::ActorCritic),
/// [`Sarsa`](crate::sarsa::Sarsa)) did: the diagnostics of one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// State index `x_t`.
    pub state: usize,
    /// Action index `u_t`.
    pub action: usize,
    /// Next-state index `x_{t+1}`.
    pub next_state: usize,
    /// Reward `r_t`.
    pub reward: f64,
    /// The TD error `δ_t`.
    pub td_error: f64,
    /// `|Δθ|` of the one policy parameter the update moved (the actor's `θ_{x_t u_t}`, or
    /// SARSA's `Q(x_t, u_t)`), i.e. the Euclidean norm of the parameter step taken. A single
    /// transition's step is noisy (zero whenever `δ_t = 0`), so a positive
    /// [`Budget::min_step_norm`](crate::Budget::min_step_norm) is no convergence test here.
    pub step_norm: f64,
    /// The environment ended the task.
    pub terminated: bool,
    /// The environment cut the rollout.
    pub truncated: bool,
    /// The learner restarted after this step (`restart_probability`).
    pub restarted: bool,
    /// The greedy action of `x_t` changed.
    pub greedy_changed: bool,
}

impl UpdateReport for Transition {
    /// `None`: a single transition moves one table entry by `α·δ`, which is zero whenever
    /// `δ = 0`, so it says nothing about convergence (the field [`Transition::step_norm`]
    /// still reports it).
    fn step_norm(&self) -> Option<f64> {
        None
    }
}

/// Statistics of a tabular learner over its life (every transition since construction).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct RunStats {
    /// Transitions performed.
    pub steps: u64,
    /// Terminations reported by the environment.
    pub terminations: u64,
    /// Truncations reported by the environment.
    pub truncations: u64,
    /// Restarts drawn by the learner.
    pub restarts: u64,
    /// Steps at which some state's greedy action changed.
    pub greedy_changes: u64,
    /// Mean reward per step.
    pub mean_reward: f64,
    /// Mean `|δ|` over the learner's life.
    pub mean_abs_td_error: f64,
    /// Exponential moving average of `|δ|` with weight `1e-3` per step (the recent level).
    pub recent_abs_td_error: f64,
}

impl RunStats {
    pub(crate) fn record(&mut self, tr: &Transition) {
        self.steps += 1;
        self.terminations += u64::from(tr.terminated);
        self.truncations += u64::from(tr.truncated);
        self.restarts += u64::from(tr.restarted);
        self.greedy_changes += u64::from(tr.greedy_changed);
        let k = self.steps as f64;
        self.mean_reward += (tr.reward - self.mean_reward) / k;
        let ad = tr.td_error.abs();
        self.mean_abs_td_error += (ad - self.mean_abs_td_error) / k;
        let beta = if self.steps == 1 { 1.0 } else { 1e-3 };
        self.recent_abs_td_error += beta * (ad - self.recent_abs_td_error);
    }
}
