//! Benchmarks of the learners' per-step work (`cargo bench -p nac-algo`).
//!
//! - `lstd_q_*`: one critic `observe` + `solve` at d = 16, 64, 256 with random features (the
//!   recursive critic must scale as O(d²): ratio ≈ 16 per quadrupling of d);
//! - `nac_step_*`: one [`Nac::step`] on the Peters 2003 cart-pole (d = 16), the issue's
//!   end-to-end target (≥ 2·10⁶ steps/s, i.e. ≤ 500 ns);
//! - `convergence_*`: the actor's angle test.

use divan::{Bencher, black_box};
use nac_algo::convergence::{ConvergenceMonitor, ConvergenceTest};
use nac_algo::lstd_q::{CriticSolver, LstdQ, LstdQConfig, Next};
use nac_algo::nac::{Nac, NacConfig};
use nac_env::{CartPoleLinear, Environment};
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

/// The Fig. 2 learner: peters2003 (noise-free), 11 + 5 features, α = 30, NC-2008's test
/// after 200 samples, λ = β = 0, from `K = K*·[1.3, 0.8, 1.2, 0.7]`, `σ = 0.7`.
fn cartpole_nac(solver: CriticSolver) -> Nac<CartPoleLinear, LinearGaussian, QuadraticBasis> {
    let env = CartPoleLinear::peters2003();
    let k_star = env.lqr().optimal().unwrap().k;
    let k0: Vec<f64> = k_star.as_slice().iter().zip([1.3, 0.8, 1.2, 0.7]).map(|(k, f)| k * f).collect();
    let policy = LinearGaussian::new(4, 1, &k0, &[0.7], SigmaParam::nc2008()).unwrap();
    let config = NacConfig {
        alpha: 30.0,
        beta: 0.0,
        critic: LstdQConfig { gamma: env.discount(), lambda: 0.0, solver },
        convergence: ConvergenceTest::nc2008(200),
        ..NacConfig::default()
    };
    Nac::new(env, policy, QuadraticBasis::new(4, 0.1).unwrap(), config).unwrap()
}

fn bench_nac(bencher: Bencher, solver: CriticSolver) {
    let mut nac = cartpole_nac(solver);
    let mut rng = Pcg64::new(42, 1);
    bencher.bench_local(move || black_box(nac.step(&mut rng).is_ok()));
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
