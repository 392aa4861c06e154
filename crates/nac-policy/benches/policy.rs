//! Benchmarks of the per-step policy and basis work (`cargo bench -p nac-policy`): sampling,
//! the score `ψ = ∇ log π` (the compatible features), `log π`, the point Fisher matrix, and
//! the critic's value basis.

use divan::{Bencher, black_box};
use nac_policy::{Basis, GibbsTabular, LinearGaussian, Policy, QuadraticBasis, SigmaParam};
use rand_pcg::Pcg64;

fn main() {
    divan::main();
}

/// The Fig. 2 cart-pole policy: `u ~ N(Kx, σ²)`, `σ = 0.1 + 1/(1 + e^η)`, 5 parameters.
fn cartpole_policy() -> LinearGaussian {
    LinearGaussian::new(4, 1, &[5.7, 11.3, -82.1, -21.6], &[0.5], SigmaParam::nc2008()).unwrap()
}

const X: [f64; 4] = [0.05, -0.1, 0.02, 0.3];

/// `u ~ π(·|x)` for the cart-pole policy.
#[divan::bench]
fn linear_gaussian_sample(bencher: Bencher) {
    let pi = cartpole_policy();
    let mut rng = Pcg64::new(1, 1);
    let mut u = [0.0];
    bencher.bench_local(move || {
        pi.sample(black_box(&X), &mut rng, &mut u);
        u[0]
    });
}

/// `ψ(x, u)` for the cart-pole policy.
#[divan::bench]
fn linear_gaussian_score(bencher: Bencher) {
    let pi = cartpole_policy();
    let mut psi = [0.0; 5];
    bencher.bench_local(move || {
        pi.score(black_box(&X), black_box(&[1.3]), &mut psi);
        psi[4]
    });
}

/// `log π(u|x)` for the cart-pole policy.
#[divan::bench]
fn linear_gaussian_log_prob(bencher: Bencher) {
    let pi = cartpole_policy();
    bencher.bench_local(move || pi.log_prob(black_box(&X), black_box(&[1.3])));
}

/// The point Fisher matrix `E_u[ψψᵀ]` (5 × 5) for the cart-pole policy.
#[divan::bench]
fn linear_gaussian_fisher(bencher: Bencher) {
    let pi = cartpole_policy();
    let mut f = [0.0; 25];
    bencher.bench_local(move || {
        pi.all_action_fisher(black_box(&X), &mut f);
        f[24]
    });
}

/// `set_params` (recomputes σ, 1/σ², dσ/dη, the normalizer): once per actor update.
#[divan::bench]
fn linear_gaussian_set_params(bencher: Bencher) {
    let mut pi = cartpole_policy();
    let theta = pi.params().to_vec();
    bencher.bench_local(move || pi.set_params(black_box(&theta)).unwrap());
}

/// The critic's value basis on the cart-pole: 10 scaled quadratic monomials + 1.
#[divan::bench]
fn quadratic_basis_eval(bencher: Bencher) {
    let basis = QuadraticBasis::new(4, 0.1).unwrap();
    let mut phi = [0.0; 11];
    bencher.bench_local(move || {
        basis.eval(black_box(&X), &mut phi);
        phi[3]
    });
}

/// Tabular Gibbs policy (20 states × 4 actions): sample and score.
#[divan::bench]
fn gibbs_tabular_sample_score(bencher: Bencher) {
    let theta: Vec<f64> = (0..80).map(|i| (i as f64 * 0.37).sin()).collect();
    let pi = GibbsTabular::new(20, 4, &theta).unwrap();
    let mut rng = Pcg64::new(2, 2);
    let (mut u, mut psi) = ([0.0], vec![0.0; 80]);
    let mut s = 0usize;
    bencher.bench_local(move || {
        s = (s + 7) % 20;
        let x = [s as f64];
        pi.sample(&x, &mut rng, &mut u);
        pi.score(&x, &u, &mut psi);
        u[0]
    });
}
