//! The analytic Fisher matrix of a batch for a policy whose features have parameters (the
//! MLP): the average over the batch's observations of the per-observation analytic Fisher
//! `J(o)ᵀ Σ⁻¹ J(o) ⊕ 2I` ([`BatchGaussian::fisher_vector_at`]), matrix-free — a
//! forward-mode and a backward pass per row and product, `O(N · cost of the network)`, with
//! no `N × d` matrix. This is the Fisher TRPO uses (the Hessian of the mean KL divergence).
//! It is not block diagonal, so the rows' [`FisherBatch`](super::solve::FisherBatch) cannot
//! form it.

use nac_policy::batch::{BatchGaussian, Workspace};

/// A view of the batch: the policy and the raw observations (row-major `rows × n`).
#[derive(Debug, Clone, Copy)]
pub struct GaussNewtonBatch<'a> {
    /// The policy at the batch's θ.
    pub policy: &'a BatchGaussian,
    /// The batch's raw observations (its rows: `obs.len() / n`).
    pub obs: &'a [f64],
}

impl GaussNewtonBatch<'_> {
    /// `out = F v`, `F = (1/N) Σₜ F(oₜ)`.
    pub fn apply(&self, v: &[f64], ws: &mut Workspace, out: &mut [f64]) {
        let n = self.policy.obs_dim();
        out.iter_mut().for_each(|o| *o = 0.0);
        let rows = self.obs.chunks_exact(n).map(|o| self.policy.fisher_vector_at(o, v, ws, out)).count();
        let inv = 1.0 / rows as f64;
        out.iter_mut().for_each(|o| *o *= inv);
    }
}
