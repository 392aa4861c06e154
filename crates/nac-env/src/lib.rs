#![doc = include_str!("../README.md")]
//!
//! ## Contents
//!
//! | environment | file | oracle |
//! |---|---|---|
//! | general LQR `x' = Ax + Bu + w` | `lqr.rs` | `lqr_oracle.rs` |
//! | the Peters 2003 linear cart-pole, 60 Hz, cart-acceleration input (`CartPoleLinear`; not Gymnasium's `CartPole-v1`) | `cartpole.rs` | the LQR oracle |
//! | a nonlinear cart-pole (`CartPoleNonlinear`) | `cartpole.rs` | — (linearizes to the above) |
//! | tabular MDPs, random GARNET MDPs | `discrete.rs` | `discrete_oracle.rs` |
//! | an N-link planar arm (`PlanarArm`) and its reaching tasks (`ReachingTask`) | `arm.rs` | — (physics tests: energy, pendulum, Newton–Euler) |
//! | a one-step black-box objective `θ ↦ −f(θ)`: sphere, ellipsoid, Rosenbrock, Rastrigin, shifted/rotated (`BlackBox`) | `blackbox.rs` | the function's known minimizer |
//! | any of them, restarted with probability `p` per step (`Restarting`) | `restart.rs` | the inner one's |

pub mod arm;
pub mod blackbox;
pub mod cartpole;
pub mod discrete;
pub mod discrete_oracle;
pub mod environment;
pub mod error;
pub mod lqr;
pub mod lqr_oracle;
mod lqr_small;
pub mod restart;

pub use arm::{ArmParams, DIVERGENCE_PENALTY, MAX_LINKS, PlanarArm, ReachParams, ReachingTask, ViaPoint};
pub use blackbox::{BlackBox, TestFunction};
pub use cartpole::{CartPoleLinear, CartPoleNonlinear};
pub use discrete::{DiscreteMdp, PROBABILITY_TOLERANCE};
pub use discrete_oracle::{
    DEFAULT_MAX_POLICY_ITERATIONS, DiscreteEvaluation, DiscreteOptimum, OPTIMALITY_TOLERANCE,
};
pub use environment::{Environment, Step};
pub use error::EnvError;
pub use lqr::{Lqr, LqrParams};
pub use lqr_oracle::{LqrEvaluation, LqrOptimum};
/// The kernel's dense matrix, taken by [`LqrParams`] and returned by the LQR oracle.
pub use nac_linalg::Matrix;
/// The random generator the workspace's tests and examples use (any `rand::Rng` works):
/// `Pcg64::new(seed, stream)`.
pub use rand_pcg::Pcg64;
pub use restart::Restarting;

/// Everything a first program needs: `use nac_env::prelude::*;`.
pub mod prelude {
    pub use crate::{
        ArmParams, CartPoleLinear, CartPoleNonlinear, DiscreteMdp, EnvError, Environment, Lqr, LqrEvaluation,
        LqrOptimum, LqrParams, Matrix, Pcg64, PlanarArm, ReachParams, ReachingTask, Restarting, Step,
        ViaPoint,
    };
    // the one-step black-box objectives (parameter-space policy search)
    pub use crate::{BlackBox, TestFunction};
    /// The generator trait of [`Environment::reset`] and [`Environment::step`], and its
    /// extension trait (`random_range`, …): a user-written environment needs no `rand`
    /// dependency of its own.
    pub use rand::{Rng, RngExt};
}
