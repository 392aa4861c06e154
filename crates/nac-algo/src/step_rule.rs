//! Step-size rules of the natural-gradient learners: the paper's fixed `θ ← θ + αw` (Eq. 7)
//! and a scale-free step that bounds the policy's change in KL divergence.
//!
//! To second order, the expected KL divergence between `π_θ` and `π_{θ+αw}` under the
//! state distribution is `½α²wᵀFw`, `F` the all-action (Fisher) matrix of Eq. 6. Asking for
//! a divergence of `ε` per update gives
//!
//! ```text
//! α = sqrt(2ε / wᵀFw),
//! ```
//!
//! and since `wᵀFw = E[(ψ(x,u)ᵀw)²]` (the mean squared compatible advantage, Eq. 5), the
//! sample learners estimate it from the scores `ψ` of the samples the critic saw. The step
//! no longer depends on the scale of the reward or of the parameters: `ε` is a distance
//! between policies, so one default fits systems whose returns differ by orders of
//! magnitude, where a fixed `α` has to be tuned per system (Fig. 2's `α` is the cart-pole's
//! own). This is the step rule of the later natural-gradient toolboxes.

use crate::error::{AlgoError, check_positive};

/// How a natural-gradient learner turns its direction `w` into a step `θ ← θ + αw`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum StepRule {
    /// The paper's fixed learning rate (Eq. 7; Table 1, step 4): `α` as given.
    Fixed {
        /// The learning rate `α > 0`.
        alpha: f64,
    },
    /// A step of KL divergence `ε` per update: `α = sqrt(2ε / wᵀFw)`, with `wᵀFw`
    /// estimated from the samples (or exact, for the exact learners). A `w` with
    /// `wᵀFw = 0` gives no step.
    KlBounded {
        /// The divergence per update `ε > 0` (nats).
        epsilon: f64,
    },
}

impl Default for StepRule {
    /// `KlBounded { epsilon: 0.01 }`.
    fn default() -> Self {
        Self::KlBounded { epsilon: 0.01 }
    }
}

impl StepRule {
    /// Checks `α > 0` or `ε > 0` (finite).
    ///
    /// Errors: [`AlgoError::InvalidHyperparameter`] named `alpha` or `epsilon`.
    pub fn validate(&self) -> Result<(), AlgoError> {
        match *self {
            Self::Fixed { alpha } => check_positive("alpha", alpha),
            Self::KlBounded { epsilon } => check_positive("epsilon", epsilon),
        }
    }

    /// Whether the rule needs `wᵀFw` (learners skip estimating it otherwise).
    pub fn needs_fisher(&self) -> bool {
        matches!(self, Self::KlBounded { .. })
    }

    /// The step size for a direction with `wᵀFw = w_f_w` (ignored by [`StepRule::Fixed`]).
    /// Returns 0 when the quadratic form is not positive and finite.
    pub fn alpha(&self, w_f_w: f64) -> f64 {
        match *self {
            Self::Fixed { alpha } => alpha,
            Self::KlBounded { epsilon } => {
                if w_f_w.is_finite() && w_f_w > 0.0 {
                    (2.0 * epsilon / w_f_w).sqrt()
                } else {
                    0.0
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kl_bounded_step_has_the_requested_divergence() {
        // ½α²·wᵀFw = ε whatever the scale of w
        let rule = StepRule::KlBounded { epsilon: 0.02 };
        for q in [1e-6, 0.3, 4.0, 1e8] {
            let a = rule.alpha(q);
            assert!((0.5 * a * a * q - 0.02).abs() < 1e-15 * q.max(1.0), "q = {q}: α = {a}");
        }
        assert_eq!(rule.alpha(0.0), 0.0);
        assert_eq!(rule.alpha(f64::NAN), 0.0);
        assert_eq!(StepRule::Fixed { alpha: 3.0 }.alpha(123.0), 3.0);
    }

    #[test]
    fn invalid_rules_name_their_parameter() {
        for (rule, name) in [
            (StepRule::Fixed { alpha: 0.0 }, "alpha"),
            (StepRule::Fixed { alpha: f64::NAN }, "alpha"),
            (StepRule::KlBounded { epsilon: -1.0 }, "epsilon"),
            (StepRule::KlBounded { epsilon: f64::INFINITY }, "epsilon"),
        ] {
            match rule.validate() {
                Err(AlgoError::InvalidHyperparameter { name: n, .. }) => assert_eq!(n, name),
                other => panic!("{rule:?}: {other:?}"),
            }
        }
        assert!(StepRule::default().validate().is_ok());
    }
}
