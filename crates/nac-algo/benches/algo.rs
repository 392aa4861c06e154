//! Benchmarks of the learners' per-step work (`cargo bench -p nac-algo`).
//!
//! - `lstd_q_*`: one critic `observe` + `solve` at d = 16, 64, 256 with random features (the
//!   recursive critic must scale as O(d²): ratio ≈ 16 per quadrupling of d; the exact LU and
//!   the minimum-norm SVD are O(d³));
//! - `nac_step_*`: one [`Nac::step`] on the Peters 2003 cart-pole (d = 16), the issue's
//!   end-to-end target (≥ 2·10⁶ steps/s, i.e. ≤ 500 ns), and on a GARNET(20, 3) with the
//!   tabular Gibbs policy and the minimum-norm critic solving at every step (d = 80);
//! - `convergence_*`: the actor's angle test;
//! - one step (or update, or iteration) of each other learner: Sutton's actor-critic and
//!   ε-soft SARSA on a GARNET(20, 3), exact vanilla ascent on the cart-pole oracle,
//!   REINFORCE (with and without the optimal baseline) and GPOMDP (with the optimal
//!   baseline, without, and without over a geometric horizon) from 10 rollouts of 100 steps
//!   (on average, for the geometric horizon), episodic NAC (20 rollouts of 100 steps), one
//!   update of the exact tabular natural-gradient ascent on a GARNET(20, 3) (oracle
//!   evaluation, `F`, `∇J` and the solve), and one policy-iteration step of Bradtke's
//!   Q-learning (200 samples);
//! - `batch_ng_update_hopper_shape`: one update of the batch natural gradient on 2 048 rows
//!   of Hopper's shape, the MLP with the Gauss–Newton Fisher and the linear policy.
//! - `batch_ng_gauss_newton_product_hopper_shape`: one Gauss–Newton product of that MLP over
//!   2 048 rows, over the whole batch and in two halves on two threads.
//! - `batch_ng_mlp_critic_fit_hopper_shape`: one fit of the MLP critic on 2 048 such rows.
//! - `batch_ng_gauss_newton_arithmetic_hopper_shape`: that product's matrix products alone,
//!   on one thread, in f64 and in f32: the floor the product's arithmetic sets.

use divan::{Bencher, black_box};
use nac_algo::convergence::{ConvergenceMonitor, ConvergenceTest};
use nac_algo::lstd_q::{CriticSolver, LstdQ, LstdQConfig, Next};
use nac_algo::nac::{Nac, NacParams};
use nac_algo::{Learner, StepRule};
use nac_env::CartPoleLinear;
use nac_policy::{LinearGaussian, QuadraticBasis, SigmaParam};
use rand::RngExt;
use rand_pcg::Pcg64;

fn main() {
    divan::main();
}

type Transition = (Vec<f64>, Vec<f64>, Vec<f64>, f64);

/// 64 random transitions (`U(−1, 1)` features) for a critic with `nv + nw = d`.
fn pool(d: usize) -> (usize, usize, Vec<Transition>) {
    let (nv, nw) = (d / 2, d - d / 2);
    let mut rng = Pcg64::new(d as u128, 3);
    let mut draw = |len: usize| -> Vec<f64> { (0..len).map(|_| rng.random_range(-1.0..1.0)).collect() };
    let p = (0..64).map(|_| (draw(nv), draw(nw), draw(nv), draw(1)[0])).collect();
    (nv, nw, p)
}

fn bench_critic(bencher: Bencher, d: usize, solver: CriticSolver) {
    let (nv, nw, pool) = pool(d);
    let mut critic = LstdQ::new(nv, nw, LstdQConfig { gamma: 0.95, lambda: 0.0, solver }).unwrap();
    let mut t = 0usize;
    bencher.bench_local(move || {
        let (phi, psi, phi_next, r) = &pool[t % pool.len()];
        t += 1;
        critic.observe(phi, psi, *r, Next::Continue(phi_next)).unwrap();
        critic.solve().ok();
        black_box(critic.natural_gradient()[0])
    });
}

/// Recursive (Sherman–Morrison) critic: observe + solve, O(d²).
#[divan::bench(args = [16, 64, 256])]
fn lstd_q_recursive(bencher: Bencher, d: usize) {
    bench_critic(bencher, d, CriticSolver::Recursive { delta: 1e-3 });
}

/// Exact critic: observe (O(d²)) + in-place LU solve (O(d³)).
#[divan::bench(args = [16, 64])]
fn lstd_q_exact(bencher: Bencher, d: usize) {
    bench_critic(bencher, d, CriticSolver::Exact { ridge: 1e-9 });
}

/// Minimum-norm critic: observe (O(d²)) + SVD solve into the preallocated workspace (O(d³)).
#[divan::bench(args = [16, 64])]
fn lstd_q_min_norm(bencher: Bencher, d: usize) {
    bench_critic(bencher, d, CriticSolver::MinNorm { rcond: 1e-10 });
}

/// The Fig. 2 learner: peters2003 (noise-free), 11 + 5 features, α = 30, NC-2008's test
/// after 200 samples, λ = β = 0, from `K = K*·[1.3, 0.8, 1.2, 0.7]`, `σ = 0.7`.
fn cartpole_nac(solver: CriticSolver) -> (CartPoleLinear, Nac<LinearGaussian, QuadraticBasis>) {
    let env = CartPoleLinear::peters2003();
    let k_star = env.lqr().optimal().unwrap().k;
    let k0: Vec<f64> = k_star.as_slice().iter().zip([1.3, 0.8, 1.2, 0.7]).map(|(k, f)| k * f).collect();
    let policy = LinearGaussian::new(4, 1, &k0, &[0.7], SigmaParam::nc2008()).unwrap();
    let params = NacParams {
        beta: 0.0,
        lambda: 0.0,
        solver,
        convergence: ConvergenceTest::nc2008(200),
        ..NacParams::fixed(30.0)
    };
    let nac = Nac::new(params, &env, policy, QuadraticBasis::new(4, 0.1).unwrap()).unwrap();
    (env, nac)
}

fn bench_nac(bencher: Bencher, solver: CriticSolver) {
    let (env, mut nac) = cartpole_nac(solver);
    let mut rng = Pcg64::new(42, 1);
    bencher.bench_local(move || black_box(nac.step(&env, &mut rng).is_ok()));
}

/// One NAC step with the recursive critic `Recursive { delta: 1e-12 }` (the target).
#[divan::bench]
fn nac_step_recursive(bencher: Bencher) {
    bench_nac(bencher, CriticSolver::Recursive { delta: 1e-12 });
}

/// One NAC step with the exact critic `Exact { ridge: 1e-9 }` (LU only once armed).
#[divan::bench]
fn nac_step_exact(bencher: Bencher) {
    bench_nac(bencher, CriticSolver::Exact { ridge: 1e-9 });
}

/// The angle test on a 5-vector that keeps failing (the common case), one-step and h = 10.
#[divan::bench(args = [0, 10])]
fn convergence_window(bencher: Bencher, h: usize) {
    let test = ConvergenceTest::Window { epsilon: std::f64::consts::PI / 180.0, h, min_samples: 0 };
    let mut m = ConvergenceMonitor::new(test, 5).unwrap();
    let mut t = 0usize;
    bencher.bench_local(move || {
        t += 1;
        let a = t as f64 * 0.1;
        let w = [a.cos(), a.sin(), 0.3, -0.2, 0.1];
        black_box(m.observe(&w, t))
    });
}

fn garnet() -> nac_env::DiscreteMdp {
    nac_env::DiscreteMdp::garnet(20, 3, 4, 0.9, &mut Pcg64::new(8, 8)).expect("valid GARNET")
}

#[divan::bench]
fn actor_critic_step(bencher: Bencher) {
    use nac_algo::actor_critic::{ActorCritic, ActorCriticParams};
    let mdp = garnet();
    let mut ac = ActorCritic::new(
        ActorCriticParams::default(),
        &mdp,
        nac_policy::GibbsTabular::uniform(20, 3).unwrap(),
    )
    .unwrap();
    let mut rng = Pcg64::new(9, 9);
    bencher.bench_local(|| black_box(ac.step(&mdp, &mut rng).unwrap()));
}

#[divan::bench]
fn sarsa_step(bencher: Bencher) {
    use nac_algo::sarsa::{Sarsa, SarsaParams};
    let mdp = garnet();
    let mut sarsa = Sarsa::new(SarsaParams::default(), &mdp).unwrap();
    let mut rng = Pcg64::new(9, 9);
    bencher.bench_local(|| black_box(sarsa.step(&mdp, &mut rng).unwrap()));
}

fn cartpole_policy() -> (CartPoleLinear, LinearGaussian, Vec<f64>) {
    let cp = CartPoleLinear::peters2003();
    let k = cp.lqr().optimal().unwrap().k.into_vec();
    let k0: Vec<f64> = k.iter().zip([1.3, 0.8, 1.2, 0.7]).map(|(a, f)| a * f).collect();
    let policy = LinearGaussian::new(4, 1, &k0, &[0.7], SigmaParam::nc2008()).unwrap();
    (cp, policy, k)
}

#[divan::bench]
fn exact_vanilla_ascent_update(bencher: Bencher) {
    use nac_algo::true_gradient::{AscentKind, ExactAscent, ExactAscentParams};
    let (cp, policy, _) = cartpole_policy();
    let mut params = ExactAscentParams::new(AscentKind::Vanilla, 1e-4);
    params.normalized = false;
    let mut asc = ExactAscent::new(params, cp.lqr(), policy).unwrap();
    let mut rng = Pcg64::new(0, 0); // unused: the exact ascent does not sample
    bencher.bench_local(|| black_box(asc.next_update(cp.lqr(), &mut rng, usize::MAX).unwrap()));
}

/// One GPOMDP update with the variance-optimal baseline from 10 rollouts of 100 steps.
#[divan::bench]
fn gpomdp_update_10_rollouts(bencher: Bencher) {
    use nac_algo::reinforce::{Baseline, Estimator, Horizon};
    bench_vanilla(bencher, Estimator::Gpomdp, Baseline::VarianceOptimal, Horizon::Fixed(100));
}

/// One REINFORCE update from 10 rollouts of 100 steps, without (`none`) and with
/// (`optimal`) the variance-optimal baseline.
#[divan::bench(args = ["none", "optimal"])]
fn reinforce_update_10_rollouts(bencher: Bencher, baseline: &str) {
    use nac_algo::reinforce::{Baseline, Estimator, Horizon};
    let baseline = if baseline == "none" { Baseline::None } else { Baseline::VarianceOptimal };
    bench_vanilla(bencher, Estimator::Reinforce, baseline, Horizon::Fixed(100));
}

/// One GPOMDP update without a baseline from 10 rollouts: 100 steps (`fixed`), or stopped
/// with probability `1 − γ = 0.01` after each step (`geometric`, 100 steps on average).
#[divan::bench(args = ["fixed", "geometric"])]
fn gpomdp_no_baseline_update_10_rollouts(bencher: Bencher, horizon: &str) {
    use nac_algo::reinforce::{Baseline, Estimator, Horizon};
    let horizon =
        if horizon == "fixed" { Horizon::Fixed(100) } else { Horizon::Geometric { max_steps: 10_000 } };
    bench_vanilla(bencher, Estimator::Gpomdp, Baseline::None, horizon);
}

fn bench_vanilla(
    bencher: Bencher,
    estimator: nac_algo::reinforce::Estimator,
    baseline: nac_algo::reinforce::Baseline,
    horizon: nac_algo::reinforce::Horizon,
) {
    use nac_algo::reinforce::{PolicyGradientAscent, PolicyGradientEstimatorConfig, PolicyGradientParams};
    let (cp, policy, _) = cartpole_policy();
    let params = PolicyGradientParams {
        estimator: PolicyGradientEstimatorConfig { estimator, baseline, horizon },
        alpha: 1e-9,
        normalized: false,
        rollouts_per_update: 10,
    };
    let mut learner = PolicyGradientAscent::new(params, &cp, policy).unwrap();
    let mut rng = Pcg64::new(10, 10);
    bencher.bench_local(|| black_box(learner.next_update(&cp, &mut rng, usize::MAX).unwrap()));
}

/// One update of the exact natural-gradient ascent of the tabular Gibbs policy on a
/// GARNET(20, 3): oracle evaluation, `∇J_norm`, `F` and the solve (reference action or
/// minimum-norm SVD), then `θ ← θ + αw`.
#[divan::bench(args = ["reference_action", "minimum_norm"])]
fn tabular_natural_gradient_update(bencher: Bencher, solve: &str) {
    use nac_algo::tabular_natural::{DEFAULT_RCOND, TabularNatural, TabularNaturalParams, TabularSolve};
    let solve = match solve {
        "reference_action" => TabularSolve::ReferenceAction(0),
        _ => TabularSolve::MinimumNorm { rcond: DEFAULT_RCOND },
    };
    let mdp = garnet();
    let policy = nac_policy::GibbsTabular::uniform(20, 3).unwrap();
    let mut learner = TabularNatural::new(
        TabularNaturalParams { step: StepRule::Fixed { alpha: 0.1 }, solve },
        &mdp,
        policy,
    )
    .unwrap();
    let mut rng = Pcg64::new(0, 0); // unused: the exact ascent does not sample
    bencher.bench_local(|| {
        let it = learner.next_update(&mdp, &mut rng, usize::MAX).unwrap();
        black_box(it.update.map(|u| u.rank))
    });
}

/// One NAC step on a GARNET(20, 3) (restarting with probability `1 − γ`) with the tabular
/// Gibbs policy, one-hot values and the minimum-norm critic (d = 80), in the regime where the
/// critic solves (by SVD) at every step: the one-step test armed from the first sample with
/// a tolerance (1e-9 rad) it never meets, so the actor does not step and every measured step
/// is an observe + solve + angle test.
#[divan::bench]
fn nac_step_min_norm_tabular(bencher: Bencher) {
    let mdp = nac_env::Restarting::discounted(garnet()).unwrap();
    let params = NacParams {
        beta: 0.0,
        lambda: 0.0,
        solver: CriticSolver::MinNorm { rcond: 1e-10 },
        convergence: ConvergenceTest::OneStep { epsilon: 1e-9, min_samples: 0 },
        rebuild_every: 0,
        max_state_norm: 1e9,
        ..NacParams::fixed(0.5)
    };
    let policy = nac_policy::GibbsTabular::uniform(20, 3).unwrap();
    let mut nac = Nac::new(params, &mdp, policy, nac_policy::OneHotBasis::new(20).unwrap()).unwrap();
    let mut rng = Pcg64::new(8, 2);
    bencher.bench_local(move || black_box(nac.step(&mdp, &mut rng).is_ok()));
}

#[divan::bench]
fn episodic_nac_update_20_rollouts(bencher: Bencher) {
    use nac_algo::episodic_nac::{EpisodicNac, EpisodicNacCriticConfig, EpisodicNacParams};
    use nac_algo::reinforce::Horizon;
    let (cp, policy, _) = cartpole_policy();
    let params = EpisodicNacParams {
        critic: EpisodicNacCriticConfig { horizon: Horizon::Fixed(100), baseline: true },
        step: StepRule::Fixed { alpha: 1e-9 },
        rollouts_per_update: Some(20),
    };
    let mut learner = EpisodicNac::new(params, &cp, policy).unwrap();
    let mut rng = Pcg64::new(11, 11);
    bencher.bench_local(|| black_box(learner.next_update(&cp, &mut rng, usize::MAX).unwrap()));
}

#[divan::bench]
fn bradtke_iteration_200_samples(bencher: Bencher) {
    use nac_algo::bradtke::{BradtkeLearner, BradtkeParams};
    let (cp, _, k) = cartpole_policy();
    let params = BradtkeParams {
        samples_per_iteration: 200,
        feature_scales: Some(vec![0.1, 0.1, 0.1, 0.1, 1.0]),
        ..BradtkeParams::default()
    };
    let mut rng = Pcg64::new(12, 12);
    bencher.bench_local(|| {
        let mut learner = BradtkeLearner::new(params.clone(), &cp, &k).unwrap();
        black_box(learner.next_update(&cp, &mut rng, usize::MAX).unwrap())
    });
}

/// A batch natural-gradient learner holding a full batch of 2 048 synthetic transitions of
/// Hopper's shape (11 observations, 3 actions; smooth observations, random rewards, an
/// episode cut every 500 steps), after one update (so the normalizer is set).
fn batch_ng_with_batch(
    policy: nac_policy::batch::BatchGaussian,
    fisher: nac_algo::natural_gradient::batch::FisherKind,
    cg_iterations: usize,
    mlp_critic: bool,
) -> nac_algo::natural_gradient::batch::BatchNaturalGradient {
    use nac_algo::natural_gradient::batch::{
        BatchNaturalGradient, BatchNgParams, MlpBaselineParams, NgSolver,
    };
    let params = BatchNgParams {
        baseline_mlp: mlp_critic.then(MlpBaselineParams::default),
        batch_steps: 2048,
        fisher,
        ridge: 10.0,
        step: StepRule::KlBounded { epsilon: 0.01 },
        lambda: 0.95,
        solver: NgSolver::Auto { max_direct: 256, cg_iterations },
        ..BatchNgParams::default()
    };
    let mut l = BatchNaturalGradient::new(params, policy, 0.99).unwrap();
    let mut rng = Pcg64::new(3, 5);
    let (mut obs, mut next, mut act) = (vec![0.0; 11], vec![0.0; 11], vec![0.0; 3]);
    for _ in 0..2 {
        l.begin_batch();
        for t in 0..2048 {
            l.act(&obs, &mut rng, &mut act).unwrap();
            for (k, o) in next.iter_mut().enumerate() {
                *o = (0.01 * t as f64 * (k + 1) as f64).sin() + 0.1 * act[k % 3];
            }
            let r = [rng.random::<f64>()];
            l.observe(&r, &[false], &[t % 500 == 499], &next, None).unwrap();
            obs.copy_from_slice(&next);
        }
        if l.policy().normalizer().count() == 0.0 {
            l.update().unwrap();
        }
    }
    l
}

/// One update of the batch natural gradient on a full batch of 2 048 rows of Hopper's shape:
/// the MLP policy (64-64 tanh, d = 5 123) with the analytic (Gauss–Newton) Fisher and 25
/// conjugate-gradient products (and 1 or 10, which separate the products' cost from the
/// rest of the update; and with the MLP critic, TRPO's, whose fit is 20 epochs of Adam),
/// and the linear policy (d = 39) with the empirical Fisher. Each
/// sample updates a fresh clone of the learner, whose first writes to its cloned buffers
/// (Ψ is 84 MB for the MLP) fault pages in: a learner in a run reuses them, so a run's
/// update is faster than this.
#[divan::bench(args = ["mlp_analytic", "mlp_analytic_cg1", "mlp_analytic_cg10", "mlp_analytic_mlp_critic", "linear_empirical"], sample_count = 10)]
fn batch_ng_update_hopper_shape(bencher: Bencher, kind: &str) {
    use nac_algo::natural_gradient::batch::FisherKind;
    use nac_policy::batch::BatchGaussian;
    let mut rng = Pcg64::new(1, 1);
    let l = match kind {
        "linear_empirical" => batch_ng_with_batch(
            BatchGaussian::linear(11, 3, &[0.0; 3]).unwrap(),
            FisherKind::Empirical,
            25,
            false,
        ),
        mlp => {
            let cg = mlp.strip_prefix("mlp_analytic_cg").map_or(25, |c| c.parse().unwrap());
            let pi = BatchGaussian::mlp(11, 3, [64, 64], &[0.0; 3], &mut rng).unwrap();
            batch_ng_with_batch(pi, FisherKind::Analytic, cg, mlp == "mlp_analytic_mlp_critic")
        }
    };
    bencher.with_inputs(|| l.clone()).bench_local_values(|mut l| black_box(l.update().unwrap()));
}

/// One Gauss–Newton product `F v` of the MLP policy (Hopper's shape: 11 inputs, 64-64, 3
/// actions, d = 5 123) over 2 048 rows: over the whole batch at once, and in two halves of
/// the rows on two threads (the default; the same bits).
#[divan::bench(args = ["whole", "halves"], sample_count = 50)]
fn batch_ng_gauss_newton_product_hopper_shape(bencher: Bencher, kind: &str) {
    use nac_algo::natural_gradient::batch::GaussNewton;
    use nac_policy::batch::BatchGaussian;
    let mut rng = Pcg64::new(6, 6);
    let obs: Vec<f64> = (0..2048 * 11).map(|_| rng.random_range(-2.0..2.0)).collect();
    let mut pi = BatchGaussian::mlp(11, 3, [64, 64], &[0.0; 3], &mut rng).unwrap();
    pi.normalizer_mut().merge_batch(&obs);
    let mut gn = GaussNewton::new();
    gn.set_split_rows(kind == "halves");
    gn.prepare(&pi, &obs).unwrap();
    let v: Vec<f64> = (0..gn.dim()).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut out = vec![0.0; gn.dim()];
    bencher.bench_local(|| gn.apply(black_box(&v), &mut out));
}

/// The matrix products of one Gauss–Newton product of Hopper's shape alone (the product's
/// ten: forward `ΦV_headᵀ`, `ẐV₁ᵀ`, `A₁V₂`, `Ȧ₁W₂`, `Ȧ₂W_headᵀ`; backward `UW_head`,
/// `G₂W₂ᵀ`; the sums `UᵀΦ`, `A₁ᵀG₂`, `G₁ᵀẐ`: 2 048 · (4·64·64 + 2·11·64 + 4·3·64) = 38 M
/// multiply-adds), in faer's sequential kernel on one thread, in f64 (the product's
/// precision) and in f32. Half of the f64 time is the floor of the product in two halves on
/// two threads; the f32 time is what single precision would leave of it.
#[divan::bench(args = ["f64", "f32"], sample_count = 50)]
fn batch_ng_gauss_newton_arithmetic_hopper_shape(bencher: Bencher, precision: &str) {
    if precision == "f64" { products::<f64>(bencher) } else { products::<f32>(bencher) }
}

fn products<T: faer::traits::ComplexField + Copy + From<i8>>(bencher: Bencher) {
    use faer::linalg::matmul::matmul;
    use faer::{Accum, Mat, Par};
    let (rows, n, h, m) = (2048, 11, 64, 3);
    let fill = |r: usize, c: usize| Mat::<T>::from_fn(r, c, |i, j| T::from(((i * 7 + j * 3) % 5) as i8 - 2));
    let (z, a1, phi) = (fill(rows, n), fill(rows, h), fill(rows, h));
    let (v_head, v1, v2, w2, w_head) = (fill(m, h), fill(h, n), fill(h, h), fill(h, h), fill(m, h));
    let (mut u, mut da1, mut da2, mut g2, mut g1) =
        (fill(rows, m), fill(rows, h), fill(rows, h), fill(rows, h), fill(rows, h));
    let (mut o_head, mut o2, mut o1) = (fill(m, h), fill(h, h), fill(h, n));
    let one = T::from(1);
    bencher.bench_local(|| {
        let s = Par::Seq;
        matmul(u.as_mut(), Accum::Replace, phi.as_ref(), v_head.transpose(), one, s);
        matmul(da1.as_mut(), Accum::Replace, z.as_ref(), v1.transpose(), one, s);
        matmul(da2.as_mut(), Accum::Replace, a1.as_ref(), v2.as_ref(), one, s);
        matmul(da2.as_mut(), Accum::Add, da1.as_ref(), w2.as_ref(), one, s);
        matmul(u.as_mut(), Accum::Add, da2.as_ref(), w_head.transpose(), one, s);
        matmul(g2.as_mut(), Accum::Replace, u.as_ref(), w_head.as_ref(), one, s);
        matmul(g1.as_mut(), Accum::Replace, g2.as_ref(), w2.transpose(), one, s);
        matmul(o_head.as_mut(), Accum::Replace, u.transpose(), phi.as_ref(), one, s);
        matmul(o2.as_mut(), Accum::Replace, a1.transpose(), g2.as_ref(), one, s);
        matmul(o1.as_mut(), Accum::Replace, g1.transpose(), z.as_ref(), one, s);
        black_box((&o_head, &o2, &o1));
    });
}

/// One fit of the MLP critic (TRPO's: 64-64 tanh, 20 epochs of Adam over minibatches of
/// 128) to 2 048 rows of Hopper's shape (11 observations and the time feature).
#[divan::bench(sample_count = 10)]
fn batch_ng_mlp_critic_fit_hopper_shape(bencher: Bencher) {
    use nac_algo::natural_gradient::batch::{MlpBaseline, MlpBaselineParams};
    use nac_policy::batch::ObsNormalizer;
    let mut rng = Pcg64::new(4, 4);
    let rows = 2048;
    let obs: Vec<f64> = (0..rows * 11).map(|_| rng.random_range(-2.0..2.0)).collect();
    let times: Vec<f64> = (0..rows).map(|t| (t % 500) as f64).collect();
    let y: Vec<f64> = obs.chunks(11).map(|o| 10.0 * o[0].sin() + o[1] * o[2]).collect();
    let mut z = ObsNormalizer::new(11);
    z.merge_batch(&obs);
    let critic = MlpBaseline::new(11, 1000.0, MlpBaselineParams::default(), 9).unwrap();
    bencher.with_inputs(|| critic.clone()).bench_local_values(|mut c| black_box(c.fit(&z, &obs, &times, &y)));
}

#[divan::bench(sample_count = 10)]
fn zz_tanh_rows(bencher: Bencher) {
    let mut rng = Pcg64::new(4, 4);
    let v: Vec<f64> = (0..128 * 128).map(|_| rng.random_range(-2.0..2.0)).collect();
    let b = vec![0.1; 64];
    bencher.with_inputs(|| v.clone()).bench_local_values(|mut v: Vec<f64>| {
        let mut c = vec![0.0; 128 * 64];
        let w = vec![0.01; 64 * 64];
        for _ in 0..320 {
            let a = nac_linalg::RowMajor::new(&v[..128 * 64], 128, 64).unwrap();
            nac_linalg::gemm(&mut c, false, 1.0, a, nac_linalg::RowMajor::new(&w, 64, 64).unwrap()).unwrap();
            for row in v.chunks_exact_mut(64) {
                nac_policy::batch::tanh_biased(row, &b);
            }
        }
        black_box((v, c))
    });
}
