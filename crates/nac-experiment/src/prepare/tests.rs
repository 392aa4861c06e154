//! Every refusal of [`prepare`]: one case per place that refuses a configuration, each
//! asserting the field it names and the message it gives. Messages this file writes itself
//! are compared whole; a message that comes from a library crate (`nac-env`, `nac-policy`,
//! `nac-algo`, `toml`) is checked by the words that say what is wrong, so that rewording
//! inside the library does not make these tests lie about the place.

use super::*;

const LQR: &str = "[environment]\nkind = \"lqr\"\na = [[1.0]]\nb = [[1.0]]\nq = [[0.5]]\nr = [[0.05]]\ngamma = 0.95\nmu0 = [0.3]\n";
const GAUSS: &str = "[policy]\nkind = \"linear_gaussian\"\ngain = [[-0.3]]\nsigma = [0.5]\n";
const QUAD: &str = "[basis]\nkind = \"quadratic\"\n";
const NAC: &str = "[algorithm]\nkind = \"nac\"\nalpha = 0.1\n";
const STEPS: &str = "[budget]\nmax_steps = 100\n";
const UPDATES: &str = "[budget]\nmax_updates = 3\n";
const TWO: &str = "[environment]\nkind = \"two_state\"\ngamma = 0.9\n";
const GIBBS: &str = "[policy]\nkind = \"gibbs_tabular\"\n";
const AC: &str = "[algorithm]\nkind = \"actor_critic\"\nactor_step = { kind = \"constant\", value = 0.1 }\ncritic_step = { kind = \"constant\", value = 0.2 }\n";
const SOFT: &str = "[policy]\nkind = \"epsilon_soft\"\nepsilon = 1.0\n";
const SARSA: &str = "[algorithm]\nkind = \"sarsa\"\nstep = { kind = \"constant\", value = 0.1 }\n";
const TABNAT: &str = "[algorithm]\nkind = \"tabular_natural\"\nalpha = 0.2\n";
const TRUEG: &str = "[algorithm]\nkind = \"true_gradient\"\ndirection = \"natural\"\nalpha = 0.025\n";
const PG: &str = "[algorithm]\nkind = \"policy_gradient\"\nestimator = \"gpomdp\"\nhorizon = { kind = \"geometric\", max_steps = 200 }\nalpha = 0.05\nrollouts_per_update = 5\n";
const ENAC: &str =
    "[algorithm]\nkind = \"episodic_nac\"\nhorizon = { kind = \"fixed\", steps = 50 }\nalpha = 0.1\n";
const BRADTKE: &str = "[algorithm]\nkind = \"bradtke\"\nsigma_explore = 0.5\nsamples_per_iteration = 200\n";

/// A config of the given sections, with `seed = 1` on top.
fn cfg(sections: &[&str]) -> String {
    let mut s = String::from("seed = 1\n");
    for x in sections {
        s.push_str(x);
    }
    s
}

/// NAC on the one-dimensional LQR, accepted as it is.
fn lqr_nac() -> String {
    cfg(&[LQR, GAUSS, QUAD, NAC, STEPS])
}

/// The actor-critic on the two-state MDP, accepted as it is.
fn two_state_ac() -> String {
    cfg(&[TWO, GIBBS, AC, STEPS])
}

/// `src` with the first `from` replaced by `to` (which must occur).
fn edit(src: &str, from: &str, to: &str) -> String {
    assert!(src.contains(from), "{from:?} is not in\n{src}");
    src.replacen(from, to, 1)
}

/// The error `prepare` gives for `src` (it must refuse it).
fn refused(src: &str) -> ConfigError {
    match prepare(src, "t", Overrides::default()) {
        Ok(_) => panic!("accepted:\n{src}"),
        Err(e) => e,
    }
}

/// `src` is refused at `path` with exactly `message`.
#[track_caller]
fn says(src: &str, path: &str, message: &str) {
    let e = refused(src);
    assert_eq!((e.path.as_str(), e.message.as_str()), (path, message), "for\n{src}");
}

/// `src` is refused at `path` with a message containing every one of `words`.
#[track_caller]
fn says_with(src: &str, path: &str, words: &[&str]) {
    let e = refused(src);
    assert_eq!(e.path, path, "message {:?} for\n{src}", e.message);
    for w in words {
        assert!(e.message.contains(w), "expected {w:?} in {:?} for\n{src}", e.message);
    }
}

#[test]
fn the_bases_of_these_cases_are_accepted() {
    for src in [
        lqr_nac(),
        two_state_ac(),
        cfg(&[TWO, SOFT, SARSA, STEPS]),
        cfg(&[TWO, GIBBS, TABNAT, UPDATES]),
        cfg(&[LQR, GAUSS, TRUEG, UPDATES]),
        cfg(&[LQR, GAUSS, PG, UPDATES]),
        cfg(&[LQR, GAUSS, ENAC, UPDATES]),
        cfg(&[LQR, GAUSS, BRADTKE, UPDATES]),
    ] {
        assert!(prepare(&src, "t", Overrides::default()).is_ok(), "{src}");
    }
}

#[test]
fn the_file_and_its_top_level_fields() {
    let big = format!("{}#{}\n", lqr_nac(), "x".repeat(MAX_FILE_BYTES));
    says(&big, "", &format!("the file has {} bytes, more than the 1048576 accepted", big.len()));
    says_with(
        &edit(&lqr_nac(), "alpha = 0.1", "alpha = 0.1\nalph = 2"),
        "algorithm.alph",
        &["unknown field"],
    );
    let long = format!("name = \"{}\"\n{}", "n".repeat(201), lqr_nac());
    says(&long, "name", "must be at most 200 characters");
    let ok = format!("name = \"{}\"\n{}", "n".repeat(200), lqr_nac());
    assert!(prepare(&ok, "t", Overrides::default()).is_ok());
    says(&edit(&lqr_nac(), "seed = 1", "seed = 1\ntrials = 0"), "trials", "must lie in [1, 10000], got 0");
    says(
        &edit(&lqr_nac(), "seed = 1", "seed = 1\ntrials = 10001"),
        "trials",
        "must lie in [1, 10000], got 10001",
    );
}

#[test]
fn the_lqr_environment() {
    let s = lqr_nac();
    says(&edit(&s, "gamma = 0.95", "gamma = 1.0"), "environment.gamma", "must lie in [0, 1), got 1");
    says(&edit(&s, "gamma = 0.95", "gamma = -0.1"), "environment.gamma", "must lie in [0, 1), got -0.1");
    says(
        &edit(&s, "a = [[1.0]]", "a = []"),
        "environment.a",
        "must be a non-empty list of rows, e.g. [[1.0, 0.0], [0.0, 1.0]]",
    );
    says(
        &edit(&s, "a = [[1.0]]", "a = [[]]"),
        "environment.a",
        "must be a non-empty list of rows, e.g. [[1.0, 0.0], [0.0, 1.0]]",
    );
    says(
        &edit(&s, "a = [[1.0]]", "a = [[1.0, 0.0], [1.0]]"),
        "environment.a[1]",
        "has 1 entries, row 0 has 2",
    );
    says(&edit(&s, "q = [[0.5]]", "q = [[nan]]"), "environment.q[0][0]", "must be a finite number, got NaN");
    says(&edit(&s, "a = [[1.0]]", "a = [[1.0, 0.0]]"), "environment.a", "must be square, found 1x2");
    let big = format!("a = [{}]", vec![format!("[{}]", vec!["0.0"; 33].join(", ")); 33].join(", "));
    says(
        &edit(&s, "a = [[1.0]]", &big),
        "environment.a",
        "dimensions above 32 are not supported, found 33x33",
    );
    says(
        &edit(&s, "b = [[1.0]]", "b = [[1.0], [2.0]]"),
        "environment.b",
        "must have n = 1 rows (as A), found 2",
    );
    says(&edit(&s, "q = [[0.5]]", "q = [[0.5, 0.0]]"), "environment.q", "must be 1x1, found 1x2");
    says(&edit(&s, "r = [[0.05]]", "r = [[0.05], [0.0]]"), "environment.r", "must be 1x1, found 2x1");
    says(
        &edit(&s, "mu0 = [0.3]", "mu0 = [0.3]\nw = [[0.1, 0.0]]"),
        "environment.w",
        "must be 1x1, found 1x2",
    );
    says(
        &edit(&s, "mu0 = [0.3]", "mu0 = [0.3]\ns0 = [[inf]]"),
        "environment.s0[0][0]",
        "must be a finite number, got inf",
    );
    says(&edit(&s, "mu0 = [0.3]", "mu0 = [0.3, 0.1]"), "environment.mu0", "must have length n = 1, found 2");
    says(&edit(&s, "mu0 = [0.3]", "mu0 = [nan]"), "environment.mu0[0]", "must be a finite number, got NaN");
    // what only the environment crate checks, placed at the field it names
    says_with(&edit(&s, "r = [[0.05]]", "r = [[-0.05]]"), "environment.r", &["positive definite"]);
}

#[test]
fn the_other_environments() {
    let cart = |kind: &str, sd: &str| {
        cfg(&[&format!("[environment]\nkind = \"{kind}\"\nnoise_sd = {sd}\n"), GAUSS, QUAD, NAC, STEPS])
    };
    for kind in ["cartpole_linear", "cartpole_nonlinear"] {
        says(&cart(kind, "-1.0"), "environment.noise_sd", "must be finite and >= 0, got -1");
        says(&cart(kind, "nan"), "environment.noise_sd", "must be finite and >= 0, got NaN");
    }
    for kind in ["two_state", "riverswim"] {
        let src = cfg(&[&format!("[environment]\nkind = \"{kind}\"\ngamma = 1.5\n"), GIBBS, AC, STEPS]);
        says(&src, "environment.gamma", "must lie in [0, 1), got 1.5");
    }
    let chain = |n: &str, g: &str| {
        cfg(&[&format!("[environment]\nkind = \"chain\"\nn_states = {n}\ngamma = {g}\n"), GIBBS, AC, STEPS])
    };
    says(&chain("1", "0.9"), "environment.n_states", "must lie in [2, 1000], got 1");
    says(&chain("1001", "0.9"), "environment.n_states", "must lie in [2, 1000], got 1001");
    says(&chain("5", "1.0"), "environment.gamma", "must lie in [0, 1), got 1");
    let garnet = |n: &str, m: &str, b: &str, g: &str| {
        cfg(&[
            &format!(
                "[environment]\nkind = \"garnet\"\nn_states = {n}\nn_actions = {m}\nbranching = {b}\ngamma = {g}\nseed = 5\n"
            ),
            GIBBS,
            TABNAT,
            UPDATES,
        ])
    };
    assert!(prepare(&garnet("3", "2", "2", "0.9"), "t", Overrides::default()).is_ok());
    says(&garnet("0", "2", "1", "0.9"), "environment.n_states", "must lie in [1, 1000], got 0");
    says(&garnet("3", "0", "1", "0.9"), "environment.n_actions", "must lie in [1, 100], got 0");
    says(&garnet("3", "101", "1", "0.9"), "environment.n_actions", "must lie in [1, 100], got 101");
    says(&garnet("3", "2", "0", "0.9"), "environment.branching", "must lie in [1, n_states = 3], got 0");
    says(&garnet("3", "2", "4", "0.9"), "environment.branching", "must lie in [1, n_states = 3], got 4");
    says(&garnet("3", "2", "2", "1.0"), "environment.gamma", "must lie in [0, 1), got 1");
}

#[test]
fn the_linear_gaussian_policy() {
    let s = lqr_nac();
    says(
        &edit(&two_state_ac(), GIBBS, GAUSS),
        "policy.kind",
        "linear_gaussian needs a continuous environment; use gibbs_tabular",
    );
    says(
        &edit(&s, "sigma = [0.5]", "sigma = [0.5]\nsigma_min = 0.1"),
        "policy.sigma_min",
        "only used with sigma_param = \"bounded\"",
    );
    says(
        &edit(&s, "sigma = [0.5]", "sigma = [0.5]\nsigma_param = \"log\"\neta_max = 5.0"),
        "policy.eta_max",
        "only used with sigma_param = \"bounded\"",
    );
    let bounded = edit(&s, "sigma = [0.5]", "sigma = [0.5]\nsigma_param = \"bounded\"");
    assert!(prepare(&bounded, "t", Overrides::default()).is_ok());
    says(
        &edit(&bounded, "\"bounded\"", "\"bounded\"\nsigma_min = nan"),
        "policy.sigma_min",
        "must be a finite number, got NaN",
    );
    says(
        &edit(&bounded, "\"bounded\"", "\"bounded\"\neta_max = inf"),
        "policy.eta_max",
        "must be a finite number, got inf",
    );
    // the policy crate's own check of the bounded parameterization
    let e = refused(&edit(&bounded, "\"bounded\"", "\"bounded\"\nsigma_min = -1.0"));
    assert!(e.path.starts_with("policy"), "{e:?}");
    assert!(e.message.contains("sigma_min"), "{e:?}");
    // the gain
    says(
        &edit(&s, "gain = [[-0.3]]", "gain = [[-0.3]]\ngain_spread = 0.3"),
        "policy.gain_spread",
        "give either gain or gain_spread, not both",
    );
    says(&edit(&s, "gain = [[-0.3]]", ""), "policy", "missing field `gain` (or `gain_spread`)");
    says(&edit(&s, "gain = [[-0.3]]", "gain = [[-0.3, 1.0]]"), "policy.gain", "must be 1x1, found 1x2");
    says(
        &edit(&s, "gain = [[-0.3]]", "gain_spread = 0.0"),
        "policy.gain_spread",
        "must be finite and > 0, got 0",
    );
    let nonlinear = cfg(&[
        "[environment]\nkind = \"cartpole_nonlinear\"\n",
        "[policy]\nkind = \"linear_gaussian\"\ngain_spread = 0.3\nsigma = [0.5]\n",
        "[basis]\nkind = \"quadratic\"\n",
        NAC,
        STEPS,
    ]);
    says(&nonlinear, "policy.gain_spread", "needs an environment with an LQR oracle (lqr, cartpole_linear)");
    // no stabilizing gain exists when B = 0 and A is unstable: K* does not exist
    let unstab = edit(&edit(&s, "a = [[1.0]]", "a = [[2.0]]"), "b = [[1.0]]", "b = [[0.0]]");
    let unstab = edit(&unstab, "gain = [[-0.3]]", "gain_spread = 0.3");
    says_with(&unstab, "policy.gain_spread", &["needs K*, but: "]);
    // sigma
    says(
        &edit(&s, "sigma = [0.5]", "sigma = [0.5]\nsigma_range = [0.1, 0.2]"),
        "policy.sigma_range",
        "give either sigma or sigma_range, not both",
    );
    says(&edit(&s, "sigma = [0.5]", "sigma = [0.5, 0.2]"), "policy.sigma", "must have length m = 1, found 2");
    says(&edit(&s, "sigma = [0.5]", "sigma = [nan]"), "policy.sigma[0]", "must be a finite number, got NaN");
    says(&edit(&s, "sigma = [0.5]", "sigma = [-0.5]"), "policy.sigma[0]", "must be > 0, got -0.5");
    says(&edit(&s, "sigma = [0.5]", "sigma = [0.0]"), "policy.sigma[0]", "must be > 0, got 0");
    // a σ the bounded parameterization cannot represent (σ ≤ σ_min), named by its index
    let e = refused(&edit(&bounded, "sigma = [0.5]", "sigma = [0.05]"));
    assert_eq!(e.path, "policy.sigma[0]", "{e:?}");
    says(
        &edit(&s, "sigma = [0.5]", "sigma_range = [0.0, 1.0]"),
        "policy.sigma_range[0]",
        "must be finite and > 0, got 0",
    );
    says(
        &edit(&s, "sigma = [0.5]", "sigma_range = [0.5, inf]"),
        "policy.sigma_range[1]",
        "must be finite and > 0, got inf",
    );
    says(
        &edit(&s, "sigma = [0.5]", "sigma_range = [1.0, 0.5]"),
        "policy.sigma_range",
        "needs lo <= hi, got [1, 0.5]",
    );
    let e = refused(&edit(&bounded, "sigma = [0.5]", "sigma_range = [0.05, 0.5]"));
    assert_eq!(e.path, "policy.sigma_range[0]", "{e:?}");
    let e = refused(&edit(&bounded, "sigma = [0.5]", "sigma_range = [0.5, 5.0]"));
    assert_eq!(e.path, "policy.sigma_range[1]", "{e:?}");
    // only Bradtke's learner may leave σ out (it explores with sigma_explore)
    says(&edit(&s, "sigma = [0.5]", ""), "policy", "missing field `sigma` (or `sigma_range`)");
    let bradtke = cfg(&[LQR, "[policy]\nkind = \"linear_gaussian\"\ngain = [[-0.3]]\n", BRADTKE, UPDATES]);
    assert!(prepare(&bradtke, "t", Overrides::default()).is_ok());
}

#[test]
fn the_tabular_policies() {
    let needs = "a tabular policy needs a discrete environment (two_state, chain, riverswim, garnet)";
    says(&cfg(&[LQR, GIBBS, AC, STEPS]), "policy.kind", needs);
    says(&cfg(&[LQR, SOFT, SARSA, STEPS]), "policy.kind", needs);
    says(
        &cfg(&[LQR, "[policy]\nkind = \"gibbs_linear\"\nfeatures = { kind = \"one_hot\" }\n", NAC, STEPS]),
        "policy.kind",
        needs,
    );
    let s = two_state_ac();
    says(
        &edit(&s, GIBBS, "[policy]\nkind = \"gibbs_tabular\"\ntheta = [0.0, 1.0, 2.0]\n"),
        "policy.theta",
        "must have |S|·|A| = 4 entries, found 3",
    );
    says(
        &edit(&s, GIBBS, "[policy]\nkind = \"gibbs_tabular\"\ntheta = [0.0, nan, 2.0, 1.0]\n"),
        "policy.theta[1]",
        "must be a finite number, got NaN",
    );
    // ε-soft
    let sarsa = cfg(&[TWO, SOFT, SARSA, STEPS]);
    says(&edit(&sarsa, "epsilon = 1.0", "epsilon = 0.0"), "policy.epsilon", "must be finite and > 0, got 0");
    says(
        &edit(&sarsa, "epsilon = 1.0", "epsilon = 1.0\nq = [1.0]"),
        "policy.q",
        "must have |S|·|A| = 4 entries, found 1",
    );
    says(
        &edit(&sarsa, "epsilon = 1.0", "epsilon = 1.0\nq = [1.0, 2.0, inf, 0.0]"),
        "policy.q[2]",
        "must be a finite number, got inf",
    );
    // the softmax over linear features: its basis is refused at policy.features, its θ by the
    // policy crate
    let linear = |features: &str, theta: &str| {
        cfg(&[
            TWO,
            &format!("[policy]\nkind = \"gibbs_linear\"\nfeatures = {features}\n{theta}"),
            "[basis]\nkind = \"one_hot\"\n",
            NAC,
            STEPS,
        ])
    };
    assert!(prepare(&linear("{ kind = \"one_hot\" }", ""), "t", Overrides::default()).is_ok());
    says(
        &linear("{ kind = \"quadratic\" }", ""),
        "policy.features.kind",
        "a quadratic basis needs a continuous environment; use one_hot",
    );
    let e = refused(&linear("{ kind = \"one_hot\" }", "theta = [1.0]\n"));
    assert!(e.path.starts_with("policy"), "{e:?}");
    assert!(e.message.contains('1') && e.message.contains('4'), "{e:?}");
}

#[test]
fn the_critics_basis() {
    says(&cfg(&[LQR, GAUSS, NAC, STEPS]), "basis", "missing table [basis] (the critic's value basis)");
    says(
        &cfg(&[TWO, GIBBS, QUAD, AC, STEPS]),
        "basis",
        "only the nac algorithm uses a basis, not actor_critic",
    );
    let with = |basis: &str| cfg(&[LQR, GAUSS, &format!("[basis]\n{basis}\n"), NAC, STEPS]);
    says(
        &with("kind = \"one_hot\""),
        "basis.kind",
        "a tabular policy needs a discrete environment (two_state, chain, riverswim, garnet)",
    );
    says(
        &cfg(&[
            TWO,
            "[policy]\nkind = \"gibbs_linear\"\nfeatures = { kind = \"one_hot\" }\n",
            QUAD,
            NAC,
            STEPS,
        ]),
        "basis.kind",
        "a quadratic basis needs a continuous environment; use one_hot",
    );
    says(
        &with("kind = \"quadratic\"\nscale = 1.0\nscales = [1.0]"),
        "basis.scales",
        "give either scale or scales, not both",
    );
    says(
        &with("kind = \"quadratic\"\nscales = [1.0, 2.0]"),
        "basis.scales",
        "must have length n = 1, found 2",
    );
    says(
        &with("kind = \"quadratic\"\nscales = [nan]"),
        "basis.scales[0]",
        "must be a finite number, got NaN",
    );
    says(&with("kind = \"quadratic\"\nscale = 0.0"), "basis.scale", "must be finite and > 0, got 0");
    // a scale the policy crate refuses, placed under basis
    let e = refused(&with("kind = \"quadratic\"\nscales = [-1.0]"));
    assert!(e.path.starts_with("basis"), "{e:?}");
    says(
        &with("kind = \"polynomial\"\ndegree = 3000"),
        "basis.degree",
        "degree 3000 gives more than 2048 features",
    );
    says(
        &with("kind = \"polynomial\"\ndegree = 2\nscale = -1.0"),
        "basis.scale",
        "must be finite and > 0, got -1",
    );
    says(
        &with("kind = \"rbf_grid\"\nlo = [0.0, 0.0]\nhi = [1.0]\ncounts = [3]"),
        "basis.lo",
        "must have length n = 1, found 2",
    );
    says(
        &with("kind = \"rbf_grid\"\nlo = [0.0]\nhi = [nan]\ncounts = [3]"),
        "basis.hi[0]",
        "must be a finite number, got NaN",
    );
    says(
        &with("kind = \"rbf_grid\"\nlo = [0.0]\nhi = [1.0]\ncounts = [3, 3]"),
        "basis.counts",
        "must have length n = 1, found 2",
    );
    says(
        &with("kind = \"rbf_grid\"\nlo = [0.0]\nhi = [1.0]\ncounts = [0]"),
        "basis.counts",
        "the grid must have between 1 and 2048 centers",
    );
    says(
        &with("kind = \"rbf_grid\"\nlo = [0.0]\nhi = [1.0]\ncounts = [2049]"),
        "basis.counts",
        "the grid must have between 1 and 2048 centers",
    );
    // a box the policy crate refuses (lo above hi), placed under basis
    let e = refused(&with("kind = \"rbf_grid\"\nlo = [1.0]\nhi = [0.0]\ncounts = [3]"));
    assert!(e.path.starts_with("basis"), "{e:?}");
    says(
        &with("kind = \"fourier\"\nlo = [0.0]\nhi = [1.0]\norder = 2048"),
        "basis.order",
        "order 2048 gives more than 2048 features",
    );
    says(
        &with("kind = \"fourier\"\nlo = [0.0]\nhi = [1.0, 2.0]\norder = 3"),
        "basis.hi",
        "must have length n = 1, found 2",
    );
    let e = refused(&with("kind = \"fourier\"\nlo = [1.0]\nhi = [1.0]\norder = 3"));
    assert!(e.path.starts_with("basis"), "{e:?}");
}

#[test]
fn which_algorithm_fits_which_policy_and_environment() {
    says(&cfg(&[TWO, GIBBS, BRADTKE, UPDATES]), "policy.kind", "bradtke needs a linear_gaussian policy");
    says(
        &cfg(&[
            "[environment]\nkind = \"cartpole_nonlinear\"\n",
            GAUSS.replace("gain = [[-0.3]]", "gain = [[0.0, 0.0, 0.0, 0.0]]").as_str(),
            TRUEG,
            UPDATES,
        ]),
        "environment.kind",
        "true_gradient needs an LQR oracle (lqr or cartpole_linear)",
    );
    says(
        &cfg(&[TWO, GIBBS, TRUEG, UPDATES]),
        "environment.kind",
        "true_gradient needs an LQR oracle (lqr or cartpole_linear)",
    );
    says(&cfg(&[LQR, GAUSS, AC, STEPS]), "environment.kind", "actor_critic needs a discrete environment");
    says(&cfg(&[LQR, GAUSS, SARSA, STEPS]), "environment.kind", "sarsa needs a discrete environment");
    says(
        &cfg(&[LQR, GAUSS, TABNAT, UPDATES]),
        "environment.kind",
        "tabular_natural needs a discrete environment",
    );
    let linear = "[policy]\nkind = \"gibbs_linear\"\nfeatures = { kind = \"one_hot\" }\n";
    says(
        &cfg(&[TWO, linear, AC, STEPS]),
        "policy.kind",
        "actor_critic needs a table policy (gibbs_tabular or epsilon_soft), not gibbs_linear",
    );
    says(
        &cfg(&[TWO, linear, TABNAT, UPDATES]),
        "policy.kind",
        "tabular_natural needs a table policy (gibbs_tabular or epsilon_soft), not gibbs_linear",
    );
    says(
        &cfg(&[TWO, GIBBS, SARSA, STEPS]),
        "policy.kind",
        "sarsa needs an epsilon_soft policy (its Q-table is the policy)",
    );
    // the tabular natural gradient's system is |S|·|A| wide
    let wide = cfg(&[
        "[environment]\nkind = \"garnet\"\nn_states = 1000\nn_actions = 3\nbranching = 1\ngamma = 0.9\nseed = 1\n",
        GIBBS,
        TABNAT,
        UPDATES,
    ]);
    says(&wide, "environment", "|S|·|A| must be at most 2048 for tabular_natural");
}

#[test]
fn schedules_and_step_rules() {
    let s = two_state_ac();
    let actor = |sched: &str| {
        edit(&s, "actor_step = { kind = \"constant\", value = 0.1 }", &format!("actor_step = {sched}"))
    };
    says(
        &actor("{ kind = \"constant\", value = 0.0 }"),
        "algorithm.actor_step.value",
        "must be finite and > 0, got 0",
    );
    says(
        &actor("{ kind = \"decaying\", initial = 0.0, tau = 1.0, power = 1.0 }"),
        "algorithm.actor_step.initial",
        "must be finite and > 0, got 0",
    );
    says(
        &actor("{ kind = \"decaying\", initial = 1.0, tau = -1.0, power = 1.0 }"),
        "algorithm.actor_step.tau",
        "must be finite and > 0, got -1",
    );
    says(
        &actor("{ kind = \"decaying\", initial = 1.0, tau = 1.0, power = inf }"),
        "algorithm.actor_step.power",
        "must be finite and > 0, got inf",
    );
    says(
        &actor("{ kind = \"decaying\", initial = 1.0, tau = 1.0, power = 1.0, floor = nan }"),
        "algorithm.actor_step.floor",
        "must be a finite number, got NaN",
    );
    says(
        &actor("{ kind = \"decaying\", initial = 1.0, tau = 1.0, power = 1.0, floor = 2.0 }"),
        "algorithm.actor_step.floor",
        "must lie in [0, initial = 1], got 2",
    );
    says(
        &actor("{ kind = \"decaying\", initial = 1.0, tau = 1.0, power = 1.0, floor = -0.5 }"),
        "algorithm.actor_step.floor",
        "must lie in [0, initial = 1], got -0.5",
    );
    says(
        &edit(&s, "value = 0.2", "value = -0.2"),
        "algorithm.critic_step.value",
        "must be finite and > 0, got -0.2",
    );
    // SARSA's temperature: never down to 0, and starting at the policy's ε
    let sarsa = cfg(&[TWO, SOFT, SARSA, STEPS]);
    says(
        &edit(&sarsa, "value = 0.1", "value = 0.0"),
        "algorithm.step.value",
        "must be finite and > 0, got 0",
    );
    let temp = |t: &str| edit(&sarsa, "value = 0.1 }", &format!("value = 0.1 }}\ntemperature = {t}"));
    assert!(prepare(&temp("{ kind = \"constant\", value = 1.0 }"), "t", Overrides::default()).is_ok());
    says(
        &temp("{ kind = \"decaying\", initial = 1.0, tau = 10.0, power = 1.0 }"),
        "algorithm.temperature.floor",
        "must be > 0 (a temperature may not reach 0)",
    );
    says(
        &temp("{ kind = \"constant\", value = 0.5 }"),
        "algorithm.temperature",
        "starts at 0.5, but policy.epsilon = 1",
    );
    says(
        &temp("{ kind = \"constant\", value = -0.5 }"),
        "algorithm.temperature.value",
        "must be finite and > 0, got -0.5",
    );
    // the step rule of the NAC family: alpha or step, checked by the library at that field
    let nac = lqr_nac();
    says(
        &edit(&nac, "alpha = 0.1", "alpha = 0.1\nstep = { kind = \"kl_bounded\", epsilon = 0.01 }"),
        "algorithm.step",
        "give `alpha` or `step`, not both",
    );
    says_with(&edit(&nac, "alpha = 0.1", "alpha = -3"), "algorithm.alpha", &["> 0"]);
    says_with(
        &edit(&nac, "alpha = 0.1", "step = { kind = \"fixed\", alpha = 0.0 }"),
        "algorithm.step.alpha",
        &["> 0"],
    );
    says_with(
        &edit(&nac, "alpha = 0.1", "step = { kind = \"kl_bounded\", epsilon = -1.0 }"),
        "algorithm.step.epsilon",
        &["epsilon"],
    );
    let tabnat = cfg(&[TWO, GIBBS, TABNAT, UPDATES]);
    says_with(&edit(&tabnat, "alpha = 0.2", "alpha = nan"), "algorithm.alpha", &["alpha"]);
    let enac = cfg(&[LQR, GAUSS, ENAC, UPDATES]);
    says(
        &edit(&enac, "alpha = 0.1", "alpha = 0.1\nstep = { kind = \"fixed\", alpha = 0.1 }"),
        "algorithm.step",
        "give `alpha` or `step`, not both",
    );
}

#[test]
fn memory_caps_of_the_learners_buffers() {
    let nac = lqr_nac();
    says(
        &edit(
            &nac,
            "alpha = 0.1",
            "alpha = 0.1\nconvergence = { kind = \"window\", epsilon = 0.01, h = 5000000, min_samples = 10 }",
        ),
        "algorithm.convergence.h",
        "(h + 1)·dim θ must be at most 10000000",
    );
    let pg = cfg(&[LQR, GAUSS, PG, UPDATES]);
    says(
        &edit(&pg, "max_steps = 200", "max_steps = 0"),
        "algorithm.horizon.max_steps",
        "a rollout must have at least 1 step",
    );
    says(
        &edit(&pg, "max_steps = 200", "max_steps = 5000001"),
        "algorithm.horizon.max_steps",
        "horizon·dim θ must be at most 10000000",
    );
    let enac = cfg(&[LQR, GAUSS, ENAC, UPDATES]);
    says(
        &edit(&enac, "steps = 50", "steps = 0"),
        "algorithm.horizon.steps",
        "a rollout must have at least 1 step",
    );
    says(
        &edit(&enac, "steps = 50", "steps = 5000001"),
        "algorithm.horizon.steps",
        "horizon·dim θ must be at most 10000000",
    );
}

#[test]
fn the_budget() {
    says(&cfg(&[LQR, GAUSS, QUAD, NAC, UPDATES]), "budget", "missing field `max_steps` (required by nac)");
    says(&cfg(&[TWO, GIBBS, AC, UPDATES]), "budget", "missing field `max_steps` (required by actor_critic)");
    says(
        &cfg(&[LQR, GAUSS, TRUEG, STEPS]),
        "budget",
        "missing field `max_updates` (required by true_gradient)",
    );
    says(&cfg(&[LQR, GAUSS, BRADTKE, STEPS]), "budget", "missing field `max_updates` (required by bradtke)");
    let s = lqr_nac();
    says(&edit(&s, "max_steps = 100", "max_steps = 0"), "budget.max_steps", "must be at least 1");
    says(
        &edit(&s, "max_steps = 100", "max_steps = 100\nmax_updates = 0"),
        "budget.max_updates",
        "must be at least 1",
    );
    says(
        &edit(&s, "max_steps = 100", "max_steps = 100\nmin_step_norm = -1.0"),
        "budget.min_step_norm",
        "must be finite and >= 0, got -1",
    );
    says(
        &edit(&s, "max_steps = 100", "max_steps = 100\nmin_step_norm = nan"),
        "budget.min_step_norm",
        "must be finite and >= 0, got NaN",
    );
    says(
        &edit(&s, "max_steps = 100", "max_steps = 100\nrecord_every = 0"),
        "budget.record_every",
        "must be at least 1",
    );
    let ac = two_state_ac();
    says(
        &edit(&ac, "max_steps = 100", "max_steps = 100\nmin_step_norm = 0.1"),
        "budget.min_step_norm",
        "not used by actor_critic (one transition is no step norm)",
    );
    let sarsa = cfg(&[TWO, SOFT, SARSA, STEPS]);
    says(
        &edit(&sarsa, "max_steps = 100", "max_steps = 100\nmin_step_norm = 0.1"),
        "budget.min_step_norm",
        "not used by sarsa (one transition is no step norm)",
    );
}

#[test]
fn the_librarys_own_checks_are_placed_in_the_config() {
    // trial 0's initial policy cannot be drawn: no stable gain in 1000 draws of a huge spread
    let s = edit(&lqr_nac(), "gain = [[-0.3]]", "gain_spread = 1e9");
    says(&s, "policy", "no discounted-stable gain in 1000 draws of gain_spread");
    // the learner refuses a hyperparameter: algo_error names the field it came from
    let nac = lqr_nac();
    says_with(&edit(&nac, "alpha = 0.1", "alpha = 0.1\nlambda = 1.5"), "algorithm.lambda", &["[0, 1]"]);
    says_with(&edit(&nac, "alpha = 0.1", "alpha = 0.1\nbeta = -0.1"), "algorithm.beta", &["[0, 1]"]);
    says_with(
        &edit(&nac, "alpha = 0.1", "alpha = 0.1\nsolver = { kind = \"recursive\", delta = 0.0 }"),
        "algorithm.solver.delta",
        &["delta"],
    );
    says_with(
        &edit(
            &nac,
            "alpha = 0.1",
            "alpha = 0.1\nconvergence = { kind = \"one_step\", epsilon = 4.0, min_samples = 10 }",
        ),
        "algorithm.convergence.epsilon",
        &["epsilon"],
    );
    says_with(
        &edit(&nac, "alpha = 0.1", "alpha = 0.1\nconvergence = { kind = \"every\", n = 0 }"),
        "algorithm.convergence.n",
        &["n"],
    );
    let bradtke = cfg(&[LQR, GAUSS, BRADTKE, UPDATES]);
    says_with(
        &edit(
            &bradtke,
            "samples_per_iteration = 200",
            "samples_per_iteration = 200\ncritic = { kind = \"recursive\", delta = -1.0 }",
        ),
        "algorithm.critic.delta",
        &["delta"],
    );
    says_with(
        &edit(&bradtke, "sigma_explore = 0.5", "sigma_explore = 0.0"),
        "algorithm.sigma_explore",
        &["sigma_explore"],
    );
    let trueg = cfg(&[LQR, GAUSS, TRUEG, UPDATES]);
    says_with(&edit(&trueg, "alpha = 0.025", "alpha = -1.0"), "algorithm.alpha", &["alpha"]);
    let pg = cfg(&[LQR, GAUSS, PG, UPDATES]);
    says_with(
        &edit(&pg, "rollouts_per_update = 5", "rollouts_per_update = 1"),
        "algorithm.rollouts_per_update",
        &["rollouts_per_update"],
    );
    let ac = two_state_ac();
    says_with(
        &edit(&ac, "value = 0.2 }", "value = 0.2 }\nrestart_probability = 1.0"),
        "algorithm.restart_probability",
        &["< 1"],
    );
    says_with(
        &edit(&ac, "value = 0.2 }", "value = 0.2 }\ngreedy_stable_steps = 0"),
        "algorithm.greedy_stable_steps",
        &["at least 1"],
    );
}

/// `algo_error`'s table, entry by entry, for the errors no config above reaches by itself.
#[test]
fn algo_error_maps_each_library_error_to_its_field() {
    let nac = parse(&lqr_nac()).unwrap().algorithm;
    let bradtke = parse(&cfg(&[LQR, GAUSS, BRADTKE, UPDATES])).unwrap().algorithm;
    let hyper = |name: &'static str| AlgoError::InvalidHyperparameter { name, reason: "bad".into() };
    let path = |e: AlgoError, a: &AlgoConfig| algo_error(&e, a).path;
    assert_eq!(path(hyper("ridge"), &nac), "algorithm.solver.ridge");
    assert_eq!(path(hyper("rcond"), &nac), "algorithm.solver.rcond");
    assert_eq!(path(hyper("delta"), &bradtke), "algorithm.critic.delta");
    assert_eq!(path(hyper("h"), &nac), "algorithm.convergence.h");
    assert_eq!(path(hyper("min_samples"), &nac), "algorithm.convergence.min_samples");
    assert_eq!(path(hyper("max_iterations"), &bradtke), "budget.max_updates");
    assert_eq!(path(hyper("max_updates"), &nac), "budget.max_updates");
    assert_eq!(path(hyper("gamma"), &nac), "environment.gamma");
    assert_eq!(path(hyper("critic.gamma"), &bradtke), "environment.gamma");
    assert_eq!(path(hyper("alpha"), &nac), "algorithm.alpha");
    assert_eq!(path(hyper("n_states/n_actions"), &nac), "algorithm");
    let mismatch = AlgoError::DimensionMismatch { what: "policy parameters", expected: 2, found: 3 };
    assert_eq!(path(mismatch, &nac), "policy");
    assert_eq!(path(AlgoError::NonFinite { what: "reward" }, &nac), "algorithm");
    let pe = AlgoError::Policy(nac_policy::PolicyError::NonPositiveSigma { index: 0, value: -1.0 });
    assert_eq!(path(pe, &nac), "policy.sigma");
    // the message is the library's own
    let e = algo_error(&hyper("alpha"), &nac);
    assert_eq!(e.message, hyper("alpha").to_string());
}
