//! The natural gradient's linear algebra: the Fisher matrix of a batch (empirical or
//! analytic), its matrix-free product, a ridge Cholesky solve and conjugate gradients.
//!
//! With the scores `ψₜ` as the rows of `Ψ` (`N × d`), the empirical Fisher is
//! `F̂ = ΨᵀΨ/N` and `F̂v = Ψᵀ(Ψv)/N` (two matrix–vector products, `O(Nd)`). For the Gaussian
//! head with feature rows `φ̃ₜ` (rows of `Φ`, `N × F`) the analytic Fisher — the expectation
//! over actions of `ψψᵀ`, taken exactly — is block diagonal: `ΦᵀΦ/(Nσᵢ²)` for row `i` of
//! `W` and `2I` for the `log σ` block, so `Fv = [ΦᵀΦvᵢ/(Nσᵢ²) …, 2v_σ]`.

/// Which Fisher matrix defines the natural gradient.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FisherKind {
    /// `F̂ = ΨᵀΨ/N`: the compatible regression `w = (ΨᵀΨ)⁻¹ΨᵀÂ` itself (the paper's Eq. 7
    /// and Theorem 1, fitted on a batch).
    Empirical,
    /// The Gaussian's analytic Fisher averaged over the batch's states (the Hessian of the
    /// mean KL divergence, as TRPO uses): lower variance, the same expectation.
    Analytic,
}

/// A view of the batch the Fisher matrix is built from.
#[derive(Debug, Clone, Copy)]
pub struct FisherBatch<'a> {
    /// The kind.
    pub kind: FisherKind,
    /// Rows of the batch.
    pub rows: usize,
    /// `Ψ`, row-major `rows × d`.
    pub psi: &'a [f64],
    /// `Φ`, row-major `rows × F` (used by the analytic kind).
    pub phi: &'a [f64],
    /// `F`, the feature-row length.
    pub f: usize,
    /// `1/σᵢ²` per action.
    pub inv_var: &'a [f64],
}

impl FisherBatch<'_> {
    /// `d`, the number of parameters: the length of a row of `Ψ` (`m(F + 1)` for an empty
    /// batch — the analytic kind's parameter count, the linear and RFF heads').
    pub fn dim(&self) -> usize {
        self.psi.len().checked_div(self.rows).unwrap_or(self.inv_var.len() * (self.f + 1))
    }

    /// `out = F v` without forming `F`; `tmp` has length `rows`.
    pub fn apply(&self, v: &[f64], tmp: &mut [f64], out: &mut [f64]) {
        let d = self.dim();
        let n = self.rows as f64;
        match self.kind {
            FisherKind::Empirical => {
                // one pass over Ψ: each row's ψᵀv, then its share of Ψᵀ(Ψv)/N while the row is
                // in cache (Ψ is N × d, tens of MB for the MLP)
                out.iter_mut().for_each(|o| *o = 0.0);
                for (t, row) in tmp.iter_mut().zip(self.psi.chunks_exact(d)) {
                    *t = dot(row, v);
                    axpy(*t / n, row, out);
                }
            }
            FisherKind::Analytic => {
                let (f, m) = (self.f, self.inv_var.len());
                for i in 0..m {
                    let vi = &v[i * f..(i + 1) * f];
                    for (t, row) in tmp.iter_mut().zip(self.phi.chunks_exact(f)) {
                        *t = dot(row, vi);
                    }
                    let oi = &mut out[i * f..(i + 1) * f];
                    oi.iter_mut().for_each(|o| *o = 0.0);
                    let c = self.inv_var[i] / n;
                    for (t, row) in tmp.iter().zip(self.phi.chunks_exact(f)) {
                        axpy(*t * c, row, oi);
                    }
                }
                for i in 0..m {
                    out[m * f + i] = 2.0 * v[m * f + i];
                }
            }
        }
    }

    /// The explicit matrix `F` (row-major `d × d`) into `out`.
    pub fn matrix(&self, out: &mut [f64]) {
        let d = self.dim();
        out.iter_mut().for_each(|o| *o = 0.0);
        let n = self.rows as f64;
        match self.kind {
            FisherKind::Empirical => {
                for row in self.psi.chunks_exact(d) {
                    for a in 0..d {
                        let ra = row[a] / n;
                        if ra != 0.0 {
                            axpy(ra, &row[a..], &mut out[a * d + a..(a + 1) * d]);
                        }
                    }
                }
                symmetrize_upper(out, d);
            }
            FisherKind::Analytic => {
                let (f, m) = (self.f, self.inv_var.len());
                // G = ΦᵀΦ/N once, then the blocks G/σᵢ²
                let mut g = vec![0.0; f * f];
                for row in self.phi.chunks_exact(f) {
                    for a in 0..f {
                        let ra = row[a] / n;
                        axpy(ra, &row[a..], &mut g[a * f + a..(a + 1) * f]);
                    }
                }
                symmetrize_upper(&mut g, f);
                for i in 0..m {
                    for a in 0..f {
                        for b in 0..f {
                            out[(i * f + a) * d + i * f + b] = g[a * f + b] * self.inv_var[i];
                        }
                    }
                }
                for i in 0..m {
                    out[(m * f + i) * d + m * f + i] = 2.0;
                }
            }
        }
    }

    /// `tr F` (for the relative ridge).
    pub fn trace(&self) -> f64 {
        let n = self.rows as f64;
        match self.kind {
            FisherKind::Empirical => self.psi.iter().map(|p| p * p).sum::<f64>() / n,
            FisherKind::Analytic => {
                let g: f64 = self.phi.iter().map(|p| p * p).sum::<f64>() / n;
                g * self.inv_var.iter().sum::<f64>() + 2.0 * self.inv_var.len() as f64
            }
        }
    }
}

fn symmetrize_upper(a: &mut [f64], d: usize) {
    for r in 0..d {
        for c in 0..r {
            a[r * d + c] = a[c * d + r];
        }
    }
}

/// `Σ aᵢbᵢ`.
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `y += a x`.
#[inline]
pub fn axpy(a: f64, x: &[f64], y: &mut [f64]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += a * x;
    }
}

/// Solves `(A + ridge·I) x = b` for a symmetric `A` (row-major `d × d`, overwritten by its
/// Cholesky factor) in place of `b`. Returns `false` (and leaves `b` unspecified) when
/// `A + ridge·I` is not numerically positive definite.
pub fn cholesky_solve(a: &mut [f64], d: usize, ridge: f64, b: &mut [f64]) -> bool {
    for i in 0..d {
        a[i * d + i] += ridge;
    }
    for j in 0..d {
        let mut s = a[j * d + j];
        for k in 0..j {
            s -= a[j * d + k] * a[j * d + k];
        }
        if !(s > 0.0 && s.is_finite()) {
            return false;
        }
        let l = s.sqrt();
        a[j * d + j] = l;
        for i in j + 1..d {
            let mut s = a[i * d + j];
            for k in 0..j {
                s -= a[i * d + k] * a[j * d + k];
            }
            a[i * d + j] = s / l;
        }
    }
    for i in 0..d {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i * d + k] * b[k];
        }
        b[i] = s / a[i * d + i];
    }
    for i in (0..d).rev() {
        let mut s = b[i];
        for k in i + 1..d {
            s -= a[k * d + i] * b[k];
        }
        b[i] = s / a[i * d + i];
    }
    b.iter().all(|v| v.is_finite())
}

/// What conjugate gradients did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CgReport {
    /// Iterations made.
    pub iterations: usize,
    /// `‖b − (A + ridge·I)x‖ / ‖b‖` at the end.
    pub relative_residual: f64,
}

/// Scratch vectors of conjugate gradients (allocated once, reused every batch).
#[derive(Debug, Clone, Default)]
pub struct CgScratch {
    r: Vec<f64>,
    p: Vec<f64>,
    ap: Vec<f64>,
    tmp: Vec<f64>,
}

/// Conjugate gradients on `(A + ridge·I) x = b` with `A v` given by `apply(v, tmp, out)`,
/// started from `x` as given, at most `max_iter` iterations or until the residual falls
/// below `tol · ‖b‖`.
pub fn conjugate_gradient(
    mut apply: impl FnMut(&[f64], &mut [f64], &mut [f64]),
    tmp_len: usize,
    ridge: f64,
    b: &[f64],
    x: &mut [f64],
    max_iter: usize,
    tol: f64,
    s: &mut CgScratch,
) -> CgReport {
    let d = b.len();
    s.r.resize(d, 0.0);
    s.p.resize(d, 0.0);
    s.ap.resize(d, 0.0);
    s.tmp.resize(tmp_len, 0.0);
    let bn = dot(b, b).sqrt();
    if bn == 0.0 {
        x.iter_mut().for_each(|v| *v = 0.0);
        return CgReport { iterations: 0, relative_residual: 0.0 };
    }
    apply(x, &mut s.tmp, &mut s.ap);
    for i in 0..d {
        s.r[i] = b[i] - s.ap[i] - ridge * x[i];
        s.p[i] = s.r[i];
    }
    let mut rr = dot(&s.r, &s.r);
    let mut it = 0;
    while it < max_iter && rr.sqrt() > tol * bn {
        apply(&s.p, &mut s.tmp, &mut s.ap);
        axpy(ridge, &s.p, &mut s.ap);
        let pap = dot(&s.p, &s.ap);
        if !(pap > 0.0 && pap.is_finite()) {
            break;
        }
        let alpha = rr / pap;
        axpy(alpha, &s.p, x);
        axpy(-alpha, &s.ap, &mut s.r);
        let rr_new = dot(&s.r, &s.r);
        let beta = rr_new / rr;
        for i in 0..d {
            s.p[i] = s.r[i] + beta * s.p[i];
        }
        rr = rr_new;
        it += 1;
    }
    CgReport { iterations: it, relative_residual: rr.sqrt() / bn }
}
