//! Tests of the experiment library: bad input gives located one-line errors, hostile input
//! never panics (property tests on random text and on the configs embedded in this crate),
//! and outputs are byte-identical across repeats and thread counts.
//!
//! Nothing here reads a file outside the crate (the tests must pass from the packaged
//! `.crate`): the tests of the configs shipped in the repository's `docs/configs/` (each runs,
//! two reproduce their published numbers, their mutations never panic) are in the
//! unpublished crate `nac-docs`, `crates/nac-docs/tests/shipped_configs.rs`.

use crate::prepare::{Overrides, prepare};
use crate::run::*;
use proptest::prelude::*;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Small enough to be quick, large enough for one batch of every embedded config (and of
/// every shipped one, for which `nac-docs` uses the same caps: the episodic NAC config's 40
/// geometric rollouts take about 4 000 steps; a batch larger than the whole budget is
/// refused).
const TINY: Overrides = Overrides { max_steps: Some(5_000), max_updates: Some(15), trials: Some(2) };

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("nac-run-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// `algorithm.max_condition` reaches the critic: a limit of 1 refuses every solve (the actor
/// never moves, the refusals are counted), a value below 1 is a located config error.
#[test]
fn the_critic_conditioning_limit_is_applied_and_validated() {
    let limited = good_with("min_samples = 50 }", "min_samples = 50 }\nmax_condition = 1.0");
    let p = prepare(&limited, "t", Overrides::default()).unwrap();
    let o = &execute(&p)[0];
    assert_eq!((o.termination, o.updates), ("step_budget", 0));
    assert!(o.diagnostics["failed_critic_solves"].as_u64().unwrap() > 1000, "{:?}", o.diagnostics);
    assert_eq!(o.final_params, o.initial_params);
    let free = prepare(GOOD, "t", Overrides::default()).unwrap();
    assert!(execute(&free)[0].updates > 0);
    let e = error_of(&good_with("min_samples = 50 }", "min_samples = 50 }\nmax_condition = 0.5"));
    assert!(e.contains("algorithm.max_condition") && e.contains(">= 1"), "{e}");
}

const GOOD: &str = r#"
seed = 1
[environment]
kind = "lqr"
a = [[1.0]]
b = [[1.0]]
q = [[1.0]]
r = [[0.1]]
gamma = 0.9
s0 = [[1.0]]
[policy]
kind = "linear_gaussian"
gain = [[-0.3]]
sigma = [0.5]
[basis]
kind = "quadratic"
[algorithm]
kind = "nac"
alpha = 0.1
solver = { kind = "recursive", delta = 1e-6 }
convergence = { kind = "one_step", epsilon = 0.0175, min_samples = 50 }
[budget]
max_steps = 2000
"#;

fn error_of(src: &str) -> String {
    prepare(src, "t", Overrides::default()).map(|_| ()).unwrap_err().render("t.toml", src)
}

/// Replaces the first occurrence of `from` in [`GOOD`].
fn good_with(from: &str, to: &str) -> String {
    assert!(GOOD.contains(from), "{from}");
    GOOD.replacen(from, to, 1)
}

#[test]
fn the_good_config_is_accepted() {
    let p = prepare(GOOD, "t", Overrides::default()).unwrap();
    assert_eq!(p.trials, 1);
    assert!(p.j_star.is_some_and(|j| j < 0.0));
}

#[test]
fn bad_input_gives_one_located_line_naming_the_field() {
    // (edit, expected path, expected line, words the message must contain)
    let cases: &[(&str, &str, &str, usize, &str)] = &[
        ("alpha = 0.1", "alpha = 0.1\nalph = 2", "algorithm.alph", 20, "unknown field"),
        ("alpha = 0.1", "alpha = \"fast\"", "algorithm.alpha", 19, "invalid type"),
        ("alpha = 0.1", "alpha = 0.0", "algorithm.alpha", 19, "> 0"),
        ("alpha = 0.1", "alpha = -3", "algorithm.alpha", 19, "> 0"),
        ("alpha = 0.1", "alpha = nan", "algorithm.alpha", 19, "finite"),
        ("alpha = 0.1", "alpha = 0.1\nlambda = 1.5", "algorithm.lambda", 20, "[0, 1]"),
        ("alpha = 0.1", "alpha = 0.1\nbeta = -0.1", "algorithm.beta", 20, "[0, 1]"),
        ("gamma = 0.9", "gamma = 1.0", "environment.gamma", 9, "[0, 1)"),
        ("gamma = 0.9", "gamma = inf", "environment.gamma", 9, "[0, 1)"),
        ("sigma = [0.5]", "sigma = [-0.5]", "policy.sigma[0]", 14, "> 0"),
        ("sigma = [0.5]", "sigma = [0.5, 0.2]", "policy.sigma", 14, "length m = 1"),
        ("gain = [[-0.3]]", "gain = [[-0.3, 1.0]]", "policy.gain", 13, "1x1"),
        ("r = [[0.1]]", "r = [[-0.1]]", "environment.r", 8, "positive definite"),
        ("b = [[1.0]]", "b = [[1.0], [2.0]]", "environment.b", 6, "rows"),
        ("delta = 1e-6", "delta = 0.0", "algorithm.solver.delta", 20, "> 0"),
        ("epsilon = 0.0175", "epsilon = 4.0", "algorithm.convergence.epsilon", 21, "(0, pi)"),
        ("kind = \"quadratic\"", "kind = \"cubic\"", "basis.kind", 16, "unknown variant"),
        ("max_steps = 2000", "max_steps = -5", "budget.max_steps", 23, "invalid value"),
        ("max_steps = 2000", "max_steps = 0", "budget.max_steps", 23, "at least 1"),
        ("seed = 1", "seed = 1\ntrials = 0", "trials", 3, "[1, 10000]"),
    ];
    for &(from, to, path, line, words) in cases {
        let src = good_with(from, to);
        let e = error_of(&src);
        assert!(!e.contains('\n'), "multi-line error: {e}");
        let prefix = format!("t.toml:{line}:");
        assert!(e.starts_with(&prefix), "{to:?}: expected {prefix}…, got {e:?}");
        assert!(e.contains(&format!(": {path}: ")), "{to:?}: expected path {path} in {e}");
        assert!(e.contains(words), "{to:?}: expected {words:?} in {e}");
    }
    // missing fields and tables, wrong combinations
    for (src, path, words) in [
        (GOOD.replacen("seed = 1", "", 1), "", "missing field `seed`"),
        (good_with("[basis]\nkind = \"quadratic\"\n", ""), "basis", "missing table"),
        (good_with("sigma = [0.5]", ""), "policy", "sigma"),
        (good_with("kind = \"lqr\"", "kind = \"two_state\""), "environment", "unknown field"),
        (good_with("kind = \"nac\"", "kind = \"actor_critic\""), "algorithm", "unknown field"),
        (good_with("max_steps = 2000", "max_updates = 5"), "budget", "max_steps"),
        (good_with("sigma = [0.5]", "sigma = [0.5]\nsigma_min = 0.1"), "policy.sigma_min", "bounded"),
    ] {
        let e = error_of(&src);
        assert!(!e.contains('\n'), "{e}");
        assert!(e.contains(words), "expected {words:?} in {e}");
        if !path.is_empty() {
            assert!(e.contains(&format!(": {path}")), "expected {path} in {e}");
        }
    }
    // a syntax error is located too
    let e = error_of("seed = \n[environment");
    assert!(e.starts_with("t.toml:2:13:") && e.contains("unclosed table"), "{e}");
    assert!(!e.contains('\n'));
}

fn read_outputs(dir: &Path) -> Vec<(String, Vec<u8>)> {
    OUTPUT_FILES.iter().map(|f| (f.to_string(), std::fs::read(dir.join(f)).unwrap())).collect()
}

fn run_in_pool(threads: usize, src: &str, out: &Path) -> Vec<(String, Vec<u8>)> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| run_source(src, "det", "det", out, Overrides::default())).unwrap();
    read_outputs(out)
}

/// The same experiment twice, and with 1 and 2 threads: byte-identical outputs (the manifest,
/// which holds the timings, is excluded). Four trials with random initial policies make any
/// dependence on scheduling visible.
#[test]
fn outputs_are_byte_identical_across_repeats_and_thread_counts() {
    let src = r#"
seed = 99
trials = 4
[environment]
kind = "cartpole_linear"
[policy]
kind = "linear_gaussian"
gain_spread = 0.4
sigma_range = [0.5, 1.0]
sigma_param = "bounded"
[basis]
kind = "quadratic"
scale = 0.1
[algorithm]
kind = "nac"
alpha = 30.0
solver = { kind = "recursive", delta = 1e-12 }
convergence = { kind = "one_step", epsilon = 0.0175, min_samples = 200 }
[budget]
max_steps = 3000
"#;
    let (a, b, c) = (tmp_dir("det-a"), tmp_dir("det-b"), tmp_dir("det-c"));
    let one = run_in_pool(1, src, &a);
    let again = run_in_pool(1, src, &b);
    let two = run_in_pool(2, src, &c);
    for ((name, x), ((_, y), (_, z))) in one.iter().zip(again.iter().zip(&two)) {
        assert!(x == y, "{name} differs between two runs");
        assert!(x == z, "{name} differs between 1 and 2 threads");
    }
    // the trials really differ (their own streams), so the comparison means something
    let csv = String::from_utf8(one[1].1.clone()).unwrap();
    let finals: Vec<&str> = csv.lines().filter(|l| l.starts_with("0,") || l.starts_with("1,")).collect();
    assert!(finals.len() > 2);
    let summary: Value = serde_json::from_slice(&one[2].1).unwrap();
    assert_ne!(summary["results"][0]["initial_params"], summary["results"][1]["initial_params"]);
    for d in [a, b, c] {
        let _ = std::fs::remove_dir_all(d);
    }
}

// ---------- property tests: hostile input never panics ----------

include!("hostile_input.rs");

/// One small config per learner (and per policy family), embedded so that the mutation
/// property tests below need no file and run from the packaged crate; `nac-docs` mutates the
/// configs shipped in `docs/configs/` the same way.
const TRUE_GRADIENT: &str = r#"
seed = 2
[environment]
kind = "lqr"
a = [[1.0]]
b = [[1.0]]
q = [[1.0]]
r = [[0.1]]
gamma = 0.9
s0 = [[1.0]]
[policy]
kind = "linear_gaussian"
gain = [[-0.2]]
sigma = [0.4]
[algorithm]
kind = "true_gradient"
direction = "natural"
alpha = 0.1
[budget]
max_updates = 20
"#;

const POLICY_GRADIENT: &str = r#"
seed = 3
trials = 2
[environment]
kind = "lqr"
a = [[1.0]]
b = [[1.0]]
q = [[0.5]]
r = [[0.05]]
gamma = 0.95
mu0 = [0.3]
s0 = [[0.04]]
[policy]
kind = "linear_gaussian"
gain = [[-0.3]]
sigma = [0.5]
sigma_param = "log"
[algorithm]
kind = "policy_gradient"
estimator = "gpomdp"
baseline = "variance_optimal"
horizon = { kind = "geometric", max_steps = 200 }
alpha = 0.05
normalized = false
rollouts_per_update = 5
[budget]
max_updates = 10
"#;

const EPISODIC_NAC: &str = r#"
seed = 4
[environment]
kind = "cartpole_linear"
[policy]
kind = "linear_gaussian"
gain_spread = 0.3
sigma = [0.5]
sigma_param = "bounded"
[algorithm]
kind = "episodic_nac"
horizon = { kind = "fixed", steps = 100 }
baseline = true
alpha = 0.1
rollouts_per_update = 8
[budget]
max_updates = 10
"#;

const ACTOR_CRITIC: &str = r#"
seed = 5
trials = 2
[environment]
kind = "two_state"
gamma = 0.9
[policy]
kind = "gibbs_tabular"
[algorithm]
kind = "actor_critic"
actor_step = { kind = "constant", value = 0.1 }
critic_step = { kind = "constant", value = 0.2 }
restart_probability = 0.1
[budget]
max_steps = 2000
record_every = 100
"#;

const SARSA: &str = r#"
seed = 6
[environment]
kind = "riverswim"
gamma = 0.95
[policy]
kind = "epsilon_soft"
epsilon = 1.0
[algorithm]
kind = "sarsa"
step = { kind = "constant", value = 0.1 }
temperature = { kind = "decaying", initial = 1.0, tau = 500.0, power = 1.0, floor = 0.05 }
restart_probability = 0.05
[budget]
max_steps = 3000
record_every = 100
"#;

const TABULAR_NATURAL: &str = r#"
seed = 8
[environment]
kind = "garnet"
n_states = 6
n_actions = 3
branching = 2
gamma = 0.9
seed = 2
[policy]
kind = "gibbs_tabular"
[algorithm]
kind = "tabular_natural"
alpha = 0.2
solve = { kind = "most_probable" }
[budget]
max_updates = 10
"#;

const BRADTKE: &str = r#"
seed = 9
[environment]
kind = "cartpole_linear"
[policy]
kind = "linear_gaussian"
gain_spread = 0.3
[algorithm]
kind = "bradtke"
sigma_explore = 0.5
samples_per_iteration = 100
rollout_length = 50
feature_scales = [0.1, 0.1, 0.1, 0.1, 1.0]
target_action = "current_gain"
critic = { kind = "exact" }
[budget]
max_updates = 5
"#;

const GIBBS_LINEAR: &str = r#"
seed = 10
[environment]
kind = "two_state"
gamma = 0.9
[policy]
kind = "gibbs_linear"
features = { kind = "one_hot" }
[basis]
kind = "one_hot"
[algorithm]
kind = "nac"
alpha = 0.5
beta = 0.0
lambda = 0.0
solver = { kind = "min_norm", rcond = 1e-10 }
convergence = { kind = "one_step", epsilon = 0.0175, min_samples = 100 }
[budget]
max_steps = 2000
"#;

/// Every config embedded in this crate's tests, the bases of the mutation property tests.
const EMBEDDED: &[&str] = &[
    GOOD,
    CART,
    TRUE_GRADIENT,
    POLICY_GRADIENT,
    EPISODIC_NAC,
    ACTOR_CRITIC,
    SARSA,
    TABULAR_NATURAL,
    BRADTKE,
    GIBBS_LINEAR,
];

/// The bases of the mutation tests are valid (a mutation of a refused config reaches less of
/// the validation) and cover every learner.
#[test]
fn every_embedded_config_is_accepted_and_every_learner_has_one() {
    let mut kinds = std::collections::BTreeSet::new();
    for src in EMBEDDED {
        let p = prepare(src, "e", TINY).unwrap_or_else(|e| panic!("{}\n{src}", e.render("e.toml", src)));
        assert!(p.trials >= 1);
        let value: toml::Value = toml::from_str(src).unwrap();
        kinds.insert(value["algorithm"]["kind"].as_str().unwrap().to_string());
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
        assert!(kinds.contains(k), "no embedded config for {k}");
    }
}

fn any_embedded() -> impl Strategy<Value = &'static str> {
    proptest::sample::select(EMBEDDED)
}

/// Every parser entry point: must return, never panic.
fn feed(src: &str) {
    let _ = crate::prepare::parse(src);
    if let Err(e) = prepare(src, "p", TINY) {
        let line = e.render("p.toml", src);
        assert!(!line.contains('\n'), "multi-line error {line:?}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn random_text_never_panics(s in "\\PC{0,300}") {
        feed(&s);
    }

    #[test]
    fn random_toml_like_text_never_panics(s in "([a-z_]{1,12} = (-?[0-9.e]{1,8}|\"[a-z]{0,6}\"|\\[[0-9., \\[\\]-]{0,20}\\]|nan|inf|true)\n|\\[[a-z_.]{1,20}\\]\n){0,25}") {
        feed(&s);
    }

    #[test]
    fn mutated_embedded_configs_never_panic(base in any_embedded(), cut in 0usize..4000, len in 0usize..40, insert in "\\PC{0,12}") {
        feed(&splice_text(base, cut, len, &insert));
    }

    #[test]
    fn hostile_values_in_embedded_configs_never_panic(base in any_embedded(), which in 0usize..200, value in proptest::sample::select(HOSTILE_NUMBERS)) {
        // replace the value of the `which`-th `key = value` line
        let src = with_value(base, which, value);
        prop_assume!(src.is_some());
        feed(&src.unwrap());
    }

    #[test]
    fn hostile_sizes_never_panic_or_exhaust_memory(n in 0usize..5_000_000, k in 0usize..5_000_000) {
        for src in [
            format!("seed = 1\n[environment]\nkind = \"garnet\"\nn_states = {n}\nn_actions = {k}\nbranching = 2\ngamma = 0.9\nseed = 1\n[policy]\nkind = \"gibbs_tabular\"\n[algorithm]\nkind = \"tabular_natural\"\nlearning_rate = 1.0\n[budget]\nmax_updates = 1\n"),
            good_with("kind = \"quadratic\"", &format!("kind = \"polynomial\"\ndegree = {}", n % 100_000)),
            good_with("kind = \"quadratic\"", &format!("kind = \"fourier\"\nlo = [-1.0]\nhi = [1.0]\norder = {n}")),
            good_with("kind = \"quadratic\"", &format!("kind = \"rbf_grid\"\nlo = [-1.0]\nhi = [1.0]\ncounts = [{n}]")),
            good_with("min_samples = 50 }", &format!("min_samples = 50 }}\nrebuild_every = {k}")).replace("one_step", "window").replace("min_samples = 50", &format!("min_samples = 50, h = {n}")),
            good_with("kind = \"nac\"", "kind = \"policy_gradient\"\nestimator = \"gpomdp\"\nlearning_rate = 0.1\nrollouts_per_update = 2")
                .replace("solver = { kind = \"recursive\", delta = 1e-6 }\n", &format!("horizon = {{ kind = \"fixed\", steps = {n} }}\n"))
                .replace("convergence = { kind = \"one_step\", epsilon = 0.0175, min_samples = 50 }\n", "")
                .replace("[basis]\nkind = \"quadratic\"\n", "")
                .replace("max_steps = 2000", "max_updates = 1"),
        ] {
            feed(&src);
        }
    }

}

// ---------- the library's API: Experiment ----------

use crate::{Experiment, ExperimentError, ReadOptions, UpdateRow};

/// Two trials of NAC on the cart-pole from random initial policies (short).
const CART: &str = r#"
seed = 7
trials = 2
[environment]
kind = "cartpole_linear"
[policy]
kind = "linear_gaussian"
gain_spread = 0.4
sigma_range = [0.5, 1.0]
sigma_param = "bounded"
[basis]
kind = "quadratic"
scale = 0.1
[algorithm]
kind = "nac"
alpha = 30.0
solver = { kind = "recursive", delta = 1e-12 }
convergence = { kind = "one_step", epsilon = 0.0175, min_samples = 200 }
[budget]
max_steps = 3000
"#;

/// The observer sees exactly the recorded curve, in order, and watching changes no bit; a
/// single trial run alone equals the same trial of the parallel run.
#[test]
fn the_observer_sees_every_recorded_row_and_changes_nothing() {
    let exp = Experiment::from_toml(CART, "cart.toml").unwrap();
    let all = exp.run();
    assert_eq!(all.outcomes.len(), 2);
    for t in 0..2 {
        let mut seen: Vec<UpdateRow> = Vec::new();
        let o = exp
            .run_trial_observed(t, &mut |r| {
                seen.push(r.clone());
                true
            })
            .unwrap();
        assert_eq!(seen, o.curve, "trial {t}");
        assert!(seen.len() > 3);
        assert!(seen.iter().skip(1).any(|r| r.step_norm.is_some_and(|n| n > 0.0)), "no step norm");
        let p = &all.outcomes[t];
        assert_eq!((o.final_params.clone(), o.curve.clone()), (p.final_params.clone(), p.curve.clone()));
        assert_eq!(exp.run_trial(t).unwrap().final_params, p.final_params);
    }
    assert_ne!(all.outcomes[0].final_params, all.outcomes[1].final_params);
}

/// An observer returning `false` stops the trial at that row, reported as `stopped`.
#[test]
fn an_observer_can_stop_a_trial() {
    let exp = Experiment::from_toml(CART, "cart.toml").unwrap();
    let full = exp.run_trial(0).unwrap();
    let mut calls = 0;
    let o = exp
        .run_trial_observed(0, &mut |r| {
            calls += 1;
            r.update < 2
        })
        .unwrap();
    assert_eq!(o.termination, "stopped", "{:?}", o.detail);
    assert_eq!(o.updates, 2);
    assert_eq!(o.curve.len(), 3);
    assert_eq!(calls, 3);
    assert_eq!(o.curve[..], full.curve[..3]);
    assert!(full.updates > 2);
    // stopping at the initial row runs nothing
    let o = exp.run_trial_observed(1, &mut |_| false).unwrap();
    assert_eq!((o.termination, o.updates, o.curve.len()), ("stopped", 0, 1));
    assert_eq!(o.final_params, o.initial_params);
}

#[test]
fn a_trial_outside_the_experiment_is_refused() {
    let exp = Experiment::from_toml(CART, "cart.toml").unwrap();
    let e = exp.run_trial(2).unwrap_err();
    assert_eq!(e, ExperimentError::NoSuchTrial { trial: 2, trials: 2 });
    assert!(e.to_string().contains("trial 2") && e.to_string().contains("0 to 1"), "{e}");
}

/// The same config as a JSON value (a Python dict) gives the same experiment and bits; its
/// errors name the field's path.
#[test]
fn a_json_config_equals_its_toml() {
    let toml_exp = Experiment::from_toml(CART, "cart.toml").unwrap();
    let mut value = serde_json::to_value(toml::from_str::<toml::Value>(CART).unwrap()).unwrap();
    // `null` means absent, as Python's None
    value["name"] = Value::Null;
    let json_exp = Experiment::from_json(&value, "dict").unwrap();
    assert_eq!(json_exp.config(), toml_exp.config());
    assert_eq!(json_exp.run_trial(1).unwrap().curve, toml_exp.run_trial(1).unwrap().curve);
    value["algorithm"]["alpha"] = Value::from(-2);
    let e = Experiment::from_json(&value, "dict").unwrap_err();
    assert_eq!((e.path.as_str(), e.line), ("algorithm.alpha", None));
    assert!(e.to_string().starts_with("dict: algorithm.alpha: ") && e.to_string().contains("> 0"), "{e}");
    value["algorithm"]["alpha"] = Value::from("fast");
    let e = Experiment::from_json(&value, "dict").unwrap_err();
    assert!(e.to_string().starts_with("dict: algorithm.alpha: invalid type"), "{e}");
    value["algorithm"]["alpha"] = Value::from(30.0);
    value["budget"]["max_stepz"] = Value::from(3);
    let e = Experiment::from_json(&value, "dict").unwrap_err();
    assert!(e.to_string().starts_with("dict: budget.max_stepz: unknown field"), "{e}");
    let e = Experiment::from_json(&Value::from(3), "dict").unwrap_err();
    assert!(e.to_string().contains("must be an object"), "{e}");
}

/// The TOML error of the library is the one-line message of `cargo xtask run`, with its
/// place as fields.
#[test]
fn invalid_configs_are_typed_and_located() {
    let e = Experiment::from_toml(&good_with("gamma = 0.9", "gamma = 2.0"), "t.toml").unwrap_err();
    assert_eq!((e.line, e.column, e.path.as_str()), (Some(9), Some(9), "environment.gamma"));
    assert_eq!(e.to_string(), error_of(&good_with("gamma = 0.9", "gamma = 2.0")));
    let opts = ReadOptions { default_name: Some("x".into()), overrides: TINY };
    assert_eq!(Experiment::from_toml_with(GOOD, "t.toml", &opts).unwrap().name(), "x");
    assert_eq!(Experiment::from_toml(GOOD, "dir/good.toml").unwrap().name(), "good");
}

/// `Experiment::write` writes the same files as `cargo xtask run` does.
#[test]
fn writing_a_run_gives_the_files_of_the_command() {
    let (a, b) = (tmp_dir("api-write-a"), tmp_dir("api-write-b"));
    run_source(CART, "cart", "cart", &a, Overrides::default()).unwrap();
    let exp = Experiment::from_toml(CART, "cart").unwrap();
    exp.write(&exp.run(), &b).unwrap();
    assert_eq!(read_outputs(&a), read_outputs(&b));
    assert!(b.join("manifest.json").is_file());
    for d in [a, b] {
        let _ = std::fs::remove_dir_all(d);
    }
}
