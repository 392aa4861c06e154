//! The Peters 2003 cart-pole as the Python API builds it (from `dt` and `noise_sd`): one
//! builder each for the linear and the nonlinear dynamics, used by the environments
//! (`env.rs`) and by the cart-pole's LQR oracle (`oracle.rs`).

use crate::errors::IntoPy;
use nac_env::{CartPoleLinear, CartPoleNonlinear};
use pyo3::prelude::*;

/// The paper's linearized cart-pole (`CartPoleLinear::peters2003`) with Python's `dt`
/// (default 1/60 s) and transition noise `noise_sd`, each refused by name when invalid.
pub(crate) fn cartpole_linear(dt: Option<f64>, noise_sd: f64) -> PyResult<CartPoleLinear> {
    let mut cp = CartPoleLinear::peters2003();
    if let Some(dt) = dt {
        cp = cp.with_dt(dt).py_err("cartpole: dt")?;
    }
    cp.with_noise_sd(noise_sd).py_err("cartpole: noise_sd")
}

/// The nonlinear cart-pole of the same paper, with the same arguments.
pub(crate) fn cartpole_nonlinear(dt: Option<f64>, noise_sd: f64) -> PyResult<CartPoleNonlinear> {
    let mut cp = CartPoleNonlinear::peters2003();
    if let Some(dt) = dt {
        cp = cp.with_dt(dt).py_err("cartpole: dt")?;
    }
    cp.with_noise_sd(noise_sd).py_err("cartpole: noise_sd")
}
