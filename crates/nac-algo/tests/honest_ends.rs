//! Runs that did not learn say so (issue 23): an unstable final policy is never reported as
//! a budget's end, a step budget is a budget, and an ignored failure is hard to miss.

use nac_algo::prelude::*;
use nac_env::prelude::*;
use nac_policy::prelude::*;
use rand::Rng;

/// NAC with its defaults on the Peters 2003 cart-pole (the ±π/6, ±1.5 m box truncates the
/// episodes) from `K = 0`, `σ = 1`, for 1 M steps.
fn nac_from_zero_gain<E: Environment>(env: &E, seed: u128) -> (RunSummary, Vec<f64>) {
    let policy = LinearGaussian::new(4, 1, &[0.0; 4], &[1.0], SigmaParam::nc2008()).unwrap();
    let basis = default_quadratic_basis(env);
    let mut nac = Nac::new(NacParams::default(), env, policy, basis).unwrap();
    let s = run(&mut nac, env, &mut Pcg64::new(seed, 1), Budget::steps(1_000_000));
    (s, nac.policy().gain().to_vec())
}

/// From `K = 0` NAC settles on a gain of the wrong sign (`K ≈ [−7.0, −11.4, 35.5, 3.7]`,
/// discounted radius 1.0996): every episode leaves the box and is truncated before the
/// state blows up, so the run used to end `StepBudget` with nothing saying the policy is
/// unstable. The executor now reads the oracle at the end: the run ends `Diverged` with the
/// radius, and `final_policy_stable` agrees with the oracle's radius computed here.
#[test]
fn an_unstable_final_policy_hidden_by_the_safety_box_ends_the_run_as_diverged() {
    let boxed = CartPoleLinear::peters2003();
    for seed in 1..=3 {
        let (s, gain) = nac_from_zero_gain(&boxed, seed);
        let k = Matrix::from_row_major(1, 4, gain.clone()).unwrap();
        let radius = boxed.lqr().scaled_radius(&k).unwrap();
        assert_eq!(s.final_policy_stable, Some(radius < 1.0), "seed {seed}: {s:?}, radius {radius}");
        if radius >= 1.0 {
            assert!(
                matches!(&s.reason, Termination::Diverged(r) if r.contains("unstable")),
                "seed {seed}: an unstable final gain {gain:?} (radius {radius}) ended {:?}",
                s.reason
            );
            assert!(s.clone().into_result().is_err());
        } else {
            assert!(s.reason.is_ok_end(), "seed {seed}: {:?}", s.reason);
        }
    }
    // the same start without the box diverges on its own (a state blows up)
    let (s, _) = nac_from_zero_gain(boxed.lqr(), 1);
    assert!(matches!(s.reason, Termination::Diverged(_)), "{:?}", s.reason);
}

trait OkEnd {
    fn is_ok_end(&self) -> bool;
}
impl OkEnd for Termination {
    fn is_ok_end(&self) -> bool {
        !matches!(self, Termination::Diverged(_) | Termination::Error(_))
    }
}

/// A stable learned gain is reported stable, and the run keeps its budget's termination.
#[test]
fn a_stable_final_policy_keeps_its_termination_and_says_it_is_stable() {
    let env = CartPoleLinear::peters2003();
    let k_star = env.lqr().optimal().unwrap().k;
    let k0: Vec<f64> = k_star.as_slice().iter().map(|k| 0.9 * k).collect();
    let policy = LinearGaussian::new(4, 1, &k0, &[0.5], SigmaParam::nc2008()).unwrap();
    let mut nac = Nac::new(NacParams::default(), &env, policy, default_quadratic_basis(&env)).unwrap();
    let s = run(&mut nac, &env, &mut Pcg64::new(5, 1), Budget::steps(20_000));
    assert_eq!(s.final_policy_stable, Some(true), "{s:?}");
    assert!(s.reason.is_ok_end(), "{:?}", s.reason);
    // no oracle (the nonlinear cart-pole): nothing is claimed
    let nl = CartPoleNonlinear::peters2003();
    let policy = LinearGaussian::new(4, 1, &k0, &[0.5], SigmaParam::nc2008()).unwrap();
    let mut nac = Nac::new(NacParams::default(), &nl, policy, default_quadratic_basis(&nl)).unwrap();
    let s = run(&mut nac, &nl, &mut Pcg64::new(5, 1), Budget::steps(2_000));
    assert_eq!(s.final_policy_stable, None);
}

/// The default basis takes its scale from the environment's start distribution: 0.1 on
/// the cart-pole (a start state's RMS), 1 on an LQR started at `N(0, I)`.
#[test]
fn the_default_basis_scale_is_the_environments_state_scale() {
    let cp = CartPoleLinear::peters2003();
    assert!((cp.state_scale().unwrap() - 0.1).abs() < 1e-15, "{:?}", cp.state_scale());
    let b = default_quadratic_basis(&cp);
    let mut phi = vec![0.0; b.dim()];
    b.eval(&[0.1, 0.0, 0.0, 0.0], &mut phi);
    assert!((phi[0] - 1.0).abs() < 1e-12, "(x0/scale)² = {} for x0 = 0.1", phi[0]);
    let m = |v: f64| Matrix::from_diag(&[v, v]);
    let mut p = LqrParams::new(m(0.9), m(1.0), m(1.0), m(1.0), 0.9);
    p.s0 = Some(m(1.0));
    let lqr = Lqr::new(p).unwrap();
    assert!((lqr.state_scale().unwrap() - 1.0).abs() < 1e-15, "{:?}", lqr.state_scale());
}

/// A one-dimensional task with `γ = 1` that never terminates: geometric rollouts run to
/// their cap.
struct Undiscounted;
impl Environment for Undiscounted {
    fn state_dim(&self) -> usize {
        1
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn discount(&self) -> f64 {
        1.0
    }
    fn reset<R: Rng + ?Sized>(&self, _rng: &mut R, x: &mut [f64]) {
        x[0] = 1.0;
    }
    fn step<R: Rng + ?Sized>(&self, x: &[f64], u: &[f64], _rng: &mut R, x_next: &mut [f64]) -> Step {
        x_next[0] = 0.5 * x[0] + 0.1 * u[0];
        Step { reward: -(x[0] * x[0]), terminated: false, truncated: false }
    }
}

/// `EpisodicNac` with its defaults at `γ = 1` used to run 400 000 steps (40 rollouts of the
/// 10⁴-step cap) against `Budget::steps(20_000)`: the budget was checked only between
/// updates. The update is now refused before it starts, with a message naming the batch's
/// size and the budget; and a batch that fits overruns the budget by less than one batch.
#[test]
fn a_step_budget_is_never_overrun_by_more_than_one_batch() {
    let env = Undiscounted;
    let policy = || LinearGaussian::new(1, 1, &[0.0], &[1.0], SigmaParam::nc2008()).unwrap();
    let mut e = EpisodicNac::new(EpisodicNacParams::default(), &env, policy()).unwrap();
    let s = run(&mut e, &env, &mut Pcg64::new(1, 1), Budget::steps(20_000));
    assert_eq!(s.steps, 0, "{s:?}");
    match &s.reason {
        Termination::Error(AlgoError::InvalidHyperparameter { name: "rollouts_per_update", reason }) => {
            assert!(reason.contains("20000") && reason.contains("400000"), "{reason}")
        }
        other => panic!("ran {} steps against a budget of 20 000: {other:?}", s.steps),
    }
    // fixed horizons of 50 steps, 10 rollouts: 500 steps per batch
    for budget in [499, 500, 1200, 20_000] {
        let params = EpisodicNacParams {
            critic: EpisodicNacCriticConfig { horizon: Horizon::Fixed(50), baseline: true },
            rollouts_per_update: Some(10),
            ..EpisodicNacParams::default()
        };
        let mut e = EpisodicNac::new(params, &env, policy()).unwrap();
        let s = run(&mut e, &env, &mut Pcg64::new(1, 1), Budget::steps(budget));
        if budget < 500 {
            assert!(matches!(s.reason, Termination::Error(_)) && s.steps == 0, "{budget}: {s:?}");
        } else {
            assert!(s.steps >= budget && s.steps < budget + 500, "{budget}: {s:?}");
        }
    }
}

/// `Termination` reads as a sentence, `into_result` turns a failed run into an `Err`.
#[test]
fn terminations_read_as_sentences_and_failures_become_errors() {
    assert_eq!(Termination::StepBudget.to_string(), "the run used up its step budget");
    let d = Termination::Diverged("the state left |x| ≤ 1e6".into());
    assert_eq!(d.to_string(), "the run diverged: the state left |x| ≤ 1e6");
    let e = Termination::Error(AlgoError::InvalidHyperparameter { name: "alpha", reason: "is NaN".into() });
    assert!(e.to_string().starts_with("the run failed with an error: ") && e.to_string().contains("alpha"));
    let summary = |reason| RunSummary { reason, steps: 1, updates: 1, final_policy_stable: None };
    assert!(summary(Termination::StepBudget).into_result().is_ok());
    assert!(matches!(summary(d).into_result(), Err(AlgoError::Diverged { .. })));
    assert!(matches!(summary(e).into_result(), Err(AlgoError::InvalidHyperparameter { name: "alpha", .. })));
}
