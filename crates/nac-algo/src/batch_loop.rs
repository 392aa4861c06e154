//! The run loop shared by the batch learners ([`PolicyGradientAscent`](crate::PolicyGradientAscent)
//! and [`EpisodicNac`](crate::EpisodicNac)): one update per batch of rollouts until a budget,
//! convergence, the observer, a divergence or an error ends it, with the same
//! [`Budget`], [`Termination`] and [`RunSummary`] as [`Nac::run`](crate::nac::Nac::run).

use crate::error::AlgoError;
use crate::learner::{Budget, RunSummary, Termination};

/// Runs `step` until the budget (`totals` gives the learner's environment steps and updates
/// so far, so a second call continues the count), convergence (`step_norm`, the norm of the
/// parameter step actually taken, below `min_step_norm`), the observer returning `false`, a
/// divergence or an error.
pub(crate) fn run_batches<L, U>(
    learner: &mut L,
    budget: Budget,
    totals: impl Fn(&L) -> (usize, usize),
    mut step: impl FnMut(&mut L) -> Result<U, AlgoError>,
    step_norm: impl Fn(&U) -> f64,
    mut observer: impl FnMut(&L, &U) -> bool,
) -> RunSummary {
    let reason = loop {
        let (steps, updates) = totals(learner);
        if steps >= budget.max_steps {
            break Termination::StepBudget;
        }
        if updates >= budget.max_updates {
            break Termination::UpdateBudget;
        }
        match step(learner) {
            Ok(u) => {
                if !observer(learner, &u) {
                    break Termination::Stopped;
                }
                if step_norm(&u) < budget.min_step_norm {
                    break Termination::Converged;
                }
            }
            Err(AlgoError::Diverged { reason }) => break Termination::Diverged(reason),
            Err(e) => break Termination::Error(e),
        }
    };
    let (steps, updates) = totals(learner);
    RunSummary { reason, steps, updates }
}

#[cfg(test)]
mod tests {
    use crate::episodic_nac::{EpisodicNacConfig, EpisodicNacLearnerConfig};
    use crate::learner::{Budget, Termination};
    use crate::reinforce::{Baseline, Estimator, Horizon, PolicyGradientAscentConfig, PolicyGradientConfig};
    use crate::{AlgoError, EpisodicNac, PolicyGradientAscent};
    use nac_env::{Environment, Lqr, LqrParams, Step};
    use nac_linalg::Matrix;
    use nac_policy::{LinearGaussian, Policy, SigmaParam};
    use rand::Rng;
    use rand_pcg::Pcg64;

    fn lqr() -> Lqr {
        let one = |v: f64| Matrix::from_diag(&[v]);
        let mut p = LqrParams::new(one(1.0), one(1.0), one(0.5), one(0.05), 0.95);
        p.mu0 = Some(vec![0.3]);
        p.s0 = Some(one(0.04));
        Lqr::new(p).unwrap()
    }

    fn policy() -> LinearGaussian {
        LinearGaussian::new(1, 1, &[-0.3], &[0.5], SigmaParam::nc2008()).unwrap()
    }

    fn pg() -> PolicyGradientAscent<LinearGaussian> {
        let c = PolicyGradientAscentConfig {
            estimator: PolicyGradientConfig {
                estimator: Estimator::Gpomdp,
                baseline: Baseline::VarianceOptimal,
                horizon: Horizon::Fixed(50),
            },
            learning_rate: 0.05,
            normalized: true,
            rollouts_per_update: 10,
        };
        PolicyGradientAscent::new(c, &lqr(), policy()).unwrap()
    }

    fn enac() -> EpisodicNac<LinearGaussian> {
        let c = EpisodicNacLearnerConfig {
            critic: EpisodicNacConfig { horizon: Horizon::Fixed(50), baseline: true },
            learning_rate: 0.1,
            rollouts_per_update: 10,
        };
        EpisodicNac::new(c, &lqr(), policy()).unwrap()
    }

    fn budget(max_steps: usize, max_updates: usize, min_step_norm: f64) -> Budget {
        Budget { max_steps, max_updates, min_step_norm }
    }

    /// A system whose reward turns NaN after a few steps (a user's faulty environment).
    #[derive(Debug, Clone)]
    struct NanAfter(Lqr);
    impl Environment for NanAfter {
        fn state_dim(&self) -> usize {
            1
        }
        fn action_dim(&self) -> usize {
            1
        }
        fn discount(&self) -> f64 {
            self.0.discount()
        }
        fn reset<R: Rng + ?Sized>(&self, rng: &mut R, x: &mut [f64]) {
            self.0.reset(rng, x)
        }
        fn step<R: Rng + ?Sized>(&self, x: &[f64], u: &[f64], rng: &mut R, next: &mut [f64]) -> Step {
            let mut s = self.0.step(x, u, rng, next);
            if x[0].abs() < 0.25 {
                s.reward = f64::NAN;
            }
            s
        }
    }

    #[test]
    fn batch_learners_end_for_every_reason_and_count_steps() {
        let env = lqr();
        let mut rng = Pcg64::new(3, 5);
        // update budget: 4 updates of 10 rollouts × 50 steps
        let mut l = pg();
        let s = l.run(&env, &mut rng, budget(usize::MAX, 4, 0.0), |_, _| true);
        assert_eq!((s.reason, s.updates, s.steps), (Termination::UpdateBudget, 4, 2000));
        assert_eq!((l.updates(), l.steps()), (4, 2000));
        // a second call continues the count: the budget is over the learner's life
        let s = l.run(&env, &mut rng, budget(usize::MAX, 6, 0.0), |_, _| true);
        assert_eq!((s.reason, s.updates, s.steps), (Termination::UpdateBudget, 6, 3000));
        // step budget: checked before each update, so one batch may overrun it
        let mut e = enac();
        let s = e.run(&env, &mut rng, budget(1200, usize::MAX, 0.0), |_, _| true);
        assert_eq!((s.reason, s.updates, s.steps), (Termination::StepBudget, 3, 1500));
        // the observer stops the run; it sees the learner after the update
        let mut seen = Vec::new();
        let s = pg().run(&env, &mut rng, budget(usize::MAX, 100, 0.0), |l, u| {
            assert_eq!(l.updates(), u.update);
            seen.push(u.update);
            u.update < 3
        });
        assert_eq!((s.reason, s.updates, seen), (Termination::Stopped, 3, vec![1, 2, 3]));
        // converged: every real step is below an enormous threshold
        for s in [
            pg().run(&env, &mut rng, budget(usize::MAX, 100, 1e9), |_, _| true),
            enac().run(&env, &mut rng, budget(usize::MAX, 100, 1e9), |_, _| true),
        ] {
            assert_eq!((s.reason, s.updates), (Termination::Converged, 1));
        }
        // and never below a zero threshold
        let s = enac().run(&env, &mut rng, budget(usize::MAX, 5, 0.0), |_, _| true);
        assert_eq!(s.reason, Termination::UpdateBudget);
    }

    #[test]
    fn a_faulty_environment_ends_the_run_with_a_typed_error() {
        let env = NanAfter(lqr());
        let mut rng = Pcg64::new(3, 6);
        let mut l = PolicyGradientAscent::new(
            PolicyGradientAscentConfig {
                estimator: PolicyGradientConfig {
                    estimator: Estimator::Reinforce,
                    baseline: Baseline::None,
                    horizon: Horizon::Fixed(50),
                },
                learning_rate: 0.05,
                normalized: true,
                rollouts_per_update: 10,
            },
            &env,
            policy(),
        )
        .unwrap();
        let theta0 = l.policy().params().to_vec();
        let s = l.run(&env, &mut rng, budget(usize::MAX, 10, 0.0), |_, _| true);
        assert!(matches!(s.reason, Termination::Error(AlgoError::NonFinite { .. })), "{:?}", s.reason);
        assert_eq!(s.updates, 0);
        assert_eq!(l.policy().params(), &theta0[..], "parameters changed by a failed update");
        let mut e = EpisodicNac::new(
            EpisodicNacLearnerConfig {
                critic: EpisodicNacConfig { horizon: Horizon::Fixed(50), baseline: true },
                learning_rate: 0.1,
                rollouts_per_update: 10,
            },
            &env,
            policy(),
        )
        .unwrap();
        let s = e.run(&env, &mut rng, budget(usize::MAX, 10, 0.0), |_, _| true);
        assert!(matches!(s.reason, Termination::Error(AlgoError::NonFinite { .. })), "{:?}", s.reason);
        assert!(e.policy().params().iter().all(|v| v.is_finite()));
    }
}
