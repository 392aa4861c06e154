//! An MLP value baseline (TRPO's and PPO's critic): `V(s) = μ_y + σ_y (vᵀ[h(x), 1])` with
//! `h` two tanh layers ([`MlpFeatures`]) of `x = [ô, t/H]`, fitted to the batch's value
//! targets by Adam on the mean squared error, `epochs` passes in shuffled minibatches.
//!
//! The targets are standardized per fit (`μ_y`, `σ_y` of the batch): the head is first
//! rescaled so the network's predictions in raw units do not change (so a fit starts from the
//! previous critic), then Adam fits the standardized targets — the learning rate means the
//! same for returns of 1 and of 1 000 (sb3 reaches the same end by normalizing rewards).

use nac_policy::batch::{MlpFeatures, ObsNormalizer};
use rand::SeedableRng;
use rand::seq::SliceRandom;

/// The settings of [`MlpBaseline`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MlpBaselineParams {
    /// The two layer sizes.
    pub hidden: [usize; 2],
    /// Passes over the batch per fit.
    pub epochs: usize,
    /// Minibatch size.
    pub minibatch: usize,
    /// Adam's learning rate.
    pub learning_rate: f64,
}

impl Default for MlpBaselineParams {
    /// sb3-contrib TRPO's critic in rl-baselines3-zoo's MuJoCo setting: 64-64 tanh, 20
    /// epochs of minibatches of 128, Adam at 1e-3.
    fn default() -> Self {
        Self { hidden: [64, 64], epochs: 20, minibatch: 128, learning_rate: 1e-3 }
    }
}

/// The MLP critic (module docs). Its state — weights, Adam's moments, the target scale, the
/// fit count — is one vector ([`weights`](Self::weights)) for a checkpoint.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpBaseline {
    n: usize,
    horizon: f64,
    params: MlpBaselineParams,
    seed: u64,
    net: MlpFeatures,
    /// `[v (h₂ + 1), body]`
    theta: Vec<f64>,
    m: Vec<f64>,
    v: Vec<f64>,
    adam_t: f64,
    mean_y: f64,
    std_y: f64,
    fits: u64,
    // scratch
    x: Vec<f64>,
    a1: Vec<f64>,
    h: Vec<f64>,
    g: Vec<f64>,
    grad: Vec<f64>,
    body_grad: Vec<f64>,
    order: Vec<usize>,
}

impl MlpBaseline {
    /// A critic for `n`-dimensional observations, time scale `horizon`; the layers drawn
    /// from a PCG-64 generator seeded with `seed` (LeCun-scaled), the head at 0; each fit's
    /// minibatch order from `(seed, fit count)`.
    ///
    /// Errors (as text, for the caller's typed error): a layer of 0 units, `epochs` or
    /// `minibatch` 0, a learning rate that is not finite and positive.
    pub fn new(n: usize, horizon: f64, params: MlpBaselineParams, seed: u64) -> Result<Self, String> {
        if params.epochs == 0 || params.minibatch == 0 {
            return Err(format!("epochs and minibatch must be at least 1, got {params:?}"));
        }
        if !(params.learning_rate.is_finite() && params.learning_rate > 0.0) {
            return Err(format!("learning_rate must be finite and > 0, got {}", params.learning_rate));
        }
        let net = MlpFeatures::new(n + 1, params.hidden).map_err(|e| e.to_string())?;
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let h2 = params.hidden[1];
        let mut theta = vec![0.0; h2 + 1];
        theta.extend(net.init(&mut rng));
        let d = theta.len();
        Ok(Self {
            n,
            horizon,
            params,
            seed,
            net,
            m: vec![0.0; d],
            v: vec![0.0; d],
            adam_t: 0.0,
            mean_y: 0.0,
            std_y: 1.0,
            fits: 0,
            x: vec![0.0; n + 1],
            a1: vec![0.0; params.hidden[0]],
            h: vec![0.0; h2],
            g: vec![0.0; h2],
            grad: vec![0.0; d],
            body_grad: vec![0.0; net.num_params()],
            order: Vec::new(),
            theta,
        })
    }

    /// The state as one vector: `[θ, m, v, t, μ_y, σ_y, fits]`.
    pub fn weights(&self) -> Vec<f64> {
        let mut w = self.theta.clone();
        w.extend(&self.m);
        w.extend(&self.v);
        w.extend([self.adam_t, self.mean_y, self.std_y, self.fits as f64]);
        w
    }

    /// Restores [`weights`](Self::weights). Returns `false` for a wrong length or a
    /// non-finite entry.
    pub fn set_weights(&mut self, w: &[f64]) -> bool {
        let d = self.theta.len();
        if w.len() != 3 * d + 4 || w.iter().any(|x| !x.is_finite()) || w[3 * d + 2] <= 0.0 {
            return false;
        }
        self.theta.copy_from_slice(&w[..d]);
        self.m.copy_from_slice(&w[d..2 * d]);
        self.v.copy_from_slice(&w[2 * d..3 * d]);
        (self.adam_t, self.mean_y, self.std_y) = (w[3 * d], w[3 * d + 1], w[3 * d + 2]);
        self.fits = w[3 * d + 3] as u64;
        true
    }

    fn input(&mut self, z: &ObsNormalizer, obs: &[f64], t: f64) {
        for k in 0..self.n {
            self.x[k] = z.normalize_component(k, obs[k]);
        }
        self.x[self.n] = t / self.horizon;
    }

    /// The standardized prediction `vᵀ[h(x), 1]` of the input in `self.x` (keeps `a1`, `h`).
    fn forward(&mut self) -> f64 {
        let h2 = self.params.hidden[1];
        let (head, body) = self.theta.split_at(h2 + 1);
        let (x, a1) = (&self.x, &mut self.a1);
        self.net.forward(body, |k| x[k], |l, a| a1[l] = a, &mut self.h);
        head[..h2].iter().zip(&self.h).map(|(a, b)| a * b).sum::<f64>() + head[h2]
    }

    /// `V` of a raw observation at time `t` of its episode.
    pub fn value(&mut self, z: &ObsNormalizer, obs: &[f64], t: f64) -> f64 {
        self.input(z, obs, t);
        self.mean_y + self.std_y * self.forward()
    }

    /// Fits the critic to `targets` over the rows `obs` (row-major `rows × n`) at times
    /// `times` (module docs). Returns `None` (the old state kept) when the fit produced a
    /// non-finite weight.
    pub fn fit(&mut self, z: &ObsNormalizer, obs: &[f64], times: &[f64], targets: &[f64]) -> Option<()> {
        let rows = targets.len();
        if rows == 0 {
            return Some(());
        }
        let saved = self.weights();
        // the new target scale; the head re-expressed so the raw predictions are unchanged
        let mean = targets.iter().sum::<f64>() / rows as f64;
        let var = targets.iter().map(|y| (y - mean) * (y - mean)).sum::<f64>() / rows as f64;
        let std = var.sqrt().max(1e-6);
        let h2 = self.params.hidden[1];
        for w in &mut self.theta[..h2] {
            *w *= self.std_y / std;
        }
        self.theta[h2] = (self.std_y * self.theta[h2] + self.mean_y - mean) / std;
        (self.mean_y, self.std_y) = (mean, std);
        let mut rng =
            rand_pcg::Pcg64::seed_from_u64(self.seed ^ self.fits.wrapping_mul(0x9e37_79b9_7f4a_7c15));
        self.order.clear();
        self.order.extend(0..rows);
        let (b1, b2, eps, lr): (f64, f64, f64, f64) = (0.9, 0.999, 1e-8, self.params.learning_rate);
        let n = self.n;
        for _ in 0..self.params.epochs {
            self.order.shuffle(&mut rng);
            let mut start = 0;
            while start < rows {
                let end = (start + self.params.minibatch).min(rows);
                let inv = 1.0 / (end - start) as f64;
                self.grad.iter_mut().for_each(|g| *g = 0.0);
                for i in start..end {
                    let r = self.order[i];
                    self.input(z, &obs[r * n..(r + 1) * n], times[r]);
                    let pred = self.forward();
                    let e = (pred - (targets[r] - mean) / std) * inv;
                    let (head, body) = self.theta.split_at(h2 + 1);
                    for (gk, hk) in self.grad[..h2].iter_mut().zip(&self.h) {
                        *gk += e * hk;
                    }
                    self.grad[h2] += e;
                    for (gk, w) in self.g.iter_mut().zip(&head[..h2]) {
                        *gk = e * w;
                    }
                    self.net.backward(body, &self.x, &self.a1, &self.h, &mut self.g, &mut self.body_grad);
                    for (gk, b) in self.grad[h2 + 1..].iter_mut().zip(&self.body_grad) {
                        *gk += b;
                    }
                }
                self.adam_t += 1.0;
                let (c1, c2) = (1.0 - b1.powf(self.adam_t), 1.0 - b2.powf(self.adam_t));
                for k in 0..self.theta.len() {
                    let g = self.grad[k];
                    self.m[k] = b1 * self.m[k] + (1.0 - b1) * g;
                    self.v[k] = b2 * self.v[k] + (1.0 - b2) * g * g;
                    self.theta[k] -= lr * (self.m[k] / c1) / ((self.v[k] / c2).sqrt() + eps);
                }
                start = end;
            }
        }
        self.fits += 1;
        if self.theta.iter().any(|w| !w.is_finite()) {
            self.set_weights(&saved);
            return None;
        }
        Some(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::baseline::explained_variance;
    use super::*;
    use rand::RngExt;

    /// A value the quadratic baseline cannot express (`3 sin 3ô₀ + cos 2ô₁ + 50`, raw scale 50):
    /// held out, the MLP critic explains most of it after 15 fits (its in-sample fit sits near
    /// 0.2 for the first 7, then escapes the plateau, 0.99 by the 15th); a refit keeps the raw
    /// predictions (the head's re-expression), and the state round-trips.
    #[test]
    fn the_mlp_critic_fits_a_nonlinear_value_held_out_and_its_state_round_trips() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
        let rows = 3000;
        let obs: Vec<f64> = (0..rows * 2).map(|_| rng.random::<f64>() * 4.0 - 2.0).collect();
        let mut z = ObsNormalizer::new(2);
        z.merge_batch(&obs);
        let times = vec![0.0; rows];
        let y: Vec<f64> = obs
            .chunks(2)
            .map(|o| {
                let (u, v) = (z.normalize_component(0, o[0]), z.normalize_component(1, o[1]));
                3.0 * (3.0 * u).sin() + (2.0 * v).cos() + 50.0
            })
            .collect();
        let fit_rows = 2000;
        let mut c = MlpBaseline::new(2, 100.0, MlpBaselineParams::default(), 7).unwrap();
        for _ in 0..15 {
            assert!(c.fit(&z, &obs[..fit_rows * 2], &times[..fit_rows], &y[..fit_rows]).is_some());
        }
        let pred: Vec<f64> = (fit_rows..rows).map(|r| c.value(&z, &obs[r * 2..r * 2 + 2], 0.0)).collect();
        let ev = explained_variance(&y[fit_rows..], &pred);
        assert!(ev > 0.9, "the MLP critic explains only {ev}");
        let mut quad = super::super::baseline::LinearBaseline::new(2, 100.0, 1e-9);
        quad.fit(&z, &obs[..fit_rows * 2], &times[..fit_rows], &y[..fit_rows]).unwrap();
        let qp: Vec<f64> = (fit_rows..rows).map(|r| quad.value(&z, &obs[r * 2..r * 2 + 2], 0.0)).collect();
        let eq = explained_variance(&y[fit_rows..], &qp);
        assert!(eq < 0.5, "the quadratic baseline explains {eq}: the test value is too easy");
        // the state round-trips; a wrong length is refused
        let w = c.weights();
        let mut d = MlpBaseline::new(2, 100.0, MlpBaselineParams::default(), 7).unwrap();
        assert!(d.set_weights(&w) && !d.set_weights(&w[1..]));
        assert_eq!(d.value(&z, &obs[..2], 0.0).to_bits(), c.value(&z, &obs[..2], 0.0).to_bits());
        // re-expressing the head for new targets keeps the raw predictions
        let before = c.value(&z, &obs[..2], 0.0);
        let scaled: Vec<f64> = y.iter().map(|v| 10.0 * v).collect();
        let mut e = c.clone();
        e.params.epochs = 1;
        e.params.learning_rate = 1e-300;
        e.fit(&z, &obs[..fit_rows * 2], &times[..fit_rows], &scaled[..fit_rows]).unwrap();
        let after = e.value(&z, &obs[..2], 0.0);
        assert!((after - before).abs() < 1e-9 * before.abs(), "{before} -> {after}");
    }
}
