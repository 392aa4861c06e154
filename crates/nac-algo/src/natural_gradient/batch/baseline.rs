//! The linear value baseline: ridge least squares on features of the normalized
//! observation and of the time in the episode (rllab's and mjrl's `LinearBaseline`),
//! optionally with random Fourier features of the observation (a kernel critic).

use super::solve::{axpy, cholesky_solve};
use nac_policy::batch::{FourierFeatures, ObsNormalizer};
use rand::SeedableRng;

/// `V(s) = vᵀ x(s)` with `x = [ô, ô², τ, τ², τ³, 1, c(ô)]`, `ô` the policy's normalized
/// observation (clipped to ±10), `τ = t/H` the time in the episode over the horizon scale
/// `H`, and `c(ô)` the `K` random Fourier features of `ô` (an RBF kernel of bandwidth
/// `√n`, the projection drawn from a seed; none when `K = 0`). Fitted by ridge least
/// squares, the ridge `ridge · tr(XᵀX)/p` raised ×10 until the Cholesky factorization
/// succeeds (a component that never varies makes `XᵀX` singular; the ridge makes that
/// harmless). Zero before the first fit.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearBaseline {
    n: usize,
    horizon: f64,
    ridge: f64,
    fourier: Option<FourierFeatures>,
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
        Self::with_fourier(n, horizon, ridge, 0, 0)
    }

    /// As [`new`](Self::new), with `k` random Fourier features of the normalized observation
    /// (bandwidth `√n`, the projection and phases drawn from a PCG-64 generator seeded with
    /// `seed`, so the same `(k, seed)` gives the same baseline features). `k = 0`: none.
    pub fn with_fourier(n: usize, horizon: f64, ridge: f64, k: usize, seed: u64) -> Self {
        let fourier = (k > 0 && n > 0).then(|| {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
            FourierFeatures::new(n, k, (n as f64).sqrt(), &mut rng).expect("n ≥ 1, k ≥ 1, bandwidth √n > 0")
        });
        let p = 2 * n + 4 + fourier.as_ref().map_or(0, FourierFeatures::dim);
        Self {
            n,
            horizon,
            ridge,
            fourier,
            weights: vec![0.0; p],
            xtx: vec![0.0; p * p],
            xty: vec![0.0; p],
            x: vec![0.0; p],
        }
    }

    /// The observation dimension `n`.
    pub fn obs_dim(&self) -> usize {
        self.n
    }

    /// The number of features `p = 2n + 4 + K`.
    pub fn dim(&self) -> usize {
        self.weights.len()
    }

    /// `K`, the number of random Fourier features.
    pub fn fourier_features(&self) -> usize {
        self.fourier.as_ref().map_or(0, FourierFeatures::dim)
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

    fn features(
        n: usize,
        horizon: f64,
        fourier: Option<&FourierFeatures>,
        z: &ObsNormalizer,
        obs: &[f64],
        t: f64,
        x: &mut [f64],
    ) {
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
        if let Some(ff) = fourier {
            let (head, tail) = x.split_at_mut(2 * n + 4);
            ff.eval_with(|k| head[k], tail);
        }
    }

    /// `V` of a raw observation at time `t` of its episode.
    pub fn value(&mut self, z: &ObsNormalizer, obs: &[f64], t: f64) -> f64 {
        Self::features(self.n, self.horizon, self.fourier.as_ref(), z, obs, t, &mut self.x);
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
            Self::features(n, self.horizon, self.fourier.as_ref(), z, o, t, &mut self.x);
            for a in 0..p {
                let xa = self.x[a];
                self.xty[a] += xa * y;
                axpy(xa, &self.x[a..], &mut self.xtx[a * p + a..(a + 1) * p]);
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

/// The share of the variance of the targets `y` that the predictions `v` explain,
/// `1 − Var(y − v)/Var(y)` (NaN when `y` is constant).
pub fn explained_variance(y: &[f64], v: &[f64]) -> f64 {
    fn variance(xs: impl Iterator<Item = f64> + Clone, n: f64) -> f64 {
        let mean = xs.clone().sum::<f64>() / n;
        xs.map(|x| (x - mean) * (x - mean)).sum::<f64>() / n
    }
    let n = y.len() as f64;
    let vy = variance(y.iter().copied(), n);
    let ve = variance(y.iter().zip(v).map(|(a, b)| a - b), n);
    if vy > 0.0 { 1.0 - ve / vy } else { f64::NAN }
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

    /// A value that is not quadratic in the observation (`sin 3ô₀ · cos 2ô₁`): held out, the
    /// quadratic baseline explains little of it, the one with Fourier features most of it;
    /// the same seed gives the same features, another seed other ones.
    #[test]
    fn fourier_features_let_the_baseline_fit_a_value_the_quadratic_one_cannot() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let rows = 3000;
        let obs: Vec<f64> = (0..rows * 2).map(|_| rng.random::<f64>() * 4.0 - 2.0).collect();
        let mut z = ObsNormalizer::new(2);
        z.merge_batch(&obs);
        let times = vec![0.0; rows];
        let value = |o: &[f64]| {
            let (u, v) = (z.normalize_component(0, o[0]), z.normalize_component(1, o[1]));
            (3.0 * u).sin() * (2.0 * v).cos()
        };
        let targets: Vec<f64> = obs.chunks(2).map(value).collect();
        let (fit_rows, test) = (2000, 2000..rows);
        let held_out = |b: &mut LinearBaseline| {
            assert!(b.fit(&z, &obs[..fit_rows * 2], &times[..fit_rows], &targets[..fit_rows]).is_some());
            let v: Vec<f64> = test.clone().map(|r| b.value(&z, &obs[r * 2..r * 2 + 2], 0.0)).collect();
            explained_variance(&targets[test.clone()], &v)
        };
        let mut quad = LinearBaseline::new(2, 100.0, 1e-9);
        let mut four = LinearBaseline::with_fourier(2, 100.0, 1e-9, 200, 11);
        assert_eq!((quad.fourier_features(), four.fourier_features(), four.dim()), (0, 200, 208));
        let (eq, ef) = (held_out(&mut quad), held_out(&mut four));
        assert!(eq < 0.2, "the quadratic baseline explains {eq}");
        assert!(ef > 0.9, "the Fourier baseline explains only {ef}");
        let mut again = LinearBaseline::with_fourier(2, 100.0, 1e-9, 200, 11);
        held_out(&mut again);
        assert_eq!(again.weights(), four.weights());
        let mut other = LinearBaseline::with_fourier(2, 100.0, 1e-9, 200, 12);
        held_out(&mut other);
        assert_ne!(other.weights(), four.weights());
    }

    #[test]
    fn explained_variance_is_one_for_a_perfect_fit_zero_for_the_mean_and_nan_for_constants() {
        let y = [1.0, 2.0, 4.0, 7.0];
        assert_eq!(explained_variance(&y, &y), 1.0);
        assert!(explained_variance(&y, &[3.5; 4]).abs() < 1e-15);
        // a shift is explained (only the variance of the error counts), a sign flip is not
        assert!((explained_variance(&y, &[2.0, 3.0, 5.0, 8.0]) - 1.0).abs() < 1e-15);
        assert!((explained_variance(&y, &[-1.0, -2.0, -4.0, -7.0]) - -3.0).abs() < 1e-12);
        assert!(explained_variance(&[2.0; 3], &[1.0, 2.0, 3.0]).is_nan());
    }
}
