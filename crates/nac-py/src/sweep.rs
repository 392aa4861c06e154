//! Sweeps from Python (`nac.tune`): one trial of a `cargo xtask sweep` file run by
//! `nac-experiment` with the GIL released, its per-update rows streamed to a Python callback,
//! its trial directory written exactly as `cargo xtask sweep` writes it (so `cargo xtask
//! aggregate` reads trials from Ray, shards and local runs alike); also a whole local run and
//! the aggregate.

use crate::errors::{ConfigError, NacError};
use nac_experiment::UpdateRow;
use nac_experiment::aggregate::{AggregateOptions, aggregate};
use nac_experiment::sweep::{RunOptions, Shard, Sweep, SweepError, TRIAL_FILE};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::path::PathBuf;
use std::sync::Mutex;

fn sweep_err(e: SweepError) -> PyErr {
    match e {
        SweepError::Invalid(_) | SweepError::Shard { .. } | SweepError::NoSuchTrial { .. } => {
            ConfigError::new_err(e.to_string())
        }
        e => NacError::new_err(e.to_string()),
    }
}

/// A validated sweep file (`SweepSpec(toml, label)`): every grid point checked before
/// anything runs; a bad file raises `ConfigError` naming the field and its line.
#[pyclass(name = "SweepSpec", module = "nac._native", frozen)]
pub struct SweepSpec {
    inner: Sweep,
}

fn row_dict<'py>(
    py: Python<'py>,
    trial: usize,
    r: &UpdateRow,
    j_star: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("trial", trial)?;
    d.set_item("update", r.update)?;
    d.set_item("steps", r.steps)?;
    d.set_item("j", r.j)?;
    d.set_item("j_estimate", r.j_estimate)?;
    d.set_item("step_norm", r.step_norm)?;
    let ratio = match (r.j, j_star) {
        (Some(j), Some(s)) if s != 0.0 => Some(j / s),
        _ => None,
    };
    d.set_item("j_over_j_star", ratio)?;
    let gap = match (r.j, j_star) {
        (Some(j), Some(s)) if s != 0.0 => {
            Some(if j == f64::NEG_INFINITY { f64::INFINITY } else { (s - j) / s.abs() })
        }
        _ => None,
    };
    d.set_item("gap", gap)?;
    Ok(d)
}

#[pymethods]
impl SweepSpec {
    /// Parses and validates the sweep file's text; `label` names it in errors.
    #[new]
    #[pyo3(signature = (toml, label = "<sweep>"))]
    fn new(py: Python<'_>, toml: &str, label: &str) -> PyResult<Self> {
        let inner = py.detach(|| Sweep::from_toml(toml, label)).map_err(sweep_err)?;
        Ok(Self { inner })
    }

    /// The sweep's name.
    #[getter]
    fn name(&self) -> &str {
        self.inner.name()
    }

    /// The sweep's id (a hash of every trial key).
    #[getter]
    fn id(&self) -> &str {
        self.inner.id()
    }

    /// The sweep file's text.
    #[getter]
    fn source(&self) -> &str {
        self.inner.source()
    }

    /// The label the file was read under.
    #[getter]
    fn label(&self) -> &str {
        self.inner.label()
    }

    /// Seeds per grid point.
    #[getter]
    fn seeds(&self) -> usize {
        self.inner.seeds()
    }

    /// Number of trials.
    #[getter]
    fn num_trials(&self) -> usize {
        self.inner.trials().len()
    }

    /// The axes as JSON: `[{"path": ..., "values": [...]}, ...]`, in file order.
    fn axes_json(&self) -> PyResult<String> {
        let axes: Vec<serde_json::Value> = self
            .inner
            .axes()
            .iter()
            .map(|a| {
                let values: Vec<serde_json::Value> = a
                    .values
                    .iter()
                    .map(|v| serde_json::to_value(v).unwrap_or(serde_json::Value::Null))
                    .collect();
                serde_json::json!({ "path": a.path, "values": values })
            })
            .collect();
        serde_json::to_string(&axes).map_err(|e| NacError::new_err(e.to_string()))
    }

    /// Every trial: dicts with `trial`, `point`, `value_index` (per axis), `seed_index`,
    /// `seed`, `key`.
    fn trials<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let out = PyList::empty(py);
        for t in self.inner.trials() {
            let d = PyDict::new(py);
            d.set_item("trial", t.index)?;
            d.set_item("point", t.point)?;
            d.set_item("value_index", self.inner.points()[t.point].value_index.clone())?;
            d.set_item("seed_index", t.seed_index)?;
            d.set_item("seed", t.seed)?;
            d.set_item("key", &t.key)?;
            out.append(d)?;
        }
        Ok(out)
    }

    /// Makes `dir` the sweep's directory (writes `sweep.json`, `sweep.toml`); raises
    /// `NacError` if it holds another sweep's trials.
    fn open_dir(&self, py: Python<'_>, dir: PathBuf) -> PyResult<()> {
        py.detach(|| self.inner.open_dir(&dir)).map_err(sweep_err)
    }

    /// Whether trial `trial` is finished in `dir`.
    fn is_finished(&self, dir: PathBuf, trial: usize) -> PyResult<bool> {
        self.inner.is_finished(&dir, trial).map_err(sweep_err)
    }

    /// Runs trial `trial` with the GIL released and, with `dir`, writes its trial directory
    /// (`dir/trials/<key>/`, atomically, as `cargo xtask sweep` does; `dir` must have been
    /// opened with `open_dir`). `callback(row)` is called with every recorded row of the
    /// curve (a dict: `trial, update, steps, j, j_estimate, step_norm, j_over_j_star, gap`,
    /// `None` where absent); returning `False` stops the trial, which is then not written
    /// (it is not finished), and an exception in it stops the trial and is raised here. A
    /// trial already finished in `dir` is not run again (`skipped = True`). Returns a dict:
    /// `trial, key, termination, detail, steps, updates, final_j, j_star,
    /// final_j_over_j_star, written, skipped`.
    #[pyo3(signature = (trial, dir = None, callback = None))]
    fn run_trial<'py>(
        &self,
        py: Python<'py>,
        trial: usize,
        dir: Option<PathBuf>,
        callback: Option<Py<PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let t = self.inner.trial(trial).map_err(sweep_err)?.clone();
        let j_star = self.inner.points()[t.point].prepared().j_star;
        let d = PyDict::new(py);
        d.set_item("trial", trial)?;
        d.set_item("key", &t.key)?;
        d.set_item("j_star", j_star)?;
        if let Some(dir) = &dir
            && self.inner.is_finished(dir, trial).map_err(sweep_err)?
        {
            let path = self.inner.trial_dir(dir, trial).map_err(sweep_err)?.join(TRIAL_FILE);
            let text = std::fs::read_to_string(&path)
                .map_err(|e| NacError::new_err(format!("{}: {e}", path.display())))?;
            let rec: serde_json::Value = serde_json::from_str(&text)
                .map_err(|e| NacError::new_err(format!("{}: {e}", path.display())))?;
            d.set_item("termination", rec["termination"].as_str())?;
            d.set_item("detail", rec["detail"].as_str())?;
            d.set_item("written", false)?;
            d.set_item("skipped", true)?;
            return Ok(d);
        }
        let failure: Mutex<Option<PyErr>> = Mutex::new(None);
        let (outcome, seconds) = py.detach(|| {
            let start = std::time::Instant::now();
            let mut observe = |row: &UpdateRow| -> bool {
                let Some(cb) = &callback else { return true };
                Python::attach(|py| {
                    let go = row_dict(py, trial, row, j_star)
                        .and_then(|r| cb.call1(py, (r,)))
                        .and_then(|ret| Ok(ret.is_none(py) || ret.is_truthy(py)?));
                    match go {
                        Ok(go) => go,
                        Err(e) => {
                            if let Ok(mut f) = failure.lock() {
                                *f = Some(e);
                            }
                            false
                        }
                    }
                })
            };
            let outcome = self.inner.run_trial(trial, Some(&mut observe));
            (outcome, start.elapsed().as_secs_f64())
        });
        if let Some(e) = failure.into_inner().ok().flatten() {
            return Err(e);
        }
        let outcome = outcome.map_err(sweep_err)?;
        let written = match &dir {
            Some(dir) if outcome.termination != "stopped" => py
                .detach(|| self.inner.write_trial(dir, trial, &outcome, seconds, None))
                .map_err(sweep_err)?,
            _ => false,
        };
        let final_j = outcome.final_j();
        d.set_item("termination", outcome.termination)?;
        d.set_item("detail", outcome.detail.clone())?;
        d.set_item("steps", outcome.steps)?;
        d.set_item("updates", outcome.updates)?;
        d.set_item("final_j", final_j)?;
        d.set_item(
            "final_j_over_j_star",
            match (final_j, j_star) {
                (Some(j), Some(s)) if s != 0.0 => Some(j / s),
                _ => None,
            },
        )?;
        d.set_item("written", written)?;
        d.set_item("skipped", false)?;
        Ok(d)
    }

    /// Runs the unfinished trials of `shard` (`"I/N"`) in parallel (`threads`, default all
    /// cores) into `dir`, as `cargo xtask sweep --shard` does, with the GIL released.
    /// Returns a dict: `in_shard, skipped, ran, errors, seconds`.
    #[pyo3(signature = (dir, shard = "0/1", threads = None))]
    fn run<'py>(
        &self,
        py: Python<'py>,
        dir: PathBuf,
        shard: &str,
        threads: Option<usize>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let shard: Shard = shard.parse().map_err(sweep_err)?;
        if threads == Some(0) {
            return Err(ConfigError::new_err("threads: must be at least 1"));
        }
        let report = py.detach(|| {
            let go = || self.inner.run(&dir, shard, &RunOptions::default());
            match threads {
                Some(n) => match rayon::ThreadPoolBuilder::new().num_threads(n).build() {
                    Ok(pool) => pool.install(go).map_err(sweep_err),
                    Err(e) => Err(NacError::new_err(e.to_string())),
                },
                None => go().map_err(sweep_err),
            }
        })?;
        let d = PyDict::new(py);
        d.set_item("in_shard", report.in_shard)?;
        d.set_item("skipped", report.skipped)?;
        d.set_item("ran", report.ran)?;
        d.set_item("errors", report.errors)?;
        d.set_item("seconds", report.seconds)?;
        Ok(d)
    }
}

/// `cargo xtask aggregate DIR [--out OUT] [--resamples B]`: writes the aggregate of the
/// sweep in `dir` into `out` (default `dir/aggregate`) and returns the Markdown ranking.
#[pyfunction]
#[pyo3(signature = (dir, out = None, resamples = 2000))]
pub fn aggregate_sweep(
    py: Python<'_>,
    dir: PathBuf,
    out: Option<PathBuf>,
    resamples: usize,
) -> PyResult<String> {
    if resamples == 0 {
        return Err(ConfigError::new_err("resamples: must be at least 1"));
    }
    let out = out.unwrap_or_else(|| dir.join("aggregate"));
    let report = py.detach(|| aggregate(&dir, &out, &AggregateOptions { resamples })).map_err(sweep_err)?;
    Ok(report.markdown)
}

/// Registers the sweep class and functions on `nac._native`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<SweepSpec>()?;
    m.add_function(wrap_pyfunction!(aggregate_sweep, m)?)?;
    Ok(())
}
