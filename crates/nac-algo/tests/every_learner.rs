//! Every learner of the crate trained through one generic function, [`train`], on a fitting
//! environment, and its result checked against the environment's exact oracle.
//!
//! The point is the interface: one `Learner` trait, one `Executor`, one `Termination`, for
//! NAC, episodic NAC, exact vanilla and natural ascent, REINFORCE, GPOMDP, Sutton's
//! actor-critic, ε-soft SARSA, the exact tabular natural gradient and Bradtke's Q-learning.

use nac_algo::prelude::*;
use nac_algo::tabular_natural::policy_table;
use nac_env::prelude::*;
use nac_policy::prelude::*;

/// The one generic path: runs `learner` on `env` under the executor within `budget`,
/// counting the updates an observer sees, and returns the summary.
fn train<E: ?Sized, L: Learner<E>>(learner: &mut L, env: &E, budget: Budget, seed: u128) -> RunSummary {
    let mut seen = 0;
    let summary = Executor::new(budget)
        .observe_every(1, |_: &L, u: &L::Update| {
            seen += 1;
            // every update reports a finite step (or none, for the one-transition learners)
            u.step_norm().is_none_or(f64::is_finite)
        })
        .run(learner, env, &mut Pcg64::new(seed, 99));
    assert_eq!(seen, summary.updates, "the observer saw every update");
    assert_eq!(learner.progress().updates, summary.updates);
    summary
}

fn scalar_lqr(gamma: f64) -> Lqr {
    let m = |v: f64| Matrix::from_diag(&[v]);
    let mut p = LqrParams::new(m(1.0), m(1.0), m(1.0), m(0.1), gamma);
    p.s0 = Some(m(1.0));
    Lqr::new(p).unwrap()
}

/// `(J* − J(K, σ)) / |J*|` of a linear-Gaussian policy, σ as given.
fn gap(lqr: &Lqr, gain: &[f64], sigma: &[f64]) -> f64 {
    let opt = lqr.optimal().unwrap();
    let k = Matrix::from_row_major(lqr.m(), lqr.n(), gain.to_vec()).unwrap();
    (opt.j - lqr.expected_return(&k, sigma).unwrap()) / opt.j.abs()
}

fn tabular_gap<P: Policy>(mdp: &DiscreteMdp, policy: &P) -> f64 {
    let (n, m) = (mdp.n_states(), mdp.n_actions());
    let j = mdp.evaluate(&policy_table(policy, n, m).unwrap()).unwrap().j;
    let opt = mdp.optimal().unwrap().j;
    (opt - j) / opt.abs()
}

#[test]
fn nac_with_the_defaults() {
    let lqr = scalar_lqr(0.9);
    let pi = LinearGaussian::new(1, 1, &[0.0], &[1.0], SigmaParam::nc2008()).unwrap();
    let mut l = Nac::new(NacParams::default(), &lqr, pi, QuadraticBasis::new(1, 1.0).unwrap()).unwrap();
    let s = train(&mut l, &lqr, Budget::steps(20_000), 1);
    assert_eq!(s.reason, Termination::StepBudget);
    let g = gap(&lqr, l.policy().gain(), &[0.0]);
    assert!(g < 1e-6, "NAC: gap {g}");
}

#[test]
fn episodic_nac() {
    // a near-fixed start: episodic NAC regresses whole-rollout returns, whose variance a
    // random start dominates
    let m = |v: f64| Matrix::from_diag(&[v]);
    let mut p = LqrParams::new(m(1.0), m(1.0), m(0.5), m(0.05), 0.95);
    p.mu0 = Some(vec![0.3]);
    p.s0 = Some(m(1e-4));
    let lqr = Lqr::new(p).unwrap();
    let pi = LinearGaussian::new(1, 1, &[-0.1], &[0.9], SigmaParam::nc2008()).unwrap();
    let params = EpisodicNacParams {
        critic: EpisodicNacCriticConfig { horizon: Horizon::Fixed(200), baseline: true },
        step: StepRule::Fixed { alpha: 0.3 },
        rollouts_per_update: Some(20),
    };
    let mut l = EpisodicNac::new(params, &lqr, pi).unwrap();
    let s = train(&mut l, &lqr, Budget::updates(100), 2);
    assert_eq!(s.reason, Termination::UpdateBudget);
    let g = gap(&lqr, l.policy().gain(), &[0.0]);
    assert!(g < 0.01, "episodic NAC: gap {g}");
}

#[test]
fn exact_vanilla_and_natural_ascent() {
    let lqr = scalar_lqr(0.9);
    for kind in [AscentKind::Vanilla, AscentKind::Natural] {
        let pi = LinearGaussian::new(1, 1, &[-0.2], &[0.5], SigmaParam::nc2008()).unwrap();
        let mut l = ExactAscent::new(ExactAscentParams::new(kind, 0.5), &lqr, pi).unwrap();
        // (σ sits on its floor, where its gradient does not vanish: no convergence by norm)
        let s = train(&mut l, &lqr, Budget::updates(5_000), 3);
        assert_eq!(s.reason, Termination::UpdateBudget, "{kind:?}");
        assert_eq!(s.steps, 0, "the exact learners take no environment step");
        let g = gap(&lqr, Learner::<Lqr>::policy(&l).gain(), &[0.0]);
        assert!(g < 1e-6, "{kind:?}: gap {g}");
    }
}

#[test]
fn reinforce_and_gpomdp() {
    let lqr = scalar_lqr(0.9);
    for estimator in [Estimator::Reinforce, Estimator::Gpomdp] {
        let pi = LinearGaussian::new(1, 1, &[-0.1], &[0.5], SigmaParam::Log).unwrap();
        let g0 = gap(&lqr, &[-0.1], &[0.0]);
        let mut params = PolicyGradientParams { alpha: 0.05, rollouts_per_update: 50, ..Default::default() };
        params.estimator.estimator = estimator;
        let mut l = PolicyGradientAscent::new(params, &lqr, pi).unwrap();
        let s = train(&mut l, &lqr, Budget::updates(100), 4);
        assert_eq!(s.reason, Termination::UpdateBudget);
        let g = gap(&lqr, l.policy().gain(), &[0.0]);
        // vanilla gradients are slow (the paper's point): at least a tenfold improvement
        assert!(g < 0.1 * g0, "{estimator:?}: gap {g0} -> {g}");
    }
}

#[test]
fn bradtke_q_learning() {
    let lqr = scalar_lqr(0.9);
    let params = BradtkeParams { samples_per_iteration: 50, rollout_length: 20, ..Default::default() };
    let mut l = BradtkeLearner::new(params, &lqr, &[-0.2]).unwrap();
    let s = train(&mut l, &lqr, Budget::updates(50), 5);
    assert_eq!(s.reason, Termination::GainSettled);
    let g = gap(&lqr, l.gain(), &[0.0]);
    assert!(g < 1e-9, "Bradtke: gap {g}");
}

#[test]
fn the_tabular_learners() {
    let mdp = DiscreteMdp::two_state(0.9).unwrap();
    let (n, m) = (mdp.n_states(), mdp.n_actions());
    let optimal = mdp.optimal().unwrap().actions;
    let r_max = mdp.rewards().iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let v0 = r_max / (1.0 - mdp.discount());
    let decay = |initial: f64| Schedule::Decaying { initial, tau: 1e4, power: 0.6, floor: 0.0 };

    let params = ActorCriticParams {
        actor_step: decay(0.1),
        critic_step: decay(0.5),
        restart_probability: 0.1,
        ..Default::default()
    };
    let mut ac = ActorCritic::new(params, &mdp, GibbsTabular::uniform(n, m).unwrap()).unwrap();
    ac.set_values(&vec![v0; n]).unwrap();
    let s = train(&mut ac, &mdp, Budget::steps(100_000), 6);
    assert_eq!((s.reason, s.steps, s.updates), (Termination::StepBudget, 100_000, 100_000));
    assert_eq!(ac.greedy_actions(), optimal, "actor-critic");
    assert!(tabular_gap(&mdp, ac.policy()) < 0.02);

    let params = SarsaParams {
        step: decay(0.5),
        temperature: Schedule::Decaying { initial: 1.0, tau: 2e3, power: 1.0, floor: 0.002 },
        restart_probability: 0.1,
        ..Default::default()
    };
    let mut sarsa = Sarsa::with_q(params, &mdp, &vec![v0; n * m]).unwrap();
    let s = train(&mut sarsa, &mdp, Budget::steps(100_000), 7);
    assert_eq!(s.reason, Termination::StepBudget);
    assert_eq!(sarsa.greedy_actions(), optimal, "SARSA");
    assert!(tabular_gap(&mdp, sarsa.policy()) < 0.02);

    let garnet = DiscreteMdp::garnet(8, 3, 3, 0.9, &mut Pcg64::new(1, 1)).unwrap();
    let (n, m) = (garnet.n_states(), garnet.n_actions());
    let mut tn =
        TabularNatural::new(TabularNaturalParams::default(), &garnet, GibbsTabular::uniform(n, m).unwrap())
            .unwrap();
    // α = 1 is soft policy iteration: the gap falls like 1/t (0.21 at the uniform start,
    // 0.0097 after 20 updates, 0.0031 after 40), and the policy sharpens until, past ~40
    // updates on this GARNET, its all-action matrix is too ill-conditioned to solve
    let s = train(&mut tn, &garnet, Budget::updates(30), 8);
    assert_eq!((s.reason, s.steps), (Termination::UpdateBudget, 0));
    let g = tabular_gap(&garnet, Learner::<DiscreteMdp>::policy(&tn));
    assert!(g < 0.01, "tabular natural gradient: gap {g}");
}
