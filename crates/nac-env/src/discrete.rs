//! Tabular MDPs: validated `P(s'|s,a)`, `R(s,a)`, `μ0`, `γ`; a seeded GARNET generator; a
//! few small named MDPs with known optima. The exact oracle is in `discrete_oracle.rs`.

use crate::{EnvError, Environment, Step};
use rand::{Rng, RngExt};

/// Tolerance on the row sums of every probability table (transitions, start distribution,
/// policy tables): `|Σ p − 1| ≤ 1e-9`.
pub const PROBABILITY_TOLERANCE: f64 = 1e-9;

/// A finite MDP with tabular transitions `P(s'|s,a)`, expected rewards `R(s,a)`, a start
/// distribution `μ0` and a discount `γ ∈ [0, 1)`.
///
/// * State: `x = [s]`, the state index as an `f64`; action: `u = [a]` (as
///   `nac_policy::GibbsTabular` expects). `state_dim() == action_dim() == 1`.
/// * Layout: transitions row-major `[s][a][s']` (`P[(s·|A| + a)·|S| + s']`), rewards
///   row-major `[s][a]`.
/// * The reward is deterministic given `(s, a)`: `step` reports `R(s, a)` whatever `s'` is.
/// * Sampling inverts a precomputed cumulative table by binary search: `O(log |S|)` per
///   step, no allocation.
///
/// **Terminal states** (optional, [`with_terminal_states`](Self::with_terminal_states)) are
/// absorbing with zero reward: marking `s` terminal replaces its rows by `P(s|s,a) = 1`,
/// `R(s,a) = 0`, so the accessors, the environment and the oracle see one model. A step
/// that *enters* a terminal state reports `terminated = true` (its reward `R(s,a)` is still
/// paid); `V(terminal) = 0`. Stepping *from* a terminal state (a caller error) stays there
/// with reward 0 and `terminated = true`. The start distribution may not put mass on a
/// terminal state.
///
/// ```
/// use nac_env::{DiscreteMdp, Environment};
/// // Two states, one action: 0 → 1 → 1 …, reward 1 in state 1.
/// let p = [0.0, 1.0, /* s=1 */ 0.0, 1.0];
/// let mdp = DiscreteMdp::new(2, 1, &p, &[0.0, 1.0], &[1.0, 0.0], 0.5).unwrap();
/// let mut rng = rand_pcg::Pcg64::new(1, 2);
/// let (mut x, mut x1) = ([0.0], [0.0]);
/// mdp.reset(&mut rng, &mut x);
/// assert_eq!(x[0], 0.0);
/// let step = mdp.step(&x, &[0.0], &mut rng, &mut x1);
/// assert_eq!((x1[0], step.reward), (1.0, 0.0));
/// // Exact values: V(1) = 1/(1−γ) = 2, J = V(0) = γ·2 = 1.
/// let eval = mdp.evaluate(&[1.0, 1.0]).unwrap();
/// assert!((eval.j - 1.0).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteMdp {
    n_states: usize,
    n_actions: usize,
    /// `P(s'|s,a)`, `[s][a][s']`.
    transitions: Vec<f64>,
    /// Cumulative sums of each transition row, with the entries from the row's last
    /// positive probability onward set to exactly 1.
    cumulative: Vec<f64>,
    /// `R(s,a)`, `[s][a]`.
    rewards: Vec<f64>,
    start: Vec<f64>,
    start_cumulative: Vec<f64>,
    gamma: f64,
    terminal: Vec<bool>,
}

impl DiscreteMdp {
    /// A validated MDP.
    ///
    /// * `transitions`: `|S|·|A|·|S|` entries, row-major `[s][a][s']`;
    /// * `rewards`: `|S|·|A|` entries `R(s,a)`, row-major;
    /// * `start`: `|S|` entries `μ0(s)`;
    /// * `gamma ∈ [0, 1)`.
    ///
    /// Every probability row must be nonnegative and sum to 1 within
    /// [`PROBABILITY_TOLERANCE`]; it is then divided by its sum, so rows sum to 1 to rounding.
    ///
    /// Errors: zero sizes or `γ ∉ [0,1)` ([`EnvError::InvalidParameter`]); wrong lengths
    /// ([`EnvError::DimensionMismatch`]); NaN/±inf ([`EnvError::NonFinite`]); a negative
    /// entry ([`EnvError::NegativeProbability`]) or a bad row sum
    /// ([`EnvError::RowSumNotOne`]), both naming the row `(s, a)`.
    pub fn new(
        n_states: usize,
        n_actions: usize,
        transitions: &[f64],
        rewards: &[f64],
        start: &[f64],
        gamma: f64,
    ) -> Result<Self, EnvError> {
        let (n_sa, n_sas) = checked_sizes(n_states, n_actions)?;
        if !gamma.is_finite() {
            return Err(EnvError::NonFinite { what: "gamma" });
        }
        if !(0.0..1.0).contains(&gamma) {
            return Err(EnvError::InvalidParameter {
                name: "gamma",
                reason: format!("{gamma} is not in [0, 1)"),
            });
        }
        check_len(
            "transitions",
            transitions,
            n_sas,
            &format!("|S|·|A|·|S| = {n_states}·{n_actions}·{n_states}"),
        )?;
        check_len("rewards", rewards, n_sa, &format!("|S|·|A| = {n_states}·{n_actions}"))?;
        check_len("start distribution", start, n_states, &format!("|S| = {n_states}"))?;
        for (what, v) in [("transitions", transitions), ("rewards", rewards), ("start distribution", start)] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(EnvError::NonFinite { what });
            }
        }
        let mut transitions = transitions.to_vec();
        for s in 0..n_states {
            for a in 0..n_actions {
                let row = &mut transitions[(s * n_actions + a) * n_states..][..n_states];
                validate_distribution(row, "transition row P(.|s,a)", Some(s), Some(a))?;
                normalize(row);
            }
        }
        let mut start = start.to_vec();
        validate_distribution(&start, "start distribution", None, None)?;
        normalize(&mut start);

        let mut cumulative = vec![0.0; n_sas];
        for (row, cum) in transitions.chunks_exact(n_states).zip(cumulative.chunks_exact_mut(n_states)) {
            cumulative_into(row, cum);
        }
        let mut start_cumulative = vec![0.0; n_states];
        cumulative_into(&start, &mut start_cumulative);
        Ok(Self {
            n_states,
            n_actions,
            transitions,
            cumulative,
            rewards: rewards.to_vec(),
            start,
            start_cumulative,
            gamma,
            terminal: vec![false; n_states],
        })
    }

    /// Marks `states` as terminal (absorbing, zero reward; see the type's documentation):
    /// their transition rows become self-loops and their rewards zero.
    ///
    /// Errors ([`EnvError::InvalidParameter`], `terminal_states`): an index `≥ |S|`, or a
    /// terminal state with positive start probability.
    pub fn with_terminal_states(mut self, states: &[usize]) -> Result<Self, EnvError> {
        let (n, m) = (self.n_states, self.n_actions);
        for &s in states {
            if s >= n {
                return Err(EnvError::InvalidParameter {
                    name: "terminal_states",
                    reason: format!("state {s} is out of range 0..{n}"),
                });
            }
            if self.start[s] > 0.0 {
                return Err(EnvError::InvalidParameter {
                    name: "terminal_states",
                    reason: format!(
                        "the start distribution puts mass {} on terminal state {s}",
                        self.start[s]
                    ),
                });
            }
        }
        for &s in states {
            self.terminal[s] = true;
            for a in 0..m {
                let off = (s * m + a) * n;
                let row = &mut self.transitions[off..off + n];
                row.fill(0.0);
                row[s] = 1.0;
                cumulative_into(&self.transitions[off..off + n], &mut self.cumulative[off..off + n]);
                self.rewards[s * m + a] = 0.0;
            }
        }
        Ok(self)
    }

    /// A random GARNET-style MDP (Archibald, McKinnon & Thomas 1995; the "Garnet" of
    /// Bhatnagar et al. 2009), deterministic given the RNG:
    ///
    /// * for each `(s, a)` (in the order `s = 0, a = 0, 1, …`), `branching` distinct successor
    ///   states drawn uniformly without replacement (a partial Fisher–Yates shuffle), with
    ///   probabilities from the broken-stick rule: `branching − 1` uniform cut points on
    ///   `[0, 1)`, sorted, and the gaps between them — a uniform draw from the simplex
    ///   (Dirichlet(1, …, 1)); the other successors have probability 0;
    /// * then rewards `R(s, a) ~ U[0, 1)` i.i.d., in the same order;
    /// * start distribution uniform over states; no terminal states.
    ///
    /// Errors: zero sizes, `branching ∉ [1, n_states]` or `γ ∉ [0,1)`
    /// ([`EnvError::InvalidParameter`]).
    ///
    /// ```
    /// use nac_env::DiscreteMdp;
    /// let mdp = DiscreteMdp::garnet(10, 3, 2, 0.9, &mut rand_pcg::Pcg64::new(7, 0)).unwrap();
    /// let again = DiscreteMdp::garnet(10, 3, 2, 0.9, &mut rand_pcg::Pcg64::new(7, 0)).unwrap();
    /// assert_eq!(mdp, again);
    /// assert!((0..10).all(|s2| mdp.transition(4, 1, s2) >= 0.0));
    /// ```
    pub fn garnet<R: Rng + ?Sized>(
        n_states: usize,
        n_actions: usize,
        branching: usize,
        gamma: f64,
        rng: &mut R,
    ) -> Result<Self, EnvError> {
        let (n_sa, n_sas) = checked_sizes(n_states, n_actions)?;
        if branching == 0 || branching > n_states {
            return Err(EnvError::InvalidParameter {
                name: "branching",
                reason: format!("{branching} is not in [1, n_states = {n_states}]"),
            });
        }
        let mut transitions = vec![0.0; n_sas];
        let mut perm: Vec<usize> = (0..n_states).collect();
        let mut cuts = vec![0.0; branching + 1];
        for row in transitions.chunks_exact_mut(n_states) {
            for i in 0..branching {
                let j = rng.random_range(i..n_states);
                perm.swap(i, j);
            }
            cuts[0] = 0.0;
            cuts[branching] = 1.0;
            for c in &mut cuts[1..branching] {
                *c = rng.random::<f64>();
            }
            cuts[1..branching].sort_by(f64::total_cmp);
            for i in 0..branching {
                row[perm[i]] = cuts[i + 1] - cuts[i];
            }
        }
        let rewards: Vec<f64> = (0..n_sa).map(|_| rng.random::<f64>()).collect();
        let start = vec![1.0 / n_states as f64; n_states];
        Self::new(n_states, n_actions, &transitions, &rewards, &start, gamma)
    }

    /// A 2-state, 2-action MDP with an obvious optimum.
    ///
    /// Action 0 ("stay") keeps the state, action 1 ("switch") moves to the other state, both
    /// deterministically. Rewards: `R(1, ·) = 1`, `R(0, ·) = 0`, and switching costs 0.1:
    /// `R = [[0, −0.1], [1, 0.9]]`. Start in state 0.
    ///
    /// Optimum for `γ > 1/11`: switch in state 0, stay in state 1; `V*(1) = 1/(1−γ)`,
    /// `V*(0) = −0.1 + γ/(1−γ)`. (For `γ < 1/11`, staying in 0 is optimal.)
    pub fn two_state(gamma: f64) -> Result<Self, EnvError> {
        let p = [
            1.0, 0.0, // s=0, stay
            0.0, 1.0, // s=0, switch
            0.0, 1.0, // s=1, stay
            1.0, 0.0, // s=1, switch
        ];
        Self::new(2, 2, &p, &[0.0, -0.1, 1.0, 0.9], &[1.0, 0.0], gamma)
    }

    /// A deterministic chain of `n_states ≥ 2` states with actions 0 = left, 1 = right
    /// (moves clamped at the ends), reward 1 for any action taken in the rightmost state
    /// `n − 1`, 0 elsewhere; start in state 0.
    ///
    /// Optimum for every `γ ∈ (0, 1)`: always right; `V*(s) = γ^(n−1−s)/(1−γ)`.
    pub fn chain(n_states: usize, gamma: f64) -> Result<Self, EnvError> {
        if n_states < 2 {
            return Err(EnvError::InvalidParameter {
                name: "n_states",
                reason: format!("a chain needs at least 2 states, got {n_states:?}"),
            });
        }
        let n = n_states;
        let mut p = vec![0.0; n * 2 * n];
        let mut r = vec![0.0; n * 2];
        for s in 0..n {
            p[(s * 2) * n + s.saturating_sub(1)] = 1.0;
            p[(s * 2 + 1) * n + (s + 1).min(n - 1)] = 1.0;
        }
        r[(n - 1) * 2] = 1.0;
        r[(n - 1) * 2 + 1] = 1.0;
        let mut start = vec![0.0; n];
        start[0] = 1.0;
        Self::new(n, 2, &p, &r, &start, gamma)
    }

    /// This project's 6-state RiverSwim, after Strehl & Littman (2008). Published variants
    /// differ in the current's probabilities; this one is defined by these numbers:
    ///
    /// * action 0 (left, with the current): deterministic move to `max(s − 1, 0)`;
    /// * action 1 (right, against the current): in state 0 stay 0.4 / right 0.6; in states
    ///   1–4 left 0.05 / stay 0.6 / right 0.35; in state 5 left 0.4 / stay 0.6;
    /// * rewards `R(0, left) = 0.005`, `R(5, right) = 1`, all others 0 (the classic
    ///   5 and 10 000, divided by 10 000);
    /// * start in state 0.
    ///
    /// Optimum: always right for far-sighted `γ` (e.g. 0.95); for myopic `γ` (e.g. 0.5) the
    /// small reward wins and the optimum goes left in state 0.
    pub fn riverswim(gamma: f64) -> Result<Self, EnvError> {
        const N: usize = 6;
        let mut p = vec![0.0; N * 2 * N];
        for s in 0..N {
            p[(s * 2) * N + s.saturating_sub(1)] = 1.0;
            let right = &mut p[(s * 2 + 1) * N..][..N];
            match s {
                0 => {
                    right[0] = 0.4;
                    right[1] = 0.6;
                }
                5 => {
                    right[4] = 0.4;
                    right[5] = 0.6;
                }
                _ => {
                    right[s - 1] = 0.05;
                    right[s] = 0.6;
                    right[s + 1] = 0.35;
                }
            }
        }
        let mut r = vec![0.0; N * 2];
        r[0] = 0.005;
        r[5 * 2 + 1] = 1.0;
        let mut start = vec![0.0; N];
        start[0] = 1.0;
        Self::new(N, 2, &p, &r, &start, gamma)
    }

    /// Number of states `|S|`.
    pub fn n_states(&self) -> usize {
        self.n_states
    }

    /// Number of actions `|A|`.
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }

    /// `P(s'|s,a)`. Panics if an index is out of range.
    pub fn transition(&self, s: usize, a: usize, s_next: usize) -> f64 {
        self.transition_row(s, a)[s_next]
    }

    /// The row `P(·|s,a)` (length `|S|`). Panics if an index is out of range.
    pub fn transition_row(&self, s: usize, a: usize) -> &[f64] {
        assert!(s < self.n_states && a < self.n_actions, "(s={s}, a={a}) is out of range");
        &self.transitions[(s * self.n_actions + a) * self.n_states..][..self.n_states]
    }

    /// The whole transition table, row-major `[s][a][s']`.
    pub fn transitions(&self) -> &[f64] {
        &self.transitions
    }

    /// The expected reward `R(s,a)`. Panics if an index is out of range.
    pub fn reward(&self, s: usize, a: usize) -> f64 {
        assert!(s < self.n_states && a < self.n_actions, "(s={s}, a={a}) is out of range");
        self.rewards[s * self.n_actions + a]
    }

    /// The reward table, row-major `[s][a]`.
    pub fn rewards(&self) -> &[f64] {
        &self.rewards
    }

    /// The start distribution `μ0`.
    pub fn start(&self) -> &[f64] {
        &self.start
    }

    /// Whether `s` is terminal (absorbing with zero reward). Panics if `s ≥ |S|`.
    pub fn is_terminal(&self, s: usize) -> bool {
        self.terminal[s]
    }
}

impl Environment for DiscreteMdp {
    fn state_dim(&self) -> usize {
        1
    }

    fn action_dim(&self) -> usize {
        1
    }

    fn discount(&self) -> f64 {
        self.gamma
    }

    fn reset<R: Rng + ?Sized>(&self, rng: &mut R, x: &mut [f64]) {
        debug_assert_eq!(x.len(), 1, "reset: the state buffer has length 1");
        x[0] = sample_cumulative(&self.start_cumulative, rng) as f64;
    }

    /// Steps from state `x[0]` with action `u[0]`.
    ///
    /// **Panics** (in every build, with a message naming the value and the range) if `x[0]`
    /// is not a whole number in `0..|S|` or `u[0]` not one in `0..|A|` (NaN, negative,
    /// fractional or too large): the trait's `step` returns no `Result`, and reading the
    /// row of another `(s, a)` instead would be a silent wrong answer. The learners of
    /// `nac-algo` compare [`discrete_sizes`](Environment::discrete_sizes) with their policy's
    /// at construction and check every index they read, so they never reach this panic.
    fn step<R: Rng + ?Sized>(&self, x: &[f64], u: &[f64], rng: &mut R, x_next: &mut [f64]) -> Step {
        debug_assert!(x.len() == 1 && u.len() == 1 && x_next.len() == 1, "step: buffers have length 1");
        let s = index_of("state", x[0], self.n_states);
        let a = index_of("action", u[0], self.n_actions);
        // A terminal state's row is a self-loop with zero reward: stepping from it (a caller
        // error) stays there, pays 0 and reports `terminated` again, with no special case.
        let off = (s * self.n_actions + a) * self.n_states;
        let s_next = sample_cumulative(&self.cumulative[off..off + self.n_states], rng);
        x_next[0] = s_next as f64;
        Step {
            reward: self.rewards[s * self.n_actions + a],
            terminated: self.terminal[s_next],
            truncated: false,
        }
    }

    fn discrete_sizes(&self) -> Option<(usize, usize)> {
        Some((self.n_states, self.n_actions))
    }
}

/// Reads a discrete index stored as an `f64` (`x[0]` or `u[0]`); panics with a clear message
/// unless it is a whole number in `0..n` (see [`DiscreteMdp`]'s `step`).
#[inline]
fn index_of(what: &str, v: f64, n: usize) -> usize {
    // `v < n as f64` is false for NaN; `n as f64` rounds only for n > 2^53, where every
    // f64 at or above 2^53 is a whole number that `as usize` keeps exactly.
    assert!(
        v >= 0.0 && v.fract() == 0.0 && v < n as f64,
        "DiscreteMdp::step: {what} index {v} is not a whole number in 0..{n} (the policy or the \
         state does not fit this MDP)"
    );
    v as usize
}

/// Draws an index from a cumulative table whose entries from the last positive probability
/// onward are exactly 1: the first entry `> v` for `v ~ U[0, 1)` has positive probability.
#[inline]
fn sample_cumulative<R: Rng + ?Sized>(cum: &[f64], rng: &mut R) -> usize {
    let v: f64 = rng.random();
    let i = cum.partition_point(|&c| c <= v);
    debug_assert!(i < cum.len());
    i.min(cum.len() - 1)
}

/// `(|S|·|A|, |S|·|A|·|S|)`, or an error for zero or overflowing sizes.
pub(crate) fn checked_sizes(n_states: usize, n_actions: usize) -> Result<(usize, usize), EnvError> {
    if n_states == 0 {
        return Err(EnvError::InvalidParameter { name: "n_states", reason: "must be at least 1".into() });
    }
    if n_actions == 0 {
        return Err(EnvError::InvalidParameter { name: "n_actions", reason: "must be at least 1".into() });
    }
    n_states.checked_mul(n_actions).and_then(|n_sa| Some((n_sa, n_sa.checked_mul(n_states)?))).ok_or_else(
        || EnvError::InvalidParameter { name: "n_states", reason: "|S|·|A|·|S| overflows usize".into() },
    )
}

pub(crate) fn check_len(
    what: &'static str,
    v: &[f64],
    expected: usize,
    formula: &str,
) -> Result<(), EnvError> {
    if v.len() != expected {
        return Err(EnvError::DimensionMismatch {
            what,
            expected: format!("{formula} = {expected} entries"),
            found: format!("{} entries", v.len()),
        });
    }
    Ok(())
}

/// Checks that a finite row is nonnegative and sums to 1 within [`PROBABILITY_TOLERANCE`].
pub(crate) fn validate_distribution(
    row: &[f64],
    what: &'static str,
    state: Option<usize>,
    action: Option<usize>,
) -> Result<(), EnvError> {
    if let Some((entry, &value)) = row.iter().enumerate().find(|(_, p)| **p < 0.0) {
        return Err(EnvError::NegativeProbability { what, state, action, entry, value });
    }
    let sum: f64 = row.iter().sum();
    if (sum - 1.0).abs() > PROBABILITY_TOLERANCE {
        return Err(EnvError::RowSumNotOne { what, state, action, sum });
    }
    Ok(())
}

fn normalize(row: &mut [f64]) {
    let sum: f64 = row.iter().sum();
    row.iter_mut().for_each(|p| *p /= sum);
}

/// Running sums of `row`, with every entry from the last positive probability onward set to
/// exactly 1, so that inverting it with `v < 1` never runs past the row or lands on a
/// zero-probability entry.
fn cumulative_into(row: &[f64], cum: &mut [f64]) {
    let mut acc = 0.0;
    for (c, &p) in cum.iter_mut().zip(row) {
        acc += p;
        *c = acc;
    }
    let last = row.iter().rposition(|&p| p > 0.0).unwrap_or(row.len() - 1);
    cum[last..].fill(1.0);
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_pcg::Pcg64;

    fn rng(seed: u128) -> Pcg64 {
        Pcg64::new(seed, 0x9e37_79b9_7f4a_7c15)
    }

    #[test]
    fn validation_errors_are_typed() {
        let p = [0.5, 0.5, 0.0, 1.0];
        let ok = DiscreteMdp::new(2, 1, &p, &[0.0, 1.0], &[1.0, 0.0], 0.9);
        assert!(ok.is_ok());
        // Row (s=1, a=0) sums to 0.9.
        let e = DiscreteMdp::new(2, 1, &[0.5, 0.5, 0.0, 0.9], &[0.0, 1.0], &[1.0, 0.0], 0.9).unwrap_err();
        assert!(matches!(e, EnvError::RowSumNotOne { state: Some(1), action: Some(0), .. }), "{e}");
        assert!(e.to_string().contains("(s=1, a=0)"), "{e}");
        // A negative entry, in row (s=0, a=1) of a 2x2 MDP.
        let p2 = [1.0, 0.0, 1.5, -0.5, 0.0, 1.0, 0.0, 1.0];
        let e = DiscreteMdp::new(2, 2, &p2, &[0.0; 4], &[1.0, 0.0], 0.9).unwrap_err();
        assert!(
            matches!(e, EnvError::NegativeProbability { state: Some(0), action: Some(1), entry: 1, .. }),
            "{e}"
        );
        // NaN in each input.
        let e =
            DiscreteMdp::new(2, 1, &[f64::NAN, 1.0, 0.0, 1.0], &[0.0, 1.0], &[1.0, 0.0], 0.9).unwrap_err();
        assert_eq!(e, EnvError::NonFinite { what: "transitions" });
        let e = DiscreteMdp::new(2, 1, &p, &[0.0, f64::INFINITY], &[1.0, 0.0], 0.9).unwrap_err();
        assert_eq!(e, EnvError::NonFinite { what: "rewards" });
        let e = DiscreteMdp::new(2, 1, &p, &[0.0, 1.0], &[f64::NAN, 0.0], 0.9).unwrap_err();
        assert_eq!(e, EnvError::NonFinite { what: "start distribution" });
        // Start distribution: sum and sign.
        let e = DiscreteMdp::new(2, 1, &p, &[0.0, 1.0], &[0.5, 0.4], 0.9).unwrap_err();
        assert!(matches!(e, EnvError::RowSumNotOne { what: "start distribution", state: None, .. }), "{e}");
        let e = DiscreteMdp::new(2, 1, &p, &[0.0, 1.0], &[1.5, -0.5], 0.9).unwrap_err();
        assert!(
            matches!(e, EnvError::NegativeProbability { what: "start distribution", entry: 1, .. }),
            "{e}"
        );
        // Shapes.
        for (t, r, m) in [(&p[..3], &[0.0, 1.0][..], &[1.0, 0.0][..]), (&p[..], &[0.0][..], &[1.0, 0.0][..])]
        {
            let e = DiscreteMdp::new(2, 1, t, r, m, 0.9).unwrap_err();
            assert!(matches!(e, EnvError::DimensionMismatch { .. }), "{e}");
        }
        let e = DiscreteMdp::new(2, 1, &p, &[0.0, 1.0], &[1.0], 0.9).unwrap_err();
        assert!(matches!(e, EnvError::DimensionMismatch { what: "start distribution", .. }), "{e}");
        for (s, a) in [(0, 1), (1, 0)] {
            let e = DiscreteMdp::new(s, a, &[], &[], &[], 0.9).unwrap_err();
            assert!(matches!(e, EnvError::InvalidParameter { .. }), "{e}");
        }
        // Discount.
        for g in [1.0, -0.1, 1.5] {
            let e = DiscreteMdp::new(2, 1, &p, &[0.0, 1.0], &[1.0, 0.0], g).unwrap_err();
            assert!(matches!(e, EnvError::InvalidParameter { name: "gamma", .. }), "{g}: {e}");
        }
        let e = DiscreteMdp::new(2, 1, &p, &[0.0, 1.0], &[1.0, 0.0], f64::NAN).unwrap_err();
        assert_eq!(e, EnvError::NonFinite { what: "gamma" });
        assert!(DiscreteMdp::new(2, 1, &p, &[0.0, 1.0], &[1.0, 0.0], 0.0).is_ok());
        // Within tolerance: accepted and normalized exactly.
        let m = DiscreteMdp::new(2, 1, &[0.5 + 4e-10, 0.5, 0.0, 1.0], &[0.0, 1.0], &[1.0, 0.0], 0.9).unwrap();
        assert!((m.transition_row(0, 0).iter().sum::<f64>() - 1.0).abs() < 1e-15);
        let e = DiscreteMdp::new(2, 1, &[0.5 + 2e-9, 0.5, 0.0, 1.0], &[0.0, 1.0], &[1.0, 0.0], 0.9);
        assert!(matches!(e, Err(EnvError::RowSumNotOne { .. })));
    }

    #[test]
    fn terminal_state_validation_and_rows() {
        let mdp = DiscreteMdp::chain(4, 0.9).unwrap();
        let e = mdp.clone().with_terminal_states(&[4]).unwrap_err();
        assert!(matches!(e, EnvError::InvalidParameter { name: "terminal_states", .. }), "{e}");
        let e = mdp.clone().with_terminal_states(&[0]).unwrap_err();
        assert!(e.to_string().contains("terminal state 0"), "{e}");
        let t = mdp.with_terminal_states(&[3]).unwrap();
        assert!(t.is_terminal(3) && !t.is_terminal(2));
        for a in 0..2 {
            assert_eq!(t.transition_row(3, a), &[0.0, 0.0, 0.0, 1.0]);
            assert_eq!(t.reward(3, a), 0.0);
        }
        // Entering the terminal state reports termination and pays R(2, right) = 0.
        let mut r = rng(3);
        let mut x1 = [0.0];
        let st = t.step(&[2.0], &[1.0], &mut r, &mut x1);
        assert_eq!((x1[0], st.terminated, st.truncated), (3.0, true, false));
        let st = t.step(&[3.0], &[0.0], &mut r, &mut x1);
        assert_eq!((x1[0], st.reward, st.terminated), (3.0, 0.0, true));
        let st = t.step(&[1.0], &[1.0], &mut r, &mut x1);
        assert_eq!((x1[0], st.terminated), (2.0, false));
    }

    #[test]
    fn step_and_reset_sample_the_tables() {
        // Empirical frequencies of s' ~ P(·|s,a) and s0 ~ μ0 within 4 standard errors.
        let mdp = DiscreteMdp::garnet(6, 2, 4, 0.9, &mut rng(11)).unwrap();
        let mut r = rng(12);
        let n = 20_000;
        let mut x = [0.0];
        let mut x1 = [0.0];
        for (s, a) in [(0, 0), (3, 1), (5, 0)] {
            let mut counts = [0usize; 6];
            for _ in 0..n {
                let st = mdp.step(&[s as f64], &[a as f64], &mut r, &mut x1);
                assert_eq!(st.reward, mdp.reward(s, a));
                assert!(!st.terminated && !st.truncated);
                counts[x1[0] as usize] += 1;
            }
            for s2 in 0..6 {
                let p = mdp.transition(s, a, s2);
                let f = counts[s2] as f64 / n as f64;
                if p == 0.0 {
                    assert_eq!(counts[s2], 0, "zero-probability successor drawn");
                }
                let se = (p * (1.0 - p) / n as f64).sqrt().max(1e-12);
                assert!((f - p).abs() <= 4.0 * se, "(s={s}, a={a}, s'={s2}): {f} vs {p}");
            }
        }
        let start = DiscreteMdp::new(
            3,
            1,
            &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            &[0.0; 3],
            &[0.2, 0.0, 0.8],
            0.5,
        )
        .unwrap();
        let mut counts = [0usize; 3];
        for _ in 0..n {
            start.reset(&mut r, &mut x);
            counts[x[0] as usize] += 1;
        }
        assert_eq!(counts[1], 0);
        let se = (0.2f64 * 0.8 / n as f64).sqrt();
        assert!((counts[0] as f64 / n as f64 - 0.2).abs() <= 4.0 * se, "{counts:?}");
    }

    #[test]
    fn invalid_indices_panic_by_name_in_every_build() {
        let mdp = DiscreteMdp::two_state(0.9).unwrap();
        assert_eq!(mdp.discrete_sizes(), Some((2, 2)));
        // An action index |A| would otherwise read row (s + 1, 0); NaN, negative and
        // fractional indices would otherwise become 0.
        for (x, u) in [(0.0, 2.0), (0.0, f64::NAN), (0.0, -1.0), (0.0, 0.5), (2.0, 0.0), (f64::NAN, 0.0)] {
            let result = std::panic::catch_unwind(|| {
                let mut x1 = [0.0];
                mdp.step(&[x], &[u], &mut rng(1), &mut x1)
            });
            let message = match result {
                Ok(step) => panic!("(x={x}, u={u}) was accepted: {step:?}"),
                Err(e) => e.downcast_ref::<String>().cloned().unwrap_or_default(),
            };
            assert!(message.contains("is not a whole number in 0..2"), "(x={x}, u={u}): {message}");
        }
    }

    #[test]
    fn sampling_skips_trailing_and_leading_zeros() {
        // Rows whose mass sits at one end: the cumulative table must never select a zero.
        let p = [0.0, 0.0, 1.0, /* */ 1.0, 0.0, 0.0, /* */ 0.0, 1.0, 0.0];
        let mdp = DiscreteMdp::new(3, 1, &p, &[0.0; 3], &[0.0, 0.0, 1.0], 0.5).unwrap();
        let mut r = rng(5);
        let mut x1 = [0.0];
        for _ in 0..2000 {
            for (s, want) in [(0, 2.0), (1, 0.0), (2, 1.0)] {
                mdp.step(&[s as f64], &[0.0], &mut r, &mut x1);
                assert_eq!(x1[0], want);
            }
        }
    }

    #[test]
    fn garnet_structure_and_determinism() {
        let a = DiscreteMdp::garnet(8, 3, 3, 0.95, &mut rng(1)).unwrap();
        let b = DiscreteMdp::garnet(8, 3, 3, 0.95, &mut rng(1)).unwrap();
        let c = DiscreteMdp::garnet(8, 3, 3, 0.95, &mut rng(2)).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        for s in 0..8 {
            for u in 0..3 {
                let row = a.transition_row(s, u);
                assert_eq!(row.iter().filter(|&&p| p > 0.0).count(), 3, "row (s={s}, a={u})");
                assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12);
                assert!((0.0..1.0).contains(&a.reward(s, u)));
            }
        }
        assert!(a.start().iter().all(|&p| (p - 0.125).abs() < 1e-15));
        assert_eq!(a.discount(), 0.95);
        for (n, b) in [(4, 0), (4, 5)] {
            let e = DiscreteMdp::garnet(n, 2, b, 0.9, &mut rng(1)).unwrap_err();
            assert!(matches!(e, EnvError::InvalidParameter { name: "branching", .. }), "{e}");
        }
        let e = DiscreteMdp::garnet(0, 2, 1, 0.9, &mut rng(1)).unwrap_err();
        assert!(matches!(e, EnvError::InvalidParameter { name: "n_states", .. }), "{e}");
        // branching = 1: deterministic transitions.
        let d = DiscreteMdp::garnet(5, 2, 1, 0.9, &mut rng(4)).unwrap();
        assert!(d.transitions().iter().all(|&p| p == 0.0 || p == 1.0));
    }

    #[test]
    fn named_mdps_have_the_documented_tables() {
        let t = DiscreteMdp::two_state(0.9).unwrap();
        assert_eq!((t.n_states(), t.n_actions()), (2, 2));
        assert_eq!(t.transition(0, 1, 1), 1.0);
        assert_eq!(t.transition(1, 0, 1), 1.0);
        assert_eq!(t.reward(0, 1), -0.1);
        let c = DiscreteMdp::chain(5, 0.9).unwrap();
        assert_eq!(c.transition(0, 0, 0), 1.0);
        assert_eq!(c.transition(4, 1, 4), 1.0);
        assert_eq!(c.transition(2, 0, 1), 1.0);
        assert!(DiscreteMdp::chain(1, 0.9).is_err());
        let r = DiscreteMdp::riverswim(0.95).unwrap();
        assert_eq!(r.transition(3, 1, 4), 0.35);
        assert_eq!(r.transition(3, 0, 2), 1.0);
        assert_eq!((r.reward(0, 0), r.reward(5, 1)), (0.005, 1.0));
        assert_eq!(r.start(), &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    }
}
