//! From TOML text to a validated, ready-to-run experiment, or a one-line error naming the
//! field and its line and column.

use crate::build::{AnyBasis, AnyEnv, Oracle};
use crate::config::*;
use crate::locate::{line_col, path_at, refine, span_of};
pub use crate::plan::{AlgoPlan, GainInit, Limits, PolicyPlan, Prepared, SigmaInit};
use crate::trial::DryRunError;
use nac_algo::{
    ActorCriticParams, AlgoError, AscentKind, Baseline, BradtkeParams, ConvergenceTest,
    EpisodicNacCriticConfig, EpisodicNacParams, Estimator, ExactAscentParams, Horizon, NacParams,
    PolicyGradientEstimatorConfig, PolicyGradientParams, QCritic, SarsaParams, Schedule, StepRule,
    TabularNaturalParams, TabularSolve, TargetAction,
};
use nac_env::{CartPoleLinear, CartPoleNonlinear, DiscreteMdp, EnvError, Environment, Lqr, LqrParams};
use nac_linalg::Matrix;
use nac_policy::{
    ConstantBasis, EpsilonSoft, FourierBasis, GaussianRbfBasis, GibbsLinear, GibbsTabular,
    OneHotActionFeatures, OneHotBasis, PolicyError, PolynomialBasis, QuadraticBasis, SigmaParam,
};
use std::ops::Range;

/// Largest accepted configuration file (bytes).
pub const MAX_FILE_BYTES: usize = 1 << 20;
/// Largest number of trials.
pub const MAX_TRIALS: usize = 10_000;
/// Largest LQR state or action dimension (the oracle's Lyapunov solves are `O(n⁶)`).
pub const MAX_LQR_DIM: usize = 32;
/// Largest number of states of a tabular MDP.
pub const MAX_STATES: usize = 1_000;
/// Largest number of actions of a tabular MDP.
pub const MAX_ACTIONS: usize = 100;
/// Largest dimension of a learner's linear system (NAC: value features + parameters;
/// tabular natural gradient: parameters), so that its `d × d` matrices stay below 32 MiB.
pub const MAX_SYSTEM_DIM: usize = 2_048;
/// Largest number of `f64`s a learner may allocate for one buffer (GPOMDP's per-step
/// baseline table, the convergence window).
pub const MAX_BUFFER: usize = 10_000_000;

/// A problem with the configuration, located by its dotted path (and, for parse errors, the
/// byte span that `toml` reported). Its `Display` is `PATH: MESSAGE`; [`ConfigError::locate`]
/// adds the file and the line and column.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", if self.path.is_empty() { one_line(&self.message) } else { format!("{}: {}", self.path, one_line(&self.message)) })]
pub struct ConfigError {
    /// Dotted path of the field, e.g. `algorithm.alpha` (empty for the whole file).
    pub path: String,
    /// What is wrong.
    pub message: String,
    /// The byte span in the file, when known.
    pub span: Option<Range<usize>>,
}

impl ConfigError {
    /// The one-line message `LABEL:LINE:COL: PATH: MESSAGE`.
    pub fn render(&self, label: &str, src: &str) -> String {
        self.locate(label, src).to_string()
    }

    /// The error placed in the file `label` whose text is `src`: the line and column of the
    /// field (or of its deepest existing ancestor), when the text holds it.
    pub fn locate(&self, label: &str, src: &str) -> InvalidConfig {
        let span = self.span.clone().or_else(|| span_of(src, &self.path));
        let (line, column) = span.map(|s| line_col(src, s.start)).unzip();
        InvalidConfig {
            label: label.to_string(),
            line,
            column,
            path: self.path.clone(),
            message: one_line(&self.message),
        }
    }
}

/// A config refused before anything runs, placed in its source: `Display` is the one line
/// `LABEL:LINE:COL: PATH: MESSAGE` (`LABEL: PATH: MESSAGE` when the place is unknown, e.g.
/// for a config given as a JSON value; no `PATH: ` for a problem of the whole file).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}", self.render())]
pub struct InvalidConfig {
    /// The source's name (a file name, or what the caller called it).
    pub label: String,
    /// 1-based line of the field in the source, when known.
    pub line: Option<usize>,
    /// 1-based column (in characters), when known.
    pub column: Option<usize>,
    /// Dotted path of the field, e.g. `algorithm.alpha` (empty for the whole file).
    pub path: String,
    /// What is wrong, on one line.
    pub message: String,
}

impl InvalidConfig {
    fn render(&self) -> String {
        let place = match (self.line, self.column) {
            (Some(l), Some(c)) => format!("{}:{l}:{c}", self.label),
            _ => self.label.clone(),
        };
        if self.path.is_empty() {
            format!("{place}: {}", self.message)
        } else {
            format!("{place}: {}: {}", self.path, self.message)
        }
    }
}

/// Collapses a multi-line message into one line.
pub fn one_line(s: &str) -> String {
    s.split('\n').map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join("; ")
}

type CResult<T> = Result<T, ConfigError>;

fn err<T>(path: impl Into<String>, message: impl Into<String>) -> CResult<T> {
    Err(ConfigError { path: path.into(), message: message.into(), span: None })
}

fn at(path: impl Into<String>) -> impl FnOnce(String) -> ConfigError {
    let path = path.into();
    move |message| ConfigError { path, message, span: None }
}

/// Caps applied after validation (the tests' tiny budgets).
#[derive(Debug, Clone, Copy, Default)]
pub struct Overrides {
    /// At most this many environment steps.
    pub max_steps: Option<usize>,
    /// At most this many updates.
    pub max_updates: Option<usize>,
    /// At most this many trials.
    pub trials: Option<usize>,
}

/// Parses `src` into a [`RunConfig`], locating serde's errors.
pub fn parse(src: &str) -> CResult<RunConfig> {
    if src.len() > MAX_FILE_BYTES {
        return err("", format!("the file has {} bytes, more than the {MAX_FILE_BYTES} accepted", src.len()));
    }
    toml::from_str::<RunConfig>(src).map_err(|e| {
        let mut span = e.span();
        let mut path = span.as_ref().and_then(|s| path_at(src, s.start)).unwrap_or_default();
        let message = e.message().to_string();
        // inside tagged tables serde only knows the table: narrow to the field
        if let Some((p, s)) = refine(src, &path, &message) {
            (path, span) = (p, Some(s));
        }
        ConfigError { path, message, span }
    })
}

/// Parses, validates and builds everything a run needs (without running it).
pub fn prepare(src: &str, default_name: &str, ov: Overrides) -> CResult<Prepared> {
    let config = parse(src)?;
    let name = match &config.name {
        Some(n) if n.chars().count() > 200 => return err("name", "must be at most 200 characters"),
        Some(n) => n.clone(),
        None => default_name.to_string(),
    };
    if !(1..=MAX_TRIALS).contains(&config.trials) {
        return err("trials", format!("must lie in [1, {MAX_TRIALS}], got {}", config.trials));
    }
    let env = build_env(&config.environment)?;
    let oracle = Oracle::of(&env);
    let j_star = oracle.j_star();
    let policy = plan_policy(&config.policy, &env, &oracle)?;
    let algo = plan_algo(&config.algorithm, &env, &policy)?;
    if let PolicyConfig::LinearGaussian { sigma: None, sigma_range: None, .. } = &config.policy
        && !matches!(config.algorithm, AlgoConfig::Bradtke { .. })
    {
        return err("policy", "missing field `sigma` (or `sigma_range`)");
    }
    let basis = plan_basis(config.basis.as_ref(), &config.algorithm, &env)?;
    let mut limits = plan_limits(&config.budget, &config.algorithm)?;
    if let Some(s) = ov.max_steps {
        limits.max_steps = limits.max_steps.min(s);
        limits.record_every = limits.record_every.min(s.max(1));
    }
    if let Some(u) = ov.max_updates {
        limits.max_updates = limits.max_updates.min(u);
    }
    let mut algo = algo;
    if let AlgoPlan::Bradtke(b) = &mut algo
        && let Some(s) = ov.max_steps
    {
        // a tiny step budget also shrinks each policy evaluation (but keeps it identifiable)
        let d = (env.state_dim() + env.action_dim()) * (env.state_dim() + env.action_dim() + 1) / 2 + 1;
        b.samples_per_iteration = b.samples_per_iteration.min(s.max(2 * d));
    }
    let trials = ov.trials.map_or(config.trials, |t| config.trials.min(t.max(1)));
    let prepared = Prepared { config, name, env, oracle, j_star, basis, policy, algo, limits, trials };
    // build every learner once with trial 0's policy: the library's own checks, located
    crate::trial::dry_run(&prepared).map_err(|e| match e {
        DryRunError::Policy(message) => ConfigError { path: "policy".into(), message, span: None },
        DryRunError::Algo(e) => algo_error(&e, &prepared.config.algorithm),
    })?;
    Ok(prepared)
}

use nac_policy::compact_number as num;

fn finite(path: &str, v: f64) -> CResult<f64> {
    if v.is_finite() { Ok(v) } else { err(path, format!("must be a finite number, got {}", num(v))) }
}

fn positive(path: &str, v: f64) -> CResult<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        err(path, format!("must be finite and > 0, got {}", num(v)))
    }
}

fn discount(path: &str, v: f64) -> CResult<f64> {
    if v.is_finite() && (0.0..1.0).contains(&v) {
        Ok(v)
    } else {
        err(path, format!("must lie in [0, 1), got {}", num(v)))
    }
}

fn finite_vec(path: &str, v: &[f64]) -> CResult<()> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => err(format!("{path}[{i}]"), format!("must be a finite number, got {}", num(v[i]))),
        None => Ok(()),
    }
}

/// A non-empty rectangular matrix of finite numbers, optionally of a required shape.
fn matrix(path: &str, rows: &[Vec<f64>], shape: Option<(usize, usize)>) -> CResult<Matrix> {
    if rows.is_empty() || rows[0].is_empty() {
        return err(path, "must be a non-empty list of rows, e.g. [[1.0, 0.0], [0.0, 1.0]]");
    }
    if let Some((i, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != rows[0].len()) {
        return err(format!("{path}[{i}]"), format!("has {} entries, row 0 has {}", r.len(), rows[0].len()));
    }
    for (i, r) in rows.iter().enumerate() {
        finite_vec(&format!("{path}[{i}]"), r)?;
    }
    let (r, c) = (rows.len(), rows[0].len());
    if let Some((er, ec)) = shape
        && (r, c) != (er, ec)
    {
        return err(path, format!("must be {er}x{ec}, found {r}x{c}"));
    }
    if r > MAX_LQR_DIM || c > MAX_LQR_DIM {
        return err(path, format!("dimensions above {MAX_LQR_DIM} are not supported, found {r}x{c}"));
    }
    Matrix::from_rows(rows).map_err(|e| ConfigError { path: path.into(), message: e.to_string(), span: None })
}

fn env_error(e: EnvError) -> ConfigError {
    let field = match &e {
        EnvError::DimensionMismatch { what, .. } | EnvError::NonFinite { what } => what.to_lowercase(),
        EnvError::InvalidParameter { name, .. } => name.to_lowercase(),
        _ => String::new(),
    };
    let path = if field.is_empty() { "environment".to_string() } else { format!("environment.{field}") };
    ConfigError { path, message: e.to_string(), span: None }
}

fn build_env(c: &EnvConfig) -> CResult<AnyEnv> {
    let p = |f: &str| format!("environment.{f}");
    Ok(match c {
        EnvConfig::Lqr { a, b, q, r, gamma, w, mu0, s0 } => {
            let am = matrix(&p("a"), a, None)?;
            let n = am.rows();
            if am.cols() != n {
                return err(p("a"), format!("must be square, found {}x{}", n, am.cols()));
            }
            let bm = matrix(&p("b"), b, None)?;
            if bm.rows() != n {
                return err(p("b"), format!("must have n = {n} rows (as A), found {}", bm.rows()));
            }
            let m = bm.cols();
            let mut params = LqrParams::new(
                am,
                bm,
                matrix(&p("q"), q, Some((n, n)))?,
                matrix(&p("r"), r, Some((m, m)))?,
                discount(&p("gamma"), *gamma)?,
            );
            params.w = w.as_deref().map(|w| matrix(&p("w"), w, Some((n, n)))).transpose()?;
            params.s0 = s0.as_deref().map(|s| matrix(&p("s0"), s, Some((n, n)))).transpose()?;
            if let Some(mu) = mu0 {
                if mu.len() != n {
                    return err(p("mu0"), format!("must have length n = {n}, found {}", mu.len()));
                }
                finite_vec(&p("mu0"), mu)?;
            }
            params.mu0 = mu0.clone();
            AnyEnv::Lqr(Lqr::new(params).map_err(env_error)?)
        }
        EnvConfig::CartpoleLinear { noise_sd } => {
            let sd = noise(&p("noise_sd"), *noise_sd)?;
            AnyEnv::CartLinear(CartPoleLinear::peters2003().with_noise_sd(sd).map_err(env_error)?)
        }
        EnvConfig::CartpoleNonlinear { noise_sd } => {
            let sd = noise(&p("noise_sd"), *noise_sd)?;
            AnyEnv::CartNonlinear(CartPoleNonlinear::peters2003().with_noise_sd(sd).map_err(env_error)?)
        }
        EnvConfig::TwoState { gamma } => {
            AnyEnv::Discrete(DiscreteMdp::two_state(discount(&p("gamma"), *gamma)?).map_err(env_error)?)
        }
        EnvConfig::Riverswim { gamma } => {
            AnyEnv::Discrete(DiscreteMdp::riverswim(discount(&p("gamma"), *gamma)?).map_err(env_error)?)
        }
        EnvConfig::Chain { n_states, gamma } => {
            if !(2..=MAX_STATES).contains(n_states) {
                return err(p("n_states"), format!("must lie in [2, {MAX_STATES}], got {n_states:?}"));
            }
            AnyEnv::Discrete(
                DiscreteMdp::chain(*n_states, discount(&p("gamma"), *gamma)?).map_err(env_error)?,
            )
        }
        EnvConfig::Garnet { n_states, n_actions, branching, gamma, seed } => {
            if !(1..=MAX_STATES).contains(n_states) {
                return err(p("n_states"), format!("must lie in [1, {MAX_STATES}], got {n_states:?}"));
            }
            if !(1..=MAX_ACTIONS).contains(n_actions) {
                return err(p("n_actions"), format!("must lie in [1, {MAX_ACTIONS}], got {n_actions:?}"));
            }
            if !(1..=*n_states).contains(branching) {
                return err(
                    p("branching"),
                    format!("must lie in [1, n_states = {n_states}], got {branching:?}"),
                );
            }
            let g = discount(&p("gamma"), *gamma)?;
            let mut rng = rand_pcg::Pcg64::new(u128::from(*seed), 0);
            AnyEnv::Discrete(
                DiscreteMdp::garnet(*n_states, *n_actions, *branching, g, &mut rng).map_err(env_error)?,
            )
        }
    })
}

fn noise(path: &str, sd: f64) -> CResult<f64> {
    if sd.is_finite() && sd >= 0.0 {
        Ok(sd)
    } else {
        err(path, format!("must be finite and >= 0, got {}", num(sd)))
    }
}

fn policy_error(e: PolicyError) -> ConfigError {
    policy_error_at("policy", e)
}

/// A policy-crate error of a value under `prefix` (`policy`, `basis`, `policy.features`).
fn policy_error_at(prefix: &str, e: PolicyError) -> ConfigError {
    let field = match &e {
        PolicyError::WrongLength { what, .. }
        | PolicyError::NonFinite { what, .. }
        | PolicyError::OutOfBounds { what, .. } => *what,
        PolicyError::NonPositiveSigma { .. } => "sigma",
        PolicyError::NonPositiveTemperature { .. } => "epsilon",
        PolicyError::InvalidArgument { name, .. } => name,
        _ => "",
    };
    let path = if field.is_empty() { prefix.to_string() } else { format!("{prefix}.{field}") };
    ConfigError { path, message: e.to_string(), span: None }
}

fn discrete_sizes(env: &AnyEnv, path: &str) -> CResult<(usize, usize)> {
    match env.mdp() {
        Some(m) => Ok((m.n_states(), m.n_actions())),
        None => {
            err(path, "a tabular policy needs a discrete environment (two_state, chain, riverswim, garnet)")
        }
    }
}

fn plan_policy(c: &PolicyConfig, env: &AnyEnv, oracle: &Oracle) -> CResult<PolicyPlan> {
    let p = |f: &str| format!("policy.{f}");
    match c {
        PolicyConfig::LinearGaussian {
            gain,
            gain_spread,
            sigma,
            sigma_range,
            sigma_param,
            sigma_min,
            eta_max,
        } => {
            if env.mdp().is_some() {
                return err(
                    "policy.kind",
                    "linear_gaussian needs a continuous environment; use gibbs_tabular",
                );
            }
            let (n, m) = (env.state_dim(), env.action_dim());
            if *sigma_param != SigmaKind::Bounded {
                if sigma_min.is_some() {
                    return err(p("sigma_min"), "only used with sigma_param = \"bounded\"");
                }
                if eta_max.is_some() {
                    return err(p("eta_max"), "only used with sigma_param = \"bounded\"");
                }
            }
            let param = match sigma_param {
                SigmaKind::Direct => SigmaParam::Direct,
                SigmaKind::Log => SigmaParam::Log,
                SigmaKind::Bounded => {
                    let sm = sigma_min.unwrap_or(nac_policy::NC2008_SIGMA_MIN);
                    let em = eta_max.unwrap_or(nac_policy::DEFAULT_ETA_MAX);
                    finite(&p("sigma_min"), sm)?;
                    finite(&p("eta_max"), em)?;
                    let sp = SigmaParam::Bounded { sigma_min: sm, eta_max: em };
                    sp.validate().map_err(policy_error)?;
                    sp
                }
            };
            let gain = match (gain, gain_spread) {
                (Some(_), Some(_)) => {
                    return err(p("gain_spread"), "give either gain or gain_spread, not both");
                }
                (None, None) => return err("policy", "missing field `gain` (or `gain_spread`)"),
                (Some(g), None) => GainInit::Fixed(matrix(&p("gain"), g, Some((m, n)))?.into_vec()),
                (None, Some(s)) => {
                    let s = positive(&p("gain_spread"), *s)?;
                    let Oracle::Lqr(lqr) = oracle else {
                        return err(
                            p("gain_spread"),
                            "needs an environment with an LQR oracle (lqr, cartpole_linear)",
                        );
                    };
                    let opt = lqr.optimal().map_err(|e| ConfigError {
                        path: p("gain_spread"),
                        message: format!("needs K*, but: {e}"),
                        span: None,
                    })?;
                    GainInit::Spread { k_star: opt.k.into_vec(), spread: s }
                }
            };
            let sigma = match (sigma, sigma_range) {
                (Some(_), Some(_)) => {
                    return err(p("sigma_range"), "give either sigma or sigma_range, not both");
                }
                (None, None) => SigmaInit::Fixed(vec![1.0; m]), // only Bradtke gets here (checked later)
                (Some(s), None) => {
                    if s.len() != m {
                        return err(p("sigma"), format!("must have length m = {m}, found {}", s.len()));
                    }
                    finite_vec(&p("sigma"), s)?;
                    if let Some(i) = s.iter().position(|v| *v <= 0.0) {
                        return err(format!("{}[{i}]", p("sigma")), format!("must be > 0, got {}", s[i]));
                    }
                    for (i, &v) in s.iter().enumerate() {
                        param.param(v).map_err(|e| at(format!("{}[{i}]", p("sigma")))(e.to_string()))?;
                    }
                    SigmaInit::Fixed(s.clone())
                }
                (None, Some([lo, hi])) => {
                    let lo = positive(&format!("{}[0]", p("sigma_range")), *lo)?;
                    let hi = positive(&format!("{}[1]", p("sigma_range")), *hi)?;
                    if hi < lo {
                        return err(p("sigma_range"), format!("needs lo <= hi, got [{lo}, {hi}]"));
                    }
                    param.param(lo).map_err(|e| at(format!("{}[0]", p("sigma_range")))(e.to_string()))?;
                    param.param(hi).map_err(|e| at(format!("{}[1]", p("sigma_range")))(e.to_string()))?;
                    SigmaInit::Range(lo, hi)
                }
            };
            Ok(PolicyPlan::Gaussian { n, m, gain, sigma, param })
        }
        PolicyConfig::GibbsTabular { theta } => {
            let (ns, na) = discrete_sizes(env, "policy.kind")?;
            let theta = match theta {
                Some(t) => {
                    if t.len() != ns * na {
                        return err(
                            p("theta"),
                            format!("must have |S|·|A| = {} entries, found {}", ns * na, t.len()),
                        );
                    }
                    finite_vec(&p("theta"), t)?;
                    t.clone()
                }
                None => vec![0.0; ns * na],
            };
            GibbsTabular::new(ns, na, &theta).map_err(policy_error)?;
            Ok(PolicyPlan::Gibbs { n_states: ns, n_actions: na, theta })
        }
        PolicyConfig::GibbsLinear { features, theta } => {
            let (_, na) = discrete_sizes(env, "policy.kind")?;
            let basis = basis_from(features, env, "policy.features")?;
            // the library checks |A|·dim φ_B against GibbsLinear::MAX_FEATURES and θ's length
            let features = OneHotActionFeatures::new(basis, na).map_err(policy_error)?;
            let policy = match theta {
                Some(t) => GibbsLinear::new(features, t),
                None => GibbsLinear::zeros(features),
            }
            .map_err(policy_error)?;
            Ok(PolicyPlan::GibbsLinear(Box::new(policy)))
        }
        PolicyConfig::EpsilonSoft { epsilon, q } => {
            let (ns, na) = discrete_sizes(env, "policy.kind")?;
            let epsilon = positive(&p("epsilon"), *epsilon)?;
            let q = match q {
                Some(t) => {
                    if t.len() != ns * na {
                        return err(
                            p("q"),
                            format!("must have |S|·|A| = {} entries, found {}", ns * na, t.len()),
                        );
                    }
                    finite_vec(&p("q"), t)?;
                    t.clone()
                }
                None => vec![0.0; ns * na],
            };
            EpsilonSoft::new(ns, na, &q, epsilon).map_err(policy_error)?;
            Ok(PolicyPlan::Soft { n_states: ns, n_actions: na, q, epsilon })
        }
    }
}

/// `C(n + d, d)`, or `None` above `cap`.
fn binomial_capped(n: usize, d: u32, cap: usize) -> Option<usize> {
    let mut c: usize = 1;
    for k in 1..=d as usize {
        c = c.checked_mul(n + k)? / k;
        if c > cap {
            return None;
        }
    }
    Some(c)
}

fn plan_basis(c: Option<&BasisConfig>, algo: &AlgoConfig, env: &AnyEnv) -> CResult<Option<AnyBasis>> {
    let needs = matches!(algo, AlgoConfig::Nac { .. });
    let Some(c) = c else {
        return if needs {
            err("basis", "missing table [basis] (the critic's value basis)")
        } else {
            Ok(None)
        };
    };
    if !needs {
        return err("basis", format!("only the nac algorithm uses a basis, not {}", algo.kind()));
    }
    basis_from(c, env, "basis").map(Some)
}

/// The basis `c` over `env`'s state; error paths start with `prefix` (`basis`, or
/// `policy.features` for a `gibbs_linear` policy).
fn basis_from(c: &BasisConfig, env: &AnyEnv, prefix: &str) -> CResult<AnyBasis> {
    let n = env.state_dim();
    let p = |f: &str| format!("{prefix}.{f}");
    let perr = |e: PolicyError| policy_error_at(prefix, e);
    let basis = match c {
        BasisConfig::Constant {} => AnyBasis::Constant(ConstantBasis::new(n)),
        BasisConfig::OneHot {} => {
            let (ns, _) = discrete_sizes(env, &p("kind"))?;
            AnyBasis::OneHot(OneHotBasis::new(ns).map_err(perr)?)
        }
        BasisConfig::Quadratic { scale, scales } => {
            if env.mdp().is_some() {
                return err(p("kind"), "a quadratic basis needs a continuous environment; use one_hot");
            }
            match (scale, scales) {
                (Some(_), Some(_)) => return err(p("scales"), "give either scale or scales, not both"),
                (_, Some(s)) => {
                    if s.len() != n {
                        return err(p("scales"), format!("must have length n = {n}, found {}", s.len()));
                    }
                    finite_vec(&p("scales"), s)?;
                    AnyBasis::Quadratic(QuadraticBasis::with_scales(s).map_err(perr)?)
                }
                (s, None) => {
                    // default: the environment's typical state size (the RMS start state:
                    // 0.1 on the cart-pole), 1 where it has none
                    let s = positive(&p("scale"), s.unwrap_or_else(|| env.state_scale().unwrap_or(1.0)))?;
                    AnyBasis::Quadratic(QuadraticBasis::new(n, s).map_err(perr)?)
                }
            }
        }
        BasisConfig::Polynomial { degree, scale } => {
            if binomial_capped(n, *degree, MAX_SYSTEM_DIM).is_none() {
                return err(
                    p("degree"),
                    format!("degree {degree} gives more than {MAX_SYSTEM_DIM} features"),
                );
            }
            let s = positive(&p("scale"), scale.unwrap_or_else(|| env.state_scale().unwrap_or(1.0)))?;
            AnyBasis::Polynomial(PolynomialBasis::new(n, *degree, s).map_err(perr)?)
        }
        BasisConfig::RbfGrid { lo, hi, counts, normalized } => {
            box_dims(&p(""), lo, hi, n)?;
            if counts.len() != n {
                return err(p("counts"), format!("must have length n = {n}, found {}", counts.len()));
            }
            let total =
                counts.iter().try_fold(1usize, |acc, &c| acc.checked_mul(c).filter(|&t| t <= MAX_SYSTEM_DIM));
            if total.is_none_or(|t| t == 0) {
                return err(
                    p("counts"),
                    format!("the grid must have between 1 and {MAX_SYSTEM_DIM} centers"),
                );
            }
            AnyBasis::Rbf(GaussianRbfBasis::grid(lo, hi, counts, *normalized).map_err(perr)?)
        }
        BasisConfig::Fourier { lo, hi, order } => {
            box_dims(&p(""), lo, hi, n)?;
            let dim = u32::try_from(n).ok().and_then(|n| order.checked_add(1)?.checked_pow(n));
            if dim.is_none_or(|d| d > MAX_SYSTEM_DIM) {
                return err(p("order"), format!("order {order} gives more than {MAX_SYSTEM_DIM} features"));
            }
            AnyBasis::Fourier(FourierBasis::new(lo, hi, *order).map_err(perr)?)
        }
    };
    Ok(basis)
}

fn box_dims(prefix: &str, lo: &[f64], hi: &[f64], n: usize) -> CResult<()> {
    for (name, v) in [("lo", lo), ("hi", hi)] {
        if v.len() != n {
            return err(format!("{prefix}{name}"), format!("must have length n = {n}, found {}", v.len()));
        }
        finite_vec(&format!("{prefix}{name}"), v)?;
    }
    Ok(())
}

fn schedule(path: &str, s: &ScheduleConfig) -> CResult<Schedule> {
    Ok(match *s {
        ScheduleConfig::Constant { value } => Schedule::Constant(positive(&format!("{path}.value"), value)?),
        ScheduleConfig::Decaying { initial, tau, power, floor } => {
            positive(&format!("{path}.initial"), initial)?;
            positive(&format!("{path}.tau"), tau)?;
            positive(&format!("{path}.power"), power)?;
            finite(&format!("{path}.floor"), floor)?;
            if !(0.0..=initial).contains(&floor) {
                return err(
                    format!("{path}.floor"),
                    format!("must lie in [0, initial = {}], got {}", num(initial), num(floor)),
                );
            }
            Schedule::Decaying { initial, tau, power, floor }
        }
    })
}

fn need_gaussian(policy: &PolicyPlan, algo: &str) -> CResult<()> {
    match policy {
        PolicyPlan::Gaussian { .. } => Ok(()),
        _ => err("policy.kind", format!("{algo} needs a linear_gaussian policy")),
    }
}

fn need_tabular(policy: &PolicyPlan, env: &AnyEnv, algo: &str) -> CResult<()> {
    if env.mdp().is_none() {
        return err("environment.kind", format!("{algo} needs a discrete environment"));
    }
    match policy {
        PolicyPlan::Gaussian { .. } => err("policy.kind", format!("{algo} needs a tabular policy")),
        // the tabular learners read θ as the table θ[s·|A| + a]
        PolicyPlan::GibbsLinear(_) => err(
            "policy.kind",
            format!("{algo} needs a table policy (gibbs_tabular or epsilon_soft), not gibbs_linear"),
        ),
        _ => Ok(()),
    }
}

/// The step rule of a NAC-family config: `alpha` (the paper's fixed step) or `step`, not
/// both; neither is the library's default. The rule is checked by the library
/// ([`StepRule::validate`]) and its error located at the field that was given.
fn plan_step(alpha: Option<f64>, step: Option<StepRule>, default: StepRule) -> CResult<StepRule> {
    let (rule, path) = match (alpha, step) {
        (Some(_), Some(_)) => return err("algorithm.step", "give `alpha` or `step`, not both"),
        (Some(alpha), None) => (StepRule::Fixed { alpha }, "algorithm.alpha".to_string()),
        (None, Some(s)) => {
            let field = match s {
                StepRule::Fixed { .. } => "alpha",
                StepRule::KlBounded { .. } => "epsilon",
            };
            (s, format!("algorithm.step.{field}"))
        }
        (None, None) => (default, "algorithm".to_string()),
    };
    rule.validate().map_err(|e| ConfigError { path, message: e.to_string(), span: None })?;
    Ok(rule)
}

/// Maps the TOML onto the library's parameter types. The numbers are checked by the library
/// when [`crate::trial::dry_run`] builds the learner (errors located by [`algo_error`]); only
/// what the library cannot know is checked here: which policies and environments an
/// algorithm needs, and this tool's memory caps.
fn plan_algo(c: &AlgoConfig, env: &AnyEnv, policy: &PolicyPlan) -> CResult<AlgoPlan> {
    let p = |f: &str| format!("algorithm.{f}");
    Ok(match c {
        AlgoConfig::Nac {
            alpha,
            step,
            beta,
            lambda,
            solver,
            convergence,
            rebuild_every,
            max_state_norm,
            max_condition,
            advantage_residuals,
        } => {
            let np = policy.num_params();
            if let ConvergenceTest::Window { h, .. } = *convergence
                && h.checked_add(1).and_then(|l| l.checked_mul(np)).is_none_or(|t| t > MAX_BUFFER)
            {
                return err(p("convergence.h"), format!("(h + 1)·dim θ must be at most {MAX_BUFFER}"));
            }
            AlgoPlan::Nac(NacParams {
                step: plan_step(*alpha, *step, NacParams::default().step)?,
                beta: *beta,
                lambda: *lambda,
                solver: *solver,
                convergence: *convergence,
                rebuild_every: *rebuild_every,
                max_state_norm: *max_state_norm,
                max_condition: max_condition.unwrap_or(f64::INFINITY),
                advantage_residuals: *advantage_residuals,
            })
        }
        AlgoConfig::TrueGradient { direction, alpha, normalized, gradient_tol, sigma_stop } => {
            if env.lqr().is_none() {
                return err("environment.kind", "true_gradient needs an LQR oracle (lqr or cartpole_linear)");
            }
            need_gaussian(policy, "true_gradient")?;
            AlgoPlan::TrueGradient(ExactAscentParams {
                kind: match direction {
                    Direction::Vanilla => AscentKind::Vanilla,
                    Direction::Natural => AscentKind::Natural,
                },
                alpha: *alpha,
                normalized: *normalized,
                gradient_tol: *gradient_tol,
                sigma_stop: *sigma_stop,
            })
        }
        AlgoConfig::PolicyGradient {
            estimator,
            baseline,
            horizon,
            alpha,
            normalized,
            rollouts_per_update,
        } => AlgoPlan::PolicyGradient(PolicyGradientParams {
            estimator: PolicyGradientEstimatorConfig {
                estimator: match estimator {
                    EstimatorKind::Reinforce => Estimator::Reinforce,
                    EstimatorKind::Gpomdp => Estimator::Gpomdp,
                },
                baseline: match baseline {
                    BaselineKind::None => Baseline::None,
                    BaselineKind::VarianceOptimal => Baseline::VarianceOptimal,
                },
                horizon: plan_horizon(horizon, policy)?,
            },
            alpha: *alpha,
            normalized: *normalized,
            rollouts_per_update: *rollouts_per_update,
        }),
        AlgoConfig::EpisodicNac { horizon, baseline, alpha, step, rollouts_per_update } => {
            AlgoPlan::EpisodicNac(EpisodicNacParams {
                critic: EpisodicNacCriticConfig {
                    horizon: plan_horizon(horizon, policy)?,
                    baseline: *baseline,
                },
                step: plan_step(*alpha, *step, EpisodicNacParams::default().step)?,
                rollouts_per_update: *rollouts_per_update,
            })
        }
        AlgoConfig::Sarsa {
            step,
            temperature,
            restart_probability,
            divergence_threshold,
            greedy_stable_steps,
        } => {
            need_tabular(policy, env, "sarsa")?;
            let PolicyPlan::Soft { epsilon, .. } = policy else {
                return err("policy.kind", "sarsa needs an epsilon_soft policy (its Q-table is the policy)");
            };
            let temperature = match temperature {
                None => Schedule::Constant(*epsilon),
                Some(t) => {
                    let t = schedule(&p("temperature"), t)?;
                    if let Schedule::Decaying { floor, .. } = t
                        && floor <= 0.0
                    {
                        return err(p("temperature.floor"), "must be > 0 (a temperature may not reach 0)");
                    }
                    if t.value(0) != *epsilon {
                        return err(
                            p("temperature"),
                            format!("starts at {}, but policy.epsilon = {epsilon}", t.value(0)),
                        );
                    }
                    t
                }
            };
            AlgoPlan::Sarsa(SarsaParams {
                step: schedule(&p("step"), step)?,
                temperature,
                restart_probability: *restart_probability,
                divergence_threshold: *divergence_threshold,
                greedy_stable_steps: *greedy_stable_steps,
            })
        }
        AlgoConfig::ActorCritic {
            actor_step,
            critic_step,
            restart_probability,
            divergence_threshold,
            greedy_stable_steps,
        } => {
            need_tabular(policy, env, "actor_critic")?;
            AlgoPlan::ActorCritic(ActorCriticParams {
                actor_step: schedule(&p("actor_step"), actor_step)?,
                critic_step: schedule(&p("critic_step"), critic_step)?,
                restart_probability: *restart_probability,
                divergence_threshold: *divergence_threshold,
                greedy_stable_steps: *greedy_stable_steps,
            })
        }
        AlgoConfig::TabularNatural { alpha, step, solve } => {
            need_tabular(policy, env, "tabular_natural")?;
            if policy.num_params() > MAX_SYSTEM_DIM {
                return err(
                    "environment",
                    format!("|S|·|A| must be at most {MAX_SYSTEM_DIM} for tabular_natural"),
                );
            }
            let solve = match *solve {
                TabularSolveConfig::ReferenceAction { action } => TabularSolve::ReferenceAction(action),
                TabularSolveConfig::MostProbable {} => TabularSolve::MostProbableReference,
                TabularSolveConfig::MinNorm { rcond } => TabularSolve::MinimumNorm { rcond },
            };
            AlgoPlan::TabularNatural(TabularNaturalParams {
                step: plan_step(*alpha, *step, TabularNaturalParams::default().step)?,
                solve,
            })
        }
        AlgoConfig::Bradtke {
            sigma_explore,
            samples_per_iteration,
            gain_tolerance,
            rollout_length,
            divergence_threshold,
            feature_scales,
            max_condition,
            target_action,
            critic,
        } => {
            need_gaussian(policy, "bradtke")?;
            AlgoPlan::Bradtke(BradtkeParams {
                sigma_explore: *sigma_explore,
                samples_per_iteration: *samples_per_iteration,
                gain_tolerance: *gain_tolerance,
                rollout_length: *rollout_length,
                divergence_threshold: *divergence_threshold,
                feature_scales: feature_scales.clone(),
                max_condition: *max_condition,
                target_action: match target_action {
                    TargetKind::CurrentGain => TargetAction::CurrentGain,
                    TargetKind::Sampled => TargetAction::Sampled,
                },
                critic: match *critic {
                    QCriticConfig::Exact {} => QCritic::Exact,
                    QCriticConfig::Recursive { delta } => QCritic::Recursive { delta },
                },
            })
        }
    })
}

fn plan_horizon(h: &HorizonConfig, policy: &PolicyPlan) -> CResult<Horizon> {
    let (horizon, path) = match *h {
        HorizonConfig::Geometric { max_steps } => {
            (Horizon::Geometric { max_steps }, "algorithm.horizon.max_steps")
        }
        HorizonConfig::Fixed { steps } => (Horizon::Fixed(steps), "algorithm.horizon.steps"),
    };
    let len = horizon.max_len();
    if len == 0 {
        return err(path, "a rollout must have at least 1 step");
    }
    if len.checked_mul(policy.num_params()).is_none_or(|t| t > MAX_BUFFER) {
        return err(path, format!("horizon·dim θ must be at most {MAX_BUFFER}"));
    }
    Ok(horizon)
}

fn plan_limits(b: &BudgetConfig, algo: &AlgoConfig) -> CResult<Limits> {
    let kind = algo.kind();
    let need_steps =
        matches!(algo, AlgoConfig::Nac { .. } | AlgoConfig::ActorCritic { .. } | AlgoConfig::Sarsa { .. });
    let need_updates = !need_steps;
    if need_steps && b.max_steps.is_none() {
        return err("budget", format!("missing field `max_steps` (required by {kind})"));
    }
    if need_updates && b.max_updates.is_none() {
        return err("budget", format!("missing field `max_updates` (required by {kind})"));
    }
    if b.max_steps == Some(0) {
        return err("budget.max_steps", "must be at least 1");
    }
    if b.max_updates == Some(0) {
        return err("budget.max_updates", "must be at least 1");
    }
    if !(b.min_step_norm.is_finite() && b.min_step_norm >= 0.0) {
        return err("budget.min_step_norm", format!("must be finite and >= 0, got {}", b.min_step_norm));
    }
    if b.min_step_norm > 0.0 && matches!(algo, AlgoConfig::ActorCritic { .. } | AlgoConfig::Sarsa { .. }) {
        return err("budget.min_step_norm", format!("not used by {kind} (one transition is no step norm)"));
    }
    let max_steps = b.max_steps.unwrap_or(usize::MAX);
    let record_every = match b.record_every {
        Some(0) => return err("budget.record_every", "must be at least 1"),
        Some(r) => r,
        None if matches!(algo, AlgoConfig::ActorCritic { .. } | AlgoConfig::Sarsa { .. }) => {
            (max_steps / 200).max(1)
        }
        None => 1,
    };
    Ok(Limits {
        max_steps,
        max_updates: b.max_updates.unwrap_or(usize::MAX),
        min_step_norm: b.min_step_norm,
        record_every,
    })
}

/// Maps a library error of the algorithm's construction to a config path.
pub fn algo_error(e: &AlgoError, algo: &AlgoConfig) -> ConfigError {
    let path = match e {
        AlgoError::InvalidHyperparameter { name, .. } => match (*name, algo) {
            ("delta" | "ridge" | "rcond", AlgoConfig::Nac { .. }) => format!("algorithm.solver.{name}"),
            ("delta", AlgoConfig::Bradtke { .. }) => "algorithm.critic.delta".into(),
            ("epsilon" | "h" | "n" | "min_samples", AlgoConfig::Nac { .. }) => {
                format!("algorithm.convergence.{name}")
            }
            ("max_updates" | "max_iterations", _) => "budget.max_updates".into(),
            ("gamma" | "critic.gamma", _) => "environment.gamma".into(),
            (n, _) if n.chars().all(|c| c.is_ascii_lowercase() || c == '_') => format!("algorithm.{n}"),
            _ => "algorithm".into(),
        },
        AlgoError::Policy(pe) => policy_error(pe.clone()).path,
        AlgoError::DimensionMismatch { .. } => "policy".into(),
        _ => "algorithm".into(),
    };
    ConfigError { path, message: e.to_string(), span: None }
}

#[cfg(test)]
mod tests;
