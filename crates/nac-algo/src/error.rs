//! The algorithms' error type.

use nac_env::EnvError;
use nac_linalg::LinalgError;
use nac_policy::PolicyError;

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
        Err(AlgoError::InvalidHyperparameter { name, reason: format!("must lie in [0, 1], got {v}") })
    }
}

pub(crate) fn check_positive(name: &'static str, v: f64) -> Result<(), AlgoError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(AlgoError::InvalidHyperparameter { name, reason: format!("must be finite and > 0, got {v}") })
    }
}

pub(crate) fn check_discount(name: &'static str, v: f64) -> Result<(), AlgoError> {
    if v.is_finite() && (0.0..1.0).contains(&v) {
        Ok(())
    } else {
        Err(AlgoError::InvalidHyperparameter { name, reason: format!("must lie in [0, 1), got {v}") })
    }
}

pub(crate) fn check_dim(what: &'static str, expected: usize, found: usize) -> Result<(), AlgoError> {
    if expected == found { Ok(()) } else { Err(AlgoError::DimensionMismatch { what, expected, found }) }
}
