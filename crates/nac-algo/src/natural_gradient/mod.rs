//! The natural-gradient learners: the paper's Natural Actor-Critic and its episodic form.
//!
//! Section 3 of the paper: the natural gradient `w = F⁻¹∇J` (Section 3.1, Eq. 3–8) read off
//! the LSTD-Q(λ) critic (Section 3.2, Table 1, Eq. 9–11) and followed by the actor once the
//! critic's `w` has settled; and the episodic Natural Actor-Critic of the journal version
//! (Peters & Schaal, Neurocomputing 2008, Table 2), which regresses whole-rollout returns.
//!
//! - [`nac`]: the Natural Actor-Critic learner (Table 1).
//! - [`lstd_q`]: its LSTD-Q(λ) critic, exact and recursive.
//! - [`convergence`]: when the critic's `w` has converged (Table 1, step 4).
//! - [`episodic_nac`]: episodic NAC (NC-2008 Table 2).
//! - [`batch`]: the batch natural gradient (the compatible regression on a batch of scores,
//!   GAE advantages, a KL-bounded step) for vectorized environments (issue 22).
//! - [`initial_normalization`]: the frozen normalization of a batch policy
//!   ([`BatchGaussian`](nac_policy::batch::BatchGaussian)) set from a batch of its initial
//!   behaviour, so that NAC and episodic NAC learn on the batch learner's policies.

pub mod batch;
pub mod convergence;
pub mod episodic_nac;
pub mod initial_normalization;
pub mod lstd_q;
pub mod nac;
