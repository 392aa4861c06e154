//! An MLP value baseline (TRPO's and PPO's critic): `V(s) = μ_y + σ_y (vᵀ[h(x), 1])` with
//! `h` two tanh layers ([`MlpFeatures`]) of `x = [ô, t/H]`, fitted to the batch's value
//! targets by Adam on the mean squared error, `epochs` passes in shuffled minibatches.
//!
//! The targets are standardized per fit (`μ_y`, `σ_y` of the batch): the head is first
//! rescaled so the network's predictions in raw units do not change (so a fit starts from the
//! previous critic), then Adam fits the standardized targets — the learning rate means the
//! same for returns of 1 and of 1 000 (sb3 reaches the same end by normalizing rewards).

use super::forward::{fit as sized, mlp_layers};
use nac_linalg::{RowMajor, gemm};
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
///
/// The forward and backward passes run over many rows at once as matrix products
/// ([`gemm()`]): a minibatch of a fit, or the rows of [`values`](Self::values).
/// [`value`](Self::value) of one observation goes through [`MlpFeatures::forward`] row by
/// row, and agrees with [`values`](Self::values) to rounding.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpBaseline {
    n: usize,
    horizon: f64,
    params: MlpBaselineParams,
    seed: u64,
    net: MlpFeatures,
    /// `[v (h₂), c, body]`
    theta: Vec<f64>,
    m: Vec<f64>,
    v: Vec<f64>,
    adam_t: f64,
    mean_y: f64,
    std_y: f64,
    fits: u64,
    // scratch
    x: Vec<f64>,
    h: Vec<f64>,
    rows: Rows,
    inputs: Vec<f64>,
    grad: Vec<f64>,
    order: Vec<usize>,
}

/// The buffers of one pass over a block of rows: inputs `X` (`B × (n+1)`), the layers'
/// activations `A₁`, `A₂`, the predictions, the targets, and the backward pass's `G₂`, `G₁`.
#[derive(Debug, Clone, PartialEq, Default)]
struct Rows {
    x: Vec<f64>,
    a1: Vec<f64>,
    a2: Vec<f64>,
    pred: Vec<f64>,
    y: Vec<f64>,
    g2: Vec<f64>,
    g1: Vec<f64>,
}

const SHAPES: &str = "shapes fixed by the critic";

impl Rows {
    /// The standardized predictions `A₂v + c` of the `b` rows in `self.x` (keeps `A₁`, `A₂`).
    fn forward(&mut self, net: &MlpFeatures, theta: &[f64], b: usize) {
        let h2 = net.hidden()[1];
        let (head, body) = theta.split_at(h2 + 1);
        mlp_layers(net, body, &self.x, b, &mut self.a1, &mut self.a2);
        sized(&mut self.pred, b);
        for (row, p) in self.a2.chunks_exact(h2).zip(&mut self.pred) {
            *p = head[h2] + row.iter().zip(&head[..h2]).map(|(a, w)| a * w).sum::<f64>();
        }
    }

    /// The gradient of `½ mean (pred − y)²` over the `b` rows of the last
    /// [`forward`](Self::forward) into `grad` (the layout of θ). With `e = (pred − y)/b`:
    /// `∂v = A₂ᵀe`, `∂c = Σe`, `G₂ = (e vᵀ) ⊙ (1 − A₂²)`, `∂W₂ᵀ = A₁ᵀG₂`, `∂b₂ = 1ᵀG₂`,
    /// `G₁ = (G₂W₂) ⊙ (1 − A₁²)`, `∂W₁ = G₁ᵀX`, `∂b₁ = 1ᵀG₁`.
    fn backward(&mut self, net: &MlpFeatures, theta: &[f64], b: usize, grad: &mut [f64]) {
        let (n1, [h1, h2]) = (net.input_dim(), net.hidden());
        let (head, body) = theta.split_at(h2 + 1);
        let (_, _, w2t, _) = net.layers(body);
        let (gv, gbody) = grad.split_at_mut(h2 + 1);
        let (gw1, rest) = gbody.split_at_mut(h1 * n1);
        let (gb1, rest) = rest.split_at_mut(h1);
        let (gw2t, gb2) = rest.split_at_mut(h1 * h2);
        let inv = 1.0 / b as f64;
        gv.fill(0.0);
        gb2.fill(0.0);
        sized(&mut self.g2, b * h2);
        for (((a2, g2), p), y) in
            self.a2.chunks_exact(h2).zip(self.g2.chunks_exact_mut(h2)).zip(&self.pred).zip(&self.y)
        {
            let e = (p - y) * inv;
            gv[h2] += e;
            for ((((g, a), w), dv), db) in
                g2.iter_mut().zip(a2).zip(&head[..h2]).zip(gv.iter_mut()).zip(gb2.iter_mut())
            {
                *dv += e * a;
                *g = e * w * (1.0 - a * a);
                *db += *g;
            }
        }
        let a1 = RowMajor::new(&self.a1, b, h1).expect(SHAPES);
        let g2 = RowMajor::new(&self.g2, b, h2).expect(SHAPES);
        gemm(gw2t, false, 1.0, a1.t(), g2).expect(SHAPES);
        sized(&mut self.g1, b * h1);
        gemm(&mut self.g1, false, 1.0, g2, RowMajor::new(w2t, h1, h2).expect(SHAPES).t()).expect(SHAPES);
        gb1.fill(0.0);
        for (g1, a1) in self.g1.chunks_exact_mut(h1).zip(self.a1.chunks_exact(h1)) {
            for ((g, a), db) in g1.iter_mut().zip(a1).zip(gb1.iter_mut()) {
                *g *= 1.0 - a * a;
                *db += *g;
            }
        }
        let g1 = RowMajor::new(&self.g1, b, h1).expect(SHAPES);
        let x = RowMajor::new(&self.x[..b * n1], b, n1).expect(SHAPES);
        gemm(gw1, false, 1.0, g1.t(), x).expect(SHAPES);
    }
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
            h: vec![0.0; h2],
            rows: Rows::default(),
            inputs: Vec::new(),
            grad: vec![0.0; d],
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

    /// The network's input `x = [ô, t/H]` of a raw observation into `x`.
    fn input(n: usize, horizon: f64, z: &ObsNormalizer, obs: &[f64], t: f64, x: &mut [f64]) {
        for k in 0..n {
            x[k] = z.normalize_component(k, obs[k]);
        }
        x[n] = t / horizon;
    }

    /// `V` of a raw observation at time `t` of its episode (row by row).
    pub fn value(&mut self, z: &ObsNormalizer, obs: &[f64], t: f64) -> f64 {
        Self::input(self.n, self.horizon, z, obs, t, &mut self.x);
        let h2 = self.params.hidden[1];
        let (head, body) = self.theta.split_at(h2 + 1);
        let x = &self.x;
        self.net.forward(body, |k| x[k], |_, _| {}, &mut self.h);
        let s = head[..h2].iter().zip(&self.h).map(|(a, b)| a * b).sum::<f64>() + head[h2];
        self.mean_y + self.std_y * s
    }

    /// `V` of the rows `obs` (raw, row-major `rows × n`) at times `times` into `out`, as
    /// matrix products.
    ///
    /// # Panics
    /// If `obs`, `times` and `out` disagree on the rows.
    pub fn values(&mut self, z: &ObsNormalizer, obs: &[f64], times: &[f64], out: &mut [f64]) {
        let (n, rows) = (self.n, times.len());
        assert!(obs.len() == rows * n && out.len() == rows, "values: rows disagree");
        if rows == 0 {
            return;
        }
        sized(&mut self.rows.x, rows * (n + 1));
        for ((o, t), x) in obs.chunks_exact(n).zip(times).zip(self.rows.x.chunks_exact_mut(n + 1)) {
            Self::input(n, self.horizon, z, o, *t, x);
        }
        self.rows.forward(&self.net, &self.theta, rows);
        for (v, p) in out.iter_mut().zip(&self.rows.pred) {
            *v = self.mean_y + self.std_y * p;
        }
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
        // every row's input once
        let (n, n1) = (self.n, self.n + 1);
        sized(&mut self.inputs, rows * n1);
        for ((o, t), x) in obs.chunks_exact(n).zip(times).zip(self.inputs.chunks_exact_mut(n1)) {
            Self::input(n, self.horizon, z, o, *t, x);
        }
        let mut rng =
            rand_pcg::Pcg64::seed_from_u64(self.seed ^ self.fits.wrapping_mul(0x9e37_79b9_7f4a_7c15));
        self.order.clear();
        self.order.extend(0..rows);
        let (b1, b2, eps, lr): (f64, f64, f64, f64) = (0.9, 0.999, 1e-8, self.params.learning_rate);
        for _ in 0..self.params.epochs {
            self.order.shuffle(&mut rng);
            for block in self.order.chunks(self.params.minibatch) {
                let b = block.len();
                sized(&mut self.rows.x, b * n1);
                sized(&mut self.rows.y, b);
                for ((&r, x), y) in block.iter().zip(self.rows.x.chunks_exact_mut(n1)).zip(&mut self.rows.y) {
                    x.copy_from_slice(&self.inputs[r * n1..(r + 1) * n1]);
                    *y = (targets[r] - mean) / std;
                }
                self.rows.forward(&self.net, &self.theta, b);
                self.rows.backward(&self.net, &self.theta, b, &mut self.grad);
                self.adam_t += 1.0;
                let (c1, c2) = (1.0 - b1.powf(self.adam_t), 1.0 - b2.powf(self.adam_t));
                let moments = self.m.iter_mut().zip(self.v.iter_mut());
                for ((w, g), (m, v)) in self.theta.iter_mut().zip(&self.grad).zip(moments) {
                    *m = b1 * *m + (1.0 - b1) * g;
                    *v = b2 * *v + (1.0 - b2) * g * g;
                    *w -= lr * (*m / c1) / ((*v / c2).sqrt() + eps);
                }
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

    /// The minibatch's gradient as matrix products against the row-by-row route (each row's
    /// [`MlpFeatures::backward`], itself tested against finite differences), and
    /// [`MlpBaseline::values`] against [`MlpBaseline::value`] row by row, at a random θ.
    #[test]
    fn the_batched_gradient_and_values_agree_with_the_row_by_row_passes() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let (n, b) = (5, 37);
        let mut c =
            MlpBaseline::new(n, 50.0, MlpBaselineParams { hidden: [7, 6], ..Default::default() }, 2).unwrap();
        for w in &mut c.theta {
            *w = rng.random::<f64>() * 2.0 - 1.0;
        }
        (c.mean_y, c.std_y) = (3.0, 2.5);
        let obs: Vec<f64> = (0..b * n).map(|_| rng.random::<f64>() * 6.0 - 3.0).collect();
        let times: Vec<f64> = (0..b).map(|i| i as f64).collect();
        let y: Vec<f64> = (0..b).map(|_| rng.random::<f64>()).collect();
        let mut z = ObsNormalizer::new(n);
        z.merge_batch(&obs);
        // batched
        let mut rows = Rows::default();
        sized(&mut rows.x, b * (n + 1));
        for ((o, t), x) in obs.chunks_exact(n).zip(&times).zip(rows.x.chunks_exact_mut(n + 1)) {
            MlpBaseline::input(n, c.horizon, &z, o, *t, x);
        }
        rows.y = y.clone();
        rows.forward(&c.net, &c.theta, b);
        let mut grad = vec![f64::NAN; c.theta.len()];
        rows.backward(&c.net, &c.theta, b, &mut grad);
        // row by row
        let h2 = 6;
        let (head, body) = c.theta.split_at(h2 + 1);
        let mut want = vec![0.0; c.theta.len()];
        let (mut x, mut a1, mut h, mut g, mut gb) =
            (vec![0.0; n + 1], vec![0.0; 7], vec![0.0; h2], vec![0.0; h2], vec![0.0; c.net.num_params()]);
        for r in 0..b {
            MlpBaseline::input(n, c.horizon, &z, &obs[r * n..(r + 1) * n], times[r], &mut x);
            c.net.forward(body, |k| x[k], |l, a| a1[l] = a, &mut h);
            let pred = head[..h2].iter().zip(&h).map(|(a, b)| a * b).sum::<f64>() + head[h2];
            let e = (pred - y[r]) / b as f64;
            for k in 0..h2 {
                want[k] += e * h[k];
                g[k] = e * head[k];
            }
            want[h2] += e;
            c.net.backward(body, &x, &a1, &h, &mut g, &mut gb);
            for (w, d) in want[h2 + 1..].iter_mut().zip(&gb) {
                *w += d;
            }
        }
        let scale = want.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        for (k, (a, w)) in grad.iter().zip(&want).enumerate() {
            assert!((a - w).abs() <= 1e-12 * scale, "entry {k}: batched {a}, row by row {w}");
        }
        let mut v = vec![0.0; b];
        c.values(&z, &obs, &times, &mut v);
        for r in 0..b {
            let one = c.value(&z, &obs[r * n..(r + 1) * n], times[r]);
            assert!((v[r] - one).abs() <= 1e-12 * one.abs().max(1.0), "row {r}: {} vs {one}", v[r]);
        }
    }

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
