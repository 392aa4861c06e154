//! No heap allocation inside the per-step loops (issue 7).
//!
//! A counting global allocator counts the allocations (`alloc`, `alloc_zeroed`, `realloc`)
//! made by the current thread while a closure runs; the test harness's other threads do not
//! disturb the count. Every learner, environment and policy is built first (building
//! allocates), then its per-step work is run for many steps with the counter armed and the
//! count must be zero. `the_counter_sees_an_allocation` shows that the check can fail.

use nac::algo::convergence::{ConvergenceMonitor, ConvergenceTest};
use nac::algo::lstd_q::{CriticSolver, LstdQ, LstdQConfig, Next};
use nac::algo::nac::{Nac, NacConfig, StepEvent};
use nac::env::{CartPoleLinear, CartPoleNonlinear, DiscreteMdp, Environment, Lqr, LqrParams};
use nac::linalg::{Matrix, RecursiveInverse, lu_solve_in_place};
use nac::policy::{Basis, EpsilonSoft, GibbsTabular, LinearGaussian, Policy, QuadraticBasis, SigmaParam};
use rand_pcg::Pcg64;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::hint::black_box;

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

/// The system allocator, counting the current thread's allocations while armed.
struct Counting;

fn note_allocation() {
    // `try_with`: the allocator can run while thread-locals are being torn down
    let _ = ARMED.try_with(|armed| {
        if armed.get() {
            COUNT.with(|c| c.set(c.get() + 1));
        }
    });
}

// SAFETY: every call is forwarded unchanged to `System`, which upholds `GlobalAlloc`'s
// contract; the counting touches only const-initialized thread-locals (no allocation, no
// re-entrancy).
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_allocation();
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Number of heap allocations `f` makes on this thread.
fn allocations_in<T>(f: impl FnOnce() -> T) -> (usize, T) {
    COUNT.with(|c| c.set(0));
    ARMED.with(|a| a.set(true));
    let out = f();
    ARMED.with(|a| a.set(false));
    (COUNT.with(|c| c.get()), out)
}

fn assert_no_allocation<T>(what: &str, f: impl FnOnce() -> T) -> T {
    let (n, out) = allocations_in(f);
    assert_eq!(n, 0, "{what}: {n} heap allocation(s) inside the per-step loop");
    out
}

#[test]
fn the_counter_sees_an_allocation() {
    let (n, v) = allocations_in(|| black_box(Vec::<f64>::with_capacity(16)));
    assert!(n >= 1, "Vec::with_capacity was not counted");
    drop(v);
    let (n, _) = allocations_in(|| black_box(vec![1.0f64; 3].len()));
    assert!(n >= 1, "vec! was not counted");
    let (n, _) = allocations_in(|| black_box(format!("{}", 1.5)).len());
    assert!(n >= 1, "format! was not counted");
    // and the helper fails on it
    let caught = std::panic::catch_unwind(|| assert_no_allocation("a Box", || black_box(Box::new(1u64))));
    assert!(caught.is_err(), "assert_no_allocation accepted an allocation");
    // arithmetic alone is not counted
    let (n, _) = allocations_in(|| black_box((0..100).map(|i| i as f64).sum::<f64>()));
    assert_eq!(n, 0);
}

/// The Fig. 2 learner of the performance target (d = 16).
fn cartpole_nac(solver: CriticSolver, noise_sd: f64) -> Nac<CartPoleLinear, LinearGaussian, QuadraticBasis> {
    let env = CartPoleLinear::peters2003().with_noise_sd(noise_sd).unwrap();
    let k_star = env.lqr().optimal().unwrap().k;
    let k0: Vec<f64> = k_star.as_slice().iter().zip([1.3, 0.8, 1.2, 0.7]).map(|(k, f)| k * f).collect();
    let policy = LinearGaussian::new(4, 1, &k0, &[0.7], SigmaParam::nc2008()).unwrap();
    let config = NacConfig {
        alpha: 30.0,
        beta: 0.0,
        critic: LstdQConfig { gamma: env.discount(), lambda: 0.0, solver },
        // with noise the critic needs ≈2 000 samples per update (reproduction spec)
        convergence: ConvergenceTest::nc2008(if noise_sd > 0.0 { 2000 } else { 200 }),
        ..NacConfig::default()
    };
    Nac::new(env, policy, QuadraticBasis::new(4, 0.1).unwrap(), config).unwrap()
}

#[test]
fn nac_with_the_recursive_critic_never_allocates() {
    for noise in [0.0, 0.001] {
        let mut nac = cartpole_nac(CriticSolver::Recursive { delta: 1e-12 }, noise);
        let mut rng = Pcg64::new(42, 1);
        // every step, actor updates, forgetting and truncation resets included
        let updates = assert_no_allocation("NAC (recursive critic)", || {
            let mut updates = 0;
            for _ in 0..20_000 {
                if let StepEvent::Update(_) = nac.step(&mut rng).unwrap() {
                    updates += 1;
                }
            }
            updates
        });
        assert!(updates > 0, "the loop must include actor updates");
    }
}

#[test]
fn nac_with_the_exact_critic_never_allocates_between_updates() {
    // The exact critic solves by the allocation-free in-place LU at every armed step. At an
    // actor update its diagnostic condition number (`LstdQ::condition_estimate`, an O(d³)
    // faer LU, documented as allocating) is computed once: those steps are counted apart.
    let mut nac = cartpole_nac(CriticSolver::Exact { ridge: 1e-9 }, 0.0);
    let mut rng = Pcg64::new(42, 1);
    let (mut samples, mut updates) = (0, 0);
    for _ in 0..20_000 {
        let (n, event) = allocations_in(|| nac.step(&mut rng).unwrap());
        match event {
            StepEvent::Sample => {
                assert_eq!(n, 0, "NAC (exact critic): a sample step allocated");
                samples += 1;
            }
            StepEvent::Update(_) => updates += 1,
        }
    }
    assert!(samples > 10_000 && updates > 0);
}

#[test]
fn critics_never_allocate() {
    for solver in [CriticSolver::Recursive { delta: 1e-3 }, CriticSolver::Exact { ridge: 1e-9 }] {
        let (nv, nw) = (11, 5);
        let mut critic = LstdQ::new(nv, nw, LstdQConfig { gamma: 0.95, lambda: 0.7, solver }).unwrap();
        let phi: Vec<Vec<f64>> =
            (0..8).map(|k| (0..nv).map(|i| ((i * 7 + k) as f64).sin()).collect()).collect();
        let psi: Vec<Vec<f64>> =
            (0..8).map(|k| (0..nw).map(|i| ((i * 3 + k) as f64).cos()).collect()).collect();
        assert_no_allocation("LSTD-Q observe + solve + forget", || {
            for t in 0..2_000 {
                let next = match t % 50 {
                    0 => Next::Terminated,
                    25 => Next::Truncated(&phi[(t + 1) % 8]),
                    _ => Next::Continue(&phi[(t + 1) % 8]),
                };
                critic.observe(&phi[t % 8], &psi[t % 8], 0.1, next).unwrap();
                if t > 100 {
                    critic.solve().unwrap();
                    black_box(critic.natural_gradient());
                }
                if t % 500 == 499 {
                    critic.forget(0.5).unwrap();
                }
            }
        });
    }
    let mut inv = RecursiveInverse::new(16, 1.0).unwrap();
    let (u, v) = (vec![0.1; 16], vec![0.2; 16]);
    let mut x = vec![0.0; 16];
    assert_no_allocation("Sherman-Morrison update and solve", || {
        for _ in 0..100 {
            inv.rank_one_update(&u, &v).unwrap();
            inv.solve_into(&u, &mut x);
        }
        black_box(inv.condition_estimate())
    });
    let a0: Vec<f64> = (0..256).map(|i| if i % 17 == 0 { 16.0 } else { (i as f64).sin() }).collect();
    let (mut a, mut b) = (a0.clone(), vec![1.0; 16]);
    assert_no_allocation("in-place LU", || {
        for _ in 0..100 {
            a.copy_from_slice(&a0);
            b.fill(1.0);
            lu_solve_in_place(&mut a, &mut b, 16).unwrap();
        }
    });
}

#[test]
fn the_convergence_test_never_allocates() {
    let deg = std::f64::consts::PI / 180.0;
    for test in [ConvergenceTest::nc2008(10), ConvergenceTest::Window { epsilon: deg, h: 5, min_samples: 0 }]
    {
        let mut m = ConvergenceMonitor::new(test, 5).unwrap();
        assert_no_allocation("convergence monitor", || {
            for t in 0..1_000 {
                let a = (t % 7) as f64 * 0.001;
                if m.observe(&[a.cos(), a.sin(), 0.3, -0.2, 0.1], t) {
                    m.reset();
                }
            }
        });
    }
}

/// Steps `env` under `u = k·x` (one action) for many steps, resetting on truncation.
fn assert_env_steps_allocation_free<E: Environment>(what: &str, env: &E, k: &[f64]) {
    let n = env.state_dim();
    let mut rng = Pcg64::new(7, 7);
    let (mut x, mut x_next, mut u) = (vec![0.0; n], vec![0.0; n], vec![0.0; env.action_dim()]);
    assert_no_allocation(what, || {
        env.reset(&mut rng, &mut x);
        for _ in 0..10_000 {
            u[0] = k.iter().zip(&x).map(|(a, b)| a * b).sum();
            let st = env.step(&x, &u, &mut rng, &mut x_next);
            if st.truncated || st.terminated {
                env.reset(&mut rng, &mut x);
            } else {
                std::mem::swap(&mut x, &mut x_next);
            }
        }
    });
}

#[test]
fn environment_steps_never_allocate() {
    let cp = CartPoleLinear::peters2003().with_noise_sd(0.001).unwrap();
    let k = cp.lqr().optimal().unwrap().k.into_vec();
    assert_env_steps_allocation_free("linear cart-pole with noise", &cp, &k);
    assert_env_steps_allocation_free("linear cart-pole", &CartPoleLinear::peters2003(), &k);
    let non = CartPoleNonlinear::peters2003().with_noise_sd(0.001).unwrap();
    assert_env_steps_allocation_free("nonlinear cart-pole with noise", &non, &k);
    // LQRs of the unrolled shapes (n = 1, 2, 4) and of the general path (n = 3, 6)
    for n in [1, 2, 3, 4, 6] {
        let mut p = LqrParams::new(
            Matrix::identity(n).scaled(0.9),
            Matrix::from_row_major(n, 1, vec![0.3; n]).unwrap(),
            Matrix::identity(n),
            Matrix::from_diag(&[0.1]),
            0.95,
        );
        p.w = Some(Matrix::identity(n).scaled(0.01));
        p.s0 = Some(Matrix::identity(n));
        let lqr = Lqr::new(p).unwrap();
        assert_env_steps_allocation_free("LQR with noise", &lqr, &vec![-0.5; n]);
    }
    let mdp = DiscreteMdp::garnet(30, 3, 4, 0.9, &mut Pcg64::new(1, 2)).unwrap();
    let mut rng = Pcg64::new(3, 4);
    let (mut x, mut x_next) = ([0.0], [0.0]);
    assert_no_allocation("discrete MDP", || {
        mdp.reset(&mut rng, &mut x);
        for t in 0..10_000 {
            let st = mdp.step(&x, &[(t % 3) as f64], &mut rng, &mut x_next);
            if st.terminated {
                mdp.reset(&mut rng, &mut x);
            } else {
                x = x_next;
            }
        }
    });
}

/// `sample`, `score`, `log_prob` and `all_action_fisher` of `policy` at the states `xs`.
fn assert_policy_allocation_free<P: Policy>(what: &str, policy: &P, xs: &[Vec<f64>]) {
    let mut rng = Pcg64::new(5, 5);
    let mut u = vec![0.0; policy.action_dim()];
    let mut psi = vec![0.0; policy.num_params()];
    let mut fisher = vec![0.0; policy.num_params() * policy.num_params()];
    assert_no_allocation(what, || {
        for t in 0..2_000 {
            let x = &xs[t % xs.len()];
            policy.sample(x, &mut rng, &mut u);
            policy.score(x, &u, &mut psi);
            black_box(policy.log_prob(x, &u));
            if t % 10 == 0 {
                policy.all_action_fisher(x, &mut fisher);
            }
        }
    });
}

#[test]
fn policies_and_bases_never_allocate() {
    let states: Vec<Vec<f64>> =
        (0..5).map(|k| (0..4).map(|i| 0.05 * ((i + k) as f64).sin()).collect()).collect();
    for param in [SigmaParam::Direct, SigmaParam::Log, SigmaParam::nc2008()] {
        let mut pi = LinearGaussian::new(4, 1, &[5.7, 11.3, -82.1, -21.6], &[0.5], param).unwrap();
        assert_policy_allocation_free("linear-Gaussian policy", &pi, &states);
        let theta = pi.params().to_vec();
        let mut projected = theta.clone();
        assert_no_allocation("linear-Gaussian set_params / project_params", || {
            for _ in 0..100 {
                pi.project_params(&mut projected);
                pi.set_params(&theta).unwrap();
            }
        });
    }
    let tabular: Vec<Vec<f64>> = (0..10).map(|s| vec![s as f64]).collect();
    let theta: Vec<f64> = (0..30).map(|i| (i as f64 * 0.37).sin()).collect();
    assert_policy_allocation_free(
        "tabular Gibbs policy",
        &GibbsTabular::new(10, 3, &theta).unwrap(),
        &tabular,
    );
    assert_policy_allocation_free(
        "epsilon-soft policy",
        &EpsilonSoft::new(10, 3, &theta, 0.2).unwrap(),
        &tabular,
    );
    let basis = QuadraticBasis::new(4, 0.1).unwrap();
    let mut phi = vec![0.0; basis.dim()];
    assert_no_allocation("quadratic basis", || {
        for x in states.iter().cycle().take(1_000) {
            basis.eval(x, &mut phi);
        }
    });
}

#[test]
fn tabular_learners_never_allocate_per_step() {
    use nac::algo::actor_critic::{ActorCritic, ActorCriticConfig};
    use nac::algo::sarsa::{Sarsa, SarsaConfig};
    let mdp = DiscreteMdp::garnet(20, 3, 4, 0.9, &mut Pcg64::new(8, 8)).unwrap();
    let mut ac =
        ActorCritic::new(ActorCriticConfig::default(), GibbsTabular::uniform(20, 3).unwrap(), 20, 3).unwrap();
    let mut rng = Pcg64::new(9, 9);
    assert_no_allocation("Sutton's actor-critic", || {
        for _ in 0..10_000 {
            black_box(ac.step(&mdp, &mut rng).unwrap());
        }
    });
    let mut sarsa = Sarsa::new(SarsaConfig::default(), 20, 3).unwrap();
    assert_no_allocation("epsilon-soft SARSA", || {
        for _ in 0..10_000 {
            black_box(sarsa.step(&mdp, &mut rng).unwrap());
        }
    });
}

/// The batch learners (REINFORCE/GPOMDP ascent, episodic NAC) return their estimate in a
/// fresh `Vec` once per update; their rollout loops must not allocate per step. So the
/// allocations of one update must not grow with the rollout length.
#[test]
fn batch_learners_allocate_per_update_not_per_step() {
    use nac::algo::episodic_nac::{EpisodicNac, EpisodicNacConfig, EpisodicNacLearnerConfig};
    use nac::algo::reinforce::{
        Baseline, Estimator, Horizon, PolicyGradientAscent, PolicyGradientAscentConfig, PolicyGradientConfig,
    };
    let cp = CartPoleLinear::peters2003();
    let k = cp.lqr().optimal().unwrap().k.into_vec();
    let policy = || LinearGaussian::new(4, 1, &k, &[0.3], SigmaParam::nc2008()).unwrap();
    let per_update = |steps: usize| {
        let horizon = Horizon::Fixed(steps);
        let mut rng = Pcg64::new(10, 10);
        let mut vanilla = PolicyGradientAscent::new(
            PolicyGradientAscentConfig {
                estimator: PolicyGradientConfig {
                    estimator: Estimator::Gpomdp,
                    baseline: Baseline::VarianceOptimal,
                    horizon,
                },
                learning_rate: 1e-6,
                normalized: false,
                rollouts_per_update: 10,
            },
            &cp,
            policy(),
        )
        .unwrap();
        vanilla.step(&cp, &mut rng).unwrap(); // first update: lazily sized buffers, if any
        let (a, _) = allocations_in(|| vanilla.step(&cp, &mut rng).unwrap());
        let mut episodic = EpisodicNac::new(
            EpisodicNacLearnerConfig {
                critic: EpisodicNacConfig { horizon, baseline: true },
                learning_rate: 1e-6,
                rollouts_per_update: 20,
            },
            &cp,
            policy(),
        )
        .unwrap();
        episodic.step(&cp, &mut rng).unwrap();
        let (b, _) = allocations_in(|| episodic.step(&cp, &mut rng).unwrap());
        (a, b)
    };
    let (short, long) = (per_update(20), per_update(400));
    assert_eq!(short, long, "allocations per update grow with the rollout length (short, long)");
}

/// Bradtke's Q-learning solves its least-squares system once per policy-iteration step; its
/// sampling loop must not allocate per step, so the allocations of one iteration must not
/// grow with the number of samples per iteration.
#[test]
fn bradtke_allocates_per_iteration_not_per_step() {
    use nac::algo::bradtke::{BradtkeConfig, BradtkeLearner};
    let cp = CartPoleLinear::peters2003();
    let k = cp.lqr().optimal().unwrap().k.into_vec();
    let per_iteration = |samples: usize| {
        let config = BradtkeConfig {
            samples_per_iteration: samples,
            feature_scales: Some(vec![0.1, 0.1, 0.1, 0.1, 1.0]),
            ..BradtkeConfig::default()
        };
        let mut learner = BradtkeLearner::new(config, &cp, &k).unwrap();
        let mut rng = Pcg64::new(12, 12);
        learner.iterate(&cp, &mut rng).unwrap(); // first iteration: lazily sized buffers, if any
        allocations_in(|| learner.iterate(&cp, &mut rng).unwrap()).0
    };
    let (short, long) = (per_iteration(200), per_iteration(2_000));
    assert_eq!(short, long, "allocations per iteration grow with the samples per iteration");
}
