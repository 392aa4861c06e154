//! Cross-crate tests of the paper's claims: the policy crate's scores and Fisher matrices,
//! the environments' oracles and the critic must agree with each other.
//!
//! (The full experiments live in `cargo xtask reproduce`; these are the fast checks.)

use nac::algo::convergence::ConvergenceTest;
use nac::algo::lstd_q::CriticSolver;
use nac::algo::nac::{Nac, NacParams, StepEvent};
use nac::env::{CartPoleLinear, Environment, Lqr, LqrParams, Step};
use nac::linalg::Matrix;
use nac::policy::{ConstantBasis, LinearGaussian, Policy, QuadraticBasis, SigmaParam};
use rand::RngExt;
use rand_pcg::Pcg64;

fn cartpole_policy(sp: SigmaParam) -> (CartPoleLinear, LinearGaussian, Matrix, f64) {
    let cp = CartPoleLinear::peters2003();
    let k_star = cp.lqr().optimal().unwrap().k;
    let k: Vec<f64> = k_star.as_slice().iter().zip([1.2, 0.9, 1.1, 0.8]).map(|(k, f)| k * f).collect();
    let policy = LinearGaussian::new(4, 1, &k, &[0.6], sp).unwrap();
    (cp, policy, Matrix::from_row_major(1, 4, k).unwrap(), 0.6)
}

/// Eq. 5–8: the oracle's advantage is exactly the compatible approximation `ψᵀw` built from
/// the policy crate's score, for every σ parameterization (single input).
#[test]
fn advantage_is_the_compatible_function_of_the_policy_score() {
    for sp in [SigmaParam::Direct, SigmaParam::Log, SigmaParam::nc2008()] {
        let (cp, policy, k, sigma) = cartpole_policy(sp);
        let ev = cp.lqr().evaluate(&k, &[sigma]).unwrap();
        let w = ev.natural_gradient_in_param(&[policy.dsigma_dparam(0)]).unwrap();
        let mut rng = Pcg64::new(5, 5);
        let mut psi = vec![0.0; 5];
        for _ in 0..50 {
            let x: Vec<f64> = (0..4).map(|_| rng.random_range(-0.3..0.3)).collect();
            let mut u = [0.0];
            policy.sample(&x, &mut rng, &mut u);
            policy.score(&x, &u, &mut psi);
            let compatible: f64 = psi.iter().zip(&w).map(|(a, b)| a * b).sum();
            let a = ev.advantage(&x, &u);
            assert!(
                (a - compatible).abs() <= 1e-9 * (1.0 + a.abs()),
                "{sp:?}: A = {a}, psi'w = {compatible}"
            );
        }
    }
}

/// Section 3.2: on the noise-free cart-pole, LSTD-Q(0) with the quadratic value basis and the
/// compatible features returns the oracle's natural gradient to rounding.
#[test]
fn lstd_q_recovers_the_oracle_natural_gradient_on_the_cartpole() {
    let (cp, policy, k, sigma) = cartpole_policy(SigmaParam::nc2008());
    let truth = cp
        .lqr()
        .evaluate(&k, &[sigma])
        .unwrap()
        .natural_gradient_in_param(&[policy.dsigma_dparam(0)])
        .unwrap();
    // the critic's γ is the cart-pole's, 0.99
    assert_eq!(cp.discount(), 0.99);
    let params = NacParams {
        solver: CriticSolver::Exact { ridge: 0.0 },
        convergence: ConvergenceTest::Every { n: usize::MAX },
        ..NacParams::fixed(0.1)
    };
    let mut nac = Nac::new(params, &cp, policy, QuadraticBasis::new(4, 0.1).unwrap()).unwrap();
    let mut rng = Pcg64::new(9, 1);
    for _ in 0..500 {
        assert_eq!(nac.step(&cp, &mut rng).unwrap(), StepEvent::Sample);
    }
    let mut critic = nac.critic().clone();
    critic.solve().unwrap();
    let w = critic.natural_gradient();
    let err: f64 = w.iter().zip(&truth).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    let scale = truth.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(err <= 1e-7 * scale, "critic w {w:?} vs oracle {truth:?}");
}

/// Endnote 1: the trajectory Fisher information `(1 − γ)E[(Σψ)(Σψ)ᵀ]` over geometric horizons
/// equals the oracle's all-action matrix `F`, entry by entry within 4 Monte Carlo standard
/// errors (estimated from the same samples).
#[test]
fn all_action_matrix_is_the_trajectory_fisher_information() {
    let one = |v: f64| Matrix::from_diag(&[v]);
    let mut p = LqrParams::new(one(0.9), one(1.0), one(1.0), one(0.1), 0.8);
    p.s0 = Some(one(1.0));
    p.w = Some(one(0.01));
    let lqr = Lqr::new(p).unwrap();
    let policy = LinearGaussian::new(1, 1, &[-0.5], &[0.4], SigmaParam::Direct).unwrap();
    let f = lqr.evaluate(&one(-0.5), &[0.4]).unwrap().fisher().unwrap();
    let n_traj = 200_000;
    let mut rng = Pcg64::new(2003, 1);
    let (mut x, mut xn, mut u, mut psi) = ([0.0], [0.0], [0.0], [0.0; 2]);
    let (mut sum, mut sum2) = ([0.0; 4], [0.0; 4]);
    for _ in 0..n_traj {
        lqr.reset(&mut rng, &mut x);
        let mut total = [0.0; 2];
        loop {
            policy.sample(&x, &mut rng, &mut u);
            policy.score(&x, &u, &mut psi);
            total[0] += psi[0];
            total[1] += psi[1];
            lqr.step(&x, &u, &mut rng, &mut xn);
            x = xn;
            if rng.random::<f64>() >= lqr.gamma() {
                break;
            }
        }
        for i in 0..2 {
            for j in 0..2 {
                let v = (1.0 - lqr.gamma()) * total[i] * total[j];
                sum[i * 2 + j] += v;
                sum2[i * 2 + j] += v * v;
            }
        }
    }
    let nf = n_traj as f64;
    let mut mc = [(0.0, 0.0); 4];
    for e in 0..4 {
        let mean = sum[e] / nf;
        let se = ((sum2[e] / nf - mean * mean) / (nf - 1.0)).sqrt();
        let truth = f.as_slice()[e];
        assert!((mean - truth).abs() <= 4.0 * se + 1e-12, "entry {e}: MC {mean} ± {se}, oracle {truth}");
        mc[e] = (mean, se);
    }
    // the off-diagonal (gain, σ) entry: the Monte Carlo estimate is consistent with zero
    // (checked above against the oracle's 0), and the test could see a cross term: its
    // standard error is below 1% of the geometric mean of the diagonal entries
    let (cross, cross_se) = mc[1];
    let diag = (mc[0].0 * mc[3].0).sqrt();
    assert!(cross.abs() <= 4.0 * cross_se, "MC cross term {cross} ± {cross_se}");
    assert!(cross_se <= 0.01 * diag, "MC cross term too noisy to mean anything: ± {cross_se} vs {diag}");
}

/// A single-input LQR whose episodes end (a true termination) with probability `p` after
/// each step: the return is then discounted by `γ(1 − p)` overall, so the oracle of the same
/// system with discount `γ(1 − p)` gives the exact natural gradient.
struct Terminating {
    lqr: Lqr,
    p: f64,
}

impl Environment for Terminating {
    fn state_dim(&self) -> usize {
        self.lqr.state_dim()
    }
    fn action_dim(&self) -> usize {
        self.lqr.action_dim()
    }
    fn discount(&self) -> f64 {
        self.lqr.discount()
    }
    fn reset<R: rand::Rng + ?Sized>(&self, rng: &mut R, x: &mut [f64]) {
        self.lqr.reset(rng, x)
    }
    fn step<R: rand::Rng + ?Sized>(&self, x: &[f64], u: &[f64], rng: &mut R, x_next: &mut [f64]) -> Step {
        let mut s = self.lqr.step(x, u, rng, x_next);
        s.terminated = rng.random::<f64>() < self.p;
        s
    }
}

fn lqr_1d(gamma: f64) -> Lqr {
    let one = |v: f64| Matrix::from_diag(&[v]);
    let mut p = LqrParams::new(one(0.9), one(1.0), one(1.0), one(0.1), gamma);
    p.s0 = Some(one(1.0));
    Lqr::new(p).unwrap()
}

/// The critic's `w` after `samples` steps of a fixed policy (no actor update).
fn critic_w<E: Environment, B: nac::policy::Basis>(
    env: &E,
    basis: B,
    lambda: f64,
    samples: usize,
    seed: u128,
) -> Vec<f64> {
    let policy = LinearGaussian::new(1, 1, &[-0.3], &[0.5], SigmaParam::Direct).unwrap();
    let params = NacParams {
        lambda,
        solver: CriticSolver::Exact { ridge: 0.0 },
        convergence: ConvergenceTest::Every { n: usize::MAX },
        ..NacParams::fixed(0.1)
    };
    let mut nac = Nac::new(params, env, policy, basis).unwrap();
    let mut rng = Pcg64::new(seed, 77);
    for _ in 0..samples {
        assert_eq!(nac.step(env, &mut rng).unwrap(), StepEvent::Sample);
    }
    let mut critic = nac.critic().clone();
    critic.solve().unwrap();
    critic.natural_gradient().to_vec()
}

/// Mean and standard error (over replicas) of each component.
fn mean_se(samples: &[Vec<f64>]) -> Vec<(f64, f64)> {
    let r = samples.len() as f64;
    (0..samples[0].len())
        .map(|i| {
            let mean = samples.iter().map(|v| v[i]).sum::<f64>() / r;
            let var = samples.iter().map(|v| (v[i] - mean).powi(2)).sum::<f64>() / (r - 1.0);
            (mean, (var / r).sqrt())
        })
        .collect()
}

/// Section 3.2 / `paper-in-brief.md`: with λ = 1 (the `γλ` trace, cleared at terminations)
/// the estimate of `w` does not depend on the value basis. On the same trajectories, a
/// constant value basis (which cannot represent `V`) and the quadratic basis (which can)
/// give the same `w` within Monte Carlo error, and both match the oracle's natural
/// gradient; at λ = 0 the constant basis is biased by many standard errors, so the check
/// has the power to see a basis dependence.
#[test]
fn at_lambda_one_w_does_not_depend_on_the_value_basis() {
    let (gamma, p) = (0.9, 0.2);
    let env = Terminating { lqr: lqr_1d(gamma), p };
    let policy = LinearGaussian::new(1, 1, &[-0.3], &[0.5], SigmaParam::Direct).unwrap();
    let truth = lqr_1d(gamma * (1.0 - p))
        .evaluate(&Matrix::from_diag(&[-0.3]), &[0.5])
        .unwrap()
        .natural_gradient_in_param(&[policy.dsigma_dparam(0)])
        .unwrap();
    let (replicas, samples) = (20, 20_000);
    let run = |lambda: f64| {
        let mut constant = Vec::new();
        let mut quadratic = Vec::new();
        let mut paired = Vec::new();
        for r in 0..replicas {
            let c = critic_w(&env, ConstantBasis::new(1), lambda, samples, r);
            let q = critic_w(&env, QuadraticBasis::new(1, 1.0).unwrap(), lambda, samples, r);
            paired.push(c.iter().zip(&q).map(|(a, b)| a - b).collect::<Vec<_>>());
            constant.push(c);
            quadratic.push(q);
        }
        (mean_se(&constant), mean_se(&quadratic), mean_se(&paired))
    };
    let (constant, quadratic, paired) = run(1.0);
    eprintln!(
        "lambda = 1: oracle {truth:?}, constant basis {constant:?}, quadratic basis {quadratic:?}, paired {paired:?}"
    );
    for i in 0..2 {
        let (d, se) = paired[i];
        assert!(d.abs() <= 4.0 * se, "lambda = 1, w[{i}]: constant - quadratic = {d} ± {se}");
        for (name, (m, se)) in [("constant", constant[i]), ("quadratic", quadratic[i])] {
            assert!(
                (m - truth[i]).abs() <= 4.0 * se,
                "lambda = 1, {name} basis w[{i}] = {m} ± {se}, oracle {}",
                truth[i]
            );
            // and the standard error is small enough for the check to mean something
            assert!(se <= 0.05 * truth[i].abs(), "{name} w[{i}]: se {se} vs {}", truth[i]);
        }
    }
    // the power of the check: at λ = 0 the constant basis misses V and biases w
    let (constant0, _, paired0) = run(0.0);
    eprintln!("lambda = 0: constant basis {constant0:?}, paired {paired0:?}");
    let z = (0..2).map(|i| paired0[i].0.abs() / paired0[i].1).fold(0.0, f64::max);
    let off = (0..2).map(|i| (constant0[i].0 - truth[i]).abs() / constant0[i].1).fold(0.0, f64::max);
    assert!(
        z > 10.0 && off > 10.0,
        "lambda = 0 showed no basis dependence: paired z {z}, off-oracle z {off}"
    );
}

/// LSTD-Q(λ) for λ > 0 on a noise-free single-input LQR with the quadratic basis (which
/// represents `V` exactly): every transition satisfies the Bellman equation exactly, so the
/// critic's `w` equals the oracle's natural gradient to rounding for every λ — checked for
/// λ = 0.5 and λ = 1, and with the truncating restarts of the experiments.
#[test]
fn lambda_positive_critic_recovers_the_oracle_natural_gradient() {
    let lqr = lqr_1d(0.9);
    let policy = LinearGaussian::new(1, 1, &[-0.3], &[0.5], SigmaParam::Direct).unwrap();
    let truth = lqr
        .evaluate(&Matrix::from_diag(&[-0.3]), &[0.5])
        .unwrap()
        .natural_gradient_in_param(&[policy.dsigma_dparam(0)])
        .unwrap();
    let restarting = nac::env::Restarting::new(lqr.clone(), 0.05).unwrap();
    for lambda in [0.5, 1.0] {
        for (name, w) in [
            ("plain", critic_w(&lqr, QuadraticBasis::new(1, 1.0).unwrap(), lambda, 400, 3)),
            ("restarting", critic_w(&restarting, QuadraticBasis::new(1, 1.0).unwrap(), lambda, 400, 3)),
        ] {
            for i in 0..2 {
                assert!(
                    (w[i] - truth[i]).abs() <= 1e-7 * truth[i].abs(),
                    "lambda = {lambda} ({name}): w {w:?} vs oracle {truth:?}"
                );
            }
        }
    }
}
