//! The paper's learners on the batch learner's policies: episodic NAC and NAC (LSTD-Q(λ))
//! train a [`BatchGaussian`] through the [`Policy`] trait, on a normalization frozen from the
//! initial policy's behaviour, and the final policy earns more than the initial one.
//!
//! The measure: the mean discounted return of the stochastic policy over the same 4000
//! rollouts' random numbers (common seeds for both policies), against the initial policy;
//! the final policy, not the best one seen. The margin is 10 standard errors of the paired
//! difference and at least a quarter of the initial policy's cost.

use nac_algo::natural_gradient::initial_normalization::initialize_normalization;
use nac_algo::prelude::*;
use nac_env::prelude::*;
use nac_policy::Policy;
use nac_policy::batch::{BatchGaussian, NormalizedQuadraticBasis};

const H: usize = 30;

/// 2 states, 1 input, noisy transitions and random starts around an offset (so the
/// normalization's mean and the affine bias matter), γ = 0.9.
fn lqr() -> Lqr {
    let a = Matrix::from_rows(&[vec![1.0, 0.1], vec![0.0, 0.9]]).unwrap();
    let b = Matrix::from_rows(&[vec![0.0], vec![0.2]]).unwrap();
    let mut p = LqrParams::new(a, b, Matrix::identity(2), Matrix::from_diag(&[0.1]), 0.9);
    p.w = Some(Matrix::from_diag(&[1e-3, 1e-3]));
    p.mu0 = Some(vec![1.0, -0.5]);
    p.s0 = Some(Matrix::from_diag(&[0.04, 0.04]));
    Lqr::new(p).unwrap()
}

/// The initial policy `W = 0`, `σ = 1`, its normalization set from 600 steps of itself.
fn initial_policy(env: &Lqr) -> BatchGaussian {
    let mut pi = BatchGaussian::linear(2, 1, &[0.0]).unwrap();
    initialize_normalization(env, &mut pi, 600, &mut Pcg64::new(7, 7)).unwrap();
    pi
}

/// Per-rollout discounted returns over `H` steps, rollout `k` seeded by `k`.
fn returns(env: &Lqr, pi: &BatchGaussian) -> Vec<f64> {
    let (mut x, mut x2, mut u) = ([0.0; 2], [0.0; 2], [0.0; 1]);
    (0..4000u128)
        .map(|k| {
            let rng = &mut Pcg64::new(k, 3);
            env.reset(rng, &mut x);
            let (mut g, mut disc) = (0.0, 1.0);
            for _ in 0..H {
                Policy::sample(pi, &x, rng, &mut u);
                g += disc * env.step(&x, &u, rng, &mut x2).reward;
                disc *= env.discount();
                x = x2;
            }
            g
        })
        .collect()
}

/// Asserts the final policy's mean return beats the initial one's by the margin of the
/// module docs; returns both means.
#[track_caller]
fn assert_improves(env: &Lqr, initial: &BatchGaussian, fin: &BatchGaussian, what: &str) -> (f64, f64) {
    let (r0, r1) = (returns(env, initial), returns(env, fin));
    let n = r0.len() as f64;
    let diff: Vec<f64> = r1.iter().zip(&r0).map(|(a, b)| a - b).collect();
    let mean = diff.iter().sum::<f64>() / n;
    let se = (diff.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt();
    let (j0, j1) = (r0.iter().sum::<f64>() / n, r1.iter().sum::<f64>() / n);
    assert!(
        mean > 10.0 * se && mean > 0.25 * j0.abs(),
        "{what}: final {j1:.4} vs initial {j0:.4} (difference {mean:.4} ± {se:.4})"
    );
    (j0, j1)
}

#[test]
fn episodic_nac_on_a_batch_gaussian_improves_the_return() {
    let env = lqr();
    let pi = initial_policy(&env);
    let params = EpisodicNacParams {
        critic: EpisodicNacCriticConfig { horizon: Horizon::Fixed(H), baseline: true },
        step: StepRule::KlBounded { epsilon: 0.05 },
        rollouts_per_update: None,
    };
    let mut learner = EpisodicNac::new(params, &env, pi.clone()).unwrap();
    let budget = Budget { max_steps: 60_000, max_updates: usize::MAX, min_step_norm: 0.0 };
    let summary = Executor::new(budget).run(&mut learner, &env, &mut Pcg64::new(1, 0));
    assert!(summary.updates >= 20, "{:?}", summary.reason);
    assert!(!matches!(summary.reason, Termination::Error(_)), "{:?}", summary.reason);
    let fin = learner.policy();
    assert_eq!(fin.normalizer(), pi.normalizer(), "the normalization stays frozen");
    let (j0, j1) = assert_improves(&env, &pi, fin, "episodic NAC");
    eprintln!("episodic NAC: {j0:.4} → {j1:.4} after {} updates", summary.updates);
}

#[test]
fn nac_with_lstd_q_on_a_batch_gaussian_improves_the_return() {
    let env = lqr();
    let pi = initial_policy(&env);
    let basis = NormalizedQuadraticBasis::new(pi.normalizer().clone()).unwrap();
    let params = NacParams { step: StepRule::KlBounded { epsilon: 0.05 }, ..NacParams::default() };
    let mut learner = Nac::new(params, &env, pi.clone(), basis).unwrap();
    let budget = Budget { max_steps: 60_000, max_updates: usize::MAX, min_step_norm: 0.0 };
    let summary = Executor::new(budget).run(&mut learner, &env, &mut Pcg64::new(2, 0));
    assert!(summary.updates >= 20, "{:?}", summary.reason);
    assert!(!matches!(summary.reason, Termination::Error(_)), "{:?}", summary.reason);
    let (j0, j1) = assert_improves(&env, &pi, learner.policy(), "NAC");
    eprintln!("NAC: {j0:.4} → {j1:.4} after {} updates", summary.updates);
}
