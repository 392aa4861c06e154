//! Benchmarks of one environment step (`cargo bench -p nac-env`).
//!
//! Each benchmark steps a state held by the bench, resetting on truncation or
//! termination, under a fixed action rule that keeps the rollout realistic: the optimal
//! linear feedback `u = K*x` for the cart-poles and the LQR, a rotating action index for the
//! discrete MDP. One iteration = one step.

use divan::{Bencher, black_box};
use nac_env::{CartPoleLinear, CartPoleNonlinear, DiscreteMdp, Environment, Lqr, LqrParams};
use nac_linalg::Matrix;
use rand_pcg::Pcg64;

fn main() {
    divan::main();
}

/// Steps `env` under `u = k x` (`m = 1`), resetting on truncation or termination.
fn bench_feedback<E: Environment>(bencher: Bencher, env: E, k: Vec<f64>) {
    let n = env.state_dim();
    let mut rng = Pcg64::new(60, 1);
    let (mut x, mut x_next, mut u) = (vec![0.0; n], vec![0.0; n], vec![0.0; 1]);
    env.reset(&mut rng, &mut x);
    bencher.bench_local(move || {
        u[0] = k.iter().zip(&x).map(|(a, b)| a * b).sum();
        let st = env.step(&x, &u, &mut rng, &mut x_next);
        if st.truncated || st.terminated {
            env.reset(&mut rng, &mut x);
        } else {
            std::mem::swap(&mut x, &mut x_next);
        }
        black_box(st.reward)
    });
}

fn optimal_gain(cp: &CartPoleLinear) -> Vec<f64> {
    cp.lqr().optimal().unwrap().k.into_vec()
}

/// The Peters 2003 linear cart-pole, noise-free (the paper's setting).
#[divan::bench]
fn cartpole_linear(bencher: Bencher) {
    let cp = CartPoleLinear::peters2003();
    let k = optimal_gain(&cp);
    bench_feedback(bencher, cp, k);
}

/// The Peters 2003 linear cart-pole with transition noise sd 0.001 (the target:
/// ≥ 2·10⁷ steps/s, i.e. ≤ 50 ns).
#[divan::bench]
fn cartpole_linear_noisy(bencher: Bencher) {
    let cp = CartPoleLinear::peters2003().with_noise_sd(0.001).unwrap();
    let k = optimal_gain(&cp);
    bench_feedback(bencher, cp, k);
}

/// The nonlinear (forward-Euler) cart-pole with noise sd 0.001.
#[divan::bench]
fn cartpole_nonlinear_noisy(bencher: Bencher) {
    let cp = CartPoleNonlinear::peters2003().with_noise_sd(0.001).unwrap();
    let k = optimal_gain(cp.linearization());
    bench_feedback(bencher, cp, k);
}

/// A general LQR with a dense `n × n` noise covariance (n = 2, 8).
#[divan::bench(args = [2, 8])]
fn lqr_dense_noise(bencher: Bencher, n: usize) {
    let mut a = Matrix::identity(n).scaled(0.9);
    for i in 0..n - 1 {
        a[(i, i + 1)] = 0.1;
    }
    let b = Matrix::from_row_major(n, 1, vec![0.5; n]).unwrap();
    let mut w = Matrix::identity(n).scaled(0.02);
    for i in 0..n {
        for j in 0..n {
            w[(i, j)] += 0.01;
        }
    }
    let mut p = LqrParams::new(a, b, Matrix::identity(n), Matrix::from_diag(&[0.1]), 0.95);
    p.w = Some(w);
    p.s0 = Some(Matrix::identity(n));
    let lqr = Lqr::new(p).unwrap();
    let k = lqr.optimal().unwrap().k.into_vec();
    bench_feedback(bencher, lqr, k);
}

/// A random GARNET MDP (100 states, 4 actions, branching 5).
#[divan::bench]
fn discrete_garnet(bencher: Bencher) {
    let mdp = DiscreteMdp::garnet(100, 4, 5, 0.95, &mut Pcg64::new(3, 3)).unwrap();
    let mut rng = Pcg64::new(4, 4);
    let (mut x, mut x_next, mut u) = ([0.0], [0.0], [0.0]);
    mdp.reset(&mut rng, &mut x);
    let mut a = 0usize;
    bencher.bench_local(move || {
        a = (a + 1) % 4;
        u[0] = a as f64;
        let st = mdp.step(&x, &u, &mut rng, &mut x_next);
        if st.terminated {
            mdp.reset(&mut rng, &mut x);
        } else {
            x = x_next;
        }
        black_box(st.reward)
    });
}
