//! The Gaussian head over features of the normalized observation: `a ~ N(W φ̃(ô), diag σ²)`.

use super::features::{FeatureMap, FourierFeatures};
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
/// policy, random Fourier features for the RBF policy), and one state-independent `log σ_i`
/// per action dimension.
///
/// Parameters `θ = [W row 0, …, W row m−1, log σ_1, …, log σ_m]` (`W` is `m × F`,
/// `F = dim φ + 1`), `d = mF + m`. With `ε = a − μ(o)` the score (the compatible features,
/// the paper's Eq. 5) is `ψ_{W_ij} = ε_i φ̃_j / σ_i²` and `ψ_{log σ_i} = ε_i²/σ_i² − 1`; the
/// point Fisher is block diagonal, `φ̃φ̃ᵀ/σ_i²` for row `i` of `W` and 2 for each `log σ_i`.
///
/// The batch methods work on a feature row `φ̃` computed once per observation
/// ([`features`](BatchGaussian::features)), so a learner keeps the features of its batch and
/// builds every score from them without allocating. The score uses the sampled action as
/// drawn; clipping to an environment's bounds happens only when the action is sent.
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
        Self::with_features(n, m, FeatureMap::Linear, log_std)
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
        Self::with_features(n, m, FeatureMap::Fourier(f), log_std)
    }

    fn with_features(n: usize, m: usize, features: FeatureMap, log_std: &[f64]) -> Result<Self, PolicyError> {
        if n == 0 || m == 0 {
            return Err(invalid("dims", format!("need obs_dim ≥ 1 and action_dim ≥ 1, got {n}, {m}")));
        }
        check_len("log_std", log_std, m)?;
        let f = features.dim(n) + 1;
        let mut theta = vec![0.0; m * f + m];
        theta[m * f..].copy_from_slice(log_std);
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
        if let FeatureMap::Fourier(f) = &features
            && f.input_dim() != n
        {
            return Err(invalid("features", format!("input dimension {} ≠ obs_dim {n}", f.input_dim())));
        }
        let d = m * (features.dim(n) + 1) + m;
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

    /// `d = mF + m`, the number of parameters.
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
        check_len("theta", theta, m * f + m)?;
        check_finite("theta", theta)?;
        for (i, &l) in theta[m * f..].iter().enumerate() {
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
    /// normalized components stay inside the clip: the linear policy's `W` and bias, or the
    /// Fourier map's projection `P` and phases `c` (with `s = 1/√(σ² + 1e-8)`:
    /// `W'ₖ = Wₖ sₖ/s'ₖ`, `b' = b + Σₖ Wₖ sₖ (μ'ₖ − μₖ)`; `P'ⱼₖ = Pⱼₖ sₖ/s'ₖ`,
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
        }
    }

    /// The feature map.
    pub fn feature_map(&self) -> &FeatureMap {
        &self.features
    }

    /// The feature map, to set a Fourier bandwidth.
    pub fn feature_map_mut(&mut self) -> &mut FeatureMap {
        &mut self.features
    }

    /// `σ_i`.
    pub fn sigma(&self, i: usize) -> f64 {
        self.sigma[i]
    }

    /// `log σ_1, …, log σ_m`.
    pub fn log_std(&self) -> &[f64] {
        &self.theta[self.m * self.feature_dim()..]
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
        }
        out[last] = 1.0;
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

    /// The score `ψ = ∇_θ log π(a | o)` from the feature row of `o`, into `psi` (length `d`).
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand_pcg::Pcg64;

    fn policies() -> Vec<BatchGaussian> {
        let mut rng = Pcg64::new(3, 0);
        let mut lin = BatchGaussian::linear(3, 2, &[-0.3, 0.2]).unwrap();
        let mut rff = BatchGaussian::fourier(3, 2, 7, &[0.1, -0.5], &mut rng).unwrap();
        lin.normalizer_mut().merge_batch(&[0.0, 1.0, 2.0, 1.0, 3.0, -2.0, 0.5, 0.0, 0.0]);
        rff.normalizer_mut().merge_batch(&[0.0, 1.0, 2.0, 1.0, 3.0, -2.0, 0.5, 0.0, 0.0]);
        if let FeatureMap::Fourier(f) = rff.feature_map_mut() {
            f.set_bandwidth(1.7).unwrap();
        }
        for pi in [&mut lin, &mut rff] {
            let theta: Vec<f64> = (0..pi.num_params()).map(|k| ((k as f64) * 0.77).sin() * 0.4).collect();
            pi.set_params(&theta).unwrap();
        }
        vec![lin, rff]
    }

    /// The score against central differences of `log π`, for both feature maps; and a score
    /// with a flipped sign (the fault the check guards against) fails the same check.
    #[test]
    fn score_matches_finite_differences_and_a_wrong_sign_is_caught() {
        let mut rng = Pcg64::new(9, 1);
        for pi in policies() {
            let (f, d) = (pi.feature_dim(), pi.num_params());
            let obs = [0.4, 2.0, -1.0];
            let mut phi = vec![0.0; f];
            pi.features(&obs, &mut phi);
            let mut a = vec![0.0; 2];
            pi.sample_from_features(&phi, &mut rng, &mut a);
            let mut psi = vec![0.0; d];
            pi.score_from_features(&phi, &a, &mut psi);
            let fd: Vec<f64> = (0..d)
                .map(|k| {
                    let h = 1e-6;
                    let mut q = pi.clone();
                    let mut t = pi.params().to_vec();
                    t[k] += h;
                    q.set_params(&t).unwrap();
                    let lp = q.log_prob_from_features(&phi, &a);
                    t[k] -= 2.0 * h;
                    q.set_params(&t).unwrap();
                    (lp - q.log_prob_from_features(&phi, &a)) / (2.0 * h)
                })
                .collect();
            let worst = |s: &[f64]| {
                s.iter().zip(&fd).map(|(a, b)| (a - b).abs() / (1.0 + b.abs())).fold(0.0, f64::max)
            };
            assert!(worst(&psi) < 1e-7, "{}: {}", pi.feature_map().name(), worst(&psi));
            let mut twin = psi.clone();
            twin[0] = -twin[0];
            assert!(worst(&twin) > 1e-3, "a wrong sign passes the check");
        }
    }

    #[test]
    fn the_score_has_mean_zero_and_entropy_is_the_gaussian_one() {
        for pi in policies() {
            let (f, d) = (pi.feature_dim(), pi.num_params());
            let mut phi = vec![0.0; f];
            pi.features(&[1.0, 0.0, 0.3], &mut phi);
            let mut rng = Pcg64::new(4, 4);
            let (mut a, mut psi, mut sum) = (vec![0.0; 2], vec![0.0; d], vec![0.0; d]);
            let reps = 200_000;
            for _ in 0..reps {
                pi.sample_from_features(&phi, &mut rng, &mut a);
                pi.score_from_features(&phi, &a, &mut psi);
                sum.iter_mut().zip(&psi).for_each(|(s, p)| *s += p);
            }
            // each entry's sd is ≤ max(|φ̃|/σ, √2) ≈ 2; 5 sd of the mean over 2·10⁵ draws
            for s in &sum {
                assert!((s / reps as f64).abs() < 5.0 * 2.0 / (reps as f64).sqrt(), "{s}");
            }
            let h: f64 =
                pi.log_std().iter().sum::<f64>() + (2.0 * std::f64::consts::PI * std::f64::consts::E).ln();
            assert!((pi.entropy() - h).abs() < 1e-12);
        }
    }

    #[test]
    fn merging_a_batch_preserves_the_mean_action() {
        for mut pi in policies() {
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
