//! The environment interface.

use rand::Rng;

/// What one transition reports besides the next state.
///
/// `terminated` and `truncated` are separate facts: a termination ends the task (no reward
/// follows, the value of the next state is zero), a truncation only ends the current
/// rollout (the next state still has its value, and learners bootstrap from it). The
/// cart-pole's reset when it leaves the admissible region is a truncation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// The reward `r(x, u)` of the transition.
    pub reward: f64,
    /// The task ended: the next state is absorbing with value zero.
    pub terminated: bool,
    /// The rollout was cut (e.g. the state left the admissible region); the next state is
    /// real and keeps its value, but the caller should reset.
    pub truncated: bool,
}

/// A discrete-time environment stepping a state held by the caller.
///
/// Environments are immutable: `reset` and `step` write into caller-owned buffers, so
/// rollouts allocate nothing per step and independent trials can share one environment
/// across threads. Every random draw uses the RNG passed in.
///
/// Continuous environments use `x ∈ ℝⁿ`, `u ∈ ℝᵐ`. Discrete environments use
/// `state_dim() == action_dim() == 1` and carry the state and action index as an `f64`
/// in `x[0]` and `u[0]`.
///
/// Buffer lengths must equal `state_dim()` and `action_dim()`; algorithms check this once
/// at construction, and implementations may `debug_assert!` it.
pub trait Environment {
    /// Dimension of the state buffer.
    fn state_dim(&self) -> usize;
    /// Dimension of the action buffer.
    fn action_dim(&self) -> usize;
    /// The discount factor `γ` of the task's objective: `γ ∈ [0, 1)` for a continuing task.
    ///
    /// Two kinds of episodic task report a value outside that range on purpose: a
    /// finite-horizon task that always terminates (the arm's `ReachingTask`, `γ = 1`: the
    /// objective is the undiscounted sum; roll it out with a fixed horizon, never a geometric
    /// one) and a one-step task (`BlackBox`, `γ = 0`: nothing is ever discounted). Learners
    /// that need `γ < 1` refuse the others by name: LSTD-Q (and so NAC), Bradtke's
    /// Q-learning, and the `1 − γ`-normalized step of `PolicyGradientAscent`.
    fn discount(&self) -> f64;
    /// Draws a start state `x₀ ~ p(x₀)` into `x`.
    fn reset<R: Rng + ?Sized>(&self, rng: &mut R, x: &mut [f64]);
    /// Draws `x' ~ p(·|x, u)` into `x_next` and reports the reward and the end flags.
    fn step<R: Rng + ?Sized>(&self, x: &[f64], u: &[f64], rng: &mut R, x_next: &mut [f64]) -> Step;

    /// `Some((|S|, |A|))` for an environment over discrete state and action indices (carried
    /// in `x[0]` and `u[0]`), `None` (the default) for a continuous one.
    ///
    /// Learners compare it at construction with the sizes a policy or table reports, so that
    /// a policy with more actions (or a table with fewer states) than the environment is a
    /// typed error instead of a wrong transition or a panic. Wrappers forward it.
    fn discrete_sizes(&self) -> Option<(usize, usize)> {
        None
    }

    /// The discounted spectral radius `√γ·ρ(A + BK)` of the closed loop under the linear
    /// gain `K` (`m × n`, row-major, `u = Kx + noise`), for an environment with an exact
    /// linear oracle (the LQR and the linear cart-pole); `None` (the default) otherwise, or
    /// when `gain` has the wrong length or the radius cannot be computed.
    ///
    /// Below 1 the gain is in the discounted-stable set, where the oracle's `J` is finite;
    /// at or above 1 the policy is unstable, whatever a truncating safety region shows. The
    /// executor of `nac-algo` reads it at the end of every run.
    /// Wrappers forward it.
    fn gain_radius(&self, _gain: &[f64]) -> Option<f64> {
        None
    }

    /// The typical size of a state, `sqrt(E|x₀|² / n)` under the start distribution, where
    /// the environment knows it (`None`, the default, otherwise). The default scale of a
    /// quadratic value basis (`nac_algo::default_quadratic_basis`): features of `x / scale`
    /// are of order one, which keeps a critic's matrix well conditioned. Wrappers forward it.
    fn state_scale(&self) -> Option<f64> {
        None
    }
}
