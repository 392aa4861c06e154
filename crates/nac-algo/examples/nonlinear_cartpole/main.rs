//! NAC on the nonlinear cart-pole with a richer value basis (issue 5, "Beyond the poster").
//!
//! ```text
//! cargo run --release -p nac-algo --example nonlinear_cartpole            # one run, seed 1
//! cargo run --release -p nac-algo --example nonlinear_cartpole -- --sweep 10
//! ```
//!
//! Setup (see `docs/nonlinear-cartpole.md`; the test `tests/nonlinear_cartpole.rs` uses the
//! same one):
//!
//! - Environment: [`CartPoleNonlinear::peters2003`] (Euler, 60 Hz, acceleration input,
//!   `θ̈ = ν sin θ + (ν/g) u cos θ`), start `N(0, 0.1² I)`, reset on leaving `|θ| ≤ π/6`,
//!   `|x| ≤ 1.5` (a truncation), plus a restart with probability `1 − γ` after every step
//!   (also a truncation, so the critic bootstraps). Without the restart a good policy
//!   balances forever, the state decays to the origin and the critic's data stops informing
//!   the non-quadratic features: with `Exact { ridge: 0 }` nearly every solve is singular
//!   (0–3 actor updates in 36 000 steps), and a ridge of 1e-8…1e-2 biases `w` enough to wreck
//!   the policy. With the restart the samples follow `d^π` (normalized discounted), the
//!   distribution under which `F` and the natural gradient are defined.
//! - Policy: linear-Gaussian `u ~ N(Kx, σ²)`, `σ = 0.1 + 1/(1 + e^η)` (NC-2008), from the
//!   poor gain `K₀ = K*·[0.2, 0.2, 1, 1]` (weak cart feedback; locally stable, but it loses
//!   the cart from many of the evaluation states) and `σ₀ = 0.7`.
//! - Value basis (20 features): the 10 quadratic monomials of `x/0.1` plus a constant (exact
//!   for the linearization) and 3 × 3 Gaussian RBFs over the pendulum coordinates `(θ, θ̇)`
//!   (centres `θ ∈ {−0.3, 0, 0.3}`, `θ̇ ∈ {−1, 0, 1}`, widths 0.3 and 1). The nonlinearity of
//!   the dynamics is entirely in `θ`, so the leading departure of `V` from a quadratic is a
//!   function of `(θ, θ̇)`.
//! - NAC: `α = 30`, `β = 0`, `λ = 0`, exact critic with no ridge, NC-2008's 1° one-step test
//!   armed after 200 samples (the linear cart-pole's settings), 36 000 steps (10 minutes of
//!   simulated time).
//! - Evaluation: the mean policy `u = Kx` (σ → 0) from 24 states (a grid `x ∈ {−0.5, 0, 0.5}`
//!   × `θ ∈ {±0.175, ±0.35}` at rest, and 12 fixed-seed draws with `|x|, |ẋ|, |θ̇| ≤ 0.5`,
//!   `|θ| ≤ 0.35`), each for 36 000 steps.

use nac_algo::nac::{Nac, NacUpdate};
use nac_algo::{Budget, Executor, Termination};
use nac_env::{CartPoleNonlinear, Restarting};
use nac_policy::{Basis, LinearGaussian, SigmaParam};
use rand_pcg::Pcg64;

mod setup;
use setup::{HORIZON, ValueBasis, eval_states, initial_gain, nac_params, rollout, value_basis};

/// Number of evaluation states the mean policy fails from, and the mean discounted return.
fn evaluate(env: &CartPoleNonlinear, k: &[f64], states: &[[f64; 4]]) -> (usize, f64) {
    let runs: Vec<_> = states.iter().map(|s| rollout(env, k, s)).collect();
    let fails = runs.iter().filter(|r| r.0.is_some()).count();
    (fails, runs.iter().map(|r| r.1).sum::<f64>() / states.len() as f64)
}

struct Outcome {
    reason: Termination,
    updates: usize,
    gain: Vec<f64>,
    sigma: f64,
    fails: usize,
    mean_return: f64,
}

fn train(kind: ValueBasis, seed: u128, verbose: bool) -> Outcome {
    let env = CartPoleNonlinear::peters2003();
    let states = eval_states();
    let policy = LinearGaussian::new(4, 1, &initial_gain(&env), &[0.7], SigmaParam::nc2008()).expect("valid");
    let learner_env = Restarting::discounted(env.clone()).expect("gamma < 1");
    let mut nac = Nac::new(nac_params(), &learner_env, policy, value_basis(kind)).expect("valid");
    let summary = Executor::new(Budget::steps(HORIZON))
        .observe_every(1, |n: &Nac<LinearGaussian, Box<dyn Basis>>, d: &NacUpdate| {
            if verbose && (d.update <= 3 || d.update.is_multiple_of(20)) {
                let p = n.policy();
                let (fails, ret) = evaluate(&env, p.gain(), &states);
                println!(
                    "{:>6} {:>6} {:>8.2?} {:>6.3} {:>9.2e} {:>9.1e} {:>6}/{} {:>9.3}",
                    d.update,
                    d.step,
                    p.gain(),
                    p.sigma(0),
                    d.w_norm,
                    d.critic_condition,
                    fails,
                    states.len(),
                    ret
                );
            }
            true
        })
        .run(&mut nac, &learner_env, &mut Pcg64::new(seed, 1));
    let gain = nac.policy().gain().to_vec();
    let (fails, mean_return) = evaluate(&env, &gain, &states);
    Outcome {
        reason: summary.reason,
        updates: summary.updates,
        gain,
        sigma: nac.policy().sigma(0),
        fails,
        mean_return,
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let sweep = args.iter().position(|a| a == "--sweep").map(|i| {
        args.get(i + 1).and_then(|v| v.parse::<u128>().ok()).expect("--sweep takes a number of seeds")
    });

    let env = CartPoleNonlinear::peters2003();
    let states = eval_states();
    let k_star = env.linearization().lqr().optimal().expect("stabilizable").k.as_slice().to_vec();
    let k0 = initial_gain(&env);
    let (f_star, r_star) = evaluate(&env, &k_star, &states);
    let (f0, r0) = evaluate(&env, &k0, &states);
    println!(
        "nonlinear cart-pole, {} evaluation states, {HORIZON} steps each (mean policy u = Kx)",
        states.len()
    );
    println!("  K* of the linearization {k_star:.2?}: fails from {f_star}, mean return {r_star:.3}");
    println!("  initial gain K0         {k0:.2?}: fails from {f0}, mean return {r0:.3}");

    let t = std::time::Instant::now();
    println!("\ntraining NAC, value basis quadratic + 3x3 RBF over (θ, θ̇), seed 1");
    println!(
        "{:>6} {:>6} {:>36} {:>6} {:>9} {:>9} {:>8} {:>9}",
        "update", "step", "K", "σ", "|w|", "cond(A)", "fails", "return"
    );
    let out = train(ValueBasis::QuadraticPlusRbf, 1, true);
    let elapsed = t.elapsed();
    println!(
        "ended: {:?} after {} updates in {elapsed:.2?}\nlearned K {:.3?}, σ {:.3}",
        out.reason, out.updates, out.gain, out.sigma
    );

    println!("\nfinal evaluation (first step outside the admissible region, or 'ok'):");
    println!("{:>32}  {:>8} {:>8}", "initial state [x, ẋ, θ, θ̇]", "K0", "learned");
    for s in &states {
        let show = |r: (Option<usize>, f64)| r.0.map_or("ok".to_string(), |t| format!("{t}"));
        let st = format!("[{:6.3}, {:6.3}, {:6.3}, {:6.3}]", s[0], s[1], s[2], s[3]);
        println!("{st:>32}  {:>8} {:>8}", show(rollout(&env, &k0, s)), show(rollout(&env, &out.gain, s)));
    }
    println!(
        "learned mean policy: fails from {} of {}, mean discounted return {:.3} (K*: {r_star:.3}, K0: {r0:.3})",
        out.fails,
        states.len(),
        out.mean_return
    );

    if let Some(n) = sweep {
        println!("\nseed sweep: {n} seeds per value basis");
        println!("{:>20} {:>5} {:>8} {:>6} {:>10}  ended", "basis", "seed", "updates", "fails", "return");
        for kind in [ValueBasis::Quadratic, ValueBasis::QuadraticPlusRbf] {
            for seed in 1..=n {
                let o = train(kind, seed, false);
                println!(
                    "{:>20} {seed:>5} {:>8} {:>6} {:>10.3}  {:?}",
                    format!("{kind:?}"),
                    o.updates,
                    o.fails,
                    o.mean_return,
                    o.reason
                );
            }
        }
    }
}
