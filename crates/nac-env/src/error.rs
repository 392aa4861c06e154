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
    /// An entry of a probability table (transitions `P(·|s,a)`, the start distribution `μ0`,
    /// a policy table `π(·|s)`) is negative.
    #[error("negative probability {value} in {what}{} at entry {entry}", table_location(*.state, *.action))]
    NegativeProbability {
        /// Which table.
        what: &'static str,
        /// The row's state `s`, if the table has one row per state.
        state: Option<usize>,
        /// The row's action `a`, if the table has one row per state-action pair.
        action: Option<usize>,
        /// The entry within the row (`s'` for transitions and `μ0`, `a` for a policy).
        entry: usize,
        /// The offending value.
        value: f64,
    },
    /// A row of a probability table does not sum to one (within the documented tolerance).
    #[error("{what}{} sums to {sum}, not 1", table_location(*.state, *.action))]
    RowSumNotOne {
        /// Which table.
        what: &'static str,
        /// The row's state `s`, if the table has one row per state.
        state: Option<usize>,
        /// The row's action `a`, if the table has one row per state-action pair.
        action: Option<usize>,
        /// The row's sum.
        sum: f64,
    },
    /// The all-action Fisher matrix (Eq. 6) is singular or too ill-conditioned to invert, so
    /// the natural gradient does not exist (e.g. a degenerate state distribution: a fixed start
    /// without noise in more than one dimension).
    #[error("the Fisher matrix cannot be inverted, the natural gradient is undefined: {detail}")]
    SingularFisher {
        /// What the kernel reported.
        detail: String,
    },
    /// A kernel operation failed.
    #[error(transparent)]
    Linalg(#[from] LinalgError),
}

/// `" (s=2, a=1)"`, `" (s=2)"` or `""`: where in a probability table a problem is.
fn table_location(state: Option<usize>, action: Option<usize>) -> String {
    match (state, action) {
        (Some(s), Some(a)) => format!(" (s={s}, a={a})"),
        (Some(s), None) => format!(" (s={s})"),
        (None, Some(a)) => format!(" (a={a})"),
        (None, None) => String::new(),
    }
}
