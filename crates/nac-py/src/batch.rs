//! The batch natural gradient from Python: the policy object (`nac.Policy`) and the learner
//! driven by a Gymnasium vector environment, one call per vector step and one per iteration.
//!
//! The loop itself is `python/nac/batch.py`: it resets the vector environment with the seed
//! `BatchLearner.begin_iteration` draws from the iteration's generator, calls
//! `BatchLearner.act` for the first actions and `BatchLearner.step` (the outcome of the
//! last actions and the next ones) on every vector step, and `BatchLearner.update` once
//! per iteration. Every random number of iteration `k` comes from
//! `iteration_rng(seed, k)`, so a checkpoint (the learner between iterations) resumes to the
//! bits of an uninterrupted run.

use crate::errors::{IntoPy, NonFiniteError, PolicyFileError, algo_error};
use nac_algo::natural_gradient::batch::{
    Backtracking, BatchNaturalGradient, BatchNgParams, BatchNgUpdate, FisherKind, MlpBaselineParams,
    NgSolver, iteration_rng,
};
use nac_algo::{AlgoError, StepRule};
use nac_policy::batch::{BatchGaussian, FeatureMap, FileError, MlpInit};
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyOSError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use rand::RngExt;
use rand_pcg::Pcg64;
use std::path::PathBuf;

fn file_error(e: FileError) -> PyErr {
    match e {
        FileError::Io { .. } => PyOSError::new_err(e.to_string()),
        _ => PolicyFileError::new_err(e.to_string()),
    }
}

/// A learner's error as its exception (a non-finite observation or reward: `NonFiniteError`).
pub(crate) fn learn_error(e: AlgoError) -> PyErr {
    match e {
        AlgoError::NonFiniteInput { .. } => NonFiniteError::new_err(e.to_string()),
        e => algo_error(e, "natural_gradient"),
    }
}

/// A trained policy: `a ~ N(W φ̃(ô), diag σ²)` with its observation normalization (`φ̃` the
/// normalized observation, random Fourier features of it, or the MLP's two tanh layers).
#[pyclass(module = "nac", name = "Policy", frozen)]
pub struct PyPolicy {
    pub(crate) inner: BatchGaussian,
}

#[pymethods]
impl PyPolicy {
    /// The deterministic action `μ(obs)` for one observation (shape `(n,)` → `(m,)`) or a
    /// batch (`(B, n)` → `(B, m)`).
    fn act<'py>(&self, py: Python<'py>, obs: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let (n, m) = (self.inner.obs_dim(), self.inner.action_dim());
        let mut scratch = vec![0.0; self.inner.feature_dim()];
        // lists, integer arrays and strided arrays as a float64 array
        let obs = &py.import("numpy")?.call_method1("asarray", (obs, "float64"))?;
        if let Ok(a) = obs.extract::<PyReadonlyArray1<'_, f64>>() {
            let v: Vec<f64> = a.as_array().iter().copied().collect();
            crate::convert::check_len("obs", v.len(), n, "obs_dim")?;
            let mut out = vec![0.0; m];
            self.inner.act(&v, &mut scratch, &mut out);
            return Ok(PyArray1::from_vec(py, out).into_any());
        }
        let a: PyReadonlyArray2<'_, f64> = obs.extract().map_err(|_| {
            crate::errors::NacError::new_err(
                "obs: expected a float64 array of shape (obs_dim,) or (batch, obs_dim)",
            )
        })?;
        let shape = a.shape();
        if shape[1] != n {
            return Err(crate::errors::NacError::new_err(format!(
                "obs: has shape ({}, {}), expected (batch, {n})",
                shape[0], shape[1]
            )));
        }
        let v: Vec<f64> = a.as_array().iter().copied().collect();
        let mut out = vec![0.0; shape[0] * m];
        self.inner.act_batch(&v, &mut scratch, &mut out);
        Ok(PyArray1::from_vec(py, out).reshape([shape[0], m])?.into_any())
    }

    /// Saves the policy (with its normalization) to `path`, atomically.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        self.inner.save(&path).map_err(file_error)
    }

    /// The policy file's bytes.
    fn to_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.inner.to_bytes())
    }

    /// A policy from a policy file's bytes.
    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyResult<Self> {
        Ok(Self { inner: BatchGaussian::from_bytes(data).map_err(file_error)? })
    }

    /// The observation dimension.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }

    /// The action dimension.
    #[getter]
    fn action_dim(&self) -> usize {
        self.inner.action_dim()
    }

    /// `"linear"`, `"rff"` or `"mlp"`.
    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.feature_map().name()
    }

    /// The MLP's layer sizes `(h₁, h₂)`; `None` for the linear and RFF policies.
    #[getter]
    fn hidden(&self) -> Option<(usize, usize)> {
        match self.inner.feature_map() {
            FeatureMap::Mlp(h) => Some((h.hidden()[0], h.hidden()[1])),
            _ => None,
        }
    }

    /// The parameters θ = [W row-major, log σ, the MLP's layers `W₁, b₁, W₂ᵀ, b₂` (none for
    /// the linear and RFF policies)].
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.params())
    }

    /// `log σ` per action dimension.
    #[getter]
    fn log_std<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.log_std())
    }

    /// The normalizer's running mean.
    #[getter]
    fn obs_mean<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.normalizer().mean())
    }

    /// The normalizer's running variance.
    #[getter]
    fn obs_var<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let z = self.inner.normalizer();
        let v: Vec<f64> = (0..z.dim()).map(|k| z.variance(k)).collect();
        PyArray1::from_vec(py, v)
    }

    /// The policy's entropy (nats).
    #[getter]
    fn entropy(&self) -> f64 {
        self.inner.entropy()
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }

    fn __repr__(&self) -> String {
        format!(
            "nac.Policy(kind={:?}, obs_dim={}, action_dim={}, num_params={})",
            self.inner.feature_map().name(),
            self.inner.obs_dim(),
            self.inner.action_dim(),
            self.inner.num_params()
        )
    }
}

/// Loads a policy saved by `Policy.save`.
#[pyfunction]
pub fn load_policy(path: PathBuf) -> PyResult<PyPolicy> {
    Ok(PyPolicy { inner: BatchGaussian::load(&path).map_err(file_error)? })
}

/// The learner behind `nac.train`'s default (module docs).
#[pyclass(module = "nac._native", unsendable)]
pub struct BatchLearner {
    learner: BatchNaturalGradient,
    seed: u64,
    rng: Pcg64,
    acts: Vec<f64>,
    obs: Vec<f64>,
    next: Vec<f64>,
    // a vector step's outcome, copied in (kept: no allocation per step)
    rew: Vec<f64>,
    term: Vec<bool>,
    trunc: Vec<bool>,
    valid: Vec<bool>,
}

fn read2(
    name: &str,
    a: &PyReadonlyArray2<'_, f64>,
    rows: usize,
    cols: usize,
    out: &mut Vec<f64>,
) -> PyResult<()> {
    let s = a.shape();
    if s[0] != rows || s[1] != cols {
        return Err(crate::errors::NacError::new_err(format!(
            "{name}: has shape ({}, {}), expected ({rows}, {cols})",
            s[0], s[1]
        )));
    }
    copy_into(a, out);
    Ok(())
}

/// `a`'s entries into `out` in row-major order (a contiguous array as one slice).
fn copy_into<T: Copy + numpy::Element, D: numpy::ndarray::Dimension>(
    a: &PyReadonlyArray<'_, T, D>,
    out: &mut Vec<T>,
) {
    out.clear();
    match a.as_slice() {
        Ok(contiguous) => out.extend_from_slice(contiguous),
        Err(_) => out.extend(a.as_array().iter().copied()),
    }
}

fn update_dict<'py>(py: Python<'py>, u: &BatchNgUpdate) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("iteration", u.iteration)?;
    d.set_item("step", u.steps)?;
    d.set_item("batch_steps", u.batch_steps)?;
    d.set_item("episodes", u.episodes)?;
    d.set_item("mean_return", u.mean_return)?;
    d.set_item("mean_reward", u.mean_reward)?;
    d.set_item("kl", u.kl)?;
    d.set_item("predicted_kl", u.predicted_kl)?;
    d.set_item("entropy", u.entropy)?;
    d.set_item("step_norm", u.step_norm)?;
    d.set_item("w_norm", u.w_norm)?;
    d.set_item("cg_iterations", u.cg_iterations)?;
    d.set_item("residual", u.residual)?;
    d.set_item("damping", u.damping)?;
    d.set_item("baseline_explained_variance", u.baseline_explained_variance)?;
    d.set_item("baseline_fitted", u.baseline_fitted)?;
    d.set_item("backtracks", u.backtracks)?;
    d.set_item("stepped", u.stepped)?;
    Ok(d)
}

#[pymethods]
impl BatchLearner {
    /// A learner for `obs_dim`-dimensional observations and `action_dim` actions; `policy`
    /// `"linear"`, `"rff"` (`features` random Fourier features drawn from `seed`) or `"mlp"`
    /// (two tanh layers of `hidden` units, default `(64, 64)`, drawn from `seed`), initial
    /// `log σ` per action `log_std`; the hyperparameters as in `BatchNgParams`.
    #[new]
    #[pyo3(signature = (
        obs_dim, action_dim, seed, *, policy = "linear", features = 300, hidden = None, log_std,
        num_envs, batch_steps, gamma = 0.99, lam = 0.97, epsilon = 0.05, fisher = "analytic",
        solver = "auto", cg_iterations = 25, ridge = 1e-4, backtracking = false,
        normalize_advantages = true, baseline_ridge = 1e-5, horizon = 1000.0, min_log_std = -5.0,
        baseline_features = 0, baseline = "linear", fisher_subsample = 1, damping = 0.0, damped_step = false,
        mlp_init = "lecun",
    ))]
    fn new(
        obs_dim: usize,
        action_dim: usize,
        seed: u64,
        policy: &str,
        features: usize,
        hidden: Option<Vec<usize>>,
        log_std: PyReadonlyArray1<'_, f64>,
        num_envs: usize,
        batch_steps: usize,
        gamma: f64,
        lam: f64,
        epsilon: f64,
        fisher: &str,
        solver: &str,
        cg_iterations: usize,
        ridge: f64,
        backtracking: bool,
        normalize_advantages: bool,
        baseline_ridge: f64,
        horizon: f64,
        min_log_std: f64,
        baseline_features: usize,
        baseline: &str,
        fisher_subsample: usize,
        damping: f64,
        damped_step: bool,
        mlp_init: &str,
    ) -> PyResult<Self> {
        let ls: Vec<f64> = log_std.as_array().iter().copied().collect();
        // the policy's random features come from their own stream of the seed
        let mut prng = iteration_rng(seed, u64::MAX);
        let pi = match policy {
            "linear" => BatchGaussian::linear(obs_dim, action_dim, &ls),
            "rff" => BatchGaussian::fourier(obs_dim, action_dim, features, &ls, &mut prng),
            "mlp" => {
                let hidden = match hidden.as_deref() {
                    None => [64, 64],
                    Some(&[h1, h2]) => [h1, h2],
                    Some(other) => {
                        return Err(crate::errors::ConfigError::new_err(format!(
                            "hidden: {other:?} is not two layer sizes (h1, h2)"
                        )));
                    }
                };
                let init = match mlp_init {
                    "lecun" => MlpInit::LeCun,
                    "orthogonal" => MlpInit::Orthogonal { gain: std::f64::consts::SQRT_2 },
                    other => {
                        return Err(crate::errors::ConfigError::new_err(format!(
                            "mlp_init: {other:?} is not 'lecun' or 'orthogonal'"
                        )));
                    }
                };
                BatchGaussian::mlp_with_init(obs_dim, action_dim, hidden, &ls, init, &mut prng)
            }
            other => {
                return Err(crate::errors::ConfigError::new_err(format!(
                    "policy: {other:?} is not 'linear', 'rff' or 'mlp'"
                )));
            }
        }
        .py_err("policy")?;
        let fisher = match fisher {
            "analytic" => FisherKind::Analytic,
            "empirical" => FisherKind::Empirical,
            other => {
                return Err(crate::errors::ConfigError::new_err(format!(
                    "fisher: {other:?} is not 'analytic' or 'empirical'"
                )));
            }
        };
        let solver = match solver {
            "auto" => NgSolver::Auto { max_direct: 256, cg_iterations },
            "direct" => NgSolver::Direct,
            "cg" => NgSolver::ConjugateGradient { iterations: cg_iterations },
            other => {
                return Err(crate::errors::ConfigError::new_err(format!(
                    "solver: {other:?} is not 'auto', 'direct' or 'cg'"
                )));
            }
        };
        let baseline_mlp = match baseline {
            "linear" => None,
            "mlp" => Some(MlpBaselineParams::default()),
            other => {
                return Err(crate::errors::ConfigError::new_err(format!(
                    "baseline: {other:?} is not 'linear' or 'mlp'"
                )));
            }
        };
        let params = BatchNgParams {
            num_envs,
            batch_steps,
            gamma: Some(gamma),
            lambda: lam,
            step: StepRule::KlBounded { epsilon },
            fisher,
            solver,
            ridge,
            damping,
            damped_step,
            backtracking: backtracking.then(Backtracking::default),
            normalize_advantages,
            baseline_ridge,
            horizon,
            baseline_features,
            // the baseline's random features come from a stream of the seed of their own
            baseline_seed: iteration_rng(seed, u64::MAX - 1).random(),
            baseline_mlp,
            min_log_std,
            fisher_subsample,
        };
        let learner = BatchNaturalGradient::new(params, pi, gamma).py_err("natural_gradient")?;
        Ok(Self::wrap(learner, seed))
    }

    /// Draws the seed of this iteration's `reset` from the iteration's generator and starts
    /// the batch.
    fn begin_iteration(&mut self) -> u64 {
        let it = self.learner.progress().updates as u64;
        self.rng = iteration_rng(self.seed, it);
        self.learner.begin_batch();
        u64::from(self.rng.random::<u32>())
    }

    /// The first actions of the iteration (`obs`: `num_envs × n`), unclipped.
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (e, n) = (self.learner.params().num_envs, self.learner.policy().obs_dim());
        read2("obs", &obs, e, n, &mut self.obs)?;
        self.learner.act(&self.obs, &mut self.rng, &mut self.acts).map_err(learn_error)?;
        self.actions(py)
    }

    /// The outcome of the last actions (rewards, terminated, truncated, the true next
    /// observations, which transitions are experience) and the next actions from `obs`.
    #[pyo3(signature = (rewards, terminated, truncated, next_obs, valid, obs = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        rewards: PyReadonlyArray1<'py, f64>,
        terminated: PyReadonlyArray1<'py, bool>,
        truncated: PyReadonlyArray1<'py, bool>,
        next_obs: PyReadonlyArray2<'py, f64>,
        valid: Option<PyReadonlyArray1<'py, bool>>,
        obs: Option<PyReadonlyArray2<'py, f64>>,
    ) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        let (e, n) = (self.learner.params().num_envs, self.learner.policy().obs_dim());
        read2("next_obs", &next_obs, e, n, &mut self.next)?;
        copy_into(&rewards, &mut self.rew);
        copy_into(&terminated, &mut self.term);
        copy_into(&truncated, &mut self.trunc);
        if let Some(v) = &valid {
            copy_into(v, &mut self.valid);
        }
        let valid = valid.is_some().then_some(&self.valid[..]);
        self.learner.observe(&self.rew, &self.term, &self.trunc, &self.next, valid).map_err(learn_error)?;
        match obs {
            None => Ok(None),
            Some(o) => {
                read2("obs", &o, e, n, &mut self.obs)?;
                self.learner.act(&self.obs, &mut self.rng, &mut self.acts).map_err(learn_error)?;
                Ok(Some(self.actions(py)?))
            }
        }
    }

    /// The iteration's update; its diagnostics as a dict.
    fn update<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let u = self.learner.update().map_err(learn_error)?;
        let d = update_dict(py, &u)?;
        d.set_item("solve_seconds", self.learner.last_solve_seconds())?;
        Ok(d)
    }

    /// A snapshot of the current policy.
    fn policy(&self) -> PyPolicy {
        PyPolicy { inner: self.learner.policy().clone() }
    }

    /// `T`, the vector steps of an iteration.
    #[getter]
    fn steps_per_env(&self) -> usize {
        self.learner.steps_per_env()
    }

    /// Environment copies.
    #[getter]
    fn num_envs(&self) -> usize {
        self.learner.params().num_envs
    }

    /// Iterations made.
    #[getter]
    fn iteration(&self) -> usize {
        self.learner.progress().updates
    }

    /// Environment transitions learned from.
    #[getter]
    fn steps(&self) -> usize {
        self.learner.progress().steps
    }

    /// Whether the value baseline's fit runs on a thread of its own while the next batch is
    /// collected (`BatchNaturalGradient::set_concurrent_baseline`: the same bits, less time
    /// waited when a second core is free). `False` unless set.
    #[getter]
    fn get_concurrent_baseline(&self) -> bool {
        self.learner.concurrent_baseline()
    }

    #[setter]
    fn set_concurrent_baseline(&mut self, on: bool) {
        self.learner.set_concurrent_baseline(on);
    }

    /// How the latest fit of the baseline went, `{"iteration", "fitted", "seconds"}` (the
    /// update whose batch it was fitted on, whether it was refitted, its own wall time), or
    /// `None` before the first fit. With `wait`, after a concurrent fit in flight has
    /// finished; without, the latest fit already joined (each update joins the previous one).
    #[pyo3(signature = (wait = false))]
    fn baseline_fit<'py>(&self, py: Python<'py>, wait: bool) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(fit) = self.learner.baseline_fit(wait) else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        d.set_item("iteration", fit.iteration)?;
        d.set_item("fitted", fit.fitted)?;
        d.set_item("seconds", fit.seconds)?;
        Ok(Some(d))
    }

    /// The checkpoint's bytes (the learner between iterations, the seed and `extra`).
    fn checkpoint<'py>(&self, py: Python<'py>, extra: &[u8]) -> Bound<'py, PyBytes> {
        let mut blob = self.seed.to_le_bytes().to_vec();
        blob.extend_from_slice(extra);
        PyBytes::new(py, &self.learner.to_checkpoint(&blob))
    }

    /// A learner from checkpoint bytes, and the `extra` stored with it.
    #[staticmethod]
    fn from_checkpoint<'py>(py: Python<'py>, data: &[u8]) -> PyResult<(Self, Bound<'py, PyBytes>)> {
        let (learner, blob) = BatchNaturalGradient::from_checkpoint(data).map_err(file_error)?;
        if blob.len() < 8 {
            return Err(PolicyFileError::new_err("corrupt nac checkpoint file: no seed"));
        }
        let seed = u64::from_le_bytes(blob[..8].try_into().expect("8 bytes"));
        Ok((Self::wrap(learner, seed), PyBytes::new(py, &blob[8..])))
    }
}

impl BatchLearner {
    fn wrap(learner: BatchNaturalGradient, seed: u64) -> Self {
        let (e, m) = (learner.params().num_envs, learner.policy().action_dim());
        Self {
            learner,
            seed,
            rng: iteration_rng(seed, 0),
            acts: vec![0.0; e * m],
            obs: Vec::new(),
            next: Vec::new(),
            rew: Vec::new(),
            term: Vec::new(),
            trunc: Vec::new(),
            valid: Vec::new(),
        }
    }

    fn actions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (e, m) = (self.learner.params().num_envs, self.learner.policy().action_dim());
        // one array object, not a vector and its reshaped view
        let view = numpy::ndarray::ArrayView2::from_shape((e, m), &self.acts).expect("e × m actions");
        Ok(PyArray2::from_array(py, &view))
    }
}

/// Registers the classes and functions.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPolicy>()?;
    m.add_class::<BatchLearner>()?;
    m.add_function(wrap_pyfunction!(load_policy, m)?)?;
    Ok(())
}
