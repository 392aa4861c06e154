//! A wrapper that restarts any environment with a fixed probability after each step.

use crate::{EnvError, Environment, Step};
use rand::{Rng, RngExt};

/// `Restarting<E>` cuts the rollout of `E` with probability `p` after every step, reporting
/// the cut as a **truncation** (the next state is real and keeps its value; learners
/// bootstrap from it, then reset to the start distribution).
///
/// With `p = 1 − γ` the states visited between restarts follow the discounted state
/// distribution `d^π` of the start distribution — the distribution the paper's objective
/// (Eq. 2) and all-action matrix (Eq. 6) are defined over. It is the standard remedy for
/// environments whose single trajectory would leave the start region for good (a chain that
/// ends in an absorbing state, a discrete MDP with transient states).
#[derive(Debug, Clone, PartialEq)]
pub struct Restarting<E> {
    inner: E,
    p: f64,
}

impl<E: Environment> Restarting<E> {
    /// Wraps `inner`; `p ∈ [0, 1)` is the restart probability per step.
    pub fn new(inner: E, p: f64) -> Result<Self, EnvError> {
        if !(p.is_finite() && (0.0..1.0).contains(&p)) {
            return Err(EnvError::InvalidParameter {
                name: "p",
                reason: format!("the restart probability must lie in [0, 1), got {p:?}"),
            });
        }
        Ok(Self { inner, p })
    }

    /// Wraps `inner` with the restart probability `1 − γ` of its own discount.
    pub fn discounted(inner: E) -> Result<Self, EnvError> {
        let p = 1.0 - inner.discount();
        Self::new(inner, p)
    }

    /// The wrapped environment.
    pub fn inner(&self) -> &E {
        &self.inner
    }

    /// The restart probability per step.
    pub fn probability(&self) -> f64 {
        self.p
    }
}

impl<E: Environment> Environment for Restarting<E> {
    fn state_dim(&self) -> usize {
        self.inner.state_dim()
    }

    fn action_dim(&self) -> usize {
        self.inner.action_dim()
    }

    fn discount(&self) -> f64 {
        self.inner.discount()
    }

    fn reset<R: Rng + ?Sized>(&self, rng: &mut R, x: &mut [f64]) {
        self.inner.reset(rng, x);
    }

    fn step<R: Rng + ?Sized>(&self, x: &[f64], u: &[f64], rng: &mut R, x_next: &mut [f64]) -> Step {
        let mut s = self.inner.step(x, u, rng, x_next);
        if !s.terminated && self.p > 0.0 && rng.random::<f64>() < self.p {
            s.truncated = true;
        }
        s
    }

    fn discrete_sizes(&self) -> Option<(usize, usize)> {
        self.inner.discrete_sizes()
    }

    fn gain_radius(&self, gain: &[f64]) -> Option<f64> {
        self.inner.gain_radius(gain)
    }

    fn state_scale(&self) -> Option<f64> {
        self.inner.state_scale()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DiscreteMdp;
    use rand_pcg::Pcg64;

    #[test]
    fn restarts_are_truncations_at_the_requested_rate() {
        let env = Restarting::new(DiscreteMdp::chain(5, 0.9).unwrap(), 0.1).unwrap();
        let mut rng = Pcg64::new(1, 1);
        let (mut x, mut xn) = ([0.0], [0.0]);
        env.reset(&mut rng, &mut x);
        let n = 100_000;
        let mut cuts = 0;
        for _ in 0..n {
            let s = env.step(&x, &[1.0], &mut rng, &mut xn);
            assert!(!s.terminated);
            if s.truncated {
                cuts += 1;
                env.reset(&mut rng, &mut x);
            } else {
                x = xn;
            }
        }
        // binomial: mean n p, sd sqrt(n p (1 − p)) ≈ 95
        assert!((cuts as f64 - 10_000.0).abs() < 4.0 * 94.9, "{cuts} restarts");
        assert_eq!(
            Restarting::discounted(DiscreteMdp::chain(5, 0.9).unwrap()).unwrap().probability(),
            1.0 - 0.9
        );
    }

    #[test]
    fn discrete_sizes_are_forwarded() {
        let env = Restarting::discounted(DiscreteMdp::chain(4, 0.9).unwrap()).unwrap();
        assert_eq!(env.discrete_sizes(), Some((4, 2)));
    }

    #[test]
    fn invalid_probabilities_are_rejected() {
        for p in [-0.1, 1.0, f64::NAN] {
            assert!(matches!(
                Restarting::new(DiscreteMdp::chain(3, 0.9).unwrap(), p),
                Err(EnvError::InvalidParameter { .. })
            ));
        }
    }
}
