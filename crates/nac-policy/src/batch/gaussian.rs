//! The Gaussian head over features of the normalized observation: `a ~ N(W φ̃(ô), diag σ²)`.

use super::features::{FeatureMap, FourierFeatures};
use super::init::MlpInit;
use super::mlp::MlpFeatures;
use super::normalizer::ObsNormalizer;
use crate::PolicyError;
use crate::error::{check_finite, check_len, invalid};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// The smallest admitted `log σ` (σ ≈ 2·10⁻⁹).
pub const MIN_LOG_STD: f64 = -20.0;
/// The largest admitted `log σ` (σ ≈ 2.2·10⁴).
pub const MAX_LOG_STD: f64 = 10.0;

/// A Gaussian policy for batches of observations:
/// `a ~ N(μ(o), diag σ²)`, `μ(o) = W φ̃(ô)`, `φ̃ = [φ(ô), 1]`, `ô` the observation normalized
/// by the policy's own [`ObsNormalizer`], `φ` a [`FeatureMap`] (the identity for the linear
/// policy, random Fourier features for the RBF policy, two tanh layers for the MLP policy),
/// and one state-independent `log σ_i` per action dimension.
///
/// Parameters `θ = [W row 0, …, W row m−1, log σ_1, …, log σ_m, body]` (`W` is `m × F`,
/// `F = dim φ + 1`), `d = mF + m + p`: `body` holds the `p` parameters of the feature map
/// itself — none for the linear and RFF maps, the MLP's
/// `[W₁ (h₁ × n), b₁, W₂ᵀ (h₁ × h₂), b₂]` ([`MlpFeatures`]) for the MLP, so the head `W` and
/// `log σ` sit at the same place for every map. With `ε = a − μ(o)` the score (the
/// compatible features, the paper's Eq. 5) is `ψ_{W_ij} = ε_i φ̃_j / σ_i²` and
/// `ψ_{log σ_i} = ε_i²/σ_i² − 1`, and for the MLP's body the backward pass of
/// `Σ_i ε_i (W φ̃)_i / σ_i²` through the two layers ([`score`](BatchGaussian::score)); for
/// the linear and RFF maps the point Fisher is block diagonal, `φ̃φ̃ᵀ/σ_i²` for row `i` of
/// `W` and 2 for each `log σ_i`.
///
/// The batch methods work on a feature row `φ̃` computed once per observation
/// ([`features`](BatchGaussian::features)), so a learner keeps the features of its batch and
/// builds every score from them without allocating. The MLP's features depend on θ
/// ([`FeatureMap::has_params`]): its rows are those of the θ they were computed at, and its
/// score, and its means and log-probabilities at another θ, come from the observation
/// ([`score`](BatchGaussian::score), [`mean`](BatchGaussian::mean),
/// [`log_prob`](BatchGaussian::log_prob), with a reused [`Workspace`]). The score uses the
/// sampled action as drawn; clipping to an environment's bounds happens only when the action
/// is sent.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchGaussian {
    n: usize,
    m: usize,
    normalizer: ObsNormalizer,
    features: FeatureMap,
    theta: Vec<f64>,
    sigma: Vec<f64>,
    inv_var: Vec<f64>,
    /// `Σ_i log σ_i + (m/2) ln 2π`.
    log_norm: f64,
}

impl BatchGaussian {
    /// The linear policy `μ = W [ô, 1]` with `W = 0` and `σ_i = exp(log_std[i])`.
    ///
    /// Errors: `n = 0`, `m = 0`, `log_std` of the wrong length or outside
    /// `[MIN_LOG_STD, MAX_LOG_STD]`.
    pub fn linear(n: usize, m: usize, log_std: &[f64]) -> Result<Self, PolicyError> {
        Self::with_features(n, m, FeatureMap::Linear, log_std, Vec::new())
    }

    /// The RBF policy `μ = W [φ(ô), 1]` over `d` random Fourier features drawn from `rng`
    /// (bandwidth 1 until the learner sets it), `W = 0`, `σ_i = exp(log_std[i])`.
    ///
    /// Errors: as for [`linear`](BatchGaussian::linear), and `d = 0`.
    pub fn fourier<R: Rng + ?Sized>(
        n: usize,
        m: usize,
        d: usize,
        log_std: &[f64],
        rng: &mut R,
    ) -> Result<Self, PolicyError> {
        let f = FourierFeatures::new(n, d, 1.0, rng)?;
        Self::with_features(n, m, FeatureMap::Fourier(f), log_std, Vec::new())
    }

    /// The MLP policy `μ = W [tanh(W₂ tanh(W₁ ô + b₁) + b₂), 1]` with `hidden` units per
    /// layer, the layers drawn from `rng` ([`MlpFeatures::init`]), the head `W = 0` and
    /// `σ_i = exp(log_std[i])`.
    ///
    /// The head starts at 0, as the linear policy's `W` does, so the first actions are exactly
    /// 0 whatever the normalization: the learner's first batch then sets the normalizer
    /// without re-expressing anything (and the layers get their first gradient once the head
    /// has moved).
    ///
    /// Errors: as for [`linear`](BatchGaussian::linear), and a layer of 0 units.
    pub fn mlp<R: Rng + ?Sized>(
        n: usize,
        m: usize,
        hidden: [usize; 2],
        log_std: &[f64],
        rng: &mut R,
    ) -> Result<Self, PolicyError> {
        Self::mlp_with_init(n, m, hidden, log_std, MlpInit::LeCun, rng)
    }

    /// [`mlp`](BatchGaussian::mlp) with the layers drawn by `init`
    /// ([`MlpFeatures::init_with`]); the head is 0 either way.
    ///
    /// Errors: as for [`mlp`](BatchGaussian::mlp), and an `Orthogonal` gain that is not
    /// finite and positive.
    pub fn mlp_with_init<R: Rng + ?Sized>(
        n: usize,
        m: usize,
        hidden: [usize; 2],
        log_std: &[f64],
        init: MlpInit,
        rng: &mut R,
    ) -> Result<Self, PolicyError> {
        let h = MlpFeatures::new(n, hidden)?;
        let body = h.init_with(init, rng)?;
        Self::with_features(n, m, FeatureMap::Mlp(h), log_std, body)
    }

    fn with_features(
        n: usize,
        m: usize,
        features: FeatureMap,
        log_std: &[f64],
        body: Vec<f64>,
    ) -> Result<Self, PolicyError> {
        if n == 0 || m == 0 {
            return Err(invalid("dims", format!("need obs_dim ≥ 1 and action_dim ≥ 1, got {n}, {m}")));
        }
        check_len("log_std", log_std, m)?;
        let f = features.dim(n) + 1;
        let mut theta = vec![0.0; m * f + m];
        theta[m * f..].copy_from_slice(log_std);
        theta.extend_from_slice(&body);
        Self::from_parts(ObsNormalizer::new(n), features, theta, m)
    }

    /// Rebuilds a policy from its normalizer, feature map and parameters (`m` actions).
    ///
    /// Errors: a feature map or normalizer of another input dimension, θ of the wrong length
    /// or with an inadmissible entry.
    pub fn from_parts(
        normalizer: ObsNormalizer,
        features: FeatureMap,
        theta: Vec<f64>,
        m: usize,
    ) -> Result<Self, PolicyError> {
        let n = normalizer.dim();
        if n == 0 || m == 0 {
            return Err(invalid("dims", format!("need obs_dim ≥ 1 and action_dim ≥ 1, got {n}, {m}")));
        }
        let input = match &features {
            FeatureMap::Linear => n,
            FeatureMap::Fourier(f) => f.input_dim(),
            FeatureMap::Mlp(h) => h.input_dim(),
        };
        if input != n {
            return Err(invalid("features", format!("input dimension {input} ≠ obs_dim {n}")));
        }
        let d = m * (features.dim(n) + 1) + m + features.num_params();
        check_len("theta", &theta, d)?;
        let mut pi = Self {
            n,
            m,
            normalizer,
            features,
            theta: vec![0.0; d],
            sigma: vec![1.0; m],
            inv_var: vec![1.0; m],
            log_norm: 0.0,
        };
        pi.set_params(&theta)?;
        Ok(pi)
    }

    /// The observation dimension `n`.
    pub fn obs_dim(&self) -> usize {
        self.n
    }

    /// The action dimension `m`.
    pub fn action_dim(&self) -> usize {
        self.m
    }

    /// `F = dim φ + 1`, the length of a feature row (with the bias).
    pub fn feature_dim(&self) -> usize {
        self.features.dim(self.n) + 1
    }

    /// `d = mF + m + p`, the number of parameters (`p` those of the feature map itself).
    pub fn num_params(&self) -> usize {
        self.theta.len()
    }

    /// θ (layout in the type's docs).
    pub fn params(&self) -> &[f64] {
        &self.theta
    }

    /// Replaces θ. Errors: wrong length, a non-finite entry, a `log σ` outside
    /// `[MIN_LOG_STD, MAX_LOG_STD]`; unchanged on error.
    pub fn set_params(&mut self, theta: &[f64]) -> Result<(), PolicyError> {
        let (m, f) = (self.m, self.feature_dim());
        check_len("theta", theta, m * f + m + self.features.num_params())?;
        check_finite("theta", theta)?;
        for (i, &l) in theta[m * f..m * f + m].iter().enumerate() {
            if !(MIN_LOG_STD..=MAX_LOG_STD).contains(&l) {
                return Err(PolicyError::OutOfBounds {
                    what: "theta",
                    index: m * f + i,
                    value: l,
                    lo: MIN_LOG_STD,
                    hi: MAX_LOG_STD,
                });
            }
        }
        self.theta.copy_from_slice(theta);
        self.log_norm = 0.5 * m as f64 * (2.0 * std::f64::consts::PI).ln();
        for i in 0..m {
            let l = theta[m * f + i];
            let s = l.exp();
            self.sigma[i] = s;
            self.inv_var[i] = 1.0 / (s * s);
            self.log_norm += l;
        }
        Ok(())
    }

    /// The observation normalizer.
    pub fn normalizer(&self) -> &ObsNormalizer {
        &self.normalizer
    }

    /// The observation normalizer, to merge a training batch into.
    pub fn normalizer_mut(&mut self) -> &mut ObsNormalizer {
        &mut self.normalizer
    }

    /// Merges a batch of raw observations (row-major `rows × n`) into the normalizer and
    /// re-expresses the parameters so that the mean `μ(o)` is unchanged for every `o` whose
    /// normalized components stay inside the clip: the linear policy's `W` and bias, the
    /// Fourier map's projection `P` and phases `c`, or the MLP's first layer `W₁`, `b₁`
    /// (with `s = 1/√(σ² + 1e-8)`: `W'ₖ = Wₖ sₖ/s'ₖ`, `b' = b + Σₖ Wₖ sₖ (μ'ₖ − μₖ)`, the same
    /// for each row of `W₁`; `P'ⱼₖ = Pⱼₖ sₖ/s'ₖ`,
    /// `c'ⱼ = cⱼ + Σₖ Pⱼₖ sₖ (μ'ₖ − μₖ)/ν`). The statistics then change what the policy's
    /// coordinates mean, never what it does, so a step's KL bound is not undone by them.
    pub fn merge_preserving(&mut self, obs: &[f64]) {
        let n = self.n;
        let (m0, s0) = (self.normalizer.mean().to_vec(), self.normalizer.inv_std().to_vec());
        self.normalizer.merge_batch(obs);
        let (m1, s1) = (self.normalizer.mean().to_vec(), self.normalizer.inv_std().to_vec());
        match &mut self.features {
            FeatureMap::Linear => {
                let f = n + 1;
                for i in 0..self.m {
                    let row = &mut self.theta[i * f..(i + 1) * f];
                    let mut shift = 0.0;
                    for k in 0..n {
                        shift += row[k] * s0[k] * (m1[k] - m0[k]);
                        row[k] *= s0[k] / s1[k];
                    }
                    row[n] += shift;
                }
            }
            FeatureMap::Fourier(ff) => ff.reexpress(&m0, &s0, &m1, &s1),
            FeatureMap::Mlp(h) => {
                let head = self.m * (h.dim() + 1) + self.m;
                h.reexpress(&mut self.theta[head..], &m0, &s0, &m1, &s1);
            }
        }
    }

    /// The feature map.
    pub fn feature_map(&self) -> &FeatureMap {
        &self.features
    }

    /// The feature map, to set a Fourier bandwidth. (The MLP's weights are in θ, not here.)
    pub fn feature_map_mut(&mut self) -> &mut FeatureMap {
        &mut self.features
    }

    /// `σ_i`.
    pub fn sigma(&self, i: usize) -> f64 {
        self.sigma[i]
    }

    /// `log σ_1, …, log σ_m`.
    pub fn log_std(&self) -> &[f64] {
        let h = self.m * self.feature_dim();
        &self.theta[h..h + self.m]
    }

    /// The range of θ that holds `log σ_1, …, log σ_m`.
    pub fn log_std_range(&self) -> std::ops::Range<usize> {
        let h = self.m * self.feature_dim();
        h..h + self.m
    }

    /// The feature map's own parameters (the MLP's layers; empty for the linear and RFF maps).
    pub fn body(&self) -> &[f64] {
        &self.theta[self.m * self.feature_dim() + self.m..]
    }

    /// The differential entropy `Σ_i log σ_i + (m/2) ln(2πe)` (nats), the same at every
    /// state.
    pub fn entropy(&self) -> f64 {
        self.log_norm + 0.5 * self.m as f64
    }

    /// The mean gain `W` (`m × F`, row-major).
    pub fn weights(&self) -> &[f64] {
        &self.theta[..self.m * self.feature_dim()]
    }

    /// Writes the feature row `φ̃(ô) = [φ(ô), 1]` of a raw observation `obs` (length `n`)
    /// into `out` (length `F`).
    #[inline]
    pub fn features(&self, obs: &[f64], out: &mut [f64]) {
        debug_assert_eq!(obs.len(), self.n);
        debug_assert_eq!(out.len(), self.feature_dim());
        let z = &self.normalizer;
        let last = out.len() - 1;
        match &self.features {
            FeatureMap::Linear => {
                for (k, o) in out[..last].iter_mut().enumerate() {
                    *o = z.normalize_component(k, obs[k]);
                }
            }
            FeatureMap::Fourier(f) => f.eval_with(|k| z.normalize_component(k, obs[k]), &mut out[..last]),
            FeatureMap::Mlp(h) => {
                h.forward(self.body(), |k| z.normalize_component(k, obs[k]), |_, _| {}, &mut out[..last])
            }
        }
        out[last] = 1.0;
    }

    /// [`features`](Self::features)'s row through a workspace (one of
    /// [`workspace`](Self::workspace)'s): for the MLP, the normalized observation into the
    /// workspace and the buffered forward pass ([`MlpFeatures::forward_buffered`], vector
    /// instructions), the same bits (tested) in about a third of the time; the other maps
    /// as [`features`](Self::features). Allocation-free.
    pub fn features_in(&self, obs: &[f64], ws: &mut Workspace, out: &mut [f64]) {
        match &self.features {
            FeatureMap::Mlp(_) => {
                self.forward(obs, ws);
                out.copy_from_slice(&ws.phi);
            }
            _ => self.features(obs, out),
        }
    }

    /// The mean `μ = W φ̃` of a feature row, into `mu` (length `m`).
    #[inline]
    pub fn mean_from_features(&self, phi: &[f64], mu: &mut [f64]) {
        let f = phi.len();
        for (i, o) in mu.iter_mut().enumerate() {
            let row = &self.theta[i * f..(i + 1) * f];
            *o = row.iter().zip(phi).map(|(w, p)| w * p).sum();
        }
    }

    /// Draws `a ~ N(W φ̃, diag σ²)` into `a` (length `m`), one standard normal per action
    /// from `rng`.
    #[inline]
    pub fn sample_from_features<R: Rng + ?Sized>(&self, phi: &[f64], rng: &mut R, a: &mut [f64]) {
        self.mean_from_features(phi, a);
        for (ai, s) in a.iter_mut().zip(&self.sigma) {
            let z: f64 = StandardNormal.sample(rng);
            *ai += s * z;
        }
    }

    /// `log π(a | o)` from the feature row of `o`.
    pub fn log_prob_from_features(&self, phi: &[f64], a: &[f64]) -> f64 {
        let f = phi.len();
        let mut q = 0.0;
        for (i, &ai) in a.iter().enumerate() {
            let row = &self.theta[i * f..(i + 1) * f];
            let e = ai - row.iter().zip(phi).map(|(w, p)| w * p).sum::<f64>();
            q += e * e * self.inv_var[i];
        }
        -0.5 * q - self.log_norm
    }

    /// The score `ψ = ∇_θ log π(a | o)` from the feature row of `o`, into `psi` (length `d`):
    /// the linear and RFF maps only, whose features have no parameters (the MLP's score needs
    /// its backward pass: [`score`](BatchGaussian::score)).
    #[inline]
    pub fn score_from_features(&self, phi: &[f64], a: &[f64], psi: &mut [f64]) {
        let (m, f) = (self.m, phi.len());
        debug_assert_eq!(psi.len(), m * f + m);
        for i in 0..m {
            let row = &self.theta[i * f..(i + 1) * f];
            let e = a[i] - row.iter().zip(phi).map(|(w, p)| w * p).sum::<f64>();
            let c = e * self.inv_var[i];
            for (p, x) in psi[i * f..(i + 1) * f].iter_mut().zip(phi) {
                *p = c * x;
            }
            psi[m * f + i] = e * c - 1.0;
        }
    }

    /// The buffers of [`mean`](BatchGaussian::mean), [`log_prob`](BatchGaussian::log_prob)
    /// and [`score`](BatchGaussian::score), allocated once and reused for every observation.
    pub fn workspace(&self) -> Workspace {
        let h1 = match &self.features {
            FeatureMap::Mlp(h) => h.hidden()[0],
            _ => 0,
        };
        Workspace {
            z: vec![0.0; self.n],
            a1: vec![0.0; h1],
            phi: vec![0.0; self.feature_dim()],
            g: vec![0.0; self.feature_dim()],
            da1: vec![0.0; h1],
            da2: vec![0.0; self.feature_dim()],
            body_grad: vec![0.0; self.body().len()],
        }
    }

    /// The forward pass of a raw observation into `ws`: for the MLP `ô` and the first
    /// layer's activations, for every map the feature row `φ̃` (the bits of
    /// [`features`](BatchGaussian::features)); read them with [`Workspace::normalized`],
    /// [`Workspace::first_layer`] and [`Workspace::feature_row`]. Allocation-free.
    pub fn forward(&self, obs: &[f64], ws: &mut Workspace) {
        debug_assert_eq!(ws.phi.len(), self.feature_dim());
        match &self.features {
            FeatureMap::Mlp(h) => {
                self.normalizer.normalize(obs, &mut ws.z);
                let last = ws.phi.len() - 1;
                h.forward_buffered(self.body(), &ws.z, &mut ws.a1, &mut ws.phi[..last]);
                ws.phi[last] = 1.0;
            }
            _ => self.features(obs, &mut ws.phi),
        }
    }

    /// The mean `μ(o)` of a raw observation into `mu` (length `m`), at the current θ.
    pub fn mean(&self, obs: &[f64], ws: &mut Workspace, mu: &mut [f64]) {
        self.forward(obs, ws);
        self.mean_from_features(&ws.phi, mu);
    }

    /// `log π(a | o)` of a raw observation, at the current θ.
    pub fn log_prob(&self, obs: &[f64], a: &[f64], ws: &mut Workspace) -> f64 {
        self.forward(obs, ws);
        self.log_prob_from_features(&ws.phi, a)
    }

    /// The score `ψ = ∇_θ log π(a | o)` of a raw observation into `psi` (length `d`), for
    /// every feature map: the head's part as in
    /// [`score_from_features`](BatchGaussian::score_from_features) (the same bits), then for
    /// the MLP the backward pass of `Σ_i ψ_{W_i,bias} (W φ̃)_i` (`ψ_{W_i,bias} = ε_i/σ_i²`)
    /// through its two layers ([`MlpFeatures::backward`]). Allocation-free.
    pub fn score(&self, obs: &[f64], a: &[f64], ws: &mut Workspace, psi: &mut [f64]) {
        self.forward(obs, ws);
        let (m, f) = (self.m, ws.phi.len());
        let head = m * f + m;
        debug_assert_eq!(psi.len(), self.num_params());
        self.score_from_features(&ws.phi, a, &mut psi[..head]);
        if let FeatureMap::Mlp(h) = &self.features {
            // ∂ log π / ∂φ_k = Σ_i W_ik ε_i/σ_i², the bias entry of row i being ε_i/σ_i²
            let g = &mut ws.g[..f - 1];
            g.iter_mut().for_each(|v| *v = 0.0);
            for i in 0..m {
                let c = psi[i * f + f - 1];
                for (gk, w) in g.iter_mut().zip(&self.theta[i * f..(i + 1) * f - 1]) {
                    *gk += c * w;
                }
            }
            h.backward(self.body(), &ws.z, &ws.a1, &ws.phi, g, &mut psi[head..]);
        }
    }

    /// The deterministic action `μ(o)` of one raw observation, with `scratch` of length `F`
    /// for its feature row.
    pub fn act(&self, obs: &[f64], scratch: &mut [f64], out: &mut [f64]) {
        self.features(obs, scratch);
        self.mean_from_features(scratch, out);
    }

    /// The deterministic actions of `rows` raw observations (`obs` row-major `rows × n`,
    /// `out` `rows × m`), with one scratch row of length `F`.
    pub fn act_batch(&self, obs: &[f64], scratch: &mut [f64], out: &mut [f64]) {
        for (o, a) in obs.chunks_exact(self.n).zip(out.chunks_exact_mut(self.m)) {
            self.act(o, scratch, a);
        }
    }
}

/// The buffers of [`BatchGaussian::mean`], [`log_prob`](BatchGaussian::log_prob) and
/// [`score`](BatchGaussian::score) (from [`BatchGaussian::workspace`]): the normalized
/// observation, the MLP's first-layer activations, the feature row and the backward pass's
/// gradient.
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    pub(super) z: Vec<f64>,
    pub(super) a1: Vec<f64>,
    pub(super) phi: Vec<f64>,
    pub(super) g: Vec<f64>,
    // the Fisher–vector product's (fisher.rs): ȧ₁, ȧ₂, and the layers' share of Jᵀu
    pub(super) da1: Vec<f64>,
    pub(super) da2: Vec<f64>,
    pub(super) body_grad: Vec<f64>,
}

impl Workspace {
    /// The normalized observation `ô` of the last [`BatchGaussian::forward`] of an MLP
    /// policy (length `n`; not written for the other maps).
    pub fn normalized(&self) -> &[f64] {
        &self.z
    }

    /// The MLP's first-layer activations `tanh(W₁ ô + b₁)` of the last
    /// [`BatchGaussian::forward`] (length `h₁`; empty for the other maps).
    pub fn first_layer(&self) -> &[f64] {
        &self.a1
    }

    /// The feature row `φ̃ = [φ(ô), 1]` of the last [`BatchGaussian::forward`] (length `F`).
    pub fn feature_row(&self) -> &[f64] {
        &self.phi
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_pcg::Pcg64;

    /// An orthogonal init gives `W₁` (6 × 3) orthonormal columns times the gain (its Gram
    /// from the policy's body, not from the construction), the LeCun one does not, and a
    /// gain that is not finite and positive is a typed error.
    #[test]
    fn the_mlp_policys_layers_follow_the_chosen_init() {
        let gram00 = |init| {
            let pi =
                BatchGaussian::mlp_with_init(3, 2, [6, 5], &[0.0, 0.0], init, &mut Pcg64::new(5, 0)).unwrap();
            let FeatureMap::Mlp(h) = pi.feature_map() else { unreachable!("an MLP policy") };
            let (w1, b1, _, b2) = h.layers(pi.body());
            assert!(b1.iter().chain(b2).all(|b| *b == 0.0));
            let col = |c: usize| (0..6).map(move |r| w1[r * 3 + c]);
            (col(0).map(|v| v * v).sum::<f64>(), col(0).zip(col(1)).map(|(a, b)| a * b).sum::<f64>())
        };
        let (n2, cross) = gram00(MlpInit::Orthogonal { gain: 1.5 });
        assert!((n2 - 2.25).abs() < 1e-12 && cross.abs() < 1e-12, "{n2} {cross}");
        let (n2, cross) = gram00(MlpInit::LeCun);
        assert!((n2 - 2.25).abs() > 1e-3 || cross.abs() > 1e-3);
        for gain in [0.0, -1.0, f64::NAN] {
            let e = BatchGaussian::mlp_with_init(
                3,
                2,
                [6, 5],
                &[0.0, 0.0],
                MlpInit::Orthogonal { gain },
                &mut Pcg64::new(5, 0),
            );
            assert!(matches!(e, Err(PolicyError::InvalidArgument { name: "init", .. })), "{e:?}");
        }
    }

    fn policies() -> Vec<BatchGaussian> {
        let mut rng = Pcg64::new(3, 0);
        let mut lin = BatchGaussian::linear(3, 2, &[-0.3, 0.2]).unwrap();
        let mut rff = BatchGaussian::fourier(3, 2, 7, &[0.1, -0.5], &mut rng).unwrap();
        let mut mlp = BatchGaussian::mlp(3, 2, [6, 5], &[0.1, -0.5], &mut rng).unwrap();
        for pi in [&mut lin, &mut rff, &mut mlp] {
            pi.normalizer_mut().merge_batch(&[0.0, 1.0, 2.0, 1.0, 3.0, -2.0, 0.5, 0.0, 0.0]);
        }
        if let FeatureMap::Fourier(f) = rff.feature_map_mut() {
            f.set_bandwidth(1.7).unwrap();
        }
        for pi in [&mut lin, &mut rff, &mut mlp] {
            // every parameter nonzero (the MLP's biases too), the MLP's units away from saturation
            let body = pi.num_params() - pi.body().len();
            let theta: Vec<f64> = (0..pi.num_params())
                .map(|k| {
                    let v = ((k as f64) * 0.77).sin();
                    if k < body { v * 0.4 } else { pi.params()[k] + 0.1 * v }
                })
                .collect();
            pi.set_params(&theta).unwrap();
        }
        vec![lin, rff, mlp]
    }

    /// `log π(a | o)` by a route of its own: the mean by the forward pass of
    /// [`features`](BatchGaussian::features), the Gaussian density written out.
    fn log_density(pi: &BatchGaussian, obs: &[f64], a: &[f64]) -> f64 {
        let mut phi = vec![0.0; pi.feature_dim()];
        pi.features(obs, &mut phi);
        let mut mu = vec![0.0; pi.action_dim()];
        pi.mean_from_features(&phi, &mut mu);
        (0..pi.action_dim())
            .map(|i| {
                let s = pi.sigma(i);
                -0.5 * ((a[i] - mu[i]) / s).powi(2) - s.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln()
            })
            .sum()
    }

    /// The score against central differences of `log π` in every parameter (the MLP's
    /// layers through its forward pass), for every feature map, from two observations (one
    /// with a clipped component); the score from the observation has the bits of the score
    /// from the feature row for the linear and RFF maps. Twins of the faults the check guards
    /// against fail it: a flipped sign, and for the MLP a dropped tanh derivative in either
    /// layer (the second layer's `1 − a₂²`, the first layer's `1 − a₁²`).
    #[test]
    fn score_matches_finite_differences_and_a_wrong_sign_or_a_dropped_tanh_derivative_is_caught() {
        let mut rng = Pcg64::new(9, 1);
        for pi in policies() {
            let (f, d, m) = (pi.feature_dim(), pi.num_params(), pi.action_dim());
            let mut ws = pi.workspace();
            for obs in [[0.4, 2.0, -1.0], [30.0, 1.5, 0.2]] {
                let mut phi = vec![0.0; f];
                pi.features(&obs, &mut phi);
                let mut a = vec![0.0; 2];
                pi.sample_from_features(&phi, &mut rng, &mut a);
                let mut psi = vec![0.0; d];
                pi.score(&obs, &a, &mut ws, &mut psi);
                assert_eq!(pi.log_prob(&obs, &a, &mut ws), pi.log_prob_from_features(&phi, &a));
                if !pi.feature_map().has_params() {
                    let mut row = vec![0.0; d];
                    pi.score_from_features(&phi, &a, &mut row);
                    assert_eq!(row, psi);
                }
                let fd: Vec<f64> = (0..d)
                    .map(|k| {
                        let h = 1e-6;
                        let mut q = pi.clone();
                        let mut t = pi.params().to_vec();
                        t[k] += h;
                        q.set_params(&t).unwrap();
                        let lp = log_density(&q, &obs, &a);
                        t[k] -= 2.0 * h;
                        q.set_params(&t).unwrap();
                        (lp - log_density(&q, &obs, &a)) / (2.0 * h)
                    })
                    .collect();
                let worst = |s: &[f64]| {
                    s.iter().zip(&fd).map(|(a, b)| (a - b).abs() / (1.0 + b.abs())).fold(0.0, f64::max)
                };
                let name = pi.feature_map().name();
                assert!(worst(&psi) < 1e-7, "{name}: {}", worst(&psi));
                let mut twin = psi.clone();
                twin[0] = -twin[0];
                assert!(worst(&twin) > 1e-3, "{name}: a wrong sign passes the check");
                if let FeatureMap::Mlp(h) = pi.feature_map() {
                    let ([h1, h2], n, body) = (h.hidden(), 3, m * f + m);
                    let a1: Vec<f64> = (0..h1)
                        .map(|l| {
                            let mut s = pi.body()[h1 * n + l];
                            for j in 0..n {
                                s += pi.body()[l * n + j] * pi.normalizer().normalize_component(j, obs[j]);
                            }
                            s.tanh()
                        })
                        .collect();
                    // second layer: ψ_{b₂,k} and ψ_{W₂ᵀ,lk} without the factor 1 − a₂ₖ²
                    let mut twin = psi.clone();
                    let (w2t, b2) = (body + h1 * n + h1, body + h1 * n + h1 + h1 * h2);
                    for k in 0..h2 {
                        let dk = 1.0 - phi[k] * phi[k];
                        twin[b2 + k] /= dk;
                        for l in 0..h1 {
                            twin[w2t + l * h2 + k] /= dk;
                        }
                    }
                    assert!(
                        worst(&twin) > 1e-3,
                        "a dropped second-layer tanh derivative passes: {}",
                        worst(&twin)
                    );
                    // first layer: ψ_{b₁,l} and ψ_{W₁,lj} without the factor 1 − a₁ₗ²
                    let mut twin = psi.clone();
                    for l in 0..h1 {
                        let dl = 1.0 - a1[l] * a1[l];
                        twin[body + h1 * n + l] /= dl;
                        for j in 0..n {
                            twin[body + l * n + j] /= dl;
                        }
                    }
                    assert!(
                        worst(&twin) > 1e-3,
                        "a dropped first-layer tanh derivative passes: {}",
                        worst(&twin)
                    );
                }
            }
        }
    }

    /// `E[ψ] = 0` under the policy, entry by entry within 5 standard errors (each entry's
    /// sample variance over the draws); a `log σ` score without its `−1` fails it.
    #[test]
    fn the_score_has_mean_zero_and_entropy_is_the_gaussian_one() {
        for pi in policies() {
            let (f, d) = (pi.feature_dim(), pi.num_params());
            let obs = [1.0, 0.0, 0.3];
            let mut phi = vec![0.0; f];
            pi.features(&obs, &mut phi);
            let mut rng = Pcg64::new(4, 4);
            let mut ws = pi.workspace();
            let (mut a, mut psi) = (vec![0.0; 2], vec![0.0; d]);
            let (mut sum, mut sq) = (vec![0.0; d], vec![0.0; d]);
            let reps = 100_000;
            for _ in 0..reps {
                pi.sample_from_features(&phi, &mut rng, &mut a);
                pi.score(&obs, &a, &mut ws, &mut psi);
                for k in 0..d {
                    sum[k] += psi[k];
                    sq[k] += psi[k] * psi[k];
                }
            }
            let r = reps as f64;
            let se: Vec<f64> = (0..d).map(|k| ((sq[k] / r - (sum[k] / r).powi(2)) / r).sqrt()).collect();
            for k in 0..d {
                assert!(se[k] > 0.0, "{}: entry {k} does not vary", pi.feature_map().name());
                assert!(
                    (sum[k] / r).abs() < 5.0 * se[k],
                    "{}: E[ψ_{k}] = {}",
                    pi.feature_map().name(),
                    sum[k] / r
                );
            }
            // the twin: ψ_{log σ} without its −1 (mean 1) is caught
            let k = pi.log_std_range().start;
            assert!((sum[k] / r + 1.0).abs() > 5.0 * se[k], "a score of mean 1 passes");
            let h: f64 =
                pi.log_std().iter().sum::<f64>() + (2.0 * std::f64::consts::PI * std::f64::consts::E).ln();
            assert!((pi.entropy() - h).abs() < 1e-12);
        }
    }

    /// A feature row through a workspace has the bits of [`BatchGaussian::features`], for
    /// every map (the MLP's through the buffered forward pass).
    #[test]
    fn the_features_through_a_workspace_have_the_bits_of_the_features() {
        for pi in policies() {
            let (f, n) = (pi.feature_dim(), pi.obs_dim());
            let mut ws = pi.workspace();
            for t in 0..25 {
                let o: Vec<f64> = (0..n).map(|k| ((t * n + k) as f64 * 0.77).sin() * 3.0).collect();
                let (mut want, mut got) = (vec![0.0; f], vec![0.0; f]);
                pi.features(&o, &mut want);
                pi.features_in(&o, &mut ws, &mut got);
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&got), bits(&want));
            }
        }
    }

    #[test]
    fn merging_a_batch_preserves_the_mean_action() {
        for mut pi in policies() {
            if let FeatureMap::Mlp(_) = pi.feature_map() {
                // moderate first-layer weights, so no probe saturates the units
                let mut t = pi.params().to_vec();
                let body = t.len() - pi.body().len();
                t[body..body + 18].iter_mut().for_each(|w| *w *= 0.3);
                pi.set_params(&t).unwrap();
            }
            let (mut s, mut a, mut b) = (vec![0.0; pi.feature_dim()], [0.0; 2], [0.0; 2]);
            let probes = [[0.4, 2.0, -1.0], [1.0, 1.5, 0.3], [-0.2, 2.5, 0.0]];
            let before: Vec<[f64; 2]> = probes
                .iter()
                .map(|o| {
                    pi.act(o, &mut s, &mut a);
                    a
                })
                .collect();
            let old_stats = pi.normalizer().clone();
            pi.merge_preserving(&[5.0, 0.0, 1.0, -3.0, 2.0, 0.0, 0.2, 1.0, 1.5]);
            assert_ne!(pi.normalizer(), &old_stats);
            for (o, want) in probes.iter().zip(&before) {
                pi.act(o, &mut s, &mut b);
                for i in 0..2 {
                    assert!(
                        (b[i] - want[i]).abs() < 1e-12 * (1.0 + want[i].abs()),
                        "{}: {b:?} vs {want:?}",
                        pi.feature_map().name()
                    );
                }
            }
            // a plain merge (the fault this guards against) changes the action
            let mut plain = pi.clone();
            plain.normalizer_mut().merge_batch(&[9.0, 9.0, 9.0]);
            plain.act(&probes[0], &mut s, &mut b);
            pi.act(&probes[0], &mut s, &mut a);
            assert!((a[0] - b[0]).abs() > 1e-6);
        }
    }

    #[test]
    fn inadmissible_parameters_are_refused_and_leave_the_policy_unchanged() {
        let mut pi = policies().remove(0);
        let before = pi.clone();
        let mut t = pi.params().to_vec();
        t[0] = f64::NAN;
        assert!(matches!(pi.set_params(&t), Err(PolicyError::NonFinite { index: 0, .. })));
        let mut t = pi.params().to_vec();
        *t.last_mut().unwrap() = 50.0;
        assert!(matches!(pi.set_params(&t), Err(PolicyError::OutOfBounds { .. })));
        assert!(pi.set_params(&t[1..]).is_err());
        assert_eq!(pi, before);
        assert!(BatchGaussian::linear(0, 1, &[0.0]).is_err());
        assert!(BatchGaussian::linear(2, 1, &[0.0, 0.0]).is_err());
    }
}
