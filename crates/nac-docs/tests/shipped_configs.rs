//! The configs shipped in `docs/configs/` (the ones the guides point to): every one parses and
//! runs with a tiny budget, two of them reproduce their published numbers, and no mutation of
//! any of them makes the parser panic.
//!
//! These tests read the repository's `docs/`, so they live in this unpublished crate, not in
//! `nac-experiment` (a packaged crate cannot read files outside itself); `nac-experiment`'s own
//! property tests mutate the configs embedded in that crate.

use nac_experiment::prepare::{Overrides, parse, prepare};
use nac_experiment::run::{OUTPUT_FILES, execute, run_source};
use proptest::prelude::*;
use serde_json::Value;
use std::path::{Path, PathBuf};

fn configs_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/configs")
}

fn shipped() -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = std::fs::read_dir(configs_dir())
        .expect("docs/configs exists")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| {
            (p.file_stem().unwrap().to_string_lossy().into_owned(), std::fs::read_to_string(&p).unwrap())
        })
        .collect();
    v.sort();
    v
}

/// Small enough to be quick, large enough for one batch of every shipped config (the
/// episodic NAC config's 40 geometric rollouts take about 4 000 steps; a batch larger than
/// the whole budget is refused).
const TINY: Overrides = Overrides { max_steps: Some(5_000), max_updates: Some(15), trials: Some(2) };

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("nac-docs-configs-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn error_of(src: &str) -> String {
    prepare(src, "t", Overrides::default()).map(|_| ()).unwrap_err().render("t.toml", src)
}

#[test]
fn every_shipped_config_parses_and_runs_with_a_tiny_budget() {
    let configs = shipped();
    assert!(configs.len() >= 8, "expected one config per algorithm, found {}", configs.len());
    let mut kinds = std::collections::BTreeSet::new();
    for (stem, src) in &configs {
        let out = tmp_dir(stem);
        let report = run_source(src, stem, stem, &out, TINY).unwrap_or_else(|e| panic!("{stem}: {e}"));
        for f in OUTPUT_FILES.iter().chain(&["manifest.json"]) {
            assert!(out.join(f).is_file(), "{stem}: {f} missing");
        }
        let summary: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
        kinds.insert(summary["algorithm"].as_str().unwrap().to_string());
        for o in &report.outcomes {
            assert_ne!(o.termination, "error", "{stem} trial {}: {:?}", o.trial, o.detail);
            assert!(o.final_params.iter().all(|v| v.is_finite()), "{stem}: non-finite parameters");
            assert!(o.curve.len() >= 2, "{stem}: curve has {} points", o.curve.len());
        }
        // the oracle's J of the final policy is reported wherever there is an oracle
        if summary["j_star"].is_number() {
            assert!(summary["results"][0]["final_j"].is_number(), "{stem}: {}", summary["results"][0]);
        }
        let csv = std::fs::read_to_string(out.join("curve.csv")).unwrap();
        assert!(csv.starts_with("trial,update,steps,j,j_estimate\n"));
        assert!(std::fs::read_to_string(out.join("curve.svg")).unwrap().contains("<svg"));
        let _ = std::fs::remove_dir_all(&out);
    }
    for k in [
        "nac",
        "true_gradient",
        "policy_gradient",
        "episodic_nac",
        "actor_critic",
        "sarsa",
        "tabular_natural",
        "bradtke",
    ] {
        assert!(kinds.contains(k), "no shipped config for {k}");
    }
}

/// The shipped configs' results are meaningful, not just produced: the Fig. 1 natural
/// ascent reaches k ≈ −0.903 (the spec's independent implementations).
#[test]
fn the_fig1_config_reproduces_the_spec() {
    let src = std::fs::read_to_string(configs_dir().join("true-gradient-fig1.toml")).unwrap();
    let p = prepare(&src, "fig1", Overrides::default()).unwrap();
    let o = &execute(&p)[0];
    assert_eq!(o.termination, "sigma_below");
    assert_eq!(o.updates, 3445);
    assert!((o.final_params[0] + 0.903).abs() < 5e-4, "k = {}", o.final_params[0]);
}

/// NAC with a `gibbs_linear` policy learns the 2-state MDP: every trial ends within 1% of
/// `J*` (0.1–0.2% measured), and the tabular learners refuse that policy by name.
#[test]
fn the_gibbs_linear_config_learns_and_tabular_learners_refuse_it() {
    let src = std::fs::read_to_string(configs_dir().join("nac-gibbs-linear-two-state.toml")).unwrap();
    let p = prepare(&src, "gl", Overrides::default()).unwrap();
    let j_star = p.j_star.expect("the discrete oracle has J*");
    let outcomes = execute(&p);
    assert_eq!(outcomes.len(), 4);
    for o in &outcomes {
        let j = o.final_j().expect("oracle J");
        assert!((j_star - j) <= 0.01 * j_star.abs(), "trial {}: J = {j}, J* = {j_star}", o.trial);
        let j0 = o.curve[0].j.unwrap();
        assert!(j > j0, "trial {}: no improvement from {j0}", o.trial);
    }
    let ac = src.split("[algorithm]").next().unwrap().replace("[basis]\nkind = \"one_hot\"\n", "")
        + "[algorithm]\nkind = \"actor_critic\"\nactor_step = { kind = \"constant\", value = 0.1 }\ncritic_step = { kind = \"constant\", value = 0.1 }\n[budget]\nmax_steps = 100\n";
    let e = error_of(&ac);
    assert!(e.contains("policy.kind") && e.contains("gibbs_linear"), "{e}");
}

// ---------- property tests: mutated shipped configs never panic ----------

// the hostile values and the two mutations, shared with nac-experiment's own property tests
include!("../../nac-experiment/src/hostile_input.rs");

fn any_shipped() -> impl Strategy<Value = String> {
    let all: Vec<String> = shipped().into_iter().map(|(_, s)| s).collect();
    assert!(!all.is_empty(), "no shipped config to mutate");
    proptest::sample::select(all)
}

/// Every parser entry point: must return, never panic.
fn feed(src: &str) {
    let _ = parse(src);
    if let Err(e) = prepare(src, "p", TINY) {
        let line = e.render("p.toml", src);
        assert!(!line.contains('\n'), "multi-line error {line:?}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn mutated_configs_never_panic(base in any_shipped(), cut in 0usize..4000, len in 0usize..40, insert in "\\PC{0,12}") {
        feed(&splice_text(&base, cut, len, &insert));
    }

    #[test]
    fn hostile_values_never_panic(base in any_shipped(), which in 0usize..200, value in proptest::sample::select(HOSTILE_NUMBERS)) {
        // replace the value of the `which`-th `key = value` line
        let src = with_value(&base, which, value);
        prop_assume!(src.is_some());
        feed(&src.unwrap());
    }
}
