//! The package's exceptions and the one place where library errors become them.
//!
//! Every exception subclasses `ValueError` through [`NacError`], so `except ValueError`
//! catches them all; the message always names the argument or parameter at fault.

use nac_algo::AlgoError;
use nac_env::EnvError;
use nac_linalg::LinalgError;
use nac_policy::PolicyError;
use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

create_exception!(
    nac,
    NacError,
    PyValueError,
    "Base class of nac's errors (a ValueError): bad input or a failed computation."
);
create_exception!(
    nac,
    UnstablePolicyError,
    NacError,
    "The policy's closed loop is unstable (√γ·ρ(A + BK) ≥ 1): J is infinite."
);
create_exception!(
    nac,
    NotStabilizableError,
    NacError,
    "No stabilizing solution of the discounted Riccati equation exists."
);
create_exception!(
    nac,
    SingularError,
    NacError,
    "A matrix that must be inverted is singular or too ill-conditioned (e.g. the Fisher matrix)."
);
create_exception!(nac, ConfigError, NacError, "An experiment or learner configuration is invalid.");
create_exception!(
    nac,
    LearnerError,
    NacError,
    "A learner stopped with an error (diverged, non-finite estimate, an environment callback failed)."
);
create_exception!(
    nac,
    NonFiniteError,
    LearnerError,
    "An environment returned a NaN or infinite observation or reward (the message gives the iteration and step)."
);
create_exception!(
    nac,
    PolicyFileError,
    NacError,
    "A policy or checkpoint file is of another format version, of another kind, or corrupt."
);
create_exception!(
    nac,
    UnsupportedSpaceError,
    ConfigError,
    "An environment's action or observation space is not supported (the message says what is)."
);

/// A library error as a Python exception, prefixed with `context` (the function called).
pub trait IntoPy<T> {
    /// Converts, with `context` naming what was being done.
    fn py_err(self, context: &str) -> PyResult<T>;
}

fn linalg(e: &LinalgError, context: &str) -> PyErr {
    match e {
        LinalgError::NotStabilizable { .. } => NotStabilizableError::new_err(format!("{context}: {e}")),
        LinalgError::Singular { .. } | LinalgError::IllConditioned { .. } => {
            SingularError::new_err(format!("{context}: {e}"))
        }
        _ => NacError::new_err(format!("{context}: {e}")),
    }
}

/// Maps an [`EnvError`] to its exception.
pub fn env_error(e: EnvError, context: &str) -> PyErr {
    match &e {
        EnvError::UnstablePolicy { .. } => UnstablePolicyError::new_err(format!("{context}: {e}")),
        EnvError::SingularFisher { .. } => SingularError::new_err(format!("{context}: {e}")),
        EnvError::Linalg(l) => linalg(l, context),
        _ => NacError::new_err(format!("{context}: {e}")),
    }
}

/// Maps an [`AlgoError`] to its exception.
pub fn algo_error(e: AlgoError, context: &str) -> PyErr {
    match e {
        AlgoError::Env(env) => env_error(env, context),
        AlgoError::Critic(l) => linalg(&l, context),
        AlgoError::InvalidHyperparameter { .. } => ConfigError::new_err(format!("{context}: {e}")),
        _ => LearnerError::new_err(format!("{context}: {e}")),
    }
}

impl<T> IntoPy<T> for Result<T, EnvError> {
    fn py_err(self, context: &str) -> PyResult<T> {
        self.map_err(|e| env_error(e, context))
    }
}

impl<T> IntoPy<T> for Result<T, AlgoError> {
    fn py_err(self, context: &str) -> PyResult<T> {
        self.map_err(|e| algo_error(e, context))
    }
}

impl<T> IntoPy<T> for Result<T, LinalgError> {
    fn py_err(self, context: &str) -> PyResult<T> {
        self.map_err(|e| linalg(&e, context))
    }
}

impl<T> IntoPy<T> for Result<T, PolicyError> {
    fn py_err(self, context: &str) -> PyResult<T> {
        self.map_err(|e| NacError::new_err(format!("{context}: {e}")))
    }
}

/// Registers the exceptions on the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("NacError", py.get_type::<NacError>())?;
    m.add("UnstablePolicyError", py.get_type::<UnstablePolicyError>())?;
    m.add("NotStabilizableError", py.get_type::<NotStabilizableError>())?;
    m.add("SingularError", py.get_type::<SingularError>())?;
    m.add("ConfigError", py.get_type::<ConfigError>())?;
    m.add("LearnerError", py.get_type::<LearnerError>())?;
    m.add("NonFiniteError", py.get_type::<NonFiniteError>())?;
    m.add("PolicyFileError", py.get_type::<PolicyFileError>())?;
    m.add("UnsupportedSpaceError", py.get_type::<UnsupportedSpaceError>())?;
    Ok(())
}
