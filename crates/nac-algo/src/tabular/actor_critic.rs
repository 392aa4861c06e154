//! Sutton's actor-critic on a discrete MDP (paper Section 4.1).
//!
//! Tabular Gibbs actor `π(u|x) = exp(θ_xu)/Σ_b exp(θ_xb)`, tabular TD(0) critic `V(x) = v_x`:
//!
//! ```text
//! δ_t = r_t + γ V(x_{t+1}) − V(x_t)        (V(x_{t+1}) = 0 if the step terminated)
//! θ_{x_t u_t} += α₁(t) δ_t                  (actor)
//! v_{x_t}     += α₂(t) δ_t                  (critic)
//! ```
//!
//! Why it is a natural actor-critic: for this policy the natural gradient is the advantage
//! table, `w_xu = A(x,u)` (modulo a per-state constant, see
//! [`tabular_natural`](crate::tabular_natural)), and with the critic at `V^π`,
//! `E[δ | x, u] = A(x,u)`. So the update applied at each *visit* of `(x, u)` is the natural
//! gradient component `w_xu` in expectation. (Averaged over the visit distribution
//! `μ(x)π(u|x)` instead, the expected update per *step* is `μ(x)π(u|x)A(x,u)`, the vanilla
//! gradient when `μ = d^π`.)
//!
//! A truncated step (`Step::truncated`) bootstraps from the real next state and then resets
//! the rollout; a terminated one uses `V(x') = 0`. An optional restart probability turns the
//! sampled state distribution of a continuing task into `d^π` (restart with probability
//! `1 − γ` after each step; a restart is a truncation).
//!
//! The learner runs through the [`Environment`] and [`Policy`] traits; every buffer is
//! allocated at construction, so a step allocates nothing. It is a [`Learner`]: one
//! [`Learner::next_update`] is one transition (one update), run by an
//! [`Executor`](crate::Executor) or [`run`](crate::run).
//!
//! ```
//! use nac_algo::actor_critic::{ActorCritic, ActorCriticParams, Schedule};
//! use nac_algo::{Budget, Termination, run};
//! use nac_env::DiscreteMdp;
//! use nac_policy::GibbsTabular;
//! use rand_pcg::Pcg64;
//! let mdp = DiscreteMdp::two_state(0.9).unwrap();
//! let params = ActorCriticParams {
//!     actor_step: Schedule::Constant(0.1),
//!     critic_step: Schedule::Constant(0.2),
//!     ..ActorCriticParams::default()
//! };
//! let mut ac = ActorCritic::new(params, &mdp, GibbsTabular::uniform(2, 2).unwrap()).unwrap();
//! let summary = run(&mut ac, &mdp, &mut Pcg64::new(1, 1), Budget::steps(5_000));
//! assert_eq!(summary.reason, Termination::StepBudget);
//! assert_eq!(ac.stats().steps, 5_000);
//! assert_eq!(ac.greedy_actions(), vec![1, 0]); // switch to state 1, then stay
//! ```

pub use super::schedule::Schedule;
use super::table::{check_tabular, table_sizes};
use super::tabular_loop::{LoopParams, TabularCore, TabularRule, Visit};
pub use super::tabular_loop::{RunStats, Transition};
use crate::error::{AlgoError, check_dim};
use crate::learner::{Iteration, Learner, Progress};
use nac_env::Environment;
use nac_policy::Policy;
use rand::Rng;

/// Hyperparameters of [`ActorCritic`], validated once by [`ActorCritic::new`]. The discount
/// is the environment's ([`Environment::discount`]); the step budget is the executor's
/// ([`Budget`](crate::Budget)).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActorCriticParams {
    /// Actor step size `α₁(t)` of `θ_xu += α₁δ`.
    pub actor_step: Schedule,
    /// Critic step size `α₂(t)` of `v_x += α₂δ` (two-timescale analyses want `α₁/α₂ → 0`).
    pub critic_step: Schedule,
    /// Probability in `[0, 1)` of restarting from `p(x₀)` after a step (treated as a
    /// truncation: the critic bootstraps). `1 − γ` makes the visited states follow `d^π`;
    /// `0` follows the environment's own episodes.
    pub restart_probability: f64,
    /// An update concludes [`Conclusion::Diverged`](crate::Conclusion::Diverged) when the
    /// visited `|θ_xu|` or `|v_x|` exceeds this.
    pub divergence_threshold: f64,
    /// If set, an update concludes [`Conclusion::GreedyStable`](crate::Conclusion::GreedyStable)
    /// once the greedy action (`argmax_u θ_xu`) of no state has changed for this many
    /// consecutive steps.
    pub greedy_stable_steps: Option<u64>,
}

impl Default for ActorCriticParams {
    /// `α₁ = 0.05`, `α₂ = 0.1` (constant), no restarts, divergence at `1e8`, no greedy test.
    fn default() -> Self {
        Self {
            actor_step: Schedule::Constant(0.05),
            critic_step: Schedule::Constant(0.1),
            restart_probability: 0.0,
            divergence_threshold: 1e8,
            greedy_stable_steps: None,
        }
    }
}

impl ActorCriticParams {
    /// Checks every hyperparameter (called by [`ActorCritic::new`]).
    ///
    /// Errors: [`AlgoError::InvalidHyperparameter`] naming the first bad one.
    pub fn validate(&self) -> Result<(), AlgoError> {
        self.actor_step.validate("actor_step", false)?;
        self.critic_step.validate("critic_step", false)?;
        self.loop_params().validate()
    }

    /// The hyperparameters of the shared tabular loop.
    pub(crate) fn loop_params(&self) -> LoopParams {
        LoopParams {
            restart_probability: self.restart_probability,
            divergence_threshold: self.divergence_threshold,
            greedy_stable_steps: self.greedy_stable_steps,
        }
    }
}

/// Sutton's actor-critic (Section 4.1) with a tabular-preference actor and a TD(0) critic.
///
/// The actor is any [`Policy`] over discrete states and actions whose θ is the state-major
/// table `θ[x·|U| + u]` ([`GibbsTabular`](nac_policy::GibbsTabular) is the paper's; with
/// [`EpsilonSoft`](nac_policy::EpsilonSoft) the preference is `Q/ε`). The update
/// `θ_xu += α₁δ` goes through [`Policy::set_params`] on a preallocated copy of θ (an
/// `O(|X||U|)` copy per step, no allocation).
#[derive(Debug, Clone)]
pub struct ActorCritic<P: Policy> {
    params: ActorCriticParams,
    core: TabularCore,
    policy: P,
    values: Vec<f64>,
    theta: Vec<f64>,
}

/// The actor-critic's part of a step of the shared tabular loop.
struct ActorCriticRule<'a, P> {
    params: &'a ActorCriticParams,
    policy: &'a mut P,
    values: &'a mut [f64],
    theta: &'a mut [f64],
}

impl<P: Policy> TabularRule for ActorCriticRule<'_, P> {
    const TABLE: &'static str = "actor";

    fn act<R: Rng + ?Sized>(&mut self, x: &[f64], rng: &mut R, u: &mut [f64]) {
        self.policy.sample(x, rng, u);
    }

    fn td_error<R: Rng + ?Sized>(
        &mut self,
        _core: &TabularCore,
        tr: &Visit,
        _rng: &mut R,
    ) -> Result<f64, AlgoError> {
        let v_next = if tr.step.terminated { 0.0 } else { self.values[tr.s_next] };
        Ok(tr.step.reward + tr.discount * v_next - self.values[tr.s])
    }

    fn update(&mut self, core: &TabularCore, s: usize, a: usize, delta: f64) -> Result<f64, AlgoError> {
        let (a1, a2) = (self.params.actor_step.value(core.t), self.params.critic_step.value(core.t));
        self.values[s] += a2 * delta;
        let k = s * core.n_actions + a;
        self.theta.copy_from_slice(self.policy.params());
        let before = self.theta[k];
        self.theta[k] += a1 * delta;
        self.policy.set_params(self.theta)?;
        Ok((self.theta[k] - before).abs())
    }

    fn table(&self) -> &[f64] {
        self.theta
    }

    fn extra_value(&self, s: usize) -> Option<(&'static str, f64)> {
        Some(("critic", self.values[s]))
    }
}

impl<P: Policy> ActorCritic<P> {
    /// A learner with critic `V = 0` and the given actor, with tables of the sizes
    /// `|S| × |A|` of the discrete environment `env` ([`Environment::discrete_sizes`]).
    ///
    /// Errors: an invalid hyperparameter ([`ActorCriticParams::validate`]) or environment
    /// sizes that are zero or overflow ([`AlgoError::InvalidHyperparameter`]); an
    /// environment that is not over one state index and one action index or reports no
    /// discrete sizes (a continuous one), a policy that is not over one state index and one
    /// action index, whose own sizes ([`Policy::discrete_sizes`]) are not the environment's,
    /// or whose θ is not the `|S| × |A|` table ([`AlgoError::DimensionMismatch`]). The
    /// environment's sizes are compared with the tables' again at every
    /// [`step`](Self::step), in `O(1)`.
    pub fn new<E: Environment + ?Sized>(
        params: ActorCriticParams,
        env: &E,
        policy: P,
    ) -> Result<Self, AlgoError> {
        params.validate()?;
        let (n_states, n_actions) = table_sizes(env)?;
        check_tabular(&policy, n_states, n_actions)?;
        let theta = policy.params().to_vec();
        Ok(Self {
            params,
            core: TabularCore::new(n_states, n_actions, &theta),
            policy,
            values: vec![0.0; n_states],
            theta,
        })
    }

    /// The learner's state and its part of the shared tabular loop, borrowed apart.
    fn parts(&mut self) -> (&mut TabularCore, ActorCriticRule<'_, P>) {
        let Self { params, core, policy, values, theta } = self;
        (core, ActorCriticRule { params, policy, values, theta })
    }

    /// The hyperparameters.
    pub fn params(&self) -> &ActorCriticParams {
        &self.params
    }

    /// The statistics over the learner's life.
    pub fn stats(&self) -> &RunStats {
        self.core.stats()
    }

    /// The step sizes `(α₁, α₂)` of the actor and the critic at the last step taken (at `t =
    /// 0` before any).
    pub fn last_step_sizes(&self) -> (f64, f64) {
        let t = self.core.last_t();
        (self.params.actor_step.value(t), self.params.critic_step.value(t))
    }

    /// The actor.
    pub fn policy(&self) -> &P {
        &self.policy
    }

    /// Consumes the learner, returning the actor.
    pub fn into_policy(self) -> P {
        self.policy
    }

    /// The critic's table `v_x`.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// Replaces the critic's table (e.g. with the oracle's `V^π` to study the actor alone).
    ///
    /// Errors: wrong length or non-finite entries.
    pub fn set_values(&mut self, v: &[f64]) -> Result<(), AlgoError> {
        check_dim("critic values", self.core.n_states, v.len())?;
        if v.iter().any(|x| !x.is_finite()) {
            return Err(AlgoError::NonFinite { what: "critic values" });
        }
        self.values.copy_from_slice(v);
        Ok(())
    }

    /// The greedy action `argmax_u θ_xu` of every state (first maximum).
    pub fn greedy_actions(&self) -> Vec<usize> {
        self.core.greedy_actions()
    }

    /// Steps taken over the learner's lifetime (the schedules' `t`; also
    /// [`Progress::steps`] and [`Progress::updates`]).
    pub fn total_steps(&self) -> u64 {
        self.core.t
    }

    /// Forces a reset from `p(x₀)` before the next step.
    pub fn restart(&mut self) {
        self.core.restart();
    }

    /// One transition: sample `u ~ π(·|x)`, step the environment, update critic and actor
    /// with the same `δ`, and move on (or reset after a termination, truncation or restart).
    /// [`Learner::next_update`] is this step with the divergence and greedy-stability tests.
    ///
    /// Errors: an environment or policy of the wrong shape, a state or action index out of
    /// range ([`AlgoError::DimensionMismatch`]), a non-finite reward or TD error
    /// ([`AlgoError::NonFinite`]), a refused parameter vector ([`AlgoError::Policy`]).
    pub fn step<E: Environment + ?Sized, R: Rng + ?Sized>(
        &mut self,
        env: &E,
        rng: &mut R,
    ) -> Result<Transition, AlgoError> {
        let restart_probability = self.params.restart_probability;
        let (core, mut rule) = self.parts();
        core.step(&mut rule, env, rng, restart_probability)
    }
}

impl<E: Environment + ?Sized, P: Policy> Learner<E> for ActorCritic<P> {
    type Policy = P;
    type Update = Transition;

    /// One transition ([`ActorCritic::step`]), concluding
    /// [`Conclusion::Diverged`](crate::Conclusion::Diverged) (`"|actor| = … above
    /// divergence_threshold"`, or `|critic|`) when the visited `θ_xu` or `v_x` exceeds
    /// `divergence_threshold` in magnitude, and
    /// [`Conclusion::GreedyStable`](crate::Conclusion::GreedyStable) after
    /// `greedy_stable_steps` steps without a change of greedy action. No update if
    /// `max_steps` is 0.
    fn next_update<R: Rng + ?Sized>(
        &mut self,
        env: &E,
        rng: &mut R,
        max_steps: usize,
    ) -> Result<Iteration<Transition>, AlgoError> {
        // The loop is SARSA's (`TabularCore::next_update`, one implementation); the rule stays
        // apart because it differs in meaning: its TD error bootstraps on a separate critic
        // `V(x')` and moves both the critic and the Gibbs actor, where SARSA's bootstraps on
        // `Q(x', u')` and moves the policy's own Q-table.
        let params = self.params.loop_params();
        let (core, mut rule) = self.parts();
        core.next_update(&mut rule, env, rng, max_steps, params)
    }

    /// `steps = updates =` transitions so far.
    fn progress(&self) -> Progress {
        self.core.progress()
    }

    fn policy(&self) -> &P {
        &self.policy
    }

    fn final_radius(&self, env: &E) -> Option<f64> {
        crate::learner::radius_of(env, &self.policy)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::learner::{Budget, Executor, Termination, run};
    use crate::tabular_natural::{
        Centering, TabularSolve, max_abs_diff_modulo_state_constant, natural_gradient, policy_table,
    };
    use nac_env::DiscreteMdp;
    use nac_policy::GibbsTabular;
    use rand_pcg::Pcg64;

    fn garnet(seed: u128, n: usize, m: usize, b: usize, gamma: f64) -> DiscreteMdp {
        DiscreteMdp::garnet(n, m, b, gamma, &mut Pcg64::new(seed, 0xa11ce)).unwrap()
    }

    /// Learns on `mdp` and returns (J of the learned stochastic policy, the oracle optimum's
    /// J, greedy actions, optimal actions) — all J normalized.
    fn learn(
        mdp: &DiscreteMdp,
        params: ActorCriticParams,
        steps: u64,
        seed: u128,
    ) -> (f64, f64, Vec<usize>, Vec<usize>) {
        let (n, m) = (mdp.n_states(), mdp.n_actions());
        let mut ac = ActorCritic::new(params, mdp, GibbsTabular::uniform(n, m).unwrap()).unwrap();
        // Optimistic critic: V₀ = max R/(1−γ), above every true value.
        let r_max = mdp.rewards().iter().copied().fold(f64::NEG_INFINITY, f64::max);
        ac.set_values(&vec![r_max / (1.0 - mdp.discount()); n]).unwrap();
        let summary = run(&mut ac, mdp, &mut Pcg64::new(seed, 7), Budget::steps(steps as usize));
        assert_eq!(summary.reason, Termination::StepBudget);
        let eval = mdp.evaluate(&policy_table(ac.policy(), n, m).unwrap()).unwrap();
        let opt = mdp.optimal().unwrap();
        (eval.j_norm, opt.j_norm, ac.greedy_actions(), opt.actions)
    }

    fn slow_decay(initial: f64, tau: f64) -> Schedule {
        Schedule::Decaying { initial, tau, power: 0.6, floor: 0.0 }
    }

    /// On small MDPs the learned policy (trained by the generic [`run`]) has the oracle's
    /// optimal greedy actions and a return within 2% of the optimum.
    ///
    /// The restart probability 1 − γ samples states from d^π (the named MDPs start in one
    /// state and would otherwise rarely revisit it); the steps decay slowly (κ = 0.6) so that
    /// the preferences keep growing (the return of the stochastic Gibbs policy approaches
    /// J* only as the preference gaps grow) while the noise of late updates shrinks. The
    /// actor is 5× slower than the critic: with α₁ = 1 > α₂ = 0.5 the actor commits to
    /// RiverSwim's small left reward before the critic has seen the right end (gap 96%).
    /// The critic starts optimistic, `V₀ = max R/(1−γ)`: from `V₀ = 0` the same happens on
    /// RiverSwim for 8 of 10 seeds (α₁ = 0.1), from `V₀ = max R/(1−γ)` for none of them.
    #[test]
    fn learns_optimal_policies_on_small_mdps() {
        let cases: [(&str, DiscreteMdp, u64); 6] = [
            ("two_state", DiscreteMdp::two_state(0.9).unwrap(), 100_000),
            ("chain5", DiscreteMdp::chain(5, 0.9).unwrap(), 200_000),
            ("riverswim", DiscreteMdp::riverswim(0.9).unwrap(), 400_000),
            ("garnet 8x3 #1", garnet(1, 8, 3, 3, 0.9), 300_000),
            ("garnet 8x3 #2", garnet(2, 8, 3, 3, 0.9), 300_000),
            ("garnet 10x2 #2", garnet(2, 10, 2, 2, 0.9), 300_000),
        ];
        for (name, mdp, steps) in cases {
            let gamma = mdp.discount();
            let params = ActorCriticParams {
                actor_step: slow_decay(0.1, 1e4),
                critic_step: slow_decay(0.5, 1e4),
                restart_probability: 1.0 - gamma,
                ..ActorCriticParams::default()
            };
            let (j, j_star, greedy, optimal) = learn(&mdp, params, steps, 11);
            let gap = (j_star - j) / j_star.abs();
            eprintln!("actor-critic on {name}: J_norm {j:.5}, J*_norm {j_star:.5}, relative gap {gap:.4}");
            assert_eq!(greedy, optimal, "{name}");
            assert!(gap <= 0.02, "{name}: J_norm {j} vs J* {j_star} (gap {gap:.4})");
        }
    }

    /// `E[δ | x, u] = A(x, u)` (Section 4.1): with the critic at the oracle's `V^π` and a
    /// frozen actor, the mean of the learner's own TD errors at each visited `(x, u)` matches
    /// the advantage within 4 standard errors (computed from the samples of each pair), and
    /// so the natural gradient `w` modulo a per-state constant; with a wrong critic it does
    /// not.
    #[test]
    fn expected_td_error_is_the_advantage_and_the_natural_gradient() {
        let (n, m) = (4, 3);
        let mdp = garnet(8, n, m, 2, 0.8);
        let theta = [0.5, -0.5, 0.1, 0.3, -0.2, 0.2, 1.0, 0.4, -0.7, 0.6, -0.3, 0.25];
        let pi = GibbsTabular::new(n, m, &theta).unwrap();
        let ng = natural_gradient(&mdp, &pi, TabularSolve::ReferenceAction(0)).unwrap();
        let eval = &ng.evaluation;
        let params = ActorCriticParams {
            // Frozen tables: steps of 1e-300·δ leave entries of magnitude ≥ 0.1 unchanged in
            // double precision (checked below).
            actor_step: Schedule::Constant(1e-300),
            critic_step: Schedule::Constant(1e-300),
            restart_probability: 0.2,
            ..ActorCriticParams::default()
        };
        for (shift, should_match) in [(0.0, true), (1.0, false)] {
            let mut ac = ActorCritic::new(params, &mdp, pi.clone()).unwrap();
            let v: Vec<f64> = eval.v.iter().enumerate().map(|(s, v)| v + shift * (s as f64 - 1.5)).collect();
            ac.set_values(&v).unwrap();
            let mut rng = Pcg64::new(17, 3);
            let (mut sum, mut sum2, mut count) = (vec![0.0; n * m], vec![0.0; n * m], vec![0usize; n * m]);
            for _ in 0..200_000 {
                let tr = ac.step(&mdp, &mut rng).unwrap();
                let k = tr.state * m + tr.action;
                sum[k] += tr.td_error;
                sum2[k] += tr.td_error * tr.td_error;
                count[k] += 1;
            }
            assert_eq!(ac.policy().params(), pi.params(), "actor frozen");
            let mut worst: f64 = 0.0;
            for k in 0..n * m {
                assert!(count[k] > 1000, "pair {k} visited {} times", count[k]);
                let c = count[k] as f64;
                let mu = sum[k] / c;
                let se = ((sum2[k] / c - mu * mu).max(0.0) / (c - 1.0)).sqrt().max(1e-12);
                worst = worst.max((mu - eval.advantage[k]).abs() / se);
            }
            if should_match {
                assert!(worst < 4.0, "largest deviation {worst:.2} SE");
                let mean: Vec<f64> = (0..n * m).map(|k| sum[k] / count[k] as f64).collect();
                let diff =
                    max_abs_diff_modulo_state_constant(&mean, &ng.w, m, Centering::Policy(&eval.policy))
                        .unwrap();
                // 4 SE of the per-pair means, doubled for the centering (a sum of means).
                let se_max = (0..n * m)
                    .map(|k| {
                        let c = count[k] as f64;
                        let mu = sum[k] / c;
                        ((sum2[k] / c - mu * mu).max(0.0) / (c - 1.0)).sqrt()
                    })
                    .fold(0.0, f64::max);
                assert!(diff < 8.0 * se_max, "E[δ] vs w: {diff:e} (SE {se_max:e})");
            } else {
                assert!(worst > 10.0, "a wrong critic went unnoticed ({worst:.2} SE)");
            }
        }
    }

    #[test]
    fn terminal_and_truncated_transitions() {
        // 0 → 1 → 2 (terminal); entering 2 pays 1 and gives V(x') = 0, and the learner resets.
        let p = [
            1.0, 0.0, 0.0, // s0 a0 → s0
            0.0, 1.0, 0.0, // s0 a1 → s1
            0.0, 0.0, 1.0, // s1 a0 → s2 (terminal)
            0.0, 0.0, 1.0, // s1 a1 → s2 (terminal)
            0.0, 0.0, 1.0, 0.0, 0.0, 1.0, // s2 absorbing
        ];
        let mdp = DiscreteMdp::new(3, 2, &p, &[0.0, 0.0, 1.0, 1.0, 0.0, 0.0], &[1.0, 0.0, 0.0], 0.9)
            .unwrap()
            .with_terminal_states(&[2])
            .unwrap();
        let params =
            ActorCriticParams { critic_step: Schedule::Constant(0.5), ..ActorCriticParams::default() };
        let mut ac = ActorCritic::new(params, &mdp, GibbsTabular::uniform(3, 2).unwrap()).unwrap();
        // Critic of the terminal state set to a large value: it must never be used.
        ac.set_values(&[0.0, 0.0, 100.0]).unwrap();
        let mut rng = Pcg64::new(2, 2);
        let summary = run(&mut ac, &mdp, &mut rng, Budget::steps(2_000));
        assert_eq!(summary.reason, Termination::StepBudget);
        assert!(ac.stats().terminations > 100);
        // V(1) converges to 1 (reward 1, then V(terminal) = 0), not 1 + 0.9·100.
        assert!((ac.values()[1] - 1.0).abs() < 1e-6, "{:?}", ac.values());
        assert_eq!(ac.values()[2], 100.0, "the terminal state is never updated");
        // Restarts never happen without restart_probability, and every step is counted.
        assert_eq!(ac.stats().restarts, 0);
        assert_eq!(ac.stats().steps, 2_000);
    }

    #[test]
    fn invalid_configuration_is_rejected() {
        let pi = GibbsTabular::uniform(2, 2).unwrap();
        let env = DiscreteMdp::two_state(0.9).unwrap();
        let bad = [
            ActorCriticParams { actor_step: Schedule::Constant(-0.1), ..Default::default() },
            ActorCriticParams { critic_step: Schedule::Constant(f64::NAN), ..Default::default() },
            ActorCriticParams {
                actor_step: Schedule::Decaying { initial: 1.0, tau: 0.0, power: 1.0, floor: 0.0 },
                ..Default::default()
            },
            ActorCriticParams {
                critic_step: Schedule::Decaying { initial: 1.0, tau: 1.0, power: 1.0, floor: 2.0 },
                ..Default::default()
            },
            ActorCriticParams { restart_probability: 1.0, ..Default::default() },
            ActorCriticParams { restart_probability: -0.1, ..Default::default() },
            ActorCriticParams { divergence_threshold: 0.0, ..Default::default() },
            ActorCriticParams { greedy_stable_steps: Some(0), ..Default::default() },
        ];
        for params in bad {
            let e = ActorCritic::new(params, &env, pi.clone()).unwrap_err();
            assert!(matches!(e, AlgoError::InvalidHyperparameter { .. }), "{params:?}: {e}");
        }
        let e =
            ActorCritic::new(ActorCriticParams::default(), &SizedEnv(Some((3, 2))), pi.clone()).unwrap_err();
        assert!(matches!(e, AlgoError::DimensionMismatch { .. }), "{e}");
        // A continuous environment (no discrete sizes) is refused by type.
        let e = ActorCritic::new(ActorCriticParams::default(), &SizedEnv(None), pi.clone()).unwrap_err();
        assert!(matches!(e, AlgoError::DimensionMismatch { expected: 1, found: 0, .. }), "{e}");
        // An environment with more states than the tables: a size error at the first step
        // (the environment reports its sizes), not a panic.
        let big = DiscreteMdp::chain(5, 0.9).unwrap();
        let mut ac = ActorCritic::new(ActorCriticParams::default(), &env, pi).unwrap();
        let mut rng = Pcg64::new(1, 1);
        let e = ac.step(&big, &mut rng).unwrap_err();
        assert_eq!(
            e,
            AlgoError::DimensionMismatch {
                what: "environment states vs table states |S|",
                expected: 2,
                found: 5
            }
        );
        // One that hides its sizes: an index error when state 2 is reached, not a panic.
        let hidden = HiddenSizes(big);
        let e = (0..100).find_map(|_| ac.step(&hidden, &mut rng).err()).expect("state 2 is reached");
        assert!(matches!(e, AlgoError::DimensionMismatch { what: "next state index", .. }), "{e}");
    }

    /// An environment of one state index and one action index that reports the given
    /// discrete sizes (`None`: a continuous one) and stays in state 0 with reward 0.
    pub(crate) struct SizedEnv(pub(crate) Option<(usize, usize)>);

    impl Environment for SizedEnv {
        fn state_dim(&self) -> usize {
            1
        }
        fn action_dim(&self) -> usize {
            1
        }
        fn discount(&self) -> f64 {
            0.9
        }
        fn reset<R: Rng + ?Sized>(&self, _rng: &mut R, x: &mut [f64]) {
            x[0] = 0.0;
        }
        fn step<R: Rng + ?Sized>(
            &self,
            _x: &[f64],
            _u: &[f64],
            _rng: &mut R,
            x_next: &mut [f64],
        ) -> nac_env::Step {
            x_next[0] = 0.0;
            nac_env::Step { reward: 0.0, terminated: false, truncated: false }
        }
        fn discrete_sizes(&self) -> Option<(usize, usize)> {
            self.0
        }
    }

    /// A user's wrapper that does not forward `discrete_sizes`.
    pub(crate) struct HiddenSizes<E>(pub(crate) E);

    impl<E: Environment> Environment for HiddenSizes<E> {
        fn state_dim(&self) -> usize {
            self.0.state_dim()
        }
        fn action_dim(&self) -> usize {
            self.0.action_dim()
        }
        fn discount(&self) -> f64 {
            self.0.discount()
        }
        fn reset<R: Rng + ?Sized>(&self, rng: &mut R, x: &mut [f64]) {
            self.0.reset(rng, x)
        }
        fn step<R: Rng + ?Sized>(
            &self,
            x: &[f64],
            u: &[f64],
            rng: &mut R,
            x_next: &mut [f64],
        ) -> nac_env::Step {
            self.0.step(x, u, rng, x_next)
        }
    }

    /// Swapped sizes with the right product, a policy of another shape, an overflowing
    /// product: typed errors naming both sides.
    #[test]
    fn policy_sizes_are_checked_against_the_tables() {
        let pi = GibbsTabular::uniform(2, 3).unwrap();
        let e =
            ActorCritic::new(ActorCriticParams::default(), &SizedEnv(Some((3, 2))), pi.clone()).unwrap_err();
        assert_eq!(
            e,
            AlgoError::DimensionMismatch {
                what: "policy actions vs table actions |A|",
                expected: 2,
                found: 3
            }
        );
        assert!(ActorCritic::new(ActorCriticParams::default(), &SizedEnv(Some((2, 3))), pi).is_ok());
        let e = ActorCritic::new(
            ActorCriticParams::default(),
            &SizedEnv(Some((1 << 40, 1 << 40))),
            GibbsTabular::uniform(2, 2).unwrap(),
        )
        .unwrap_err();
        assert!(matches!(e, AlgoError::InvalidHyperparameter { name: "n_states/n_actions", .. }), "{e}");
        let gaussian =
            nac_policy::LinearGaussian::new(1, 1, &[0.0], &[1.0], nac_policy::SigmaParam::Direct).unwrap();
        let e =
            ActorCritic::new(ActorCriticParams::default(), &SizedEnv(Some((1, 2))), gaussian).unwrap_err();
        assert!(matches!(e, AlgoError::DimensionMismatch { found: 0, .. }), "{e}");
    }

    #[test]
    fn schedules() {
        let s = Schedule::Decaying { initial: 1.0, tau: 10.0, power: 1.0, floor: 0.01 };
        assert_eq!(s.value(0), 1.0);
        assert!((s.value(10) - 0.5).abs() < 1e-15);
        assert_eq!(s.value(1_000_000), 0.01);
        assert_eq!(Schedule::Constant(0.3).value(12345), 0.3);
        assert!(
            Schedule::Decaying { initial: 1.0, tau: 1.0, power: 1.0, floor: 0.0 }
                .validate("t", true)
                .is_err()
        );
    }

    #[test]
    fn stops_on_divergence_and_greedy_stability() {
        let mdp = DiscreteMdp::two_state(0.9).unwrap();
        let params = ActorCriticParams { divergence_threshold: 0.5, ..Default::default() };
        let mut ac = ActorCritic::new(params, &mdp, GibbsTabular::uniform(2, 2).unwrap()).unwrap();
        let r = run(&mut ac, &mdp, &mut Pcg64::new(3, 3), Budget::steps(100_000));
        assert!(matches!(r.reason, Termination::Diverged(_)), "{r:?}");
        let reason = r.reason.detail().unwrap();
        assert!(
            (reason.starts_with("|actor| = ") || reason.starts_with("|critic| = "))
                && reason.ends_with(" above divergence_threshold"),
            "{reason}"
        );
        let params = ActorCriticParams { greedy_stable_steps: Some(500), ..Default::default() };
        let mut ac = ActorCritic::new(params, &mdp, GibbsTabular::uniform(2, 2).unwrap()).unwrap();
        let r = run(&mut ac, &mdp, &mut Pcg64::new(3, 3), Budget::steps(100_000));
        assert_eq!(r.reason, Termination::GreedyStable);
        assert!(ac.stats().steps < 100_000);
        assert_eq!(r.steps as u64, ac.stats().steps);
    }

    /// The executor's loop is the learner's own steps: the same seed gives bit-identical
    /// tables whether the transitions come from [`ActorCritic::step`] or from an
    /// [`Executor`], which counts one update per transition and calls its observer on
    /// schedule.
    #[test]
    fn executor_runs_the_same_transitions_as_step() {
        let mdp = garnet(3, 5, 3, 2, 0.9);
        let params = ActorCriticParams { restart_probability: 0.1, ..Default::default() };
        let pi = GibbsTabular::uniform(5, 3).unwrap();
        let mut by_step = ActorCritic::new(params, &mdp, pi.clone()).unwrap();
        let mut rng = Pcg64::new(5, 5);
        for _ in 0..5_000 {
            by_step.step(&mdp, &mut rng).unwrap();
        }
        let mut by_executor = ActorCritic::new(params, &mdp, pi).unwrap();
        let mut observed = 0;
        let summary = Executor::new(Budget::steps(5_000))
            .observe_every(1_000, |_, u: &Transition| {
                observed += 1;
                u.td_error.is_finite()
            })
            .run(&mut by_executor, &mdp, &mut Pcg64::new(5, 5));
        assert_eq!(summary.reason, Termination::StepBudget);
        assert_eq!((summary.steps, summary.updates), (5_000, 5_000));
        assert_eq!(observed, 5);
        assert_eq!(by_executor.policy().params(), by_step.policy().params());
        assert_eq!(by_executor.values(), by_step.values());
        assert_eq!(by_executor.stats(), by_step.stats());
        let p = Learner::<DiscreteMdp>::progress(&by_executor);
        assert_eq!((p.steps, p.updates), (5_000, 5_000));
    }
}
