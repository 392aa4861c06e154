//! The frozen normalization of a [`BatchGaussian`] for the paper's learners: set once, from a
//! batch of observations of the initial policy, before NAC or episodic NAC learn on it.
//!
//! The batch natural gradient merges every batch into its policy's normalizer; the paper's
//! learners see the policy only through [`Policy`], which never changes
//! the statistics (a moving normalization would change the meaning of the critic's features
//! and of every stored score while the critic accumulates them). So they run on a
//! normalization frozen at the start: [`initialize_normalization`] rolls the initial policy
//! out for a number of steps and hands the states it acted on to
//! [`BatchGaussian::initialize_normalization`] (the statistics, and the Fourier bandwidth).

use crate::error::{AlgoError, check_dim};
use nac_env::Environment;
use nac_policy::Policy;
use nac_policy::batch::BatchGaussian;
use rand::Rng;

/// Rolls `policy` out on `env` for `steps` transitions (a fresh episode after every
/// termination or truncation), then sets its normalization from the `steps` states it acted
/// on ([`BatchGaussian::initialize_normalization`]). Returns the observations, row-major
/// `steps × n`. These steps are not learned from.
///
/// Errors: [`AlgoError::InvalidHyperparameter`] (`normalizer_steps`) for `steps = 0`;
/// [`AlgoError::DimensionMismatch`] for a policy of other dimensions than `env`;
/// [`AlgoError::NonFiniteInput`] for a non-finite observation (iteration 0, the step
/// counted from 0); [`AlgoError::Policy`] for a normalizer that already has statistics. The
/// policy is unchanged on error.
pub fn initialize_normalization<E, R>(
    env: &E,
    policy: &mut BatchGaussian,
    steps: usize,
    rng: &mut R,
) -> Result<Vec<f64>, AlgoError>
where
    E: Environment + ?Sized,
    R: Rng + ?Sized,
{
    if steps == 0 {
        return Err(AlgoError::InvalidHyperparameter {
            name: "normalizer_steps",
            reason: "the initial batch needs at least one step".into(),
        });
    }
    check_dim("policy state dimension", env.state_dim(), policy.state_dim())?;
    check_dim("policy action dimension", env.action_dim(), Policy::action_dim(policy))?;
    let (n, m) = (env.state_dim(), env.action_dim());
    let mut obs = vec![0.0; steps * n];
    let (mut x, mut x_next, mut u) = (vec![0.0; n], vec![0.0; n], vec![0.0; m]);
    let mut fresh = true; // a reset is due
    for t in 0..steps {
        if fresh {
            env.reset(rng, &mut x);
        }
        if let Some(index) = x.iter().position(|v| !v.is_finite()) {
            return Err(AlgoError::NonFiniteInput {
                what: "observation",
                iteration: 0,
                step: t,
                env: 0,
                index,
            });
        }
        obs[t * n..(t + 1) * n].copy_from_slice(&x);
        Policy::sample(policy, &x, rng, &mut u);
        let st = env.step(&x, &u, rng, &mut x_next);
        std::mem::swap(&mut x, &mut x_next);
        fresh = st.terminated || st.truncated;
    }
    policy.initialize_normalization(&obs)?;
    Ok(obs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nac_env::{Lqr, LqrParams};
    use nac_linalg::Matrix;
    use rand_pcg::Pcg64;

    fn lqr() -> Lqr {
        let mut p = LqrParams::new(
            Matrix::from_diag(&[0.9, 0.8]),
            Matrix::identity(2),
            Matrix::identity(2),
            Matrix::from_diag(&[0.1, 0.1]),
            0.9,
        );
        p.mu0 = Some(vec![3.0, -1.0]);
        p.s0 = Some(Matrix::from_diag(&[0.25, 0.25]));
        Lqr::new(p).unwrap()
    }

    #[test]
    fn the_statistics_are_those_of_the_states_acted_on() {
        let env = lqr();
        let mut pi = BatchGaussian::linear(2, 2, &[-1.0, -1.0]).unwrap();
        let obs = initialize_normalization(&env, &mut pi, 300, &mut Pcg64::new(4, 0)).unwrap();
        assert_eq!(obs.len(), 600);
        let mean0 = obs.chunks_exact(2).map(|r| r[0]).sum::<f64>() / 300.0;
        assert!((pi.normalizer().mean()[0] - mean0).abs() < 1e-12);
        assert_eq!(pi.normalizer().count(), 300.0);
        assert!(obs.iter().all(|v| v.is_finite()));
        // errors: no steps, other dimensions, a second initialization
        let mut fresh = BatchGaussian::linear(2, 2, &[0.0, 0.0]).unwrap();
        let rng = &mut Pcg64::new(1, 0);
        assert!(matches!(
            initialize_normalization(&env, &mut fresh, 0, rng),
            Err(AlgoError::InvalidHyperparameter { name: "normalizer_steps", .. })
        ));
        let mut wide = BatchGaussian::linear(3, 2, &[0.0, 0.0]).unwrap();
        assert!(matches!(
            initialize_normalization(&env, &mut wide, 5, rng),
            Err(AlgoError::DimensionMismatch { .. })
        ));
        assert!(matches!(initialize_normalization(&env, &mut pi, 5, rng), Err(AlgoError::Policy(_))));
    }
}
