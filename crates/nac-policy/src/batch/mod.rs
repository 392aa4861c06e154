//! Policies for batches of observations, the policies of the batch natural-gradient learner:
//! observation normalization, linear and random-Fourier-feature Gaussian policies, and their
//! versioned file.
//!
//! * [`ObsNormalizer`]: running mean and variance (a parallel Welford merge per batch),
//!   `ô = clip((o − μ)/√(σ² + 1e-8), ±10)`, frozen between merges and stored with the policy;
//! * [`FeatureMap`]: the identity (the linear policy) or [`FourierFeatures`]
//!   `φ(ô) = √(2/D) cos(P ô/ν + c)` (the RBF policy; `P`, `c` from the seed, `ν` by the
//!   [`median_bandwidth`] heuristic), or [`MlpFeatures`] `φ(ô) = tanh(W₂ tanh(W₁ ô + b₁) + b₂)`
//!   (the MLP policy; its layers are part of θ, with a hand-written backward pass);
//! * [`BatchGaussian`]: `a ~ N(W [φ(ô), 1], diag σ²)` with one state-independent `log σ`
//!   per action dimension; feature rows, means, samples and scores without allocation (from
//!   a stored feature row, or from the observation with a reused [`Workspace`]);
//! * the file ([`BatchGaussian::save`], [`BatchGaussian::load`]): versioned, checksummed,
//!   written atomically ([`codec`]);
//! * [`BatchGaussian`] as a [`Policy`](crate::Policy) (`as_policy.rs`): the state is the raw
//!   observation, normalized inside by the frozen normalizer
//!   ([`BatchGaussian::initialize_normalization`]), so the paper's learners (NAC, episodic
//!   NAC) run on the same policies as the batch learner; [`NormalizedQuadraticBasis`], the
//!   value basis of NAC's critic over the same normalized observation.
//!
//! ```
//! use nac_policy::batch::BatchGaussian;
//! use rand_pcg::Pcg64;
//!
//! let mut rng = Pcg64::new(7, 0);
//! let mut pi = BatchGaussian::fourier(3, 1, 100, &[-0.7], &mut rng).unwrap();
//! pi.normalizer_mut().merge_batch(&[0.0, 1.0, 2.0, 1.0, -1.0, 0.5]); // two observations
//! let (mut phi, mut a, mut psi) = (vec![0.0; pi.feature_dim()], [0.0], vec![0.0; pi.num_params()]);
//! pi.features(&[0.5, 0.0, 1.0], &mut phi);
//! pi.sample_from_features(&phi, &mut rng, &mut a);
//! pi.score_from_features(&phi, &a, &mut psi); // ψ = ∇θ log π(a | o)
//! let back = BatchGaussian::from_bytes(&pi.to_bytes()).unwrap();
//! assert_eq!(back, pi);
//! ```

mod as_policy;
pub mod codec;
mod features;
mod file;
mod fisher;
mod gaussian;
mod init;
mod mlp;
mod normalizer;
mod tanh;
mod value_basis;

pub use as_policy::STACK_FEATURE_ROW;
pub use codec::FileError;
pub use features::{FeatureMap, FourierFeatures, median_bandwidth};
pub use file::{POLICY_FORMAT_VERSION, POLICY_MAGIC};
pub use gaussian::{BatchGaussian, MAX_LOG_STD, MIN_LOG_STD, Workspace};
pub use init::MlpInit;
pub use mlp::MlpFeatures;
pub use normalizer::{CLIP, ObsNormalizer, VAR_EPS};
pub use tanh::{tanh, tanh_biased, tanh_biased_rows};
pub use value_basis::NormalizedQuadraticBasis;
