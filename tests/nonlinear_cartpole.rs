//! Issue 5, "Beyond the poster": NAC on the nonlinear cart-pole with a richer value basis
//! balances from a spread of initial states. Setup and measurements:
//! `docs/nonlinear-cartpole.md`; the same setup, with progress output and a seed sweep, is the
//! example `cargo run --release -p nac-algo --example nonlinear_cartpole`.

use nac::algo::convergence::ConvergenceTest;
use nac::algo::lstd_q::{CriticSolver, LstdQConfig};
use nac::algo::nac::{Budget, Nac, NacConfig, Termination};
use nac::env::{CartPoleNonlinear, Environment, Restarting};
use nac::policy::{
    Basis, ConcatBasis, GaussianRbfBasis, LinearGaussian, QuadraticBasis, SelectBasis, SigmaParam,
};
use rand::RngExt;
use rand_pcg::Pcg64;

/// Ten minutes of simulated time at 60 Hz (training budget and evaluation horizon).
const HORIZON: usize = 36_000;

/// 24 initial states: a grid `x ∈ {−0.5, 0, 0.5}` × `θ ∈ {±0.175, ±0.35}` at rest, and 12
/// fixed-seed draws with `|x|, |ẋ|, |θ̇| ≤ 0.5`, `|θ| ≤ 0.35`.
fn eval_states() -> Vec<[f64; 4]> {
    let mut states = Vec::with_capacity(24);
    for x in [-0.5, 0.0, 0.5] {
        for th in [-0.35, -0.175, 0.175, 0.35] {
            states.push([x, 0.0, th, 0.0]);
        }
    }
    let mut rng = Pcg64::new(2024, 7);
    for _ in 0..12 {
        states.push([
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.35..0.35),
            rng.random_range(-0.5..0.5),
        ]);
    }
    states
}

/// The first step at which the mean policy `u = Kx` leaves the admissible region from `x0`,
/// or `None` if it stays inside for `HORIZON` steps.
fn first_exit(env: &CartPoleNonlinear, k: &[f64], x0: &[f64; 4]) -> Option<usize> {
    let mut rng = Pcg64::new(0, 0); // never drawn from: the model is noise-free
    let (mut x, mut xn) = (*x0, [0.0; 4]);
    for t in 0..HORIZON {
        let u = [k.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>()];
        if env.step(&x, &u, &mut rng, &mut xn).truncated {
            return Some(t + 1);
        }
        x = xn;
    }
    None
}

#[test]
fn nac_with_an_rbf_value_basis_balances_the_nonlinear_cartpole_from_a_spread_of_states() {
    let env = CartPoleNonlinear::peters2003();
    let k_star = env.linearization().lqr().optimal().unwrap().k.as_slice().to_vec();
    // deliberately poor: a fifth of the linearization's optimal cart feedback
    let k0: Vec<f64> = k_star.iter().zip([0.2, 0.2, 1.0, 1.0]).map(|(k, f)| k * f).collect();
    let states = eval_states();

    let initial_exits: Vec<_> = states.iter().map(|s| first_exit(&env, &k0, s)).collect();
    let initial_fails = initial_exits.iter().filter(|e| e.is_some()).count();
    eprintln!("initial gain {k0:.3?}: leaves the region from {initial_fails}/{} states", states.len());
    assert!(
        initial_fails > 0,
        "the initial policy already balances from every state: the test shows nothing"
    );

    let quad = QuadraticBasis::new(4, 0.1).unwrap();
    let rbf = GaussianRbfBasis::grid(&[-0.3, -1.0], &[0.3, 1.0], &[3, 3], false).unwrap();
    let basis = ConcatBasis::new(quad, SelectBasis::new(rbf, 4, &[2, 3]).unwrap()).unwrap();
    assert_eq!(basis.dim(), 20);
    let policy = LinearGaussian::new(4, 1, &k0, &[0.7], SigmaParam::nc2008()).unwrap();
    let config = NacConfig {
        alpha: 30.0,
        beta: 0.0,
        critic: LstdQConfig { gamma: 0.99, lambda: 0.0, solver: CriticSolver::Exact { ridge: 0.0 } },
        convergence: ConvergenceTest::nc2008(200),
        rebuild_every: 0,
        max_state_norm: 1e6,
    };
    let learner_env = Restarting::discounted(env.clone()).unwrap();
    let mut nac = Nac::new(learner_env, policy, basis, config).unwrap();
    let summary = nac.run(&mut Pcg64::new(1, 1), Budget::steps(HORIZON), |_, _| true);
    let k = nac.policy().gain().to_vec();
    eprintln!("after {summary:?}: K = {k:.3?}, σ = {:.3}", nac.policy().sigma(0));
    assert_eq!(summary.reason, Termination::StepBudget, "{summary:?}");
    assert!(summary.updates > 0);

    let exits: Vec<_> = states.iter().map(|s| first_exit(&env, &k, s)).collect();
    for ((s, e0), e) in states.iter().zip(&initial_exits).zip(&exits) {
        eprintln!("x0 = {s:.3?}: initial {e0:?}, learned {e:?}");
    }
    let failed: Vec<_> = states.iter().zip(&exits).filter(|(_, e)| e.is_some()).collect();
    assert!(failed.is_empty(), "the learned mean policy K = {k:?} leaves the region from {failed:?}");
}
