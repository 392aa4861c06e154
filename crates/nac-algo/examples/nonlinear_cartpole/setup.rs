//! The nonlinear cart-pole setup shared by this example and the root test
//! `tests/nonlinear_cartpole.rs` (which includes this file by path): the evaluation states,
//! the deliberately poor initial gain, the value bases, NAC's settings and the evaluation
//! rollout of the mean policy.

#![allow(dead_code)]

use nac_algo::StepRule;
use nac_algo::convergence::ConvergenceTest;
use nac_algo::lstd_q::CriticSolver;
use nac_algo::nac::NacParams;
use nac_env::{CartPoleNonlinear, Environment};
use nac_policy::{Basis, ConcatBasis, GaussianRbfBasis, QuadraticBasis, SelectBasis};
use rand::RngExt;
use rand_pcg::Pcg64;

/// Ten minutes of simulated time at 60 Hz (training budget and evaluation horizon).
pub const HORIZON: usize = 36_000;

/// Which value basis to use.
#[derive(Clone, Copy, Debug)]
pub enum ValueBasis {
    /// The quadratic monomials of `x/0.1` plus a constant (11 features).
    Quadratic,
    /// Those plus 3 × 3 RBFs over `(θ, θ̇)` (20 features).
    QuadraticPlusRbf,
}

/// The value basis of the given kind (11 or 20 features).
pub fn value_basis(kind: ValueBasis) -> Box<dyn Basis> {
    let quad = QuadraticBasis::new(4, 0.1).expect("valid");
    match kind {
        ValueBasis::Quadratic => Box::new(quad),
        ValueBasis::QuadraticPlusRbf => {
            let rbf = GaussianRbfBasis::grid(&[-0.3, -1.0], &[0.3, 1.0], &[3, 3], false).expect("valid");
            Box::new(
                ConcatBasis::new(quad, SelectBasis::new(rbf, 4, &[2, 3]).expect("2 coordinates"))
                    .expect("same input"),
            )
        }
    }
}

/// The linear cart-pole's NAC settings: the fixed step α = 30, β = λ = 0, exact critic with
/// no ridge, 1° test after 200 samples (the critic's γ is the environment's, 0.99).
pub fn nac_params() -> NacParams {
    NacParams {
        step: StepRule::Fixed { alpha: 30.0 },
        beta: 0.0,
        lambda: 0.0,
        solver: CriticSolver::Exact { ridge: 0.0 },
        convergence: ConvergenceTest::nc2008(200),
        rebuild_every: 0,
        max_state_norm: 1e6,
        ..NacParams::default()
    }
}

/// A deliberately poor initial gain: a fifth of the linearization's optimal cart feedback.
pub fn initial_gain(env: &CartPoleNonlinear) -> Vec<f64> {
    let k_star = env.linearization().lqr().optimal().expect("stabilizable").k;
    k_star.as_slice().iter().zip([0.2, 0.2, 1.0, 1.0]).map(|(k, f)| k * f).collect()
}

/// 24 initial states: a grid `x ∈ {−0.5, 0, 0.5}` × `θ ∈ {±0.175, ±0.35}` at rest, and 12
/// fixed-seed draws with `|x|, |ẋ|, |θ̇| ≤ 0.5`, `|θ| ≤ 0.35`.
pub fn eval_states() -> Vec<[f64; 4]> {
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

/// A deterministic rollout of `u = Kx`: the step at which it left the admissible region (if
/// it did within `HORIZON`) and the discounted return up to then.
pub fn rollout(env: &CartPoleNonlinear, k: &[f64], x0: &[f64; 4]) -> (Option<usize>, f64) {
    let mut rng = Pcg64::new(0, 0); // never drawn from: the model is noise-free
    let (mut x, mut xn) = (*x0, [0.0; 4]);
    let (mut ret, mut disc) = (0.0, 1.0);
    for t in 0..HORIZON {
        let u = [k.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>()];
        let st = env.step(&x, &u, &mut rng, &mut xn);
        ret += disc * st.reward;
        disc *= env.discount();
        if st.truncated {
            return (Some(t + 1), ret);
        }
        x = xn;
    }
    (None, ret)
}
