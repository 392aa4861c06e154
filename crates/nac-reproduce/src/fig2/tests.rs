//! Tests of Fig. 2: the rate search, the pass rule, the step counts, the vanilla trials.

use super::vanilla::vanilla_trial;
use super::*;
use crate::Silent;

/// A NAC curve of `n` updates, 200 steps each after a first one of `first` steps.
fn curve(n: usize, first: usize) -> Curve {
    let mut c = vec![(0, 0, -20.0)];
    for u in 1..=n {
        c.push((u, first + 200 * (u - 1), -11.0));
    }
    c
}

#[test]
fn vanilla_steps_borrow_nacs_count_then_continue_at_its_mean() {
    let c = curve(4, 500); // steps 500, 700, 900, 1100
    // u ≤ n: NAC's own step count at its u-th update (u = 0 is the start)
    assert_eq!(vanilla_steps(&c, 0), Ok(0.0));
    assert_eq!(vanilla_steps(&c, 1), Ok(500.0));
    assert_eq!(vanilla_steps(&c, 4), Ok(1100.0));
    // u > n: continued at NAC's mean steps per update, 1100/4 = 275
    assert_eq!(vanilla_steps(&c, 5), Ok(1375.0));
    assert_eq!(vanilla_steps(&c, 14), Ok(1100.0 + 10.0 * 275.0));
    // n = 0: NAC made no update, so there is no step count to borrow — a typed error
    assert_eq!(vanilla_steps(&curve(0, 0), 3), Err(Fig2Error::NoNacUpdate { update: 3 }));
    assert_eq!(vanilla_steps(&[], 0), Err(Fig2Error::NoNacUpdate { update: 0 }));
}

#[test]
fn a_typed_failure_or_nan_fails_the_claim_never_passes_it() {
    let ok = |f: &[String]| judge(Some(3500.0), Some(300_000.0), None, 0.97, f, PAPER_RATIO);
    assert!(ok(&[]));
    assert!(!ok(&["policy 3: NAC made no actor update".into()]));
    // a NaN in a median is an error, never "beyond the budget"
    assert_eq!(median_opt(&[Some(1.0), Some(f64::NAN), None]), Err(()));
    // a vanilla median beyond the budget passes only if the bound at the budget does
    assert!(judge(Some(3500.0), None, Some(20_000.0), 0.97, &[], PAPER_RATIO));
    assert!(!judge(Some(3500.0), None, Some(10_000.0), 0.97, &[], PAPER_RATIO));
    assert!(!judge(Some(3500.0), None, None, 0.97, &[], PAPER_RATIO));
    // no NAC median, too few NAC successes, a ratio below 5
    assert!(!judge(None, Some(1e6), None, 0.97, &[], PAPER_RATIO));
    assert!(!judge(Some(3500.0), Some(1e6), None, 0.94, &[], PAPER_RATIO));
    assert!(!judge(Some(3500.0), Some(17_000.0), None, 0.97, &[], PAPER_RATIO));
    // the quick run requires its smaller ratio (4.86 passes), and nothing else is relaxed
    let quick = Fig2Settings::new(true, false).required_ratio();
    assert!(judge(Some(3500.0), Some(17_000.0), None, 0.97, &[], quick));
    assert!(!judge(Some(3500.0), Some(17_000.0), None, 0.94, &[], quick));
    assert!(!judge(Some(3500.0), Some(17_000.0), None, 0.97, &["x".into()], quick));
    // a quick ratio that falls short fails the quick claim (2.9 < 3), beyond the budget too
    assert!(!judge(Some(3500.0), Some(10_000.0), None, 0.97, &[], quick));
    assert!(!judge(Some(3500.0), None, Some(10_000.0), 0.97, &[], quick));
    assert!(judge(Some(3500.0), None, Some(10_500.0), 0.97, &[], quick));
    // the noisy quick extension is held to the same ratio, the full runs to the paper's
    assert_eq!(Fig2Settings::new(true, true).required_ratio(), QUICK_RATIO);
    assert_eq!(Fig2Settings::new(false, false).required_ratio(), PAPER_RATIO);
    assert_eq!(Fig2Settings::new(false, true).required_ratio(), PAPER_RATIO);
}

/// A synthetic monotone success rule with a known threshold.
fn search_with_threshold(threshold: f64) -> (RateSearch, usize) {
    let mut calls = 0;
    let r = bisect_rate(&VANILLA_RATE_GRID, RATE_RELATIVE_WIDTH, |rate| {
        calls += 1;
        Ok(rate <= threshold)
    })
    .unwrap();
    (r, calls)
}

#[test]
fn the_rate_bisection_brackets_the_threshold_to_two_percent() {
    for threshold in [0.17, 0.1234, 0.29, 0.0011, 0.5] {
        let (r, calls) = search_with_threshold(threshold);
        let hi = r.first_failing.unwrap();
        assert!(r.rate <= threshold && threshold < hi, "{threshold}: [{}, {hi})", r.rate);
        assert!((hi - r.rate) / r.rate <= RATE_RELATIVE_WIDTH, "{threshold}: [{}, {hi}]", r.rate);
        // every trial is consistent with the rule, and the bisection is logarithmic
        assert!(r.trials.iter().all(|&(rate, pass)| pass == (rate <= threshold)));
        assert_eq!(calls, r.trials.len());
        assert!(calls <= VANILLA_RATE_GRID.len() + 8, "{calls} trials");
    }
    // exactly a grid rate: it passes, the bracket is [grid rate, the next midpoint)
    let (r, _) = search_with_threshold(0.1);
    assert!(r.rate <= 0.1 && r.first_failing.unwrap() > 0.1);
}

#[test]
fn the_rate_search_reports_unbracketed_and_failing_grids() {
    // the largest grid rate passes: no failing rate is known
    let (r, calls) = search_with_threshold(50.0);
    assert_eq!((r.rate, r.first_failing, calls), (10.0, None, 1));
    // no grid rate passes: an error, not a rate
    let e = bisect_rate(&VANILLA_RATE_GRID, 0.02, |_| Ok(false)).unwrap_err();
    assert!(matches!(e, Fig2Error::NoPassingRate { .. }));
    // a trial's error is passed on
    let e = bisect_rate(&VANILLA_RATE_GRID, 0.02, |_| Err(Fig2Error::NoNacUpdate { update: 1 })).unwrap_err();
    assert_eq!(e, Fig2Error::NoNacUpdate { update: 1 });
    // bad inputs
    assert!(bisect_rate(&[], 0.02, |_| Ok(true)).is_err());
    assert!(bisect_rate(&[0.1, f64::NAN], 0.02, |_| Ok(true)).is_err());
    assert!(bisect_rate(&[0.1], 0.0, |_| Ok(true)).is_err());
}

/// The trial on the real cart-pole: at a tiny rate nobody diverges and, within a short
/// budget, nobody reaches the target; at a huge one everybody diverges.
#[test]
fn vanilla_trials_count_reached_and_diverged_policies() {
    let env = CartPoleLinear::peters2003();
    let lqr = env.lqr().clone();
    let opt = lqr.optimal().unwrap();
    let policies = initial_policies(&lqr, opt.k.as_slice(), 6, 2003);
    let target = opt.j - 0.01 * opt.j.abs();
    let slow = vanilla_trial(&lqr, &policies, 1e-6, 50, target, 6, false, "test", &Silent).unwrap();
    assert_eq!((slow.reached(), slow.failed(), slow.pass), (0, 0, false));
    assert!(slow.outcomes.iter().all(|o| *o == VanillaOutcome::Budget));
    let wild = vanilla_trial(&lqr, &policies, 100.0, 50, target, 1, false, "test", &Silent).unwrap();
    assert_eq!((wild.reached(), wild.failed(), wild.pass), (0, 6, false));
}

/// A Fig. 2 smaller than the quick run (3 policies, short budgets).
fn tiny(noise: bool) -> Fig2Settings {
    Fig2Settings {
        n_policies: 3,
        nac_step_budget: 20_000,
        vanilla_updates: 2_000,
        window_policies: if noise { 2 } else { 0 },
        ..Fig2Settings::new(true, noise)
    }
}

fn claim<'a>(out: &'a ExperimentOutput, id: &str) -> &'a Claim {
    out.claims.iter().find(|c| c.id == id).unwrap_or_else(|| panic!("no claim {id}"))
}

#[test]
fn settings_are_checked_before_anything_runs() {
    for bad in [
        Fig2Settings { n_policies: 0, ..tiny(false) },
        Fig2Settings { nac_step_budget: 0, ..tiny(false) },
        Fig2Settings { vanilla_updates: 0, ..tiny(false) },
        Fig2Settings { window_policies: 4, ..tiny(true) },
        Fig2Settings { window_policies: 1, ..tiny(false) },
    ] {
        let e = run(&bad, 2003, &Silent).unwrap_err();
        assert!(e.starts_with("fig2: "), "{bad:?}: {e}");
    }
    // the published sizes are valid
    for (quick, noise) in [(false, false), (false, true), (true, false), (true, true)] {
        Fig2Settings::new(quick, noise).validate().unwrap();
    }
}

/// NAC runs too short for one actor update (fewer steps than the minimum samples): vanilla's
/// step counts are undefined, which the claim lists as typed failures and fails on; with no
/// NAC success to match, the largest grid rate passes and no failing rate is known.
#[test]
fn nac_runs_without_an_update_fail_the_claim_with_typed_failures() {
    let s = Fig2Settings { nac_step_budget: 150, ..tiny(false) };
    let out = run(&s, 2003, &Silent).unwrap();
    let c = claim(&out, "fig2.nac_vs_vanilla");
    assert!(!c.pass);
    let failures = c.measured["typed_failures"].as_array().unwrap();
    assert!(
        failures.iter().any(|f| f.as_str().unwrap().contains("NAC made no actor update")),
        "{failures:?}"
    );
    assert_eq!(c.measured["nac_success_fraction"], 0.0);
    assert_eq!(c.measured["vanilla_rate"], 10.0);
    assert!(c.measured["first_failing_rate"]["rate"].is_null());
    // the gain claim does not depend on the runs
    assert!(claim(&out, "cartpole.optimal_gain").pass);
    // every table and figure is there, with one NAC curve row per policy (no update)
    let nac = std::str::from_utf8(out.files.get("fig2/nac_curves.csv").unwrap()).unwrap();
    assert_eq!(nac.lines().count(), 1 + 3, "{nac}");
    for f in ["vanilla_curves.csv", "per_policy.csv", "by_update.svg", "by_time.svg"] {
        assert!(out.files.get(&format!("fig2/{f}")).is_some(), "{f}");
    }
}

/// Outside the quick run the paper claim needs the full run's 100 policies; the quick run
/// and the noisy extension take any number.
#[test]
fn a_full_run_claim_needs_the_papers_policy_count() {
    let full = Fig2Settings::new(false, false);
    assert!(enough_policies(&full, FULL_POLICIES));
    assert!(!enough_policies(&full, 3));
    assert!(!enough_policies(&full, FULL_POLICIES + 1));
    assert!(enough_policies(&Fig2Settings::new(true, false), 12));
    assert!(enough_policies(&Fig2Settings::new(false, true), 3));
    // end to end: 3 policies outside the quick run do not pass the paper claim
    let out = run(&Fig2Settings { quick: false, ..tiny(false) }, 2003, &Silent).unwrap();
    let c = claim(&out, "fig2.nac_vs_vanilla");
    assert_eq!(c.measured["n_policies"], 3);
    assert!(!c.pass, "3 policies passed the full run's claim: {}", c.measured);
}

/// The noisy extension with the window test on the first policies: both claims are
/// extensions (reported, never failing the command), and the window comparison covers the
/// policies asked for.
#[test]
fn the_noisy_extension_reports_the_window_test_as_an_extension() {
    let out = run(&tiny(true), 2003, &Silent).unwrap();
    assert_eq!(out.experiment, Experiment::Fig2Noise);
    assert!(out.claims.iter().all(|c| c.kind == ClaimKind::Extension));
    assert!(out.claims.iter().all(|c| c.id != "cartpole.optimal_gain"));
    let w = claim(&out, "fig2noise.window_test");
    assert_eq!(w.measured["policies"], 2);
    assert!(out.files.get("fig2-noise/by_time.svg").is_some());
}

/// A vanilla budget of one update: no rate on the grid gets NAC's success count of policies
/// to the target, so the rate search refuses and the study ends with that error (no claim
/// computed from a rate that was never found).
#[test]
fn a_rate_search_that_finds_no_rate_ends_the_study_with_its_error() {
    let s = Fig2Settings { vanilla_updates: 1, ..tiny(false) };
    let e = run(&s, 2003, &Silent).unwrap_err();
    assert!(e.contains("no vanilla learning rate on the grid"), "{e}");
}
