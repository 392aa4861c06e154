//! The program of `docs/guide.md` (`examples/guide.rs`), run as a test: what the guide says
//! about it must hold.

#[allow(dead_code)]
#[path = "../examples/guide.rs"]
mod guide;

use guide::{Config, PointMass, point_mass_lqr, train};
use nac_algo::prelude::*;
use nac_env::prelude::*;
use nac_policy::prelude::*;

/// The hand-written environment and its `Lqr` twin are the same system: same next state and
/// reward from the same state and action.
#[test]
fn the_point_mass_and_its_lqr_twin_agree_step_by_step() {
    let (env, lqr) = (PointMass, point_mass_lqr().unwrap());
    assert_eq!((env.state_dim(), env.action_dim()), (lqr.state_dim(), lqr.action_dim()));
    assert_eq!(env.discount(), lqr.discount());
    let mut rng = Pcg64::new(7, 0);
    let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
    for i in 0..50 {
        let x = [0.3 * i as f64 - 7.0, 1.1 - 0.05 * i as f64];
        let u = [0.2 * i as f64 - 4.0];
        let (s, t) = (env.step(&x, &u, &mut rng, &mut a), lqr.step(&x, &u, &mut rng, &mut b));
        assert!((s.reward - t.reward).abs() <= 1e-12 * t.reward.abs(), "{x:?} {u:?}: {s:?} vs {t:?}");
        for (p, q) in a.iter().zip(&b) {
            assert!((p - q).abs() <= 1e-14, "{x:?} {u:?}: {a:?} vs {b:?}");
        }
        assert!(!s.terminated && !s.truncated);
    }
    // leaving the box is a truncation, not a termination
    let s = env.step(&[9.99, 1.0], &[0.0], &mut rng, &mut a);
    assert!(s.truncated && !s.terminated);
}

/// With the defaults, NAC learns the optimal gain of the user's system: `J(K, 0)` within 1%
/// of `J*` early, and to rounding by the end of the 20 000 steps, on every seed.
#[test]
fn defaults_reach_the_optimal_gain_on_every_seed() {
    for seed in 1..=4 {
        let o = train(&Config { seed, ..Config::default() }).unwrap();
        assert_eq!(o.reason, Termination::StepBudget, "seed {seed}");
        assert_eq!(o.steps, 20_000);
        assert!(o.j <= o.j_star + 1e-12 * o.j_star.abs(), "seed {seed}: J = {} above J* = {}", o.j, o.j_star);
        assert!(o.j >= o.j_star * 1.01, "seed {seed}: J(K, 0) = {} not within 1% of J* = {}", o.j, o.j_star);
        assert!(o.gap() < 1e-12, "seed {seed}: gap {:e}", o.gap());
        for (k, ks) in o.k.iter().zip(&o.k_star) {
            assert!((k - ks).abs() < 1e-6, "seed {seed}: K = {:?}, K* = {:?}", o.k, o.k_star);
        }
        let first = o.first_within_1pct.expect("never within 1%");
        assert!(first <= 3_000, "seed {seed}: first within 1% after {first} steps");
        // σ ends on the floor of SigmaParam::nc2008()
        let floor = SigmaParam::nc2008().sigma_range().0;
        assert!((o.sigma - floor).abs() < 1e-9, "seed {seed}: σ = {}", o.sigma);
        assert!(o.curve.iter().all(|p| p.gap.is_finite() && p.gap >= -1e-15));
    }
}

/// The fixed step works when α is tuned and fails when it is not: α = 1 gets within 1%,
/// α = 30 ends its budget normally with a gain that does not stabilize (the box's
/// truncations hide it; only the oracle shows it).
#[test]
fn the_fixed_step_needs_a_tuned_alpha() {
    let o = train(&Config { params: NacParams::fixed(1.0), ..Config::default() }).unwrap();
    assert!(o.gap() < 0.01, "α = 1: gap {:e}", o.gap());
    let o = train(&Config { params: NacParams::fixed(30.0), ..Config::default() }).unwrap();
    assert_eq!(o.reason, Termination::StepBudget);
    assert_eq!(o.j, f64::NEG_INFINITY, "α = 30: K = {:?}", o.k);
    assert!(o.first_within_1pct.is_none());
}

/// Without a floor on σ the constant-KL step drives σ to zero: the gain is found, then the
/// critic's condition explodes and the gain is spoiled.
#[test]
fn log_sigma_collapses_and_spoils_the_gain() {
    let o = train(&Config { sigma_param: SigmaParam::Log, curve_every: 1, ..Config::default() }).unwrap();
    let best = o.curve.iter().map(|p| p.gap).fold(f64::INFINITY, f64::min);
    let worst_cond = o.curve.iter().map(|p| p.condition).fold(0.0, f64::max);
    assert!(best < 1e-6, "best gap {best:e}");
    assert!(o.gap() > 0.1, "final gap {:e}", o.gap());
    assert!(o.sigma < 1e-3, "σ = {:e}", o.sigma);
    assert!(worst_cond > 1e12, "condition {worst_cond:e}");
}

/// The basis scale should be the size of the states (here ~0.02–0.3): 0.1 is exact to
/// rounding, 10 leaves the critic ill-conditioned and the gain visibly off.
#[test]
fn a_basis_scale_far_above_the_states_costs_accuracy() {
    let run = |basis_scale| train(&Config { basis_scale, curve_every: 1, ..Config::default() }).unwrap();
    let (good, bad) = (run(0.1), run(10.0));
    let cond = |o: &guide::Outcome| o.curve.iter().map(|p| p.condition).fold(0.0, f64::max);
    assert!(good.gap() < 1e-14 && cond(&good) < 1e6, "{:e} {:e}", good.gap(), cond(&good));
    assert!(bad.gap() > 1e-6 && cond(&bad) > 1e10, "{:e} {:e}", bad.gap(), cond(&bad));
}
