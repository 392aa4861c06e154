//! The crate's one error type.

/// Why a policy or a basis could not be built, or why a parameter vector was refused.
///
/// Returned by constructors and by [`Policy::set_params`](crate::Policy::set_params); the hot
/// path (`sample`, `log_prob`, `score`, `all_action_fisher`) never returns errors.
/// Where a variant has an `index`, it is the position in the slice named by `what`
/// (for `set_params`, `what` is `"theta"` and `index` is the position in θ).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PolicyError {
    /// A slice had the wrong length.
    #[error("{what}: expected length {expected}, found {found}")]
    WrongLength {
        /// Which argument.
        what: &'static str,
        /// The length required.
        expected: usize,
        /// The length given.
        found: usize,
    },
    /// An entry was NaN or infinite.
    #[error("{what}[{index}] is not finite")]
    NonFinite {
        /// Which argument.
        what: &'static str,
        /// Position of the first non-finite entry.
        index: usize,
    },
    /// A standard deviation `σ_i` (given directly, or as a parameter used as σ itself) was
    /// not strictly positive.
    #[error("sigma of action {index} is {}, not positive", compact(*value))]
    NonPositiveSigma {
        /// The action index `i` of `σ_i`.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// An entry was finite but outside its admissible interval `[lo, hi]`.
    #[error("{what}[{index}] = {} is outside {}", compact(*value), interval(*lo, *hi))]
    OutOfBounds {
        /// Which argument (e.g. `"theta"`, `"sigma"`, `"x"`).
        what: &'static str,
        /// Position of the offending entry.
        index: usize,
        /// The offending value.
        value: f64,
        /// Lower end of the admissible interval.
        lo: f64,
        /// Upper end of the admissible interval.
        hi: f64,
    },
    /// The temperature `ε` of an [`EpsilonSoft`](crate::EpsilonSoft) policy was not a finite
    /// positive number.
    #[error("temperature epsilon = {} must be finite and positive", compact(*value))]
    NonPositiveTemperature {
        /// The offending value.
        value: f64,
    },
    /// Any other invalid construction argument (zero dimensions, inconsistent sizes,
    /// a basis too large to enumerate, …).
    #[error("invalid argument `{name}`: {reason}")]
    InvalidArgument {
        /// The argument's name.
        name: &'static str,
        /// What is wrong with it.
        reason: String,
    },
}

/// A number in a message: the shortest decimal that reads back as `v` when it is short (at
/// most 12 characters), else scientific notation (`f64::MAX` would be 309 digits).
pub fn compact(v: f64) -> String {
    let plain = v.to_string();
    if plain.len() <= 12 { plain } else { format!("{v:e}") }
}

/// An admissible interval in a message: `(0, ∞)` for the positive numbers, `[lo, hi]`
/// otherwise, with `∞` for `f64::MAX`.
fn interval(lo: f64, hi: f64) -> String {
    let end = |v: f64| {
        if v >= f64::MAX {
            "∞".to_string()
        } else if v <= -f64::MAX {
            "-∞".to_string()
        } else {
            compact(v)
        }
    };
    if lo == f64::MIN_POSITIVE {
        format!("(0, {}{}", end(hi), if hi >= f64::MAX { ")" } else { "]" })
    } else {
        format!("[{}, {}]", end(lo), end(hi))
    }
}

/// Checks a slice's length.
pub(crate) fn check_len(what: &'static str, v: &[f64], expected: usize) -> Result<(), PolicyError> {
    if v.len() == expected {
        Ok(())
    } else {
        Err(PolicyError::WrongLength { what, expected, found: v.len() })
    }
}

/// Checks that every entry is finite.
pub(crate) fn check_finite(what: &'static str, v: &[f64]) -> Result<(), PolicyError> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(index) => Err(PolicyError::NonFinite { what, index }),
    }
}

/// Checks length and finiteness together.
pub(crate) fn check_vec(what: &'static str, v: &[f64], expected: usize) -> Result<(), PolicyError> {
    check_len(what, v, expected)?;
    check_finite(what, v)
}

/// An `InvalidArgument` error.
pub(crate) fn invalid(name: &'static str, reason: impl Into<String>) -> PolicyError {
    PolicyError::InvalidArgument { name, reason: reason.into() }
}
