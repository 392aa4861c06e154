#![doc = include_str!("../README.md")]
//!
//! ## In detail
//!
//! Policies and basis functions for the Natural Actor-Critic (Peters, Vijayakumar & Schaal
//! 2003).
//!
//! A [`Policy`] is a differentiable stochastic policy `π_θ(u|x)` with a flat parameter vector.
//! Besides sampling and `log π`, it gives the two quantities the natural actor-critic is built
//! on, both in closed form and without allocating:
//!
//! * the score `ψ(x,u) = ∇_θ log π(u|x)` — the compatible features of Eq. 5, with mean zero
//!   under the policy (Eq. 8) — via [`Policy::score`];
//! * the point Fisher matrix `F(θ, x) = E_{u~π}[ψψᵀ] = −E[∇²_θ log π]`, whose average over
//!   `d^π` is the all-action matrix of Eq. 6 and (Endnote 1) the Fisher information of the
//!   trajectory distribution, via [`Policy::all_action_fisher`].
//!
//! Policies: [`LinearGaussian`] (`u ~ N(Kx, diag σ²)`, σ [direct, log or
//! bounded](SigmaParam)), [`GibbsTabular`] and [`GibbsLinear`] (softmax over a table or over
//! linear [`StateActionFeatures`]), [`EpsilonSoft`] (Boltzmann over a Q-table), and [`PrimitivePolicy`] (a PD-tracked
//! dynamic movement primitive with Gaussian torque noise, module [`dmp`]).
//! [`GaussianParameters`] is parameter-space exploration, `θ̃ ~ N(μ, diag σ²)` once per
//! episode, as a policy over a one-step environment whose action is `θ̃`.
//! Bases `φ(x)` for critics implement [`Basis`]: [`ConstantBasis`], [`QuadraticBasis`],
//! [`OneHotBasis`], [`PolynomialBasis`], [`GaussianRbfBasis`], [`FourierBasis`].
//! Discrete states and actions are indices stored as `f64` in `x[0]` and `u[0]`.
//! Module [`batch`] holds the policies for batches of many observations (normalized linear
//! and random-Fourier-feature Gaussians, with a versioned file) of the batch natural gradient.
//!
//! ```
//! use nac_policy::{LinearGaussian, Policy, SigmaParam};
//! use rand_pcg::Pcg64;
//!
//! // The 1-D policy of Fig. 1: u ~ N(k x, σ²), θ = [k, σ].
//! let pi = LinearGaussian::new(1, 1, &[-0.1], &[0.9], SigmaParam::Direct).unwrap();
//! let mut rng = Pcg64::new(42, 0);
//! let x = [0.3];
//! let mut u = [0.0];
//! pi.sample(&x, &mut rng, &mut u);
//!
//! let mut psi = [0.0; 2];
//! pi.score(&x, &u, &mut psi); // ψ = [ε x/σ², (ε²/σ² − 1)/σ] with ε = u − kx
//! let eps = u[0] - (-0.1 * 0.3);
//! assert!((psi[0] - eps * 0.3 / 0.81).abs() < 1e-12);
//!
//! let mut f = [0.0; 4];
//! pi.all_action_fisher(&x, &mut f); // diag(x²/σ², 2/σ²)
//! assert!((f[0] - 0.09 / 0.81).abs() < 1e-12 && (f[3] - 2.0 / 0.81).abs() < 1e-12);
//! assert_eq!((f[1], f[2]), (0.0, 0.0));
//! ```

pub mod basis;
pub mod batch;
pub mod dmp;
mod epsilon_soft;
mod error;
mod features;
mod gibbs;
mod gibbs_linear;
mod linear_gaussian;
mod param_exploration;
mod policy;
mod softmax;
#[cfg(test)]
mod testutil;

pub use basis::{
    Basis, ConcatBasis, ConstantBasis, FourierBasis, GaussianRbfBasis, OneHotBasis, PolynomialBasis,
    QuadraticBasis, SelectBasis,
};
pub use dmp::{DMP_SUBSTEPS, Dmp, DmpParams, GoalParam, MAX_JOINTS, PrimitiveController, PrimitivePolicy};
pub use epsilon_soft::EpsilonSoft;
pub use error::{PolicyError, compact as compact_number};
pub use features::{OneHotActionFeatures, StateActionFeatures};
pub use gibbs::GibbsTabular;
pub use gibbs_linear::GibbsLinear;
pub use linear_gaussian::{
    DEFAULT_ETA_MAX, DIRECT_SIGMA_FLOOR, LinearGaussian, MAX_SIGMA, MIN_SIGMA, NC2008_SIGMA_MIN, SigmaParam,
};
pub use param_exploration::{GaussianParameters, SigmaMode};
pub use policy::Policy;

/// Everything a first program needs: `use nac_policy::prelude::*;`.
pub mod prelude {
    pub use crate::{
        Basis, ConcatBasis, ConstantBasis, Dmp, DmpParams, EpsilonSoft, FourierBasis, GaussianRbfBasis,
        GibbsLinear, GibbsTabular, GoalParam, LinearGaussian, OneHotBasis, Policy, PolicyError,
        PolynomialBasis, PrimitiveController, PrimitivePolicy, QuadraticBasis, SelectBasis, SigmaParam,
    };
    // parameter-space exploration (one perturbation per episode)
    pub use crate::{GaussianParameters, SigmaMode};
}
