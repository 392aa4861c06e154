use super::*;
use crate::learner::{Budget, Termination, run};
use nac_env::{BlackBox, TestFunction};
use rand_pcg::Pcg64;

/// Evaluations until the best candidate of a generation has `f < 1e-10`, or `None` within
/// `max_evals` or on an error.
fn evals_to_target(
    env: &BlackBox,
    x0: &[f64],
    sigma0: f64,
    seed: u128,
    fault: Option<CmaFault>,
    max_evals: usize,
) -> Option<usize> {
    let params = CmaEsParams { sigma0, tol_x: 1e-300, ..CmaEsParams::default() };
    let mut cma = CmaEs::new(params, env, x0).unwrap();
    if let Some(f) = fault {
        cma.inject(f);
    }
    let mut rng = Pcg64::new(seed, 0xc3a);
    while cma.evaluations() < max_evals {
        // a broken update may end in a divergence: it did not reach the target
        let it = cma.next_update(env, &mut rng, usize::MAX).ok()?;
        let best = -it.update.unwrap().best_return;
        if best < 1e-10 {
            return Some(cma.evaluations());
        }
    }
    None
}

fn median(mut v: Vec<usize>) -> usize {
    v.sort_unstable();
    v[v.len() / 2]
}

/// Median evaluations (best of a generation below 1e-10) over 11 seeds; `usize::MAX` for a
/// run that did not get there within 40 000 evaluations.
fn median_evals(env: &BlackBox, x0: &[f64], sigma0: f64, fault: Option<CmaFault>) -> usize {
    median(
        (0..11).map(|s| evals_to_target(env, x0, sigma0, s, fault, 40_000).unwrap_or(usize::MAX)).collect(),
    )
}

/// The test functions of the evaluation-count table (module docs of `docs/algorithms-policy-search.md`):
/// `(function, n, x0, σ0, budget)`. The budgets are 1.25–1.3× the medians we measured
/// (sphere 312 / 816 / 1 610, ellipsoid 732 / 2 216 / 6 060, Rosenbrock 630 / 2 168 / 6 210
/// for n = 2 / 5 / 10), whose magnitudes agree with what the literature reports for the
/// default (μ/μ_w, λ)-CMA-ES (≈1.5·10³ on the 10-D sphere; docs/algorithms-policy-search.md).
const CASES: [(TestFunction, usize, f64, f64, usize); 9] = [
    (TestFunction::Sphere, 2, 1.0, 1.0, 400),
    (TestFunction::Sphere, 5, 1.0, 1.0, 1_000),
    (TestFunction::Sphere, 10, 1.0, 1.0, 2_050),
    (TestFunction::Ellipsoid, 2, 1.0, 1.0, 920),
    (TestFunction::Ellipsoid, 5, 1.0, 1.0, 2_800),
    (TestFunction::Ellipsoid, 10, 1.0, 1.0, 7_600),
    (TestFunction::Rosenbrock, 2, 0.0, 0.1, 800),
    (TestFunction::Rosenbrock, 5, 0.0, 0.1, 2_750),
    (TestFunction::Rosenbrock, 10, 0.0, 0.1, 7_800),
];

/// The evaluation counts of the standard test functions: the median over 11 seeds reaches
/// `f < 1e-10` within the budget of each case (printed with `--nocapture`).
#[test]
fn reaches_the_targets_within_the_evaluation_counts() {
    for (f, n, x0, sigma0, budget) in CASES {
        let env = BlackBox::new(f, n).unwrap();
        let m = median_evals(&env, &vec![x0; n], sigma0, None);
        eprintln!("CMA-ES {f:?} n={n}: median {m} evaluations to 1e-10 (budget {budget})");
        assert!(m <= budget, "{f:?} n={n}: median {m} evaluations > {budget}");
    }
}

/// The check can fail: without the rank-μ update, or with the step-size path's length
/// compared with `n` (the expected *squared* norm) instead of `E‖N(0,I)‖ ≈ √n`, the 10-D
/// ellipsoid's median exceeds its budget. (Two subtler faults we tried pass it: a path not
/// whitened by `C^{-1/2}` took 6 110 evaluations, a path without its normalization 5 640.)
#[test]
fn broken_updates_fail_the_evaluation_count() {
    let (f, n, x0, sigma0, budget) = CASES[5];
    let env = BlackBox::new(f, n).unwrap();
    for fault in [CmaFault::NoRankMu, CmaFault::SquaredNormReference] {
        let m = median_evals(&env, &vec![x0; n], sigma0, Some(fault));
        eprintln!("CMA-ES with {fault:?}: ellipsoid n=10 median {m} evaluations (budget {budget})");
        assert!(m > budget, "{fault:?}: median {m} within the budget {budget}: the check cannot fail");
    }
}

/// Invariance under rotation, CMA-ES's signature: the rotated 10-D ellipsoid takes about as
/// many evaluations as the axis-aligned one (median ratio in [0.8, 1.25]), while a separable
/// (diagonal-C) update is slowed down by a factor above 3 by the same rotation.
#[test]
fn rotation_invariance() {
    let n = 10;
    let plain = BlackBox::new(TestFunction::Ellipsoid, n).unwrap();
    let rotated = plain.clone().rotated(7);
    let x0 = vec![1.0; n];
    let a = median_evals(&plain, &x0, 1.0, None) as f64;
    let b = median_evals(&rotated, &x0, 1.0, None) as f64;
    eprintln!("CMA-ES ellipsoid n=10: axis-aligned {a}, rotated {b} (ratio {:.3})", b / a);
    assert!((0.8..=1.25).contains(&(b / a)), "rotated {b} vs axis-aligned {a}");
    let sa = median_evals(&plain, &x0, 1.0, Some(CmaFault::Separable)) as f64;
    let sb = median_evals(&rotated, &x0, 1.0, Some(CmaFault::Separable)) as f64;
    eprintln!("separable update: axis-aligned {sa}, rotated {sb} (ratio {:.3})", sb / sa);
    assert!(sb / sa > 3.0, "a separable update is not slowed down by the rotation: {sa} vs {sb}");
}

/// The defaults are the tutorial's Table 1 (values for n = 10 computed by hand).
#[test]
fn default_constants() {
    let env = BlackBox::new(TestFunction::Sphere, 10).unwrap();
    let cma = CmaEs::new(CmaEsParams::default(), &env, &[0.0; 10]).unwrap();
    assert_eq!((cma.population(), cma.parents()), (10, 5));
    // w'_i = ln 5.5 − ln i, normalized
    let raw: Vec<f64> = (1..=5).map(|i| 5.5f64.ln() - (i as f64).ln()).collect();
    let s: f64 = raw.iter().sum();
    for (w, r) in cma.weights().iter().zip(&raw) {
        assert!((w - r / s).abs() < 1e-15);
    }
    assert!((cma.mu_eff() - 3.1672).abs() < 1e-3, "{}", cma.mu_eff());
    assert_eq!(CmaEsParams::default_population(2), 6);
    assert_eq!(CmaEsParams::default_population(100), 17);
}

#[test]
fn same_seed_same_bits_and_the_learner_interface() {
    let env = BlackBox::new(TestFunction::Rosenbrock, 4).unwrap().rotated(3);
    let go = |seed| {
        let mut cma =
            CmaEs::new(CmaEsParams { sigma0: 0.2, ..CmaEsParams::default() }, &env, &[0.0; 4]).unwrap();
        let s = run(&mut cma, &env, &mut Pcg64::new(seed, 1), Budget::updates(60));
        assert_eq!(s.reason, Termination::UpdateBudget);
        assert_eq!(s.steps, 60 * cma.population(), "one step per evaluation on a one-step environment");
        (cma.mean().to_vec(), cma.sigma(), cma.covariance().to_vec())
    };
    let a = go(5);
    assert_eq!(a, go(5));
    assert_ne!(a, go(6));
    // the policy is the diagonal marginal
    let mut cma = CmaEs::new(CmaEsParams::default(), &env, &[0.5; 4]).unwrap();
    cma.next_update(&env, &mut Pcg64::new(1, 1), usize::MAX).unwrap();
    let pi = Learner::<BlackBox>::policy(&cma);
    assert_eq!(pi.mean(), cma.mean());
    for i in 0..4 {
        assert!((pi.sigmas()[i] - cma.sigma() * cma.covariance()[i * 4 + i].sqrt()).abs() < 1e-15);
    }
}

/// The learner's own conclusion ends an executor run as `Converged`, with `σ√λ_max(C)`
/// below `tol_x`.
#[test]
fn converges_by_its_own_test() {
    let env = BlackBox::new(TestFunction::Ellipsoid, 3).unwrap().shifted(&[1.0, -2.0, 0.5]).unwrap();
    let mut cma =
        CmaEs::new(CmaEsParams { sigma0: 1.0, tol_x: 1e-9, ..CmaEsParams::default() }, &env, &[0.0; 3])
            .unwrap();
    let s = run(&mut cma, &env, &mut Pcg64::new(2, 2), Budget::updates(5_000));
    assert_eq!(s.reason, Termination::Converged);
    assert!(cma.longest_axis() < 1e-9);
    let err: f64 = cma.mean().iter().zip(env.minimizer()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(err < 1e-6, "mean {:?} vs minimizer {:?}", cma.mean(), env.minimizer());
}

#[test]
fn bad_params_and_bad_actions_are_typed_errors() {
    let env = BlackBox::new(TestFunction::Sphere, 2).unwrap();
    let name = |p: CmaEsParams, x0: &[f64]| match CmaEs::new(p, &env, x0) {
        Err(AlgoError::InvalidHyperparameter { name, .. }) => name,
        other => panic!("{other:?}"),
    };
    let d = CmaEsParams::default();
    assert_eq!(name(CmaEsParams { sigma0: 0.0, ..d }, &[0.0; 2]), "sigma0");
    assert_eq!(name(CmaEsParams { sigma0: f64::NAN, ..d }, &[0.0; 2]), "sigma0");
    assert_eq!(name(CmaEsParams { tol_x: -1.0, ..d }, &[0.0; 2]), "tol_x");
    assert_eq!(name(CmaEsParams { population: Some(1), ..d }, &[0.0; 2]), "population");
    assert_eq!(name(CmaEsParams { parents: Some(0), ..d }, &[0.0; 2]), "parents");
    assert_eq!(name(CmaEsParams { population: Some(4), parents: Some(5), ..d }, &[0.0; 2]), "parents");
    assert_eq!(name(CmaEsParams { eigen_interval: Some(0), ..d }, &[0.0; 2]), "eigen_interval");
    assert_eq!(name(CmaEsParams { max_episode_steps: 0, ..d }, &[0.0; 2]), "max_episode_steps");
    assert!(matches!(CmaEs::new(d, &env, &[0.0; 3]), Err(AlgoError::DimensionMismatch { .. })));
    assert!(matches!(CmaEs::new(d, &env, &[0.0, f64::NAN]), Err(AlgoError::NonFinite { .. })));
    // a mean that overflows the objective: a typed error, nothing updated
    let mut cma = CmaEs::new(d, &env, &[1e200, 0.0]).unwrap();
    let e = cma.next_update(&env, &mut Pcg64::new(1, 1), usize::MAX).unwrap_err();
    assert!(matches!(e, AlgoError::NonFinite { .. }), "{e:?}");
    assert_eq!(cma.mean(), &[1e200, 0.0]);
    // another environment than construction's
    let other = BlackBox::new(TestFunction::Sphere, 3).unwrap();
    let mut cma = CmaEs::new(d, &env, &[0.0; 2]).unwrap();
    assert!(matches!(
        cma.next_update(&other, &mut Pcg64::new(1, 1), 1),
        Err(AlgoError::DimensionMismatch { .. })
    ));
    // serde: unknown fields refused, defaults filled in
    assert_eq!(from_map(&[("sigma0", 0.7)]).unwrap(), CmaEsParams { sigma0: 0.7, ..d });
    assert!(from_map(&[("sigma_0", 0.7)]).is_err(), "an unknown field was accepted");
}

fn from_map(entries: &[(&'static str, f64)]) -> Result<CmaEsParams, serde::de::value::Error> {
    use serde::Deserialize;
    CmaEsParams::deserialize(serde::de::value::MapDeserializer::new(entries.iter().copied()))
}
