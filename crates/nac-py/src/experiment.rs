//! `nac.run(config)`: a `cargo xtask run` config (TOML text, or a dict of the same schema
//! sent as JSON by the Python layer) run by `nac-experiment`, the GIL released while the
//! trials run.
//!
//! Ctrl-C: the trials run on a worker thread while the calling thread, every
//! [`SIGNAL_POLL`], takes the GIL back for a moment to run Python's signal handlers
//! (`Python::check_signals`). A `KeyboardInterrupt` (or any exception a handler raises)
//! cancels the trials (each stops at its next update) and is raised to the caller before
//! anything is written: a cancelled run leaves no file behind.

use crate::convert::to_py1;
use crate::errors::{ConfigError, NacError};
use nac_experiment::{Experiment, TrialOutcome};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// How often a running call looks for a pending signal (Ctrl-C).
pub const SIGNAL_POLL: Duration = Duration::from_millis(50);

/// Runs `work` on a worker thread with the GIL released, checking Python's signal handlers
/// every [`SIGNAL_POLL`] on the calling thread; on an exception from a handler, sets the
/// flag `work` watches, waits for it to stop and returns the exception.
pub fn run_interruptible<T: Send>(py: Python<'_>, work: impl FnOnce(&AtomicBool) -> T + Send) -> PyResult<T> {
    let cancel = AtomicBool::new(false);
    py.detach(|| {
        std::thread::scope(|scope| {
            let worker = scope.spawn(|| work(&cancel));
            let mut raised = None;
            while !worker.is_finished() {
                std::thread::sleep(SIGNAL_POLL);
                if raised.is_none()
                    && let Err(e) = Python::attach(|py| py.check_signals())
                {
                    cancel.store(true, Ordering::Relaxed);
                    raised = Some(e);
                }
            }
            let out = worker.join().map_err(|_| NacError::new_err("internal: the run panicked"))?;
            match raised {
                Some(e) => Err(e),
                None => Ok(out),
            }
        })
    })
}

fn trial_dict<'py>(py: Python<'py>, t: &TrialOutcome) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("trial", t.trial)?;
    d.set_item("termination", t.termination)?;
    d.set_item("detail", t.detail.clone())?;
    d.set_item("steps", t.steps)?;
    d.set_item("updates", t.updates)?;
    d.set_item("initial_params", to_py1(py, &t.initial_params))?;
    d.set_item("final_params", to_py1(py, &t.final_params))?;
    d.set_item("final_j", t.final_j())?;
    d.set_item("final_policy_stable", t.final_policy_stable)?;
    let col = |f: &dyn Fn(&nac_experiment::UpdateRow) -> f64| -> Vec<f64> { t.curve.iter().map(f).collect() };
    let curve = PyDict::new(py);
    curve.set_item("update", t.curve.iter().map(|r| r.update).collect::<Vec<_>>())?;
    curve.set_item("steps", t.curve.iter().map(|r| r.steps).collect::<Vec<_>>())?;
    curve.set_item("j", to_py1(py, &col(&|r| r.j.unwrap_or(f64::NAN))))?;
    curve.set_item("j_estimate", to_py1(py, &col(&|r| r.j_estimate.unwrap_or(f64::NAN))))?;
    curve.set_item("step_norm", to_py1(py, &col(&|r| r.step_norm.unwrap_or(f64::NAN))))?;
    d.set_item("curve", curve)?;
    let diag = serde_json::to_string(&t.diagnostics).map_err(|e| NacError::new_err(e.to_string()))?;
    d.set_item("diagnostics_json", diag)?;
    Ok(d)
}

/// Runs an experiment config: `toml` (text) or `json` (a JSON document of the same schema),
/// writing the `cargo xtask run` files into `out` when given. Returns a dict with `name`,
/// `j_star`, `trials` (one dict per trial: termination, steps, updates, initial and final
/// parameters, `final_j`, the `curve` columns, `diagnostics_json`). A config error raises
/// `ConfigError` naming the field and its place.
#[pyfunction]
#[pyo3(signature = (*, toml = None, json = None, label = "<config>", out = None))]
pub fn run_config<'py>(
    py: Python<'py>,
    toml: Option<&str>,
    json: Option<&str>,
    label: &str,
    out: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let exp = match (toml, json) {
        (Some(src), None) => {
            Experiment::from_toml(src, label).map_err(|e| ConfigError::new_err(e.to_string()))?
        }
        (None, Some(text)) => {
            let value: serde_json::Value =
                serde_json::from_str(text).map_err(|e| ConfigError::new_err(format!("{label}: {e}")))?;
            Experiment::from_json(&value, label).map_err(|e| ConfigError::new_err(e.to_string()))?
        }
        _ => return Err(ConfigError::new_err("config: give exactly one of toml, json")),
    };
    let Some(result) = run_interruptible(py, |cancel| exp.run_cancellable(cancel))? else {
        // cancelled without a signal's exception: cannot happen, but say so rather than write
        return Err(NacError::new_err("the run was cancelled"));
    };
    if let Some(dir) = out {
        exp.write(&result, &dir).map_err(|e| NacError::new_err(e.to_string()))?;
    }
    let d = PyDict::new(py);
    d.set_item("name", exp.name())?;
    d.set_item("j_star", exp.j_star())?;
    let trials = PyList::empty(py);
    for t in &result.outcomes {
        trials.append(trial_dict(py, t)?)?;
    }
    d.set_item("trials", trials)?;
    Ok(d)
}
