//! Numerical faults, each injected on purpose: a singular critic, an unstable closed loop,
//! a σ at its bound, states that blow up, and a user environment that returns NaN. Each must
//! be detected and reported by name (a typed error or a diagnostic), and the learner's
//! parameters must never turn into NaN silently.

use nac::algo::actor_critic::{ActorCritic, ActorCriticParams};
use nac::algo::bradtke::{BradtkeLearner, BradtkeParams};
use nac::algo::convergence::ConvergenceTest;
use nac::algo::episodic_nac::{EpisodicNac, EpisodicNacCriticConfig, EpisodicNacParams};
use nac::algo::lstd_q::{CriticSolver, LstdQ, LstdQConfig, Next};
use nac::algo::nac::{Nac, NacParams, NacUpdate};
use nac::algo::reinforce::{
    Baseline, Estimator, Horizon, PolicyGradientAscent, PolicyGradientEstimatorConfig, PolicyGradientParams,
};
use nac::algo::sarsa::{Sarsa, SarsaParams};
use nac::algo::true_gradient::{AscentKind, ExactAscent, ExactAscentParams};
use nac::algo::{AlgoError, Budget, Executor, Learner, StepRule, Termination, run};
use nac::env::{DiscreteMdp, EnvError, Environment, Lqr, LqrParams, Step};
use nac::linalg::{LinalgError, Matrix};
use nac::policy::{Basis, GibbsTabular, LinearGaussian, Policy, QuadraticBasis, SigmaParam};
use rand::Rng;
use rand_pcg::Pcg64;
use std::cell::Cell;

fn one(v: f64) -> Matrix {
    Matrix::from_diag(&[v])
}

/// `x' = x + u`, `Q = 1`, `R = 0.1`, `γ = 0.9`, `x₀ ~ N(0, 1)`.
fn scalar_lqr() -> Lqr {
    let mut p = LqrParams::new(one(1.0), one(1.0), one(1.0), one(0.1), 0.9);
    p.s0 = Some(one(1.0));
    Lqr::new(p).unwrap()
}

/// NAC with the given critic and test, the fixed step `α = 0.1` and every other default (the
/// critic's `γ` is the environment's, 0.9 here).
fn nac_params(solver: CriticSolver, convergence: ConvergenceTest) -> NacParams {
    NacParams { solver, convergence, ..NacParams::fixed(0.1) }
}

/// The learner of the scalar-LQR tests.
type ScalarNac<B> = Nac<LinearGaussian, B>;

fn gaussian(k: f64, sigma: f64, param: SigmaParam) -> LinearGaussian {
    LinearGaussian::new(1, 1, &[k], &[sigma], param).unwrap()
}

fn assert_finite(theta: &[f64]) {
    assert!(theta.iter().all(|v| v.is_finite()), "parameters turned non-finite: {theta:?}");
}

/// A basis whose features are all zero: the critic's value block of `A` is zero.
#[derive(Debug, Clone)]
struct ZeroBasis;

impl Basis for ZeroBasis {
    fn input_dim(&self) -> usize {
        1
    }
    fn dim(&self) -> usize {
        2
    }
    fn eval(&self, _x: &[f64], out: &mut [f64]) {
        out.fill(0.0);
    }
}

#[test]
fn a_singular_critic_is_reported_by_name() {
    // the critic alone: an all-zero system is singular, a typed error, not ±inf
    let mut critic =
        LstdQ::new(2, 2, LstdQConfig { gamma: 0.9, lambda: 0.0, solver: CriticSolver::Exact { ridge: 0.0 } })
            .unwrap();
    for _ in 0..10 {
        critic.observe(&[0.0, 0.0], &[0.0, 0.0], 1.0, Next::Continue(&[0.0, 0.0])).unwrap();
    }
    assert!(matches!(critic.solve(), Err(AlgoError::Critic(LinalgError::Singular { .. }))));
    assert!(!critic.is_solved());
    assert_finite(critic.natural_gradient());

    // inside NAC: a zero value basis never yields a solvable critic; the actor never moves
    // and the failed solves are counted, so the stall is visible
    let lqr = scalar_lqr();
    let policy = gaussian(-0.3, 0.5, SigmaParam::Direct);
    let params = nac_params(CriticSolver::Exact { ridge: 0.0 }, ConvergenceTest::nc2008(20));
    let mut nac = Nac::new(params, &lqr, policy, ZeroBasis).unwrap();
    let s = run(&mut nac, &lqr, &mut Pcg64::new(1, 1), Budget::steps(500));
    assert_eq!((s.reason, s.updates), (Termination::StepBudget, 0));
    assert!(nac.failed_solves() > 400, "failed solves {}", nac.failed_solves());
    assert_eq!(nac.policy().params(), &[-0.3, 0.5]);

    // an ill-conditioned critic is diagnosed: a quadratic basis on states of scale 1e-4 (the
    // spec's warning; here σ = 1e-4 keeps them there) gives a condition estimate far above
    // 1e8 at the first update
    let policy = gaussian(-0.3, 1e-4, SigmaParam::Direct);
    let params = nac_params(CriticSolver::Exact { ridge: 0.0 }, ConvergenceTest::Every { n: 100 });
    let mut p = LqrParams::new(one(1.0), one(1.0), one(1.0), one(0.1), 0.9);
    p.s0 = Some(one(1e-8));
    let tiny = Lqr::new(p).unwrap();
    let mut nac = Nac::new(params, &tiny, policy, QuadraticBasis::new(1, 1.0).unwrap()).unwrap();
    let mut condition = 0.0;
    let summary = Executor::new(Budget::steps(100))
        .observe_every(1, |_: &ScalarNac<QuadraticBasis>, d: &NacUpdate| {
            condition = d.critic_condition;
            true
        })
        .run(&mut nac, &tiny, &mut Pcg64::new(2, 1));
    assert!(summary.updates > 0, "{summary:?}");
    assert!(condition > 1e8, "condition estimate {condition:e}");
    assert_finite(nac.policy().params());

    // with the opt-in limit the same system is refused by name at every solve: the actor
    // never moves and the refusals are counted as failed solves
    let policy = gaussian(-0.3, 1e-4, SigmaParam::Direct);
    let limited = NacParams { max_condition: 1e6, ..params };
    let mut nac = Nac::new(limited, &tiny, policy, QuadraticBasis::new(1, 1.0).unwrap()).unwrap();
    let s = run(&mut nac, &tiny, &mut Pcg64::new(2, 1), Budget::steps(300));
    assert_eq!((s.reason, s.updates), (Termination::StepBudget, 0));
    assert!(nac.failed_solves() >= 2, "failed solves {}", nac.failed_solves());
    assert_eq!(nac.policy().params(), &[-0.3, 1e-4]);
    let mut critic = nac.critic().clone();
    match critic.solve() {
        Err(AlgoError::Critic(LinalgError::IllConditioned { what, condition, limit })) => {
            assert_eq!((what, limit), ("LSTD-Q critic", 1e6));
            assert!(condition > 1e6);
        }
        other => panic!("expected IllConditioned, got {other:?}"),
    }
}

#[test]
fn an_unstable_closed_loop_has_minus_infinite_return() {
    let lqr = scalar_lqr();
    let k = one(0.5); // x' = 1.5 x: sqrt(0.9)·1.5 > 1
    match lqr.evaluate(&k, &[0.3]) {
        Err(EnvError::UnstablePolicy { scaled_radius }) => assert!(scaled_radius >= 1.0, "{scaled_radius}"),
        other => panic!("expected UnstablePolicy, got {other:?}"),
    }
    let j = lqr.expected_return(&k, &[0.3]).unwrap();
    assert_eq!(j, f64::NEG_INFINITY);
    // the boundary itself and a huge gain are unstable too, never NaN
    let edge = 1.0 / 0.9f64.sqrt() - 1.0;
    for g in [edge, 1e150, -1e150] {
        assert_eq!(lqr.expected_return(&one(g), &[0.3]).unwrap(), f64::NEG_INFINITY, "gain {g}");
    }
    // exact ascent from an unstable gain ends as diverged, with J = −∞
    let mut asc = ExactAscent::new(
        ExactAscentParams::new(AscentKind::Vanilla, 0.01),
        &lqr,
        gaussian(0.5, 0.3, SigmaParam::Direct),
    )
    .unwrap();
    let out = run(&mut asc, &lqr, &mut Pcg64::new(0, 0), Budget::updates(10_000));
    assert!(matches!(out.reason, Termination::Diverged(_)), "{out:?}");
    assert_eq!(asc.expected_return(&lqr).unwrap(), f64::NEG_INFINITY);
    assert_finite(asc.policy().params());
    // and a step too large to stay stable is caught at once
    let mut asc = ExactAscent::new(
        ExactAscentParams::new(AscentKind::Vanilla, 1e3),
        &lqr,
        gaussian(-0.5, 0.3, SigmaParam::Direct),
    )
    .unwrap();
    let out = run(&mut asc, &lqr, &mut Pcg64::new(0, 0), Budget::updates(10_000));
    assert!(matches!(out.reason, Termination::Diverged(_)), "{out:?}");
    assert_finite(asc.policy().params());
}

#[test]
fn a_sigma_at_its_bound_is_projected_and_reported() {
    let lqr = scalar_lqr();
    let sp = SigmaParam::Bounded { sigma_min: 0.1, eta_max: 2.0 };
    let policy = gaussian(-0.3, 0.25, sp);
    let params = NacParams {
        step: StepRule::Fixed { alpha: 5.0 },
        ..nac_params(CriticSolver::Recursive { delta: 1e-8 }, ConvergenceTest::Every { n: 200 })
    };
    let mut nac = Nac::new(params, &lqr, policy, QuadraticBasis::new(1, 1.0).unwrap()).unwrap();
    let mut projected = 0;
    let s = Executor::new(Budget { max_steps: 20_000, max_updates: 40, min_step_norm: 0.0 })
        .observe_every(1, |n: &ScalarNac<QuadraticBasis>, d: &NacUpdate| {
            projected += usize::from(d.projected);
            assert_finite(n.policy().params());
            true
        })
        .run(&mut nac, &lqr, &mut Pcg64::new(3, 1));
    assert_eq!(s.reason, Termination::UpdateBudget, "{s:?}");
    assert!(projected > 0, "σ never reached its bound");
    let eta = nac.policy().params()[1];
    assert_eq!(eta, 2.0, "η = {eta} should sit on its bound η_max = 2");
    assert!((nac.policy().sigma(0) - sp.sigma_range().0).abs() < 1e-15);
}

#[test]
fn states_that_blow_up_end_the_run_as_diverged() {
    let lqr = scalar_lqr();
    let policy = gaussian(2.0, 0.1, SigmaParam::Direct); // x' = 3x
    let params = NacParams {
        max_state_norm: 1e4,
        ..nac_params(CriticSolver::Recursive { delta: 1e-6 }, ConvergenceTest::Every { n: usize::MAX })
    };
    let mut nac = Nac::new(params, &lqr, policy, QuadraticBasis::new(1, 1.0).unwrap()).unwrap();
    let s = run(&mut nac, &lqr, &mut Pcg64::new(4, 1), Budget::steps(100_000));
    match &s.reason {
        Termination::Diverged(reason) => assert!(reason.contains("max_state_norm"), "{reason}"),
        other => panic!("expected Diverged, got {other:?}"),
    }
    assert!(s.steps < 50, "{s:?}");
    assert_finite(nac.policy().params());
    // without a norm limit the state overflows: reported as a non-finite state, not NaN
    let params = NacParams {
        max_state_norm: f64::MAX,
        ..nac_params(CriticSolver::Recursive { delta: 1e-6 }, ConvergenceTest::Every { n: usize::MAX })
    };
    let policy = gaussian(2.0, 0.1, SigmaParam::Direct);
    let mut nac = Nac::new(params, &lqr, policy, QuadraticBasis::new(1, 1.0).unwrap()).unwrap();
    let s = run(&mut nac, &lqr, &mut Pcg64::new(4, 1), Budget::steps(100_000));
    assert!(
        matches!(&s.reason, Termination::Error(AlgoError::NonFinite { .. }) | Termination::Diverged(_)),
        "{s:?}"
    );
    assert_finite(nac.policy().params());
}

/// What a faulty user environment corrupts, and after how many steps.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fault {
    Reward,
    NextState,
    StartState,
}

/// A user's environment wrapping an LQR (or an MDP) that turns NaN after `after` steps.
struct Faulty<E> {
    inner: E,
    fault: Fault,
    after: usize,
    steps: Cell<usize>,
}

impl<E> Faulty<E> {
    fn new(inner: E, fault: Fault, after: usize) -> Self {
        Self { inner, fault, after, steps: Cell::new(0) }
    }
}

impl<E: Environment> Environment for Faulty<E> {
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
        if self.fault == Fault::StartState && self.steps.get() >= self.after {
            x[0] = f64::NAN;
        }
    }
    fn step<R: Rng + ?Sized>(&self, x: &[f64], u: &[f64], rng: &mut R, x_next: &mut [f64]) -> Step {
        let mut s = self.inner.step(x, u, rng, x_next);
        self.steps.set(self.steps.get() + 1);
        if self.steps.get() > self.after {
            match self.fault {
                Fault::Reward => s.reward = f64::NAN,
                Fault::NextState => x_next[0] = f64::NAN,
                Fault::StartState => s.truncated = true, // force resets, which then go bad
            }
        }
        s
    }
    fn discrete_sizes(&self) -> Option<(usize, usize)> {
        self.inner.discrete_sizes()
    }
}

/// A policy over more actions (or fewer states) than a discrete MDP is refused by every
/// learner's constructor, also through the wrappers, instead of stepping a wrong row of the
/// transition table or panicking.
#[test]
fn a_policy_that_does_not_fit_a_discrete_mdp_is_refused_by_every_learner() {
    use nac::env::Restarting;
    use nac::policy::OneHotBasis;
    let mdp = DiscreteMdp::two_state(0.9).unwrap();
    let wrapped = Restarting::discounted(Faulty::new(mdp.clone(), Fault::Reward, usize::MAX)).unwrap();
    let is_mismatch = |e: &AlgoError| matches!(e, AlgoError::DimensionMismatch { .. });
    for (policy, what) in [
        (GibbsTabular::uniform(2, 3).unwrap(), "policy actions vs environment actions |A|"),
        (GibbsTabular::uniform(1, 2).unwrap(), "policy states vs environment states |S|"),
    ] {
        let params = nac_params(CriticSolver::Exact { ridge: 1e-6 }, ConvergenceTest::Every { n: 10 });
        let e = Nac::new(params, &wrapped, policy.clone(), OneHotBasis::new(2).unwrap()).err().unwrap();
        assert!(matches!(e, AlgoError::DimensionMismatch { what: w, .. } if w == what), "nac: {e}");
        let params = PolicyGradientParams {
            estimator: PolicyGradientEstimatorConfig {
                estimator: Estimator::Reinforce,
                baseline: Baseline::None,
                horizon: Horizon::Fixed(10),
            },
            alpha: 0.1,
            normalized: true,
            rollouts_per_update: 2,
        };
        let e = PolicyGradientAscent::new(params, &wrapped, policy.clone()).err().unwrap();
        assert!(is_mismatch(&e), "policy gradient: {e}");
        let params = EpisodicNacParams {
            critic: EpisodicNacCriticConfig { horizon: Horizon::Fixed(10), baseline: true },
            step: StepRule::Fixed { alpha: 0.1 },
            rollouts_per_update: Some(10),
        };
        let e = EpisodicNac::new(params, &wrapped, policy.clone()).err().unwrap();
        assert!(is_mismatch(&e), "episodic NAC: {e}");
    }
    // a continuous policy on a discrete MDP
    let params = nac_params(CriticSolver::Exact { ridge: 1e-6 }, ConvergenceTest::Every { n: 10 });
    let e = Nac::new(params, &mdp, gaussian(0.0, 1.0, SigmaParam::Direct), OneHotBasis::new(2).unwrap())
        .err()
        .unwrap();
    assert!(matches!(e, AlgoError::DimensionMismatch { found: 0, .. }), "{e}");
    // the tabular learners take their table sizes from the environment: a policy of other
    // sizes is refused at construction
    let e = ActorCritic::new(ActorCriticParams::default(), &wrapped, GibbsTabular::uniform(2, 3).unwrap())
        .err()
        .unwrap();
    assert!(is_mismatch(&e), "actor-critic: {e}");
    // and a learner built for other sizes (2 × 3, 3 × 2) refuses the environment at the first step
    let garnet = |n, m| DiscreteMdp::garnet(n, m, 2, 0.9, &mut Pcg64::new(1, 1)).unwrap();
    let mut ac =
        ActorCritic::new(ActorCriticParams::default(), &garnet(2, 3), GibbsTabular::uniform(2, 3).unwrap())
            .unwrap();
    assert!(is_mismatch(&ac.step(&wrapped, &mut Pcg64::new(1, 1)).unwrap_err()));
    let mut sarsa = Sarsa::new(SarsaParams::default(), &garnet(3, 2)).unwrap();
    assert!(is_mismatch(&sarsa.step(&wrapped, &mut Pcg64::new(1, 1)).unwrap_err()));
    // through the learner interface too
    let mut rng = Pcg64::new(1, 1);
    assert!(is_mismatch(&Learner::next_update(&mut ac, &wrapped, &mut rng, usize::MAX).unwrap_err()));
    assert!(is_mismatch(&Learner::next_update(&mut sarsa, &wrapped, &mut rng, usize::MAX).unwrap_err()));
    // what fits runs
    let params = nac_params(CriticSolver::Exact { ridge: 1e-6 }, ConvergenceTest::Every { n: 10 });
    assert!(
        Nac::new(params, &mdp, GibbsTabular::uniform(2, 2).unwrap(), OneHotBasis::new(2).unwrap()).is_ok()
    );
}

/// A clone starts with a fresh step count (the fault fires `after` steps of the clone).
impl<E: Clone> Clone for Faulty<E> {
    fn clone(&self) -> Self {
        Self { inner: self.inner.clone(), fault: self.fault, after: self.after, steps: Cell::new(0) }
    }
}

fn non_finite_name(e: &AlgoError) -> &'static str {
    match e {
        AlgoError::NonFinite { what } => what,
        AlgoError::Policy(nac::policy::PolicyError::NonFinite { what, .. }) => what,
        other => panic!("expected a NonFinite error, got {other:?}"),
    }
}

#[test]
fn a_user_environment_returning_nan_is_named_for_every_learner() {
    for (fault, names) in [
        (Fault::Reward, &["reward"][..]),
        (Fault::NextState, &["next state", "critic features", "score", "state"][..]),
        (Fault::StartState, &["start state", "critic features", "score", "state"][..]),
    ] {
        let check = |who: &str, e: &AlgoError| {
            let what = non_finite_name(e);
            assert!(names.iter().any(|n| what.contains(n)), "{who}, {fault:?}: unexpected quantity {what:?}");
        };
        // NAC
        let env = Faulty::new(scalar_lqr(), fault, 30);
        let params = nac_params(CriticSolver::Recursive { delta: 1e-6 }, ConvergenceTest::Every { n: 10 });
        let mut nac = Nac::new(
            params,
            &env,
            gaussian(-0.3, 0.5, SigmaParam::Log),
            QuadraticBasis::new(1, 1.0).unwrap(),
        )
        .unwrap();
        let s = run(&mut nac, &env, &mut Pcg64::new(5, 1), Budget::steps(1_000));
        match &s.reason {
            Termination::Error(e) => check("nac", e),
            other => panic!("nac, {fault:?}: expected an error, got {other:?}"),
        }
        assert_finite(nac.policy().params());

        // REINFORCE / GPOMDP
        let env = Faulty::new(scalar_lqr(), fault, 30);
        let params = PolicyGradientParams {
            estimator: PolicyGradientEstimatorConfig {
                estimator: Estimator::Gpomdp,
                baseline: Baseline::VarianceOptimal,
                horizon: Horizon::Geometric { max_steps: 100 },
            },
            alpha: 0.01,
            normalized: false,
            rollouts_per_update: 10,
        };
        let mut pg = PolicyGradientAscent::new(params, &env, gaussian(-0.3, 0.5, SigmaParam::Log)).unwrap();
        let mut rng = Pcg64::new(6, 1);
        let e = (0..100)
            .find_map(|_| Learner::next_update(&mut pg, &env, &mut rng, usize::MAX).err())
            .expect("policy gradient: NaN not detected");
        check("policy_gradient", &e);
        assert_finite(pg.policy().params());

        // episodic NAC
        let env = Faulty::new(scalar_lqr(), fault, 30);
        let params = EpisodicNacParams {
            critic: EpisodicNacCriticConfig {
                horizon: Horizon::Geometric { max_steps: 100 },
                baseline: true,
            },
            step: StepRule::Fixed { alpha: 0.01 },
            rollouts_per_update: Some(10),
        };
        let mut en = EpisodicNac::new(params, &env, gaussian(-0.3, 0.5, SigmaParam::Log)).unwrap();
        let mut rng = Pcg64::new(7, 1);
        let e = (0..100)
            .find_map(|_| Learner::next_update(&mut en, &env, &mut rng, usize::MAX).err())
            .expect("episodic NAC: NaN not detected");
        check("episodic_nac", &e);
        assert_finite(en.policy().params());

        // Bradtke
        let env = Faulty::new(scalar_lqr(), fault, 30);
        let params =
            BradtkeParams { samples_per_iteration: 20, rollout_length: 10, ..BradtkeParams::default() };
        let mut b = BradtkeLearner::new(params, &env, &[-0.3]).unwrap();
        let mut rng = Pcg64::new(8, 1);
        let e = (0..10)
            .find_map(|_| Learner::next_update(&mut b, &env, &mut rng, usize::MAX).err())
            .expect("bradtke: NaN not detected");
        check("bradtke", &e);
        assert_finite(b.gain());
    }

    // the tabular learners (a NaN reward; their states are indices): the run ends with the
    // typed error
    let mdp = DiscreteMdp::two_state(0.9).unwrap();
    let env = Faulty::new(mdp.clone(), Fault::Reward, 30);
    let mut ac =
        ActorCritic::new(ActorCriticParams::default(), &env, GibbsTabular::uniform(2, 2).unwrap()).unwrap();
    let s = run(&mut ac, &env, &mut Pcg64::new(9, 1), Budget::steps(1_000));
    match &s.reason {
        Termination::Error(e) => assert_eq!(non_finite_name(e), "reward"),
        other => panic!("actor-critic: expected an error, got {other:?}"),
    }
    assert_finite(ac.policy().params());
    let env = Faulty::new(mdp, Fault::Reward, 30);
    let mut sarsa = Sarsa::new(SarsaParams::default(), &env).unwrap();
    let s = run(&mut sarsa, &env, &mut Pcg64::new(10, 1), Budget::steps(1_000));
    match &s.reason {
        Termination::Error(e) => assert_eq!(non_finite_name(e), "reward"),
        other => panic!("SARSA: expected an error, got {other:?}"),
    }
    assert_finite(sarsa.q());
}
