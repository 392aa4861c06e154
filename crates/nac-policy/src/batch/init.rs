//! How the MLP's layers are drawn: LeCun's Gaussian scaling (the default) or scaled
//! semi-orthogonal matrices (Saxe et al. 2014, the initialization of Stable-Baselines3's
//! policies, whose hidden layers get gain `√2`).

use crate::PolicyError;
use crate::error::invalid;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// The initialization of the MLP's two layers (biases are 0 either way).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum MlpInit {
    /// `W ~ N(0, 1/fan_in)` entrywise: pre-activations of unit variance for inputs of unit
    /// variance.
    #[default]
    LeCun,
    /// Each layer `gain · Q` with `Q` semi-orthogonal (orthonormal columns if the layer has
    /// more outputs than inputs, orthonormal rows otherwise), from the Gram–Schmidt
    /// orthonormalization of a Gaussian matrix.
    Orthogonal {
        /// The scale of the orthonormal rows or columns (SB3's hidden layers: `√2`).
        gain: f64,
    },
}

impl MlpInit {
    /// `Ok` unless an `Orthogonal` gain is not finite and positive (an
    /// [`InvalidArgument`](PolicyError::InvalidArgument) named `init`).
    pub fn check(self) -> Result<(), PolicyError> {
        match self {
            Self::Orthogonal { gain } if !(gain.is_finite() && gain > 0.0) => {
                Err(invalid("init", format!("the orthogonal gain must be finite and > 0, got {gain}")))
            }
            _ => Ok(()),
        }
    }
}

/// Fills the row-major `rows × cols` matrix `w` with `gain · Q`, `Q` semi-orthogonal: the
/// `min(rows, cols)` vectors along the shorter side (columns of a tall matrix, rows of a wide
/// one) are orthonormal. Draws `rows · cols` standard normals from `rng` in `w`'s order, then
/// orthonormalizes them by modified Gram–Schmidt, twice over for orthogonality to rounding.
pub(crate) fn semi_orthogonal<R: Rng + ?Sized>(
    w: &mut [f64],
    rows: usize,
    cols: usize,
    gain: f64,
    rng: &mut R,
) {
    debug_assert_eq!(w.len(), rows * cols);
    for v in w.iter_mut() {
        *v = StandardNormal.sample(rng);
    }
    // the vectors along the shorter side: k vectors of length len, entry j of vector i at
    // w[at(i, j)]
    let tall = rows >= cols;
    let (k, len) = if tall { (cols, rows) } else { (rows, cols) };
    let at = |i: usize, j: usize| if tall { j * cols + i } else { i * cols + j };
    for i in 0..k {
        for _ in 0..2 {
            for p in 0..i {
                let dot: f64 = (0..len).map(|j| w[at(i, j)] * w[at(p, j)]).sum();
                for j in 0..len {
                    w[at(i, j)] -= dot * w[at(p, j)];
                }
            }
        }
        let norm = (0..len).map(|j| w[at(i, j)] * w[at(i, j)]).sum::<f64>().sqrt();
        for j in 0..len {
            w[at(i, j)] /= norm;
        }
    }
    for v in w.iter_mut() {
        *v *= gain;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// The Gram matrix along the shorter side, computed apart from the construction.
    fn gram(w: &[f64], rows: usize, cols: usize) -> Vec<f64> {
        let k = rows.min(cols);
        let mut g = vec![0.0; k * k];
        for a in 0..k {
            for b in 0..k {
                g[a * k + b] = if rows >= cols {
                    (0..rows).map(|r| w[r * cols + a] * w[r * cols + b]).sum()
                } else {
                    (0..cols).map(|c| w[a * cols + c] * w[b * cols + c]).sum()
                };
            }
        }
        g
    }

    /// Tall, wide and square layers: `QᵀQ = gain² I` (or `QQᵀ`) to 1e-12, and a seed gives
    /// the same bits. Skipping the normalization (a Gram of `‖·‖²` on the diagonal) or the
    /// projections is caught.
    #[test]
    fn layers_are_scaled_semi_orthogonal() {
        for (rows, cols) in [(64, 11), (3, 17), (64, 64), (1, 5), (5, 1)] {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
            let mut w = vec![0.0; rows * cols];
            semi_orthogonal(&mut w, rows, cols, 2f64.sqrt(), &mut rng);
            let k = rows.min(cols);
            let g = gram(&w, rows, cols);
            for a in 0..k {
                for b in 0..k {
                    let want = if a == b { 2.0 } else { 0.0 };
                    assert!(
                        (g[a * k + b] - want).abs() <= 1e-12,
                        "{rows}x{cols}: G[{a},{b}] = {}",
                        g[a * k + b]
                    );
                }
            }
            let mut again = vec![0.0; rows * cols];
            semi_orthogonal(&mut again, rows, cols, 2f64.sqrt(), &mut rand_pcg::Pcg64::seed_from_u64(3));
            assert_eq!(w, again);
        }
    }
}
