//! The linear value baseline: ridge least squares on features of the normalized
//! observation and of the time in the episode (rllab's and mjrl's `LinearBaseline`).

use super::solve::cholesky_solve;
use nac_policy::batch::ObsNormalizer;

/// `V(s) = vᵀ x(s)` with `x = [ô, ô², τ, τ², τ³, 1]`, `ô` the policy's normalized
/// observation (clipped to ±10), `τ = t/H` the time in the episode over the horizon scale
/// `H`. Fitted by ridge least squares, the ridge `ridge · tr(XᵀX)/p` raised ×10 until the
/// Cholesky factorization succeeds (a component that never varies makes `XᵀX` singular;
/// the ridge makes that harmless). Zero before the first fit.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearBaseline {
    n: usize,
    horizon: f64,
    ridge: f64,
    weights: Vec<f64>,
    // scratch, reused every batch
    xtx: Vec<f64>,
    xty: Vec<f64>,
    x: Vec<f64>,
}

impl LinearBaseline {
    /// A zero baseline for `n`-dimensional observations, time scale `horizon`, relative
    /// ridge `ridge`.
    pub fn new(n: usize, horizon: f64, ridge: f64) -> Self {
        let p = 2 * n + 4;
        Self {
            n,
            horizon,
            ridge,
            weights: vec![0.0; p],
            xtx: vec![0.0; p * p],
            xty: vec![0.0; p],
            x: vec![0.0; p],
        }
    }

    /// The number of features `p = 2n + 4`.
    pub fn dim(&self) -> usize {
        2 * self.n + 4
    }

    /// The weights `v`.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Replaces the weights (a checkpoint). Returns `false` for a wrong length.
    pub fn set_weights(&mut self, w: &[f64]) -> bool {
        if w.len() != self.weights.len() || w.iter().any(|v| !v.is_finite()) {
            return false;
        }
        self.weights.copy_from_slice(w);
        true
    }

    fn features(n: usize, horizon: f64, z: &ObsNormalizer, obs: &[f64], t: f64, x: &mut [f64]) {
        for k in 0..n {
            let o = z.normalize_component(k, obs[k]);
            x[k] = o;
            x[n + k] = o * o;
        }
        let tau = t / horizon;
        x[2 * n] = tau;
        x[2 * n + 1] = tau * tau;
        x[2 * n + 2] = tau * tau * tau;
        x[2 * n + 3] = 1.0;
    }

    /// `V` of a raw observation at time `t` of its episode.
    pub fn value(&mut self, z: &ObsNormalizer, obs: &[f64], t: f64) -> f64 {
        Self::features(self.n, self.horizon, z, obs, t, &mut self.x);
        self.x.iter().zip(&self.weights).map(|(a, b)| a * b).sum()
    }

    /// Fits `v` to `targets` over the rows `obs` (row-major `rows × n`) at times `times`.
    /// Returns the relative ridge used, or `None` when no ridge up to `1e6` gave a finite
    /// solution (the old weights are kept).
    pub fn fit(&mut self, z: &ObsNormalizer, obs: &[f64], times: &[f64], targets: &[f64]) -> Option<f64> {
        let (n, p) = (self.n, self.dim());
        self.xtx.iter_mut().for_each(|v| *v = 0.0);
        self.xty.iter_mut().for_each(|v| *v = 0.0);
        for ((o, &t), &y) in obs.chunks_exact(n).zip(times).zip(targets) {
            Self::features(n, self.horizon, z, o, t, &mut self.x);
            for a in 0..p {
                let xa = self.x[a];
                self.xty[a] += xa * y;
                for b in a..p {
                    self.xtx[a * p + b] += xa * self.x[b];
                }
            }
        }
        for a in 0..p {
            for b in 0..a {
                self.xtx[a * p + b] = self.xtx[b * p + a];
            }
        }
        let tr = (0..p).map(|a| self.xtx[a * p + a]).sum::<f64>() / p as f64;
        let mut rel = self.ridge;
        let mut a = self.xtx.clone();
        let mut b = self.xty.clone();
        while rel <= 1e6 {
            a.copy_from_slice(&self.xtx);
            b.copy_from_slice(&self.xty);
            if cholesky_solve(&mut a, p, rel * tr + f64::MIN_POSITIVE, &mut b) {
                self.weights.copy_from_slice(&b);
                return Some(rel);
            }
            rel *= 10.0;
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_baseline_recovers_a_linear_value_and_survives_constant_components() {
        // V = 2ô₀ − ô₀² + 3τ + 1 with a second component that never varies
        let mut z = ObsNormalizer::new(2);
        let obs: Vec<f64> = (0..200).flat_map(|i| [((i as f64) * 0.1).sin(), 4.0]).collect();
        z.merge_batch(&obs);
        let times: Vec<f64> = (0..200).map(|i| (i % 50) as f64).collect();
        let targets: Vec<f64> = obs
            .chunks(2)
            .zip(&times)
            .map(|(o, &t)| {
                let u = z.normalize_component(0, o[0]);
                2.0 * u - u * u + 3.0 * t / 100.0 + 1.0
            })
            .collect();
        let mut b = LinearBaseline::new(2, 100.0, 1e-9);
        assert!(b.fit(&z, &obs, &times, &targets).is_some());
        for (o, (&t, &y)) in obs.chunks(2).zip(times.iter().zip(&targets)).step_by(17) {
            assert!((b.value(&z, o, t) - y).abs() < 1e-5, "{} vs {y}", b.value(&z, o, t));
        }
    }
}
