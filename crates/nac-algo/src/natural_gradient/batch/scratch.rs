//! The buffers of one batch of rollouts over `num_envs` copies: held by the learner
//! (`learner.rs`) across iterations, filled by the executor's loop (`rollout.rs`).

/// The copies' states and per-step outputs, allocated once.
#[derive(Debug, Clone)]
pub(crate) struct RolloutScratch {
    pub(super) x: Vec<f64>,
    pub(super) x_next: Vec<f64>,
    pub(super) u: Vec<f64>,
    pub(super) r: Vec<f64>,
    pub(super) term: Vec<bool>,
    pub(super) trunc: Vec<bool>,
}

impl RolloutScratch {
    pub(crate) fn new(e: usize, n: usize, m: usize) -> Self {
        Self {
            x: vec![0.0; e * n],
            x_next: vec![0.0; e * n],
            u: vec![0.0; e * m],
            r: vec![0.0; e],
            term: vec![false; e],
            trunc: vec![false; e],
        }
    }
}
