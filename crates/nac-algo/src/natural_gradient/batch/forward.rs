//! The policy's forward pass over a batch of raw observations at once: the feature rows
//! `Φ = [φ(ô₁), 1; …]` (`rows × F`), and for the MLP the normalized observations `Ẑ` and the
//! first layer's activations `A₁`, its two layers as matrix products over the rows
//! (`A₁ = tanh(Ẑ W₁ᵀ + b₁)`, `A₂ = tanh(A₁ W₂ + b₂)`, [`nac_linalg::gemm`]).
//!
//! The batch learner runs the MLP forward over its whole batch three times per update (the
//! Fisher's, the scores', the candidate step's means): row by row that is `tanh` and scalar
//! multiply-adds, about 6 µs per row of Hopper's 64-64 network; as matrix products only the
//! `tanh` remains. The rows agree with [`BatchGaussian::features`] to rounding (the products
//! sum in another order); for the linear and RFF maps they are its bits.

use crate::error::AlgoError;
use nac_linalg::{RowMajor, gemm};
use nac_policy::batch::{BatchGaussian, FeatureMap, MlpFeatures, tanh_biased_rows};

/// The buffers of one forward pass over a batch (kept between batches: no allocation once
/// they have grown to a batch's size).
#[derive(Debug, Clone, Default)]
pub struct BatchForward {
    rows: usize,
    f: usize,
    z: Vec<f64>,
    a1: Vec<f64>,
    a2: Vec<f64>,
    phi: Vec<f64>,
}

/// Rows at or above which a pass over a batch is taken in two fixed halves of its rows, on
/// two threads where the machine has them (`rayon::join`): a row's share of the pass reads
/// that row only, so the bits are those of the whole batch at once (tested), whatever the
/// thread count. (faer's product of a single row takes another route, whose last bits
/// differ: the halves are never that small.)
pub const SPLIT_ROWS: usize = 256;

/// The first half's rows when a batch of `rows` is split: `rows / 2` from [`SPLIT_ROWS`]
/// rows on, fixed by the row count alone.
pub(super) fn halves(rows: usize) -> Option<usize> {
    (rows >= SPLIT_ROWS).then_some(rows / 2)
}

pub(super) fn fit(v: &mut Vec<f64>, len: usize) {
    v.clear();
    v.resize(len, 0.0);
}

/// The MLP's two tanh layers over `rows` inputs `x` (row-major `rows × n`) as matrix
/// products: `A₁ = tanh(X W₁ᵀ + b₁)` into `a1`, `A₂ = tanh(A₁ W₂ + b₂)` into `a2` (both
/// resized; `body` in [`MlpFeatures`]' layout). The policy's pass and the MLP critic's share it.
pub(super) fn mlp_layers(
    h: &MlpFeatures,
    body: &[f64],
    x: &[f64],
    rows: usize,
    a1: &mut Vec<f64>,
    a2: &mut Vec<f64>,
) {
    let [h1, h2] = h.hidden();
    fit(a1, rows * h1);
    fit(a2, rows * h2);
    mlp_layers_into(h, body, x, rows, a1, a2);
}

/// [`mlp_layers`] into buffers of the rows' size (`rows × h₁`, `rows × h₂`).
fn mlp_layers_into(h: &MlpFeatures, body: &[f64], x: &[f64], rows: usize, a1: &mut [f64], a2: &mut [f64]) {
    let (n, [h1, h2]) = (h.input_dim(), h.hidden());
    let (w1, b1, w2t, b2) = h.layers(body);
    let ok = "shapes fixed by the network";
    let x = RowMajor::new(&x[..rows * n], rows, n).expect(ok);
    gemm(a1, false, 1.0, x, RowMajor::new(w1, h1, n).expect(ok).t()).expect(ok);
    tanh_biased_rows(a1, b1);
    let a = RowMajor::new(a1, rows, h1).expect(ok);
    gemm(a2, false, 1.0, a, RowMajor::new(w2t, h1, h2).expect(ok)).expect(ok);
    tanh_biased_rows(a2, b2);
}

/// The MLP pass over one block of rows: `obs` normalized into `z`, the layers into `a1`,
/// `a2`, and `Φ = [A₂, 1]` into `phi` (every buffer the block's rows).
fn mlp_rows(
    policy: &BatchGaussian,
    h: &MlpFeatures,
    obs: &[f64],
    z: &mut [f64],
    a1: &mut [f64],
    a2: &mut [f64],
    phi: &mut [f64],
) {
    let (n, f, h2) = (policy.obs_dim(), policy.feature_dim(), h.hidden()[1]);
    for (o, z) in obs.chunks_exact(n).zip(z.chunks_exact_mut(n)) {
        policy.normalizer().normalize(o, z);
    }
    mlp_layers_into(h, policy.body(), z, obs.len() / n, a1, a2);
    for (row, phi) in a2.chunks_exact(h2).zip(phi.chunks_exact_mut(f)) {
        phi[..h2].copy_from_slice(row);
        phi[h2] = 1.0;
    }
}

impl BatchForward {
    /// Empty buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// The forward pass of `policy` at its current θ over `obs` (raw observations, row-major
    /// `rows × n`).
    ///
    /// Errors: [`AlgoError::DimensionMismatch`] for an empty batch or a length that is not a
    /// multiple of `n`.
    pub fn run(&mut self, policy: &BatchGaussian, obs: &[f64]) -> Result<(), AlgoError> {
        let (n, f) = (policy.obs_dim(), policy.feature_dim());
        if obs.is_empty() || !obs.len().is_multiple_of(n) {
            return Err(AlgoError::DimensionMismatch {
                what: "observations (rows × obs_dim, rows ≥ 1)",
                expected: n * obs.len().div_ceil(n).max(1),
                found: obs.len(),
            });
        }
        let rows = obs.len() / n;
        (self.rows, self.f) = (rows, f);
        fit(&mut self.phi, rows * f);
        let FeatureMap::Mlp(h) = policy.feature_map() else {
            fit(&mut self.z, 0);
            fit(&mut self.a1, 0);
            for (o, row) in obs.chunks_exact(n).zip(self.phi.chunks_exact_mut(f)) {
                policy.features(o, row);
            }
            return Ok(());
        };
        let [h1, h2] = h.hidden();
        fit(&mut self.z, rows * n);
        fit(&mut self.a1, rows * h1);
        fit(&mut self.a2, rows * h2);
        let (z, a1, a2, phi) = (&mut self.z[..], &mut self.a1[..], &mut self.a2[..], &mut self.phi[..]);
        match halves(rows) {
            // each row's pass reads that row only: the halves give the bits of the whole
            Some(r) => {
                let (o0, o1) = obs.split_at(r * n);
                let (z0, z1) = z.split_at_mut(r * n);
                let (x0, x1) = a1.split_at_mut(r * h1);
                let (y0, y1) = a2.split_at_mut(r * h2);
                let (p0, p1) = phi.split_at_mut(r * f);
                rayon::join(
                    || mlp_rows(policy, h, o0, z0, x0, y0, p0),
                    || mlp_rows(policy, h, o1, z1, x1, y1, p1),
                );
            }
            None => mlp_rows(policy, h, obs, z, a1, a2, phi),
        }
        Ok(())
    }

    /// The rows of the last pass.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// `Φ`, the feature rows (`rows × F`, each ending in the bias entry 1).
    pub fn features(&self) -> &[f64] {
        &self.phi
    }

    /// `Ẑ`, the normalized observations (`rows × n`; the MLP only, empty otherwise).
    pub fn normalized(&self) -> &[f64] {
        &self.z
    }

    /// `A₁`, the first layer's activations (`rows × h₁`; the MLP only, empty otherwise).
    pub fn first_layer(&self) -> &[f64] {
        &self.a1
    }

    /// The means `μ = W φ̃` of the rows at `policy`'s θ (`rows × m` into `mu`), the policy
    /// the pass was run with.
    pub fn means(&self, policy: &BatchGaussian, mu: &mut [f64]) {
        let (m, f) = (policy.action_dim(), self.f);
        let ok = "shapes fixed by the policy";
        let phi = RowMajor::new(&self.phi, self.rows, f).expect(ok);
        let w = RowMajor::new(policy.weights(), m, f).expect(ok);
        gemm(&mut mu[..self.rows * m], false, 1.0, phi, w.t()).expect(ok);
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::random_policies;
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    /// The batch's rows and means against the row-by-row [`BatchGaussian::features`] and
    /// [`BatchGaussian::mean`], for the three maps; bad shapes are typed errors.
    #[test]
    fn the_batch_pass_gives_the_row_by_row_features_and_means() {
        let mut rng = Pcg64::seed_from_u64(8);
        let rows = 29;
        let obs: Vec<f64> = (0..rows * 4).map(|_| 3.0 * rng.random::<f64>() - 1.0).collect();
        for pi in random_policies(4, &obs, &mut rng) {
            let (f, m) = (pi.feature_dim(), pi.action_dim());
            let mut fwd = BatchForward::new();
            fwd.run(&pi, &obs).unwrap();
            assert_eq!(fwd.rows(), rows);
            let mut mu = vec![0.0; rows * m];
            fwd.means(&pi, &mut mu);
            let (mut row, mut want_mu, mut ws) = (vec![0.0; f], vec![0.0; m], pi.workspace());
            for (r, o) in obs.chunks_exact(4).enumerate() {
                pi.features(o, &mut row);
                for (k, (a, b)) in fwd.features()[r * f..(r + 1) * f].iter().zip(&row).enumerate() {
                    assert!((a - b).abs() <= 1e-14, "row {r}, feature {k}: {a} vs {b}");
                }
                pi.mean(o, &mut ws, &mut want_mu);
                for (a, b) in mu[r * m..(r + 1) * m].iter().zip(&want_mu) {
                    assert!((a - b).abs() <= 1e-13 * (1.0 + b.abs()), "row {r}: mean {a} vs {b}");
                }
            }
        }
        let pi = BatchGaussian::linear(4, 2, &[0.0, 0.0]).unwrap();
        let mut fwd = BatchForward::new();
        assert!(matches!(fwd.run(&pi, &[]), Err(AlgoError::DimensionMismatch { .. })));
        assert!(matches!(fwd.run(&pi, &[0.0; 6]), Err(AlgoError::DimensionMismatch { .. })));
    }

    /// A batch of at least [`SPLIT_ROWS`] rows, taken in two halves on two threads, has the
    /// bits of the same rows passed in blocks of 143, too small to be split (each row's
    /// pass reads that row only), for the maps of the tests and an MLP of Hopper's shape;
    /// an odd row count splits unevenly.
    #[test]
    fn the_pass_in_two_halves_has_the_bits_of_small_blocks() {
        let mut rng = Pcg64::seed_from_u64(12);
        let (rows, n) = (1001, 11);
        let obs: Vec<f64> = (0..rows * n).map(|_| 3.0 * rng.random::<f64>() - 1.0).collect();
        let mut hopper = BatchGaussian::mlp(n, 3, [64, 64], &[0.0; 3], &mut rng).unwrap();
        hopper.normalizer_mut().merge_batch(&obs[..50 * n]);
        let mut policies = random_policies(n, &obs, &mut rng);
        policies.push(hopper);
        for pi in policies {
            let mut whole = BatchForward::new();
            whole.run(&pi, &obs).unwrap();
            let (mut phi, mut z, mut a1) = (vec![], vec![], vec![]);
            let mut block = BatchForward::new();
            for o in obs.chunks(143 * n) {
                block.run(&pi, o).unwrap();
                phi.extend_from_slice(block.features());
                z.extend_from_slice(block.normalized());
                a1.extend_from_slice(block.first_layer());
            }
            let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(whole.features()), bits(&phi));
            assert_eq!(bits(whole.normalized()), bits(&z));
            assert_eq!(bits(whole.first_layer()), bits(&a1));
        }
    }
}
