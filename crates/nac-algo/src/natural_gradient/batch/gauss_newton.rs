//! The analytic Fisher matrix of a batch, `F = (1/N) Σₜ J(oₜ)ᵀ Σ⁻¹ J(oₜ) ⊕ 2I`, as a
//! matrix-free product over the whole batch at once: the per-observation product of
//! [`BatchGaussian::fisher_vector_at`] (nac-policy) summed over the rows, with the forward
//! pass kept from [`prepare`](GaussNewton::prepare) ([`BatchForward`]) and every layer's
//! share a matrix product over the batch ([`nac_linalg::gemm`]); and, from the same pass,
//! the scores' moments `ĝ = ΨᵀÂ/N` and `tr(ΨᵀΨ)/N` without forming `Ψ`
//! ([`score_moments`](GaussNewton::score_moments)).
//!
//! For the MLP (`Φ = [A₂, 1]`, `A₁`, `A₂` the layers' activations over the rows, `Ẑ` the
//! normalized observations, `Dₗ = 1 − Aₗ²`, `V` the direction, `W` the head without its bias
//! column), the forward-mode pass is `Ȧ₁ = D₁ ⊙ (Ẑ V₁ᵀ + v_{b₁})`,
//! `Ȧ₂ = D₂ ⊙ (A₁ V₂ + Ȧ₁ W₂ + v_{b₂})`, `U = (Φ V_headᵀ + Ȧ₂ Wᵀ) Σ⁻¹ / N`; the backward
//! pass is `Uᵀ Φ` (head), `G₂ = D₂ ⊙ (U W)`, `A₁ᵀ G₂`, `1ᵀ G₂` (second layer),
//! `G₁ = D₁ ⊙ (G₂ W₂ᵀ)`, `G₁ᵀ Ẑ`, `1ᵀ G₁` (first layer); the `log σ` block is `2v`. For the
//! linear and RFF maps only the head's terms remain (the block-diagonal `ΦᵀΦ/(Nσᵢ²)`).
//! The scores' moments are the same backward pass with `Uₜᵢ = Âₜ εₜᵢ/(σᵢ² N)`
//! (`ε = a − μ`); a score's squared norm is a sum of products of per-row norms
//! (`‖∂W₁‖² = ‖δ₁‖²‖ẑ‖²`, …). About 36 multiply-adds per row and network weight per
//! product; the row-by-row route costs half as much again and runs at scalar speed.

use super::forward::{BatchForward, fit, halves};
use crate::error::AlgoError;
use nac_linalg::{RowMajor, gemm};
use nac_policy::batch::{BatchGaussian, FeatureMap, MlpFeatures};

/// The analytic Fisher of one batch at one θ, ready for products (see the module's docs).
///
/// [`prepare`](Self::prepare) runs the forward pass over the rows and copies the weights it
/// needs, so a product reads the policy as it was then, whatever happens to the policy
/// afterwards. The buffers are kept between batches (no allocation once they have grown to
/// a batch's size).
#[derive(Debug, Clone, Default)]
pub struct GaussNewton {
    rows: usize,
    // the shapes, θ's parts a product reads, 1/σᵢ², 1/N
    net: Net,
    // per row: Ẑ, A₁, Φ = [A₂, 1] (the pass), D₁ = 1 − A₁², D₂ = 1 − A₂²
    pass: BatchForward,
    d1: Vec<f64>,
    d2: Vec<f64>,
    // the head (m × F), for the scores' moments
    weights: Vec<f64>,
    // a product's scratch: Ȧ₁, Ȧ₂, U, G₂, G₁
    da1: Vec<f64>,
    da2: Vec<f64>,
    u: Vec<f64>,
    g2: Vec<f64>,
    g1: Vec<f64>,
    // apply keeps the rows whole (no two halves; set_split_rows(false))
    whole_rows: bool,
}

impl GaussNewton {
    /// An empty operator (call [`prepare`](Self::prepare) before a product).
    pub fn new() -> Self {
        Self::default()
    }

    /// The rows of the prepared batch.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// The parameter count `d` of the prepared policy (the length of a product's vectors).
    pub fn dim(&self) -> usize {
        let net = &self.net;
        net.m * net.f + net.m + net.body.len()
    }

    /// Takes the batch `obs` (raw observations, row-major `rows × n`) at the policy's current
    /// θ: the forward pass over the rows ([`BatchForward`]), and the weights and standard
    /// deviations a product needs.
    ///
    /// Errors: [`AlgoError::DimensionMismatch`] for an empty batch or a length that is not a
    /// multiple of `n`.
    pub fn prepare(&mut self, policy: &BatchGaussian, obs: &[f64]) -> Result<(), AlgoError> {
        self.pass.run(policy, obs)?;
        let (n, m, f) = (policy.obs_dim(), policy.action_dim(), policy.feature_dim());
        let rows = self.pass.rows();
        self.rows = rows;
        let net = &mut self.net;
        (net.n, net.m, net.f, net.inv_n) = (n, m, f, 1.0 / rows as f64);
        net.mlp = match policy.feature_map() {
            FeatureMap::Mlp(h) => Some(*h),
            _ => None,
        };
        let h1 = self.net.mlp.map_or(0, |h| h.hidden()[0]);
        let h2 = f - 1;
        fit(&mut self.d1, rows * h1);
        fit(&mut self.d2, if self.net.mlp.is_some() { rows * h2 } else { 0 });
        if self.net.mlp.is_some() {
            for (d, a) in self.d1.iter_mut().zip(self.pass.first_layer()) {
                *d = 1.0 - a * a;
            }
            for (d, row) in self.d2.chunks_exact_mut(h2).zip(self.pass.features().chunks_exact(f)) {
                for (d, a) in d.iter_mut().zip(row) {
                    *d = 1.0 - a * a;
                }
            }
        }
        self.weights.clear();
        self.weights.extend_from_slice(policy.weights());
        self.net.w_head.clear();
        for row in policy.weights().chunks_exact(f) {
            self.net.w_head.extend_from_slice(&row[..h2]);
        }
        self.net.body.clear();
        self.net.body.extend_from_slice(policy.body());
        self.net.inv_var.clear();
        self.net.inv_var.extend((0..m).map(|i| 1.0 / (policy.sigma(i) * policy.sigma(i))));
        fit(&mut self.u, rows * m);
        fit(&mut self.da1, rows * h1);
        fit(&mut self.da2, if self.net.mlp.is_some() { rows * h2 } else { 0 });
        fit(&mut self.g2, if self.net.mlp.is_some() { rows * h2 } else { 0 });
        fit(&mut self.g1, rows * h1);
        Ok(())
    }

    /// `out = F v` (both of length [`dim`](Self::dim)) for the prepared batch. Allocation-free
    /// but for rayon's job queue, which takes a block for every 63 jobs handed to its pool
    /// from outside it (two per product; tests/no_alloc.rs).
    ///
    /// A batch of at least [`SPLIT_ROWS`](super::SPLIT_ROWS) rows is taken in two fixed
    /// halves of its rows, on two threads where the machine has them (`rayon::join`): each
    /// row's share of the product reads that row only, so the halves give the bits of the
    /// whole (tested), and each sum over the rows runs over the whole batch in one order,
    /// whatever the thread count.
    ///
    /// # Panics
    /// If `v` or `out` is not of length [`dim`](Self::dim) (a caller's bug: the lengths are
    /// the policy's).
    pub fn apply(&mut self, v: &[f64], out: &mut [f64]) {
        let d = self.dim();
        assert!(v.len() == d && out.len() == d, "GaussNewton::apply: vectors of length {d}");
        let (rows, net) = (self.rows, &self.net);
        let head = net.m * net.f;
        let block = Block {
            rows,
            z: self.pass.normalized(),
            a1: self.pass.first_layer(),
            phi: self.pass.features(),
            d1: &self.d1,
            d2: &self.d2,
            da1: &mut self.da1,
            da2: &mut self.da2,
            u: &mut self.u,
            g2: &mut self.g2,
            g1: &mut self.g1,
        };
        let split = halves(rows).filter(|_| !self.whole_rows);
        match split {
            Some(r) => {
                let (top, bottom) = block.split_at(r, net);
                rayon::join(|| net.product_rows(v, top), || net.product_rows(v, bottom));
            }
            None => net.product_rows(v, block),
        }
        for i in 0..net.m {
            out[head + i] = 2.0 * v[head + i];
        }
        net.reduce(&self.pass, &self.u, &self.g2, &self.g1, out, split.is_some());
    }

    /// Whether [`apply`](Self::apply) may split a batch's rows (on by default; off, every
    /// pass runs over the whole batch at once, for the tests and benchmarks that compare).
    pub fn set_split_rows(&mut self, split: bool) {
        self.whole_rows = !split;
    }

    /// The scores' moments of the prepared batch without forming `Ψ`: `ĝ = (1/N) Σₜ Âₜ ψₜ`
    /// into `grad` (length [`dim`](Self::dim)), and `tr(ΨᵀΨ)/N = (1/N) Σₜ ‖ψₜ‖²` returned,
    /// for the actions `actions` (`rows × m`, as drawn) and the weights `adv` (`rows`), with
    /// `ψₜ = ∇θ log π(aₜ | oₜ)` at the prepared θ ([`BatchGaussian::score`]'s quantity).
    /// Allocation-free.
    ///
    /// # Panics
    /// If the lengths are not the prepared batch's (a caller's bug).
    pub fn score_moments(&mut self, actions: &[f64], adv: &[f64], grad: &mut [f64]) -> f64 {
        let (rows, n, m, f) = (self.rows, self.net.n, self.net.m, self.net.f);
        assert!(
            actions.len() == rows * m && adv.len() == rows && grad.len() == self.dim(),
            "score_moments: lengths"
        );
        let head = m * f;
        let ok = "shapes fixed by prepare";
        // U ← M = Φ Wᵀ, then C = (a − μ)/σ² per entry; the log σ scores ε²/σ² − 1
        let phi = RowMajor::new(self.pass.features(), rows, f).expect(ok);
        gemm(&mut self.u, false, 1.0, phi, RowMajor::new(&self.weights, m, f).expect(ok).t()).expect(ok);
        let inv_n = self.net.inv_n;
        grad[head..head + m].iter_mut().for_each(|g| *g = 0.0);
        let mut sq = 0.0;
        for (r, (c, a)) in self.u.chunks_exact_mut(m).zip(actions.chunks_exact(m)).enumerate() {
            let mut cc = 0.0;
            for i in 0..m {
                let e = a[i] - c[i];
                c[i] = e * self.net.inv_var[i];
                let s = e * c[i] - 1.0;
                grad[head + i] += adv[r] * s * inv_n;
                sq += s * s;
                cc += c[i] * c[i];
            }
            let pp: f64 = self.pass.features()[r * f..(r + 1) * f].iter().map(|p| p * p).sum();
            sq += cc * pp;
        }
        let net = &self.net;
        if let Some(h) = net.mlp {
            // the layers' squared norms per row, from the unweighted δ₂ = D₂ ⊙ (C W), δ₁
            let [h1, h2] = h.hidden();
            net.backward_rows(&self.u, &self.d1, &self.d2, &mut self.g2, &mut self.g1, rows);
            for r in 0..rows {
                let norm = |x: &[f64]| x.iter().map(|v| v * v).sum::<f64>();
                let a1 = norm(&self.pass.first_layer()[r * h1..(r + 1) * h1]);
                let z = norm(&self.pass.normalized()[r * n..(r + 1) * n]);
                let (d2, d1) = (norm(&self.g2[r * h2..(r + 1) * h2]), norm(&self.g1[r * h1..(r + 1) * h1]));
                sq += d2 * (a1 + 1.0) + d1 * (z + 1.0);
            }
        }
        // ĝ: the backward pass of the rows Âₜ Cₜ / N
        for (c, a) in self.u.chunks_exact_mut(m).zip(adv) {
            c.iter_mut().for_each(|x| *x *= a * inv_n);
        }
        net.backward_rows(&self.u, &self.d1, &self.d2, &mut self.g2, &mut self.g1, rows);
        net.reduce(&self.pass, &self.u, &self.g2, &self.g1, grad, false);
        sq * inv_n
    }
}

/// What a product reads besides the batch's rows, copied by [`GaussNewton::prepare`]: the
/// shapes, θ's parts (the layers, the head without its bias column), `1/σᵢ²` and `1/N`.
#[derive(Debug, Clone, Default)]
struct Net {
    mlp: Option<MlpFeatures>,
    n: usize,
    m: usize,
    f: usize,
    body: Vec<f64>,
    w_head: Vec<f64>,
    inv_var: Vec<f64>,
    inv_n: f64,
}

/// One block of a batch's rows: the forward pass's rows it reads (`Ẑ`, `A₁`, `Φ`, `D₁`,
/// `D₂`) and the product's scratch rows it writes (`Ȧ₁`, `Ȧ₂`, `U`, `G₂`, `G₁`).
struct Block<'a> {
    rows: usize,
    z: &'a [f64],
    a1: &'a [f64],
    phi: &'a [f64],
    d1: &'a [f64],
    d2: &'a [f64],
    da1: &'a mut [f64],
    da2: &'a mut [f64],
    u: &'a mut [f64],
    g2: &'a mut [f64],
    g1: &'a mut [f64],
}

impl<'a> Block<'a> {
    /// The first `r` rows and the rest.
    fn split_at(self, r: usize, net: &Net) -> (Block<'a>, Block<'a>) {
        let [h1, h2] = net.mlp.map_or([0, 0], |h| h.hidden());
        let (n, m, f) = (net.n, net.m, net.f);
        // the linear and RFF maps have no Ẑ, A₁, D or layer scratch (empty slices)
        let at = |len: usize, width: usize| if len == 0 { 0 } else { r * width };
        let (z0, z1) = self.z.split_at(at(self.z.len(), n));
        let (a0, a1) = self.a1.split_at(at(self.a1.len(), h1));
        let (p0, p1) = self.phi.split_at(r * f);
        let (e0, e1) = self.d1.split_at(at(self.d1.len(), h1));
        let (q0, q1) = self.d2.split_at(at(self.d2.len(), h2));
        let (x0, x1) = self.da1.split_at_mut(at(self.da1.len(), h1));
        let (y0, y1) = self.da2.split_at_mut(at(self.da2.len(), h2));
        let (u0, u1) = self.u.split_at_mut(r * m);
        let (s0, s1) = self.g2.split_at_mut(at(self.g2.len(), h2));
        let (t0, t1) = self.g1.split_at_mut(at(self.g1.len(), h1));
        let top = Block {
            rows: r,
            z: z0,
            a1: a0,
            phi: p0,
            d1: e0,
            d2: q0,
            da1: x0,
            da2: y0,
            u: u0,
            g2: s0,
            g1: t0,
        };
        let bottom = Block {
            rows: self.rows - r,
            z: z1,
            a1,
            phi: p1,
            d1: e1,
            d2: q1,
            da1: x1,
            da2: y1,
            u: u1,
            g2: s1,
            g1: t1,
        };
        (top, bottom)
    }
}

impl Net {
    /// A block's share of a product `F v` that reads its own rows only: the forward-mode
    /// pass `U = (Φ V_headᵀ + Ȧ₂ Wᵀ) Σ⁻¹ / N` and the backward pass's `G₂`, `G₁` (module
    /// docs).
    fn product_rows(&self, v: &[f64], b: Block<'_>) {
        let Block { rows, z, a1, phi, d1, d2, da1, da2, u, g2, g1 } = b;
        let (n, m, f) = (self.n, self.m, self.f);
        let head = m * f;
        let ok = "shapes fixed by prepare";
        let phi = RowMajor::new(phi, rows, f).expect(ok);
        gemm(u, false, 1.0, phi, RowMajor::new(&v[..head], m, f).expect(ok).t()).expect(ok);
        if let Some(h) = self.mlp {
            let [h1, h2] = h.hidden();
            let (_, _, w2t, _) = h.layers(&self.body);
            let (vw1, vb1, vw2t, vb2) = h.layers(&v[head + m..]);
            let z = RowMajor::new(z, rows, n).expect(ok);
            gemm(da1, false, 1.0, z, RowMajor::new(vw1, h1, n).expect(ok).t()).expect(ok);
            plus_bias_times(da1, vb1, d1);
            let a1 = RowMajor::new(a1, rows, h1).expect(ok);
            gemm(da2, false, 1.0, a1, RowMajor::new(vw2t, h1, h2).expect(ok)).expect(ok);
            let da1 = RowMajor::new(da1, rows, h1).expect(ok);
            gemm(da2, true, 1.0, da1, RowMajor::new(w2t, h1, h2).expect(ok)).expect(ok);
            plus_bias_times(da2, vb2, d2);
            let da2 = RowMajor::new(da2, rows, h2).expect(ok);
            gemm(u, true, 1.0, da2, RowMajor::new(&self.w_head, m, h2).expect(ok).t()).expect(ok);
        }
        for row in u.chunks_exact_mut(m) {
            for (x, iv) in row.iter_mut().zip(&self.inv_var) {
                *x *= iv * self.inv_n;
            }
        }
        self.backward_rows(u, d1, d2, g2, g1, rows);
    }

    /// The backward pass's rows for the rows `uₜ` of `U`: `G₂ = D₂ ⊙ (U W)`,
    /// `G₁ = D₁ ⊙ (G₂ W₂ᵀ)` (the MLP only).
    fn backward_rows(&self, u: &[f64], d1: &[f64], d2: &[f64], g2: &mut [f64], g1: &mut [f64], rows: usize) {
        let Some(h) = self.mlp else { return };
        let [h1, h2] = h.hidden();
        let (_, _, w2t, _) = h.layers(&self.body);
        let ok = "shapes fixed by prepare";
        let u = RowMajor::new(u, rows, self.m).expect(ok);
        gemm(g2, false, 1.0, u, RowMajor::new(&self.w_head, self.m, h2).expect(ok)).expect(ok);
        g2.iter_mut().zip(d2).for_each(|(g, d)| *g *= d);
        let g2 = RowMajor::new(g2, rows, h2).expect(ok);
        gemm(g1, false, 1.0, g2, RowMajor::new(w2t, h1, h2).expect(ok).t()).expect(ok);
        g1.iter_mut().zip(d1).for_each(|(g, d)| *g *= d);
    }

    /// `out`'s head and layer blocks (not `log σ`'s) `= Σₜ Jₜᵀ uₜ`, the sums over all the
    /// rows: the head's `UᵀΦ` and the layers' `A₁ᵀG₂`, `1ᵀG₂`, `1ᵀG₁`, `G₁ᵀẐ`; with
    /// `two`, in two shares on two threads (`A₁ᵀG₂` by halves of its rows). Each entry is
    /// the same sum over the whole batch either way.
    fn reduce(&self, pass: &BatchForward, u: &[f64], g2: &[f64], g1: &[f64], out: &mut [f64], two: bool) {
        let (n, m, f) = (self.n, self.m, self.f);
        let rows = pass.rows();
        let ok = "shapes fixed by prepare";
        let (out_head, rest) = out.split_at_mut(m * f);
        let phi = RowMajor::new(pass.features(), rows, f).expect(ok);
        let u = RowMajor::new(u, rows, m).expect(ok);
        let Some(h) = self.mlp else {
            gemm(out_head, false, 1.0, u.t(), phi).expect(ok);
            return;
        };
        let [h1, h2] = h.hidden();
        let body = &mut rest[m..];
        let (ow1, body) = body.split_at_mut(h1 * n);
        let (ob1, body) = body.split_at_mut(h1);
        let (ow2t, ob2) = body.split_at_mut(h1 * h2);
        let (a1, g2v) =
            (RowMajor::new(pass.first_layer(), rows, h1).expect(ok), RowMajor::new(g2, rows, h2).expect(ok));
        let g1v = RowMajor::new(g1, rows, h1).expect(ok);
        let z = RowMajor::new(pass.normalized(), rows, n).expect(ok);
        // A₁ᵀG₂'s rows are A₁'s columns: the halves of the columns give the halves of the rows
        // (each entry the same sum over the batch, tested)
        let half = h1 / 2;
        let (top, bottom) = ow2t.split_at_mut(half * h2);
        let mut first = || {
            gemm(out_head, false, 1.0, u.t(), phi).expect(ok);
            column_sums(g2, h2, ob2);
            gemm(top, false, 1.0, a1.columns(0, half).expect(ok).t(), g2v).expect(ok);
        };
        let mut second = || {
            column_sums(g1, h1, ob1);
            gemm(ow1, false, 1.0, g1v.t(), z).expect(ok);
            gemm(bottom, false, 1.0, a1.columns(half, h1).expect(ok).t(), g2v).expect(ok);
        };
        if two {
            rayon::join(first, second);
        } else {
            first();
            second();
        }
    }
}

/// `x ← (x + b) ⊙ d`, row by row (`b` one row's width).
fn plus_bias_times(x: &mut [f64], b: &[f64], d: &[f64]) {
    for (row, d) in x.chunks_exact_mut(b.len()).zip(d.chunks_exact(b.len())) {
        for ((x, b), d) in row.iter_mut().zip(b).zip(d) {
            *x = (*x + b) * d;
        }
    }
}

fn column_sums(a: &[f64], cols: usize, out: &mut [f64]) {
    out.iter_mut().for_each(|o| *o = 0.0);
    for row in a.chunks_exact(cols) {
        for (o, x) in out.iter_mut().zip(row) {
            *o += x;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::random_policies;
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    /// The batch's product against the per-observation route
    /// ([`BatchGaussian::fisher_vector_at`], row by row, tested against finite-difference
    /// Jacobians in fisher.rs) averaged over the rows, for the three feature maps; and the
    /// product reads the policy as prepared, not as it is later.
    #[test]
    fn the_batch_product_is_the_average_of_the_per_observation_products() {
        let mut rng = Pcg64::seed_from_u64(21);
        let rows = 37;
        let obs: Vec<f64> = (0..rows * 4).map(|_| 2.0 * rng.random::<f64>() - 1.0).collect();
        for mut pi in random_policies(4, &obs, &mut rng) {
            let d = pi.num_params();
            let mut ws = pi.workspace();
            let mut gn = GaussNewton::new();
            gn.prepare(&pi, &obs).unwrap();
            assert_eq!((gn.rows(), gn.dim()), (rows, d));
            for _ in 0..3 {
                let v: Vec<f64> = (0..d).map(|_| rng.random::<f64>() - 0.5).collect();
                let mut want = vec![0.0; d];
                for o in obs.chunks_exact(4) {
                    pi.fisher_vector_at(o, &v, &mut ws, &mut want);
                }
                want.iter_mut().for_each(|w| *w /= rows as f64);
                let mut got = vec![0.0; d];
                gn.apply(&v, &mut got);
                let scale = want.iter().fold(0.0_f64, |s, w| s.max(w.abs()));
                for (k, (g, w)) in got.iter().zip(&want).enumerate() {
                    assert!((g - w).abs() <= 1e-12 * scale, "entry {k} of {d}: {g} vs {w}");
                }
            }
            // a later change of θ does not reach the prepared operator
            let v: Vec<f64> = (0..d).map(|k| (k as f64).sin()).collect();
            let (mut before, mut after) = (vec![0.0; d], vec![0.0; d]);
            gn.apply(&v, &mut before);
            let moved: Vec<f64> = pi.params().iter().map(|t| t + 0.1).collect();
            pi.set_params(&moved).unwrap();
            gn.apply(&v, &mut after);
            assert_eq!(before, after);
        }
        let pi = BatchGaussian::linear(4, 2, &[0.0, 0.0]).unwrap();
        assert!(GaussNewton::new().prepare(&pi, &[]).is_err());
        assert!(GaussNewton::new().prepare(&pi, &[0.0; 6]).is_err());
    }
    /// A batch of at least [`SPLIT_ROWS`](super::SPLIT_ROWS) rows, its product taken in two
    /// halves of the rows (on two threads where there are two), has the bits of the product
    /// over the whole batch at once, for the three maps and a network of Hopper's shape (11
    /// inputs, 64-64, 3 actions); an odd row count splits unevenly. The bits are the
    /// condition for the learner's run to be the same whatever the thread count.
    #[test]
    fn the_product_in_two_halves_has_the_bits_of_the_whole_batch() {
        let mut rng = Pcg64::seed_from_u64(5);
        let rows = 1001;
        for n in [4, 11] {
            let obs: Vec<f64> = (0..rows * n).map(|_| 2.0 * rng.random::<f64>() - 1.0).collect();
            let mut policies = random_policies(n, &obs, &mut rng);
            let mut hopper = BatchGaussian::mlp(n, 3, [64, 64], &[0.0; 3], &mut rng).unwrap();
            hopper.normalizer_mut().merge_batch(&obs[..100 * n]);
            policies.push(hopper);
            for pi in policies {
                let d = pi.num_params();
                let (mut halves, mut whole) = (GaussNewton::new(), GaussNewton::new());
                whole.set_split_rows(false);
                halves.prepare(&pi, &obs).unwrap();
                whole.prepare(&pi, &obs).unwrap();
                for _ in 0..3 {
                    let v: Vec<f64> = (0..d).map(|_| rng.random::<f64>() - 0.5).collect();
                    let (mut a, mut b) = (vec![0.0; d], vec![0.0; d]);
                    halves.apply(&v, &mut a);
                    whole.apply(&v, &mut b);
                    let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&a), bits(&b), "n = {n}, d = {d}");
                }
            }
        }
    }

    /// The scores' moments against the row-by-row scores ([`BatchGaussian::score`], tested
    /// against finite differences of `log π` in nac-policy): `ĝ = Σ Âψ/N` and
    /// `Σ ‖ψ‖²/N`, for the three feature maps.
    #[test]
    fn the_score_moments_are_those_of_the_row_by_row_scores() {
        let mut rng = Pcg64::seed_from_u64(33);
        let rows = 31;
        let obs: Vec<f64> = (0..rows * 3).map(|_| 2.0 * rng.random::<f64>() - 1.0).collect();
        let act: Vec<f64> = (0..rows * 2).map(|_| 2.0 * rng.random::<f64>() - 1.0).collect();
        let adv: Vec<f64> = (0..rows).map(|_| rng.random::<f64>() - 0.5).collect();
        for pi in random_policies(3, &obs, &mut rng) {
            let d = pi.num_params();
            let (mut want_g, mut want_sq, mut psi, mut ws) =
                (vec![0.0; d], 0.0, vec![0.0; d], pi.workspace());
            for r in 0..rows {
                pi.score(&obs[r * 3..(r + 1) * 3], &act[r * 2..(r + 1) * 2], &mut ws, &mut psi);
                for (g, p) in want_g.iter_mut().zip(&psi) {
                    *g += adv[r] * p / rows as f64;
                }
                want_sq += psi.iter().map(|p| p * p).sum::<f64>() / rows as f64;
            }
            let mut gn = GaussNewton::new();
            gn.prepare(&pi, &obs).unwrap();
            let mut g = vec![0.0; d];
            let sq = gn.score_moments(&act, &adv, &mut g);
            assert!((sq - want_sq).abs() <= 1e-12 * want_sq, "tr ΨᵀΨ/N: {sq} vs {want_sq}");
            let scale = want_g.iter().fold(0.0_f64, |s, w| s.max(w.abs()));
            for (k, (a, b)) in g.iter().zip(&want_g).enumerate() {
                assert!((a - b).abs() <= 1e-12 * scale, "ĝ[{k}] of {d}: {a} vs {b}");
            }
        }
    }
}
