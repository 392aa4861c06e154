//! The paper's learners — episodic NAC (NC-2008 Table 2) and NAC with LSTD-Q(λ) (Table 1) —
//! on the batch learner's policies ([`BatchGaussian`]: linear or random Fourier features of
//! the normalized observation), on an environment that lives in Python.
//!
//! The environment is [`learn`](crate::learn)'s [`CallbackEnv`]: these learners are online
//! (each action depends on the state just reached, NAC's critic absorbs every transition), so
//! Python and Rust cross once per environment step, as for the hand-made-feature path — not
//! once per vector step like the batch learner. The adapter hands over the raw observation;
//! the policy normalizes it ([`BatchGaussian`] as a [`Policy`](nac_policy::Policy)).
//!
//! The normalization is frozen for the whole run: before learning, the initial policy
//! (`W = 0`) is rolled out for `normalizer_steps` steps and their observations set the
//! statistics and, for random features, the bandwidth
//! ([`initialize_normalization`]); those steps count in the budget but are not learned from.
//! With `normalizer_steps = 0` the normalization stays the identity. NAC's critic uses the
//! quadratic monomials of the same normalized observation ([`NormalizedQuadraticBasis`]).

use crate::batch::{PyPolicy, learn_error};
use crate::convert::to_py1;
use crate::errors::{ConfigError, IntoPy};
use crate::learn::{CallbackEnv, Record, check_env, drive, step_rule};
use nac_algo::natural_gradient::batch::iteration_rng;
use nac_algo::natural_gradient::initial_normalization::initialize_normalization;
use nac_algo::prelude::*;
use nac_policy::batch::{BatchGaussian, NormalizedQuadraticBasis};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rand_pcg::Pcg64;

/// One row per update of a run on a [`BatchGaussian`]; steps count the initial batch.
struct BatchCurve {
    before: usize,
    updates: Vec<usize>,
    steps: Vec<usize>,
    estimated_j: Vec<f64>,
    step_norm: Vec<f64>,
    entropy: Vec<f64>,
    log_std: Vec<f64>,
}

impl Record<BatchGaussian> for BatchCurve {
    fn steps_before(&self) -> usize {
        self.before
    }

    fn push(&mut self, progress: Progress, report: &impl UpdateReport, policy: &BatchGaussian) {
        self.updates.push(progress.updates);
        self.steps.push(self.before + progress.steps);
        self.estimated_j.push(report.estimated_j().unwrap_or(f64::NAN));
        self.step_norm.push(report.step_norm().unwrap_or(f64::NAN));
        self.entropy.push(policy.entropy());
        self.log_std.extend_from_slice(policy.log_std());
    }

    fn info<'py>(&self, py: Python<'py>, policy: &BatchGaussian, info: &Bound<'py, PyDict>) -> PyResult<()> {
        info.set_item("entropy", policy.entropy())?;
        info.set_item("log_std", to_py1(py, policy.log_std()))?;
        info.set_item("policy", PyPolicy { inner: policy.clone() })
    }

    fn finish<'py>(self, py: Python<'py>, policy: &BatchGaussian, d: &Bound<'py, PyDict>) -> PyResult<()> {
        let rows = self.updates.len();
        d.set_item("normalizer_steps", self.before)?;
        d.set_item("updates", self.updates)?;
        d.set_item("steps", self.steps)?;
        d.set_item("estimated_j", to_py1(py, &self.estimated_j))?;
        d.set_item("step_norm", to_py1(py, &self.step_norm))?;
        d.set_item("entropy", to_py1(py, &self.entropy))?;
        let m = policy.action_dim();
        d.set_item("log_std", PyArray1::from_slice(py, &self.log_std).reshape([rows, m])?)?;
        d.set_item("policy", PyPolicy { inner: policy.clone() })
    }
}

/// Trains `learner` (`"episodic_nac"` or `"nac"`) on a [`BatchGaussian`] over the raw
/// observations the adapter returns (module docs).
///
/// `policy`: `"linear"` or `"rff"` (`features` random Fourier features drawn from `seed`, the
/// batch learner's stream, so the same seed gives the same features); initial `W = 0` and
/// `log σ = log_std`. `normalizer_steps` steps of the initial policy set the frozen
/// normalization (0: the identity); `max_steps` includes them. The step: `step="kl"`
/// (`epsilon`, default 0.01) or `"fixed"` with `alpha`. Episodic NAC: rollouts of `horizon`
/// steps (`None`: geometric with the discount), `rollouts_per_update` (`None`: the learner's
/// default `10(dim θ + 2)`), the baseline unless `baseline=False`. NAC: trace `lam`.
#[pyfunction]
#[pyo3(signature = (
    adapter, obs_dim, action_dim, gamma, learner, seed, *, policy = "linear", features = 300,
    log_std, normalizer_steps = 1000, max_updates = None, max_steps = None, step = "kl",
    alpha = None, epsilon = None, horizon = None, rollouts_per_update = None, baseline = true,
    lam = 0.0, callback = None,
))]
#[allow(clippy::too_many_arguments)]
pub fn train_batch_policy<'py>(
    py: Python<'py>,
    adapter: Bound<'py, PyAny>,
    obs_dim: usize,
    action_dim: usize,
    gamma: f64,
    learner: &str,
    seed: u64,
    policy: &str,
    features: usize,
    log_std: PyReadonlyArray1<'py, f64>,
    normalizer_steps: usize,
    max_updates: Option<usize>,
    max_steps: Option<usize>,
    step: &str,
    alpha: Option<f64>,
    epsilon: Option<f64>,
    horizon: Option<usize>,
    rollouts_per_update: Option<usize>,
    baseline: bool,
    lam: f64,
    callback: Option<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    check_env(obs_dim, action_dim, gamma)?;
    if !matches!(learner, "episodic_nac" | "nac") {
        return Err(ConfigError::new_err(format!(
            "learner: {learner:?} does not run on policy=; the paper's learners on the batch policies \
             are 'episodic_nac' and 'nac' (the default learner is the batch natural gradient)"
        )));
    }
    let max_steps = match (max_updates, max_steps) {
        (None, None) => return Err(ConfigError::new_err("max_updates, max_steps: give at least one budget")),
        (_, Some(s)) if s <= normalizer_steps => {
            return Err(ConfigError::new_err(format!(
                "max_steps: {s} leaves nothing to learn from after the {normalizer_steps} normalizer_steps"
            )));
        }
        (_, s) => s.map_or(usize::MAX, |s| s - normalizer_steps),
    };
    let budget = Budget { max_updates: max_updates.unwrap_or(usize::MAX), max_steps, min_step_norm: 0.0 };
    let step = step_rule(step, alpha, epsilon)?;
    let ls: Vec<f64> = log_std.as_array().iter().copied().collect();
    let mut pi = match policy {
        "linear" => BatchGaussian::linear(obs_dim, action_dim, &ls),
        "rff" => {
            BatchGaussian::fourier(obs_dim, action_dim, features, &ls, &mut iteration_rng(seed, u64::MAX))
        }
        other => return Err(ConfigError::new_err(format!("policy: {other:?} is not 'linear' or 'rff'"))),
    }
    .py_err("policy")?;
    let env = CallbackEnv::new(adapter, obs_dim, action_dim, gamma);
    if normalizer_steps > 0 {
        let done =
            initialize_normalization(&env, &mut pi, normalizer_steps, &mut Pcg64::new(u128::from(seed), 1));
        if let Some(e) = env.take_error() {
            return Err(e);
        }
        done.map_err(learn_error)?;
    }
    let curve = BatchCurve {
        before: normalizer_steps,
        updates: Vec::new(),
        steps: Vec::new(),
        estimated_j: Vec::new(),
        step_norm: Vec::new(),
        entropy: Vec::new(),
        log_std: Vec::new(),
    };
    let cb = callback.as_ref();
    if learner == "nac" {
        let basis = NormalizedQuadraticBasis::new(pi.normalizer().clone()).py_err("basis")?;
        let params = NacParams { step, lambda: lam, ..NacParams::default() };
        let l = Nac::new(params, &env, pi, basis).py_err("nac")?;
        drive(py, l, &env, seed, budget, cb, curve)
    } else {
        let params = EpisodicNacParams {
            critic: EpisodicNacCriticConfig {
                horizon: match horizon {
                    Some(h) => Horizon::Fixed(h),
                    None => Horizon::Geometric { max_steps: 10_000 },
                },
                baseline,
            },
            step,
            rollouts_per_update,
        };
        let l = EpisodicNac::new(params, &env, pi).py_err("episodic_nac")?;
        drive(py, l, &env, seed, budget, cb, curve)
    }
}

/// Registers [`train_batch_policy`].
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(train_batch_policy, m)?)?;
    Ok(())
}
