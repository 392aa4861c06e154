//! The batch natural-gradient learner: NAC's compatible critic fitted on a batch, at the
//! scale of today's motor-control benchmarks.
//!
//! Each iteration collects a batch of `N` transitions from `num_envs` environment copies
//! (each copy starts a new episode at the iteration's start, and its last unfinished
//! episode is cut at the batch's end as a truncation), then:
//!
//! 1. **advantages** by GAE(γ, λ) ([`gae`]) over a [`LinearBaseline`] fitted on earlier
//!    batches — a truncation (a time limit, the batch's cut) bootstraps from `V(s')`, a
//!    termination does not;
//! 2. **scores** `ψₜ = ∇θ log π(aₜ|sₜ)` as the rows of `Ψ` (`N × d`), built once from the
//!    feature rows kept since the actions were drawn — or, for the MLP policy, whose features
//!    depend on θ, from the stored observations through its backward pass; with the analytic
//!    Fisher the MLP forms no `Ψ` at all, and takes `ĝ` and `tr(ΨᵀΨ)/N` from one backward
//!    pass over the batch ([`GaussNewton::score_moments`]). The candidate steps' means and
//!    log-probabilities come from the stored feature rows, or for the MLP from a forward
//!    pass over the batch ([`BatchForward`]); with `d` in the thousands the MLP takes the
//!    conjugate-gradient route;
//! 3. **the natural gradient** `w = (F̂ + λI)⁻¹ ĝ`, `ĝ = ΨᵀÂ/N` — the compatible regression
//!    of the advantages on the scores (the paper's Eq. 7 and Theorem 1, on a batch), with
//!    `F̂` the empirical `ΨᵀΨ/N` or the Gaussian's analytic Fisher ([`FisherKind`]: the
//!    block-diagonal `ΦᵀΦ/(Nσᵢ²) ⊕ 2I` for the linear and RFF policies, the Gauss–Newton
//!    product [`GaussNewton`] for the MLP, its trace taken as the empirical one's) and
//!    the ridge `λ = ridge · tr(F̂)/d` (raised ×10 until the Cholesky factorization succeeds, so
//!    an observation component that never varies is harmless): solved directly for
//!    `d ≤ 256`, by conjugate gradients on the matrix-free `F̂v` above ([`NgSolver`]);
//! 4. **the step** `Δ = α w` with the [`StepRule`](crate::StepRule) (KL-bounded:
//!    `α = √(2ε / wᵀF̂w)`), optionally backtracked on the batch's exact mean KL and the
//!    importance-weighted surrogate ([`Backtracking`]);
//! 5. the baseline is fitted by ridge least squares to this batch's λ-returns (after its
//!    advantages were formed), and the batch's observations merge into the policy's
//!    normalizer (the first batch of a fresh policy sets it, and the Fourier bandwidth by the
//!    median heuristic, before its scores are formed). The fit can run on a thread of its
//!    own while the next batch is collected
//!    ([`BatchNaturalGradient::set_concurrent_baseline`]): the next update is the first to
//!    need it, and the bits are the same.
//!
//! Defaults ([`BatchNgParams::default`]): `λ = 0.97`, `ε = 0.05`, the empirical Fisher,
//! `ridge = 1e-4`, standardized advantages, baseline ridge `1e-5`, `log σ ≥ −5`.
//!
//! ```
//! use nac_algo::prelude::*;
//! use nac_algo::natural_gradient::batch::{BatchNaturalGradient, BatchNgParams};
//! use nac_env::prelude::*;
//! use nac_policy::batch::BatchGaussian;
//!
//! let m = |v: f64| Matrix::from_diag(&[v]);
//! let mut p = LqrParams::new(m(1.0), m(1.0), m(1.0), m(0.1), 0.9);
//! p.s0 = Some(m(1.0));
//! let env = Lqr::new(p).unwrap();
//! let params = BatchNgParams { num_envs: 4, batch_steps: 400, ..BatchNgParams::default() };
//! let policy = BatchGaussian::linear(1, 1, &[0.0]).unwrap();
//! let mut l = BatchNaturalGradient::new(params, policy, env.discount()).unwrap();
//! let s = run(&mut l, &env, &mut Pcg64::new(1, 0), Budget::updates(3));
//! assert_eq!((s.updates, s.steps), (3, 1200));
//! ```

mod baseline;
mod baseline_slot;
mod checkpoint;
mod forward;
mod gae;
mod gauss_newton;
mod learner;
mod mlp_baseline;
mod params;
mod rollout;
mod scratch;
pub mod solve;
#[cfg(test)]
mod tests;
mod value_baseline;

pub use baseline::LinearBaseline;
pub use baseline_slot::BaselineFit;
pub use checkpoint::{CHECKPOINT_FORMAT_VERSION, CHECKPOINT_MAGIC};
pub use forward::{BatchForward, SPLIT_ROWS};
pub use gae::{StepEnd, gae};
pub use gauss_newton::GaussNewton;
pub use learner::{BatchNaturalGradient, BatchNgUpdate};
pub use mlp_baseline::{MlpBaseline, MlpBaselineParams};
pub use params::{Backtracking, BatchNgParams, NgSolver};
pub use solve::FisherKind;
pub use value_baseline::Baseline;

/// The generator of iteration `iteration` of a run seeded `seed`: a [`Pcg64`](rand_pcg::Pcg64)
/// whose state mixes both (SplitMix64), so a run that draws every random number of an
/// iteration from it resumes from a checkpoint to the same bits.
pub fn iteration_rng(seed: u64, iteration: u64) -> rand_pcg::Pcg64 {
    fn mix(mut z: u64) -> u64 {
        z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    let hi = mix(seed);
    let lo = mix(hi ^ iteration.wrapping_mul(0xd1b5_4a32_d192_ed03));
    rand_pcg::Pcg64::new((u128::from(hi) << 64) | u128::from(lo), 0x5851_f42d_4c95_7f2d)
}
