//! Running mean and variance of observations, merged one batch at a time.

use crate::PolicyError;
use crate::error::invalid;

/// The variance floor of the normalization `(o − μ)/√(σ² + VAR_EPS)`.
pub const VAR_EPS: f64 = 1e-8;

/// The clip of a normalized observation: `ô ∈ [−CLIP, CLIP]`.
pub const CLIP: f64 = 10.0;

/// The running mean and variance of observations, applied as
/// `ô = clip((o − μ)/√(σ² + 1e-8), ±10)`.
///
/// The statistics grow by [`merge_batch`](ObsNormalizer::merge_batch) — the parallel Welford
/// merge (Chan, Golub & LeVeque) of a whole batch with the running counts, so the order of
/// the rows inside a batch does not matter beyond rounding — and are otherwise frozen:
/// [`normalize`](ObsNormalizer::normalize) never changes them. Before any batch the
/// normalization is the identity (`μ = 0`, `σ² = 1`). A component that never varies has
/// `σ² = 0` and normalizes to `(o − μ)/1e-4`, 0 for the constant value: no division by zero
/// and no singular matrix downstream.
#[derive(Debug, Clone, PartialEq)]
pub struct ObsNormalizer {
    count: f64,
    mean: Vec<f64>,
    /// Σ (o − μ)² over the rows seen (Welford's `M₂`).
    m2: Vec<f64>,
    /// `1/√(σ² + VAR_EPS)`, recomputed on every merge.
    inv_std: Vec<f64>,
}

impl ObsNormalizer {
    /// The identity normalization of `n`-dimensional observations (no batch seen).
    pub fn new(n: usize) -> Self {
        Self { count: 0.0, mean: vec![0.0; n], m2: vec![0.0; n], inv_std: vec![1.0; n] }
    }

    /// Rebuilds a normalizer from stored statistics (`count` rows, their mean and `M₂`).
    ///
    /// Errors: [`PolicyError::InvalidArgument`] for lengths that differ, a negative or
    /// non-finite count or `M₂`, a non-finite mean.
    pub fn from_stats(count: f64, mean: Vec<f64>, m2: Vec<f64>) -> Result<Self, PolicyError> {
        if mean.len() != m2.len() {
            return Err(invalid("m2", format!("length {} differs from the mean's {}", m2.len(), mean.len())));
        }
        if !(count.is_finite() && count >= 0.0) {
            return Err(invalid("count", format!("{count} is not a finite count ≥ 0")));
        }
        if mean.iter().any(|v| !v.is_finite()) || m2.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(invalid("mean", "the statistics must be finite (M₂ ≥ 0)"));
        }
        let n = mean.len();
        let mut z = Self { count, mean, m2, inv_std: vec![1.0; n] };
        z.refresh();
        Ok(z)
    }

    fn refresh(&mut self) {
        if self.count > 0.0 {
            for (s, m2) in self.inv_std.iter_mut().zip(&self.m2) {
                *s = 1.0 / (m2 / self.count + VAR_EPS).sqrt();
            }
        }
    }

    /// The dimension of the observations.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Rows merged so far.
    pub fn count(&self) -> f64 {
        self.count
    }

    /// The running mean `μ`.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// Welford's `M₂ = Σ (o − μ)²` per component.
    pub fn m2(&self) -> &[f64] {
        &self.m2
    }

    /// The variance `σ² = M₂ / count` of component `k` (1 before any batch).
    pub fn variance(&self, k: usize) -> f64 {
        if self.count > 0.0 { self.m2[k] / self.count } else { 1.0 }
    }

    /// `1/√(σ² + 1e-8)` per component (1 before any batch).
    pub fn inv_std(&self) -> &[f64] {
        &self.inv_std
    }

    /// Merges the rows of `obs` (row-major, `rows × dim`) into the statistics.
    ///
    /// The batch's own mean and `M₂` are computed in two passes and then merged:
    /// `μ = μ_a + δ n_b/n`, `M₂ = M₂_a + M₂_b + δ² n_a n_b/n` with `δ = μ_b − μ_a`.
    /// Allocation-free. Non-finite rows must be refused by the caller first.
    pub fn merge_batch(&mut self, obs: &[f64]) {
        let n = self.dim();
        if n == 0 || obs.is_empty() {
            return;
        }
        debug_assert_eq!(obs.len() % n, 0);
        let rows = obs.len() / n;
        let nb = rows as f64;
        let na = self.count;
        let tot = na + nb;
        for k in 0..n {
            let mut s = 0.0;
            for r in 0..rows {
                s += obs[r * n + k];
            }
            let mb = s / nb;
            let mut m2b = 0.0;
            for r in 0..rows {
                let d = obs[r * n + k] - mb;
                m2b += d * d;
            }
            let delta = mb - self.mean[k];
            self.mean[k] += delta * nb / tot;
            self.m2[k] += m2b + delta * delta * na * nb / tot;
        }
        self.count = tot;
        self.refresh();
    }

    /// `ô_k = clip((o_k − μ_k)/√(σ_k² + 1e-8), ±10)`.
    #[inline]
    pub fn normalize_component(&self, k: usize, o: f64) -> f64 {
        ((o - self.mean[k]) * self.inv_std[k]).clamp(-CLIP, CLIP)
    }

    /// Normalizes one observation `o` into `out` (both of length `dim`).
    pub fn normalize(&self, o: &[f64], out: &mut [f64]) {
        for (k, (d, &v)) in out.iter_mut().zip(o).enumerate() {
            *d = self.normalize_component(k, v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batch_merges_equal_the_statistics_of_all_rows() {
        // three batches of a 2-D stream against the two-pass mean and variance of all rows
        let rows: Vec<[f64; 2]> = (0..57).map(|i| [(i as f64 * 0.37).sin() * 3.0 + 1.0, 5.0]).collect();
        let mut z = ObsNormalizer::new(2);
        for chunk in [&rows[..10], &rows[10..11], &rows[11..]] {
            let flat: Vec<f64> = chunk.iter().flatten().copied().collect();
            z.merge_batch(&flat);
        }
        let n = rows.len() as f64;
        let mean0 = rows.iter().map(|r| r[0]).sum::<f64>() / n;
        let var0 = rows.iter().map(|r| (r[0] - mean0).powi(2)).sum::<f64>() / n;
        assert_eq!(z.count(), 57.0);
        assert!((z.mean()[0] - mean0).abs() < 1e-13 && (z.variance(0) - var0).abs() < 1e-12);
        // a constant component: variance 0, the constant normalizes to 0, nothing infinite
        assert_eq!(z.variance(1), 0.0);
        assert_eq!(z.normalize_component(1, 5.0), 0.0);
        assert_eq!(z.normalize_component(1, 6.0), CLIP);
        let mut out = [0.0; 2];
        z.normalize(&[mean0 + var0.sqrt(), 5.0], &mut out);
        assert!((out[0] - 1.0).abs() < 1e-6, "{out:?}");
    }

    #[test]
    fn stored_statistics_round_trip_and_bad_ones_are_refused() {
        let mut z = ObsNormalizer::new(1);
        z.merge_batch(&[1.0, 2.0, 4.0]);
        let back = ObsNormalizer::from_stats(z.count(), z.mean().to_vec(), z.m2().to_vec()).unwrap();
        assert_eq!(back, z);
        assert!(ObsNormalizer::from_stats(-1.0, vec![0.0], vec![0.0]).is_err());
        assert!(ObsNormalizer::from_stats(1.0, vec![f64::NAN], vec![0.0]).is_err());
        assert!(ObsNormalizer::from_stats(1.0, vec![0.0], vec![-1.0]).is_err());
        assert!(ObsNormalizer::from_stats(1.0, vec![0.0], vec![0.0, 1.0]).is_err());
    }
}
