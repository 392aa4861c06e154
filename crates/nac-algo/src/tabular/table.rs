//! The state-major table `θ[x·|U| + u]` every tabular learner reads and writes: its size
//! checks against the environment and the policy, the reading of a state or action index
//! stored as an `f64`, and the greedy (first-maximum) action of a row.

use crate::error::{Against, AlgoError, check_dim, check_policy_sizes};
use nac_env::Environment;
use nac_policy::Policy;

/// Refuses empty tables and tables whose size `|S|·|A|` overflows; returns `|S|·|A|`.
pub(crate) fn check_sizes(n_states: usize, n_actions: usize) -> Result<usize, AlgoError> {
    if n_states == 0 || n_actions == 0 {
        return Err(AlgoError::InvalidHyperparameter {
            name: "n_states/n_actions",
            reason: format!("must be at least 1, got {n_states} x {n_actions}"),
        });
    }
    n_states.checked_mul(n_actions).ok_or_else(|| AlgoError::InvalidHyperparameter {
        name: "n_states/n_actions",
        reason: format!("the table size {n_states} x {n_actions} overflows usize"),
    })
}

/// The table sizes `(|S|, |A|)` of a discrete environment ([`Environment::discrete_sizes`]),
/// checked as by [`check_sizes`].
///
/// Errors: [`AlgoError::DimensionMismatch`] for an environment that is not over one state
/// index and one action index, or reports no discrete sizes (a continuous one);
/// [`AlgoError::InvalidHyperparameter`] for zero or overflowing sizes.
pub(crate) fn table_sizes<E: Environment + ?Sized>(env: &E) -> Result<(usize, usize), AlgoError> {
    check_env(env)?;
    let (n_states, n_actions) = env.discrete_sizes().ok_or(AlgoError::DimensionMismatch {
        what: "environment discrete sizes (a tabular learner needs a discrete environment; this one \
               reports none)",
        expected: 1,
        found: 0,
    })?;
    check_sizes(n_states, n_actions)?;
    Ok((n_states, n_actions))
}

/// Checks that an environment carries one state index and one action index.
#[inline]
pub(crate) fn check_env<E: Environment + ?Sized>(env: &E) -> Result<(), AlgoError> {
    check_dim("environment state_dim (one state index)", 1, env.state_dim())?;
    check_dim("environment action_dim (one action index)", 1, env.action_dim())
}

/// Reads a discrete index stored as an `f64`, refusing anything but a whole number in
/// `0..n` (an environment or policy that does not fit the table).
#[inline]
pub(crate) fn index(what: &'static str, v: f64, n: usize) -> Result<usize, AlgoError> {
    if v >= 0.0 && v.fract() == 0.0 && v < n as f64 {
        Ok(v as usize)
    } else {
        Err(AlgoError::DimensionMismatch {
            what,
            expected: n,
            found: if v.is_finite() && v >= 0.0 { v as usize } else { usize::MAX },
        })
    }
}

/// Index of the first maximum of a non-empty row.
pub(crate) fn argmax(row: &[f64]) -> usize {
    let mut best = 0;
    for (i, &x) in row.iter().enumerate() {
        if x > row[best] {
            best = i;
        }
    }
    best
}

/// Checks that a policy is over one state index and one action index, reports exactly
/// `n_states` states and `n_actions` actions ([`Policy::discrete_sizes`]; swapped sizes with
/// the right product are caught here), and has a `n_states × n_actions` parameter table.
pub(crate) fn check_tabular<P: Policy>(
    policy: &P,
    n_states: usize,
    n_actions: usize,
) -> Result<(), AlgoError> {
    let len = check_sizes(n_states, n_actions)?;
    check_dim("policy state_dim (one state index)", 1, policy.state_dim())?;
    check_dim("policy action_dim (one action index)", 1, policy.action_dim())?;
    check_policy_sizes(policy, n_states, n_actions, Against::Table)?;
    check_dim("policy parameters (table |X|·|U|)", len, policy.num_params())
}
