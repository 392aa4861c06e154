//! The Gaussian's analytic Fisher matrix at one observation, as a matrix-free product.
//!
//! For `π(a | o) = N(μ_θ(o), diag σ²)` the expectation over actions of `ψψᵀ` is
//! `F(o) = J(o)ᵀ Σ⁻¹ J(o)` on the mean's parameters (`J = ∂μ/∂θ`, `m × d`) and `2I` on the
//! `log σ` block, with no cross terms: TRPO's Hessian of the KL divergence, the Gauss–Newton
//! matrix of the mean. For the linear and RFF maps `J` is the feature row (so the batch's
//! average is the block-diagonal `ΦᵀΦ/(Nσᵢ²)`); for the MLP `Jv` is a forward-mode pass
//! ([`MlpFeatures::tangent`](super::MlpFeatures::tangent)) and `Jᵀu` the backward pass.

use super::{BatchGaussian, FeatureMap, Workspace};

impl BatchGaussian {
    /// Adds `F(o) v` to `out` (both of length `d`): `Jᵀ Σ⁻¹ J v` over the mean's parameters
    /// and `2 v` over the `log σ` block, at the raw observation `obs` and the current θ.
    /// Allocation-free with a [`workspace`](Self::workspace) of this policy.
    pub fn fisher_vector_at(&self, obs: &[f64], v: &[f64], ws: &mut Workspace, out: &mut [f64]) {
        let (m, f) = (self.action_dim(), self.feature_dim());
        let head = m * f;
        debug_assert_eq!(v.len(), self.num_params());
        debug_assert_eq!(out.len(), self.num_params());
        self.forward(obs, ws);
        let mlp = match self.feature_map() {
            FeatureMap::Mlp(h) => {
                h.tangent(self.body(), &v[head + m..], &ws.z, &ws.a1, &ws.phi, &mut ws.da1, &mut ws.da2);
                Some(h)
            }
            _ => None,
        };
        let theta = self.params();
        // u = Σ⁻¹ J v, one entry per action; the head's share of Jᵀu added at once
        let g = &mut ws.g[..f - 1];
        g.iter_mut().for_each(|x| *x = 0.0);
        for i in 0..m {
            let (vi, wi) = (&v[i * f..(i + 1) * f], &theta[i * f..(i + 1) * f]);
            let mut dmu: f64 = vi.iter().zip(&ws.phi).map(|(a, b)| a * b).sum();
            if mlp.is_some() {
                dmu += wi[..f - 1].iter().zip(&ws.da2).map(|(a, b)| a * b).sum::<f64>();
            }
            let u = dmu / (self.sigma(i) * self.sigma(i));
            for (o, p) in out[i * f..(i + 1) * f].iter_mut().zip(&ws.phi) {
                *o += u * p;
            }
            for (gk, w) in g.iter_mut().zip(&wi[..f - 1]) {
                *gk += u * w;
            }
        }
        for i in 0..m {
            out[head + i] += 2.0 * v[head + i];
        }
        if let Some(h) = mlp {
            h.backward(self.body(), &ws.z, &ws.a1, &ws.phi, &mut ws.g, &mut ws.body_grad);
            for (o, b) in out[head + m..].iter_mut().zip(&ws.body_grad) {
                *o += b;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    fn policies() -> Vec<BatchGaussian> {
        let mut rng = Pcg64::seed_from_u64(5);
        let lin = BatchGaussian::linear(3, 2, &[-0.3, 0.2]).unwrap();
        let rff = BatchGaussian::fourier(3, 2, 7, &[0.1, -0.5], &mut rng).unwrap();
        let mlp = BatchGaussian::mlp(3, 2, [6, 5], &[0.1, -0.5], &mut rng).unwrap();
        let mut out = vec![];
        for mut pi in [lin, rff, mlp] {
            pi.normalizer_mut().merge_batch(&[0.0, 1.0, 2.0, 1.0, 3.0, -2.0, 0.5, 0.0, 0.0]);
            let theta: Vec<f64> =
                (0..pi.num_params())
                    .map(|k| {
                        if pi.log_std_range().contains(&k) {
                            pi.params()[k]
                        } else {
                            rng.random::<f64>() - 0.5
                        }
                    })
                    .collect();
            pi.set_params(&theta).unwrap();
            out.push(pi);
        }
        out
    }

    /// `F(o)` from its definition by another route: `J` by central differences of the mean
    /// in every parameter, then `Jᵀ Σ⁻¹ J` and `2I` on `log σ`, applied to random vectors.
    #[test]
    fn the_fisher_vector_product_is_j_transpose_sigma_inverse_j_from_finite_differences() {
        let mut rng = Pcg64::seed_from_u64(9);
        for pi in policies() {
            let (d, m) = (pi.num_params(), pi.action_dim());
            let mut ws = pi.workspace();
            let obs = [0.7, -1.2, 2.5];
            let mut jac = vec![0.0; m * d];
            let h = 1e-6;
            for k in 0..d {
                if pi.log_std_range().contains(&k) {
                    continue;
                }
                let (mut up, mut dn) = (pi.clone(), pi.clone());
                let mut t = pi.params().to_vec();
                t[k] += h;
                up.set_params(&t).unwrap();
                t[k] -= 2.0 * h;
                dn.set_params(&t).unwrap();
                let (mut mu_up, mut mu_dn) = (vec![0.0; m], vec![0.0; m]);
                up.mean(&obs, &mut up.workspace(), &mut mu_up);
                dn.mean(&obs, &mut dn.workspace(), &mut mu_dn);
                for i in 0..m {
                    jac[i * d + k] = (mu_up[i] - mu_dn[i]) / (2.0 * h);
                }
            }
            for _ in 0..3 {
                let v: Vec<f64> = (0..d).map(|_| rng.random::<f64>() - 0.5).collect();
                let mut want = vec![0.0; d];
                for i in 0..m {
                    let jv: f64 = (0..d).map(|k| jac[i * d + k] * v[k]).sum();
                    let u = jv / (pi.sigma(i) * pi.sigma(i));
                    for k in 0..d {
                        want[k] += jac[i * d + k] * u;
                    }
                }
                for k in pi.log_std_range() {
                    want[k] = 2.0 * v[k];
                }
                let mut got = vec![0.0; d];
                pi.fisher_vector_at(&obs, &v, &mut ws, &mut got);
                let scale = want.iter().map(|x| x.abs()).fold(0.0, f64::max);
                for k in 0..d {
                    assert!(
                        (got[k] - want[k]).abs() < 1e-6 * scale.max(1.0),
                        "{}: entry {k}: {} vs {}",
                        pi.feature_map().name(),
                        got[k],
                        want[k]
                    );
                }
            }
        }
    }

    /// The analytic Fisher is the expectation over actions of `ψψᵀ`: a Monte-Carlo average
    /// of `ψ(ψᵀv)` over 200 000 actions at one observation agrees within 5 standard errors.
    #[test]
    fn the_fisher_vector_product_is_the_expected_outer_product_of_the_scores() {
        let mut rng = Pcg64::seed_from_u64(10);
        let pi = policies().pop().unwrap();
        let d = pi.num_params();
        let mut ws = pi.workspace();
        let obs = [0.3, 0.4, -0.8];
        let v: Vec<f64> = (0..d).map(|_| rng.random::<f64>() - 0.5).collect();
        let mut exact = vec![0.0; d];
        pi.fisher_vector_at(&obs, &v, &mut ws, &mut exact);
        let (n, mut sum, mut sq) = (200_000, vec![0.0; d], vec![0.0; d]);
        let (mut phi, mut a, mut psi) = (vec![0.0; pi.feature_dim()], vec![0.0; 2], vec![0.0; d]);
        pi.features(&obs, &mut phi);
        for _ in 0..n {
            pi.sample_from_features(&phi, &mut rng, &mut a);
            pi.score(&obs, &a, &mut ws, &mut psi);
            let c: f64 = psi.iter().zip(&v).map(|(p, x)| p * x).sum();
            for k in 0..d {
                let x = psi[k] * c;
                sum[k] += x;
                sq[k] += x * x;
            }
        }
        let mut worst: f64 = 0.0;
        for k in 0..d {
            let mean = sum[k] / n as f64;
            let se = ((sq[k] / n as f64 - mean * mean) / n as f64).sqrt();
            worst = worst.max((mean - exact[k]).abs() / se.max(1e-12));
        }
        assert!(worst < 5.0, "the Monte-Carlo Fisher is {worst} standard errors away");
    }
}
