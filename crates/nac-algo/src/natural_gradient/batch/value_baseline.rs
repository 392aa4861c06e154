//! The learner's value baseline: the linear one (the default) or the MLP critic.

use super::baseline::LinearBaseline;
use super::mlp_baseline::MlpBaseline;
use nac_policy::batch::ObsNormalizer;

/// Which baseline the learner fits (`BatchNgParams::baseline_mlp` chooses).
#[derive(Debug, Clone, PartialEq)]
pub enum Baseline {
    /// Ridge least squares on `[ô, ô², τ, τ², τ³, 1]` and optional Fourier features.
    Linear(LinearBaseline),
    /// Two tanh layers fitted by Adam (boxed: its buffers make it large).
    Mlp(Box<MlpBaseline>),
}

impl Baseline {
    /// `V` of a raw observation at time `t` of its episode.
    pub fn value(&mut self, z: &ObsNormalizer, obs: &[f64], t: f64) -> f64 {
        match self {
            Self::Linear(b) => b.value(z, obs, t),
            Self::Mlp(b) => b.value(z, obs, t),
        }
    }

    /// `V` of the rows `obs` (raw, row-major `rows × n`) at times `times` into `out` (the MLP
    /// critic's as matrix products).
    ///
    /// # Panics
    /// If `obs`, `times` and `out` disagree on the rows.
    pub fn values(&mut self, z: &ObsNormalizer, obs: &[f64], times: &[f64], out: &mut [f64]) {
        match self {
            Self::Linear(b) => {
                let n = b.obs_dim();
                assert!(obs.len() == times.len() * n && out.len() == times.len(), "values: rows disagree");
                for ((o, t), v) in obs.chunks_exact(n).zip(times).zip(out.iter_mut()) {
                    *v = b.value(z, o, *t);
                }
            }
            Self::Mlp(b) => b.values(z, obs, times, out),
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
