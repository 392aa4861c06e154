//! Cross-crate tests of the paper's claims: the policy crate's scores and Fisher matrices,
//! the environments' oracles and the critic must agree with each other.
//!
//! (The full experiments live in `cargo xtask reproduce`; these are the fast checks.)

use nac::algo::convergence::ConvergenceTest;
use nac::algo::lstd_q::CriticSolver;
use nac::algo::nac::{Nac, NacParams, StepEvent};
use nac::env::{CartPoleLinear, Environment, Lqr, LqrParams};
use nac::linalg::Matrix;
use nac::policy::{LinearGaussian, Policy, QuadraticBasis, SigmaParam};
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
    for e in 0..4 {
        let mean = sum[e] / nf;
        let se = ((sum2[e] / nf - mean * mean) / (nf - 1.0)).sqrt();
        let truth = f.as_slice()[e];
        assert!((mean - truth).abs() <= 4.0 * se + 1e-12, "entry {e}: MC {mean} ± {se}, oracle {truth}");
    }
    // the off-diagonal (gain, σ) block is zero in the oracle; the MC estimate is consistent with it
    assert_eq!(f.get(0, 1), 0.0);
}
