//! `NacParams::default()` with only environment, policy and the environment's default basis
//! (`default_quadratic_basis`) given: on 24 random stable LQRs (2–4 states, 1–2 inputs, from
//! `K = 0`, `σ = 1`, see `support/defaults_cases.rs`) and on 4 starts of the shipped
//! cart-pole config, 50 000 steps must bring the noise-free return `J(K, 0)` within 1% of
//! `J*`, end on a stable gain, and end by the budget or the convergence test. The study
//! behind the defaults is `examples/defaults_study.rs`.

mod support;

use nac_algo::prelude::*;
use support::defaults_cases::*;

/// Trains every case and returns each outcome with its name.
fn outcomes(params: NacParams, setup: Setup) -> Vec<(String, Outcome)> {
    let out: Vec<(String, Outcome)> = all_cases(11, 24, 4)
        .iter()
        .enumerate()
        .map(|(i, case)| (case.name.clone(), train(case, params, setup, 1 + i as u64)))
        .collect();
    let mut gaps: Vec<f64> = out.iter().map(|(_, o)| o.gap).collect();
    gaps.sort_by(f64::total_cmp);
    eprintln!("gaps: median {:.2e}, max {:.2e}", gaps[gaps.len() / 2], gaps[gaps.len() - 1]);
    out
}

fn missed(o: &Outcome) -> bool {
    o.gap.is_nan() || o.gap > TARGET_GAP
}

#[test]
fn defaults_reach_one_percent_of_j_star_on_random_lqrs_and_the_cartpole() {
    let out = outcomes(NacParams::default(), Setup::defaults());
    let failed: Vec<_> = out.iter().filter(|(_, o)| missed(o)).map(|(n, o)| (n, o.gap, o.best_gap)).collect();
    assert!(
        failed.is_empty(),
        "NacParams::default() missed 1% of J* on (name, final gap, best gap) {failed:?}"
    );
    for (name, o) in &out {
        // every trial ends by its budget or the convergence test, on a gain the oracle calls stable
        assert!(
            matches!(o.reason, Termination::StepBudget | Termination::Converged),
            "{name}: ended {:?}",
            o.reason
        );
        assert_eq!(o.final_stable, Some(true), "{name}: {o:?}");
    }
}

#[test]
fn the_check_detects_a_learner_that_does_not_move() {
    // a fixed step far too small to move the gain: every system stays at its start
    let out = outcomes(NacParams::fixed(1e-6), Setup::defaults());
    let failed = out.iter().filter(|(_, o)| missed(o)).count();
    assert!(failed >= 20, "only {failed} failures detected");
    for (name, o) in &out {
        // it stays where it started: stable, and the run ends by its budget
        assert_eq!((&o.reason, o.final_stable), (&Termination::StepBudget, Some(true)), "{name}: {o:?}");
    }
}

#[test]
fn the_check_detects_a_learner_that_moves_the_wrong_way() {
    // negated rewards: the same learner ascends the cost, so the gain walks away from K*
    let out = outcomes(NacParams::default(), Setup { reversed: true, ..Setup::defaults() });
    for (name, o) in &out {
        eprintln!(
            "{name}: gap0 {:.2e} gap {:.2e} best {:.2e} {:?} {:?}",
            o.gap0, o.gap, o.best_gap, o.reason, o.final_stable
        );
    }
    let failed = out.iter().filter(|(_, o)| missed(o)).count();
    assert_eq!(failed, out.len(), "a learner moving the wrong way passed the check");
}
