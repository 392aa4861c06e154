//! No heap allocation inside the per-step loops (issue 7).
//!
//! A counting global allocator counts the allocations (`alloc`, `alloc_zeroed`, `realloc`)
//! made by the current thread while a closure runs; the test harness's other threads do not
//! disturb the count. Every learner, environment and policy is built first (building
//! allocates), then its per-step work is run for many steps with the counter armed and the
//! count must be zero. `the_counter_sees_an_allocation` shows that the check can fail.
//!
//! The NAC loops are counted from their very first step: nothing in [`Nac`] is sized lazily,
//! so no warm-up is excluded, and each test also asserts that several actor updates (with
//! their condition estimate, projection, `set_params` and forgetting) fell inside the counted
//! window, so it cannot pass by never reaching the update code. The batch learners
//! (REINFORCE, GPOMDP, episodic NAC, Bradtke) return fresh vectors once per update; for them
//! the count of one update must not depend on the number of steps in it. A whole run of NAC
//! through the [`Executor`](nac::algo::Executor) allocates only a constant (its boxed
//! observers), whatever the number of steps.

use nac::algo::convergence::{ConvergenceMonitor, ConvergenceTest};
use nac::algo::lstd_q::{CriticSolver, LstdQ, LstdQConfig, Next};
use nac::algo::nac::{Nac, NacParams, NacUpdate, StepEvent};
use nac::algo::{Budget, Executor, Learner, StepRule, Termination};
use nac::env::{CartPoleLinear, CartPoleNonlinear, DiscreteMdp, Environment, Lqr, LqrParams, Restarting};
use nac::linalg::lstsq::MinNormWorkspace;
use nac::linalg::{Matrix, RecursiveInverse, lu_invert_in_place, lu_solve_in_place};
use nac::policy::{
    Basis, ConcatBasis, EpsilonSoft, FourierBasis, GaussianRbfBasis, GibbsLinear, GibbsTabular,
    LinearGaussian, OneHotActionFeatures, OneHotBasis, Policy, PolynomialBasis, QuadraticBasis, SelectBasis,
    SigmaParam,
};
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

/// The Fig. 2 learner of the performance target (d = 16) on its cart-pole, with NC-2008's
/// one-step test.
fn cartpole_nac(
    solver: CriticSolver,
    noise_sd: f64,
) -> (CartPoleLinear, Nac<LinearGaussian, QuadraticBasis>) {
    // with noise the critic needs ≈2 000 samples per update (reproduction spec)
    cartpole_nac_with(solver, noise_sd, ConvergenceTest::nc2008(if noise_sd > 0.0 { 2000 } else { 200 }))
}

/// [`cartpole_nac`] with another convergence test.
fn cartpole_nac_with(
    solver: CriticSolver,
    noise_sd: f64,
    convergence: ConvergenceTest,
) -> (CartPoleLinear, Nac<LinearGaussian, QuadraticBasis>) {
    let env = CartPoleLinear::peters2003().with_noise_sd(noise_sd).unwrap();
    let k_star = env.lqr().optimal().unwrap().k;
    let k0: Vec<f64> = k_star.as_slice().iter().zip([1.3, 0.8, 1.2, 0.7]).map(|(k, f)| k * f).collect();
    let policy = LinearGaussian::new(4, 1, &k0, &[0.7], SigmaParam::nc2008()).unwrap();
    // the fixed step α = 30 (the old default rule); the critic's γ is the environment's
    let params = NacParams { beta: 0.0, lambda: 0.0, solver, convergence, ..NacParams::fixed(30.0) };
    let nac = Nac::new(params, &env, policy, QuadraticBasis::new(4, 0.1).unwrap()).unwrap();
    (env, nac)
}

/// Steps `nac` on `env` `steps` times from its current state with the counter armed; asserts
/// that nothing was allocated and that at least `min_updates` actor updates happened in the
/// counted window.
fn assert_nac_allocation_free<E: Environment, P: Policy, B: Basis>(
    what: &str,
    nac: &mut Nac<P, B>,
    env: &E,
    seed: u128,
    steps: usize,
    min_updates: usize,
) {
    let mut rng = Pcg64::new(seed, 1);
    let before = nac.updates();
    let (n, events) = allocations_in(|| {
        let mut updates = 0;
        for _ in 0..steps {
            match nac.step(env, &mut rng) {
                Ok(StepEvent::Update(_)) => updates += 1,
                Ok(StepEvent::Sample) => {}
                Err(e) => return Err(e),
            }
        }
        Ok(updates)
    });
    let updates = events.unwrap_or_else(|e| panic!("{what}: the learner failed: {e}"));
    assert_eq!(n, 0, "{what}: {n} heap allocation(s) in {steps} steps with {updates} actor updates");
    assert_eq!(nac.updates() - before, updates);
    assert!(
        updates >= min_updates,
        "{what}: only {updates} actor update(s) in the counted window (need {min_updates}): vacuous"
    );
    eprintln!("{what}: 0 allocations in {steps} steps, {updates} actor updates");
}

#[test]
fn nac_on_the_cartpole_never_allocates_with_either_critic() {
    // recursive: every step, actor updates (with their rebuilds), forgetting and truncation
    // resets; exact: the allocation-free LU at every armed step and, at each actor update,
    // the condition estimate by the in-place LU inverse
    for (what, solver) in [
        ("NAC (recursive critic)", CriticSolver::Recursive { delta: 1e-12 }),
        ("NAC (exact critic)", CriticSolver::Exact { ridge: 1e-9 }),
    ] {
        for noise in [0.0, 0.001] {
            let (env, mut nac) = cartpole_nac(solver, noise);
            let min = if noise > 0.0 { 3 } else { 10 };
            assert_nac_allocation_free(what, &mut nac, &env, 42, 20_000, min);
        }
    }
}

#[test]
fn nac_with_the_default_params_never_allocates() {
    // the defaults: the KL-bounded step (its Fisher estimate every step), and on a two-input
    // system the advantage residual features in the critic
    let (env, _) = cartpole_nac(CriticSolver::Recursive { delta: 1e-12 }, 0.0);
    let k_star = env.lqr().optimal().unwrap().k;
    let policy = LinearGaussian::new(4, 1, k_star.as_slice(), &[0.7], SigmaParam::nc2008()).unwrap();
    let mut nac = Nac::new(NacParams::default(), &env, policy, QuadraticBasis::new(4, 0.1).unwrap()).unwrap();
    assert_nac_allocation_free("NAC defaults on the cart-pole", &mut nac, &env, 5, 5_000, 5);
    let mut p = LqrParams::new(
        Matrix::from_rows(&[vec![0.9, 0.1], vec![0.0, 0.8]]).unwrap(),
        Matrix::from_rows(&[vec![0.3, 0.1], vec![0.2, 0.5]]).unwrap(),
        Matrix::identity(2),
        Matrix::from_rows(&[vec![0.2, 0.05], vec![0.05, 0.1]]).unwrap(),
        0.9,
    );
    p.s0 = Some(Matrix::identity(2));
    let lqr = Lqr::new(p).unwrap();
    let policy = LinearGaussian::new(2, 2, &[0.0; 4], &[1.0, 1.0], SigmaParam::nc2008()).unwrap();
    assert_eq!(policy.num_advantage_residuals(), 1);
    let mut nac = Nac::new(NacParams::default(), &lqr, policy, QuadraticBasis::new(2, 1.0).unwrap()).unwrap();
    assert_eq!(nac.critic().num_residuals(), 1);
    assert_nac_allocation_free("NAC defaults on a two-input LQR", &mut nac, &lqr, 6, 5_000, 5);
}

#[test]
fn nac_with_the_window_convergence_test_never_allocates() {
    let deg = std::f64::consts::PI / 180.0;
    let window = ConvergenceTest::Window { epsilon: deg, h: 10, min_samples: 200 };
    for solver in [CriticSolver::Recursive { delta: 1e-12 }, CriticSolver::Exact { ridge: 1e-9 }] {
        let (env, mut nac) = cartpole_nac_with(solver, 0.0, window);
        assert_nac_allocation_free("NAC (window test, h = 10)", &mut nac, &env, 42, 20_000, 5);
    }
}

/// NAC's params with the minimum-norm critic: Section 4's tabular setup (the critic's `γ` is
/// the MDP's, 0.9).
fn min_norm_params(convergence: ConvergenceTest) -> NacParams {
    NacParams {
        beta: 0.0,
        lambda: 0.0,
        solver: CriticSolver::MinNorm { rcond: 1e-10 },
        convergence,
        rebuild_every: 0,
        max_state_norm: 1e9,
        ..NacParams::fixed(0.5)
    }
}

#[test]
fn nac_with_the_min_norm_critic_never_allocates_on_discrete_mdps() {
    // Section 4 (xtask reproduce sec4): GARNET(8, 3, 3), tabular Gibbs, one-hot values, the
    // minimum-norm critic solving by SVD at every step, an actor update every 2 000 samples
    let mdp = DiscreteMdp::garnet(8, 3, 3, 0.9, &mut Pcg64::new(4, 4)).unwrap();
    let (n, m) = (mdp.n_states(), mdp.n_actions());
    let uniform = || GibbsTabular::uniform(n, m).unwrap();
    let one_hot = || OneHotBasis::new(n).unwrap();
    let every = |n| ConvergenceTest::Every { n };
    let mut nac = Nac::new(min_norm_params(every(2_000)), &mdp, uniform(), one_hot()).unwrap();
    assert_nac_allocation_free("NAC (min-norm critic), GARNET as in sec4", &mut nac, &mdp, 8, 20_000, 10);
    // the same on the `Restarting` wrapper (restart with probability 1 − γ, truncations)
    let restarting = Restarting::discounted(mdp.clone()).unwrap();
    let mut nac = Nac::new(min_norm_params(every(500)), &restarting, uniform(), one_hot()).unwrap();
    assert_nac_allocation_free(
        "NAC (min-norm critic), Restarting GARNET",
        &mut nac,
        &restarting,
        9,
        10_000,
        20,
    );
    // the window test instead of the fixed batch: the critic then solves (an SVD) at every
    // step from 21 samples before the test is armed
    let window = ConvergenceTest::Window { epsilon: std::f64::consts::PI / 180.0, h: 20, min_samples: 300 };
    let mut nac = Nac::new(min_norm_params(window), &restarting, uniform(), one_hot()).unwrap();
    assert_nac_allocation_free(
        "NAC (min-norm critic, solving every step), Restarting GARNET",
        &mut nac,
        &restarting,
        9,
        10_000,
        5,
    );
    // the linear Gibbs policy over one-hot action features of the one-hot basis (the tabular
    // softmax, action-major) and of a polynomial basis of the state index
    let tabular = GibbsLinear::zeros(OneHotActionFeatures::new(one_hot(), m).unwrap()).unwrap();
    let mut nac = Nac::new(min_norm_params(every(500)), &restarting, tabular, one_hot()).unwrap();
    assert_nac_allocation_free(
        "NAC (min-norm critic), GibbsLinear/one-hot",
        &mut nac,
        &restarting,
        10,
        10_000,
        20,
    );
    let poly = || PolynomialBasis::new(1, 2, n as f64).unwrap();
    let linear = GibbsLinear::zeros(OneHotActionFeatures::new(poly(), m).unwrap()).unwrap();
    let mut nac = Nac::new(min_norm_params(every(500)), &restarting, linear, poly()).unwrap();
    assert_nac_allocation_free(
        "NAC (min-norm critic), GibbsLinear/polynomial",
        &mut nac,
        &restarting,
        11,
        10_000,
        20,
    );
}

/// The cart-pole's quadratic basis (11 features).
fn quad() -> QuadraticBasis {
    QuadraticBasis::new(4, 0.1).unwrap()
}

/// `inner` over the pole's angle and angular velocity `(θ, θ̇)` of a cart-pole state.
fn angle<B: Basis>(inner: B) -> SelectBasis<B> {
    SelectBasis::new(inner, 4, &[2, 3]).unwrap()
}

#[path = "../crates/nac-algo/examples/nonlinear_cartpole/setup.rs"]
mod setup;

#[test]
fn nac_on_the_nonlinear_cartpole_never_allocates_with_any_basis() {
    // the setup of tests/nonlinear_cartpole.rs (exact critic with no ridge, so the first
    // solves after each update fail as singular, counted apart; `Restarting` wrapper)
    let env = Restarting::discounted(CartPoleNonlinear::peters2003()).unwrap();
    let k0 = setup::initial_gain(env.inner());
    let policy = || LinearGaussian::new(4, 1, &k0, &[0.7], SigmaParam::nc2008()).unwrap();
    let run = |what: &str, basis: &dyn Basis, ridge: f64| {
        let params = NacParams { solver: CriticSolver::Exact { ridge }, ..setup::nac_params() };
        let mut nac = Nac::new(params, &env, policy(), basis).unwrap();
        assert_nac_allocation_free(what, &mut nac, &env, 1, 6_000, 5);
    };
    // the quadratic basis plus 3 × 3 RBFs over (θ, θ̇): Concat + Select + RBF, boxed
    let rbf = setup::value_basis(setup::ValueBasis::QuadraticPlusRbf);
    run("nonlinear cart-pole, quadratic + RBF (setup.rs)", &*rbf, 0.0);
    // the Fourier basis has its own constant feature, collinear with the quadratic one: a
    // small ridge keeps the exact critic solvable
    let fourier = FourierBasis::new(&[-0.3, -1.0], &[0.3, 1.0], 3).unwrap();
    run("nonlinear cart-pole, quadratic + Fourier", &ConcatBasis::new(quad(), angle(fourier)).unwrap(), 1e-6);
    run("nonlinear cart-pole, polynomial of degree 2", &PolynomialBasis::new(4, 2, 0.1).unwrap(), 0.0);
}

#[test]
fn critics_never_allocate() {
    for solver in [
        CriticSolver::Recursive { delta: 1e-3 },
        CriticSolver::Exact { ridge: 1e-9 },
        CriticSolver::MinNorm { rcond: 1e-10 },
    ] {
        let (nv, nw) = (11, 5);
        let mut critic = LstdQ::new(nv, nw, LstdQConfig { gamma: 0.95, lambda: 0.7, solver }).unwrap();
        let phi: Vec<Vec<f64>> =
            (0..8).map(|k| (0..nv).map(|i| ((i * 7 + k) as f64).sin()).collect()).collect();
        let psi: Vec<Vec<f64>> =
            (0..8).map(|k| (0..nw).map(|i| ((i * 3 + k) as f64).cos()).collect()).collect();
        assert_no_allocation("LSTD-Q observe + solve + condition estimate + forget", || {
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
                    black_box(critic.condition_estimate());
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
    let (mut inv, mut perm) = (vec![0.0; 256], vec![0; 16]);
    assert_no_allocation("in-place LU solve and inverse", || {
        for _ in 0..100 {
            a.copy_from_slice(&a0);
            b.fill(1.0);
            lu_solve_in_place(&mut a, &mut b, 16).unwrap();
            a.copy_from_slice(&a0);
            lu_invert_in_place(&mut a, &mut inv, &mut perm, 16).unwrap();
        }
    });
    // the minimum-norm SVD solve, square (full rank and rank deficient) and rectangular
    let mut ws = MinNormWorkspace::new(16).unwrap();
    let mut deficient = a0.clone();
    for i in 0..16 {
        deficient[i * 16 + 15] = deficient[i * 16];
    }
    let mut x = vec![0.0; 16];
    let mut tall = MinNormWorkspace::with_shape(20, 6).unwrap();
    let (t, tb, mut tx) =
        ((0..120).map(|i| (i as f64 * 0.7).cos()).collect::<Vec<_>>(), vec![1.0; 20], [0.0; 6]);
    assert_no_allocation("minimum-norm least squares (SVD workspace)", || {
        for _ in 0..50 {
            assert_eq!(ws.solve(&a0, &b, 1e-10, &mut x).unwrap().rank, 16);
            assert_eq!(ws.solve(&deficient, &b, 1e-10, &mut x).unwrap().rank, 15);
            black_box(tall.solve(&t, &tb, 1e-10, &mut tx).unwrap());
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
    let one_hot = OneHotBasis::new(10).unwrap();
    let features = OneHotActionFeatures::new(one_hot, 3).unwrap();
    let gibbs_linear = GibbsLinear::new(features, &theta).unwrap();
    assert_policy_allocation_free("linear Gibbs policy (one-hot)", &gibbs_linear, &tabular);
    let poly_features = OneHotActionFeatures::new(PolynomialBasis::new(4, 2, 0.1).unwrap(), 3).unwrap();
    let mut gibbs_poly = GibbsLinear::zeros(poly_features).unwrap();
    assert_policy_allocation_free("linear Gibbs policy (polynomial)", &gibbs_poly, &states);
    let theta_poly = vec![0.1; gibbs_poly.num_params()];
    assert_no_allocation("linear Gibbs set_params", || {
        for _ in 0..100 {
            gibbs_poly.set_params(&theta_poly).unwrap();
        }
    });
    let rbf = GaussianRbfBasis::grid(&[-0.3, -1.0], &[0.3, 1.0], &[3, 3], true).unwrap();
    let fourier = FourierBasis::new(&[-0.3, -1.0], &[0.3, 1.0], 3).unwrap();
    let bases: [(&str, Box<dyn Basis>); 5] = [
        ("quadratic basis", Box::new(quad())),
        ("polynomial basis", Box::new(PolynomialBasis::new(4, 3, 0.1).unwrap())),
        ("Fourier basis", Box::new(FourierBasis::new(&[-1.0; 4], &[1.0; 4], 2).unwrap())),
        ("quadratic + selected RBF", Box::new(ConcatBasis::new(quad(), angle(rbf)).unwrap())),
        ("quadratic + selected Fourier", Box::new(ConcatBasis::new(quad(), angle(fourier)).unwrap())),
    ];
    for (what, basis) in &bases {
        let mut phi = vec![0.0; basis.dim()];
        assert_no_allocation(what, || {
            for x in states.iter().cycle().take(1_000) {
                basis.eval(x, &mut phi);
            }
        });
    }
    let mut phi = vec![0.0; 10];
    assert_no_allocation("one-hot basis", || {
        for x in tabular.iter().cycle().take(1_000) {
            one_hot.eval(x, &mut phi);
        }
    });
}

#[test]
fn tabular_learners_never_allocate_per_step() {
    use nac::algo::actor_critic::{ActorCritic, ActorCriticParams};
    use nac::algo::sarsa::{Sarsa, SarsaParams};
    let mdp = DiscreteMdp::garnet(20, 3, 4, 0.9, &mut Pcg64::new(8, 8)).unwrap();
    let mut ac =
        ActorCritic::new(ActorCriticParams::default(), &mdp, GibbsTabular::uniform(20, 3).unwrap()).unwrap();
    let mut rng = Pcg64::new(9, 9);
    assert_no_allocation("Sutton's actor-critic", || {
        for _ in 0..10_000 {
            black_box(ac.step(&mdp, &mut rng).unwrap());
        }
    });
    let mut sarsa = Sarsa::new(SarsaParams::default(), &mdp).unwrap();
    assert_no_allocation("epsilon-soft SARSA", || {
        for _ in 0..10_000 {
            black_box(sarsa.step(&mdp, &mut rng).unwrap());
        }
    });
    // and as learners, one transition per update, through the executor (no observer)
    let s = assert_no_allocation("Sutton's actor-critic, executor run", || {
        nac::algo::run(&mut ac, &mdp, &mut rng, Budget::steps(20_000))
    });
    assert_eq!((s.reason, s.steps), (Termination::StepBudget, 20_000));
    let s = assert_no_allocation("epsilon-soft SARSA, executor run", || {
        nac::algo::run(&mut sarsa, &mdp, &mut rng, Budget::steps(20_000))
    });
    assert_eq!((s.reason, s.steps), (Termination::StepBudget, 20_000));
}

/// A whole run of NAC through the executor: the loop itself allocates nothing (no observer:
/// zero allocations), and an observer costs a constant (its box and the executor's list of
/// observers), the same for 2 000 steps as for 20 000 with their actor updates.
#[test]
fn an_executor_run_of_nac_allocates_a_constant_not_per_step() {
    let solver = CriticSolver::Recursive { delta: 1e-12 };
    // A run ends with one stability check of the final gain (`Learner::final_radius`: an
    // eigenvalue problem, once per run, issue 23). Counted by a second route, the check
    // alone on the same gain must make every allocation the whole run makes.
    let unobserved = |steps: usize| {
        let (env, mut nac) = cartpole_nac(solver, 0.0);
        let (n, s) =
            allocations_in(|| nac::algo::run(&mut nac, &env, &mut Pcg64::new(42, 1), Budget::steps(steps)));
        assert_eq!((s.reason, s.steps), (Termination::StepBudget, steps));
        let gain = nac.policy().linear_gain().expect("a linear-Gaussian policy has a gain").to_vec();
        let (check, radius) = allocations_in(|| env.gain_radius(&gain));
        assert!(radius.is_some(), "the cart-pole has an oracle for the gain's stability");
        (n, check, s.updates)
    };
    let (n, check, updates) = unobserved(20_000);
    assert!(updates >= 10, "only {updates} actor updates in the counted run: vacuous");
    assert_eq!(
        n, check,
        "NAC executor run, no observer: {n} heap allocation(s), of which the end-of-run stability check \
         makes {check}: the rest are inside the per-step loop"
    );
    assert_eq!(unobserved(2_000).0, n, "the executor's allocations grow with the steps");
    let observed = |steps: usize| {
        let (env, mut nac) = cartpole_nac(solver, 0.0);
        let mut seen = 0;
        let (n, s) = allocations_in(|| {
            Executor::new(Budget::steps(steps))
                .observe_every(1, |_: &Nac<LinearGaussian, QuadraticBasis>, d: &NacUpdate| {
                    seen += 1;
                    black_box(d.w_norm).is_finite()
                })
                .run(&mut nac, &env, &mut Pcg64::new(42, 1))
        });
        assert_eq!((s.reason, s.steps, s.updates), (Termination::StepBudget, steps, seen));
        (n, seen)
    };
    let ((short, short_updates), (long, long_updates)) = (observed(2_000), observed(20_000));
    eprintln!(
        "NAC executor run with an observer: {short} allocations in 2 000 steps ({short_updates} updates), \
         {long} in 20 000 ({long_updates} updates)"
    );
    assert!(long_updates >= 10 && long_updates > short_updates, "{short_updates} vs {long_updates}: vacuous");
    assert_eq!(short, long, "the executor's allocations grow with the steps");
    assert!(
        long <= 2 + check,
        "{long} allocations: more than the observer's box and list and the end-of-run check"
    );
}

/// The batch learners (REINFORCE/GPOMDP ascent, episodic NAC) return their estimate in
/// fresh vectors once per update; their rollout loops must not allocate per step (nor per
/// rollout). So after a warm-up update (which may size buffers kept across calls) every
/// update must allocate the same number of times, whatever the number and length of its
/// rollouts.
#[test]
fn batch_learners_allocate_per_update_not_per_step() {
    use nac::algo::episodic_nac::{EpisodicNac, EpisodicNacCriticConfig, EpisodicNacParams};
    use nac::algo::reinforce::{
        Baseline, Estimator, Horizon, PolicyGradientAscent, PolicyGradientEstimatorConfig,
        PolicyGradientParams,
    };
    let cp = CartPoleLinear::peters2003();
    let k = cp.lqr().optimal().unwrap().k.into_vec();
    let policy = || LinearGaussian::new(4, 1, &k, &[0.3], SigmaParam::nc2008()).unwrap();
    // allocations of each of 5 updates after the warm-up (all equal), and the steps they took
    let vanilla = |estimator, baseline, horizon, rollouts| {
        let params = PolicyGradientParams {
            estimator: PolicyGradientEstimatorConfig { estimator, baseline, horizon },
            alpha: 1e-6,
            normalized: false,
            rollouts_per_update: rollouts,
        };
        let mut learner = PolicyGradientAscent::new(params, &cp, policy()).unwrap();
        let mut rng = Pcg64::new(10, 10);
        learner.next_update(&cp, &mut rng, usize::MAX).unwrap(); // warm-up: buffers kept across calls, if any
        let (mut counts, mut steps) = (Vec::new(), 0);
        for _ in 0..5 {
            let (n, it) = allocations_in(|| learner.next_update(&cp, &mut rng, usize::MAX).unwrap());
            counts.push(n);
            steps += it.update.expect("a batch learner updates at every call").estimate.steps;
        }
        assert_eq!(learner.updates(), 6);
        assert!(counts.iter().all(|&c| c == counts[0]), "{estimator:?}/{baseline:?}/{horizon:?}: {counts:?}");
        (counts[0], steps)
    };
    let geometric = |max_steps| Horizon::Geometric { max_steps };
    for (estimator, baseline) in [
        (Estimator::Reinforce, Baseline::None),
        (Estimator::Reinforce, Baseline::VarianceOptimal),
        (Estimator::Gpomdp, Baseline::None),
        (Estimator::Gpomdp, Baseline::VarianceOptimal),
    ] {
        let mut horizons = vec![(Horizon::Fixed(20), Horizon::Fixed(400))];
        // GPOMDP with the baseline keeps the batch's cumulative scores in buffers that grow
        // (between rollouts) whenever a batch is longer than every batch before it: with
        // random lengths that is per update, not per step, but not a constant count
        if (estimator, baseline) != (Estimator::Gpomdp, Baseline::VarianceOptimal) {
            // γ = 0.99: a geometric rollout lasts 100 steps on average; the short one is cut at 20
            horizons.push((geometric(20), geometric(5_000)));
        }
        for (short_h, long_h) in horizons {
            let (short, short_steps) = vanilla(estimator, baseline, short_h, 10);
            let (long, long_steps) = vanilla(estimator, baseline, long_h, 40);
            assert!(long_steps > 10 * short_steps, "{short_steps} vs {long_steps} steps: vacuous");
            eprintln!(
                "{estimator:?}/{baseline:?}: {short} allocations per update with {short_h:?} x 10 rollouts \
                 ({short_steps} steps in 5 updates), {long} with {long_h:?} x 40 ({long_steps} steps)"
            );
            assert_eq!(short, long, "{estimator:?}/{baseline:?}: allocations per update grow with the steps");
        }
    }
    let episodic = |steps: usize, rollouts| {
        let mut rng = Pcg64::new(10, 10);
        let mut learner = EpisodicNac::new(
            EpisodicNacParams {
                critic: EpisodicNacCriticConfig { horizon: Horizon::Fixed(steps), baseline: true },
                step: StepRule::Fixed { alpha: 1e-6 },
                rollouts_per_update: Some(rollouts),
            },
            &cp,
            policy(),
        )
        .unwrap();
        learner.next_update(&cp, &mut rng, usize::MAX).unwrap();
        let counts: Vec<usize> = (0..3)
            .map(|_| allocations_in(|| learner.next_update(&cp, &mut rng, usize::MAX).unwrap()).0)
            .collect();
        assert_eq!(learner.steps(), 4 * rollouts * steps);
        assert!(counts.iter().all(|&c| c == counts[0]), "episodic NAC: {counts:?}");
        counts[0]
    };
    let (short, long) = (episodic(20, 20), episodic(400, 40));
    eprintln!("episodic NAC: {short} allocations per update (20 x 20 steps), {long} (40 x 400)");
    assert_eq!(short, long, "episodic NAC: allocations per update grow with the steps");
}

/// Bradtke's Q-learning solves its least-squares system once per policy-iteration step; its
/// sampling loop must not allocate per step, so the allocations of one iteration must not
/// grow with the number of samples per iteration.
#[test]
fn bradtke_allocates_per_iteration_not_per_step() {
    use nac::algo::bradtke::{BradtkeLearner, BradtkeParams};
    let cp = CartPoleLinear::peters2003();
    let k = cp.lqr().optimal().unwrap().k.into_vec();
    let per_iteration = |samples: usize| {
        let params = BradtkeParams {
            samples_per_iteration: samples,
            feature_scales: Some(vec![0.1, 0.1, 0.1, 0.1, 1.0]),
            ..BradtkeParams::default()
        };
        let mut learner = BradtkeLearner::new(params, &cp, &k).unwrap();
        let mut rng = Pcg64::new(12, 12);
        // first iteration: lazily sized buffers, if any
        learner.next_update(&cp, &mut rng, usize::MAX).unwrap();
        allocations_in(|| learner.next_update(&cp, &mut rng, usize::MAX).unwrap()).0
    };
    let (short, long) = (per_iteration(200), per_iteration(2_000));
    assert_eq!(short, long, "allocations per iteration grow with the samples per iteration");
}

/// The planar arm's step (every N, via-point task) under the action-space primitive policy —
/// `sample`, `score`, `log_prob`, `all_action_fisher` and `ReachingTask::step` over whole
/// episodes — and the parameter-space `PrimitiveEpisode` step (one whole episode per call).
#[test]
fn arm_steps_and_primitive_policies_never_allocate() {
    use nac::env::{ReachParams, ReachingTask};
    use nac::policy::DmpParams;
    use nac_motor::{Gains, PrimitiveEpisode};
    for n in [1, 2, 7, 10] {
        let ep = PrimitiveEpisode::new(ReachParams::via_point(n), DmpParams::with_basis(5), Gains::default())
            .unwrap();
        let task: &ReachingTask = ep.task();
        let mut pi = ep.action_space_policy(0.02).unwrap();
        let theta: Vec<f64> = (0..ep.num_params()).map(|k| 0.05 * ((k % 7) as f64 - 3.0)).collect();
        pi.set_params(&theta).unwrap();
        let (dim, p) = (task.state_dim(), pi.num_params());
        let (mut x, mut x_next, mut u) = (vec![0.0; dim], vec![0.0; dim], vec![0.0; n]);
        let (mut psi, mut fisher) = (vec![0.0; p], vec![0.0; p * p]);
        let mut rng = Pcg64::new(8, n as u128);
        let mut steps = 0;
        assert_no_allocation("the arm under the primitive policy", || {
            for _ in 0..5 {
                task.reset(&mut rng, &mut x);
                loop {
                    pi.sample(&x, &mut rng, &mut u);
                    pi.score(&x, &u, &mut psi);
                    black_box(pi.log_prob(&x, &u));
                    if steps % 10 == 0 {
                        pi.all_action_fisher(&x, &mut fisher);
                    }
                    let st = task.step(&x, &u, &mut rng, &mut x_next);
                    steps += 1;
                    std::mem::swap(&mut x, &mut x_next);
                    if st.terminated {
                        break;
                    }
                }
            }
        });
        assert_eq!(steps, 5 * task.horizon(), "N = {n}: an episode ended early");
        let (mut y, mut y_next) = ([1.0], [0.0]);
        let total = assert_no_allocation("the parameter-space primitive episode", || {
            let mut total = 0.0;
            for _ in 0..5 {
                ep.reset(&mut rng, &mut y);
                total += ep.step(&y, &theta, &mut rng, &mut y_next).reward;
            }
            total
        });
        assert!(total.is_finite() && total > -nac::env::DIVERGENCE_PENALTY, "N = {n}: {total}");
    }
}

/// The parameter-space learners (issue 15) size every buffer at construction: a PoWER update
/// (its rollouts, the memory's ranking and compaction, the mean and σ steps) allocates
/// nothing, and neither does a CMA-ES generation between two eigendecompositions of `C`
/// (faer allocates its workspace in the decomposition, once every `eigen_interval`
/// generations: the count of a run is proportional to its decompositions, not to its
/// evaluations or steps). Checked on the one-step black box and on the cart-pole, whose
/// evaluations run up to 100 steps each.
#[test]
fn parameter_space_learners_never_allocate_per_evaluation() {
    use nac::algo::{CmaEs, CmaEsParams, Power, PowerParams};
    use nac::env::{BlackBox, TestFunction};
    use nac::policy::{GaussianParameters, SigmaMode};
    let bb = BlackBox::new(TestFunction::Rosenbrock, 6).unwrap().rotated(1);
    let cp = CartPoleLinear::peters2003();
    let mut rng = Pcg64::new(3, 3);
    let power_params = PowerParams { adapt_sigma: true, max_episode_steps: 100, ..PowerParams::default() };
    let policy =
        GaussianParameters::new(1, &[0.0; 6], &[0.3; 6], SigmaMode::Learned(SigmaParam::Log)).unwrap();
    let mut power = Power::new(power_params, &bb, policy).unwrap();
    assert_no_allocation("PoWER updates on the black box", || {
        for _ in 0..50 {
            power.next_update(&bb, &mut rng, usize::MAX).unwrap();
        }
    });
    assert_eq!(power.updates(), 50);
    let policy = GaussianParameters::new(4, &[0.0], &[0.3], SigmaMode::Fixed).unwrap();
    let mut power = Power::new(power_params, &cp, policy).unwrap();
    assert_no_allocation("PoWER updates on the cart-pole", || {
        for _ in 0..20 {
            power.next_update(&cp, &mut rng, usize::MAX).unwrap();
        }
    });
    // constant forces leave the admissible region (a truncation ends the evaluation), but
    // after dozens of steps on average
    assert!(Learner::<CartPoleLinear>::progress(&power).steps > 20 * 10 * 20);

    let no_eigen =
        CmaEsParams { eigen_interval: Some(1_000), max_episode_steps: 100, ..CmaEsParams::default() };
    let mut cma = CmaEs::new(no_eigen, &bb, &[0.0; 6]).unwrap();
    assert_no_allocation("CMA-ES generations on the black box", || {
        for _ in 0..50 {
            cma.next_update(&bb, &mut rng, usize::MAX).unwrap();
        }
    });
    let mut cma = CmaEs::new(no_eigen, &cp, &[0.0]).unwrap();
    assert_no_allocation("CMA-ES generations on the cart-pole", || {
        for _ in 0..20 {
            cma.next_update(&cp, &mut rng, usize::MAX).unwrap();
        }
    });
    assert!(Learner::<CartPoleLinear>::progress(&cma).steps > 20 * cma.population() * 20);
    // with decompositions every 5 generations: twice the generations, twice the allocations
    let every5 = CmaEsParams { eigen_interval: Some(5), ..no_eigen };
    let count = |generations: usize| {
        let mut cma = CmaEs::new(every5, &bb, &[0.0; 6]).unwrap();
        let mut rng = Pcg64::new(4, 4);
        allocations_in(|| {
            for _ in 0..generations {
                cma.next_update(&bb, &mut rng, usize::MAX).unwrap();
            }
        })
        .0
    };
    let (a, b) = (count(25), count(50));
    eprintln!("CMA-ES: {a} allocations in 25 generations (5 decompositions), {b} in 50 (10)");
    assert!(a > 0 && b == 2 * a, "{a} vs {b}");
}

/// The batch learner's policies through the [`Policy`] trait (the paper's learners on them):
/// feature rows up to `STACK_FEATURE_ROW` long live on the stack, so the policy's methods and
/// NAC with the normalized quadratic critic never allocate, counted from the first call; a
/// longer row allocates its per-thread scratch once, at the thread's first call, and never
/// again.
#[test]
fn batch_policies_through_the_policy_trait_never_allocate_per_step() {
    use nac::policy::batch::{BatchGaussian, NormalizedQuadraticBasis, STACK_FEATURE_ROW};
    let xs: Vec<Vec<f64>> = vec![vec![0.3, -0.2, 1.0, 0.5], vec![-1.0, 0.4, 0.0, 2.0], vec![0.0; 4]];
    let obs: Vec<f64> = xs.iter().flatten().copied().collect();
    let mut rng = Pcg64::new(3, 3);
    let mut small = BatchGaussian::linear(4, 1, &[-0.5]).unwrap();
    let mut rff = BatchGaussian::fourier(4, 1, 300, &[-0.5], &mut rng).unwrap();
    let mut long = BatchGaussian::fourier(4, 1, STACK_FEATURE_ROW + 10, &[-0.5], &mut rng).unwrap();
    for pi in [&mut small, &mut rff, &mut long] {
        pi.initialize_normalization(&obs).unwrap();
        let theta: Vec<f64> = (0..pi.num_params()).map(|k| 0.01 * ((k % 7) as f64 - 3.0)).collect();
        pi.set_params(&[&theta[..theta.len() - 1], &[-0.5]].concat()).unwrap();
    }
    assert_policy_allocation_free("BatchGaussian linear", &small, &xs);
    assert_policy_allocation_free("BatchGaussian rff (300 features)", &rff, &xs);
    // the long row: the first call on this thread sizes the scratch; afterwards nothing
    let (first, _) = allocations_in(|| black_box(Policy::log_prob(&long, &xs[0], &[0.1])));
    assert!(first <= 1, "{first} allocations for the per-thread scratch");
    assert_policy_allocation_free("BatchGaussian rff (long row, after the first call)", &long, &xs);

    // NAC on the cart-pole's states, from its very first step
    let env = CartPoleLinear::peters2003();
    for (what, pi) in [("NAC on BatchGaussian linear", small), ("NAC on BatchGaussian rff", rff)] {
        let basis = NormalizedQuadraticBasis::new(pi.normalizer().clone()).unwrap();
        let params = NacParams { convergence: ConvergenceTest::Every { n: 50 }, ..NacParams::default() };
        let mut nac = Nac::new(params, &env, pi, basis).unwrap();
        assert_nac_allocation_free(what, &mut nac, &env, 9, 2_000, 5);
    }
}

/// The batch natural gradient with the MLP policy (Hopper's shape, 64-64): its per-step
/// `act` and `observe` never allocate over whole batches (counted from the second batch,
/// after the first update has sized every buffer), and the Gauss–Newton product, whose
/// halves run on rayon's pool, allocates only the pool's job queue: a block for every 63 jobs
/// handed to the pool from outside it, two jobs per product.
#[test]
fn the_batch_natural_gradient_never_allocates_per_step() {
    use nac::algo::natural_gradient::batch::{BatchNaturalGradient, BatchNgParams, FisherKind, GaussNewton};
    use nac::policy::batch::BatchGaussian;
    let mut rng = Pcg64::new(8, 8);
    let pi = BatchGaussian::mlp(11, 3, [64, 64], &[0.0; 3], &mut rng).unwrap();
    let params = BatchNgParams { batch_steps: 512, fisher: FisherKind::Analytic, ..BatchNgParams::default() };
    let mut l = BatchNaturalGradient::new(params, pi, 0.99).unwrap();
    let (mut obs, mut next, mut act) = (vec![0.1; 11], vec![0.0; 11], vec![0.0; 3]);
    let mut collect = |l: &mut BatchNaturalGradient, rng: &mut Pcg64| {
        l.begin_batch();
        for t in 0..512 {
            l.act(&obs, rng, &mut act).unwrap();
            for (k, o) in next.iter_mut().enumerate() {
                *o = (0.01 * t as f64 * (k + 1) as f64).sin() + 0.1 * act[k % 3];
            }
            l.observe(&[1.0], &[false], &[t % 100 == 99], &next, None).unwrap();
            obs.copy_from_slice(&next);
        }
    };
    collect(&mut l, &mut rng);
    l.update().unwrap();
    for _ in 0..2 {
        let (n, ()) = allocations_in(|| collect(&mut l, &mut rng));
        assert_eq!(n, 0, "{n} allocation(s) in 512 steps of act + observe");
        l.update().unwrap();
    }
    let xs: Vec<f64> = (0..512 * 11).map(|k| (k as f64 * 0.37).sin()).collect();
    let mut gn = GaussNewton::new();
    gn.prepare(l.policy(), &xs).unwrap();
    let v: Vec<f64> = (0..gn.dim()).map(|k| (k as f64).cos()).collect();
    let mut out = vec![0.0; gn.dim()];
    gn.apply(&v, &mut out); // the pool's threads start
    let (n, ()) = allocations_in(|| (0..315).for_each(|_| gn.apply(&v, &mut out)));
    eprintln!("apply x315: {n} allocations");
    assert!(n <= 315 * 2 / 63 + 1, "{n} allocations in 315 products");
}
