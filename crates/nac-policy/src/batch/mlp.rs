//! The hidden layers of the MLP policy: `h(ô) = tanh(W₂ tanh(W₁ ô + b₁) + b₂)`, its forward
//! pass, its hand-written backward pass and its re-expression under a new normalization.

use super::init::{MlpInit, semi_orthogonal};
use super::tanh::tanh;
use crate::PolicyError;
use crate::error::invalid;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// The architecture of the MLP policy's two tanh layers
/// `h(ô) = tanh(W₂ tanh(W₁ ô + b₁) + b₂)` (`h₁` then `h₂` units) of an `n`-dimensional
/// normalized observation.
///
/// The weights are not held here: they are part of the policy's parameters θ (so the natural
/// gradient moves them), and every method takes them as the slice `body` laid out as
/// `[W₁ (h₁ × n, row-major), b₁ (h₁), W₂ᵀ (h₁ × h₂, row-major), b₂ (h₂)]` — the second layer
/// stored transposed, entry `(l, k)` the weight from first-layer unit `l` to second-layer
/// unit `k`, so that the forward and the backward pass both read it contiguously.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MlpFeatures {
    n: usize,
    h1: usize,
    h2: usize,
}

impl MlpFeatures {
    /// Two tanh layers of `hidden[0]` and `hidden[1]` units over `n` inputs.
    ///
    /// Errors: `n = 0` or a layer of 0 units.
    pub fn new(n: usize, hidden: [usize; 2]) -> Result<Self, PolicyError> {
        let [h1, h2] = hidden;
        if n == 0 || h1 == 0 || h2 == 0 {
            return Err(invalid(
                "hidden",
                format!("need n ≥ 1 and layers of ≥ 1 unit, got n = {n}, {hidden:?}"),
            ));
        }
        Ok(Self { n, h1, h2 })
    }

    /// The input dimension `n`.
    pub fn input_dim(&self) -> usize {
        self.n
    }

    /// The layer sizes `[h₁, h₂]`.
    pub fn hidden(&self) -> [usize; 2] {
        [self.h1, self.h2]
    }

    /// The number of features `h₂` (the head's input before the bias).
    pub fn dim(&self) -> usize {
        self.h2
    }

    /// The number of weights and biases, `h₁n + h₁ + h₁h₂ + h₂`.
    pub fn num_params(&self) -> usize {
        self.h1 * self.n + self.h1 + self.h1 * self.h2 + self.h2
    }

    /// Initial weights (layout in the type's docs): `W₁ ~ N(0, 1/n)`, `W₂ ~ N(0, 1/h₁)`
    /// entrywise (LeCun's scaling, which keeps the pre-activations of unit variance for
    /// inputs of unit variance), biases 0; drawn from `rng` in the layout's order.
    pub fn init<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<f64> {
        self.draw(MlpInit::LeCun, rng)
    }

    /// Initial weights by `init` (biases 0): [`MlpInit::LeCun`] is [`init`](Self::init);
    /// [`MlpInit::Orthogonal`] draws `W₁` (`h₁ × n`) then `W₂ᵀ` (`h₁ × h₂`) as `gain` times a
    /// semi-orthogonal matrix each (a transposed semi-orthogonal matrix is one too).
    ///
    /// Errors: an `Orthogonal` gain that is not finite and positive ([`MlpInit::check`]).
    pub fn init_with<R: Rng + ?Sized>(&self, init: MlpInit, rng: &mut R) -> Result<Vec<f64>, PolicyError> {
        init.check()?;
        Ok(self.draw(init, rng))
    }

    fn draw<R: Rng + ?Sized>(&self, init: MlpInit, rng: &mut R) -> Vec<f64> {
        let mut body = vec![0.0; self.num_params()];
        let (w1, rest) = body.split_at_mut(self.h1 * self.n);
        let (_, rest) = rest.split_at_mut(self.h1);
        let (w2t, _) = rest.split_at_mut(self.h1 * self.h2);
        match init {
            MlpInit::LeCun => {
                for (w, fan_in) in [(w1, self.n), (w2t, self.h1)] {
                    let s = 1.0 / (fan_in as f64).sqrt();
                    for w in w {
                        let x: f64 = StandardNormal.sample(rng);
                        *w = s * x;
                    }
                }
            }
            MlpInit::Orthogonal { gain } => {
                semi_orthogonal(w1, self.h1, self.n, gain, rng);
                semi_orthogonal(w2t, self.h1, self.h2, gain, rng);
            }
        }
        body
    }

    /// The four parts of `body` (or of a direction in the same layout), in the layout of the
    /// type's docs: `(W₁ (h₁ × n, row-major), b₁, W₂ᵀ (h₁ × h₂, row-major), b₂)`.
    ///
    /// # Panics
    /// If `body` is shorter than [`num_params`](Self::num_params).
    pub fn layers<'a>(&self, body: &'a [f64]) -> (&'a [f64], &'a [f64], &'a [f64], &'a [f64]) {
        self.split(body)
    }

    fn split<'a>(&self, body: &'a [f64]) -> (&'a [f64], &'a [f64], &'a [f64], &'a [f64]) {
        debug_assert_eq!(body.len(), self.num_params());
        let (w1, rest) = body.split_at(self.h1 * self.n);
        let (b1, rest) = rest.split_at(self.h1);
        let (w2t, b2) = rest.split_at(self.h1 * self.h2);
        (w1, b1, w2t, b2)
    }

    /// The forward pass: `h(ô)` into `out` (length `h₂`), reading component `k` of the
    /// normalized observation as `z(k)`, and each first-layer activation `tanh(W₁ ô + b₁)_l`
    /// handed to `keep(l, value)` (for a backward pass; `|_, _| {}` otherwise).
    ///
    /// The second layer is accumulated unit by unit of the first, so no buffer is needed;
    /// every caller gets the same bits.
    #[inline]
    pub fn forward(
        &self,
        body: &[f64],
        z: impl Fn(usize) -> f64,
        mut keep: impl FnMut(usize, f64),
        out: &mut [f64],
    ) {
        let (w1, b1, w2t, b2) = self.split(body);
        let (n, h2) = (self.n, self.h2);
        let out = &mut out[..h2];
        out.copy_from_slice(b2);
        for (l, (row, b)) in w1.chunks_exact(n).zip(b1).enumerate() {
            let mut s = *b;
            for (k, w) in row.iter().enumerate() {
                s += w * z(k);
            }
            let a = tanh(s);
            keep(l, a);
            for (o, w) in out.iter_mut().zip(&w2t[l * h2..(l + 1) * h2]) {
                *o += w * a;
            }
        }
        for o in out {
            *o = tanh(*o);
        }
    }

    /// [`forward`](Self::forward)'s bits for a normalized observation held in a slice `z`
    /// (length `n`), the first layer's activations written to `a1` (length `h₁`): the same
    /// sums in the same order, with both layers' `tanh` and the second layer's
    /// multiply-adds in loops compiled for the widest vector instructions the CPU has
    /// (run-time dispatch, as [`tanh_biased_rows`](super::tanh_biased_rows)), so the same
    /// bits (tested). About three times faster on one row of Hopper's 64-64 network.
    pub fn forward_buffered(&self, body: &[f64], z: &[f64], a1: &mut [f64], out: &mut [f64]) {
        self.forward_buffered_on(pulp::Arch::new(), body, z, a1, out);
    }

    fn forward_buffered_on(
        &self,
        arch: pulp::Arch,
        body: &[f64],
        z: &[f64],
        a1: &mut [f64],
        out: &mut [f64],
    ) {
        arch.dispatch(Forward { net: self, body, z, a1, out });
    }

    /// The backward pass: the gradient of a scalar with respect to `body`, into `grad`
    /// (length [`num_params`](Self::num_params), same layout), given the normalized
    /// observation `z`, the first-layer activations `a1` and the output `a2 = h(ô)` of the
    /// forward pass, and `g` = the scalar's gradient with respect to `a2` (overwritten by the
    /// gradient with respect to the second layer's pre-activations).
    ///
    /// With `δ₂ = g ⊙ (1 − a₂²)` and `δ₁ = (W₂ᵀ δ₂) ⊙ (1 − a₁²)`: `∂b₂ = δ₂`,
    /// `∂W₂ᵀ_{lk} = a₁ₗ δ₂ₖ`, `∂b₁ = δ₁`, `∂W₁_{lj} = δ₁ₗ zⱼ`.
    #[inline]
    pub fn backward(&self, body: &[f64], z: &[f64], a1: &[f64], a2: &[f64], g: &mut [f64], grad: &mut [f64]) {
        let (_, _, w2t, _) = self.split(body);
        let (n, h1, h2) = (self.n, self.h1, self.h2);
        debug_assert_eq!(grad.len(), self.num_params());
        let g = &mut g[..h2];
        for (gk, a) in g.iter_mut().zip(&a2[..h2]) {
            *gk *= 1.0 - a * a;
        }
        let (gw1, rest) = grad.split_at_mut(h1 * n);
        let (gb1, rest) = rest.split_at_mut(h1);
        let (gw2t, gb2) = rest.split_at_mut(h1 * h2);
        gb2.copy_from_slice(g);
        for l in 0..h1 {
            let col = &w2t[l * h2..(l + 1) * h2];
            let a = a1[l];
            let mut s = 0.0;
            for ((p, w), d) in gw2t[l * h2..(l + 1) * h2].iter_mut().zip(col).zip(g.iter()) {
                s += w * d;
                *p = a * d;
            }
            let d1 = s * (1.0 - a * a);
            gb1[l] = d1;
            for (p, zj) in gw1[l * n..(l + 1) * n].iter_mut().zip(z) {
                *p = d1 * zj;
            }
        }
    }

    /// The forward-mode derivative (a Jacobian–vector product) of `h(ô)` in the direction
    /// `v` of the layers' parameters (same layout as `body`), into `da2` (length `h₂`), given
    /// the normalized observation `z`, the first-layer activations `a1` and the output `a2`
    /// of the forward pass; `da1` (length `h₁`) is scratch.
    ///
    /// With `ȧ₁ = (1 − a₁²) ⊙ (V₁ z + v_{b₁})`: `ȧ₂ = (1 − a₂²) ⊙ (V₂ a₁ + W₂ ȧ₁ + v_{b₂})`.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn tangent(
        &self,
        body: &[f64],
        v: &[f64],
        z: &[f64],
        a1: &[f64],
        a2: &[f64],
        da1: &mut [f64],
        da2: &mut [f64],
    ) {
        let (_, _, w2t, _) = self.split(body);
        let (vw1, vb1, vw2t, vb2) = self.split(v);
        let (n, h2) = (self.n, self.h2);
        let da2 = &mut da2[..h2];
        da2.copy_from_slice(vb2);
        for (l, (row, b)) in vw1.chunks_exact(n).zip(vb1).enumerate() {
            let mut s = *b;
            for (w, zj) in row.iter().zip(z) {
                s += w * zj;
            }
            let (a, d1) = (a1[l], s * (1.0 - a1[l] * a1[l]));
            da1[l] = d1;
            let (vc, wc) = (&vw2t[l * h2..(l + 1) * h2], &w2t[l * h2..(l + 1) * h2]);
            for ((o, vw), w) in da2.iter_mut().zip(vc).zip(wc) {
                *o += vw * a + w * d1;
            }
        }
        for (o, a) in da2.iter_mut().zip(&a2[..h2]) {
            *o *= 1.0 - a * a;
        }
    }

    /// Re-expresses `W₁` and `b₁` for a normalization that changed from mean `m0`, inverse
    /// scale `s0` to `m1`, `s1`, keeping `W₁ ô + b₁` the same function of the raw
    /// observation (inside the clip): `W₁'ₗₖ = W₁ₗₖ sₖ/s'ₖ`, `b₁'ₗ = b₁ₗ + Σₖ W₁ₗₖ sₖ (μ'ₖ − μₖ)`.
    pub(crate) fn reexpress(&self, body: &mut [f64], m0: &[f64], s0: &[f64], m1: &[f64], s1: &[f64]) {
        let (n, h1) = (self.n, self.h1);
        let (w1, rest) = body.split_at_mut(h1 * n);
        let b1 = &mut rest[..h1];
        for (row, b) in w1.chunks_exact_mut(n).zip(b1) {
            let mut shift = 0.0;
            for k in 0..n {
                shift += row[k] * s0[k] * (m1[k] - m0[k]);
                row[k] *= s0[k] / s1[k];
            }
            *b += shift;
        }
    }
}

/// The loops of [`MlpFeatures::forward_buffered`], for `pulp` to compile once per
/// instruction set.
struct Forward<'a> {
    net: &'a MlpFeatures,
    body: &'a [f64],
    z: &'a [f64],
    a1: &'a mut [f64],
    out: &'a mut [f64],
}

impl pulp::WithSimd for Forward<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Forward { net, body, z, a1, out } = self;
        let (w1, b1, w2t, b2) = net.split(body);
        let (n, h1, h2) = (net.n, net.h1, net.h2);
        let (a1, out) = (&mut a1[..h1], &mut out[..h2]);
        // each unit's sum from its bias, in the order of the inputs (forward's)
        for ((s, row), b) in a1.iter_mut().zip(w1.chunks_exact(n)).zip(b1) {
            let mut acc = *b;
            for (w, zk) in row.iter().zip(&z[..n]) {
                acc += w * zk;
            }
            *s = acc;
        }
        for s in a1.iter_mut() {
            *s = tanh(*s);
        }
        // the second layer unit by unit of the first, as forward accumulates it
        out.copy_from_slice(b2);
        for (a, col) in a1.iter().zip(w2t.chunks_exact(h2)) {
            for (o, w) in out.iter_mut().zip(col) {
                *o += w * a;
            }
        }
        for o in out.iter_mut() {
            *o = tanh(*o);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_pcg::Pcg64;

    /// The buffered forward pass (the policy's per-step route) has the bits of
    /// [`MlpFeatures::forward`], on the widest instruction set and on the baseline's, for
    /// Hopper's shape and for odd sizes; a fault that sums a unit's inputs in another order
    /// (from the bias last) is caught.
    #[test]
    fn the_buffered_forward_pass_has_the_bits_of_the_forward_pass() {
        use rand::RngExt;
        let mut rng = Pcg64::new(3, 3);
        for (n, hidden) in [(11, [64, 64]), (4, [7, 5]), (17, [13, 3])] {
            let net = MlpFeatures::new(n, hidden).unwrap();
            let body: Vec<f64> = (0..net.num_params()).map(|_| rng.random::<f64>() - 0.5).collect();
            for _ in 0..20 {
                let z: Vec<f64> = (0..n).map(|_| 4.0 * rng.random::<f64>() - 2.0).collect();
                let (mut want, mut want_a1) = (vec![0.0; hidden[1]], vec![0.0; hidden[0]]);
                net.forward(&body, |k| z[k], |l, a| want_a1[l] = a, &mut want);
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                for arch in [pulp::Arch::Scalar, pulp::Arch::new()] {
                    let (mut out, mut a1) = (vec![0.0; hidden[1]], vec![0.0; hidden[0]]);
                    net.forward_buffered_on(arch, &body, &z, &mut a1, &mut out);
                    assert_eq!((bits(&out), bits(&a1)), (bits(&want), bits(&want_a1)), "{arch:?}");
                }
                // the fault: each unit's sum from its first input, the bias added last
                let (w1, b1, _, _) = net.layers(&body);
                let other: Vec<f64> = w1
                    .chunks_exact(n)
                    .zip(b1)
                    .map(|(row, b)| tanh(row.iter().zip(&z).fold(0.0, |s, (w, x)| s + w * x) + b))
                    .collect();
                assert_ne!(bits(&other), bits(&want_a1), "n = {n}");
            }
        }
    }

    /// The forward pass against a plain layer-by-layer evaluation, and the backward pass
    /// against central differences of a linear function of the output.
    #[test]
    fn forward_and_backward_match_a_plain_evaluation_and_finite_differences() {
        let net = MlpFeatures::new(3, [5, 4]).unwrap();
        let mut body = net.init(&mut Pcg64::new(1, 1));
        for (k, b) in body.iter_mut().enumerate() {
            *b += 0.1 * (k as f64 * 0.3).cos(); // nonzero biases
        }
        let z = [0.3, -1.2, 0.8];
        let c = [0.7, -0.4, 1.1, 0.2]; // the scalar c·h(ô)
        let plain = |body: &[f64]| -> Vec<f64> {
            let (w1, b1, w2t, b2) = net.split(body);
            let a1: Vec<f64> =
                (0..5).map(|l| (b1[l] + (0..3).map(|j| w1[l * 3 + j] * z[j]).sum::<f64>()).tanh()).collect();
            (0..4).map(|k| (b2[k] + (0..5).map(|l| w2t[l * 4 + k] * a1[l]).sum::<f64>()).tanh()).collect()
        };
        let (mut a1, mut a2) = (vec![0.0; 5], vec![0.0; 4]);
        net.forward(&body, |k| z[k], |l, v| a1[l] = v, &mut a2);
        for (x, y) in a2.iter().zip(plain(&body)) {
            assert!((x - y).abs() < 1e-14, "{x} vs {y}");
        }
        let mut g = c.to_vec();
        let mut grad = vec![0.0; net.num_params()];
        net.backward(&body, &z, &a1, &a2, &mut g, &mut grad);
        for k in 0..net.num_params() {
            let h = 1e-6;
            let f = |body: &[f64]| plain(body).iter().zip(&c).map(|(a, b)| a * b).sum::<f64>();
            body[k] += h;
            let up = f(&body);
            body[k] -= 2.0 * h;
            let fd = (up - f(&body)) / (2.0 * h);
            body[k] += h;
            assert!((grad[k] - fd).abs() < 1e-8, "∂[{k}]: {} vs {fd}", grad[k]);
        }
        assert!(MlpFeatures::new(3, [0, 4]).is_err() && MlpFeatures::new(0, [2, 2]).is_err());
    }
}
