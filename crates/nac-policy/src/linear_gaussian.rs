//! The linear-Gaussian policy `u ~ N(Kx, diag σ²)` with three parameterizations of σ.

use crate::error::{check_finite, check_len, invalid};
use crate::{Policy, PolicyError};
use rand_distr::{Distribution, StandardNormal};

/// `σ_min = 0.1` of NC-2008's cart-pole policy `σ = 0.1 + 1/(1 + e^η)`.
pub const NC2008_SIGMA_MIN: f64 = 0.1;

/// Default bound `|η| ≤ η_max = 5` of the [bounded](SigmaParam::Bounded) parameterization.
///
/// With `s = 1/(1 + e^η)`, `σ = σ_min + s` and `dσ/dη = −s(1 − s)`. As `η → ∞`, σ approaches
/// its floor and `dσ/dη → 0`, so the score's η-entry `ψ_η = ψ_σ · dσ/dη` vanishes, the
/// critic's matrix (built from `ψψᵀ`) becomes singular and the natural gradient's
/// `w_η = w_σ/(dσ/dη)` blows up. Bounding `|η| ≤ η_max` keeps
/// `|dσ/dη| ≥ e^{η_max}/(1 + e^{η_max})² ≈ e^{−η_max}`; for `η_max = 5` that is
/// `|dσ/dη| ≥ 6.648·10⁻³`, and σ stays in `[σ_min + 6.693·10⁻³, σ_min + 0.99331]` (for
/// `σ_min = 0.1`: `[0.10669, 1.09331]`). On the cart-pole, `σ = 0.1067` instead of 0.1 costs
/// about 0.15% of `J*` (J grows like σ²), far inside a 1% target, while the η-entry of `F`
/// stays within about two orders of magnitude of the gain entries (at `η_max = 10` it would
/// be seven).
pub const DEFAULT_ETA_MAX: f64 = 5.0;

/// The smallest σ any parameterization admits (σ² and 1/σ² stay finite and normal).
pub const MIN_SIGMA: f64 = 1e-100;

/// The largest σ any parameterization admits.
pub const MAX_SIGMA: f64 = 1e100;

/// The floor [`Policy::project_params`] puts under a [direct](SigmaParam::Direct) σ that a step
/// drove below it (e.g. through zero).
pub const DIRECT_SIGMA_FLOOR: f64 = 1e-6;

/// How the exploration σ of each action is parameterized in θ.
///
/// The oracles' gradients and Fisher matrices are in σ itself; convert with the chain rule
/// `∂J/∂p = (dσ/dp) ∂J/∂σ` and `w_p = w_σ/(dσ/dp)` (see
/// [`LinearGaussian::dsigma_dparam`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum SigmaParam {
    /// `p = σ`, `dσ/dp = 1` (Fig. 1). Admissible: `σ ∈ [MIN_SIGMA, MAX_SIGMA]`; `σ ≤ 0` is a
    /// [`PolicyError::NonPositiveSigma`].
    Direct,
    /// `p = log σ`, `dσ/dp = σ`. Admissible: `p ∈ [ln MIN_SIGMA, ln MAX_SIGMA]`.
    Log,
    /// `σ = σ_min + 1/(1 + e^η)` (NC-2008, `σ_min = 0.1`), `dσ/dη = −s(1 − s)` with
    /// `s = σ − σ_min`. Admissible: `|η| ≤ eta_max` (see [`DEFAULT_ETA_MAX`] for why).
    Bounded {
        /// The floor `σ_min ≥ 0`.
        sigma_min: f64,
        /// The bound `η_max > 0` on `|η|`.
        eta_max: f64,
    },
}

/// `1/(1 + e^η)` without overflow.
#[inline]
fn logistic_neg(eta: f64) -> f64 {
    if eta > 0.0 {
        let t = (-eta).exp();
        t / (1.0 + t)
    } else {
        1.0 / (1.0 + eta.exp())
    }
}

impl SigmaParam {
    /// NC-2008's `σ = 0.1 + 1/(1 + e^η)` with `|η| ≤ DEFAULT_ETA_MAX`.
    pub fn nc2008() -> Self {
        SigmaParam::Bounded { sigma_min: NC2008_SIGMA_MIN, eta_max: DEFAULT_ETA_MAX }
    }

    /// Checks the parameterization's own constants (`σ_min ≥ 0` finite, `η_max > 0` finite,
    /// and the admitted σ interval inside `[MIN_SIGMA, MAX_SIGMA]`).
    pub fn validate(&self) -> Result<(), PolicyError> {
        if let SigmaParam::Bounded { sigma_min, eta_max } = *self {
            if !(sigma_min.is_finite() && sigma_min >= 0.0) {
                return Err(invalid("sigma_min", format!("{sigma_min} must be finite and ≥ 0")));
            }
            if !(eta_max.is_finite() && eta_max > 0.0) {
                return Err(invalid("eta_max", format!("{eta_max} must be finite and > 0")));
            }
            let (lo, hi) = self.sigma_range();
            if lo < MIN_SIGMA || hi > MAX_SIGMA {
                return Err(invalid(
                    "sigma_min",
                    format!("admitted sigma range [{lo}, {hi}] leaves [MIN_SIGMA, MAX_SIGMA]"),
                ));
            }
        }
        Ok(())
    }

    /// σ for the parameter value `p`.
    #[inline]
    pub fn sigma(&self, p: f64) -> f64 {
        match *self {
            SigmaParam::Direct => p,
            SigmaParam::Log => p.exp(),
            SigmaParam::Bounded { sigma_min, .. } => sigma_min + logistic_neg(p),
        }
    }

    /// `dσ/dp` at the parameter value `p` (negative for the bounded form).
    #[inline]
    pub fn dsigma_dparam(&self, p: f64) -> f64 {
        match *self {
            SigmaParam::Direct => 1.0,
            SigmaParam::Log => p.exp(),
            SigmaParam::Bounded { .. } => {
                let s = logistic_neg(p);
                -s * (1.0 - s)
            }
        }
    }

    /// The admissible interval of the parameter `p`.
    pub fn param_range(&self) -> (f64, f64) {
        match *self {
            SigmaParam::Direct => (MIN_SIGMA, MAX_SIGMA),
            SigmaParam::Log => (MIN_SIGMA.ln(), MAX_SIGMA.ln()),
            SigmaParam::Bounded { eta_max, .. } => (-eta_max, eta_max),
        }
    }

    /// The admissible interval of σ (the image of [`param_range`](SigmaParam::param_range)).
    pub fn sigma_range(&self) -> (f64, f64) {
        match *self {
            SigmaParam::Direct | SigmaParam::Log => (MIN_SIGMA, MAX_SIGMA),
            SigmaParam::Bounded { sigma_min, eta_max } => {
                (sigma_min + logistic_neg(eta_max), sigma_min + logistic_neg(-eta_max))
            }
        }
    }

    /// The parameter value for σ (the inverse of [`sigma`](SigmaParam::sigma)).
    ///
    /// Errors (with `index = 0`): non-finite σ, `σ ≤ 0`, σ outside
    /// [`sigma_range`](SigmaParam::sigma_range).
    pub fn param(&self, sigma: f64) -> Result<f64, PolicyError> {
        self.param_at(sigma, 0)
    }

    fn param_at(&self, sigma: f64, index: usize) -> Result<f64, PolicyError> {
        if !sigma.is_finite() {
            return Err(PolicyError::NonFinite { what: "sigma", index });
        }
        if sigma <= 0.0 {
            return Err(PolicyError::NonPositiveSigma { index, value: sigma });
        }
        let (lo, hi) = self.sigma_range();
        if !(lo..=hi).contains(&sigma) {
            return Err(PolicyError::OutOfBounds { what: "sigma", index, value: sigma, lo, hi });
        }
        Ok(match *self {
            SigmaParam::Direct => sigma,
            SigmaParam::Log => sigma.ln(),
            SigmaParam::Bounded { sigma_min, eta_max } => {
                let s = sigma - sigma_min;
                ((1.0 - s) / s).ln().clamp(-eta_max, eta_max)
            }
        })
    }

    /// Validates one σ-parameter `p` found at `theta[index]` for action `action`.
    fn check_param(&self, p: f64, index: usize, action: usize) -> Result<(), PolicyError> {
        if !p.is_finite() {
            return Err(PolicyError::NonFinite { what: "theta", index });
        }
        if matches!(self, SigmaParam::Direct) && p <= 0.0 {
            return Err(PolicyError::NonPositiveSigma { index: action, value: p });
        }
        let (lo, hi) = self.param_range();
        if !(lo..=hi).contains(&p) {
            return Err(PolicyError::OutOfBounds { what: "theta", index, value: p, lo, hi });
        }
        Ok(())
    }
}

/// Linear-Gaussian policy `u ~ N(Kx, diag(σ₁², …, σ_m²))` for `x ∈ ℝⁿ`, `u ∈ ℝᵐ`.
///
/// Parameters `θ = [K row 0, …, K row m−1, p_1, …, p_m]` (`vec(K)` row-major, then one
/// σ-parameter per action, `num_params = mn + m`), with `σ_i = σ(p_i)` given by the
/// [`SigmaParam`].
///
/// With `ε = u − Kx`, the score (Eq. 5's compatible features) is
/// `ψ_{K_ij} = ε_i x_j / σ_i²` and `ψ_{p_i} = (ε_i²/σ_i² − 1)/σ_i · dσ_i/dp_i`; the point
/// Fisher is block diagonal per action, `x xᵀ/σ_i²` for row `i` of `K` and
/// `2 (dσ_i/dp_i)² / σ_i²` for `p_i`, with zero gain–σ blocks (odd Gaussian moments).
///
/// σ, `1/σ²`, `dσ/dp` and the log-normalizer are recomputed on [`Policy::set_params`], so the
/// hot path only does `O(mn)` arithmetic.
///
/// ```
/// use nac_policy::{LinearGaussian, Policy, SigmaParam};
/// // Fig. 2: u ~ N(Kx, σ²) with σ = 0.1 + 1/(1 + e^η)
/// let pi = LinearGaussian::new(4, 1, &[5.7, 11.3, -82.1, -21.6], &[0.5], SigmaParam::nc2008())
///     .unwrap();
/// assert_eq!(pi.num_params(), 5);
/// assert!((pi.sigma(0) - 0.5).abs() < 1e-12);
/// let eta = pi.params()[4];
/// assert!((0.1 + 1.0 / (1.0 + eta.exp()) - 0.5).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct LinearGaussian {
    n: usize,
    m: usize,
    param: SigmaParam,
    theta: Vec<f64>,
    sigma: Vec<f64>,
    inv_var: Vec<f64>,
    dsigma: Vec<f64>,
    /// `Σ_i ln σ_i + (m/2) ln 2π`.
    log_norm: f64,
}

impl LinearGaussian {
    /// A policy with gain `k` (row-major `m × n`) and standard deviations `sigma` (σ itself,
    /// length `m`, converted to the parameterization `param`).
    ///
    /// Errors: `n = 0` or `m = 0` or an invalid `param` ([`PolicyError::InvalidArgument`]);
    /// wrong lengths ([`PolicyError::WrongLength`], `what = "gain"` / `"sigma"`); non-finite
    /// entries; `σ_i ≤ 0` ([`PolicyError::NonPositiveSigma`]); σ outside the parameterization's
    /// [`sigma_range`](SigmaParam::sigma_range) ([`PolicyError::OutOfBounds`]).
    pub fn new(n: usize, m: usize, k: &[f64], sigma: &[f64], param: SigmaParam) -> Result<Self, PolicyError> {
        Self::check_shape(n, m, param)?;
        check_len("gain", k, m * n)?;
        check_finite("gain", k)?;
        check_len("sigma", sigma, m)?;
        let mut theta = Vec::with_capacity(m * n + m);
        theta.extend_from_slice(k);
        for (i, &s) in sigma.iter().enumerate() {
            theta.push(param.param_at(s, i)?);
        }
        Self::from_params(n, m, &theta, param)
    }

    /// A policy from a full parameter vector θ (layout as in the type's docs).
    ///
    /// Errors as for [`Policy::set_params`], plus invalid shapes or `param`.
    pub fn from_params(n: usize, m: usize, theta: &[f64], param: SigmaParam) -> Result<Self, PolicyError> {
        Self::check_shape(n, m, param)?;
        let mut pi = Self {
            n,
            m,
            param,
            theta: vec![0.0; m * n + m],
            sigma: vec![1.0; m],
            inv_var: vec![1.0; m],
            dsigma: vec![1.0; m],
            log_norm: 0.0,
        };
        pi.set_params(theta)?;
        Ok(pi)
    }

    fn check_shape(n: usize, m: usize, param: SigmaParam) -> Result<(), PolicyError> {
        if n == 0 {
            return Err(invalid("n", "state dimension must be at least 1"));
        }
        if m == 0 {
            return Err(invalid("m", "action dimension must be at least 1"));
        }
        if n.checked_add(1).and_then(|t| t.checked_mul(m)).is_none() {
            return Err(invalid("n", "m·(n+1) overflows usize"));
        }
        param.validate()
    }

    /// The gain `K`, row-major `m × n` (the first `mn` entries of θ).
    pub fn gain(&self) -> &[f64] {
        &self.theta[..self.m * self.n]
    }

    /// `σ_i`, the standard deviation of action `i`.
    ///
    /// # Panics
    ///
    /// When `i ≥ m` (an accessor, indexed like a slice).
    pub fn sigma(&self, i: usize) -> f64 {
        assert!(i < self.m, "LinearGaussian::sigma: action {i} out of range for m = {}", self.m);
        self.sigma[i]
    }

    /// Writes `σ_1, …, σ_m` into `out` (length `m`).
    ///
    /// # Panics
    ///
    /// When `out.len() != m`.
    pub fn sigmas(&self, out: &mut [f64]) {
        assert!(
            out.len() == self.m,
            "LinearGaussian::sigmas: output buffer must have length m = {}, got {}",
            self.m,
            out.len()
        );
        out.copy_from_slice(&self.sigma);
    }

    /// `dσ_i/dp_i` at the current θ, for the chain rule `w_p = w_σ / (dσ/dp)` and
    /// `∂J/∂p = (dσ/dp) ∂J/∂σ`.
    ///
    /// # Panics
    ///
    /// When `i ≥ m` (an accessor, indexed like a slice).
    pub fn dsigma_dparam(&self, i: usize) -> f64 {
        assert!(i < self.m, "LinearGaussian::dsigma_dparam: action {i} out of range for m = {}", self.m);
        self.dsigma[i]
    }

    /// The σ parameterization.
    pub fn sigma_param(&self) -> SigmaParam {
        self.param
    }

    /// Writes the mean `Kx` into `out` (length `m`).
    pub fn mean(&self, x: &[f64], out: &mut [f64]) {
        debug_assert_eq!(out.len(), self.m);
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.mean_i(x, i);
        }
    }

    #[inline]
    fn mean_i(&self, x: &[f64], i: usize) -> f64 {
        let row = &self.theta[i * self.n..(i + 1) * self.n];
        row.iter().zip(x).map(|(k, x)| k * x).sum()
    }
}

impl Policy for LinearGaussian {
    fn linear_gain(&self) -> Option<&[f64]> {
        Some(self.gain())
    }
    fn state_dim(&self) -> usize {
        self.n
    }
    fn action_dim(&self) -> usize {
        self.m
    }
    fn num_params(&self) -> usize {
        self.theta.len()
    }
    fn params(&self) -> &[f64] {
        &self.theta
    }

    /// Errors: wrong length; non-finite entry (`what = "theta"`, index into θ); a direct σ
    /// `≤ 0` ([`PolicyError::NonPositiveSigma`], index = action); a σ-parameter outside
    /// [`SigmaParam::param_range`] (e.g. `|η| > η_max`: [`PolicyError::OutOfBounds`], index
    /// into θ). Unchanged on error.
    fn set_params(&mut self, theta: &[f64]) -> Result<(), PolicyError> {
        let (n, m) = (self.n, self.m);
        check_len("theta", theta, m * n + m)?;
        check_finite("theta", theta)?;
        for i in 0..m {
            self.param.check_param(theta[m * n + i], m * n + i, i)?;
        }
        self.theta.copy_from_slice(theta);
        self.log_norm = 0.5 * m as f64 * (2.0 * std::f64::consts::PI).ln();
        for i in 0..m {
            let p = theta[m * n + i];
            let s = self.param.sigma(p);
            self.sigma[i] = s;
            self.inv_var[i] = 1.0 / (s * s);
            self.dsigma[i] = self.param.dsigma_dparam(p);
            self.log_norm += s.ln();
        }
        Ok(())
    }

    fn sample<R: rand::Rng + ?Sized>(&self, x: &[f64], rng: &mut R, u: &mut [f64]) {
        debug_assert_eq!(x.len(), self.n);
        debug_assert_eq!(u.len(), self.m);
        // a single input over a small state (the cart-pole, the paper's LQRs) gets
        // unrolled code: the same sums in the same order, so the same bits
        if let (1, Ok(x), [u0]) = (self.m, <&[f64; 4]>::try_from(x), &mut *u) {
            let z: f64 = StandardNormal.sample(rng);
            let k: &[f64; 4] = self.theta[..4].try_into().expect("gain of length n");
            *u0 = k.iter().zip(x).map(|(k, x)| k * x).sum::<f64>() + self.sigma[0] * z;
            return;
        }
        for (i, ui) in u.iter_mut().enumerate() {
            let z: f64 = StandardNormal.sample(rng);
            *ui = self.mean_i(x, i) + self.sigma[i] * z;
        }
    }

    fn log_prob(&self, x: &[f64], u: &[f64]) -> f64 {
        debug_assert_eq!(x.len(), self.n);
        debug_assert_eq!(u.len(), self.m);
        let mut q = 0.0;
        for (i, &ui) in u.iter().enumerate() {
            let e = ui - self.mean_i(x, i);
            q += e * e * self.inv_var[i];
        }
        -0.5 * q - self.log_norm
    }

    fn score(&self, x: &[f64], u: &[f64], psi: &mut [f64]) {
        let (n, m) = (self.n, self.m);
        debug_assert_eq!(x.len(), n);
        debug_assert_eq!(u.len(), m);
        debug_assert_eq!(psi.len(), m * n + m);
        if let (1, Ok(x), [u0], Ok(psi)) =
            (m, <&[f64; 4]>::try_from(x), u, <&mut [f64; 5]>::try_from(&mut *psi))
        {
            // the unrolled single-input form of the loop below (same operations, same order)
            let k: &[f64; 4] = self.theta[..4].try_into().expect("gain of length n");
            let e = u0 - k.iter().zip(x).map(|(k, x)| k * x).sum::<f64>();
            let c = e * self.inv_var[0];
            for j in 0..4 {
                psi[j] = c * x[j];
            }
            psi[4] = (e * c - 1.0) / self.sigma[0] * self.dsigma[0];
            return;
        }
        for i in 0..m {
            let e = u[i] - self.mean_i(x, i);
            let c = e * self.inv_var[i];
            for (p, &xj) in psi[i * n..(i + 1) * n].iter_mut().zip(x) {
                *p = c * xj;
            }
            psi[m * n + i] = (e * c - 1.0) / self.sigma[i] * self.dsigma[i];
        }
    }

    /// `m(m − 1)/2` features: with several inputs, the advantage of a quadratic Q-function
    /// (every LQR) contains the cross terms `ε_iε_j` (`i < j`, `ε = u − Kx`) of a coupled
    /// `H_uu`, which no compatible feature spans (the scores hold `ε_i x` and `ε_i² − σ_i²`).
    fn num_advantage_residuals(&self) -> usize {
        self.m * (self.m - 1) / 2
    }

    /// `χ_ij = ε_iε_j/(σ_iσ_j)` for `i < j` in row order: mean zero, and uncorrelated with
    /// every score entry (odd or mixed moments of independent Gaussians).
    fn advantage_residuals(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        let m = self.m;
        debug_assert_eq!(out.len(), m * (m - 1) / 2);
        let mut k = 0;
        for i in 0..m {
            let ei = (u[i] - self.mean_i(x, i)) / self.sigma[i];
            for j in i + 1..m {
                out[k] = ei * (u[j] - self.mean_i(x, j)) / self.sigma[j];
                k += 1;
            }
        }
    }

    fn all_action_fisher(&self, x: &[f64], out: &mut [f64]) {
        let (n, m) = (self.n, self.m);
        let p = m * n + m;
        debug_assert_eq!(x.len(), n);
        debug_assert_eq!(out.len(), p * p);
        out.fill(0.0);
        for i in 0..m {
            let iv = self.inv_var[i];
            for j in 0..n {
                let row = (i * n + j) * p + i * n;
                for (o, &xk) in out[row..row + n].iter_mut().zip(x) {
                    *o = x[j] * xk * iv;
                }
            }
            let d = self.dsigma[i];
            out[(m * n + i) * p + m * n + i] = 2.0 * d * d * iv;
        }
    }

    /// Clamps each σ-parameter into [`SigmaParam::param_range`] (for
    /// [`SigmaParam::Direct`], the lower end is [`DIRECT_SIGMA_FLOOR`] instead, so a step
    /// through zero lands on a tiny valid σ). The gain and non-finite entries are untouched.
    fn project_params(&self, theta: &mut [f64]) -> bool {
        let mn = self.m * self.n;
        if theta.len() != mn + self.m {
            return false;
        }
        let (mut lo, hi) = self.param.param_range();
        if matches!(self.param, SigmaParam::Direct) {
            lo = DIRECT_SIGMA_FLOOR;
        }
        let mut changed = false;
        for p in &mut theta[mn..] {
            if p.is_finite() && !(lo..=hi).contains(p) {
                *p = p.clamp(lo, hi);
                changed = true;
            }
        }
        changed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::*;
    use proptest::prelude::*;
    use rand_pcg::Pcg64;

    const PARAMS: [SigmaParam; 3] = [
        SigmaParam::Direct,
        SigmaParam::Log,
        SigmaParam::Bounded { sigma_min: NC2008_SIGMA_MIN, eta_max: DEFAULT_ETA_MAX },
    ];

    proptest! {
        /// The unrolled single-input, four-state `sample` and `score` give the bits of the
        /// general loops (written out here as the reference), for every σ-parameterization.
        #[test]
        fn unrolled_single_input_path_gives_the_general_bits(
            k in proptest::collection::vec(-3.0f64..3.0, 4),
            x in proptest::collection::vec(-2.0f64..2.0, 4),
            sigma in 0.2f64..1.0,
            seed in 0u64..1000,
        ) {
            use rand::SeedableRng;
            for param in PARAMS {
                let pi = LinearGaussian::new(4, 1, &k, &[sigma], param).unwrap();
                let mut rng = Pcg64::seed_from_u64(seed);
                let mut reference_rng = rng.clone();
                let mut u = [0.0];
                pi.sample(&x, &mut rng, &mut u);
                let z: f64 = StandardNormal.sample(&mut reference_rng);
                let mean: f64 = k.iter().zip(&x).map(|(k, x)| k * x).sum();
                prop_assert_eq!(u[0].to_bits(), (mean + pi.sigma[0] * z).to_bits());
                let mut psi = [0.0; 5];
                pi.score(&x, &u, &mut psi);
                let e = u[0] - mean;
                let c = e * pi.inv_var[0];
                let mut want: Vec<f64> = x.iter().map(|xj| c * xj).collect();
                want.push((e * c - 1.0) / pi.sigma[0] * pi.dsigma[0]);
                prop_assert_eq!(psi.map(f64::to_bits).to_vec(), want.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
            }
        }
    }

    /// A σ-parameter value well inside the admissible set, from `t ∈ [0, 1]`.
    fn param_value(param: SigmaParam, t: f64) -> f64 {
        match param {
            SigmaParam::Direct => 0.2 + 2.8 * t,
            SigmaParam::Log => -1.5 + 2.5 * t,
            SigmaParam::Bounded { eta_max, .. } => (2.0 * t - 1.0) * (eta_max - 0.01),
        }
    }

    /// A policy (any n ≤ 3, m ≤ 3, each parameterization), a state and a standardized noise.
    fn case() -> impl Strategy<Value = (LinearGaussian, Vec<f64>, Vec<f64>)> {
        (1usize..4, 1usize..4, 0usize..3).prop_flat_map(|(n, m, which)| {
            (
                proptest::collection::vec(-2.0f64..2.0, m * n),
                proptest::collection::vec(0.0f64..1.0, m),
                proptest::collection::vec(-2.0f64..2.0, n),
                proptest::collection::vec(-3.0f64..3.0, m),
            )
                .prop_map(move |(k, t, x, z)| {
                    let param = PARAMS[which];
                    let mut theta = k;
                    theta.extend(t.iter().map(|&t| param_value(param, t)));
                    (LinearGaussian::from_params(n, m, &theta, param).unwrap(), x, z)
                })
        })
    }

    /// `u = Kx + σ ∘ z`.
    fn action(pi: &LinearGaussian, x: &[f64], z: &[f64]) -> Vec<f64> {
        let mut u = vec![0.0; pi.action_dim()];
        pi.mean(x, &mut u);
        for i in 0..u.len() {
            u[i] += pi.sigma(i) * z[i];
        }
        u
    }

    /// `E_{u~π(·|x)}[f(u)]` by the tensor-product 3-point Gauss–Hermite rule (nodes 0, ±√3,
    /// weights 2/3, 1/6, 1/6), exact for polynomials of degree ≤ 5 in each `ε_i`. Every entry of
    /// ψ, ψψᵀ and ∇² log π is such a polynomial (degree ≤ 4), so this is an exact expectation.
    fn gauss_hermite(
        pi: &LinearGaussian,
        x: &[f64],
        len: usize,
        mut f: impl FnMut(&[f64], &mut [f64]),
    ) -> Vec<f64> {
        let nodes = [(0.0, 2.0 / 3.0), (3f64.sqrt(), 1.0 / 6.0), (-(3f64.sqrt()), 1.0 / 6.0)];
        let m = pi.action_dim();
        let (mut acc, mut buf) = (vec![0.0; len], vec![0.0; len]);
        let mut z = vec![0.0; m];
        for idx in 0..3usize.pow(m as u32) {
            let (mut rest, mut w) = (idx, 1.0);
            for zi in z.iter_mut() {
                let (node, weight) = nodes[rest % 3];
                rest /= 3;
                *zi = node;
                w *= weight;
            }
            f(&action(pi, x, &z), &mut buf);
            for (a, b) in acc.iter_mut().zip(&buf) {
                *a += w * b;
            }
        }
        acc
    }

    fn fisher(pi: &LinearGaussian, x: &[f64]) -> Vec<f64> {
        let p = pi.num_params();
        let mut f = vec![0.0; p * p];
        pi.all_action_fisher(x, &mut f);
        f
    }

    proptest! {
        #[test]
        fn score_matches_finite_difference((pi, x, z) in case()) {
            let u = action(&pi, &x, &z);
            check_score_fd(&pi, &x, &u, 1e-6);
        }

        /// Eq. 8 and Endnote 1's point form, as exact expectations (Gauss–Hermite):
        /// `E[ψ] = 0`, `E[ψψᵀ] = F`, `−E[∇² log π] = F` (Hessian by differences of the score).
        #[test]
        fn exact_expectations((pi, x, _z) in case()) {
            let p = pi.num_params();
            let f = fisher(&pi, &x);
            let scale = f.iter().fold(1.0f64, |a, v| a.max(v.abs()));
            let mean = gauss_hermite(&pi, &x, p, |u, out| pi.score(&x, u, out));
            for (k, m) in mean.iter().enumerate() {
                prop_assert!(m.abs() <= 1e-12 * scale, "E[psi][{}] = {:e}", k, m);
            }
            let mut psi = vec![0.0; p];
            let outer = gauss_hermite(&pi, &x, p * p, |u, out| {
                pi.score(&x, u, &mut psi);
                for a in 0..p {
                    for b in 0..p {
                        out[a * p + b] = psi[a] * psi[b];
                    }
                }
            });
            let hess = gauss_hermite(&pi, &x, p * p, |u, out| {
                out.copy_from_slice(&fd_hessian(&pi, &x, u));
            });
            for i in 0..p * p {
                prop_assert!((outer[i] - f[i]).abs() <= 1e-12 * scale,
                    "E[psi psi^T][{}] = {} vs F = {}", i, outer[i], f[i]);
                prop_assert!((-hess[i] - f[i]).abs() <= 1e-6 * scale,
                    "-E[H][{}] = {} vs F = {}", i, -hess[i], f[i]);
            }
        }

        /// The σ-parameterizations are related by the chain rule: at equal σ,
        /// `ψ_p = ψ_σ · dσ/dp` and `F_pp = (dσ/dp)² F_σσ`, gain entries identical.
        #[test]
        fn parameterizations_obey_the_chain_rule((pi, x, z) in case()) {
            let (n, m) = (pi.state_dim(), pi.action_dim());
            let mut s = vec![0.0; m];
            pi.sigmas(&mut s);
            let direct = LinearGaussian::new(n, m, pi.gain(), &s, SigmaParam::Direct).unwrap();
            let u = action(&pi, &x, &z);
            assert_close(pi.log_prob(&x, &u), direct.log_prob(&x, &u), 1e-12, "log_prob");
            let p = pi.num_params();
            let (mut a, mut b) = (vec![0.0; p], vec![0.0; p]);
            pi.score(&x, &u, &mut a);
            direct.score(&x, &u, &mut b);
            let (fa, fb) = (fisher(&pi, &x), fisher(&direct, &x));
            let jac = |k: usize| if k < m * n { 1.0 } else { pi.dsigma_dparam(k - m * n) };
            for k in 0..p {
                assert_close(a[k], b[k] * jac(k), 1e-12, "score");
                for l in 0..p {
                    assert_close(fa[k * p + l], fb[k * p + l] * jac(k) * jac(l), 1e-12, "fisher");
                }
            }
        }

        /// `dσ/dp` matches a central difference of `σ(p)`, and `param` inverts `sigma`.
        #[test]
        fn dsigma_and_inverse(which in 0usize..3, t in 0.0f64..1.0) {
            let param = PARAMS[which];
            let p = param_value(param, t);
            let h = 1e-6;
            let fd = (param.sigma(p + h) - param.sigma(p - h)) / (2.0 * h);
            assert_close(param.dsigma_dparam(p), fd, 1e-7, "dsigma/dp");
            let back = param.param(param.sigma(p)).unwrap();
            prop_assert!((back - p).abs() <= 1e-9 * (1.0 + p.abs()), "{} vs {}", back, p);
        }
    }

    #[test]
    fn log_prob_known_value_and_normalization() {
        // N(1.5; 2·1, 0.5²): −½(0.5/0.5)² − ln 0.5 − ½ ln 2π
        for param in PARAMS {
            let pi = LinearGaussian::new(1, 1, &[2.0], &[0.5], param).unwrap();
            let want = -0.5 - 0.5f64.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
            assert_close(pi.log_prob(&[1.0], &[1.5]), want, 1e-14, "log_prob");
        }
        // ∫∫ π(u|x) du = 1 for m = 2 (midpoint rule on ±8σ).
        let pi = LinearGaussian::new(2, 2, &[1.0, -1.0, 0.5, 2.0], &[0.3, 1.2], SigmaParam::Log).unwrap();
        let x = [0.4, -0.7];
        let mut mu = [0.0; 2];
        pi.mean(&x, &mut mu);
        let steps = 400;
        let (h0, h1) = (16.0 * 0.3 / steps as f64, 16.0 * 1.2 / steps as f64);
        let mut total = 0.0;
        for a in 0..steps {
            for b in 0..steps {
                let u =
                    [mu[0] - 8.0 * 0.3 + (a as f64 + 0.5) * h0, mu[1] - 8.0 * 1.2 + (b as f64 + 0.5) * h1];
                total += pi.log_prob(&x, &u).exp() * h0 * h1;
            }
        }
        assert!((total - 1.0).abs() < 1e-6, "integral {total}");
    }

    /// Draws from a fixed set of policies (every parameterization, m = 1 and 2).
    fn mc_cases() -> Vec<(LinearGaussian, Vec<f64>)> {
        let mut out = Vec::new();
        for param in PARAMS {
            out.push((LinearGaussian::new(2, 1, &[0.7, -1.3], &[0.4], param).unwrap(), vec![0.8, -0.5]));
            out.push((
                LinearGaussian::new(3, 2, &[1.0, 0.5, -0.2, -0.4, 0.3, 2.0], &[0.8, 0.25], param).unwrap(),
                vec![-1.0, 0.6, 1.5],
            ));
        }
        out
    }

    /// Monte Carlo with fixed seeds: samples have mean Kx and variance σ², the score has mean
    /// zero (Eq. 8) and `E[ψψᵀ] = F` (Endnote 1, point form), each entry within 5 standard
    /// errors estimated from the sample variance (a per-entry false-alarm rate of 6·10⁻⁷). At
    /// N = 40 000 the relative standard error of a gain entry of F is ≈0.7% (Var z² = 2) and of
    /// a σ entry ≈1.9% (Var (z²−1)² = 56), so errors above ≈4% and ≈10% are caught.
    #[test]
    fn monte_carlo_moments() {
        let n_samples = 40_000;
        for (c, (pi, x)) in mc_cases().into_iter().enumerate() {
            let (m, p) = (pi.action_dim(), pi.num_params());
            let mut rng = Pcg64::new(0x5eed_0000 + c as u128, 0x0da3_e39c_b94b_95bd);
            let mut u = vec![0.0; m];
            let mut psi = vec![0.0; p];
            let mut outer = vec![0.0; p * p];
            let (mut mom_u, mut mom_u2) = (MeanSe::new(m), MeanSe::new(m));
            let (mut mom_psi, mut mom_outer) = (MeanSe::new(p), MeanSe::new(p * p));
            let mut mu = vec![0.0; m];
            pi.mean(&x, &mut mu);
            let mut dev = vec![0.0; m];
            for _ in 0..n_samples {
                pi.sample(&x, &mut rng, &mut u);
                pi.score(&x, &u, &mut psi);
                for i in 0..m {
                    dev[i] = (u[i] - mu[i]).powi(2);
                }
                for a in 0..p {
                    for b in 0..p {
                        outer[a * p + b] = psi[a] * psi[b];
                    }
                }
                mom_u.push(&u);
                mom_u2.push(&dev);
                mom_psi.push(&psi);
                mom_outer.push(&outer);
            }
            let var: Vec<f64> = (0..m).map(|i| pi.sigma(i).powi(2)).collect();
            mom_u.assert_matches(&mu, 5.0, 0.0, "E[u]");
            mom_u2.assert_matches(&var, 5.0, 0.0, "E[(u - Kx)^2]");
            mom_psi.assert_matches(&vec![0.0; p], 5.0, 0.0, "E[psi]");
            // Entries that are exactly zero for every sample (σ-row × other action) have zero
            // variance; the absolute slack only covers rounding.
            mom_outer.assert_matches(&fisher(&pi, &x), 5.0, 1e-12, "E[psi psi^T]");
        }
    }

    /// The Monte Carlo check has power: a gain entry of F off by 10%, or the σ entry off by 25%,
    /// is rejected.
    #[test]
    fn monte_carlo_check_rejects_a_wrong_fisher() {
        let (pi, x) = mc_cases().swap_remove(0);
        let p = pi.num_params();
        let mut rng = Pcg64::new(7, 11);
        let (mut u, mut psi, mut outer) = (vec![0.0; 1], vec![0.0; p], vec![0.0; p * p]);
        let mut mom = MeanSe::new(p * p);
        for _ in 0..40_000 {
            pi.sample(&x, &mut rng, &mut u);
            pi.score(&x, &u, &mut psi);
            for a in 0..p {
                for b in 0..p {
                    outer[a * p + b] = psi[a] * psi[b];
                }
            }
            mom.push(&outer);
        }
        let right = fisher(&pi, &x);
        mom.assert_matches(&right, 5.0, 1e-12, "F");
        for (entry, factor) in [(0, 1.1), (p * p - 1, 1.25)] {
            let mut wrong = right.clone();
            wrong[entry] *= factor;
            let caught = std::panic::catch_unwind(|| mom.assert_matches(&wrong, 5.0, 1e-12, "F"));
            assert!(caught.is_err(), "entry {entry} off by {factor} not detected");
        }
    }

    #[test]
    fn invalid_parameters_give_typed_errors() {
        use PolicyError::*;
        let d = SigmaParam::Direct;
        for s in [0.0, -0.3] {
            assert_eq!(
                LinearGaussian::new(1, 2, &[0.0; 2], &[1.0, s], d),
                Err(NonPositiveSigma { index: 1, value: s })
            );
            assert_eq!(
                LinearGaussian::new(1, 1, &[0.0], &[s], SigmaParam::Log),
                Err(NonPositiveSigma { index: 0, value: s })
            );
        }
        assert_eq!(
            LinearGaussian::new(1, 1, &[0.0], &[f64::NAN], d),
            Err(NonFinite { what: "sigma", index: 0 })
        );
        assert_eq!(
            LinearGaussian::new(2, 1, &[0.0, f64::INFINITY], &[1.0], d),
            Err(NonFinite { what: "gain", index: 1 })
        );
        assert_eq!(
            LinearGaussian::new(2, 1, &[0.0; 3], &[1.0], d),
            Err(WrongLength { what: "gain", expected: 2, found: 3 })
        );
        assert_eq!(
            LinearGaussian::new(2, 1, &[0.0; 2], &[1.0, 1.0], d),
            Err(WrongLength { what: "sigma", expected: 1, found: 2 })
        );
        assert!(matches!(LinearGaussian::new(0, 1, &[], &[1.0], d), Err(InvalidArgument { name: "n", .. })));
        assert!(matches!(LinearGaussian::new(1, 0, &[], &[], d), Err(InvalidArgument { name: "m", .. })));
        // Bounded: σ below the floor, or beyond what |η| ≤ η_max admits.
        let b = SigmaParam::nc2008();
        let (lo, hi) = b.sigma_range();
        for s in [0.05, 0.1, 0.105, 1.1, 2.0] {
            assert_eq!(
                LinearGaussian::new(1, 1, &[0.0], &[s], b),
                Err(OutOfBounds { what: "sigma", index: 0, value: s, lo, hi }),
                "sigma = {s}"
            );
        }
        for bad in [
            SigmaParam::Bounded { sigma_min: -0.1, eta_max: 5.0 },
            SigmaParam::Bounded { sigma_min: f64::NAN, eta_max: 5.0 },
        ] {
            assert!(matches!(
                LinearGaussian::new(1, 1, &[0.0], &[0.5], bad),
                Err(InvalidArgument { name: "sigma_min", .. })
            ));
        }
        for eta_max in [0.0, -1.0, f64::INFINITY] {
            assert!(matches!(
                LinearGaussian::new(1, 1, &[0.0], &[0.5], SigmaParam::Bounded { sigma_min: 0.1, eta_max }),
                Err(InvalidArgument { name: "eta_max", .. })
            ));
        }

        // set_params: typed errors, state unchanged.
        let mut pi = LinearGaussian::new(2, 1, &[1.0, 2.0], &[0.5], b).unwrap();
        let before = pi.clone();
        assert_eq!(
            pi.set_params(&[0.0, 0.0, 5.5]),
            Err(OutOfBounds { what: "theta", index: 2, value: 5.5, lo: -5.0, hi: 5.0 })
        );
        assert_eq!(
            pi.set_params(&[0.0, 0.0, -7.0]),
            Err(OutOfBounds { what: "theta", index: 2, value: -7.0, lo: -5.0, hi: 5.0 })
        );
        assert_eq!(pi.set_params(&[0.0, f64::NAN, 0.0]), Err(NonFinite { what: "theta", index: 1 }));
        assert_eq!(pi.set_params(&[0.0, 0.0]), Err(WrongLength { what: "theta", expected: 3, found: 2 }));
        assert_eq!(pi, before);
        let mut pd = LinearGaussian::new(1, 2, &[0.0; 2], &[1.0, 1.0], d).unwrap();
        assert_eq!(pd.set_params(&[0.0, 0.0, 1.0, -0.1]), Err(NonPositiveSigma { index: 1, value: -0.1 }));
        assert_eq!(pd.set_params(&[0.0, 0.0, 1.0, 0.0]), Err(NonPositiveSigma { index: 1, value: 0.0 }));
        assert!(matches!(
            pd.set_params(&[0.0, 0.0, 1.0, 1e-200]),
            Err(OutOfBounds { what: "theta", index: 3, .. })
        ));
        let mut pl = LinearGaussian::new(1, 1, &[0.0], &[1.0], SigmaParam::Log).unwrap();
        assert!(matches!(pl.set_params(&[0.0, 400.0]), Err(OutOfBounds { what: "theta", index: 1, .. })));
        pl.set_params(&[0.3, 0.2]).unwrap();
        assert_close(pl.sigma(0), 0.2f64.exp(), 1e-15, "sigma");
        assert_eq!(pl.gain(), &[0.3]);
    }

    #[test]
    fn default_eta_bound_matches_its_documentation() {
        let b = SigmaParam::nc2008();
        let (lo, hi) = b.sigma_range();
        assert!((lo - 0.10669).abs() < 5e-6 && (hi - 1.09331).abs() < 5e-6, "{lo} {hi}");
        for eta in [-DEFAULT_ETA_MAX, DEFAULT_ETA_MAX] {
            assert!((b.dsigma_dparam(eta).abs() - 6.648e-3).abs() < 5e-7);
        }
        // |dσ/dη| is smallest at the bound: the bound is what keeps ψ_η from vanishing.
        assert!(b.dsigma_dparam(0.0).abs() > b.dsigma_dparam(DEFAULT_ETA_MAX).abs());
        assert!(b.dsigma_dparam(20.0).abs() < 1e-8);
        // Boundary σ values round-trip to the boundary η.
        assert!((b.param(lo).unwrap() - DEFAULT_ETA_MAX).abs() < 1e-9);
        assert!((b.param(hi).unwrap() + DEFAULT_ETA_MAX).abs() < 1e-9);
        assert!(b.param(lo).unwrap() <= DEFAULT_ETA_MAX);
    }

    #[test]
    fn projection() {
        let b = LinearGaussian::new(1, 2, &[3.0, -4.0], &[0.5, 0.5], SigmaParam::nc2008()).unwrap();
        let mut t = [30.0, -40.0, 7.0, -0.5];
        assert!(b.project_params(&mut t));
        assert_eq!(t, [30.0, -40.0, DEFAULT_ETA_MAX, -0.5]);
        assert!(!b.project_params(&mut t));
        let mut t = [0.0, 0.0, -1e9, f64::NAN];
        assert!(b.project_params(&mut t));
        assert_eq!(t[2], -DEFAULT_ETA_MAX);
        assert!(t[3].is_nan());

        let d = LinearGaussian::new(1, 1, &[1.0], &[0.5], SigmaParam::Direct).unwrap();
        let mut t = [1.0, -0.2];
        assert!(d.project_params(&mut t));
        assert_eq!(t, [1.0, DIRECT_SIGMA_FLOOR]);
        let mut q = d.clone();
        q.set_params(&t).unwrap();
        let mut t = [1.0, 0.3];
        assert!(!d.project_params(&mut t));

        let l = LinearGaussian::new(1, 1, &[1.0], &[0.5], SigmaParam::Log).unwrap();
        let mut t = [1.0, -1e4];
        assert!(l.project_params(&mut t));
        assert_eq!(t[1], MIN_SIGMA.ln());
        assert!(!l.project_params(&mut [0.0; 3]), "wrong length is left alone");
    }

    #[test]
    fn fisher_layout() {
        // m = 2, n = 2, θ = [K00, K01, K10, K11, p0, p1]
        let pi = LinearGaussian::new(2, 2, &[0.0; 4], &[0.5, 2.0], SigmaParam::Direct).unwrap();
        let f = fisher(&pi, &[1.0, 3.0]);
        let row = |k: usize| &f[k * 6..(k + 1) * 6];
        assert_eq!(row(0), &[4.0, 12.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(row(1), &[12.0, 36.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(row(2), &[0.0, 0.0, 0.25, 0.75, 0.0, 0.0]);
        assert_eq!(row(3), &[0.0, 0.0, 0.75, 2.25, 0.0, 0.0]);
        assert_eq!(row(4), &[0.0, 0.0, 0.0, 0.0, 8.0, 0.0]);
        assert_eq!(row(5), &[0.0, 0.0, 0.0, 0.0, 0.0, 0.5]);
    }

    fn two_actions() -> LinearGaussian {
        LinearGaussian::new(1, 2, &[1.0, -1.0], &[0.3, 1.2], SigmaParam::Direct).unwrap()
    }

    #[test]
    fn sigma_accessors_in_range() {
        let pi = two_actions();
        assert_eq!((pi.sigma(1), pi.dsigma_dparam(1)), (1.2, 1.0));
        let mut out = [0.0; 2];
        pi.sigmas(&mut out);
        assert_eq!(out, [0.3, 1.2]);
    }

    #[test]
    #[should_panic(expected = "LinearGaussian::sigma: action 2 out of range for m = 2")]
    fn sigma_out_of_range_panics_with_a_message() {
        two_actions().sigma(2);
    }

    #[test]
    #[should_panic(expected = "LinearGaussian::dsigma_dparam: action 5 out of range for m = 2")]
    fn dsigma_dparam_out_of_range_panics_with_a_message() {
        two_actions().dsigma_dparam(5);
    }

    #[test]
    #[should_panic(expected = "LinearGaussian::sigmas: output buffer must have length m = 2, got 3")]
    fn sigmas_with_a_wrong_buffer_panics_with_a_message() {
        two_actions().sigmas(&mut [0.0; 3]);
    }

    #[test]
    fn advantage_residuals_have_mean_zero_and_no_correlation_with_the_score() {
        let pi = LinearGaussian::new(
            2,
            3,
            &[0.3, -0.2, 0.1, 0.5, -0.4, 0.2],
            &[0.5, 0.9, 0.8],
            SigmaParam::nc2008(),
        )
        .unwrap();
        assert_eq!(pi.num_advantage_residuals(), 3);
        let single = LinearGaussian::new(2, 1, &[0.3, -0.2], &[0.5], SigmaParam::Direct).unwrap();
        assert_eq!(single.num_advantage_residuals(), 0);
        let x = [0.7, -1.2];
        let mut rng = Pcg64::new(3, 7);
        let (mut u, mut psi, mut chi) = ([0.0; 3], [0.0; 9], [0.0; 3]);
        let n = 200_000;
        // sums of χ and of χψᵀ, and of their squares for the standard errors
        let (mut s1, mut s2) = (vec![0.0; 3 + 27], vec![0.0; 3 + 27]);
        for _ in 0..n {
            pi.sample(&x, &mut rng, &mut u);
            pi.score(&x, &u, &mut psi);
            pi.advantage_residuals(&x, &u, &mut chi);
            for a in 0..3 {
                s1[a] += chi[a];
                s2[a] += chi[a] * chi[a];
                for b in 0..9 {
                    let v = chi[a] * psi[b];
                    s1[3 + a * 9 + b] += v;
                    s2[3 + a * 9 + b] += v * v;
                }
            }
        }
        let nf = n as f64;
        for k in 0..s1.len() {
            let mean = s1[k] / nf;
            let se = ((s2[k] / nf - mean * mean) / nf).sqrt();
            assert!(mean.abs() <= 4.0 * se, "moment {k}: mean {mean} vs SE {se}");
        }
        // the features are normalized, E[χ²] = 1, so the moments above are compared on the
        // scale of the features themselves (a correlation of 0.01 would be ~4.5 SE)
        assert!((s2[0] / nf - 1.0).abs() < 0.02, "E[χ²] = {}", s2[0] / nf);
    }
}
