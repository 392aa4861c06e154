//! The step-size and temperature schedules `c(t)` of the tabular TD learners (the
//! actor-critic's `α₁(t)`, `α₂(t)`; SARSA's `α(t)` and `ε(t)`).

use crate::error::AlgoError;

/// A step-size or temperature schedule `c(t)` over the learner's step counter `t`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Schedule {
    /// `c(t) = c`.
    Constant(f64),
    /// `c(t) = max(floor, initial / (1 + t/τ)^κ)`. For step sizes, `κ ∈ (½, 1]` with
    /// `floor = 0` satisfies the Robbins–Monro conditions; a positive floor keeps tracking.
    Decaying {
        /// `c(0)`, finite and `> 0`.
        initial: f64,
        /// Time scale `τ > 0` (steps).
        tau: f64,
        /// Exponent `κ > 0`.
        power: f64,
        /// Lower bound, `0 ≤ floor ≤ initial`.
        floor: f64,
    },
}

impl Schedule {
    /// Checks the schedule once, at construction: all values finite, `c(t) > 0` for every
    /// `t` if `positive_floor` (temperatures), `c(t) ≥ 0` otherwise, `τ, κ > 0`. A step size
    /// may be `Constant(0.0)`: a zero actor step freezes the policy, and the actor-critic's
    /// critic then evaluates that fixed policy by TD(0) (Section 4.1's advantage check).
    ///
    /// Errors: [`AlgoError::InvalidHyperparameter`] naming the schedule.
    pub fn validate(&self, name: &'static str, positive_floor: bool) -> Result<(), AlgoError> {
        let bad = |reason: String| Err(AlgoError::InvalidHyperparameter { name, reason });
        match *self {
            Schedule::Constant(c) => {
                if positive_floor && !(c.is_finite() && c > 0.0) {
                    return bad(format!("constant value must be finite and > 0, got {c}"));
                }
                if !(c.is_finite() && c >= 0.0) {
                    return bad(format!("constant value must be finite and >= 0, got {c}"));
                }
            }
            Schedule::Decaying { initial, tau, power, floor } => {
                if !(initial.is_finite() && initial > 0.0) {
                    return bad(format!("initial must be finite and > 0, got {initial}"));
                }
                if !(tau.is_finite() && tau > 0.0) {
                    return bad(format!("tau must be finite and > 0, got {tau}"));
                }
                if !(power.is_finite() && power > 0.0) {
                    return bad(format!("power must be finite and > 0, got {power}"));
                }
                if !(floor.is_finite() && (0.0..=initial).contains(&floor)) {
                    return bad(format!("floor must lie in [0, initial = {initial}], got {floor}"));
                }
                if positive_floor && floor <= 0.0 {
                    return bad("floor must be > 0 (a temperature may not reach 0)".into());
                }
            }
        }
        Ok(())
    }

    /// The value `c(t)` at step `t`.
    #[inline]
    pub fn value(&self, t: u64) -> f64 {
        match *self {
            Schedule::Constant(c) => c,
            Schedule::Decaying { initial, tau, power, floor } => {
                (initial / (1.0 + t as f64 / tau).powf(power)).max(floor)
            }
        }
    }
}
