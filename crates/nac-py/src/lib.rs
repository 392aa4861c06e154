//! # nac-py
//!
//! The native half of the Python package `nac` (`nac._native`): a thin pyo3 layer over the
//! library crates. It converts numpy arrays, calls `nac-env` and `nac-algo`, and maps their
//! typed errors to Python exceptions in one place (`errors.rs`); no algorithm lives here.
//! The Pythonic surface (dataclasses, Gymnasium environments, argument checking) is the
//! pure-Python package in `python/nac/`. User guide: `docs/python.md`.

pub mod batch;
mod cartpole;
pub mod convert;
pub mod env;
pub mod errors;
pub mod experiment;
pub mod learn;
pub mod learn_batch_policy;
pub mod oracle;
pub mod sweep;

use pyo3::prelude::*;

/// The module `nac._native`.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    m.add_class::<oracle::LqrSystem>()?;
    m.add_class::<oracle::MdpSystem>()?;
    m.add_class::<env::NativeEnv>()?;
    m.add_class::<env::NativeVectorEnv>()?;
    learn::register(m)?;
    learn_batch_policy::register(m)?;
    batch::register(m)?;
    m.add_function(wrap_pyfunction!(experiment::run_config, m)?)?;
    sweep::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
