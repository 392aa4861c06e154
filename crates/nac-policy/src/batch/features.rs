//! Feature maps of the normalized observation: the identity and random Fourier features.

use super::mlp::MlpFeatures;
use crate::PolicyError;
use crate::error::invalid;
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};

/// Random Fourier features `φ_j(ô) = √(2/D) cos(P_j·ô/ν + c_j)`, `j = 1…D` (Rahimi & Recht
/// 2007): a `D`-dimensional approximation of the RBF kernel `exp(−‖ô − ô'‖²/(2ν²))`.
///
/// `P ~ N(0, I)` (`D × n`) and `c ~ U(0, 2π)` are drawn once from the generator given to
/// [`new`](FourierFeatures::new) and stored with the policy; the bandwidth `ν` is set by the
/// learner from its first batch by [`median_bandwidth`].
#[derive(Debug, Clone, PartialEq)]
pub struct FourierFeatures {
    n: usize,
    proj: Vec<f64>,
    phase: Vec<f64>,
    bandwidth: f64,
    scale: f64,
}

impl FourierFeatures {
    /// `d` features of `n`-dimensional normalized observations with bandwidth `bandwidth`,
    /// the projection and phases drawn from `rng`.
    ///
    /// Errors: `n = 0`, `d = 0`, a bandwidth that is not finite and positive.
    pub fn new<R: Rng + ?Sized>(
        n: usize,
        d: usize,
        bandwidth: f64,
        rng: &mut R,
    ) -> Result<Self, PolicyError> {
        if n == 0 || d == 0 {
            return Err(invalid("features", format!("need n ≥ 1 and D ≥ 1, got n = {n}, D = {d}")));
        }
        let proj: Vec<f64> = (0..d * n).map(|_| StandardNormal.sample(rng)).collect();
        let phase: Vec<f64> = (0..d).map(|_| rng.random::<f64>() * std::f64::consts::TAU).collect();
        Self::from_parts(n, proj, phase, bandwidth)
    }

    /// Rebuilds the map from a stored projection (`D × n`, row-major), phases and bandwidth.
    ///
    /// Errors: inconsistent lengths, non-finite entries, a bandwidth that is not finite and
    /// positive.
    pub fn from_parts(
        n: usize,
        proj: Vec<f64>,
        phase: Vec<f64>,
        bandwidth: f64,
    ) -> Result<Self, PolicyError> {
        let d = phase.len();
        if n == 0 || d == 0 || proj.len() != d * n {
            return Err(invalid(
                "features",
                format!("projection of length {} does not fit D = {d}, n = {n}", proj.len()),
            ));
        }
        if proj.iter().chain(&phase).any(|v| !v.is_finite()) {
            return Err(invalid("features", "the projection and phases must be finite"));
        }
        let mut f = Self { n, proj, phase, bandwidth: 1.0, scale: (2.0 / d as f64).sqrt() };
        f.set_bandwidth(bandwidth)?;
        Ok(f)
    }

    /// The input dimension `n`.
    pub fn input_dim(&self) -> usize {
        self.n
    }

    /// The number of features `D`.
    pub fn dim(&self) -> usize {
        self.phase.len()
    }

    /// The projection `P` (`D × n`, row-major).
    pub fn projection(&self) -> &[f64] {
        &self.proj
    }

    /// The phases `c`.
    pub fn phases(&self) -> &[f64] {
        &self.phase
    }

    /// The bandwidth `ν`.
    pub fn bandwidth(&self) -> f64 {
        self.bandwidth
    }

    /// Sets the bandwidth `ν`. Errors: not finite and positive.
    pub fn set_bandwidth(&mut self, bandwidth: f64) -> Result<(), PolicyError> {
        if !(bandwidth.is_finite() && bandwidth > 0.0) {
            return Err(invalid("bandwidth", format!("{bandwidth} must be finite and positive")));
        }
        self.bandwidth = bandwidth;
        Ok(())
    }

    /// Re-expresses `P` and `c` for a normalization that changed from mean `m0`, inverse
    /// scale `s0` to `m1`, `s1`, keeping `P·ô/ν + c` the same function of the raw observation.
    pub(crate) fn reexpress(&mut self, m0: &[f64], s0: &[f64], m1: &[f64], s1: &[f64]) {
        let n = self.n;
        for j in 0..self.phase.len() {
            let row = &mut self.proj[j * n..(j + 1) * n];
            let mut shift = 0.0;
            for k in 0..n {
                shift += row[k] * s0[k] * (m1[k] - m0[k]);
                row[k] *= s0[k] / s1[k];
            }
            self.phase[j] += shift / self.bandwidth;
        }
    }

    /// Writes `φ(ô)` into `out` (length `D`) for a normalized observation `z` (length `n`).
    #[inline]
    pub fn eval(&self, z: &[f64], out: &mut [f64]) {
        self.eval_with(|k| z[k], out)
    }

    /// Writes `φ(ô)` into `out` (length `D`), reading component `k` of the normalized
    /// observation as `z(k)` (so a caller can normalize on the fly, without a buffer).
    #[inline]
    pub fn eval_with(&self, z: impl Fn(usize) -> f64, out: &mut [f64]) {
        let n = self.n;
        let inv = 1.0 / self.bandwidth;
        for (j, o) in out.iter_mut().enumerate() {
            let row = &self.proj[j * n..(j + 1) * n];
            let mut dot = 0.0;
            for (k, p) in row.iter().enumerate() {
                dot += p * z(k);
            }
            *o = self.scale * (dot * inv + self.phase[j]).cos();
        }
    }
}

/// The median heuristic: the median Euclidean distance between pairs of rows of `z`
/// (row-major, `rows × n`), over at most `max_rows` rows taken evenly spaced. `None` when
/// fewer than two rows or the median is 0 (all sampled rows equal).
pub fn median_bandwidth(z: &[f64], n: usize, max_rows: usize) -> Option<f64> {
    if n == 0 {
        return None;
    }
    let rows = z.len() / n;
    let take = rows.min(max_rows.max(2));
    if take < 2 {
        return None;
    }
    let pick: Vec<usize> = (0..take).map(|i| i * rows / take).collect();
    let mut d = Vec::with_capacity(take * (take - 1) / 2);
    for (a, &i) in pick.iter().enumerate() {
        for &j in &pick[a + 1..] {
            let s: f64 = (0..n).map(|k| (z[i * n + k] - z[j * n + k]).powi(2)).sum();
            d.push(s.sqrt());
        }
    }
    let mid = d.len() / 2;
    let (_, m, _) = d.select_nth_unstable_by(mid, f64::total_cmp);
    (*m > 0.0 && m.is_finite()).then_some(*m)
}

/// What the Gaussian head's mean is linear in: the normalized observation itself, random
/// Fourier features of it, or the output of two tanh layers of it. A constant 1 is always
/// appended (the bias).
#[derive(Debug, Clone, PartialEq)]
pub enum FeatureMap {
    /// `φ(ô) = ô`: the linear policy.
    Linear,
    /// `φ(ô)` = random Fourier features: the RBF policy.
    Fourier(FourierFeatures),
    /// `φ(ô) = tanh(W₂ tanh(W₁ ô + b₁) + b₂)`: the MLP policy, whose features have parameters
    /// of their own (part of the policy's θ).
    Mlp(MlpFeatures),
}

impl FeatureMap {
    /// The number of features before the bias, for `n`-dimensional observations.
    pub fn dim(&self, n: usize) -> usize {
        match self {
            Self::Linear => n,
            Self::Fourier(f) => f.dim(),
            Self::Mlp(h) => h.dim(),
        }
    }

    /// The parameters of the map itself that the policy's θ carries (0 but for the MLP).
    pub fn num_params(&self) -> usize {
        match self {
            Self::Linear | Self::Fourier(_) => 0,
            Self::Mlp(h) => h.num_params(),
        }
    }

    /// Whether the features depend on θ (the MLP's): then a stored feature row is stale once
    /// θ moves, and the score needs the observation, not only the row.
    pub fn has_params(&self) -> bool {
        matches!(self, Self::Mlp(_))
    }

    /// A short name: `"linear"`, `"rff"` or `"mlp"`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Linear => "linear",
            Self::Fourier(_) => "rff",
            Self::Mlp(_) => "mlp",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_pcg::Pcg64;

    #[test]
    fn fourier_features_approximate_the_rbf_kernel() {
        // ⟨φ(x), φ(y)⟩ → exp(−‖x − y‖²/(2ν²)) with error O(1/√D)
        let f = FourierFeatures::new(3, 20_000, 1.5, &mut Pcg64::new(5, 0)).unwrap();
        let (x, y) = ([0.3, -1.0, 0.5], [1.0, 0.2, 0.0]);
        let (mut fx, mut fy) = (vec![0.0; 20_000], vec![0.0; 20_000]);
        f.eval(&x, &mut fx);
        f.eval(&y, &mut fy);
        let k: f64 = fx.iter().zip(&fy).map(|(a, b)| a * b).sum();
        let d2: f64 = x.iter().zip(&y).map(|(a, b)| (a - b) * (a - b)).sum();
        let exact = (-d2 / (2.0 * 1.5 * 1.5)).exp();
        assert!((k - exact).abs() < 0.03, "{k} vs {exact}");
        // the same seed gives the same map
        assert_eq!(f, FourierFeatures::new(3, 20_000, 1.5, &mut Pcg64::new(5, 0)).unwrap());
    }

    #[test]
    fn median_heuristic_on_known_points() {
        // points 0, 1, 3 on a line: distances 1, 2, 3, median 2
        assert_eq!(median_bandwidth(&[0.0, 1.0, 3.0], 1, 100), Some(2.0));
        assert_eq!(median_bandwidth(&[1.0, 1.0], 1, 100), None);
        assert_eq!(median_bandwidth(&[1.0], 1, 100), None);
        assert!(FourierFeatures::new(1, 4, 0.0, &mut Pcg64::new(1, 0)).is_err());
    }
}
