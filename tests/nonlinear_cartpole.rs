//! Issue 5, "Beyond the poster": NAC on the nonlinear cart-pole with a richer value basis
//! balances from a spread of initial states. Setup and measurements:
//! `docs/nonlinear-cartpole.md`; the same setup, with progress output and a seed sweep, is the
//! example `cargo run --release -p nac-algo --example nonlinear_cartpole`.

use nac::algo::{Budget, Nac, Termination};
use nac::env::{CartPoleNonlinear, Restarting};
use nac::policy::{LinearGaussian, SigmaParam};
use rand_pcg::Pcg64;

#[path = "../crates/nac-algo/examples/nonlinear_cartpole/setup.rs"]
mod setup;
use setup::{HORIZON, ValueBasis, eval_states, initial_gain, nac_params, rollout, value_basis};

/// The first step at which the mean policy `u = Kx` leaves the admissible region from `x0`,
/// or `None` if it stays inside for `HORIZON` steps.
fn first_exit(env: &CartPoleNonlinear, k: &[f64], x0: &[f64; 4]) -> Option<usize> {
    rollout(env, k, x0).0
}

#[test]
fn nac_with_an_rbf_value_basis_balances_the_nonlinear_cartpole_from_a_spread_of_states() {
    let env = CartPoleNonlinear::peters2003();
    // deliberately poor: a fifth of the linearization's optimal cart feedback
    let k0 = initial_gain(&env);
    let states = eval_states();

    let initial_exits: Vec<_> = states.iter().map(|s| first_exit(&env, &k0, s)).collect();
    let initial_fails = initial_exits.iter().filter(|e| e.is_some()).count();
    eprintln!("initial gain {k0:.3?}: leaves the region from {initial_fails}/{} states", states.len());
    assert!(
        initial_fails > 0,
        "the initial policy already balances from every state: the test shows nothing"
    );

    let basis = value_basis(ValueBasis::QuadraticPlusRbf);
    assert_eq!(basis.dim(), 20);
    let policy = LinearGaussian::new(4, 1, &k0, &[0.7], SigmaParam::nc2008()).unwrap();
    let config = nac_params();
    let learner_env = Restarting::discounted(env.clone()).unwrap();
    let mut nac = Nac::new(config, &learner_env, policy, basis).unwrap();
    let summary = nac::algo::run(&mut nac, &learner_env, &mut Pcg64::new(1, 1), Budget::steps(HORIZON));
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
