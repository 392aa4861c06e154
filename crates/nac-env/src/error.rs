//! The environments' error type.

use nac_linalg::LinalgError;

/// Invalid parameters of an environment, or an oracle question without an answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EnvError {
    /// A matrix or vector has the wrong shape.
    #[error("dimension mismatch in {what}: expected {expected}, found {found}")]
    DimensionMismatch {
        /// Which parameter.
        what: &'static str,
        /// The expected shape.
        expected: String,
        /// The given shape.
        found: String,
    },
    /// A parameter contains NaN or ±inf.
    #[error("non-finite value in {what}")]
    NonFinite {
        /// Which parameter.
        what: &'static str,
    },
    /// A parameter is outside its admissible range.
    #[error("invalid parameter {name}: {reason}")]
    InvalidParameter {
        /// The parameter's name.
        name: &'static str,
        /// Why it is invalid.
        reason: String,
    },
    /// The policy's closed loop is not discounted-stable (`√γ ρ(A + BK) ≥ 1`): its expected
    /// return is `−∞`.
    #[error("unstable closed loop: sqrt(gamma) * rho(A + BK) = {scaled_radius} >= 1 (J = -inf)")]
    UnstablePolicy {
        /// `√γ ρ(A + BK)`.
        scaled_radius: f64,
    },
    /// The quantity is undefined for a deterministic policy (σ = 0), e.g. the Fisher matrix.
    #[error("{what} is undefined for a deterministic policy (sigma = 0)")]
    DeterministicPolicy {
        /// Which quantity.
        what: &'static str,
    },
    /// An iterative oracle (e.g. value iteration) did not converge.
    #[error("{what} did not converge in {iterations} iterations (residual {residual:e})")]
    NoConvergence {
        /// Which iteration.
        what: &'static str,
        /// Iterations performed.
        iterations: usize,
        /// Last residual.
        residual: f64,
    },
    /// A kernel operation failed.
    #[error(transparent)]
    Linalg(#[from] LinalgError),
}
