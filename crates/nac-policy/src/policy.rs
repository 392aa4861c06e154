//! The [`Policy`] trait: a stochastic policy `π_θ(u|x)` with its score and point Fisher.

use crate::PolicyError;

/// A differentiable stochastic policy `π_θ(u|x)` with a flat parameter vector θ.
///
/// States and actions are `f64` slices; discrete policies read the state index from `x[0]`
/// and write the action index to `u[0]` (as an `f64` holding a whole number), so every
/// algorithm runs on one buffer type.
///
/// The four hot-path methods ([`sample`](Policy::sample), [`log_prob`](Policy::log_prob),
/// [`score`](Policy::score), [`all_action_fisher`](Policy::all_action_fisher)) never allocate
/// and never return errors. They assume `x.len() == state_dim()`, `u.len() == action_dim()`
/// and output buffers of the documented length (checked by `debug_assert!` only: the
/// algorithms validate dimension agreement once, at construction). All validation of
/// parameters happens in constructors and [`set_params`](Policy::set_params).
pub trait Policy {
    /// Dimension of the state vector `x`.
    fn state_dim(&self) -> usize;

    /// Dimension of the action vector `u`.
    fn action_dim(&self) -> usize;

    /// Number of parameters, `dim θ`.
    fn num_params(&self) -> usize;

    /// The current parameter vector θ (length [`num_params`](Policy::num_params)).
    fn params(&self) -> &[f64];

    /// Replaces θ.
    ///
    /// Validates the length, finiteness and any bounds of the parameterization and returns a
    /// typed error otherwise; on error the policy is left unchanged.
    fn set_params(&mut self, theta: &[f64]) -> Result<(), PolicyError>;

    /// Draws `u ~ π_θ(·|x)` into `u` (length [`action_dim`](Policy::action_dim)).
    fn sample<R: rand::Rng + ?Sized>(&self, x: &[f64], rng: &mut R, u: &mut [f64]);

    /// `log π_θ(u|x)` (a density for continuous actions, a probability for discrete ones).
    fn log_prob(&self, x: &[f64], u: &[f64]) -> f64;

    /// The score `ψ(x, u) = ∇_θ log π_θ(u|x)`, written into `psi` (length
    /// [`num_params`](Policy::num_params)).
    ///
    /// These are the compatible features of the paper's Eq. 5; they have mean zero under the
    /// policy, `∫ π(u|x) ψ(x,u) du = 0` (Eq. 8).
    fn score(&self, x: &[f64], u: &[f64], psi: &mut [f64]);

    /// Number of *advantage residual features* `χ(x, u)` the policy offers a critic (default
    /// 0): functions with mean zero under `π(·|x)` and uncorrelated with the score `ψ` at
    /// every state, spanning the part of the advantage the compatible features cannot
    /// represent. A critic that fits `A ≈ ψᵀw + χᵀc` keeps the same `w` in the population
    /// (the blocks are orthogonal under `π`) but no longer sees that part as noise.
    fn num_advantage_residuals(&self) -> usize {
        0
    }

    /// Writes `χ(x, u)` into `out` (length
    /// [`num_advantage_residuals`](Policy::num_advantage_residuals)). Never allocates.
    fn advantage_residuals(&self, _x: &[f64], _u: &[f64], _out: &mut [f64]) {}

    /// The gain `K` (`action_dim × state_dim`, row-major) of a policy whose mean action is
    /// linear in the state, `E[u|x] = Kx` ([`LinearGaussian`](crate::LinearGaussian));
    /// `None` (the default) for every other policy. An environment with a linear oracle
    /// judges the closed loop's stability from it (`Environment::gain_radius` in `nac-env`).
    fn linear_gain(&self) -> Option<&[f64]> {
        None
    }

    /// The point (all-action) Fisher matrix `F(θ, x) = E_{u~π(·|x)}[ψψᵀ] = −E[∇²_θ log π]`
    /// in closed form, row-major `num_params × num_params`, written into `out`.
    ///
    /// Averaging it over `d^π` gives the all-action matrix `F(θ)` of Eq. 6, which Endnote 1
    /// shows equals the Fisher information of the trajectory distribution.
    fn all_action_fisher(&self, x: &[f64], out: &mut [f64]);

    /// Projects a candidate parameter vector (e.g. `θ + αw` after an actor step) into the
    /// admissible set used by this policy, e.g. clamps a bounded-σ `η` to `[−η_max, η_max]`.
    ///
    /// Returns `true` if anything was changed. Non-finite entries are left alone (they are an
    /// error for [`set_params`](Policy::set_params), not something to project). The default
    /// is a no-op that returns `false`.
    fn project_params(&self, _theta: &mut [f64]) -> bool {
        false
    }

    /// For a policy over discrete actions (the index in `u[0]`): `Some((states, actions))`,
    /// `states` the number of state indices its table covers if it has one (`None` for
    /// a policy over features of a general state), `actions` its number of actions. `None`
    /// (the default) for a policy over continuous actions.
    ///
    /// Learners compare it at construction with the environment's sizes
    /// (`nac_env::Environment::discrete_sizes`) and with their own tables, so a misfit is a typed error instead of a wrong transition or an
    /// out-of-bounds panic on the hot path.
    fn discrete_sizes(&self) -> Option<(Option<usize>, usize)> {
        None
    }
}

/// Reads a discrete index stored as an `f64` (state `x[0]` or action `u[0]`).
#[inline]
pub(crate) fn index_of(v: f64, n: usize) -> usize {
    debug_assert!(
        v >= 0.0 && v.fract() == 0.0 && (v as usize) < n,
        "index {v} is not a whole number in 0..{n}"
    );
    v as usize
}
