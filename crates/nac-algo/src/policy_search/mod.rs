//! Parameter-space (black-box) policy search: the methods that followed the paper on motor
//! skills, beyond its own sections. Each episode runs a controller whose parameters were
//! drawn once around a mean; the workspace's motor-primitive study compares them with the
//! natural gradient (`docs/algorithms-policy-search.md`).
//!
//! - [`power`]: PoWER, reward-weighted exploration in parameter space (Kober & Peters
//!   2008/2011).
//! - [`cmaes`]: CMA-ES, the covariance matrix adaptation evolution strategy (Hansen 2016).

pub mod cmaes;
pub mod power;
