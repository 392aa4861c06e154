//! The learner's value baseline: the linear one (the default) or the MLP critic.

use super::baseline::LinearBaseline;
use super::mlp_baseline::MlpBaseline;
use nac_policy::batch::ObsNormalizer;

/// Which baseline the learner fits (`BatchNgParams::baseline_mlp` chooses).
#[derive(Debug, Clone, PartialEq)]
pub enum Baseline {
    /// Ridge least squares on `[ô, ô², τ, τ², τ³, 1]` and optional Fourier features.
    Linear(LinearBaseline),
    /// Two tanh layers fitted by Adam.
    Mlp(MlpBaseline),
}

impl Baseline {
    /// `V` of a raw observation at time `t` of its episode.
    pub fn value(&mut self, z: &ObsNormalizer, obs: &[f64], t: f64) -> f64 {
        match self {
            Self::Linear(b) => b.value(z, obs, t),
            Self::Mlp(b) => b.value(z, obs, t),
        }
    }

    /// Fits to `targets` (see each kind); `false` when the fit failed and the old state was
    /// kept.
    pub fn fit(&mut self, z: &ObsNormalizer, obs: &[f64], times: &[f64], targets: &[f64]) -> bool {
        match self {
            Self::Linear(b) => b.fit(z, obs, times, targets).is_some(),
            Self::Mlp(b) => b.fit(z, obs, times, targets).is_some(),
        }
    }

    /// The state as one vector (a checkpoint).
    pub fn weights(&self) -> Vec<f64> {
        match self {
            Self::Linear(b) => b.weights().to_vec(),
            Self::Mlp(b) => b.weights(),
        }
    }

    /// Restores [`weights`](Self::weights); `false` for a wrong length or value.
    pub fn set_weights(&mut self, w: &[f64]) -> bool {
        match self {
            Self::Linear(b) => b.set_weights(w),
            Self::Mlp(b) => b.set_weights(w),
        }
    }

    /// `K`, the linear baseline's random Fourier features (0 for the MLP critic).
    pub fn fourier_features(&self) -> usize {
        match self {
            Self::Linear(b) => b.fourier_features(),
            Self::Mlp(_) => 0,
        }
    }
}
