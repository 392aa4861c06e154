//! ε-soft SARSA with a lookup table (paper Section 4.1).
//!
//! Policy `π(u|x) = exp(Q(x,u)/ε) / Σ_b exp(Q(x,b)/ε)`
//! ([`EpsilonSoft`], parameters `θ_xu = Q(x,u)`), on-policy TD update
//!
//! ```text
//! u_{t+1} ~ π(·|x_{t+1})
//! δ_t = r_t + γ Q(x_{t+1}, u_{t+1}) − Q(x_t, u_t)      (Q(x_{t+1}, ·) = 0 if terminated)
//! Q(x_t, u_t) += α(t) δ_t
//! ```
//!
//! **Relation to the natural gradient.** With `θ = Q` the ε-soft policy is the Gibbs policy
//! on `Q/ε`, its score is `1/ε` times the Gibbs score and its Fisher `1/ε²` times, so the
//! natural gradient in Q-coordinates is exactly `w_xu = ε A^π(x,u)` modulo a per-state
//! constant (tested in [`tabular_natural`](crate::tabular_natural)). The paper then reads the
//! SARSA update as an approximate natural-gradient step,
//! `w_xu = εA(x,u) ≈ ε E[r + γQ(x',u') − Q(x,u) | x,u]`, i.e. `Q += αδ ≈ (α/ε) w`. That
//! second step is an approximation: it is exact when each row of the table is the constant
//! `V^π(x)` of the policy it induces (then `E[δ | x,u] = A^π(x,u)`, checked by a test
//! below), and it degrades as `Q` approaches `Q^π`, where `E[δ | x,u] → 0` while `A^π` does
//! not vanish.
//!
//! Episode handling, restarts, divergence and the greedy-stability stop are those of the
//! [actor-critic](crate::actor_critic); every buffer is allocated at construction. It is a
//! [`Learner`]: one [`Learner::next_update`] is one transition (one update).
//!
//! ```
//! use nac_algo::actor_critic::Schedule;
//! use nac_algo::sarsa::{Sarsa, SarsaParams};
//! use nac_algo::{Budget, run};
//! use nac_env::DiscreteMdp;
//! use rand_pcg::Pcg64;
//! let mdp = DiscreteMdp::two_state(0.9).unwrap();
//! let params = SarsaParams {
//!     step: Schedule::Constant(0.1),
//!     temperature: Schedule::Constant(0.2),
//!     restart_probability: 0.1, // 1 − γ: sample states from d^π
//!     ..SarsaParams::default()
//! };
//! // Optimistic start, Q₀ = max R/(1−γ) = 10 (from Q₀ = 0 the first action tried wins).
//! let mut sarsa = Sarsa::with_q(params, &mdp, &[10.0; 4]).unwrap();
//! run(&mut sarsa, &mdp, &mut Pcg64::new(1, 1), Budget::steps(20_000));
//! assert_eq!(sarsa.greedy_actions(), vec![1, 0]);
//! ```

use super::schedule::Schedule;
use super::table::{index, table_sizes};
use super::tabular_loop::{LoopParams, RunStats, TabularCore, TabularRule, Transition, Visit};
use crate::error::{AlgoError, check_dim};
use crate::learner::{Iteration, Learner, Progress};
use nac_env::Environment;
use nac_policy::{EpsilonSoft, Policy};
use rand::Rng;

/// Hyperparameters of [`Sarsa`], validated once by [`Sarsa::new`]. The discount is the
/// environment's ([`Environment::discount`]); the step budget is the executor's
/// ([`Budget`](crate::Budget)).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SarsaParams {
    /// Step size `α(t)` of `Q += αδ`.
    pub step: Schedule,
    /// Temperature `ε(t) > 0` of the policy (annealing it towards a small floor makes the
    /// learned policy nearly greedy).
    pub temperature: Schedule,
    /// Probability in `[0, 1)` of restarting from `p(x₀)` after a step (a truncation: the
    /// update bootstraps). `1 − γ` makes the visited states follow `d^π`.
    pub restart_probability: f64,
    /// An update concludes [`Conclusion::Diverged`](crate::Conclusion::Diverged) when the
    /// visited `|Q(x,u)|` exceeds this.
    pub divergence_threshold: f64,
    /// If set, an update concludes [`Conclusion::GreedyStable`](crate::Conclusion::GreedyStable)
    /// once no state's greedy action has changed for this many consecutive steps.
    pub greedy_stable_steps: Option<u64>,
}

impl Default for SarsaParams {
    /// `α = 0.1`, `ε = 0.1` (constant), no restarts, divergence at `1e8`, no greedy test.
    fn default() -> Self {
        Self {
            step: Schedule::Constant(0.1),
            temperature: Schedule::Constant(0.1),
            restart_probability: 0.0,
            divergence_threshold: 1e8,
            greedy_stable_steps: None,
        }
    }
}

impl SarsaParams {
    /// Checks every hyperparameter (called by [`Sarsa::new`]).
    ///
    /// Errors: [`AlgoError::InvalidHyperparameter`] naming the first bad one.
    pub fn validate(&self) -> Result<(), AlgoError> {
        self.step.validate("step", false)?;
        self.temperature.validate("temperature", true)?;
        // The smallest temperature the schedule reaches: its inverse must be finite, or the
        // ε-soft probabilities would be NaN (a subnormal ε).
        let coldest = match self.temperature {
            Schedule::Constant(c) => c,
            Schedule::Decaying { floor, .. } => floor,
        };
        if !(1.0 / coldest).is_finite() {
            return Err(AlgoError::InvalidHyperparameter {
                name: "temperature",
                reason: format!("the inverse of the smallest temperature {coldest:e} overflows"),
            });
        }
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

/// ε-soft SARSA (Section 4.1): on-policy TD(0) on a Q-table with the Boltzmann policy
/// [`EpsilonSoft`] over it.
#[derive(Debug, Clone)]
pub struct Sarsa {
    params: SarsaParams,
    core: TabularCore,
    policy: EpsilonSoft,
    q: Vec<f64>,
    u_next: [f64; 1],
}

/// SARSA's part of a step of the shared tabular loop.
struct SarsaRule<'a> {
    params: &'a SarsaParams,
    policy: &'a mut EpsilonSoft,
    q: &'a mut [f64],
    u_next: &'a mut [f64; 1],
}

impl TabularRule for SarsaRule<'_> {
    const TABLE: &'static str = "q";

    fn begin_step(&mut self, core: &TabularCore) -> Result<(), AlgoError> {
        self.policy.set_epsilon(self.params.temperature.value(core.t))?;
        Ok(())
    }

    fn on_reset<R: Rng + ?Sized>(&mut self, x: &[f64], rng: &mut R, u: &mut [f64]) {
        self.policy.sample(x, rng, u);
    }

    fn td_error<R: Rng + ?Sized>(
        &mut self,
        core: &TabularCore,
        tr: &Visit,
        rng: &mut R,
    ) -> Result<f64, AlgoError> {
        let q_next = if tr.step.terminated {
            0.0
        } else {
            self.policy.sample(&core.x_next, rng, self.u_next);
            let a_next = index("action index", self.u_next[0], core.n_actions)?;
            self.q[tr.s_next * core.n_actions + a_next]
        };
        let k = tr.s * core.n_actions + tr.a;
        Ok(tr.step.reward + tr.discount * q_next - self.q[k])
    }

    fn update(&mut self, core: &TabularCore, s: usize, a: usize, delta: f64) -> Result<f64, AlgoError> {
        let k = s * core.n_actions + a;
        let before = self.q[k];
        self.q[k] += self.params.step.value(core.t) * delta;
        self.policy.set_params(self.q)?;
        Ok((self.q[k] - before).abs())
    }

    fn table(&self) -> &[f64] {
        self.q
    }

    fn advance(&mut self, u: &mut [f64]) {
        u.copy_from_slice(self.u_next);
    }
}

impl Sarsa {
    /// A learner with `Q = 0` (the uniform policy), with a table of the sizes `|S| × |A|`
    /// of the discrete environment `env` ([`Environment::discrete_sizes`]).
    ///
    /// Errors: an invalid hyperparameter ([`SarsaParams::validate`]), or environment sizes
    /// that are zero or whose product overflows ([`AlgoError::InvalidHyperparameter`]); an
    /// environment that is not over one state index and one action index or reports no
    /// discrete sizes (a continuous one) ([`AlgoError::DimensionMismatch`]). The
    /// environment's sizes are compared with the table's again at every
    /// [`step`](Self::step), in `O(1)`.
    pub fn new<E: Environment + ?Sized>(params: SarsaParams, env: &E) -> Result<Self, AlgoError> {
        params.validate()?;
        let (n_states, n_actions) = table_sizes(env)?;
        Self::with_q(params, env, &vec![0.0; n_states * n_actions])
    }

    /// A learner starting from the Q-table `q` (row-major `[x][u]`) over the states and
    /// actions of `env`.
    ///
    /// Errors: as [`new`](Self::new); a table of the wrong length or with non-finite
    /// entries ([`AlgoError::DimensionMismatch`], [`AlgoError::Policy`]).
    pub fn with_q<E: Environment + ?Sized>(
        params: SarsaParams,
        env: &E,
        q: &[f64],
    ) -> Result<Self, AlgoError> {
        params.validate()?;
        let (n_states, n_actions) = table_sizes(env)?;
        check_dim("initial Q-table", n_states * n_actions, q.len())?;
        let policy = EpsilonSoft::new(n_states, n_actions, q, params.temperature.value(0))?;
        Ok(Self {
            params,
            core: TabularCore::new(n_states, n_actions, q),
            policy,
            q: q.to_vec(),
            u_next: [0.0],
        })
    }

    /// The learner's state and its part of the shared tabular loop, borrowed apart.
    fn parts(&mut self) -> (&mut TabularCore, SarsaRule<'_>) {
        let Self { params, core, policy, q, u_next } = self;
        (core, SarsaRule { params, policy, q, u_next })
    }

    /// The hyperparameters.
    pub fn params(&self) -> &SarsaParams {
        &self.params
    }

    /// The statistics over the learner's life.
    pub fn stats(&self) -> &RunStats {
        self.core.stats()
    }

    /// The step size `α` at the last step taken (at `t = 0` before any).
    pub fn last_step_size(&self) -> f64 {
        self.params.step.value(self.core.last_t())
    }

    /// The temperature `ε` at the last step taken (at `t = 0` before any).
    pub fn last_temperature(&self) -> f64 {
        self.params.temperature.value(self.core.last_t())
    }

    /// The current ε-soft policy (its temperature is the schedule's at the last step).
    pub fn policy(&self) -> &EpsilonSoft {
        &self.policy
    }

    /// The Q-table, row-major `[x][u]`.
    pub fn q(&self) -> &[f64] {
        self.policy.q()
    }

    /// The greedy action `argmax_u Q(x,u)` of every state (first maximum).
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

    /// One SARSA transition `(x, u, r, x', u')` and its update.
    ///
    /// The temperature is set to `ε(t)` before any action of step `t` is drawn. After a
    /// termination no `u'` is drawn; after a truncation or restart `u'` is drawn at the real
    /// `x'` for the bootstrap and the rollout then resets (a fresh action is drawn at the new
    /// start state). [`Learner::next_update`] is this step with the divergence and
    /// greedy-stability tests.
    ///
    /// Errors: an environment of the wrong shape or an index out of range
    /// ([`AlgoError::DimensionMismatch`]), a non-finite reward or TD error
    /// ([`AlgoError::NonFinite`]), a refused table ([`AlgoError::Policy`]).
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

impl<E: Environment + ?Sized> Learner<E> for Sarsa {
    type Policy = EpsilonSoft;
    type Update = Transition;

    /// One transition ([`Sarsa::step`]), concluding
    /// [`Conclusion::Diverged`](crate::Conclusion::Diverged) (`"|q| = … above
    /// divergence_threshold"`) when the visited `Q(x,u)` exceeds `divergence_threshold` in
    /// magnitude, and [`Conclusion::GreedyStable`](crate::Conclusion::GreedyStable) after
    /// `greedy_stable_steps` steps without a change of greedy action. No update if
    /// `max_steps` is 0.
    fn next_update<R: Rng + ?Sized>(
        &mut self,
        env: &E,
        rng: &mut R,
        max_steps: usize,
    ) -> Result<Iteration<Transition>, AlgoError> {
        // The actor-critic's loop exactly (`TabularCore::next_update` with the same
        // `LoopParams`); only the rule differs, and in meaning: SARSA's TD error bootstraps on
        // `Q(x', u')` of the next sampled action and moves the policy's own Q-table, where the
        // actor-critic's bootstraps on a separate critic `V(x')` and moves both tables.
        let params = self.params.loop_params();
        let (core, mut rule) = self.parts();
        core.next_update(&mut rule, env, rng, max_steps, params)
    }

    /// `steps = updates =` transitions so far.
    fn progress(&self) -> Progress {
        self.core.progress()
    }

    fn policy(&self) -> &EpsilonSoft {
        &self.policy
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::actor_critic::tests::SizedEnv;
    use crate::learner::{Budget, Executor, Termination, run};
    use crate::tabular_natural::policy_table;
    use nac_env::DiscreteMdp;
    use rand_pcg::Pcg64;

    fn garnet(seed: u128, n: usize, m: usize, b: usize, gamma: f64) -> DiscreteMdp {
        DiscreteMdp::garnet(n, m, b, gamma, &mut Pcg64::new(seed, 0xa11ce)).unwrap()
    }

    /// On small MDPs SARSA (trained by the generic [`run`]) has the oracle's optimal greedy
    /// actions and the return of the learned ε-soft policy (at its final temperature) is
    /// within 2% of the optimum.
    ///
    /// For a fair comparison with the deterministic optimum the temperature is annealed,
    /// `ε(t) = max(0.002, 1/(1 + t/2000))` (0.0066 after 3·10⁵ steps), and the step size
    /// decays slowly (`0.5/(1+t/10⁴)^0.6`); restarts with probability `1 − γ` sample states
    /// from `d^π`. The table starts optimistic, `Q₀ = max R/(1−γ)`: from `Q₀ = 0` (below
    /// every true value, the rewards being nonnegative) the first actions tried look best and
    /// the annealed policy locks onto them (8.6% gap on the 8×3 GARNET with this seed).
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
            let (n, m) = (mdp.n_states(), mdp.n_actions());
            let r_max = mdp.rewards().iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let q0 = vec![r_max / (1.0 - mdp.discount()); n * m];
            let params = SarsaParams {
                step: Schedule::Decaying { initial: 0.5, tau: 1e4, power: 0.6, floor: 0.0 },
                temperature: Schedule::Decaying { initial: 1.0, tau: 2e3, power: 1.0, floor: 0.002 },
                restart_probability: 1.0 - mdp.discount(),
                ..SarsaParams::default()
            };
            let mut sarsa = Sarsa::with_q(params, &mdp, &q0).unwrap();
            let summary = run(&mut sarsa, &mdp, &mut Pcg64::new(21, 3), Budget::steps(steps as usize));
            assert_eq!(summary.reason, Termination::StepBudget);
            let eval = mdp.evaluate(&policy_table(sarsa.policy(), n, m).unwrap()).unwrap();
            let opt = mdp.optimal().unwrap();
            let gap = (opt.j_norm - eval.j_norm) / opt.j_norm.abs();
            eprintln!(
                "SARSA on {name}: J_norm {:.5}, J*_norm {:.5}, relative gap {gap:.4}, final eps {:.4}",
                eval.j_norm,
                opt.j_norm,
                sarsa.last_temperature()
            );
            assert_eq!(sarsa.greedy_actions(), opt.actions, "{name}");
            assert!(gap <= 0.02, "{name}: gap {gap:.4}");
        }
    }

    /// Where the paper's approximation is exact: with every row of the table equal to the
    /// constant `V^π(x)` of the (uniform) policy it induces, SARSA's expected TD error is the
    /// advantage, `E[δ | x,u] = A^π(x,u) = w_xu/ε`. Checked on the learner's own TD errors
    /// (frozen table) within 4 standard errors per pair; a table off by a non-constant shift
    /// is detected.
    #[test]
    fn expected_td_error_is_the_advantage_for_a_value_table() {
        let (n, m) = (4, 3);
        let mdp = garnet(4, n, m, 2, 0.8);
        let uniform = mdp.evaluate(&mdp.uniform_policy()).unwrap();
        for (shift, should_match) in [(0.0, true), (0.5, false)] {
            let q: Vec<f64> = (0..n * m)
                .map(|k| uniform.v[k / m] + shift * ((k % m) as f64 - 1.0) * (k / m) as f64)
                .collect();
            let params = SarsaParams {
                // Frozen: 1e-300·δ does not change entries of magnitude ~1.
                step: Schedule::Constant(1e-300),
                // Any ε: constant rows give the uniform policy; for the shifted table a warm
                // temperature keeps every pair visited.
                temperature: Schedule::Constant(2.0),
                restart_probability: 0.2,
                ..SarsaParams::default()
            };
            let mut sarsa = Sarsa::with_q(params, &mdp, &q).unwrap();
            let mut rng = Pcg64::new(8, 8);
            let (mut sum, mut sum2, mut count) = (vec![0.0; n * m], vec![0.0; n * m], vec![0usize; n * m]);
            for _ in 0..200_000 {
                let tr = sarsa.step(&mdp, &mut rng).unwrap();
                let k = tr.state * m + tr.action;
                sum[k] += tr.td_error;
                sum2[k] += tr.td_error * tr.td_error;
                count[k] += 1;
            }
            assert_eq!(sarsa.q(), &q[..], "table frozen");
            let mut worst: f64 = 0.0;
            for k in 0..n * m {
                let c = count[k] as f64;
                assert!(c > 100.0, "pair {k} visited {c} times");
                let mu = sum[k] / c;
                let se = ((sum2[k] / c - mu * mu).max(0.0) / (c - 1.0)).sqrt().max(1e-12);
                worst = worst.max((mu - uniform.advantage[k]).abs() / se);
            }
            if should_match {
                assert!(worst < 4.0, "largest deviation {worst:.2} SE");
            } else {
                assert!(worst > 10.0, "a wrong table went unnoticed ({worst:.2} SE)");
            }
        }
    }

    #[test]
    fn terminal_transitions_do_not_bootstrap() {
        let p = [
            1.0, 0.0, 0.0, 0.0, 1.0, 0.0, // s0: stay / go to s1
            0.0, 0.0, 1.0, 0.0, 0.0, 1.0, // s1 → terminal s2
            0.0, 0.0, 1.0, 0.0, 0.0, 1.0, // s2 absorbing
        ];
        let mdp = DiscreteMdp::new(3, 2, &p, &[0.0, 0.0, 1.0, 1.0, 0.0, 0.0], &[1.0, 0.0, 0.0], 0.9)
            .unwrap()
            .with_terminal_states(&[2])
            .unwrap();
        let params = SarsaParams {
            step: Schedule::Constant(0.5),
            temperature: Schedule::Constant(1.0),
            ..Default::default()
        };
        // A huge value in the terminal state's row must never be used.
        let q = [0.0, 0.0, 0.0, 0.0, 50.0, 50.0];
        let mut sarsa = Sarsa::with_q(params, &mdp, &q).unwrap();
        let r = run(&mut sarsa, &mdp, &mut Pcg64::new(4, 4), Budget::steps(3_000));
        assert_eq!(r.reason, Termination::StepBudget);
        assert!(sarsa.stats().terminations > 100);
        for a in 0..2 {
            assert!((sarsa.q()[2 + a] - 1.0).abs() < 1e-6, "{:?}", sarsa.q());
        }
        assert_eq!(&sarsa.q()[4..], &[50.0, 50.0]);
    }

    #[test]
    fn invalid_configuration_is_rejected() {
        let env = SizedEnv(Some((2, 2)));
        let bad = [
            SarsaParams { step: Schedule::Constant(-1.0), ..Default::default() },
            SarsaParams { temperature: Schedule::Constant(0.0), ..Default::default() },
            SarsaParams {
                temperature: Schedule::Decaying { initial: 1.0, tau: 10.0, power: 1.0, floor: 0.0 },
                ..Default::default()
            },
            SarsaParams { restart_probability: 1.5, ..Default::default() },
            SarsaParams { divergence_threshold: f64::NAN, ..Default::default() },
            SarsaParams { greedy_stable_steps: Some(0), ..Default::default() },
        ];
        for params in bad {
            let e = Sarsa::new(params, &env).unwrap_err();
            assert!(matches!(e, AlgoError::InvalidHyperparameter { .. }), "{params:?}: {e}");
        }
        assert!(matches!(
            Sarsa::new(SarsaParams::default(), &SizedEnv(Some((0, 2)))),
            Err(AlgoError::InvalidHyperparameter { .. })
        ));
        let e = Sarsa::with_q(SarsaParams::default(), &env, &[0.0; 3]).unwrap_err();
        assert!(matches!(e, AlgoError::DimensionMismatch { .. }), "{e}");
        let e = Sarsa::with_q(SarsaParams::default(), &SizedEnv(Some((1, 2))), &[0.0, f64::NAN]).unwrap_err();
        assert!(matches!(e, AlgoError::Policy(_)), "{e}");
        // A subnormal temperature (1/ε = inf) and an overflowing table size.
        let tiny = f64::MIN_POSITIVE / 4.0;
        for temperature in [
            Schedule::Constant(tiny),
            Schedule::Decaying { initial: 1.0, tau: 10.0, power: 1.0, floor: tiny },
        ] {
            let e = Sarsa::new(SarsaParams { temperature, ..Default::default() }, &env).unwrap_err();
            assert!(matches!(e, AlgoError::InvalidHyperparameter { name: "temperature", .. }), "{e}");
        }
        let e = Sarsa::new(SarsaParams::default(), &SizedEnv(Some((usize::MAX, 2)))).unwrap_err();
        assert!(matches!(e, AlgoError::InvalidHyperparameter { name: "n_states/n_actions", .. }), "{e}");
        // A continuous environment (no discrete sizes) is refused by type.
        let e = Sarsa::new(SarsaParams::default(), &SizedEnv(None)).unwrap_err();
        assert!(matches!(e, AlgoError::DimensionMismatch { expected: 1, found: 0, .. }), "{e}");
    }

    /// An environment with more states than the table, whose start state is out of range:
    /// a typed error before the first action is drawn (not a panic in the policy), whether
    /// or not the environment reports its sizes.
    #[test]
    fn environments_larger_than_the_table_are_refused() {
        let mut p = vec![0.0; 5 * 2 * 5];
        for s in 0..5 {
            p[(s * 2) * 5 + s] = 1.0;
            p[(s * 2 + 1) * 5 + s] = 1.0;
        }
        let mdp = DiscreteMdp::new(5, 2, &p, &[0.0; 10], &[0.0, 0.0, 0.0, 0.0, 1.0], 0.9).unwrap();
        let mut sarsa = Sarsa::new(SarsaParams::default(), &SizedEnv(Some((2, 2)))).unwrap();
        let e = sarsa.step(&mdp, &mut Pcg64::new(1, 1)).unwrap_err();
        assert_eq!(
            e,
            AlgoError::DimensionMismatch {
                what: "environment states vs table states |S|",
                expected: 2,
                found: 5
            }
        );
        let hidden = crate::actor_critic::tests::HiddenSizes(mdp);
        let e = sarsa.step(&hidden, &mut Pcg64::new(1, 1)).unwrap_err();
        assert_eq!(e, AlgoError::DimensionMismatch { what: "state index", expected: 2, found: 4 });
        // The same sizes are accepted; a table with more actions than the environment is not.
        let e = sarsa.step(&DiscreteMdp::chain(2, 0.9).unwrap(), &mut Pcg64::new(1, 1));
        assert!(e.is_ok(), "{e:?}");
        let mut wide = Sarsa::new(SarsaParams::default(), &SizedEnv(Some((2, 3)))).unwrap();
        let e = wide.step(&DiscreteMdp::chain(2, 0.9).unwrap(), &mut Pcg64::new(1, 1)).unwrap_err();
        assert_eq!(
            e,
            AlgoError::DimensionMismatch {
                what: "environment actions vs table actions |A|",
                expected: 3,
                found: 2
            }
        );
    }

    #[test]
    fn stops_on_divergence_and_greedy_stability() {
        let mdp = DiscreteMdp::two_state(0.9).unwrap();
        let params = SarsaParams { divergence_threshold: 1.0, ..Default::default() };
        let mut sarsa = Sarsa::new(params, &mdp).unwrap();
        let r = run(&mut sarsa, &mdp, &mut Pcg64::new(3, 3), Budget::steps(100_000));
        assert!(matches!(&r.reason, Termination::Diverged(what) if what.starts_with("|q| = ")), "{r:?}");
        assert!(r.reason.detail().unwrap().ends_with(" above divergence_threshold"), "{r:?}");
        let params = SarsaParams { greedy_stable_steps: Some(1_000), ..Default::default() };
        let mut sarsa = Sarsa::new(params, &mdp).unwrap();
        let r = run(&mut sarsa, &mdp, &mut Pcg64::new(3, 3), Budget::steps(100_000));
        assert_eq!(r.reason, Termination::GreedyStable);
    }

    /// The same seed gives bit-identical tables through [`Sarsa::step`] and through an
    /// [`Executor`] (one update per transition, the schedules' `t` continuing across runs).
    #[test]
    fn executor_runs_the_same_transitions_as_step() {
        let mdp = DiscreteMdp::chain(4, 0.9).unwrap();
        let params = SarsaParams { restart_probability: 0.1, ..Default::default() };
        let mut by_step = Sarsa::new(params, &mdp).unwrap();
        let mut rng = Pcg64::new(6, 6);
        for _ in 0..4_000 {
            by_step.step(&mdp, &mut rng).unwrap();
        }
        let mut by_executor = Sarsa::new(params, &mdp).unwrap();
        let mut rng = Pcg64::new(6, 6);
        let first = run(&mut by_executor, &mdp, &mut rng, Budget::steps(1_500));
        assert_eq!((first.reason, first.steps, first.updates), (Termination::StepBudget, 1_500, 1_500));
        let mut observed = 0;
        let second = Executor::new(Budget::steps(4_000))
            .observe_every(500, |_, u: &Transition| {
                observed += 1;
                u.step_norm.is_finite()
            })
            .run(&mut by_executor, &mdp, &mut rng);
        assert_eq!((second.reason, second.updates), (Termination::StepBudget, 4_000));
        assert_eq!(observed, 5);
        assert_eq!(by_executor.q(), by_step.q());
        assert_eq!(by_executor.stats(), by_step.stats());
        assert_eq!(by_executor.total_steps(), 4_000);
    }
}
