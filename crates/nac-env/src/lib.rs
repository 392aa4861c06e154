//! # nac-env
//!
//! Environments and their exact oracles.
//!
//! | environment | file | oracle |
//! |---|---|---|
//! | general LQR `x' = Ax + Bu + w` | `lqr.rs` | `lqr_oracle.rs` |
//! | the Peters 2003 linear cart-pole (`CartPoleLinear60Hz`) | `cartpole.rs` | the LQR oracle |
//! | a nonlinear cart-pole (`CartPoleNonlinear`) | `cartpole.rs` | — (linearizes to the above) |
//! | tabular MDPs, random GARNET MDPs | `discrete.rs` | `discrete_oracle.rs` |

pub mod environment;
pub mod error;

pub use environment::{Environment, Step};
pub use error::EnvError;
