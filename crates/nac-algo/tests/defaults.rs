//! `NacParams::default()` with only environment, policy and basis given: on 24 random stable
//! LQRs (2–4 states, 1–2 inputs, from `K = 0`, `σ = 1`, see `support/defaults_cases.rs`) and
//! on 4 starts of the shipped cart-pole config, 50 000 steps must bring the noise-free return
//! `J(K, 0)` within 1% of `J*`. The study behind the defaults is
//! `examples/defaults_study.rs`.

mod support;

use nac_algo::prelude::*;
use nac_policy::prelude::*;
use support::defaults_cases::*;

/// The basis scale of the random systems (`s0 = I`: states of order 1).
const LQR_SCALE: f64 = 1.0;
/// The cart-pole's shipped basis scale (states of order 0.1).
const CARTPOLE_SCALE: f64 = 0.1;

/// Trains every case with `params` and returns the failures as `(name, gap)`.
fn failures(params: NacParams) -> Vec<(String, f64)> {
    let mut out = Vec::new();
    let mut gaps = Vec::new();
    for (i, case) in all_cases(11, 24, 4).iter().enumerate() {
        let scale = if case.cartpole.is_some() { CARTPOLE_SCALE } else { LQR_SCALE };
        let o = train(case, params, SigmaParam::nc2008(), scale, STEPS, 1 + i as u64);
        gaps.push(o.gap);
        if o.gap.is_nan() || o.gap > TARGET_GAP {
            out.push((case.name.clone(), o.gap));
        }
    }
    gaps.sort_by(f64::total_cmp);
    eprintln!(
        "gaps: median {:.2e}, max {:.2e}; failures {out:?}",
        gaps[gaps.len() / 2],
        gaps[gaps.len() - 1]
    );
    out
}

#[test]
fn defaults_reach_one_percent_of_j_star_on_random_lqrs_and_the_cartpole() {
    let failed = failures(NacParams::default());
    assert!(failed.is_empty(), "NacParams::default() missed 1% of J* on {failed:?}");
}

#[test]
fn the_check_detects_a_bad_step() {
    // a fixed step far too small to move the gain: every system stays at its start
    let failed = failures(NacParams::fixed(1e-6));
    assert!(failed.len() >= 20, "only {} failures detected: {failed:?}", failed.len());
}
