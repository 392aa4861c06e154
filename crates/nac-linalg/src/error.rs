//! The kernel's error type.

/// Everything that can go wrong in the kernel, reported by name.
///
/// Solvers never return `±inf` or NaN silently: a singular or ill-conditioned matrix, a
/// non-finite input, an unstable closed loop or a non-converging iteration each has its own
/// variant with the quantity that triggered it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LinalgError {
    /// Two operands do not have compatible shapes.
    #[error("dimension mismatch in {what}: expected {expected}, found {found}")]
    DimensionMismatch {
        /// Which operand or operation.
        what: &'static str,
        /// The expected shape, as text (e.g. `"4x4"`).
        expected: String,
        /// The shape that was given.
        found: String,
    },
    /// An input contains NaN or ±inf.
    #[error("non-finite value in {what}")]
    NonFinite {
        /// Which input.
        what: &'static str,
    },
    /// The matrix is singular to working precision (a zero or vanishing pivot).
    #[error("singular matrix in {what} (1-norm condition estimate {condition:e})")]
    Singular {
        /// Which solve.
        what: &'static str,
        /// Condition estimate (`inf` when a pivot is exactly zero).
        condition: f64,
    },
    /// The matrix is invertible but its condition number exceeds the accepted limit.
    #[error("ill-conditioned matrix in {what}: condition {condition:e} exceeds limit {limit:e}")]
    IllConditioned {
        /// Which solve.
        what: &'static str,
        /// 1-norm condition number `‖A‖₁‖A⁻¹‖₁`.
        condition: f64,
        /// The limit in force.
        limit: f64,
    },
    /// A matrix that must be symmetric positive definite is not.
    #[error("matrix {what} is not positive definite")]
    NotPositiveDefinite {
        /// Which matrix.
        what: &'static str,
    },
    /// A discounted closed loop is unstable: `√γ · ρ(F) ≥ 1`.
    #[error("unstable: sqrt(gamma) * spectral radius = {scaled_radius} >= 1")]
    Unstable {
        /// `√γ · ρ(F)`.
        scaled_radius: f64,
    },
    /// The pair `(√γA, √γB)` is not stabilizable (or the cost not detectable): the Riccati
    /// iteration diverged or its solution does not stabilize the system.
    #[error("Riccati equation has no stabilizing solution: {reason}")]
    NotStabilizable {
        /// What was observed.
        reason: String,
    },
    /// An iteration did not reach its tolerance within its budget.
    #[error("{what} did not converge in {iterations} iterations (residual {residual:e})")]
    NoConvergence {
        /// Which iteration.
        what: &'static str,
        /// Iterations performed.
        iterations: usize,
        /// Last residual.
        residual: f64,
    },
    /// An argument is outside its admissible range.
    #[error("invalid argument {name}: {reason}")]
    InvalidArgument {
        /// The argument's name.
        name: &'static str,
        /// Why it is invalid.
        reason: String,
    },
}

/// Shorthand for results of the kernel.
pub type Result<T> = std::result::Result<T, LinalgError>;
