//! CMA-ES, the covariance matrix adaptation evolution strategy (Hansen, *The CMA Evolution
//! Strategy: A Tutorial*, arXiv:1604.00772, 2016, "the tutorial"; Hansen & Ostermeier,
//! *Completely derandomized self-adaptation in evolution strategies*, Evol. Comput. 9, 2001),
//! as a black-box policy-search [`Learner`].
//!
//! # One generation (= one update)
//!
//! With mean `m`, step size `σ`, covariance `C = B D² Bᵀ`, evolution paths `p_σ`, `p_c`:
//!
//! ```text
//! z_k ~ N(0, I),  y_k = B D z_k,  x_k = m + σ y_k            k = 1…λ    (tutorial Eq. 38–40)
//! R_k = return of one episode with the action u = x_k                 (maximized)
//! ⟨y⟩_w = Σ_{i≤μ} w_i y_{i:λ}  (best first),  m ← m + σ⟨y⟩_w           (Eq. 41, c_m = 1)
//! p_σ ← (1 − c_σ) p_σ + √(c_σ(2 − c_σ)μ_eff) B D⁻¹ Bᵀ ⟨y⟩_w            (Eq. 43)
//! σ ← σ exp((c_σ/d_σ)(‖p_σ‖/E‖N(0,I)‖ − 1))                           (Eq. 44)
//! p_c ← (1 − c_c) p_c + h_σ √(c_c(2 − c_c)μ_eff) ⟨y⟩_w                 (Eq. 45)
//! C ← (1 + c_1 δ(h_σ) − c_1 − c_μ) C + c_1 p_c p_cᵀ + c_μ Σ w_i y_{i:λ} y_{i:λ}ᵀ   (Eq. 47)
//! ```
//!
//! with `h_σ = 1` iff `‖p_σ‖/√(1 − (1 − c_σ)^{2(g+1)}) < (1.4 + 2/(n + 1)) E‖N(0,I)‖` and
//! `δ(h_σ) = (1 − h_σ) c_c(2 − c_c)`. The defaults are the tutorial's Table 1 with positive
//! weights only (`w_i = 0` for `i > μ`, the classical rank-μ update rather than the active
//! variant with negative weights): `λ = 4 + ⌊3 ln n⌋`, `μ = ⌊λ/2⌋`,
//! `w_i ∝ ln((λ + 1)/2) − ln i`, `c_σ = (μ_eff + 2)/(n + μ_eff + 5)`,
//! `d_σ = 1 + 2 max(0, √((μ_eff − 1)/(n + 1)) − 1) + c_σ`,
//! `c_c = (4 + μ_eff/n)/(n + 4 + 2μ_eff/n)`, `c_1 = 2/((n + 1.3)² + μ_eff)`,
//! `c_μ = min(1 − c_1, 2(μ_eff − 2 + 1/μ_eff)/((n + 2)² + μ_eff))`.
//! `C` is decomposed (faer, [`nac_linalg::symmetric_eigen`]) whenever more than
//! `λ/((c_1 + c_μ) n 10)` evaluations passed since the last decomposition (the tutorial's
//! lazy update, `O(n²)` per evaluation amortized).
//!
//! The learner stops with [`Conclusion::Converged`] when the
//! longest axis of the search distribution, `σ·√λ_max(C)`, falls below
//! [`CmaEsParams::tol_x`].
//!
//! Every random number comes from the generator passed to `next_update`, the ranking breaks
//! ties by index, and the per-evaluation loop is allocation-free (buffers sized at
//! construction): same seed, same bits.
//!
//! ```
//! use nac_algo::{CmaEs, CmaEsParams, Conclusion, Learner, Pcg64};
//! use nac_env::{BlackBox, TestFunction};
//! let env = BlackBox::new(TestFunction::Sphere, 4).unwrap();
//! let params = CmaEsParams { sigma0: 0.5, ..CmaEsParams::default() };
//! let mut cma = CmaEs::new(params, &env, &[1.0; 4]).unwrap();
//! let mut rng = Pcg64::new(1, 1);
//! let mut conclusion = None;
//! while conclusion.is_none() {
//!     conclusion = cma.next_update(&env, &mut rng, usize::MAX).unwrap().conclusion;
//! }
//! assert_eq!(conclusion, Some(Conclusion::Converged));
//! assert!(env.value(cma.mean()) < 1e-20);
//! ```

use crate::error::{AlgoError, check_positive};
use crate::learner::{Conclusion, Iteration, Learner, Progress, UpdateReport, check_env_dims};
use crate::power::{EpisodeBuffers, check_max_episode_steps, episode_return};
use nac_env::Environment;
use nac_linalg::{Matrix, norm2, symmetric_eigen};
use nac_policy::{GaussianParameters, SigmaMode};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// Hyperparameters of [`CmaEs`], checked by [`CmaEs::new`]. `None` fields take the tutorial's
/// defaults from the dimension `n` of the search space.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CmaEsParams {
    /// The initial step size `σ₀ > 0` (the tutorial: about a quarter to a third of the
    /// range in which the optimum is expected).
    pub sigma0: f64,
    /// The population size `λ ≥ 2`; `None`: `4 + ⌊3 ln n⌋`.
    pub population: Option<usize>,
    /// The number of parents `μ ∈ [1, λ]`; `None`: `⌊λ/2⌋`.
    pub parents: Option<usize>,
    /// The run has converged when `σ·√λ_max(C) < tol_x` (> 0).
    pub tol_x: f64,
    /// Generations between eigendecompositions of `C`; `None`: the tutorial's lazy rule
    /// (module docs).
    pub eigen_interval: Option<usize>,
    /// The longest episode (steps per evaluation, ≥ 1): an evaluation stops at a termination,
    /// a truncation or this many steps.
    pub max_episode_steps: usize,
}

impl Default for CmaEsParams {
    /// `σ₀ = 0.3`, the tutorial's λ, μ and eigendecomposition interval, `tol_x = 1e-12`,
    /// episodes of at most 10⁶ steps.
    fn default() -> Self {
        Self {
            sigma0: 0.3,
            population: None,
            parents: None,
            tol_x: 1e-12,
            eigen_interval: None,
            max_episode_steps: 1_000_000,
        }
    }
}

impl CmaEsParams {
    /// The tutorial's default population `4 + ⌊3 ln n⌋`.
    pub fn default_population(n: usize) -> usize {
        4 + (3.0 * (n as f64).ln()).floor() as usize
    }
}

/// What one CMA-ES generation did.
#[derive(Debug, Clone, PartialEq)]
pub struct CmaEsUpdate {
    /// Generations so far, this one included.
    pub generation: usize,
    /// The mean return of the generation's `λ` evaluations.
    pub mean_return: f64,
    /// The best return of the generation.
    pub best_return: f64,
    /// `‖m_new − m_old‖`.
    pub mean_step: f64,
    /// The step size `σ` after the update.
    pub sigma: f64,
    /// `√(λ_max(C)/λ_min(C))` at the last decomposition (the axis ratio).
    pub axis_ratio: f64,
    /// Evaluations (episodes) so far.
    pub evaluations: usize,
}

impl UpdateReport for CmaEsUpdate {
    /// `‖Δm‖`.
    fn step_norm(&self) -> Option<f64> {
        Some(self.mean_step)
    }
    /// The generation's mean return.
    fn estimated_j(&self) -> Option<f64> {
        Some(self.mean_return)
    }
}

/// A deliberately broken update, for the tests that show a check can fail.
#[cfg(test)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum CmaFault {
    /// `c_μ = 0`: the rank-one update alone.
    NoRankMu,
    /// `‖p_σ‖` compared with `n = E‖N(0,I)‖²` instead of `E‖N(0,I)‖ ≈ √n`.
    SquaredNormReference,
    /// `C` is kept diagonal (a separable update).
    Separable,
}

/// CMA-ES over a parameter vector that is an environment's action (module docs).
///
/// [`Learner::policy`] is the search distribution's diagonal marginal as a
/// [`GaussianParameters`] (mean `m`, σ fixed at `σ√C_ii`), so every parameter-space learner
/// exposes its current mean the same way.
#[derive(Debug, Clone)]
pub struct CmaEs {
    params: CmaEsParams,
    n: usize,
    lambda: usize,
    mu: usize,
    weights: Vec<f64>,
    mu_eff: f64,
    c_sigma: f64,
    d_sigma: f64,
    c_c: f64,
    c_1: f64,
    c_mu: f64,
    chi_n: f64,
    eigen_every: usize,
    mean: Vec<f64>,
    sigma: f64,
    /// `C`, row-major `n × n`.
    c: Vec<f64>,
    /// `B`, row-major (columns the eigenvectors).
    b: Vec<f64>,
    /// `D`, the square roots of the eigenvalues.
    d: Vec<f64>,
    p_sigma: Vec<f64>,
    p_c: Vec<f64>,
    // per-generation buffers
    z: Vec<f64>,
    y: Vec<f64>,
    x: Vec<f64>,
    returns: Vec<f64>,
    order: Vec<usize>,
    y_w: Vec<f64>,
    tmp: Vec<f64>,
    episode: EpisodeBuffers,
    policy: GaussianParameters,
    policy_sigma: Vec<f64>,
    generations: usize,
    since_eigen: usize,
    steps: usize,
    evaluations: usize,
    #[cfg(test)]
    fault: Option<CmaFault>,
}

impl CmaEs {
    /// CMA-ES on `env` (action dimension `n ≥ 1`) from the mean `x0`, with the tutorial's
    /// constants for `n` and `params`' overrides.
    ///
    /// Errors: [`AlgoError::InvalidHyperparameter`] naming `sigma0`, `tol_x`, `population`,
    /// `parents`, `eigen_interval` or `max_episode_steps`; [`AlgoError::DimensionMismatch`]
    /// when `x0` does not have the environment's action dimension; a non-finite `x0`
    /// ([`AlgoError::NonFinite`]).
    pub fn new<E: Environment + ?Sized>(params: CmaEsParams, env: &E, x0: &[f64]) -> Result<Self, AlgoError> {
        check_positive("sigma0", params.sigma0)?;
        check_positive("tol_x", params.tol_x)?;
        check_max_episode_steps(params.max_episode_steps)?;
        let n = env.action_dim();
        crate::error::check_dim("initial mean x0 vs environment action dimension", n, x0.len())?;
        if n == 0 {
            return Err(AlgoError::InvalidHyperparameter {
                name: "x0",
                reason: "the search space needs at least one dimension".into(),
            });
        }
        if x0.iter().any(|v| !v.is_finite()) {
            return Err(AlgoError::NonFinite { what: "initial mean x0" });
        }
        let lambda = params.population.unwrap_or_else(|| CmaEsParams::default_population(n));
        if lambda < 2 {
            return Err(AlgoError::InvalidHyperparameter {
                name: "population",
                reason: format!("must be at least 2, got {lambda:?}"),
            });
        }
        let mu = params.parents.unwrap_or(lambda / 2);
        if mu == 0 || mu > lambda {
            return Err(AlgoError::InvalidHyperparameter {
                name: "parents",
                reason: format!("must lie in [1, population = {lambda}], got {mu:?}"),
            });
        }
        if params.eigen_interval == Some(0) {
            return Err(AlgoError::InvalidHyperparameter {
                name: "eigen_interval",
                reason: "must be at least 1".into(),
            });
        }
        let nf = n as f64;
        let raw: Vec<f64> = (1..=mu).map(|i| ((lambda as f64 + 1.0) / 2.0).ln() - (i as f64).ln()).collect();
        // with μ > λ/2 the raw weights of the last parents are ≤ 0: keep them non-negative
        let raw: Vec<f64> = raw.iter().map(|w| w.max(0.0)).collect();
        let total: f64 = raw.iter().sum();
        let weights: Vec<f64> =
            if total > 0.0 { raw.iter().map(|w| w / total).collect() } else { vec![1.0 / mu as f64; mu] };
        let mu_eff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let c_sigma = (mu_eff + 2.0) / (nf + mu_eff + 5.0);
        let d_sigma = 1.0 + 2.0 * (((mu_eff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + c_sigma;
        let c_c = (4.0 + mu_eff / nf) / (nf + 4.0 + 2.0 * mu_eff / nf);
        let c_1 = 2.0 / ((nf + 1.3).powi(2) + mu_eff);
        let c_mu = (1.0 - c_1).min(2.0 * (mu_eff - 2.0 + 1.0 / mu_eff) / ((nf + 2.0).powi(2) + mu_eff));
        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        let eigen_every = params
            .eigen_interval
            .unwrap_or_else(|| ((1.0 / ((c_1 + c_mu) * nf * 10.0)).floor() as usize).max(1));
        let mut identity = vec![0.0; n * n];
        for i in 0..n {
            identity[i * n + i] = 1.0;
        }
        let policy_sigma = vec![params.sigma0; n];
        let policy = GaussianParameters::new(env.state_dim().max(1), x0, &policy_sigma, SigmaMode::Fixed)?;
        Ok(Self {
            params,
            n,
            lambda,
            mu,
            weights,
            mu_eff,
            c_sigma,
            d_sigma,
            c_c,
            c_1,
            c_mu,
            chi_n,
            eigen_every,
            mean: x0.to_vec(),
            sigma: params.sigma0,
            c: identity.clone(),
            b: identity,
            d: vec![1.0; n],
            p_sigma: vec![0.0; n],
            p_c: vec![0.0; n],
            z: vec![0.0; n],
            y: vec![0.0; lambda * n],
            x: vec![0.0; n],
            returns: vec![0.0; lambda],
            order: (0..lambda).collect(),
            y_w: vec![0.0; n],
            tmp: vec![0.0; n],
            episode: EpisodeBuffers::new(env),
            policy,
            policy_sigma,
            generations: 0,
            since_eigen: 0,
            steps: 0,
            evaluations: 0,
            #[cfg(test)]
            fault: None,
        })
    }

    #[cfg(test)]
    pub(crate) fn inject(&mut self, fault: CmaFault) {
        self.fault = Some(fault);
        match fault {
            CmaFault::NoRankMu => self.c_mu = 0.0,
            CmaFault::SquaredNormReference => self.chi_n = self.n as f64,
            CmaFault::Separable => {}
        }
    }

    /// The current mean `m` of the search distribution.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// The current step size `σ`.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// The covariance matrix `C` (row-major `n × n`; the distribution is `N(m, σ²C)`).
    pub fn covariance(&self) -> &[f64] {
        &self.c
    }

    /// The population size `λ`.
    pub fn population(&self) -> usize {
        self.lambda
    }

    /// The number of parents `μ`.
    pub fn parents(&self) -> usize {
        self.mu
    }

    /// The recombination weights `w_1 ≥ … ≥ w_μ > 0` (sum 1).
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// The variance-effective selection mass `μ_eff = 1/Σ w_i²`.
    pub fn mu_eff(&self) -> f64 {
        self.mu_eff
    }

    /// Evaluations (episodes) so far.
    pub fn evaluations(&self) -> usize {
        self.evaluations
    }

    /// The hyperparameters.
    pub fn params(&self) -> &CmaEsParams {
        &self.params
    }

    /// `σ·√λ_max(C)` at the last decomposition: the longest axis of the search distribution.
    pub fn longest_axis(&self) -> f64 {
        self.sigma * self.d.iter().fold(0.0f64, |a, &v| a.max(v))
    }

    /// Re-decomposes `C = B D² Bᵀ`.
    fn decompose(&mut self) -> Result<(), AlgoError> {
        let n = self.n;
        let c = Matrix::from_row_major(n, n, self.c.clone())?;
        let e = symmetric_eigen(&c)?;
        if e.values[0] <= 0.0 {
            return Err(AlgoError::Diverged {
                reason: format!("CMA-ES covariance lost positive definiteness (λ_min = {:e})", e.values[0]),
            });
        }
        self.b.copy_from_slice(e.vectors.as_slice());
        for (d, v) in self.d.iter_mut().zip(&e.values) {
            *d = v.sqrt();
        }
        Ok(())
    }
}

impl<E: Environment + ?Sized> Learner<E> for CmaEs {
    type Policy = GaussianParameters;
    type Update = CmaEsUpdate;

    /// One generation: `λ` evaluations (the step allowance is not checked mid-generation),
    /// then the updates of the module docs.
    ///
    /// Errors: the environment's dimensions differ from construction
    /// ([`AlgoError::DimensionMismatch`]); a non-finite reward, return or next state
    /// ([`AlgoError::NonFinite`]; nothing is updated then); a covariance that lost positive
    /// definiteness ([`AlgoError::Diverged`]).
    fn next_update<R: Rng + ?Sized>(
        &mut self,
        env: &E,
        rng: &mut R,
        _max_steps: usize,
    ) -> Result<Iteration<CmaEsUpdate>, AlgoError> {
        let n = self.n;
        check_env_dims(env, self.episode.state_dim(), n)?;
        // sample and evaluate
        let mut steps = 0;
        for k in 0..self.lambda {
            for z in self.z.iter_mut() {
                *z = StandardNormal.sample(rng);
            }
            let yk = &mut self.y[k * n..(k + 1) * n];
            for i in 0..n {
                yk[i] = (0..n).map(|j| self.b[i * n + j] * self.d[j] * self.z[j]).sum();
            }
            for i in 0..n {
                self.x[i] = self.mean[i] + self.sigma * yk[i];
            }
            let (ret, len) =
                episode_return(env, rng, &self.x, self.params.max_episode_steps, &mut self.episode)?;
            self.returns[k] = ret;
            steps += len;
        }
        self.steps += steps;
        self.evaluations += self.lambda;
        let returns = &self.returns;
        for (i, o) in self.order.iter_mut().enumerate() {
            *o = i;
        }
        self.order.sort_unstable_by(|&a, &b| returns[b].total_cmp(&returns[a]).then(a.cmp(&b)));
        // recombination
        self.y_w.fill(0.0);
        for (w, &k) in self.weights.iter().zip(&self.order) {
            for i in 0..n {
                self.y_w[i] += w * self.y[k * n + i];
            }
        }
        for i in 0..n {
            self.mean[i] += self.sigma * self.y_w[i];
        }
        let mean_step = self.sigma * norm2(&self.y_w);
        // step-size path: C^{-1/2}⟨y⟩_w = B D⁻¹ Bᵀ ⟨y⟩_w
        for j in 0..n {
            self.tmp[j] = (0..n).map(|i| self.b[i * n + j] * self.y_w[i]).sum::<f64>() / self.d[j];
        }
        let cs = (self.c_sigma * (2.0 - self.c_sigma) * self.mu_eff).sqrt();
        for i in 0..n {
            let step: f64 = (0..n).map(|j| self.b[i * n + j] * self.tmp[j]).sum();
            self.p_sigma[i] = (1.0 - self.c_sigma) * self.p_sigma[i] + cs * step;
        }
        let ps_norm = norm2(&self.p_sigma);
        self.sigma *= ((self.c_sigma / self.d_sigma) * (ps_norm / self.chi_n - 1.0)).exp();
        // covariance path and update
        let g = (self.generations + 1) as f64;
        let h_sigma = ps_norm / (1.0 - (1.0 - self.c_sigma).powf(2.0 * g)).sqrt()
            < (1.4 + 2.0 / (n as f64 + 1.0)) * self.chi_n;
        let cc = (self.c_c * (2.0 - self.c_c) * self.mu_eff).sqrt();
        for i in 0..n {
            self.p_c[i] = (1.0 - self.c_c) * self.p_c[i] + if h_sigma { cc * self.y_w[i] } else { 0.0 };
        }
        let delta = if h_sigma { 0.0 } else { self.c_c * (2.0 - self.c_c) };
        let keep = 1.0 + self.c_1 * delta - self.c_1 - self.c_mu;
        for i in 0..n {
            for j in 0..=i {
                let mut rank_mu = 0.0;
                for (w, &k) in self.weights.iter().zip(&self.order) {
                    rank_mu += w * self.y[k * n + i] * self.y[k * n + j];
                }
                let v = keep * self.c[i * n + j] + self.c_1 * self.p_c[i] * self.p_c[j] + self.c_mu * rank_mu;
                self.c[i * n + j] = v;
                self.c[j * n + i] = v;
            }
        }
        #[cfg(test)]
        if self.fault == Some(CmaFault::Separable) {
            for i in 0..n {
                for j in 0..n {
                    if i != j {
                        self.c[i * n + j] = 0.0;
                    }
                }
            }
        }
        if !self.sigma.is_finite() || self.c.iter().any(|v| !v.is_finite()) {
            return Err(AlgoError::NonFinite { what: "CMA-ES step size or covariance" });
        }
        self.generations += 1;
        self.since_eigen += 1;
        if self.since_eigen >= self.eigen_every {
            self.since_eigen = 0;
            self.decompose()?;
        }
        // the policy: the diagonal marginal
        for i in 0..n {
            self.policy_sigma[i] =
                (self.sigma * self.c[i * n + i].sqrt()).clamp(nac_policy::MIN_SIGMA, nac_policy::MAX_SIGMA);
        }
        self.policy.set_mean(&self.mean)?;
        self.policy.set_sigmas(&self.policy_sigma)?;
        let (dmin, dmax) = self.d.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
        let best_return = self.returns[self.order[0]];
        let mean_return = self.returns.iter().sum::<f64>() / self.lambda as f64;
        let update = CmaEsUpdate {
            generation: self.generations,
            mean_return,
            best_return,
            mean_step,
            sigma: self.sigma,
            axis_ratio: dmax / dmin,
            evaluations: self.evaluations,
        };
        let conclusion = (self.longest_axis() < self.params.tol_x).then_some(Conclusion::Converged);
        Ok(Iteration { update: Some(update), conclusion })
    }

    fn progress(&self) -> Progress {
        Progress { steps: self.steps, updates: self.generations }
    }

    fn policy(&self) -> &GaussianParameters {
        &self.policy
    }
}

#[cfg(test)]
mod tests;
