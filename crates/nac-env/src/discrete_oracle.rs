//! The exact oracle of a [`DiscreteMdp`]: policy evaluation (`V`, `Q`, `A`, `J`, `d^π`) by
//! linear solves, the optimal policy by policy iteration, and the expected TD error.
//!
//! Conventions (`docs/architecture.md`): `J = μ0ᵀV = E Σ γ^t r_t` (unnormalized),
//! `J_norm = (1−γ)J` (Eq. 2), `d^π = (1−γ) μ0ᵀ(I − γP_π)⁻¹` (normalized). Tables are
//! row-major `[s][a]`. Terminal states are absorbing with zero reward, so `V = Q = A = 0`
//! there; `d^π` includes the discounted time spent in them after termination (the identity
//! `J_norm = Σ d^π π R` still holds because their reward is zero).

use crate::discrete::validate_distribution;
use crate::{DiscreteMdp, EnvError};
use nac_linalg::{Lu, Matrix, SolveOptions};

/// Default iteration budget of [`DiscreteMdp::optimal`]. Policy iteration needs at most
/// `|A|^|S|` iterations and in practice a handful.
pub const DEFAULT_MAX_POLICY_ITERATIONS: usize = 1000;

/// Relative tolerance of the Bellman optimality check of [`DiscreteMdp::optimal`]:
/// `max_s |max_a Q*(s,a) − V*(s)| ≤ 1e-8 · max(1, max |Q*|)`.
pub const OPTIMALITY_TOLERANCE: f64 = 1e-8;

/// The exact evaluation of a policy table `π(a|s)` on a [`DiscreteMdp`].
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteEvaluation {
    /// `|S|`.
    pub n_states: usize,
    /// `|A|`.
    pub n_actions: usize,
    /// The evaluated policy table `π(a|s)`, row-major `[s][a]`.
    pub policy: Vec<f64>,
    /// `V^π(s)`, the solution of `(I − γP_π)V = r_π`.
    pub v: Vec<f64>,
    /// `Q^π(s,a) = R(s,a) + γ Σ_s' P(s'|s,a) V^π(s')`, row-major `[s][a]`.
    pub q: Vec<f64>,
    /// `A^π(s,a) = Q^π(s,a) − V^π(s)`, row-major `[s][a]`; `Σ_a π(a|s) A(s,a) = 0`.
    pub advantage: Vec<f64>,
    /// `J = μ0ᵀV^π = E Σ_t γ^t r_t` (unnormalized).
    pub j: f64,
    /// `J_norm = (1−γ)J` (Eq. 2).
    pub j_norm: f64,
    /// The normalized discounted state distribution `d^π = (1−γ) μ0ᵀ(I − γP_π)⁻¹`
    /// (sums to 1; rounding-level negative entries are clamped to 0).
    pub state_distribution: Vec<f64>,
}

impl DiscreteEvaluation {
    /// Checks that the (public) fields fit together: `|S|, |A| ≥ 1`, `|S|·|A|·|S|` without
    /// overflow (as for an MDP), `v` and `state_distribution` of length `|S|`, `policy`, `q` and `advantage`
    /// of length `|S|·|A|`. An evaluation from [`DiscreteMdp::evaluate`] always passes; the
    /// users of an evaluation call this first, since the fields may have been edited.
    ///
    /// Errors: [`EnvError::InvalidParameter`] (zero or overflowing sizes),
    /// [`EnvError::DimensionMismatch`] naming the field.
    pub fn validate(&self) -> Result<(), EnvError> {
        use crate::discrete::{check_len, checked_sizes};
        let (nm, _) = checked_sizes(self.n_states, self.n_actions)?;
        check_len("evaluation policy", &self.policy, nm, "|S|·|A|")?;
        check_len("evaluation q", &self.q, nm, "|S|·|A|")?;
        check_len("evaluation advantage", &self.advantage, nm, "|S|·|A|")?;
        check_len("evaluation v", &self.v, self.n_states, "|S|")?;
        check_len("evaluation state_distribution", &self.state_distribution, self.n_states, "|S|")
    }

    /// `d^π(s) π(a|s)`, row-major `[s][a]`: the distribution of `(s, a)` under which the
    /// all-action matrix `F` and Eq. 2 average (sums to 1).
    ///
    /// Errors: those of [`validate`](Self::validate).
    pub fn state_action_distribution(&self) -> Result<Vec<f64>, EnvError> {
        self.validate()?;
        let m = self.n_actions;
        Ok(self.policy.iter().enumerate().map(|(i, p)| self.state_distribution[i / m] * p).collect())
    }
}

/// The optimal policy of a [`DiscreteMdp`] and its values, from [`DiscreteMdp::optimal`].
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteOptimum {
    /// The optimal action of each state (ties broken toward the lowest index).
    pub actions: Vec<usize>,
    /// The same deterministic policy as a table `π(a|s) ∈ {0, 1}`, row-major `[s][a]`.
    pub policy: Vec<f64>,
    /// `V*(s)`.
    pub v: Vec<f64>,
    /// `Q*(s,a)`, row-major `[s][a]`.
    pub q: Vec<f64>,
    /// `J* = μ0ᵀV*` (unnormalized).
    pub j: f64,
    /// `J*_norm = (1−γ)J*`.
    pub j_norm: f64,
    /// Policy-iteration steps performed (policy evaluations).
    pub iterations: usize,
}

impl DiscreteMdp {
    /// Checks a policy table `π(a|s)` (row-major `|S| × |A|`): length, finiteness,
    /// nonnegativity, rows summing to 1 within
    /// [`PROBABILITY_TOLERANCE`](crate::discrete::PROBABILITY_TOLERANCE).
    ///
    /// Errors: [`EnvError::DimensionMismatch`], [`EnvError::NonFinite`],
    /// [`EnvError::NegativeProbability`] or [`EnvError::RowSumNotOne`] (naming the state),
    /// all with `what = "policy table"`.
    pub fn validate_policy(&self, pi: &[f64]) -> Result<(), EnvError> {
        let (n, m) = (self.n_states(), self.n_actions());
        if pi.len() != n * m {
            return Err(EnvError::DimensionMismatch {
                what: "policy table",
                expected: format!("|S|·|A| = {n}·{m} = {} entries", n * m),
                found: format!("{} entries", pi.len()),
            });
        }
        if pi.iter().any(|p| !p.is_finite()) {
            return Err(EnvError::NonFinite { what: "policy table" });
        }
        for (s, row) in pi.chunks_exact(m).enumerate() {
            validate_distribution(row, "policy table", Some(s), None)?;
        }
        Ok(())
    }

    /// The uniform policy table `π(a|s) = 1/|A|`.
    pub fn uniform_policy(&self) -> Vec<f64> {
        vec![1.0 / self.n_actions() as f64; self.n_states() * self.n_actions()]
    }

    /// The table of the deterministic policy choosing `actions[s]` in state `s`.
    ///
    /// Errors: wrong length ([`EnvError::DimensionMismatch`]) or an action `≥ |A|`
    /// ([`EnvError::InvalidParameter`]).
    pub fn deterministic_policy(&self, actions: &[usize]) -> Result<Vec<f64>, EnvError> {
        let (n, m) = (self.n_states(), self.n_actions());
        if actions.len() != n {
            return Err(EnvError::DimensionMismatch {
                what: "actions",
                expected: format!("|S| = {n} entries"),
                found: format!("{} entries", actions.len()),
            });
        }
        let mut pi = vec![0.0; n * m];
        for (s, &a) in actions.iter().enumerate() {
            if a >= m {
                return Err(EnvError::InvalidParameter {
                    name: "actions",
                    reason: format!("action {a} of state {s} is out of range 0..{m}"),
                });
            }
            pi[s * m + a] = 1.0;
        }
        Ok(pi)
    }

    /// The one-step look-ahead of a value vector,
    /// `Q_v(s,a) = R(s,a) + γ Σ_s' P(s'|s,a) v(s')`, row-major `[s][a]`, with `v(s') = 0`
    /// at terminal states (as a learner that respects `terminated` bootstraps).
    ///
    /// Errors: `v` of the wrong length or non-finite.
    pub fn one_step_lookahead(&self, v: &[f64]) -> Result<Vec<f64>, EnvError> {
        let n = self.n_states();
        if v.len() != n {
            return Err(EnvError::DimensionMismatch {
                what: "value vector",
                expected: format!("|S| = {n} entries"),
                found: format!("{} entries", v.len()),
            });
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(EnvError::NonFinite { what: "value vector" });
        }
        let gamma = crate::Environment::discount(self);
        let q = self
            .transitions()
            .chunks_exact(n)
            .zip(self.rewards())
            .map(|(row, &r)| {
                let ev: f64 = (0..n).filter(|&s2| !self.is_terminal(s2)).map(|s2| row[s2] * v[s2]).sum();
                r + gamma * ev
            })
            .collect();
        Ok(q)
    }

    /// The expected TD(0) error of a value estimate `v`,
    /// `δ(s,a) = E[r + γ v(s') − v(s) | s, a] = Q_v(s,a) − v(s)`, row-major `[s][a]`
    /// (with `v(s') = 0` at terminal `s'`, and `δ = 0` in terminal states, which a learner
    /// never steps from).
    ///
    /// For `v = V^π` this is the advantage `A^π(s,a)` (Section 4: `E[δ | s,a] = A(s,a)`).
    /// The conditional expectation given `(s, a)` does not involve the policy.
    pub fn expected_td_error(&self, v: &[f64]) -> Result<Vec<f64>, EnvError> {
        let m = self.n_actions();
        let mut delta = self.one_step_lookahead(v)?;
        for (i, d) in delta.iter_mut().enumerate() {
            let s = i / m;
            *d = if self.is_terminal(s) { 0.0 } else { *d - v[s] };
        }
        Ok(delta)
    }

    /// Evaluates the policy table `pi` (`π(a|s)`, row-major `|S| × |A|`) exactly: `V` from
    /// `(I − γP_π)V = r_π` and `d^π` from the transposed system
    /// `(I − γP_π)ᵀ y = μ0`, `d^π = (1−γ) y`, both by the kernel's checked LU.
    ///
    /// Errors: a bad policy table (see [`validate_policy`](Self::validate_policy)); a kernel
    /// failure ([`EnvError::Linalg`]), which cannot happen for `γ < 1` short of extreme
    /// conditioning (`κ₁(I − γP_π) ≤ |S|(1 + γ|S|)/(1 − γ)`).
    pub fn evaluate(&self, pi: &[f64]) -> Result<DiscreteEvaluation, EnvError> {
        self.validate_policy(pi)?;
        let (n, m) = (self.n_states(), self.n_actions());
        let gamma = crate::Environment::discount(self);
        // I − γP_π and r_π.
        let mut lhs = Matrix::identity(n);
        let mut r_pi = vec![0.0; n];
        for s in 0..n {
            for a in 0..m {
                let p = pi[s * m + a];
                if p == 0.0 {
                    continue;
                }
                r_pi[s] += p * self.reward(s, a);
                for (s2, &t) in self.transition_row(s, a).iter().enumerate() {
                    lhs[(s, s2)] -= gamma * p * t;
                }
            }
        }
        let v = Lu::new(&lhs, SolveOptions::default())?.solve(&r_pi)?;
        let y = Lu::new(&lhs.transpose(), SolveOptions::default())?.solve(self.start())?;
        let state_distribution: Vec<f64> = y.iter().map(|&y| ((1.0 - gamma) * y).max(0.0)).collect();
        let q = self.one_step_lookahead(&v)?;
        let advantage = q.iter().enumerate().map(|(i, &q)| q - v[i / m]).collect();
        let j: f64 = self.start().iter().zip(&v).map(|(mu, v)| mu * v).sum();
        Ok(DiscreteEvaluation {
            n_states: n,
            n_actions: m,
            policy: pi.to_vec(),
            v,
            q,
            advantage,
            j,
            j_norm: (1.0 - gamma) * j,
            state_distribution,
        })
    }

    /// `d^π(s) π(a|s)`, row-major `[s][a]` (see
    /// [`DiscreteEvaluation::state_action_distribution`]).
    pub fn state_action_distribution(&self, pi: &[f64]) -> Result<Vec<f64>, EnvError> {
        self.evaluate(pi)?.state_action_distribution()
    }

    /// The optimal deterministic policy and its values by policy iteration, with
    /// [`DEFAULT_MAX_POLICY_ITERATIONS`]; see [`optimal_with`](Self::optimal_with).
    ///
    /// ```
    /// use nac_env::DiscreteMdp;
    /// let opt = DiscreteMdp::chain(5, 0.9).unwrap().optimal().unwrap();
    /// assert_eq!(opt.actions, vec![1; 5]); // always right
    /// assert!((opt.v[4] - 10.0).abs() < 1e-9); // 1/(1−γ)
    /// ```
    pub fn optimal(&self) -> Result<DiscreteOptimum, EnvError> {
        self.optimal_with(DEFAULT_MAX_POLICY_ITERATIONS)
    }

    /// Policy iteration with at most `max_iterations` policy evaluations.
    ///
    /// Starts from the policy greedy for the immediate reward; each iteration evaluates the
    /// policy exactly ([`evaluate`](Self::evaluate)) and switches a state's action only if
    /// another action's `Q` is larger by more than `1e-12 · max(1, max |Q|)` (so ties cannot
    /// cycle; the lowest-index best action wins). It stops when no action changes, then
    /// checks the Bellman optimality residual against [`OPTIMALITY_TOLERANCE`].
    ///
    /// Errors: [`EnvError::NoConvergence`] (`what = "policy iteration"`) when the budget runs
    /// out or the final residual is too large; kernel errors from the evaluations.
    pub fn optimal_with(&self, max_iterations: usize) -> Result<DiscreteOptimum, EnvError> {
        let (n, m) = (self.n_states(), self.n_actions());
        let mut actions: Vec<usize> = (0..n).map(|s| argmax(&self.rewards()[s * m..(s + 1) * m])).collect();
        let mut residual = f64::INFINITY;
        for iteration in 1..=max_iterations {
            let eval = self.evaluate(&self.deterministic_policy(&actions)?)?;
            let scale = eval.q.iter().fold(1.0f64, |acc, q| acc.max(q.abs()));
            let mut changed = false;
            residual = 0.0;
            for s in 0..n {
                let row = &eval.q[s * m..(s + 1) * m];
                let best = argmax(row);
                residual = f64::max(residual, (row[best] - eval.v[s]).abs());
                if row[best] > row[actions[s]] + 1e-12 * scale {
                    actions[s] = best;
                    changed = true;
                }
            }
            if !changed {
                if residual > OPTIMALITY_TOLERANCE * scale {
                    return Err(EnvError::NoConvergence {
                        what: "policy iteration",
                        iterations: iteration,
                        residual,
                    });
                }
                return Ok(DiscreteOptimum {
                    policy: eval.policy,
                    actions,
                    v: eval.v,
                    q: eval.q,
                    j: eval.j,
                    j_norm: eval.j_norm,
                    iterations: iteration,
                });
            }
        }
        Err(EnvError::NoConvergence { what: "policy iteration", iterations: max_iterations, residual })
    }
}

/// The index of the first maximum.
fn argmax(row: &[f64]) -> usize {
    let mut best = 0;
    for (i, &x) in row.iter().enumerate() {
        if x > row[best] {
            best = i;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Environment;
    use proptest::prelude::*;
    use rand::{Rng, RngExt};
    use rand_pcg::Pcg64;

    fn rng(seed: u128) -> Pcg64 {
        Pcg64::new(seed, 0x2545_f491_4f6c_dd1d)
    }

    fn random_policy<R: Rng + ?Sized>(n: usize, m: usize, rng: &mut R) -> Vec<f64> {
        let mut pi: Vec<f64> = (0..n * m).map(|_| rng.random::<f64>() + 1e-3).collect();
        for row in pi.chunks_exact_mut(m) {
            let s: f64 = row.iter().sum();
            row.iter_mut().for_each(|p| *p /= s);
        }
        pi
    }

    fn sample_row<R: Rng + ?Sized>(row: &[f64], rng: &mut R) -> usize {
        let v: f64 = rng.random();
        let mut acc = 0.0;
        for (i, &p) in row.iter().enumerate() {
            acc += p;
            if v < acc {
                return i;
            }
        }
        row.len() - 1
    }

    fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
        assert_eq!(a.len(), b.len());
        a.iter().zip(b).fold(0.0, |acc, (x, y)| acc.max((x - y).abs()))
    }

    /// Value iteration `v ← max_a Q_v`, an independent route to `V*`.
    fn value_iteration(mdp: &DiscreteMdp) -> Vec<f64> {
        let (n, m) = (mdp.n_states(), mdp.n_actions());
        let mut v = vec![0.0; n];
        for _ in 0..100_000 {
            let q = mdp.one_step_lookahead(&v).unwrap();
            let next: Vec<f64> =
                q.chunks_exact(m).map(|r| r.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b))).collect();
            let change = max_abs_diff(&next, &v);
            v = next;
            if change <= 1e-13 * (1.0 + v.iter().fold(0.0f64, |a, b| a.max(b.abs()))) {
                return v;
            }
        }
        panic!("value iteration did not converge");
    }

    /// Checks every exact identity of the evaluation of `pi`.
    fn check_identities(mdp: &DiscreteMdp, pi: &[f64]) {
        let (n, m) = (mdp.n_states(), mdp.n_actions());
        let g = mdp.discount();
        let e = mdp.evaluate(pi).unwrap();
        let scale = 1.0 + e.v.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        // Bellman equation V(s) = Σ_a π (R + γ Σ P V).
        for s in 0..n {
            let mut rhs = 0.0;
            for a in 0..m {
                let pv: f64 = (0..n).map(|s2| mdp.transition(s, a, s2) * e.v[s2]).sum();
                rhs += pi[s * m + a] * (mdp.reward(s, a) + g * pv);
            }
            assert!((e.v[s] - rhs).abs() <= 1e-10 * scale, "Bellman residual at s={s}: {}", e.v[s] - rhs);
        }
        // d^π sums to 1 and solves d = (1−γ)μ0 + γ d P_π.
        let d = &e.state_distribution;
        assert!((d.iter().sum::<f64>() - 1.0).abs() <= 1e-10, "Σ d = {}", d.iter().sum::<f64>());
        for s2 in 0..n {
            let mut rhs = (1.0 - g) * mdp.start()[s2];
            for s in 0..n {
                for a in 0..m {
                    rhs += g * d[s] * pi[s * m + a] * mdp.transition(s, a, s2);
                }
            }
            assert!((d[s2] - rhs).abs() <= 1e-10, "d fixed point at s={s2}");
        }
        // Eq. 2: J_norm = Σ d π R; and J = μ0ᵀV.
        e.validate().unwrap();
        let sad = e.state_action_distribution().unwrap();
        assert!((sad.iter().sum::<f64>() - 1.0).abs() <= 1e-10);
        let j_norm: f64 = sad.iter().zip(mdp.rewards()).map(|(w, r)| w * r).sum();
        assert!((e.j_norm - j_norm).abs() <= 1e-10 * scale, "{} vs {j_norm}", e.j_norm);
        assert!((e.j_norm - (1.0 - g) * e.j).abs() <= 1e-14 * scale);
        // Σ_a π(a|s) A(s,a) = 0, and A = Q − V.
        for s in 0..n {
            let mean: f64 = (0..m).map(|a| pi[s * m + a] * e.advantage[s * m + a]).sum();
            assert!(mean.abs() <= 1e-10 * scale, "E_π A at s={s}: {mean}");
            for a in 0..m {
                assert_eq!(e.advantage[s * m + a], e.q[s * m + a] - e.v[s]);
            }
        }
        // The expected TD error of V^π is the advantage.
        let td = mdp.expected_td_error(&e.v).unwrap();
        assert!(max_abs_diff(&td, &e.advantage) <= 1e-12 * scale);
    }

    fn garnet_strategy() -> impl Strategy<Value = (u64, usize, usize, usize, f64)> {
        (1usize..8, 1usize..4, 0.0f64..0.98, any::<u64>())
            .prop_flat_map(|(n, m, g, seed)| (Just(seed), Just(n), Just(m), 1..=n, Just(g)))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn oracle_identities_on_random_garnets((seed, n, m, b, g) in garnet_strategy()) {
            let mut r = rng(seed as u128);
            let mdp = DiscreteMdp::garnet(n, m, b, g, &mut r).unwrap();
            check_identities(&mdp, &random_policy(n, m, &mut r));
            check_identities(&mdp, &mdp.uniform_policy());
        }

        #[test]
        fn policy_iteration_is_optimal_on_random_garnets((seed, n, m, b, g) in garnet_strategy()) {
            let mut r = rng(seed as u128);
            let mdp = DiscreteMdp::garnet(n, m, b, g, &mut r).unwrap();
            let opt = mdp.optimal().unwrap();
            let scale = 1.0 + opt.v.iter().fold(0.0f64, |a, b| a.max(b.abs()));
            // Equals value iteration's fixed point.
            let vi = value_iteration(&mdp);
            prop_assert!(max_abs_diff(&vi, &opt.v) <= 1e-9 * scale, "{:?} vs {:?}", vi, opt.v);
            // Dominates random policies elementwise.
            for _ in 0..5 {
                let e = mdp.evaluate(&random_policy(n, m, &mut r)).unwrap();
                for s in 0..n {
                    prop_assert!(opt.v[s] >= e.v[s] - 1e-10 * scale, "s={}: {} < {}", s, opt.v[s], e.v[s]);
                }
            }
            // Deterministic, consistent, greedy.
            prop_assert_eq!(&mdp.deterministic_policy(&opt.actions).unwrap(), &opt.policy);
            for s in 0..n {
                let row = &opt.q[s * m..(s + 1) * m];
                prop_assert!(row.iter().all(|&q| q <= row[opt.actions[s]] + 1e-10 * scale));
            }
        }
    }

    #[test]
    fn two_state_optimum_is_switch_then_stay() {
        let g = 0.9;
        let opt = DiscreteMdp::two_state(g).unwrap().optimal().unwrap();
        assert_eq!(opt.actions, vec![1, 0]);
        assert!((opt.v[1] - 1.0 / (1.0 - g)).abs() < 1e-10);
        assert!((opt.v[0] - (-0.1 + g / (1.0 - g))).abs() < 1e-10);
        assert!((opt.j - opt.v[0]).abs() < 1e-12);
        // Myopic: staying in the bad state is optimal below γ = 1/11.
        let opt = DiscreteMdp::two_state(0.05).unwrap().optimal().unwrap();
        assert_eq!(opt.actions, vec![0, 0]);
    }

    #[test]
    fn chain_optimum_is_always_right() {
        let (n, g) = (5, 0.9);
        let mdp = DiscreteMdp::chain(n, g).unwrap();
        let opt = mdp.optimal().unwrap();
        assert_eq!(opt.actions, vec![1; n]);
        for s in 0..n {
            let want = g.powi((n - 1 - s) as i32) / (1.0 - g);
            assert!((opt.v[s] - want).abs() < 1e-10, "V*({s}) = {} vs {want}", opt.v[s]);
        }
        assert!(opt.iterations >= 2);
        // The budget is enforced: the reward-greedy start (all left) is not optimal.
        let e = mdp.optimal_with(1).unwrap_err();
        assert!(matches!(e, EnvError::NoConvergence { what: "policy iteration", iterations: 1, .. }), "{e}");
    }

    #[test]
    fn riverswim_optimum_depends_on_the_horizon() {
        let opt = DiscreteMdp::riverswim(0.95).unwrap().optimal().unwrap();
        assert_eq!(opt.actions, vec![1; 6]);
        let opt = DiscreteMdp::riverswim(0.5).unwrap().optimal().unwrap();
        assert_eq!(opt.actions[0], 0);
    }

    /// Discounted returns of `episodes` rollouts of `pi`, cut at a horizon where `γ^H` is
    /// negligible or at termination; returns (mean, standard error).
    fn monte_carlo_j(mdp: &DiscreteMdp, pi: &[f64], episodes: usize, seed: u128) -> (f64, f64) {
        let m = mdp.n_actions();
        let g = mdp.discount();
        let horizon = (1e-12f64.ln() / g.ln()).ceil() as usize;
        let mut r = rng(seed);
        let (mut x, mut x1, mut u) = ([0.0], [0.0], [0.0]);
        let (mut sum, mut sum2) = (0.0, 0.0);
        for _ in 0..episodes {
            mdp.reset(&mut r, &mut x);
            let (mut ret, mut disc) = (0.0, 1.0);
            for _ in 0..horizon {
                let s = x[0] as usize;
                u[0] = sample_row(&pi[s * m..(s + 1) * m], &mut r) as f64;
                let st = mdp.step(&x, &u, &mut r, &mut x1);
                ret += disc * st.reward;
                disc *= g;
                x = x1;
                if st.terminated {
                    break;
                }
            }
            sum += ret;
            sum2 += ret * ret;
        }
        let k = episodes as f64;
        let mean = sum / k;
        (mean, ((sum2 / k - mean * mean) / (k - 1.0)).sqrt())
    }

    #[test]
    fn monte_carlo_rollouts_agree_with_j() {
        let mut r = rng(21);
        let mdp = DiscreteMdp::garnet(5, 3, 3, 0.8, &mut r).unwrap();
        let pi = random_policy(5, 3, &mut r);
        let j = mdp.evaluate(&pi).unwrap().j;
        let (mean, se) = monte_carlo_j(&mdp, &pi, 4000, 22);
        assert!(se > 0.0 && se < 0.05 * j.abs());
        assert!((mean - j).abs() <= 4.0 * se, "MC {mean} ± {se} vs J = {j}");
    }

    #[test]
    fn monte_carlo_agrees_with_j_with_terminal_states() {
        // A GARNET whose state 0 is terminal (start mass moved off it).
        let mut r = rng(31);
        let g = DiscreteMdp::garnet(5, 2, 3, 0.9, &mut r).unwrap();
        let start = [0.0, 0.25, 0.25, 0.25, 0.25];
        let mdp = DiscreteMdp::new(5, 2, g.transitions(), g.rewards(), &start, 0.9)
            .unwrap()
            .with_terminal_states(&[0])
            .unwrap();
        let pi = random_policy(5, 2, &mut r);
        let e = mdp.evaluate(&pi).unwrap();
        assert!(e.v[0].abs() < 1e-12 && e.advantage[0].abs() < 1e-12 && e.advantage[1].abs() < 1e-12);
        // Termination must matter here, or the test could not tell.
        let e_free =
            DiscreteMdp::new(5, 2, g.transitions(), g.rewards(), &start, 0.9).unwrap().evaluate(&pi).unwrap();
        assert!((e.j - e_free.j).abs() > 0.1, "{} vs {}", e.j, e_free.j);
        check_identities(&mdp, &pi);
        let (mean, se) = monte_carlo_j(&mdp, &pi, 4000, 32);
        assert!((mean - e.j).abs() <= 4.0 * se, "MC {mean} ± {se} vs J = {}", e.j);
        // Expected TD error with a learner's bootstrap (0 after termination) is the advantage.
        let td = mdp.expected_td_error(&e.v).unwrap();
        assert!(max_abs_diff(&td, &e.advantage) < 1e-12);
    }

    #[test]
    fn expected_td_error_is_the_advantage_only_for_the_true_values() {
        let mut r = rng(41);
        let mdp = DiscreteMdp::garnet(6, 3, 4, 0.9, &mut r).unwrap();
        let pi = random_policy(6, 3, &mut r);
        let e = mdp.evaluate(&pi).unwrap();
        assert!(max_abs_diff(&mdp.expected_td_error(&e.v).unwrap(), &e.advantage) < 1e-12);
        let mut v = e.v.clone();
        v[2] += 0.5;
        assert!(max_abs_diff(&mdp.expected_td_error(&v).unwrap(), &e.advantage) > 0.1);
        // The definition, entry by entry, at one (s, a).
        let (s, a) = (4, 2);
        let pv: f64 = (0..6).map(|s2| mdp.transition(s, a, s2) * v[s2]).sum();
        let want = mdp.reward(s, a) + 0.9 * pv - v[s];
        assert!((mdp.expected_td_error(&v).unwrap()[s * 3 + a] - want).abs() < 1e-12);
    }

    #[test]
    fn known_values_of_a_deterministic_cycle() {
        // 0 → 1 → 0 …, R = [1, 0]: V(0) = 1/(1−γ²), V(1) = γ/(1−γ²); d = (1−γ)[1, γ]/(1−γ²).
        let g: f64 = 0.6;
        let mdp = DiscreteMdp::new(2, 1, &[0.0, 1.0, 1.0, 0.0], &[1.0, 0.0], &[1.0, 0.0], g).unwrap();
        let e = mdp.evaluate(&[1.0, 1.0]).unwrap();
        let k = 1.0 / (1.0 - g * g);
        assert!(max_abs_diff(&e.v, &[k, g * k]) < 1e-14);
        assert!(max_abs_diff(&e.state_distribution, &[(1.0 - g) * k, (1.0 - g) * g * k]) < 1e-14);
        assert!((e.j - k).abs() < 1e-14 && (e.j_norm - (1.0 - g) * k).abs() < 1e-14);
        assert_eq!(mdp.state_action_distribution(&[1.0, 1.0]).unwrap(), e.state_distribution);
    }

    #[test]
    fn bad_policy_tables_are_rejected() {
        let mdp = DiscreteMdp::two_state(0.9).unwrap();
        let e = mdp.evaluate(&[0.5, 0.5, 1.0]).unwrap_err();
        assert!(matches!(e, EnvError::DimensionMismatch { what: "policy table", .. }), "{e}");
        let e = mdp.evaluate(&[0.5, 0.5, f64::NAN, 1.0]).unwrap_err();
        assert_eq!(e, EnvError::NonFinite { what: "policy table" });
        let e = mdp.evaluate(&[0.5, 0.5, 1.2, -0.2]).unwrap_err();
        assert!(
            matches!(e, EnvError::NegativeProbability { what: "policy table", state: Some(1), entry: 1, .. }),
            "{e}"
        );
        let e = mdp.evaluate(&[0.5, 0.6, 0.0, 1.0]).unwrap_err();
        assert!(matches!(e, EnvError::RowSumNotOne { what: "policy table", state: Some(0), .. }), "{e}");
        assert!(mdp.evaluate(&[0.5, 0.5, 0.0, 1.0]).is_ok());
        let e = mdp.deterministic_policy(&[0, 2]).unwrap_err();
        assert!(matches!(e, EnvError::InvalidParameter { name: "actions", .. }), "{e}");
        let e = mdp.deterministic_policy(&[0]).unwrap_err();
        assert!(matches!(e, EnvError::DimensionMismatch { .. }), "{e}");
        let e = mdp.expected_td_error(&[0.0]).unwrap_err();
        assert!(matches!(e, EnvError::DimensionMismatch { what: "value vector", .. }), "{e}");
        let e = mdp.one_step_lookahead(&[0.0, f64::NAN]).unwrap_err();
        assert_eq!(e, EnvError::NonFinite { what: "value vector" });
    }

    #[test]
    fn edited_evaluations_are_refused_by_name() {
        let mdp = DiscreteMdp::two_state(0.9).unwrap();
        let good = mdp.evaluate(&mdp.uniform_policy()).unwrap();
        assert!(good.validate().is_ok());
        let mut e = good.clone();
        e.n_actions = 0; // would divide by zero
        assert!(matches!(e.state_action_distribution(), Err(EnvError::InvalidParameter { .. })));
        let mut e = good.clone();
        e.state_distribution.pop(); // would index out of bounds
        let err = e.state_action_distribution().unwrap_err();
        assert!(
            matches!(err, EnvError::DimensionMismatch { what: "evaluation state_distribution", .. }),
            "{err}"
        );
        let mut e = good.clone();
        e.n_states = usize::MAX;
        assert!(matches!(e.validate(), Err(EnvError::InvalidParameter { .. })));
        let mut e = good;
        e.advantage.push(0.0);
        assert!(matches!(
            e.validate(),
            Err(EnvError::DimensionMismatch { what: "evaluation advantage", .. })
        ));
    }
}
