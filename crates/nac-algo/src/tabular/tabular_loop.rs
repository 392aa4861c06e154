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
//! [`ActorCritic`]: crate::actor_critic::ActorCritic
//! [`Sarsa`]: crate::sarsa::Sarsa

use crate::actor_critic::{RunStats, Transition};
use crate::error::{AlgoError, check_dim};
use crate::learner::{Conclusion, Iteration, Progress};
use crate::tabular_natural::argmax;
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
    /// its extra value) exceeds `divergence_threshold` in magnitude, and
    /// [`Conclusion::GreedyStable`] when no greedy action has changed for
    /// `greedy_stable_steps` steps.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn next_update<T, E, R>(
        &mut self,
        rule: &mut T,
        env: &E,
        rng: &mut R,
        max_steps: usize,
        restart_probability: f64,
        divergence_threshold: f64,
        greedy_stable_steps: Option<u64>,
    ) -> Result<Iteration<Transition>, AlgoError>
    where
        T: TabularRule,
        E: Environment + ?Sized,
        R: Rng + ?Sized,
    {
        if max_steps == 0 {
            return Ok(Iteration { update: None, conclusion: None });
        }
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

/// Refuses empty tables and tables whose size `|S|·|A|` overflows; returns `|S|·|A|`.
pub(crate) fn check_sizes(n_states: usize, n_actions: usize) -> Result<usize, AlgoError> {
    if n_states == 0 || n_actions == 0 {
        return Err(AlgoError::InvalidHyperparameter {
            name: "n_states/n_actions",
            reason: format!("must be at least 1, got {n_states:?} x {n_actions}"),
        });
    }
    n_states.checked_mul(n_actions).ok_or_else(|| AlgoError::InvalidHyperparameter {
        name: "n_states/n_actions",
        reason: format!("the table size {n_states} x {n_actions} overflows usize"),
    })
}

/// The table sizes `(|S|, |A|)` of a discrete environment ([`Environment::discrete_sizes`]),
/// checked as by [`check_sizes`].
///
/// Errors: [`AlgoError::DimensionMismatch`] for an environment that is not over one state
/// index and one action index, or reports no discrete sizes (a continuous one);
/// [`AlgoError::InvalidHyperparameter`] for zero or overflowing sizes.
pub(crate) fn table_sizes<E: Environment + ?Sized>(env: &E) -> Result<(usize, usize), AlgoError> {
    check_env(env)?;
    let (n_states, n_actions) = env.discrete_sizes().ok_or(AlgoError::DimensionMismatch {
        what: "environment discrete sizes (a tabular learner needs a discrete environment; this one \
               reports none)",
        expected: 1,
        found: 0,
    })?;
    check_sizes(n_states, n_actions)?;
    Ok((n_states, n_actions))
}

/// Checks that an environment carries one state index and one action index.
#[inline]
fn check_env<E: Environment + ?Sized>(env: &E) -> Result<(), AlgoError> {
    check_dim("environment state_dim (one state index)", 1, env.state_dim())?;
    check_dim("environment action_dim (one action index)", 1, env.action_dim())
}

/// Reads a discrete index stored as an `f64`, refusing anything but a whole number in
/// `0..n` (an environment or policy that does not fit the table).
#[inline]
pub(crate) fn index(what: &'static str, v: f64, n: usize) -> Result<usize, AlgoError> {
    if v >= 0.0 && v.fract() == 0.0 && v < n as f64 {
        Ok(v as usize)
    } else {
        Err(AlgoError::DimensionMismatch {
            what,
            expected: n,
            found: if v.is_finite() && v >= 0.0 { v as usize } else { usize::MAX },
        })
    }
}
