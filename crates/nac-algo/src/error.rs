//! The algorithms' error type.

use nac_env::{EnvError, Environment};
use nac_linalg::LinalgError;
use nac_policy::{Policy, PolicyError};

/// Everything that can stop an algorithm, by name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum AlgoError {
    /// A hyperparameter is outside its admissible range (checked once, at construction).
    #[error("invalid hyperparameter {name}: {reason}")]
    InvalidHyperparameter {
        /// The hyperparameter's name.
        name: &'static str,
        /// Why it is invalid.
        reason: String,
    },
    /// The environment, policy and basis do not fit together.
    #[error("dimension mismatch: {what}: expected {expected}, found {found}")]
    DimensionMismatch {
        /// What does not fit.
        what: &'static str,
        /// The expected dimension.
        expected: usize,
        /// The dimension found.
        found: usize,
    },
    /// A quantity became NaN or infinite (a state that blew up, a user environment
    /// returning NaN, a diverging critic).
    #[error("non-finite value in {what}")]
    NonFinite {
        /// Which quantity.
        what: &'static str,
    },
    /// An environment handed a learner a NaN or infinite observation or reward.
    #[error(
        "non-finite {what} from the environment at iteration {iteration}, step {step} \
         (environment copy {env}, component {index})"
    )]
    NonFiniteInput {
        /// `"observation"` or `"reward"`.
        what: &'static str,
        /// Updates made before this batch.
        iteration: usize,
        /// Environment steps before this one, over the learner's life.
        step: usize,
        /// The environment copy (index in the vector environment).
        env: usize,
        /// The component of the observation (0 for a reward).
        index: usize,
    },
    /// The learner left the region where its objective is finite (e.g. an unstable gain).
    #[error("diverged: {reason}")]
    Diverged {
        /// What was observed.
        reason: String,
    },
    /// The critic's linear algebra failed (singular or ill-conditioned system).
    #[error("critic: {0}")]
    Critic(#[from] LinalgError),
    /// The policy refused a parameter vector.
    #[error("policy: {0}")]
    Policy(#[from] PolicyError),
    /// An environment oracle failed.
    #[error("environment: {0}")]
    Env(#[from] EnvError),
}

pub(crate) fn check_unit_interval(name: &'static str, v: f64) -> Result<(), AlgoError> {
    if v.is_finite() && (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(AlgoError::InvalidHyperparameter { name, reason: format!("must lie in [0, 1], got {v:?}") })
    }
}

pub(crate) fn check_positive(name: &'static str, v: f64) -> Result<(), AlgoError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(AlgoError::InvalidHyperparameter { name, reason: format!("must be finite and > 0, got {v:?}") })
    }
}

pub(crate) fn check_discount(name: &'static str, v: f64) -> Result<(), AlgoError> {
    if v.is_finite() && (0.0..1.0).contains(&v) {
        Ok(())
    } else {
        Err(AlgoError::InvalidHyperparameter { name, reason: format!("must lie in [0, 1), got {v:?}") })
    }
}

pub(crate) fn check_dim(what: &'static str, expected: usize, found: usize) -> Result<(), AlgoError> {
    if expected == found { Ok(()) } else { Err(AlgoError::DimensionMismatch { what, expected, found }) }
}

/// Compares the discrete sizes of an environment ([`Environment::discrete_sizes`]) with a
/// policy's ([`Policy::discrete_sizes`]): on a discrete environment the policy must be over
/// exactly its actions (and, if its table covers a known number of states, exactly its
/// states). Continuous environments pass. `O(1)`, allocation-free.
///
/// Errors: [`AlgoError::DimensionMismatch`] with `expected` the environment's size and
/// `found` the policy's (`0` for a policy that reports no discrete actions).
pub(crate) fn check_discrete_fit<E, P>(env: &E, policy: &P) -> Result<(), AlgoError>
where
    E: Environment + ?Sized,
    P: Policy + ?Sized,
{
    match env.discrete_sizes() {
        None => Ok(()),
        Some((n_states, n_actions)) => check_policy_sizes(policy, n_states, n_actions, Against::Environment),
    }
}

/// What a policy's discrete sizes are compared with (it names the other side in errors).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Against {
    /// A discrete environment's `|S|`, `|A|` (`expected` in the error).
    Environment,
    /// A learner's or an oracle's `|S| × |A|` table (`expected` in the error).
    Table,
}

/// Checks that `policy` is over exactly `n_actions` discrete actions and, if its table covers
/// a known number of states, exactly `n_states` of them.
///
/// Errors: [`AlgoError::DimensionMismatch`] naming both sides (`expected` the environment's
/// or table's size, `found` the policy's; `found = 0` for a policy without discrete actions).
pub(crate) fn check_policy_sizes<P: Policy + ?Sized>(
    policy: &P,
    n_states: usize,
    n_actions: usize,
    against: Against,
) -> Result<(), AlgoError> {
    let (what_none, what_actions, what_states) = match against {
        Against::Environment => (
            "policy actions vs environment actions |A| (the environment is discrete; the policy \
             reports no discrete actions)",
            "policy actions vs environment actions |A|",
            "policy states vs environment states |S|",
        ),
        Against::Table => (
            "policy actions vs table actions |A| (the policy reports no discrete actions)",
            "policy actions vs table actions |A|",
            "policy states vs table states |S|",
        ),
    };
    let Some((states, actions)) = policy.discrete_sizes() else {
        return Err(AlgoError::DimensionMismatch { what: what_none, expected: n_actions, found: 0 });
    };
    check_dim(what_actions, n_actions, actions)?;
    if let Some(states) = states {
        check_dim(what_states, n_states, states)?;
    }
    Ok(())
}
