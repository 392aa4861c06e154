//! The exact oracle of an [`Lqr`] under a linear-Gaussian policy `u ~ N(Kx, diag σ²)`.
//!
//! Every closed form of the LQR lives here, once: value and Q-function matrices, `J` (Eq. 2,
//! unnormalized and normalized), the discounted second moment of the state, `∇J` in the
//! parameter layout `θ = [vec(K) row-major, σ₁ … σ_m]` (σ itself), the all-action Fisher
//! matrix `F` (Eq. 6) and the natural gradient `w = F⁻¹∇J_norm`. The formulas and their
//! derivations are in `docs/environments-lqr.md`.

use crate::error::EnvError;
use crate::lqr::{Lqr, quad_form};
use nac_linalg::{LinalgError, Matrix, discounted_dare, discounted_lyapunov, solve_spd, symmetric_part};

/// The exact answers for one linear-Gaussian policy `u ~ N(Kx, diag σ²)` on an [`Lqr`].
///
/// Notation: `F_cl = A + BK`, `Σ_σ = diag(σ²)`, `Σ_n = BΣ_σBᵀ + W` (the per-step noise of the
/// closed loop), `S̄ = S0 + μ0μ0ᵀ`.
///
/// - value `V(x) = −(xᵀPx + c)` with `P = Q + KᵀRK + γF_clᵀPF_cl` and
///   `c = (tr(RΣ_σ) + γ tr(PΣ_n))/(1 − γ)`;
/// - Q-function `Q(x,u) = −([x;u]ᵀH[x;u] + q0)` with
///   `H = [[Q + γAᵀPA, γAᵀPB], [γBᵀPA, R + γBᵀPB]]` and `q0 = γ(tr(PW) + c)`;
/// - `J = E[V(x₀)] = −(tr(PS̄) + c)` (unnormalized), `J_norm = (1 − γ)J` (Eq. 2);
/// - `M = Σ_t γ^t E[x_t x_tᵀ]` solving `M = S̄ + γΣ_n/(1 − γ) + γF_cl M F_clᵀ`; the
///   normalized `d^π` has second moment `D = (1 − γ)M`;
/// - `∂J/∂K = −2(H_uu K + H_ux)M`, `∂J/∂σ_i = −2σ_i (H_uu)_ii/(1 − γ)`.
#[derive(Debug, Clone, PartialEq)]
pub struct LqrEvaluation {
    k: Matrix,
    sigma: Vec<f64>,
    gamma: f64,
    scaled_radius: f64,
    p: Matrix,
    c: f64,
    j: f64,
    second_moment: Matrix,
    h: Matrix,
    q0: f64,
    grad_j: Vec<f64>,
}

/// The optimal deterministic policy `u = K*x` (the limit σ → 0) from the discounted Riccati
/// equation.
#[derive(Debug, Clone, PartialEq)]
pub struct LqrOptimum {
    /// `K* = −(R + γBᵀP*B)⁻¹γBᵀP*A` (`m×n`, for `u = Kx`).
    pub k: Matrix,
    /// `P*`, the stabilizing solution of the discounted DARE.
    pub p: Matrix,
    /// `J* = −(tr(P*S̄) + γ tr(P*W)/(1 − γ))`, the unnormalized return of `K*` at σ = 0.
    pub j: f64,
    /// `√γ ρ(A + BK*)`, below 1.
    pub scaled_radius: f64,
}

/// `P`, `c`, `J` of a policy: the part of the oracle that [`Lqr::expected_return`] needs.
struct ValuePart {
    closed: Matrix,
    scaled_radius: f64,
    p: Matrix,
    c: f64,
    j: f64,
    /// `Σ_n = BΣ_σBᵀ + W`.
    noise: Matrix,
}

fn unstable_from(e: LinalgError) -> EnvError {
    match e {
        LinalgError::Unstable { scaled_radius } => EnvError::UnstablePolicy { scaled_radius },
        e => EnvError::Linalg(e),
    }
}

fn trace_product(a: &Matrix, b: &Matrix) -> f64 {
    // tr(AB) for square A, B of equal size
    let n = a.rows();
    let mut s = 0.0;
    for i in 0..n {
        for j in 0..n {
            s += a.get(i, j) * b.get(j, i);
        }
    }
    s
}

impl Lqr {
    fn check_policy(&self, k: &Matrix, sigma: &[f64]) -> Result<(), EnvError> {
        let (n, m) = (self.n(), self.m());
        if k.rows() != m || k.cols() != n {
            return Err(EnvError::DimensionMismatch {
                what: "K",
                expected: format!("{m}x{n}"),
                found: format!("{}x{}", k.rows(), k.cols()),
            });
        }
        if !k.is_finite() {
            return Err(EnvError::NonFinite { what: "K" });
        }
        if sigma.len() != m {
            return Err(EnvError::DimensionMismatch {
                what: "sigma",
                expected: format!("length {m}"),
                found: format!("length {}", sigma.len()),
            });
        }
        if sigma.iter().any(|s| !s.is_finite()) {
            return Err(EnvError::NonFinite { what: "sigma" });
        }
        if let Some(s) = sigma.iter().find(|&&s| s < 0.0) {
            return Err(EnvError::InvalidParameter {
                name: "sigma",
                reason: format!("standard deviations must be >= 0, got {s:?}"),
            });
        }
        Ok(())
    }

    fn value_part(&self, k: &Matrix, sigma: &[f64]) -> Result<ValuePart, EnvError> {
        self.check_policy(k, sigma)?;
        let gamma = self.gamma();
        let closed = self.closed_loop(k)?;
        let scaled_radius = gamma.sqrt() * nac_linalg::spectral_radius(&closed)?;
        if scaled_radius >= 1.0 {
            return Err(EnvError::UnstablePolicy { scaled_radius });
        }
        let cost = self.q().add(&k.transpose().matmul(self.r())?.matmul(k)?)?;
        let p = symmetric_part(&discounted_lyapunov(&closed, &cost, gamma).map_err(unstable_from)?)?;
        let (n, m) = (self.n(), self.m());
        let mut noise = self.w().clone();
        let b = self.b();
        for i in 0..n {
            for j in 0..n {
                noise[(i, j)] += (0..m).map(|l| b.get(i, l) * sigma[l] * sigma[l] * b.get(j, l)).sum::<f64>();
            }
        }
        let action_cost: f64 = (0..m).map(|i| self.r().get(i, i) * sigma[i] * sigma[i]).sum();
        let c = (action_cost + gamma * trace_product(&p, &noise)) / (1.0 - gamma);
        let j = -(trace_product(&p, &self.start_second_moment()) + c);
        if !(p.is_finite() && c.is_finite() && j.is_finite()) {
            return Err(EnvError::NonFinite { what: "LQR value (overflow)" });
        }
        Ok(ValuePart { closed, scaled_radius, p, c, j, noise })
    }

    /// The exact oracle for the policy `u ~ N(Kx, diag σ²)` (`K: m×n`, `σ: m`, σ ≥ 0).
    ///
    /// σ = 0 is allowed (a deterministic policy): `J` and `∇J` are defined, `F` and the
    /// natural gradient are refused by [`LqrEvaluation::fisher`].
    ///
    /// Errors: [`EnvError::UnstablePolicy`] when `√γ ρ(A + BK) ≥ 1` (`J = −∞`; use
    /// [`Lqr::expected_return`] for a plain number), [`EnvError::DimensionMismatch`],
    /// [`EnvError::NonFinite`] (also when the answer overflows), [`EnvError::InvalidParameter`]
    /// for σ < 0.
    ///
    /// ```
    /// use nac_env::{Lqr, LqrParams};
    /// use nac_linalg::Matrix;
    /// let one = |v: f64| Matrix::from_diag(&[v]);
    /// // Fig. 1: x' = x + u, Q = 0.5, R = 0.05, γ = 0.95, x₀ ~ N(0.3, 1e-4)
    /// let mut p = LqrParams::new(one(1.0), one(1.0), one(0.5), one(0.05), 0.95);
    /// p.mu0 = Some(vec![0.3]);
    /// p.s0 = Some(one(1e-4));
    /// let lqr = Lqr::new(p).unwrap();
    /// let ev = lqr.evaluate(&one(-0.5), &[0.2]).unwrap();
    /// let w = ev.natural_gradient().unwrap();
    /// assert!(w[0] < 0.0 && w[1] < 0.0); // towards k* ≈ −0.912 and σ → 0
    /// let g = ev.grad_j();
    /// assert!(w.iter().zip(g).map(|(a, b)| a * b).sum::<f64>() > 0.0);
    /// ```
    pub fn evaluate(&self, k: &Matrix, sigma: &[f64]) -> Result<LqrEvaluation, EnvError> {
        let ValuePart { closed, scaled_radius, p, c, j, noise } = self.value_part(k, sigma)?;
        let gamma = self.gamma();
        let (n, m) = (self.n(), self.m());
        // M = S̄ + γΣ_n/(1−γ) + γ F M Fᵀ  (the kernel solves X = Q + γ fᵀXf, so f = Fᵀ)
        let source = self.start_second_moment().add(&noise.scaled(gamma / (1.0 - gamma)))?;
        let second_moment = symmetric_part(
            &discounted_lyapunov(&closed.transpose(), &source, gamma).map_err(unstable_from)?,
        )?;
        let (a, b) = (self.a(), self.b());
        let pa = p.matmul(a)?;
        let pb = p.matmul(b)?;
        let h_xx = self.q().add(&a.transpose().matmul(&pa)?.scaled(gamma))?;
        let h_xu = a.transpose().matmul(&pb)?.scaled(gamma);
        let h_uu = self.r().add(&b.transpose().matmul(&pb)?.scaled(gamma))?;
        let mut h = Matrix::zeros(n + m, n + m);
        for i in 0..n {
            for jj in 0..n {
                h[(i, jj)] = h_xx.get(i, jj);
            }
            for jj in 0..m {
                h[(i, n + jj)] = h_xu.get(i, jj);
                h[(n + jj, i)] = h_xu.get(i, jj);
            }
        }
        for i in 0..m {
            for jj in 0..m {
                h[(n + i, n + jj)] = h_uu.get(i, jj);
            }
        }
        let h = symmetric_part(&h)?;
        let q0 = gamma * (trace_product(&p, self.w()) + c);
        // ∂J/∂K = −2 (H_uu K + H_ux) M,  ∂J/∂σ_i = −2 σ_i (H_uu)_ii / (1 − γ)
        let g = h_uu.matmul(k)?.add(&h_xu.transpose())?;
        let grad_k = g.matmul(&second_moment)?.scaled(-2.0);
        let mut grad_j = grad_k.into_vec();
        grad_j.extend((0..m).map(|i| -2.0 * sigma[i] * h_uu.get(i, i) / (1.0 - gamma)));
        if !(second_moment.is_finite()
            && h.is_finite()
            && q0.is_finite()
            && grad_j.iter().all(|v| v.is_finite()))
        {
            return Err(EnvError::NonFinite { what: "LQR oracle (overflow)" });
        }
        Ok(LqrEvaluation {
            k: k.clone(),
            sigma: sigma.to_vec(),
            gamma,
            scaled_radius,
            p,
            c,
            j,
            second_moment,
            h,
            q0,
            grad_j,
        })
    }

    /// The unnormalized expected return `J` (Eq. 2 without the factor `1 − γ`) of
    /// `u ~ N(Kx, diag σ²)`, with `f64::NEG_INFINITY` for a policy that is not
    /// discounted-stable (never NaN). Cheaper than [`Lqr::evaluate`] (one Lyapunov solve).
    ///
    /// Errors: invalid `K` or σ as in [`Lqr::evaluate`]; an answer that overflows although
    /// the closed loop is stable is [`EnvError::NonFinite`].
    ///
    /// For `n ≤ 4` and `m ≤ 4` this allocates nothing and needs no eigenvalue decomposition:
    /// the same formulas run on stack arrays with a stability certificate from the Lyapunov
    /// doubling itself, giving the same bits as the general path (which still answers every
    /// case the certificate does not settle; `lqr_small.rs`).
    pub fn expected_return(&self, k: &Matrix, sigma: &[f64]) -> Result<f64, EnvError> {
        if self.small_path_applies() {
            self.check_policy(k, sigma)?;
            if let Some(v) = self.small_value(k, sigma) {
                return Ok(v.j);
            }
        }
        match self.value_part(k, sigma) {
            Ok(v) => Ok(v.j),
            Err(EnvError::UnstablePolicy { .. }) => Ok(f64::NEG_INFINITY),
            Err(e) => Err(e),
        }
    }

    /// `J` (unnormalized, the return value) and `∇J` in the layout `θ = [vec(K) row-major,
    /// σ₁ … σ_m]` (written into `grad`, length `mn + m`): the same numbers as
    /// [`Lqr::evaluate`]`(k, sigma)`'s `j()` and `grad_j()`, bit for bit, and the same errors
    /// (an unstable gain is [`EnvError::UnstablePolicy`]).
    ///
    /// For `n ≤ 4` and `m ≤ 4` this allocates nothing and decides stability without an
    /// eigenvalue decomposition (a certificate from the Lyapunov doubling, module
    /// `lqr_small`); any case the certificate does not settle, and larger systems, go through
    /// [`Lqr::evaluate`].
    ///
    /// Errors: as [`Lqr::evaluate`], and [`EnvError::DimensionMismatch`] naming `grad` when
    /// `grad.len() != mn + m`.
    ///
    /// ```
    /// use nac_env::{Lqr, LqrParams};
    /// use nac_linalg::Matrix;
    /// let one = |v: f64| Matrix::from_diag(&[v]);
    /// let lqr = Lqr::new(LqrParams::new(one(1.0), one(1.0), one(0.5), one(0.05), 0.95)).unwrap();
    /// let (k, sigma) = (one(-0.5), [0.2]);
    /// let mut grad = [0.0; 2];
    /// let j = lqr.value_and_gradient_into(&k, &sigma, &mut grad).unwrap();
    /// let ev = lqr.evaluate(&k, &sigma).unwrap();
    /// assert_eq!(j.to_bits(), ev.j().to_bits());
    /// assert_eq!(grad, ev.grad_j());
    /// ```
    pub fn value_and_gradient_into(
        &self,
        k: &Matrix,
        sigma: &[f64],
        grad: &mut [f64],
    ) -> Result<f64, EnvError> {
        let (n, m) = (self.n(), self.m());
        if grad.len() != m * n + m {
            return Err(EnvError::DimensionMismatch {
                what: "grad",
                expected: format!("length {}", m * n + m),
                found: format!("length {}", grad.len()),
            });
        }
        if self.small_path_applies() {
            self.check_policy(k, sigma)?;
            if let Some(v) = self.small_value(k, sigma)
                && self.small_gradient(&v, sigma, grad).is_some()
            {
                return Ok(v.j);
            }
        }
        let ev = self.evaluate(k, sigma)?;
        grad.copy_from_slice(ev.grad_j());
        Ok(ev.j())
    }

    /// The optimal gain `K*`, `P*` and `J*` (σ → 0) from the discounted Riccati equation of
    /// the `√γ`-scaled system (`nac_linalg::discounted_dare`). For `γ = 0`, `K* = 0`,
    /// `P* = Q`.
    ///
    /// Errors: [`EnvError::Linalg`] with `NotStabilizable` when no stabilizing solution exists.
    pub fn optimal(&self) -> Result<LqrOptimum, EnvError> {
        let gamma = self.gamma();
        let (k, p, scaled_radius) = if gamma == 0.0 {
            (Matrix::zeros(self.m(), self.n()), self.q().clone(), 0.0)
        } else {
            let s = discounted_dare(self.a(), self.b(), self.q(), self.r(), gamma)?;
            (s.k, s.p, s.scaled_radius)
        };
        let j = -(trace_product(&p, &self.start_second_moment())
            + gamma * trace_product(&p, self.w()) / (1.0 - gamma));
        if !j.is_finite() {
            return Err(EnvError::NonFinite { what: "optimal return (overflow)" });
        }
        Ok(LqrOptimum { k, p, j, scaled_radius })
    }
}

impl LqrEvaluation {
    /// The gain `K` that was evaluated.
    pub fn k(&self) -> &Matrix {
        &self.k
    }

    /// The standard deviations σ that were evaluated.
    pub fn sigma(&self) -> &[f64] {
        &self.sigma
    }

    /// Number of policy parameters `mn + m` (the length of [`grad_j`](Self::grad_j)).
    pub fn num_params(&self) -> usize {
        self.grad_j.len()
    }

    /// `√γ ρ(A + BK) < 1`.
    pub fn scaled_radius(&self) -> f64 {
        self.scaled_radius
    }

    /// `P` of `V(x) = −(xᵀPx + c)`, solving `P = Q + KᵀRK + γ(A+BK)ᵀP(A+BK)`.
    pub fn p(&self) -> &Matrix {
        &self.p
    }

    /// `c = (tr(RΣ_σ) + γ tr(P(BΣ_σBᵀ + W)))/(1 − γ)` of `V(x) = −(xᵀPx + c)`.
    pub fn c(&self) -> f64 {
        self.c
    }

    /// The unnormalized return `J = E[Σ_t γ^t r_t] = −(tr(P(S0 + μ0μ0ᵀ)) + c)`.
    pub fn j(&self) -> f64 {
        self.j
    }

    /// The paper's normalized return `J_norm = (1 − γ)J` (Eq. 2).
    pub fn j_norm(&self) -> f64 {
        (1.0 - self.gamma) * self.j
    }

    /// The discounted, unnormalized state second moment `M = Σ_t γ^t E[x_t x_tᵀ]`.
    pub fn second_moment(&self) -> &Matrix {
        &self.second_moment
    }

    /// The second moment `D = E_{d^π}[xxᵀ] = (1 − γ)M` of the normalized discounted state
    /// distribution `d^π`.
    pub fn state_second_moment(&self) -> Matrix {
        self.second_moment.scaled(1.0 - self.gamma)
    }

    /// The Q-function matrix over `[x; u]`: `Q(x,u) = −([x;u]ᵀH[x;u] + q0)`, an
    /// `(n+m)×(n+m)` symmetric matrix `[[Q + γAᵀPA, γAᵀPB], [γBᵀPA, R + γBᵀPB]]`.
    pub fn h(&self) -> &Matrix {
        &self.h
    }

    /// The constant `q0 = γ(tr(PW) + c)` of the Q-function.
    pub fn q0(&self) -> f64 {
        self.q0
    }

    fn n(&self) -> usize {
        self.k.cols()
    }

    fn m(&self) -> usize {
        self.k.rows()
    }

    /// `H_uu = R + γBᵀPB` (`m×m`).
    pub fn h_uu(&self) -> Matrix {
        let (n, m) = (self.n(), self.m());
        let mut out = Matrix::zeros(m, m);
        for i in 0..m {
            for j in 0..m {
                out[(i, j)] = self.h.get(n + i, n + j);
            }
        }
        out
    }

    /// `H_ux = γBᵀPA` (`m×n`).
    pub fn h_ux(&self) -> Matrix {
        let (n, m) = (self.n(), self.m());
        let mut out = Matrix::zeros(m, n);
        for i in 0..m {
            for j in 0..n {
                out[(i, j)] = self.h.get(n + i, j);
            }
        }
        out
    }

    /// `V(x) = −(xᵀPx + c)`. Panics if `x.len() != n`.
    pub fn value(&self, x: &[f64]) -> f64 {
        assert_eq!(x.len(), self.n(), "value: state length");
        -(quad_form(&self.p, x) + self.c)
    }

    /// `Q(x,u) = −([x;u]ᵀH[x;u] + q0)`, allocation-free. Panics on wrong lengths.
    pub fn q_value(&self, x: &[f64], u: &[f64]) -> f64 {
        let (n, m) = (self.n(), self.m());
        assert!(x.len() == n && u.len() == m, "q_value: state or action length");
        let z = |i: usize| if i < n { x[i] } else { u[i - n] };
        let mut s = 0.0;
        for i in 0..n + m {
            let row = self.h.row(i);
            let mut t = 0.0;
            for j in 0..n + m {
                t += row[j] * z(j);
            }
            s += z(i) * t;
        }
        -(s + self.q0)
    }

    /// The advantage `A(x,u) = Q(x,u) − V(x)`. With `ε = u − Kx` it equals
    /// `−(2εᵀ(H_uu K + H_ux)x + εᵀH_uu ε − tr(H_uu Σ_σ))`. Panics on wrong lengths.
    pub fn advantage(&self, x: &[f64], u: &[f64]) -> f64 {
        self.q_value(x, u) - self.value(x)
    }

    /// `∇_θ J` of the unnormalized return (the policy-gradient theorem, Eq. 4, times `1/(1 − γ)`),
    /// `θ = [vec(K) row-major, σ₁ … σ_m]` (σ itself):
    /// `∂J/∂K = −2(H_uu K + H_ux)M`, `∂J/∂σ_i = −2σ_i(H_uu)_ii/(1 − γ)`. Defined at σ = 0.
    pub fn grad_j(&self) -> &[f64] {
        &self.grad_j
    }

    /// `∇_θ J_norm = (1 − γ)∇_θ J` (the paper's Eq. 4 gradient).
    pub fn grad_j_norm(&self) -> Vec<f64> {
        self.grad_j.iter().map(|g| (1.0 - self.gamma) * g).collect()
    }

    fn require_stochastic(&self, what: &'static str) -> Result<(), EnvError> {
        if self.sigma.contains(&0.0) {
            return Err(EnvError::DeterministicPolicy { what });
        }
        Ok(())
    }

    /// The all-action matrix `F = E_{d^π, π}[ψψᵀ]` (Eq. 6), normalized `d^π`, θ layout
    /// `[vec(K) row-major, σ]`: block diagonal, `D/σ_i²` for row `i` of `K` (`D = (1−γ)M`),
    /// `2/σ_i²` for `σ_i`, zero cross terms (odd Gaussian moments vanish).
    ///
    /// Errors: [`EnvError::DeterministicPolicy`] if some σ_i = 0.
    pub fn fisher(&self) -> Result<Matrix, EnvError> {
        self.require_stochastic("the Fisher matrix")?;
        let (n, m) = (self.n(), self.m());
        let d = self.state_second_moment();
        let mut f = Matrix::zeros(m * n + m, m * n + m);
        for i in 0..m {
            let s2 = self.sigma[i] * self.sigma[i];
            for a in 0..n {
                for b in 0..n {
                    f[(i * n + a, i * n + b)] = d.get(a, b) / s2;
                }
            }
            f[(m * n + i, m * n + i)] = 2.0 / s2;
        }
        if !f.is_finite() {
            return Err(EnvError::NonFinite { what: "Fisher matrix (overflow)" });
        }
        Ok(f)
    }

    /// The natural gradient `w = F⁻¹∇J_norm` (Eq. 7), θ layout `[vec(K) row-major, σ]`:
    /// the `w` that LSTD-Q's compatible critic estimates. Computed by a checked Cholesky
    /// solve with [`fisher`](Self::fisher); its closed form
    /// `w_K = −2Σ_σ(H_uu K + H_ux)`, `w_σ,i = −σ_i³(H_uu)_ii` is what the tests check.
    ///
    /// Errors: [`EnvError::DeterministicPolicy`] if some σ_i = 0; [`EnvError::SingularFisher`]
    /// when `D` is singular or too ill-conditioned (e.g. a fixed start and no noise in `n > 1`).
    pub fn natural_gradient(&self) -> Result<Vec<f64>, EnvError> {
        self.require_stochastic("the natural gradient")?;
        solve_spd(&self.fisher()?, &self.grad_j_norm()).map_err(|e| EnvError::SingularFisher {
            detail: match e {
                LinalgError::NotPositiveDefinite { .. } => {
                    "not positive definite (E_d[xxᵀ] of the discounted state distribution is singular)".into()
                }
                e => e.to_string(),
            },
        })
    }

    fn check_chain(&self, dsigma_dparam: &[f64]) -> Result<(), EnvError> {
        if dsigma_dparam.len() != self.m() {
            return Err(EnvError::DimensionMismatch {
                what: "dsigma_dparam",
                expected: format!("length {}", self.m()),
                found: format!("length {}", dsigma_dparam.len()),
            });
        }
        if dsigma_dparam.iter().any(|d| !d.is_finite()) {
            return Err(EnvError::NonFinite { what: "dsigma_dparam" });
        }
        Ok(())
    }

    /// `∇J` (unnormalized) for another σ-parameterization `σ_i = σ_i(p_i)`, by the chain rule
    /// `∂J/∂p_i = (dσ_i/dp_i) ∂J/∂σ_i` (the K entries are unchanged). For `p = log σ` pass
    /// `dσ/dp = σ`; for NC-2008's `σ = 0.1 + 1/(1 + e^η)` pass `−s(1 − s)`, `s = σ − 0.1`.
    ///
    /// Errors: [`EnvError::DimensionMismatch`] / [`EnvError::NonFinite`] naming
    /// `dsigma_dparam` for a wrong length or a non-finite entry, and
    /// [`EnvError::NonFinite`] naming `"gradient in the policy's parameterization"` when the
    /// product overflows (e.g. `dσ/dp = 1e200`).
    pub fn grad_in_param(&self, dsigma_dparam: &[f64]) -> Result<Vec<f64>, EnvError> {
        self.check_chain(dsigma_dparam)?;
        let mn = self.m() * self.n();
        let mut g = self.grad_j.clone();
        for (gi, d) in g[mn..].iter_mut().zip(dsigma_dparam) {
            *gi *= d;
        }
        if g[mn..].iter().any(|v| !v.is_finite()) {
            return Err(EnvError::NonFinite { what: "gradient in the policy's parameterization" });
        }
        Ok(g)
    }

    /// The natural gradient for another σ-parameterization: `w_p,i = w_σ,i/(dσ_i/dp_i)`
    /// (since `F_p = JᵀF_σJ` and `∇_p = Jᵀ∇_σ` with the diagonal Jacobian `J`).
    ///
    /// Errors as [`natural_gradient`](Self::natural_gradient), and
    /// [`EnvError::InvalidParameter`] if some `dσ_i/dp_i = 0` (the Fisher matrix in `p` is
    /// singular), [`EnvError::NonFinite`] naming
    /// `"natural gradient in the policy's parameterization"` when the quotient overflows
    /// (e.g. `dσ/dp = 1e-310`).
    pub fn natural_gradient_in_param(&self, dsigma_dparam: &[f64]) -> Result<Vec<f64>, EnvError> {
        self.check_chain(dsigma_dparam)?;
        if dsigma_dparam.contains(&0.0) {
            return Err(EnvError::InvalidParameter {
                name: "dsigma_dparam",
                reason: "a zero derivative makes the Fisher matrix singular".into(),
            });
        }
        let mn = self.m() * self.n();
        let mut w = self.natural_gradient()?;
        for (wi, d) in w[mn..].iter_mut().zip(dsigma_dparam) {
            *wi /= d;
        }
        if w[mn..].iter().any(|v| !v.is_finite()) {
            return Err(EnvError::NonFinite { what: "natural gradient in the policy's parameterization" });
        }
        Ok(w)
    }

    /// The Fisher matrix for another σ-parameterization: `F_p = JᵀF_σJ`, i.e. the σ_i entry
    /// multiplied by `(dσ_i/dp_i)²`.
    ///
    /// Errors as [`fisher`](Self::fisher) and for `dsigma_dparam` as
    /// [`grad_in_param`](Self::grad_in_param), and [`EnvError::NonFinite`] naming
    /// `"Fisher matrix in the policy's parameterization"` when an entry overflows (e.g.
    /// `dσ/dp = 1e200`).
    pub fn fisher_in_param(&self, dsigma_dparam: &[f64]) -> Result<Matrix, EnvError> {
        self.check_chain(dsigma_dparam)?;
        let mn = self.m() * self.n();
        let mut f = self.fisher()?;
        for (i, d) in dsigma_dparam.iter().enumerate() {
            f[(mn + i, mn + i)] *= d * d;
        }
        if (0..dsigma_dparam.len()).any(|i| !f[(mn + i, mn + i)].is_finite()) {
            return Err(EnvError::NonFinite { what: "Fisher matrix in the policy's parameterization" });
        }
        Ok(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::environment::Environment;
    use crate::lqr::LqrParams;
    use proptest::prelude::*;
    use rand::RngExt;
    use rand_distr::{Distribution, StandardNormal};
    use rand_pcg::Pcg64;
    use std::sync::OnceLock;

    fn m(rows: &[&[f64]]) -> Matrix {
        Matrix::from_rows(&rows.iter().map(|r| r.to_vec()).collect::<Vec<_>>()).unwrap()
    }

    fn rand_matrix(rng: &mut Pcg64, r: usize, c: usize, scale: f64) -> Matrix {
        Matrix::from_row_major(r, c, (0..r * c).map(|_| scale * rng.random_range(-1.0..1.0)).collect())
            .unwrap()
    }

    fn rand_psd(rng: &mut Pcg64, n: usize, scale: f64, shift: f64) -> Matrix {
        let l = rand_matrix(rng, n, n, 1.0);
        symmetric_part(
            &l.matmul(&l.transpose()).unwrap().scaled(scale).add(&Matrix::identity(n).scaled(shift)).unwrap(),
        )
        .unwrap()
    }

    /// Stability margin of the random cases: `√γ ρ(A + BK) < 0.9` keeps `P`, `M` and the
    /// Lyapunov solves well conditioned, so the tests' fixed relative tolerances apply.
    const CASE_RADIUS: f64 = 0.9;
    /// Halvings of the gain perturbation before a system is given up (`0.5⁴⁰ ≈ 1e-12`).
    const CASE_SHRINKS: usize = 40;
    /// Systems drawn per seed before `random_case` gives up (never reached: see
    /// `random_cases_are_valid_and_rarely_redrawn`, which measures the first draw's
    /// acceptance rate).
    const CASE_ATTEMPTS: usize = 32;

    /// How a random case was obtained (for the generator's own test).
    #[derive(Debug, Clone, Copy, PartialEq)]
    struct CaseStats {
        /// systems drawn and rejected before the accepted one
        redraws: usize,
        /// halvings of the gain perturbation for the accepted one
        shrinks: usize,
    }

    /// One draw: a random system with noise and a random start distribution, its optimum
    /// `K*`, and `K = K* + s·ΔK` with `ΔK` uniform in `[−0.2, 0.2]` per entry. `s = 1` first;
    /// if that is not within [`CASE_RADIUS`], `s` is halved until it is. This terminates
    /// whenever `√γ ρ(A + BK*) < CASE_RADIUS`, because the spectral radius is continuous in
    /// `K` (`s → 0` gives `K*`). `None` only when the system itself is unusable: no
    /// stabilizing DARE solution, or `K*` not within the margin.
    fn draw_case(rng: &mut Pcg64, n: usize, mdim: usize) -> Option<(Lqr, Matrix, Vec<f64>, usize)> {
        let mut p = LqrParams::new(
            rand_matrix(rng, n, n, 1.0),
            rand_matrix(rng, n, mdim, 1.0),
            rand_psd(rng, n, 1.0, 0.0),
            rand_psd(rng, mdim, 0.5, 0.2),
            rng.random_range(0.5..0.95),
        );
        p.w = Some(rand_psd(rng, n, 0.05, 0.0));
        p.s0 = Some(rand_psd(rng, n, 0.2, 0.01));
        p.mu0 = Some((0..n).map(|_| rng.random_range(-1.0..1.0)).collect());
        let lqr = Lqr::new(p).unwrap();
        let opt = lqr.optimal().ok()?;
        let dk = rand_matrix(rng, mdim, n, 0.2);
        let sigma: Vec<f64> = (0..mdim).map(|_| rng.random_range(0.1..1.0)).collect();
        let mut scale = 1.0;
        for shrinks in 0..=CASE_SHRINKS {
            let k = opt.k.add(&dk.scaled(scale)).unwrap();
            if lqr.scaled_radius(&k).ok()? < CASE_RADIUS {
                return Some((lqr, k, sigma, shrinks));
            }
            if opt.scaled_radius >= CASE_RADIUS {
                return None; // shrinking towards K* cannot reach the margin
            }
            scale *= 0.5;
        }
        None
    }

    /// A random system with noise, a random start distribution, a gain near `K*` with
    /// `√γ ρ(A + BK) < 0.9`, and `σ ∈ [0.1, 1)`. Never fails: an unusable system is redrawn
    /// from the same seed's stream. When the first draw is accepted unshrunk (most seeds) the
    /// case is the one the generator has always produced for that seed.
    fn random_case_with_stats(seed: u64, n: usize, mdim: usize) -> ((Lqr, Matrix, Vec<f64>), CaseStats) {
        let mut rng = Pcg64::new(seed as u128, 0xa02b);
        for redraws in 0..CASE_ATTEMPTS {
            if let Some((lqr, k, sigma, shrinks)) = draw_case(&mut rng, n, mdim) {
                return ((lqr, k, sigma), CaseStats { redraws, shrinks });
            }
        }
        panic!("seed {seed}, n {n}, m {mdim}: no usable system in {CASE_ATTEMPTS} draws")
    }

    fn random_case(seed: u64, n: usize, mdim: usize) -> (Lqr, Matrix, Vec<f64>) {
        random_case_with_stats(seed, n, mdim).0
    }

    /// The stack path (`lqr_small.rs`) gives the general oracle's `J` and `∇J` to the last
    /// bit, and the same answer for unstable gains, on random systems with `n, m ≤ 4`, at
    /// gains near `K*`, near the stability boundary and beyond it.
    #[test]
    fn small_path_equals_the_general_oracle_bit_for_bit() {
        let (mut certified, mut boundary_cases, mut unstable) = (0, 0, 0);
        for seed in 0..40u64 {
            for n in 1..=4 {
                for mdim in 1..=4 {
                    let (lqr, k, sigma) = random_case(seed * 17 + 3, n, mdim);
                    let opt = lqr.optimal().unwrap();
                    let dk = k.sub(&opt.k).unwrap();
                    // K* + s·ΔK for growing s: the random case, then towards and past the edge
                    for s in [1.0, 3.0, 10.0, 30.0, 100.0, 1e3] {
                        let kk = opt.k.add(&dk.scaled(s)).unwrap();
                        let radius = lqr.scaled_radius(&kk).unwrap();
                        let mut grad = vec![0.0; mdim * n + mdim];
                        let fast = lqr.value_and_gradient_into(&kk, &sigma, &mut grad);
                        let general = lqr.evaluate(&kk, &sigma);
                        match (&fast, &general) {
                            (Ok(j), Ok(ev)) => {
                                assert_eq!(j.to_bits(), ev.j().to_bits(), "seed {seed} n {n} m {mdim} s {s}");
                                let same =
                                    grad.iter().zip(ev.grad_j()).all(|(a, b)| a.to_bits() == b.to_bits());
                                assert!(
                                    same,
                                    "seed {seed} n {n} m {mdim} s {s}: {grad:?} vs {:?}",
                                    ev.grad_j()
                                );
                                let er = lqr.expected_return(&kk, &sigma).unwrap();
                                assert_eq!(er.to_bits(), ev.j().to_bits());
                                if lqr.small_value(&kk, &sigma).is_some() {
                                    certified += 1;
                                }
                                if radius > 0.97 {
                                    boundary_cases += 1;
                                }
                            }
                            (Err(a), Err(b)) => {
                                assert_eq!(a, b);
                                assert_eq!(
                                    lqr.expected_return(&kk, &sigma),
                                    lqr.value_part(&kk, &sigma).map(|v| v.j).or_else(|e| match e {
                                        EnvError::UnstablePolicy { .. } => Ok(f64::NEG_INFINITY),
                                        e => Err(e),
                                    })
                                );
                                if matches!(a, EnvError::UnstablePolicy { .. }) {
                                    unstable += 1;
                                    assert!(
                                        lqr.small_value(&kk, &sigma).is_none(),
                                        "an unstable gain was certified"
                                    );
                                }
                            }
                            _ => panic!("seed {seed} n {n} m {mdim} s {s}: {fast:?} vs {general:?}"),
                        }
                    }
                }
            }
        }
        // the comparison is not vacuous: most stable cases ran on the stack path, and some
        // cases were near the edge or past it
        assert!(certified > 1_000, "{certified} certified");
        eprintln!("{certified} certified, {boundary_cases} near the edge, {unstable} unstable");
        assert!(boundary_cases > 0 && unstable > 100, "{boundary_cases} near the edge, {unstable} unstable");
    }

    /// The bit comparison above sees a change of one ulp in the gain (so a reordered sum on
    /// the stack path could not pass it by luck of tolerance).
    #[test]
    fn small_path_comparison_sees_one_ulp() {
        let (lqr, k, sigma) = random_case(5, 4, 1);
        let mut k2 = k.clone();
        k2.as_mut_slice()[0] = f64::from_bits(k2.as_slice()[0].to_bits() + 1);
        let mut g1 = vec![0.0; 5];
        let mut g2 = vec![0.0; 5];
        let j1 = lqr.value_and_gradient_into(&k, &sigma, &mut g1).unwrap();
        let j2 = lqr.value_and_gradient_into(&k2, &sigma, &mut g2).unwrap();
        assert!(j1.to_bits() != j2.to_bits() || g1 != g2);
        assert!(matches!(
            lqr.value_and_gradient_into(&k, &sigma, &mut [0.0; 4]),
            Err(EnvError::DimensionMismatch { what: "grad", .. })
        ));
    }

    /// Score ψ = ∇_θ log N(u; Kx, diag σ²) in the θ layout (σ itself).
    fn score(k: &Matrix, sigma: &[f64], x: &[f64], u: &[f64], psi: &mut [f64]) {
        let (mdim, n) = (k.rows(), k.cols());
        for i in 0..mdim {
            let e = u[i] - (0..n).map(|j| k.get(i, j) * x[j]).sum::<f64>();
            let s2 = sigma[i] * sigma[i];
            for j in 0..n {
                psi[i * n + j] = e * x[j] / s2;
            }
            psi[mdim * n + i] = (e * e / s2 - 1.0) / sigma[i];
        }
    }

    fn sample_action(k: &Matrix, sigma: &[f64], x: &[f64], rng: &mut Pcg64, u: &mut [f64]) {
        for i in 0..k.rows() {
            let z: f64 = StandardNormal.sample(rng);
            u[i] = (0..k.cols()).map(|j| k.get(i, j) * x[j]).sum::<f64>() + sigma[i] * z;
        }
    }

    fn closed_form_w(ev: &LqrEvaluation) -> Vec<f64> {
        let g = ev.h_uu().matmul(ev.k()).unwrap().add(&ev.h_ux()).unwrap();
        let (mdim, n) = (g.rows(), g.cols());
        let mut w = vec![0.0; mdim * n + mdim];
        for i in 0..mdim {
            for j in 0..n {
                w[i * n + j] = -2.0 * ev.sigma()[i].powi(2) * g.get(i, j);
            }
            w[mdim * n + i] = -ev.sigma()[i].powi(3) * ev.h_uu().get(i, i);
        }
        w
    }

    fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
    }

    fn theta(k: &Matrix, sigma: &[f64]) -> Vec<f64> {
        let mut t = k.as_slice().to_vec();
        t.extend_from_slice(sigma);
        t
    }

    fn j_at(lqr: &Lqr, th: &[f64]) -> f64 {
        let (mdim, n) = (lqr.m(), lqr.n());
        let k = Matrix::from_row_major(mdim, n, th[..mdim * n].to_vec()).unwrap();
        lqr.expected_return(&k, &th[mdim * n..]).unwrap()
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 40, ..ProptestConfig::default() })]

        #[test]
        fn gradient_matches_central_differences(seed in any::<u64>(), n in 1usize..4, mdim in 1usize..3) {
            let (lqr, k, sigma) = random_case(seed, n, mdim);
            let ev = lqr.evaluate(&k, &sigma).unwrap();
            let th = theta(&k, &sigma);
            let scale = ev.j().abs().max(1.0);
            for i in 0..th.len() {
                let h = 1e-5 * th[i].abs().max(0.1);
                let (mut tp, mut tm) = (th.clone(), th.clone());
                tp[i] += h;
                tm[i] -= h;
                let fd = (j_at(&lqr, &tp) - j_at(&lqr, &tm)) / (2.0 * h);
                prop_assert!((fd - ev.grad_j()[i]).abs() <= 1e-5 * scale,
                    "param {}: fd {} vs oracle {}", i, fd, ev.grad_j()[i]);
            }
        }

        #[test]
        fn natural_gradient_solve_matches_closed_form(seed in any::<u64>(), n in 1usize..4, mdim in 1usize..3) {
            let (lqr, k, sigma) = random_case(seed, n, mdim);
            let ev = lqr.evaluate(&k, &sigma).unwrap();
            let w = ev.natural_gradient().unwrap();
            let wc = closed_form_w(&ev);
            let scale = wc.iter().fold(0.0f64, |a, v| a.max(v.abs())).max(1e-12);
            prop_assert!(max_abs_diff(&w, &wc) <= 1e-8 * scale, "{:?} vs {:?}", w, wc);
            // F w = ∇J_norm with the closed form, and the angle is below 90°.
            let fw = ev.fisher().unwrap().matvec(&wc).unwrap();
            let gn = ev.grad_j_norm();
            let gscale = gn.iter().fold(0.0f64, |a, v| a.max(v.abs())).max(1e-12);
            prop_assert!(max_abs_diff(&fw, &gn) <= 1e-9 * gscale);
            let wg: f64 = w.iter().zip(ev.grad_j()).map(|(a, b)| a * b).sum();
            prop_assert!(wg > 0.0);
        }

        #[test]
        fn bellman_identities(seed in any::<u64>(), n in 1usize..4, mdim in 1usize..3) {
            let (lqr, k, sigma) = random_case(seed, n, mdim);
            let ev = lqr.evaluate(&k, &sigma).unwrap();
            let mut rng = Pcg64::new(seed as u128, 99);
            let x: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let u: Vec<f64> = (0..mdim).map(|_| rng.random_range(-1.0..1.0)).collect();
            // Q(x,u) = r(x,u) + γ E V(Ax + Bu + w),  E V(y + w) = V(y) − tr(PW)
            let mut y = vec![0.0; n];
            lqr.mean_next(&x, &u, &mut y);
            let ptw = trace_product(ev.p(), lqr.w());
            let q = lqr.reward(&x, &u) + lqr.gamma() * (ev.value(&y) - ptw);
            let scale = ev.q_value(&x, &u).abs().max(1.0);
            prop_assert!((q - ev.q_value(&x, &u)).abs() <= 1e-10 * scale);
            // V(x) = E_u Q(x,u) = Q(x, Kx) − tr(H_uu Σ_σ)
            let kx = k.matvec(&x).unwrap();
            let tr: f64 = (0..mdim).map(|i| ev.h_uu().get(i, i) * sigma[i] * sigma[i]).sum();
            prop_assert!((ev.q_value(&x, &kx) - tr - ev.value(&x)).abs() <= 1e-10 * scale);
            // J = E V(x0), J_norm = (1−γ)J
            let j = -(trace_product(ev.p(), &lqr.start_second_moment()) + ev.c());
            prop_assert!((j - ev.j()).abs() <= 1e-12 * j.abs().max(1.0));
            prop_assert!((ev.j_norm() - (1.0 - lqr.gamma()) * ev.j()).abs() <= 1e-12 * j.abs().max(1.0));
        }

        #[test]
        fn k_gradient_vanishes_at_the_optimum(seed in any::<u64>(), n in 1usize..4, mdim in 1usize..3, s in 0.0f64..1.0) {
            let (lqr, _, _) = random_case(seed, n, mdim);
            let opt = lqr.optimal().unwrap();
            let sigma = vec![s; mdim];
            let ev = lqr.evaluate(&opt.k, &sigma).unwrap();
            let gk = &ev.grad_j()[..mdim * n];
            let scale = ev.j().abs().max(1.0);
            prop_assert!(gk.iter().all(|g| g.abs() <= 1e-7 * scale), "{:?}", gk);
            // and P(K*) = P*, J(K*, 0) = J*
            prop_assert!(ev.p().sub(&opt.p).unwrap().max_abs() <= 1e-8 * opt.p.max_abs().max(1.0));
            let j0 = lqr.expected_return(&opt.k, &vec![0.0; mdim]).unwrap();
            prop_assert!((j0 - opt.j).abs() <= 1e-9 * scale);
        }

        #[test]
        fn advantage_is_compatible_for_single_input(seed in any::<u64>(), n in 1usize..4) {
            let (lqr, k, sigma) = random_case(seed, n, 1);
            let ev = lqr.evaluate(&k, &sigma).unwrap();
            let w = ev.natural_gradient().unwrap();
            let mut rng = Pcg64::new(seed as u128, 5);
            let mut psi = vec![0.0; n + 1];
            for _ in 0..5 {
                let x: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
                let u = [rng.random_range(-2.0..2.0)];
                score(&k, &sigma, &x, &u, &mut psi);
                let f: f64 = psi.iter().zip(&w).map(|(a, b)| a * b).sum();
                let a = ev.advantage(&x, &u);
                let scale = ev.q_value(&x, &u).abs() + ev.value(&x).abs() + 1.0;
                prop_assert!((f - a).abs() <= 1e-9 * scale, "psi'w {} vs A {}", f, a);
            }
        }
    }

    /// The property tests above run every case they draw (no silent skips): `random_case`
    /// always returns a usable case. This checks on 300 fixed seeds per shape (the proptest
    /// shapes: `n ∈ 1..4`, `m ∈ 1..3`) that (a) every returned case satisfies what the
    /// property tests rely on (stable within the margin, evaluable, non-singular Fisher), and
    /// (b) the fallbacks are rare, so the cases are not dominated by a retry path: the first
    /// system drawn is accepted with the unshrunk perturbation for > 90% of seeds (measured:
    /// ≥ 97% for every shape on 500 seeds; 10 of 500 were redrawn at worst, once each).
    #[test]
    fn random_cases_are_valid_and_rarely_redrawn() {
        let seeds = 300u64;
        for n in 1..4 {
            for mdim in 1..3 {
                let (mut fresh, mut max_redraws) = (0u64, 0);
                for i in 0..seeds {
                    let seed = i.wrapping_mul(0x9e37_79b9_7f4a_7c15); // spread like any::<u64>()
                    let ((lqr, k, sigma), st) = random_case_with_stats(seed, n, mdim);
                    fresh += u64::from(st == CaseStats { redraws: 0, shrinks: 0 });
                    max_redraws = max_redraws.max(st.redraws);
                    assert!(lqr.scaled_radius(&k).unwrap() < CASE_RADIUS);
                    assert!(sigma.iter().all(|s| (0.1..1.0).contains(s)));
                    let ev = lqr.evaluate(&k, &sigma).unwrap();
                    assert!(ev.j().is_finite() && ev.fisher().is_ok());
                    assert!(ev.natural_gradient().is_ok(), "seed {seed}, n {n}, m {mdim}");
                }
                assert!(10 * fresh > 9 * seeds, "n {n}, m {mdim}: only {fresh}/{seeds} first draws usable");
                assert!(max_redraws <= 3, "n {n}, m {mdim}: {max_redraws} redraws");
            }
        }
    }

    #[test]
    fn scalar_closed_forms_and_fig1_optimum() {
        let one = |v: f64| Matrix::from_diag(&[v]);
        let (a, b, q, r, g) = (1.0, 1.0, 0.5, 0.05, 0.95);
        let mut p = LqrParams::new(one(a), one(b), one(q), one(r), g);
        p.mu0 = Some(vec![0.3]);
        p.s0 = Some(one(1e-4));
        let lqr = Lqr::new(p).unwrap();
        let opt = lqr.optimal().unwrap();
        assert!((opt.k.get(0, 0) + 0.912).abs() < 5e-4, "k* = {}", opt.k.get(0, 0));
        let (k, s) = (-0.5, 0.3);
        let ev = lqr.evaluate(&one(k), &[s]).unwrap();
        let f = a + b * k;
        let pk = (q + k * k * r) / (1.0 - g * f * f);
        assert!((ev.p().get(0, 0) - pk).abs() < 1e-12);
        let c = (r * s * s + g * pk * b * b * s * s) / (1.0 - g);
        assert!((ev.c() - c).abs() < 1e-12);
        assert!((ev.j() + pk * (0.09 + 1e-4) + c).abs() < 1e-12);
        let m0 = (0.09 + 1e-4 + g * b * b * s * s / (1.0 - g)) / (1.0 - g * f * f);
        assert!((ev.second_moment().get(0, 0) - m0).abs() < 1e-12);
    }

    #[test]
    fn chain_rule_for_log_sigma() {
        let (lqr, k, sigma) = random_case(3, 2, 2);
        let ev = lqr.evaluate(&k, &sigma).unwrap();
        let gl = ev.grad_in_param(&sigma).unwrap(); // dσ/d log σ = σ
        for i in 0..2 {
            let h = 1e-5;
            let (mut sp, mut sm) = (sigma.clone(), sigma.clone());
            sp[i] = (sigma[i].ln() + h).exp();
            sm[i] = (sigma[i].ln() - h).exp();
            let fd =
                (lqr.expected_return(&k, &sp).unwrap() - lqr.expected_return(&k, &sm).unwrap()) / (2.0 * h);
            assert!((fd - gl[4 + i]).abs() < 1e-6 * ev.j().abs().max(1.0));
        }
        // w_p = F_p⁻¹ ∇_p J_norm
        let wl = ev.natural_gradient_in_param(&sigma).unwrap();
        let fl = ev.fisher_in_param(&sigma).unwrap();
        let gn: Vec<f64> = gl.iter().map(|g| (1.0 - lqr.gamma()) * g).collect();
        let w2 = solve_spd(&fl, &gn).unwrap();
        assert!(max_abs_diff(&wl, &w2) < 1e-9 * w2.iter().fold(0.0f64, |a, v| a.max(v.abs())));
        assert!(matches!(ev.natural_gradient_in_param(&[1.0, 0.0]), Err(EnvError::InvalidParameter { .. })));
        assert!(matches!(ev.grad_in_param(&[1.0]), Err(EnvError::DimensionMismatch { .. })));
    }

    #[test]
    fn chain_rule_overflow_is_named() {
        let (lqr, k, sigma) = random_case(3, 2, 2);
        let ev = lqr.evaluate(&k, &sigma).unwrap();
        // dσ/dp = f64::MAX: ∂J/∂p overflows; 1e200: (dσ/dp)²·F overflows; 5e-324: w_σ/(dσ/dp)
        assert_eq!(
            ev.grad_in_param(&[1.0, f64::MAX]),
            Err(EnvError::NonFinite { what: "gradient in the policy's parameterization" })
        );
        assert_eq!(
            ev.fisher_in_param(&[1e200, 1.0]),
            Err(EnvError::NonFinite { what: "Fisher matrix in the policy's parameterization" })
        );
        assert_eq!(
            ev.natural_gradient_in_param(&[1.0, 5e-324]),
            Err(EnvError::NonFinite { what: "natural gradient in the policy's parameterization" })
        );
        // large but representable chain factors still work
        assert!(ev.grad_in_param(&[1e10, 1e-10]).unwrap().iter().all(|v| v.is_finite()));
        assert!(ev.natural_gradient_in_param(&[1e10, 1e-10]).unwrap().iter().all(|v| v.is_finite()));
        assert!(ev.fisher_in_param(&[1e10, 1e-10]).unwrap().is_finite());
        assert_eq!(ev.grad_in_param(&[f64::NAN, 1.0]), Err(EnvError::NonFinite { what: "dsigma_dparam" }));
    }

    #[test]
    fn deterministic_policy_has_j_and_gradient_but_no_fisher() {
        let (lqr, k, _) = random_case(11, 2, 1);
        let ev = lqr.evaluate(&k, &[0.0]).unwrap();
        assert!(ev.j().is_finite());
        assert_eq!(ev.grad_j()[2], 0.0);
        let th = theta(&k, &[0.0]);
        for i in 0..2 {
            let h = 1e-5;
            let (mut tp, mut tm) = (th.clone(), th.clone());
            tp[i] += h;
            tm[i] -= h;
            let fd = (j_at(&lqr, &tp) - j_at(&lqr, &tm)) / (2.0 * h);
            assert!((fd - ev.grad_j()[i]).abs() < 1e-6 * ev.j().abs().max(1.0));
        }
        // one-sided in σ at 0: slope → 0
        let fd = (j_at(&lqr, &[th[0], th[1], 1e-4]) - ev.j()) / 1e-4;
        assert!(fd.abs() < 1e-3 * ev.j().abs().max(1.0));
        assert!(matches!(ev.fisher(), Err(EnvError::DeterministicPolicy { .. })));
        assert!(matches!(ev.natural_gradient(), Err(EnvError::DeterministicPolicy { .. })));
    }

    #[test]
    fn errors_are_typed() {
        let (lqr, k, sigma) = random_case(11, 2, 1);
        let big = Matrix::from_row_major(1, 2, vec![100.0, 100.0]).unwrap();
        assert!(
            matches!(lqr.evaluate(&big, &sigma), Err(EnvError::UnstablePolicy { scaled_radius }) if scaled_radius >= 1.0)
        );
        assert_eq!(lqr.expected_return(&big, &sigma).unwrap(), f64::NEG_INFINITY);
        assert!(matches!(lqr.evaluate(&k, &[-0.1]), Err(EnvError::InvalidParameter { name: "sigma", .. })));
        assert!(matches!(
            lqr.evaluate(&k, &[0.1, 0.1]),
            Err(EnvError::DimensionMismatch { what: "sigma", .. })
        ));
        assert!(matches!(lqr.evaluate(&k, &[f64::NAN]), Err(EnvError::NonFinite { what: "sigma" })));
        assert!(matches!(
            lqr.evaluate(&Matrix::zeros(2, 2), &sigma),
            Err(EnvError::DimensionMismatch { what: "K", .. })
        ));
        let nan = Matrix::from_row_major(1, 2, vec![f64::NAN, 0.0]).unwrap();
        assert!(matches!(lqr.evaluate(&nan, &sigma), Err(EnvError::NonFinite { what: "K" })));
        assert!(lqr.expected_return(&nan, &sigma).is_err());
        // a fixed start without noise in n = 2: D has rank 1 and F is singular, by name
        let mut p = LqrParams::new(
            m(&[&[0.5, 0.0], &[0.0, 0.5]]),
            m(&[&[0.0], &[0.0]]),
            Matrix::identity(2),
            m(&[&[1.0]]),
            0.9,
        );
        p.mu0 = Some(vec![1.0, 0.0]);
        let ev = Lqr::new(p).unwrap().evaluate(&Matrix::zeros(1, 2), &[0.5]).unwrap();
        assert!(matches!(ev.natural_gradient(), Err(EnvError::SingularFisher { .. })));
        // not stabilizable: the optimum does not exist
        let p = LqrParams::new(m(&[&[2.0]]), m(&[&[0.0]]), m(&[&[1.0]]), m(&[&[1.0]]), 0.9);
        assert!(Lqr::new(p).unwrap().optimal().is_err());
    }

    #[test]
    fn gamma_zero_is_one_step() {
        let mut p = LqrParams::new(m(&[&[1.0]]), m(&[&[1.0]]), m(&[&[2.0]]), m(&[&[0.5]]), 0.0);
        p.mu0 = Some(vec![1.0]);
        let lqr = Lqr::new(p).unwrap();
        let ev = lqr.evaluate(&m(&[&[-1.0]]), &[0.2]).unwrap();
        assert!((ev.j() + (2.0 + 0.5 * (1.0 + 0.04))).abs() < 1e-14);
        let opt = lqr.optimal().unwrap();
        assert_eq!(opt.k.get(0, 0), 0.0);
        assert!((opt.j + 2.0).abs() < 1e-14);
    }

    /// Running mean and variance of i.i.d. per-trajectory samples (Welford), so the Monte Carlo
    /// tests keep no per-trajectory storage.
    #[derive(Debug, Clone, Copy, Default)]
    struct Moments {
        n: f64,
        mean: f64,
        m2: f64,
    }

    impl Moments {
        fn push(&mut self, v: f64) {
            self.n += 1.0;
            let delta = v - self.mean;
            self.mean += delta / self.n;
            self.m2 += delta * (v - self.mean);
        }

        /// The sample mean and its standard error `√(s²/N)`.
        fn mean_and_se(&self) -> (f64, f64) {
            (self.mean, (self.m2 / (self.n - 1.0) / self.n).sqrt())
        }
    }

    /// Number of Monte Carlo trajectories. Chosen so that every power check below holds with
    /// some margin (the gradient's is the binding one; see
    /// `monte_carlo_likelihood_ratio_gradient_matches`): with the 4 000 trajectories used
    /// before, the σ entries of the gradient had standard errors of 3.1% and 5.8% of
    /// `|∂J/∂σ_i|` and the check fails, as it should. The run takes about 0.5 s in release.
    const MC_TRAJECTORIES: usize = 40_000;

    /// Monte Carlo statistics of one fixed multi-input system with noise, accumulated over
    /// [`MC_TRAJECTORIES`] independent trajectories.
    struct McStats {
        lqr: Lqr,
        k: Matrix,
        sigma: Vec<f64>,
        /// discounted returns
        returns: Moments,
        /// Σ_t (1−γ)γ^t ψ_tψ_tᵀ per trajectory (row-major d×d)
        fisher: Vec<Moments>,
        /// likelihood-ratio gradient with baseline V: Σ_s ψ_s (Σ_{t≥s} γ^t r_t − γ^s V(x_s))
        lr_grad: Vec<Moments>,
    }

    fn mc_case() -> &'static McStats {
        static CELL: OnceLock<McStats> = OnceLock::new();
        CELL.get_or_init(|| {
            let mut p = LqrParams::new(
                m(&[&[0.9, 0.2], &[-0.1, 0.8]]),
                m(&[&[0.5, 0.0], &[0.2, 0.6]]),
                m(&[&[1.0, 0.2], &[0.2, 0.5]]),
                m(&[&[0.3, 0.05], &[0.05, 0.2]]),
                0.8,
            );
            p.w = Some(m(&[&[0.02, 0.005], &[0.005, 0.01]]));
            p.mu0 = Some(vec![0.5, -0.3]);
            p.s0 = Some(m(&[&[0.1, 0.02], &[0.02, 0.05]]));
            let lqr = Lqr::new(p).unwrap();
            let k = m(&[&[-0.3, 0.1], &[0.05, -0.4]]);
            let sigma = vec![0.4, 0.3];
            let ev = lqr.evaluate(&k, &sigma).unwrap();
            let g = lqr.gamma();
            let horizon = 130; // γ^T ≈ 2.6e-13: the truncation bias is far below any se
            let d = 6;
            let mut rng = Pcg64::new(2003, 17);
            let (mut xs, mut us, mut rs) =
                (vec![[0.0; 2]; horizon], vec![[0.0; 2]; horizon], vec![0.0; horizon]);
            let mut psi = vec![0.0; d];
            let mut out = McStats {
                lqr: lqr.clone(),
                k: k.clone(),
                sigma: sigma.clone(),
                returns: Moments::default(),
                fisher: vec![Moments::default(); d * d],
                lr_grad: vec![Moments::default(); d],
            };
            let mut fis = vec![0.0; d * d];
            let mut lr = vec![0.0; d];
            for _ in 0..MC_TRAJECTORIES {
                let mut x = [0.0; 2];
                lqr.reset(&mut rng, &mut x);
                let mut ret = 0.0;
                let mut disc = 1.0;
                fis.fill(0.0);
                for t in 0..horizon {
                    let mut u = [0.0; 2];
                    sample_action(&k, &sigma, &x, &mut rng, &mut u);
                    let mut xn = [0.0; 2];
                    let st = lqr.step(&x, &u, &mut rng, &mut xn);
                    ret += disc * st.reward;
                    score(&k, &sigma, &x, &u, &mut psi);
                    for a in 0..d {
                        for b in a..d {
                            fis[a * d + b] += (1.0 - g) * disc * psi[a] * psi[b];
                        }
                    }
                    xs[t] = x;
                    us[t] = u;
                    rs[t] = disc * st.reward;
                    disc *= g;
                    x = xn;
                }
                lr.fill(0.0);
                let mut to_go = 0.0;
                let mut disc_s = g.powi(horizon as i32);
                for s in (0..horizon).rev() {
                    to_go += rs[s];
                    disc_s /= g;
                    score(&k, &sigma, &xs[s], &us[s], &mut psi);
                    let adv = to_go - disc_s * ev.value(&xs[s]);
                    for a in 0..d {
                        lr[a] += psi[a] * adv;
                    }
                }
                out.returns.push(ret);
                for a in 0..d {
                    for b in a..d {
                        out.fisher[a * d + b].push(fis[a * d + b]);
                    }
                }
                for (acc, v) in out.lr_grad.iter_mut().zip(&lr) {
                    acc.push(*v);
                }
            }
            for a in 0..d {
                for b in 0..a {
                    out.fisher[a * d + b] = out.fisher[b * d + a];
                }
            }
            out
        })
    }

    /// The acceptance test and the power check shared by the Monte Carlo tests, for one
    /// estimated entry of an exact quantity `v` (a vector, or a matrix read as one).
    ///
    /// - *Agreement:* `|mean − v_i| < 4·se_i`. The per-trajectory samples are i.i.d. with
    ///   finite variance, so by the CLT a correct oracle fails an entry with probability
    ///   ≈ 6e-5; over the ≤ 21 distinct entries of a test the family-wise false-alarm rate is
    ///   ≈ 1e-3 for a fresh seed (the seed here is fixed, so the outcome is reproducible).
    /// - *Power:* `se_i ≤ max(2.5% · |v_i|, 1% · ‖v‖)`. An error δ in an entry is then
    ///   caught with probability ≥ 98% once δ ≥ 6·se_i, i.e. once it exceeds 15% of that
    ///   entry or 6% of the whole quantity's norm, whichever is larger. The norm term covers
    ///   the entries that are (structurally) zero or small, where a relative bound means
    ///   nothing. Without this bound a noisy estimator (too few trajectories, a high-variance
    ///   estimator) would pass any value within its wide error bars.
    fn assert_mc_entry(what: &str, mean: f64, se: f64, exact: f64, norm: f64) {
        assert!((mean - exact).abs() < 4.0 * se + 1e-12, "{what}: MC {mean} ± {se} vs {exact}");
        let bound = (0.025 * exact.abs()).max(0.01 * norm);
        assert!(
            se <= bound,
            "{what}: se {se} > {bound} (|v| {}, norm {norm}): too few samples to be a test",
            exact.abs()
        );
    }

    #[test]
    fn monte_carlo_return_matches_j() {
        let mc = mc_case();
        let ev = mc.lqr.evaluate(&mc.k, &mc.sigma).unwrap();
        let (mean, se) = mc.returns.mean_and_se();
        assert!((mean - ev.j()).abs() < 4.0 * se, "MC {mean} ± {se} vs J {}", ev.j());
        assert!(se < 0.02 * ev.j().abs(), "too few samples to be a test: se {se}");
    }

    #[test]
    fn monte_carlo_fisher_matches_all_action_matrix() {
        let mc = mc_case();
        let f = mc.lqr.evaluate(&mc.k, &mc.sigma).unwrap().fisher().unwrap();
        let d = f.rows();
        // ‖F‖_F = 25.7 here. Measured se: 0.5–2.2% of each non-zero entry (the largest
        // relative ones are the small off-diagonal D entries, |F| ≈ 0.13–0.23; bound 2.5%
        // or 1% of ‖F‖_F, whichever is larger), and at most 0.55% of ‖F‖_F on any entry,
        // including the structural zeros (bound 1%).
        let norm = f.frobenius_norm();
        for a in 0..d {
            for b in 0..d {
                let (mean, se) = mc.fisher[a * d + b].mean_and_se();
                assert_mc_entry(&format!("F[{a},{b}]"), mean, se, f.get(a, b), norm);
            }
        }
    }

    #[test]
    fn monte_carlo_likelihood_ratio_gradient_matches() {
        let mc = mc_case();
        let ev = mc.lqr.evaluate(&mc.k, &mc.sigma).unwrap();
        // ‖∇J‖ = 3.56 here. This is the binding power check: the σ entries (−3.08, −1.49)
        // have se ≈ 1.0% and 1.7% of their value at 40 000 trajectories (bound 2.5%, so
        // ∂J/∂σ₂ uses 69% of its allowance); the K entries (−0.86 … −0.23) have se of
        // 1.3–4.5% of their value but at most 0.31% of ‖∇J‖ (bound 1%).
        let norm = nac_linalg::norm2(ev.grad_j());
        for i in 0..ev.num_params() {
            let (mean, se) = mc.lr_grad[i].mean_and_se();
            assert_mc_entry(&format!("dJ/dθ[{i}]"), mean, se, ev.grad_j()[i], norm);
        }
    }
}
