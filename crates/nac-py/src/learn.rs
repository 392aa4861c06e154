//! The library's learners on an environment that lives in Python.
//!
//! [`CallbackEnv`] implements the workspace's [`Environment`] by calling an adapter object's
//! `reset(seed) -> ndarray` and `step(u) -> (ndarray, reward, terminated, truncated)` (the
//! Python package builds it around any Gymnasium environment with `Box` spaces, applying
//! the policy's features). The learner itself is the library's: [`Nac`], [`EpisodicNac`] or
//! [`PolicyGradientAscent`] (REINFORCE/GPOMDP) over a [`LinearGaussian`] policy, driven by
//! the library's [`Executor`].
//!
//! The environment trait returns no `Result`; an exception raised by the adapter is kept,
//! the step reports a NaN reward (which every learner refuses with a typed error at once),
//! and [`train`] re-raises the original exception.

use crate::convert::{finite, matrix, to_py1, to_py2};
use crate::errors::{ConfigError, IntoPy, NacError};
use nac_algo::PolicyGradientEstimatorConfig;
use nac_algo::prelude::*;
use nac_env::{Environment, Step};
use nac_linalg::Matrix;
use nac_policy::{LinearGaussian, Policy, QuadraticBasis, SigmaParam};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rand::{Rng, RngExt};
use rand_pcg::Pcg64;
use std::cell::RefCell;

/// An environment stepped through a Python adapter (module docs).
pub struct CallbackEnv<'py> {
    adapter: Bound<'py, PyAny>,
    n: usize,
    m: usize,
    gamma: f64,
    error: RefCell<Option<PyErr>>,
}

impl<'py> CallbackEnv<'py> {
    /// The environment behind `adapter`: `n`-dimensional states, `m` actions, discount
    /// `gamma` (checked by the caller).
    pub(crate) fn new(adapter: Bound<'py, PyAny>, n: usize, m: usize, gamma: f64) -> Self {
        Self { adapter, n, m, gamma, error: RefCell::new(None) }
    }

    /// The first exception the adapter raised, if any (taken: the next call sees `None`).
    pub(crate) fn take_error(&self) -> Option<PyErr> {
        self.error.borrow_mut().take()
    }

    fn fail(&self, e: PyErr) {
        let mut slot = self.error.borrow_mut();
        if slot.is_none() {
            *slot = Some(e);
        }
    }

    fn read_state(&self, obs: &Bound<'py, PyAny>, what: &str, x: &mut [f64]) -> PyResult<()> {
        let arr: PyReadonlyArray1<'_, f64> = obs
            .extract()
            .map_err(|_| NacError::new_err(format!("{what}: the adapter must return a 1-D float64 array")))?;
        let v = arr.as_array();
        if v.len() != self.n {
            return Err(NacError::new_err(format!(
                "{what}: the adapter returned {} features, expected obs_dim = {}",
                v.len(),
                self.n
            )));
        }
        for (d, s) in x.iter_mut().zip(v.iter()) {
            *d = *s;
        }
        Ok(())
    }

    fn try_reset(&self, seed: u64, x: &mut [f64]) -> PyResult<()> {
        let obs = self.adapter.call_method1("reset", (seed,))?;
        self.read_state(&obs, "reset", x)
    }

    fn try_step(&self, u: &[f64], x_next: &mut [f64]) -> PyResult<Step> {
        let py = self.adapter.py();
        let out = self.adapter.call_method1("step", (PyArray1::from_slice(py, u),))?;
        let (obs, reward, terminated, truncated): (Bound<'py, PyAny>, f64, bool, bool) =
            out.extract().map_err(|_| {
                NacError::new_err("step: the adapter must return (obs, reward, terminated, truncated)")
            })?;
        self.read_state(&obs, "step", x_next)?;
        Ok(Step { reward, terminated, truncated })
    }
}

impl Environment for CallbackEnv<'_> {
    fn state_dim(&self) -> usize {
        self.n
    }
    fn action_dim(&self) -> usize {
        self.m
    }
    fn discount(&self) -> f64 {
        self.gamma
    }
    /// Resets the Python environment with a seed drawn from `rng`, so the whole run is
    /// determined by the seed given to [`train`].
    fn reset<R: Rng + ?Sized>(&self, rng: &mut R, x: &mut [f64]) {
        let seed = rng.random::<u32>() as u64;
        if let Err(e) = self.try_reset(seed, x) {
            self.fail(e);
            x.iter_mut().for_each(|v| *v = f64::NAN);
        }
    }
    fn step<R: Rng + ?Sized>(&self, _x: &[f64], u: &[f64], _rng: &mut R, x_next: &mut [f64]) -> Step {
        match self.try_step(u, x_next) {
            Ok(st) => st,
            Err(e) => {
                self.fail(e);
                x_next.iter_mut().for_each(|v| *v = f64::NAN);
                Step { reward: f64::NAN, terminated: true, truncated: false }
            }
        }
    }
}

/// What the Python side asks for (checked here, so every learner sees valid settings).
struct Settings {
    step: StepRule,
    alpha: Option<f64>,
    horizon: Horizon,
    rollouts_per_update: Option<usize>,
    baseline: bool,
    normalized: bool,
    basis_scale: f64,
}

/// The environment's dimensions (at least 1) and discount (in `[0, 1)`), as both callback
/// paths (hand-made features and the batch policies) take them from Python.
pub(crate) fn check_env(obs_dim: usize, action_dim: usize, gamma: f64) -> PyResult<()> {
    if obs_dim == 0 || action_dim == 0 {
        return Err(NacError::new_err(format!(
            "obs_dim, action_dim: must be at least 1 (got {obs_dim}, {action_dim})"
        )));
    }
    if !(gamma.is_finite() && (0.0..1.0).contains(&gamma)) {
        return Err(NacError::new_err(format!("gamma: {gamma} is not in [0, 1)")));
    }
    Ok(())
}

pub(crate) fn step_rule(step: &str, alpha: Option<f64>, epsilon: Option<f64>) -> PyResult<StepRule> {
    match step {
        "kl" => Ok(StepRule::KlBounded { epsilon: epsilon.unwrap_or(0.01) }),
        "fixed" => match alpha {
            Some(alpha) => Ok(StepRule::Fixed { alpha }),
            None => Err(ConfigError::new_err("alpha: the fixed step rule needs alpha")),
        },
        other => Err(ConfigError::new_err(format!("step: {other:?} is not 'kl' or 'fixed'"))),
    }
}

/// One row per update: what the executor's observer saw.
#[derive(Default)]
struct Curve {
    updates: Vec<usize>,
    steps: Vec<usize>,
    estimated_j: Vec<f64>,
    step_norm: Vec<f64>,
    gains: Vec<f64>,
    sigmas: Vec<f64>,
}

/// What [`drive`] records of a run, per policy type: one row per update, the policy's part
/// of the callback's `info`, and the result's arrays and final policy.
pub(crate) trait Record<P> {
    /// Environment steps taken before the learner's (counted in `steps` and `total_steps`).
    fn steps_before(&self) -> usize {
        0
    }
    /// Records the update just made.
    fn push(&mut self, progress: Progress, report: &impl UpdateReport, policy: &P);
    /// Adds the policy's entries to the callback's `info`.
    fn info<'py>(&self, py: Python<'py>, policy: &P, info: &Bound<'py, PyDict>) -> PyResult<()>;
    /// Adds the recorded rows and the final policy to the result.
    fn finish<'py>(self, py: Python<'py>, policy: &P, d: &Bound<'py, PyDict>) -> PyResult<()>;
}

impl Record<LinearGaussian> for Curve {
    fn push(&mut self, progress: Progress, report: &impl UpdateReport, policy: &LinearGaussian) {
        self.updates.push(progress.updates);
        self.steps.push(progress.steps);
        self.estimated_j.push(report.estimated_j().unwrap_or(f64::NAN));
        self.step_norm.push(report.step_norm().unwrap_or(f64::NAN));
        self.gains.extend_from_slice(policy.gain());
        for i in 0..policy.action_dim() {
            self.sigmas.push(policy.sigma(i));
        }
    }

    fn info<'py>(&self, py: Python<'py>, policy: &LinearGaussian, info: &Bound<'py, PyDict>) -> PyResult<()> {
        let (gain, sigma) = policy_arrays(py, policy)?;
        info.set_item("gain", gain)?;
        info.set_item("sigma", sigma)
    }

    fn finish<'py>(self, py: Python<'py>, policy: &LinearGaussian, d: &Bound<'py, PyDict>) -> PyResult<()> {
        let (n, m) = (policy.state_dim(), policy.action_dim());
        d.set_item("updates", self.updates)?;
        d.set_item("steps", self.steps)?;
        d.set_item("estimated_j", to_py1(py, &self.estimated_j))?;
        d.set_item("step_norm", to_py1(py, &self.step_norm))?;
        let rows = self.estimated_j.len();
        d.set_item("gains", PyArray1::from_slice(py, &self.gains).reshape([rows, m, n])?)?;
        d.set_item("sigmas", PyArray1::from_slice(py, &self.sigmas).reshape([rows, m])?)?;
        let (gain, sigma) = policy_arrays(py, policy)?;
        d.set_item("gain", gain)?;
        d.set_item("sigma", sigma)
    }
}

/// A policy's gain `K` (`m × n`) and σ, as numpy arrays.
type PolicyArrays<'py> = (Bound<'py, numpy::PyArray2<f64>>, Bound<'py, PyArray1<f64>>);

/// The policy's gain and σ as numpy arrays.
fn policy_arrays<'py>(py: Python<'py>, policy: &LinearGaussian) -> PyResult<PolicyArrays<'py>> {
    let (n, m) = (policy.state_dim(), policy.action_dim());
    let k = Matrix::from_row_major(m, n, policy.gain().to_vec()).py_err("policy gain")?;
    let s: Vec<f64> = (0..m).map(|i| policy.sigma(i)).collect();
    Ok((to_py2(py, &k)?, to_py1(py, &s)))
}

/// Runs `learner` on `env` under the executor (the learner's generator seeded by `seed`),
/// recording every update in `curve`, checking for Ctrl-C and calling `callback(info)`
/// after each; re-raises the adapter's or the callback's exception; returns the result dict.
pub(crate) fn drive<'py, L, C>(
    py: Python<'py>,
    mut learner: L,
    env: &CallbackEnv<'py>,
    seed: u64,
    budget: Budget,
    callback: Option<&Bound<'py, PyAny>>,
    curve: C,
) -> PyResult<Bound<'py, PyDict>>
where
    L: Learner<CallbackEnv<'py>>,
    C: Record<L::Policy>,
{
    let before = curve.steps_before();
    let curve = RefCell::new(curve);
    let stopped_by_callback: RefCell<Option<PyErr>> = RefCell::new(None);
    let mut rng = Pcg64::new(u128::from(seed), 0);
    let summary = Executor::new(budget)
        .observe_every(1, |l: &L, u: &L::Update| {
            let policy = l.policy();
            curve.borrow_mut().push(l.progress(), u, policy);
            // Ctrl-C: the GIL is held and the adapter is Python, so the interpreter raises a
            // pending KeyboardInterrupt inside the adapter's next `step` (which ends the run
            // with it, see `CallbackEnv::fail`); this check after every update is a second line
            // for an update that calls no Python. test_interrupt.py measures the first: with
            // this check removed it still passes (measured), with the adapter it cannot fail
            if let Err(e) = py.check_signals() {
                *stopped_by_callback.borrow_mut() = Some(e);
                return false;
            }
            let Some(cb) = callback else { return true };
            let info = PyDict::new(py);
            let fill = || -> PyResult<bool> {
                let p = l.progress();
                info.set_item("update", p.updates)?;
                info.set_item("steps", before + p.steps)?;
                info.set_item("estimated_j", u.estimated_j())?;
                info.set_item("step_norm", u.step_norm())?;
                curve.borrow().info(py, policy, &info)?;
                let ret = cb.call1((info.clone(),))?;
                Ok(ret.is_none() || ret.is_truthy()?)
            };
            match fill() {
                Ok(go_on) => go_on,
                Err(e) => {
                    *stopped_by_callback.borrow_mut() = Some(e);
                    false
                }
            }
        })
        .run(&mut learner, env, &mut rng);
    if let Some(e) = env.take_error() {
        return Err(e);
    }
    if let Some(e) = stopped_by_callback.borrow_mut().take() {
        return Err(e);
    }
    if let Termination::Error(e) = summary.reason {
        return Err(crate::errors::algo_error(e, "train"));
    }
    let d = PyDict::new(py);
    d.set_item("termination", summary.reason.name())?;
    d.set_item("detail", summary.reason.detail())?;
    d.set_item("total_steps", before + summary.steps)?;
    d.set_item("total_updates", summary.updates)?;
    d.set_item("final_policy_stable", summary.final_policy_stable)?;
    curve.into_inner().finish(py, learner.policy(), &d)?;
    Ok(d)
}

/// Trains a learner of the library on the environment behind `adapter` (module docs).
///
/// `learner`: `"nac"` (Table 1, LSTD-Q over a quadratic value basis of the features),
/// `"episodic_nac"` (NC-2008 Table 2), `"reinforce"` or `"gpomdp"` (with the
/// variance-optimal baseline unless `baseline=False`). The policy is `u ~ N(Kφ, diag σ²)`
/// on the adapter's features `φ` (dimension `obs_dim`), starting at `gain` (default 0) and
/// `sigma` (default 1), σ parametrized by its log. The step: `step="kl"` (the KL-bounded
/// rule, `epsilon` default 0.01) or `step="fixed"` with `alpha`; REINFORCE/GPOMDP always use
/// `alpha` (default 0.01) on the (by default normalized) gradient. `horizon`: rollout length
/// of the batch learners (`None`: geometric with the discount). Ends after `max_updates`
/// updates or `max_steps` steps (at least one must be given), or when `callback(info)`
/// returns `False`.
#[pyfunction]
#[pyo3(signature = (
    adapter, obs_dim, action_dim, gamma, learner, seed, *,
    max_updates = None, max_steps = None, gain = None, sigma = None,
    step = "kl", alpha = None, epsilon = None, horizon = None, rollouts_per_update = None,
    baseline = true, normalized = true, basis_scale = 1.0, callback = None,
))]
#[allow(clippy::too_many_arguments)]
pub fn train<'py>(
    py: Python<'py>,
    adapter: Bound<'py, PyAny>,
    obs_dim: usize,
    action_dim: usize,
    gamma: f64,
    learner: &str,
    seed: u64,
    max_updates: Option<usize>,
    max_steps: Option<usize>,
    gain: Option<PyReadonlyArray2<'py, f64>>,
    sigma: Option<PyReadonlyArray1<'py, f64>>,
    step: &str,
    alpha: Option<f64>,
    epsilon: Option<f64>,
    horizon: Option<usize>,
    rollouts_per_update: Option<usize>,
    baseline: bool,
    normalized: bool,
    basis_scale: f64,
    callback: Option<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    check_env(obs_dim, action_dim, gamma)?;
    let budget = match (max_updates, max_steps) {
        (None, None) => return Err(ConfigError::new_err("max_updates, max_steps: give at least one budget")),
        (u, s) => Budget {
            max_updates: u.unwrap_or(usize::MAX),
            max_steps: s.unwrap_or(usize::MAX),
            min_step_norm: 0.0,
        },
    };
    let k0 = match gain {
        Some(g) => {
            let k = matrix("gain", &g)?;
            if (k.rows(), k.cols()) != (action_dim, obs_dim) {
                return Err(NacError::new_err(format!(
                    "gain: has shape ({}, {}), expected (action_dim, obs_dim) = ({action_dim}, {obs_dim})",
                    k.rows(),
                    k.cols()
                )));
            }
            k.into_vec()
        }
        None => vec![0.0; action_dim * obs_dim],
    };
    let s0 = match sigma {
        Some(s) => {
            let v: Vec<f64> = s.as_array().iter().copied().collect();
            finite("sigma", &v)?;
            v
        }
        None => vec![1.0; action_dim],
    };
    let policy = LinearGaussian::new(obs_dim, action_dim, &k0, &s0, SigmaParam::Log).py_err("policy")?;
    let settings = Settings {
        step: step_rule(step, alpha, epsilon)?,
        alpha,
        horizon: match horizon {
            Some(h) => Horizon::Fixed(h),
            None => Horizon::Geometric { max_steps: 10_000 },
        },
        rollouts_per_update,
        baseline,
        normalized,
        basis_scale,
    };
    let env = CallbackEnv::new(adapter, obs_dim, action_dim, gamma);
    let cb = callback.as_ref();
    match learner {
        "nac" => {
            let basis = QuadraticBasis::new(obs_dim, settings.basis_scale).py_err("basis_scale")?;
            let params = NacParams { step: settings.step, ..NacParams::default() };
            let l = Nac::new(params, &env, policy, basis).py_err("nac")?;
            drive(py, l, &env, seed, budget, cb, Curve::default())
        }
        "episodic_nac" => {
            let params = EpisodicNacParams {
                critic: EpisodicNacCriticConfig { horizon: settings.horizon, baseline: settings.baseline },
                step: settings.step,
                rollouts_per_update: settings.rollouts_per_update,
            };
            let l = EpisodicNac::new(params, &env, policy).py_err("episodic_nac")?;
            drive(py, l, &env, seed, budget, cb, Curve::default())
        }
        "reinforce" | "gpomdp" => {
            let defaults = PolicyGradientParams::default();
            let params = PolicyGradientParams {
                estimator: PolicyGradientEstimatorConfig {
                    estimator: if learner == "reinforce" { Estimator::Reinforce } else { Estimator::Gpomdp },
                    baseline: if settings.baseline { Baseline::VarianceOptimal } else { Baseline::None },
                    horizon: settings.horizon,
                },
                alpha: settings.alpha.unwrap_or(defaults.alpha),
                normalized: settings.normalized,
                rollouts_per_update: settings.rollouts_per_update.unwrap_or(defaults.rollouts_per_update),
            };
            let l = PolicyGradientAscent::new(params, &env, policy).py_err(learner)?;
            drive(py, l, &env, seed, budget, cb, Curve::default())
        }
        other => Err(ConfigError::new_err(format!(
            "learner: {other:?} is not one of 'nac', 'episodic_nac', 'reinforce', 'gpomdp'"
        ))),
    }
}

/// Registers [`train`].
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(train, m)?)?;
    Ok(())
}
