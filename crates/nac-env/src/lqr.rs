//! The general discounted linear-quadratic regulator `x' = Ax + Bu + w`.
//!
//! Conventions (one set, see `docs/environments-lqr.md`): reward `r = −(xᵀQx + uᵀRu)` (no
//! factor ½), `w ~ N(0, W)`, start `x₀ ~ N(μ0, S0)`. The exact oracle for linear-Gaussian
//! policies lives in `lqr_oracle.rs` ([`Lqr::evaluate`]).

use crate::environment::{Environment, Step};
use crate::error::EnvError;
use nac_linalg::{Matrix, is_positive_definite};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// Relative tolerance for symmetry and for the smallest eigenvalue of a PSD matrix.
const PSD_TOLERANCE: f64 = 1e-10;

/// Parameters of an [`Lqr`]: `x' = Ax + Bu + w`, `w ~ N(0, W)`, `x₀ ~ N(μ0, S0)`, reward
/// `−(xᵀQx + uᵀRu)`, discount `γ`.
///
/// Shapes: `A: n×n`, `B: n×m`, `Q: n×n`, `R: m×m`, `W: n×n`, `μ0: n`, `S0: n×n`. `None`
/// means zero (`W = 0`: deterministic transitions; `μ0 = 0`; `S0 = 0`: a fixed start).
#[derive(Debug, Clone, PartialEq)]
pub struct LqrParams {
    /// State transition matrix `A` (`n×n`).
    pub a: Matrix,
    /// Input matrix `B` (`n×m`).
    pub b: Matrix,
    /// State cost `Q ⪰ 0`, symmetric (`n×n`).
    pub q: Matrix,
    /// Action cost `R ≻ 0`, symmetric (`m×m`).
    pub r: Matrix,
    /// Discount `γ ∈ [0, 1)`.
    pub gamma: f64,
    /// Transition-noise covariance `W ⪰ 0` (`n×n`); `None` is zero.
    pub w: Option<Matrix>,
    /// Start-state mean `μ0` (length `n`); `None` is zero.
    pub mu0: Option<Vec<f64>>,
    /// Start-state covariance `S0 ⪰ 0` (`n×n`); `None` is zero (a fixed start `μ0`).
    pub s0: Option<Matrix>,
}

impl LqrParams {
    /// Deterministic transitions from the fixed start `x₀ = 0` (set `w`, `mu0`, `s0` to
    /// change that).
    pub fn new(a: Matrix, b: Matrix, q: Matrix, r: Matrix, gamma: f64) -> Self {
        Self { a, b, q, r, gamma, w: None, mu0: None, s0: None }
    }
}

/// A validated discounted LQR environment `x' = Ax + Bu + w` with reward `−(xᵀQx + uᵀRu)`.
///
/// It never terminates and never truncates. Stepping and resetting are allocation-free: the
/// noise and start covariances are factored once at construction (`W = L_W L_Wᵀ`,
/// `S0 = L_S L_Sᵀ`, by a symmetric eigendecomposition, so singular PSD covariances are
/// allowed) and their factors keep only the columns of non-zero eigenvalues.
///
/// ```
/// use nac_env::{Environment, Lqr, LqrParams};
/// use nac_linalg::Matrix;
/// use rand_pcg::Pcg64;
/// let one = |v: f64| Matrix::from_diag(&[v]);
/// let lqr = Lqr::new(LqrParams::new(one(1.0), one(1.0), one(1.0), one(0.1), 0.95)).unwrap();
/// let mut rng = Pcg64::new(1, 2);
/// let mut x1 = [0.0];
/// let step = lqr.step(&[0.3], &[-0.1], &mut rng, &mut x1);
/// assert!((x1[0] - 0.2).abs() < 1e-15);
/// assert!((step.reward + (0.09 + 0.1 * 0.01)).abs() < 1e-15);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Lqr {
    a: Matrix,
    b: Matrix,
    q: Matrix,
    r: Matrix,
    gamma: f64,
    w: Matrix,
    mu0: Vec<f64>,
    s0: Matrix,
    /// `n × r_W` factor of `W` (`None` when `W = 0`).
    w_factor: Option<Matrix>,
    /// `n × r_S` factor of `S0` (`None` when `S0 = 0`).
    s0_factor: Option<Matrix>,
    /// `Aᵀ`, `Qᵀ` then `Rᵀ`, row-major (the columns of `A`, `Q` and `R`, contiguous), so the
    /// unrolled step accumulates every row of `Ax`, `Qx` and `Ru` at once, lane by lane, in
    /// the order of the row-by-row sums.
    transposed: Box<[f64]>,
}

fn check_shape(m: &Matrix, what: &'static str, rows: usize, cols: usize) -> Result<(), EnvError> {
    if m.rows() == rows && m.cols() == cols {
        Ok(())
    } else {
        Err(EnvError::DimensionMismatch {
            what,
            expected: format!("{rows}x{cols}"),
            found: format!("{}x{}", m.rows(), m.cols()),
        })
    }
}

fn check_finite(m: &Matrix, what: &'static str) -> Result<(), EnvError> {
    if m.is_finite() { Ok(()) } else { Err(EnvError::NonFinite { what }) }
}

fn check_symmetric(m: &Matrix, name: &'static str) -> Result<(), EnvError> {
    let n = m.rows();
    let scale = m.max_abs().max(f64::MIN_POSITIVE);
    for i in 0..n {
        for j in 0..i {
            if (m.get(i, j) - m.get(j, i)).abs() > PSD_TOLERANCE * scale {
                return Err(EnvError::InvalidParameter {
                    name,
                    reason: format!("must be symmetric (entries ({i},{j}) and ({j},{i}) differ)"),
                });
            }
        }
    }
    Ok(())
}

/// Eigen-decomposition of a symmetric matrix by cyclic Jacobi rotations: returns the
/// eigenvalues and the matrix whose columns are the eigenvectors. Robust and accurate for
/// the small matrices of this crate; used once per constructor, never per step.
pub(crate) fn symmetric_eigen(s: &Matrix) -> (Vec<f64>, Matrix) {
    let n = s.rows();
    // work on S/‖S‖_max so that squares neither overflow nor underflow
    let scale = s.max_abs();
    if scale == 0.0 || !scale.is_finite() {
        return ((0..n).map(|i| s.get(i, i)).collect(), Matrix::identity(n));
    }
    let mut a = s.scaled(1.0 / scale);
    let mut v = Matrix::identity(n);
    let total: f64 = a.as_slice().iter().map(|x| x * x).sum();
    for _sweep in 0..100 {
        let mut off = 0.0;
        for p in 0..n {
            for q in p + 1..n {
                off += a.get(p, q) * a.get(p, q);
            }
        }
        if off == 0.0 || off <= 1e-32 * total {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = a.get(p, q);
                if apq == 0.0 {
                    continue;
                }
                let theta = (a.get(q, q) - a.get(p, p)) / (2.0 * apq);
                let t = if theta.abs() > 1e150 {
                    0.5 / theta
                } else {
                    theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
                };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let sn = t * c;
                for k in 0..n {
                    let (akp, akq) = (a.get(k, p), a.get(k, q));
                    a.set(k, p, c * akp - sn * akq);
                    a.set(k, q, sn * akp + c * akq);
                }
                for k in 0..n {
                    let (apk, aqk) = (a.get(p, k), a.get(q, k));
                    a.set(p, k, c * apk - sn * aqk);
                    a.set(q, k, sn * apk + c * aqk);
                }
                for k in 0..n {
                    let (vkp, vkq) = (v.get(k, p), v.get(k, q));
                    v.set(k, p, c * vkp - sn * vkq);
                    v.set(k, q, sn * vkp + c * vkq);
                }
            }
        }
    }
    ((0..n).map(|i| scale * a.get(i, i)).collect(), v)
}

/// Validates a symmetric PSD covariance and returns a factor `L` (`n × r`, `LLᵀ = S`) over
/// its non-zero eigenvalues, or `None` when `S = 0`.
fn psd_factor(s: &Matrix, name: &'static str) -> Result<Option<Matrix>, EnvError> {
    check_symmetric(s, name)?;
    let n = s.rows();
    let (lambda, v) = symmetric_eigen(s);
    let scale = lambda.iter().fold(0.0f64, |m, l| m.max(l.abs()));
    if scale == 0.0 {
        return Ok(None);
    }
    let min = lambda.iter().copied().fold(f64::INFINITY, f64::min);
    if min < -PSD_TOLERANCE * scale {
        return Err(EnvError::InvalidParameter {
            name,
            reason: format!("must be positive semidefinite (smallest eigenvalue {min:e})"),
        });
    }
    let keep: Vec<usize> = (0..n).filter(|&i| lambda[i] > PSD_TOLERANCE * scale).collect();
    let mut l = Matrix::zeros(n, keep.len());
    for (col, &i) in keep.iter().enumerate() {
        let sq = lambda[i].sqrt();
        for row in 0..n {
            l.set(row, col, v.get(row, i) * sq);
        }
    }
    Ok(Some(l))
}

/// `out += L z`, `z ~ N(0, I)`, drawing one normal per column of `L`.
#[inline]
fn add_gaussian<R: Rng + ?Sized>(l: &Matrix, rng: &mut R, out: &mut [f64]) {
    // flat slices, not `Matrix::get`: this runs once per step (the same sums, in the same order)
    let cols = l.cols();
    let data = l.as_slice();
    for j in 0..cols {
        let z: f64 = StandardNormal.sample(rng);
        for (o, row) in out.iter_mut().zip(data.chunks_exact(cols)) {
            *o += row[j] * z;
        }
    }
}

/// `vᵀ M v` for a square `M`, allocation-free.
#[inline]
pub(crate) fn quad_form(m: &Matrix, v: &[f64]) -> f64 {
    let n = v.len();
    let data = &m.as_slice()[..n * n];
    let mut s = 0.0;
    for (&vi, row) in v.iter().zip(data.chunks_exact(n)) {
        let mut t = 0.0;
        for (&mij, &vj) in row.iter().zip(v) {
            t += mij * vj;
        }
        s += vi * t;
    }
    s
}

impl Lqr {
    /// Validates the parameters and factors the covariances.
    ///
    /// Errors: [`EnvError::DimensionMismatch`] for shapes (including an empty `A` or `B`),
    /// [`EnvError::NonFinite`] for NaN/±inf entries, [`EnvError::InvalidParameter`] for
    /// `γ ∉ [0, 1)`, `R` not symmetric positive definite, `Q`, `W` or `S0` not symmetric
    /// positive semidefinite.
    pub fn new(params: LqrParams) -> Result<Self, EnvError> {
        let LqrParams { a, b, q, r, gamma, w, mu0, s0 } = params;
        let n = a.rows();
        let m = b.cols();
        if n == 0 {
            return Err(EnvError::DimensionMismatch {
                what: "A",
                expected: "a non-empty square matrix".into(),
                found: format!("{}x{}", a.rows(), a.cols()),
            });
        }
        check_shape(&a, "A", n, n)?;
        if m == 0 {
            return Err(EnvError::DimensionMismatch {
                what: "B",
                expected: format!("{n}xm with m >= 1"),
                found: format!("{}x{}", b.rows(), b.cols()),
            });
        }
        check_shape(&b, "B", n, m)?;
        check_shape(&q, "Q", n, n)?;
        check_shape(&r, "R", m, m)?;
        let w = w.unwrap_or_else(|| Matrix::zeros(n, n));
        let s0 = s0.unwrap_or_else(|| Matrix::zeros(n, n));
        let mu0 = mu0.unwrap_or_else(|| vec![0.0; n]);
        check_shape(&w, "W", n, n)?;
        check_shape(&s0, "S0", n, n)?;
        if mu0.len() != n {
            return Err(EnvError::DimensionMismatch {
                what: "mu0",
                expected: format!("length {n}"),
                found: format!("length {}", mu0.len()),
            });
        }
        for (mat, what) in [(&a, "A"), (&b, "B"), (&q, "Q"), (&r, "R"), (&w, "W"), (&s0, "S0")] {
            check_finite(mat, what)?;
        }
        if mu0.iter().any(|v| !v.is_finite()) {
            return Err(EnvError::NonFinite { what: "mu0" });
        }
        if !gamma.is_finite() {
            return Err(EnvError::NonFinite { what: "gamma" });
        }
        if !(0.0..1.0).contains(&gamma) {
            return Err(EnvError::InvalidParameter {
                name: "gamma",
                reason: format!("discount must lie in [0, 1), got {gamma:?}"),
            });
        }
        check_symmetric(&r, "R")?;
        if !is_positive_definite(&r) {
            return Err(EnvError::InvalidParameter { name: "R", reason: "must be positive definite".into() });
        }
        psd_factor(&q, "Q")?;
        let w_factor = psd_factor(&w, "W")?;
        let s0_factor = psd_factor(&s0, "S0")?;
        let transposed = [a.transpose().as_slice(), q.transpose().as_slice(), r.transpose().as_slice()]
            .concat()
            .into_boxed_slice();
        Ok(Self { a, b, q, r, gamma, w, mu0, s0, w_factor, s0_factor, transposed })
    }

    /// State dimension `n`.
    pub fn n(&self) -> usize {
        self.a.rows()
    }

    /// Action dimension `m`.
    pub fn m(&self) -> usize {
        self.b.cols()
    }

    /// The transition matrix `A`.
    pub fn a(&self) -> &Matrix {
        &self.a
    }

    /// The input matrix `B`.
    pub fn b(&self) -> &Matrix {
        &self.b
    }

    /// The state cost `Q`.
    pub fn q(&self) -> &Matrix {
        &self.q
    }

    /// The action cost `R`.
    pub fn r(&self) -> &Matrix {
        &self.r
    }

    /// The discount `γ`.
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// The transition-noise covariance `W` (zero when none was given).
    pub fn w(&self) -> &Matrix {
        &self.w
    }

    /// The start-state mean `μ0`.
    pub fn mu0(&self) -> &[f64] {
        &self.mu0
    }

    /// The start-state covariance `S0` (zero for a fixed start).
    pub fn s0(&self) -> &Matrix {
        &self.s0
    }

    /// The start-state second moment `E[x₀x₀ᵀ] = S0 + μ0μ0ᵀ`.
    pub fn start_second_moment(&self) -> Matrix {
        let n = self.n();
        let mut s = self.s0.clone();
        for i in 0..n {
            for j in 0..n {
                s[(i, j)] += self.mu0[i] * self.mu0[j];
            }
        }
        s
    }

    /// The closed-loop matrix `A + BK` of the linear policy `u = Kx` (`K: m×n`).
    pub fn closed_loop(&self, k: &Matrix) -> Result<Matrix, EnvError> {
        check_shape(k, "K", self.m(), self.n())?;
        Ok(self.a.add(&self.b.matmul(k)?)?)
    }

    /// `√γ ρ(A + BK)`: the policy with gain `K` is discounted-stable iff this is `< 1`.
    pub fn scaled_radius(&self, k: &Matrix) -> Result<f64, EnvError> {
        check_finite(k, "K")?;
        let f = self.closed_loop(k)?;
        Ok(self.gamma.sqrt() * nac_linalg::spectral_radius(&f)?)
    }

    /// The noiseless part of a transition: `x_next = Ax + Bu` (allocation-free).
    ///
    /// # Panics
    ///
    /// Unless `x.len() == n`, `u.len() == m` and `x_next.len() == n` (checked in every build
    /// profile: a wrong length would otherwise read a wrong part of `A` or `B`).
    #[inline]
    pub fn mean_next(&self, x: &[f64], u: &[f64], x_next: &mut [f64]) {
        let (n, m) = (self.n(), self.m());
        assert!(
            x.len() == n && u.len() == m && x_next.len() == n,
            "Lqr::mean_next: expected x, u, x_next of lengths {n}, {m}, {n}, got {}, {}, {}",
            x.len(),
            u.len(),
            x_next.len()
        );
        // flat row slices instead of `Matrix::row` per entry (same sums, same order)
        let rows = self.a.as_slice().chunks_exact(n).zip(self.b.as_slice().chunks_exact(m));
        for (xn, (arow, brow)) in x_next[..n].iter_mut().zip(rows) {
            let mut s = 0.0;
            for (&aij, &xj) in arow.iter().zip(&x[..n]) {
                s += aij * xj;
            }
            for (&bij, &uj) in brow.iter().zip(&u[..m]) {
                s += bij * uj;
            }
            *xn = s;
        }
    }

    /// The reward `r(x, u) = −(xᵀQx + uᵀRu)` (allocation-free).
    ///
    /// # Panics
    ///
    /// Unless `x.len() == n` and `u.len() == m` (checked in every build profile: a shorter
    /// `x` would otherwise silently use the leading block of `Q` as a wrong quadratic form).
    #[inline]
    pub fn reward(&self, x: &[f64], u: &[f64]) -> f64 {
        let (n, m) = (self.n(), self.m());
        assert!(
            x.len() == n && u.len() == m,
            "Lqr::reward: expected x and u of lengths {n} and {m}, got {} and {}",
            x.len(),
            u.len()
        );
        -(quad_form(&self.q, x) + quad_form(&self.r, u))
    }
}

impl Environment for Lqr {
    fn state_dim(&self) -> usize {
        self.n()
    }

    fn action_dim(&self) -> usize {
        self.m()
    }

    fn discount(&self) -> f64 {
        self.gamma
    }

    /// `x₀ = μ0 + L_S z`, `z ~ N(0, I)` (draws `rank(S0)` normals; none for a fixed start).
    fn reset<R: Rng + ?Sized>(&self, rng: &mut R, x: &mut [f64]) {
        debug_assert_eq!(x.len(), self.n());
        x.copy_from_slice(&self.mu0);
        if let Some(l) = &self.s0_factor {
            add_gaussian(l, rng, x);
        }
    }

    /// `x' = Ax + Bu + L_W z` (draws `rank(W)` normals; none when `W = 0`), reward
    /// `−(xᵀQx + uᵀRu)`; never terminated, never truncated.
    fn step<R: Rng + ?Sized>(&self, x: &[f64], u: &[f64], rng: &mut R, x_next: &mut [f64]) -> Step {
        // the common small shapes get fully unrolled code (the same sums in the same order,
        // so bit-identical to the general path)
        match (self.n(), self.m()) {
            (1, 1) => self.step_fixed::<1, 1, R>(x, u, rng, x_next),
            (2, 1) => self.step_fixed::<2, 1, R>(x, u, rng, x_next),
            (2, 2) => self.step_fixed::<2, 2, R>(x, u, rng, x_next),
            (4, 1) => self.step_fixed::<4, 1, R>(x, u, rng, x_next),
            _ => {
                self.mean_next(x, u, x_next);
                if let Some(l) = &self.w_factor {
                    add_gaussian(l, rng, x_next);
                }
                Step { reward: self.reward(x, u), terminated: false, truncated: false }
            }
        }
    }
    fn gain_radius(&self, gain: &[f64]) -> Option<f64> {
        let k = Matrix::from_row_major(self.m(), self.n(), gain.to_vec()).ok()?;
        self.scaled_radius(&k).ok().filter(|r| !r.is_nan())
    }

    /// `sqrt((tr S0 + |μ0|²) / n)`, `None` for a start fixed at the origin.
    fn state_scale(&self) -> Option<f64> {
        let n = self.n();
        let second_moment: f64 =
            (0..n).map(|i| self.s0[(i, i)]).sum::<f64>() + self.mu0.iter().map(|m| m * m).sum::<f64>();
        let scale = (second_moment / n as f64).sqrt();
        (scale.is_finite() && scale > 0.0).then_some(scale)
    }
}

impl Lqr {
    /// [`Environment::step`] for `n = N`, `m = M` known at compile time.
    #[inline(always)]
    fn step_fixed<const N: usize, const M: usize, R: Rng + ?Sized>(
        &self,
        x: &[f64],
        u: &[f64],
        rng: &mut R,
        x_next: &mut [f64],
    ) -> Step {
        let x: &[f64; N] = x.try_into().expect("state buffer of length n");
        let u: &[f64; M] = u.try_into().expect("action buffer of length m");
        let x_next: &mut [f64; N] = x_next.try_into().expect("next-state buffer of length n");
        // `x'_i = Σ_j a_ij x_j + Σ_j b_ij u_j` from 0.0, left to right, for all `i` at once
        // (column by column of `A`: each lane gets the additions of its row's sum in order)
        let (a_t, rest) = self.transposed.split_at(N * N);
        let (q_t, r_t) = rest.split_at(N * N);
        let b = &self.b.as_slice()[..N * M];
        let mut s = [0.0; N];
        for j in 0..N {
            for i in 0..N {
                s[i] += a_t[j * N + i] * x[j];
            }
        }
        for i in 0..N {
            for j in 0..M {
                s[i] += b[i * M + j] * u[j];
            }
        }
        *x_next = s;
        if let Some(l) = &self.w_factor {
            let cols = l.cols();
            let data = &l.as_slice()[..N * cols];
            for j in 0..cols {
                let z: f64 = StandardNormal.sample(rng);
                for i in 0..N {
                    x_next[i] += data[i * cols + j] * z;
                }
            }
        }
        let reward = -(quad_form_columns::<N>(q_t, x) + quad_form_columns::<M>(r_t, u));
        Step { reward, terminated: false, truncated: false }
    }
}

/// [`quad_form`] for a compile-time size from `Mᵀ` (row-major `m_t`): the inner sums
/// `t_i = Σ_j m_ij v_j` for all `i` at once, column by column, then `Σ_i v_i t_i`; the same
/// sums in the same order as [`quad_form`].
#[inline(always)]
fn quad_form_columns<const N: usize>(m_t: &[f64], v: &[f64; N]) -> f64 {
    let m_t = &m_t[..N * N];
    let mut t = [0.0; N];
    for j in 0..N {
        for i in 0..N {
            t[i] += m_t[j * N + i] * v[j];
        }
    }
    let mut s = 0.0;
    for i in 0..N {
        s += v[i] * t[i];
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_pcg::Pcg64;

    fn m(rows: &[&[f64]]) -> Matrix {
        Matrix::from_rows(&rows.iter().map(|r| r.to_vec()).collect::<Vec<_>>()).unwrap()
    }

    /// The unrolled step of every small shape gives the bits of the general path
    /// (`mean_next`, the noise draws of `add_gaussian` from the same stream, `reward`), with a
    /// non-symmetric `A` and `Q`, `R` symmetric only to the validation tolerance (so a step
    /// that read `Q` for `Qᵀ`, `R` for `Rᵀ` or `A` for `Aᵀ` would show).
    #[test]
    fn the_unrolled_step_gives_the_general_bits() {
        use rand::{RngExt, SeedableRng};
        let mut rng = Pcg64::seed_from_u64(16);
        for (n, mi) in [(1usize, 1usize), (2, 1), (2, 2), (4, 1)] {
            for noisy in [false, true] {
                let mut draw = |r: usize, c: usize| {
                    let mut v = Matrix::zeros(r, c);
                    for i in 0..r {
                        for j in 0..c {
                            v[(i, j)] = rng.random_range(-1.0..1.0);
                        }
                    }
                    v
                };
                let (a, b, g) = (draw(n, n), draw(n, mi), draw(n, n));
                let mut q = g.transpose().matmul(&g).unwrap();
                for i in 0..n {
                    q[(i, i)] += 0.5;
                    for j in 0..i {
                        q[(i, j)] += 1e-13; // within the symmetry tolerance, not bitwise
                    }
                }
                let mut r = Matrix::identity(mi).scaled(0.3);
                if mi == 2 {
                    r[(0, 1)] = 0.05;
                    r[(1, 0)] = 0.05 + 1e-13; // symmetric to the tolerance only, like Q
                }
                let mut p = LqrParams::new(a, b, q, r, 0.95);
                if noisy {
                    p.w = Some(Matrix::identity(n).scaled(0.01));
                }
                let lqr = Lqr::new(p).unwrap();
                for _ in 0..50 {
                    let x: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
                    let u: Vec<f64> = (0..mi).map(|_| rng.random_range(-2.0..2.0)).collect();
                    let mut stream = Pcg64::seed_from_u64(rng.random());
                    let mut reference_stream = stream.clone();
                    let (mut fast, mut general) = (vec![0.0; n], vec![0.0; n]);
                    let st = lqr.step(&x, &u, &mut stream, &mut fast);
                    lqr.mean_next(&x, &u, &mut general);
                    if let Some(l) = &lqr.w_factor {
                        add_gaussian(l, &mut reference_stream, &mut general);
                    }
                    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&fast), bits(&general), "x' for n {n}, m {mi}, noise {noisy}");
                    assert_eq!(st.reward.to_bits(), lqr.reward(&x, &u).to_bits(), "reward for n {n}, m {mi}");
                }
            }
        }
    }

    fn base() -> LqrParams {
        LqrParams::new(
            m(&[&[1.0, 0.1], &[0.0, 1.0]]),
            m(&[&[0.0], &[0.1]]),
            Matrix::identity(2),
            m(&[&[0.1]]),
            0.9,
        )
    }

    #[test]
    fn jacobi_reconstructs_and_factors_singular_psd() {
        let s = m(&[&[4.0, 2.0, 0.0], &[2.0, 1.0, 0.0], &[0.0, 0.0, 0.5]]); // rank 2
        let (lam, v) = symmetric_eigen(&s);
        let mut rec = Matrix::zeros(3, 3);
        for i in 0..3 {
            for j in 0..3 {
                rec[(i, j)] = (0..3).map(|k| v.get(i, k) * lam[k] * v.get(j, k)).sum();
            }
        }
        assert!(rec.sub(&s).unwrap().max_abs() < 1e-13);
        let l = psd_factor(&s, "S").unwrap().unwrap();
        assert_eq!(l.cols(), 2);
        assert!(l.matmul(&l.transpose()).unwrap().sub(&s).unwrap().max_abs() < 1e-13);
        assert!(psd_factor(&Matrix::zeros(3, 3), "S").unwrap().is_none());
    }

    #[test]
    fn validation_errors_are_typed() {
        assert!(Lqr::new(base()).is_ok());
        let mut p = base();
        p.gamma = 1.0;
        assert!(matches!(Lqr::new(p), Err(EnvError::InvalidParameter { name: "gamma", .. })));
        let mut p = base();
        p.gamma = f64::NAN;
        assert!(matches!(Lqr::new(p), Err(EnvError::NonFinite { what: "gamma" })));
        let mut p = base();
        p.r = m(&[&[0.0]]);
        assert!(matches!(Lqr::new(p), Err(EnvError::InvalidParameter { name: "R", .. })));
        let mut p = base();
        p.r = m(&[&[-1.0]]);
        assert!(matches!(Lqr::new(p), Err(EnvError::InvalidParameter { name: "R", .. })));
        let mut p = base();
        p.q = m(&[&[1.0, 0.0], &[0.0, -1.0]]);
        assert!(matches!(Lqr::new(p), Err(EnvError::InvalidParameter { name: "Q", .. })));
        let mut p = base();
        p.q = m(&[&[1.0, 0.5], &[0.0, 1.0]]);
        assert!(matches!(Lqr::new(p), Err(EnvError::InvalidParameter { name: "Q", .. })));
        let mut p = base();
        p.w = Some(m(&[&[1.0, 2.0], &[2.0, 1.0]]));
        assert!(matches!(Lqr::new(p), Err(EnvError::InvalidParameter { name: "W", .. })));
        let mut p = base();
        p.s0 = Some(m(&[&[-1e-3, 0.0], &[0.0, 1.0]]));
        assert!(matches!(Lqr::new(p), Err(EnvError::InvalidParameter { name: "S0", .. })));
        let mut p = base();
        p.a = m(&[&[1.0, f64::NAN], &[0.0, 1.0]]);
        assert!(matches!(Lqr::new(p), Err(EnvError::NonFinite { what: "A" })));
        let mut p = base();
        p.mu0 = Some(vec![0.0, f64::INFINITY]);
        assert!(matches!(Lqr::new(p), Err(EnvError::NonFinite { what: "mu0" })));
        let mut p = base();
        p.b = Matrix::zeros(3, 1);
        assert!(matches!(Lqr::new(p), Err(EnvError::DimensionMismatch { what: "B", .. })));
        let mut p = base();
        p.r = Matrix::identity(2);
        assert!(matches!(Lqr::new(p), Err(EnvError::DimensionMismatch { what: "R", .. })));
        let mut p = base();
        p.mu0 = Some(vec![0.0]);
        assert!(matches!(Lqr::new(p), Err(EnvError::DimensionMismatch { what: "mu0", .. })));
        let mut p = base();
        p.a = Matrix::zeros(0, 0);
        assert!(matches!(Lqr::new(p), Err(EnvError::DimensionMismatch { what: "A", .. })));
        let mut p = base();
        p.a = Matrix::zeros(2, 3);
        assert!(matches!(Lqr::new(p), Err(EnvError::DimensionMismatch { what: "A", .. })));
    }

    #[test]
    fn step_and_reset_moments() {
        let mut p = base();
        p.w = Some(m(&[&[0.04, 0.01], &[0.01, 0.09]]));
        p.mu0 = Some(vec![1.0, -2.0]);
        p.s0 = Some(m(&[&[0.25, 0.0], &[0.0, 0.0]]));
        let lqr = Lqr::new(p).unwrap();
        let mut rng = Pcg64::new(7, 11);
        let n = 20_000;
        let (mut s1, mut s11, mut s22) = (0.0, 0.0, 0.0);
        let mut x = [0.0; 2];
        for _ in 0..n {
            lqr.reset(&mut rng, &mut x);
            assert_eq!(x[1], -2.0);
            s1 += x[0] - 1.0;
            s11 += (x[0] - 1.0).powi(2);
        }
        // mean 0 and variance 0.25 of the first coordinate, within 4 standard errors
        assert!((s1 / n as f64).abs() < 4.0 * 0.5 / (n as f64).sqrt());
        assert!((s11 / n as f64 - 0.25).abs() < 4.0 * 0.25 * 2f64.sqrt() / (n as f64).sqrt());
        let (mut c12, mut v2) = (0.0, 0.0);
        let xs = [0.5, -0.5];
        let mut mean = [0.0; 2];
        lqr.mean_next(&xs, &[0.3], &mut mean);
        let mut xn = [0.0; 2];
        for _ in 0..n {
            let st = lqr.step(&xs, &[0.3], &mut rng, &mut xn);
            assert!(!st.terminated && !st.truncated);
            assert!((st.reward + (0.5 + 0.1 * 0.09)).abs() < 1e-15);
            c12 += (xn[0] - mean[0]) * (xn[1] - mean[1]);
            v2 += (xn[1] - mean[1]).powi(2);
            s22 += 1.0;
        }
        // E[w1 w2] = 0.01 with sd sqrt(0.04*0.09 + 0.01²) per sample; var of w2 = 0.09.
        assert!((c12 / s22 - 0.01).abs() < 4.0 * (0.0036f64 + 1e-4).sqrt() / (n as f64).sqrt());
        assert!((v2 / s22 - 0.09).abs() < 4.0 * 0.09 * 2f64.sqrt() / (n as f64).sqrt());
        assert!((mean[0] - 0.45).abs() < 1e-15 && (mean[1] - (-0.5 + 0.03)).abs() < 1e-15);
    }

    fn two_by_one() -> Lqr {
        let a = Matrix::from_rows(&[vec![1.0, 0.1], vec![0.0, 1.0]]).unwrap();
        let b = Matrix::from_rows(&[vec![0.0], vec![0.1]]).unwrap();
        let q = Matrix::from_rows(&[vec![1.0, 0.5], vec![0.5, 2.0]]).unwrap();
        Lqr::new(LqrParams::new(a, b, q, Matrix::from_diag(&[0.1]), 0.9)).unwrap()
    }

    #[test]
    fn reward_and_mean_next_on_valid_lengths() {
        let lqr = two_by_one();
        // xᵀQx = 1 + 2·0.5·(1·2) + 2·4 = 11, uᵀRu = 0.1·9
        assert_eq!(lqr.reward(&[1.0, 2.0], &[3.0]), -(11.0 + 0.1 * 9.0));
        let mut y = [0.0; 2];
        lqr.mean_next(&[1.0, 2.0], &[3.0], &mut y);
        assert_eq!(y, [1.0 + 0.1 * 2.0, 2.0 + 0.1 * 3.0]);
    }

    #[test]
    #[should_panic(expected = "Lqr::reward: expected x and u of lengths 2 and 1, got 1 and 1")]
    fn reward_refuses_a_short_state() {
        // would silently be Q₀₀x₀² without the check
        let _ = two_by_one().reward(&[1.0], &[0.0]);
    }

    #[test]
    #[should_panic(expected = "Lqr::reward: expected x and u of lengths 2 and 1, got 3 and 1")]
    fn reward_refuses_a_long_state() {
        let _ = two_by_one().reward(&[1.0, 2.0, 3.0], &[0.0]);
    }

    #[test]
    #[should_panic(expected = "Lqr::reward: expected x and u of lengths 2 and 1, got 2 and 0")]
    fn reward_refuses_an_empty_action() {
        let _ = two_by_one().reward(&[1.0, 2.0], &[]);
    }

    #[test]
    #[should_panic(expected = "Lqr::mean_next: expected x, u, x_next of lengths 2, 1, 2, got 1, 1, 2")]
    fn mean_next_refuses_a_short_state() {
        two_by_one().mean_next(&[1.0], &[0.0], &mut [0.0; 2]);
    }

    #[test]
    #[should_panic(expected = "Lqr::mean_next: expected x, u, x_next of lengths 2, 1, 2, got 2, 2, 2")]
    fn mean_next_refuses_a_long_action() {
        two_by_one().mean_next(&[1.0, 2.0], &[0.0, 1.0], &mut [0.0; 2]);
    }

    #[test]
    #[should_panic(expected = "Lqr::mean_next: expected x, u, x_next of lengths 2, 1, 2, got 2, 1, 3")]
    fn mean_next_refuses_a_long_output() {
        two_by_one().mean_next(&[1.0, 2.0], &[0.0], &mut [0.0; 3]);
    }
}
