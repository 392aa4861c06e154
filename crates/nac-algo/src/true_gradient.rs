//! Exact ("true") gradient ascent on the LQR oracle: the paper's vanilla baseline (Fig. 1,
//! Fig. 2) and its natural-gradient counterpart, plus the learning-rate search of the spec.
//!
//! No sampling happens here. Each update asks the oracle of `nac_env::Lqr` for the exact
//! gradient of the current linear-Gaussian policy `u ~ N(Kx, diag σ²)` and steps
//!
//! - [`AscentKind::Vanilla`]: `θ ← θ + α ∇_θ J` (Eq. 4, the policy-gradient theorem), or
//! - [`AscentKind::Natural`]: `θ ← θ + α F⁻¹∇_θ J` (Eq. 3 and 7, `F` the all-action matrix
//!   of Eq. 6 with the normalized `d^π`).
//!
//! Which objective is ascended is the config's [`normalized`](ExactAscentConfig::normalized)
//! flag: `true` ascends the paper's `J_norm = (1 − γ)J` of Eq. 2 (then the natural direction
//! is the spec's `w = F⁻¹∇J_norm`, the `w` of LSTD-Q and episodic NAC), `false` ascends the
//! unnormalized `J = E Σ_t γ^t r_t` (vanilla `∇J = ∇J_norm/(1 − γ)`, natural `F⁻¹∇J =
//! w/(1 − γ)`). Fig. 1 uses `normalized = true` with `α = 0.025`; the spec's cart-pole rate
//! 0.03 is on the unnormalized `J` (`normalized = false`; ×1/(1 − γ) = ×100 on `J_norm`).
//!
//! The oracle's gradient and natural gradient are in σ itself; the policy's own σ
//! parameterization (`nac_policy::SigmaParam`: direct, log, bounded η) enters through the
//! oracle's chain-rule methods `∂J/∂p = (dσ/dp)∂J/∂σ` and `w_p = w_σ/(dσ/dp)`, with `dσ/dp`
//! from the policy. After each step the parameters are projected into the policy's
//! admissible set ([`nac_policy::Policy::project_params`]: e.g. `|η| ≤ η_max`).

use crate::error::{AlgoError, check_positive};
use nac_env::{EnvError, Lqr, LqrEvaluation};
use nac_linalg::{Matrix, norm2};
use nac_policy::{LinearGaussian, Policy};

/// Which exact direction an [`ExactAscent`] follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum AscentKind {
    /// The vanilla gradient `∇_θ J` (Eq. 4).
    Vanilla,
    /// The natural gradient `F⁻¹∇_θ J` (Eq. 7); undefined at σ = 0.
    Natural,
}

/// Hyperparameters of an [`ExactAscent`], validated once by [`ExactAscent::new`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExactAscentConfig {
    /// Vanilla or natural direction.
    pub kind: AscentKind,
    /// The step size `α > 0` of `θ ← θ + α·direction`.
    pub learning_rate: f64,
    /// `true`: ascend `J_norm = (1 − γ)J` (Eq. 2; Fig. 1's convention); `false`: ascend the
    /// unnormalized `J` (the spec's cart-pole rate 0.03). See the module docs.
    pub normalized: bool,
    /// Budget: a [`run`](ExactAscent::run) stops after this many updates in total (≥ 1).
    pub max_updates: usize,
    /// A run ends [`Converged`](AscentTermination::Converged) after an update whose direction
    /// (in the policy's parameterization, before scaling by `α`) had a Euclidean norm below
    /// this. `0` disables the test.
    pub gradient_tol: f64,
    /// Fig. 1's stopping rule: a run ends [`SigmaBelow`](AscentTermination::SigmaBelow) as
    /// soon as every `σ_i` is below this after an update. `None` disables it.
    pub sigma_stop: Option<f64>,
}

impl ExactAscentConfig {
    /// A config with the given direction and rate, ascending `J_norm`, a budget of 10 000
    /// updates and no convergence or σ stopping test.
    pub fn new(kind: AscentKind, learning_rate: f64) -> Self {
        Self {
            kind,
            learning_rate,
            normalized: true,
            max_updates: 10_000,
            gradient_tol: 0.0,
            sigma_stop: None,
        }
    }

    /// Checks every field: `α > 0` finite, `max_updates ≥ 1`, `gradient_tol ≥ 0` finite,
    /// `sigma_stop > 0` finite when given.
    pub fn validate(&self) -> Result<(), AlgoError> {
        check_positive("learning_rate", self.learning_rate)?;
        if self.max_updates == 0 {
            return Err(AlgoError::InvalidHyperparameter {
                name: "max_updates",
                reason: "must be at least 1".into(),
            });
        }
        if !(self.gradient_tol.is_finite() && self.gradient_tol >= 0.0) {
            return Err(AlgoError::InvalidHyperparameter {
                name: "gradient_tol",
                reason: format!("must be finite and >= 0, got {}", self.gradient_tol),
            });
        }
        if let Some(s) = self.sigma_stop {
            check_positive("sigma_stop", s)?;
        }
        Ok(())
    }
}

/// What one exact update did.
#[derive(Debug, Clone, PartialEq)]
pub struct UpdateInfo {
    /// Number of updates performed so far, this one included (1 after the first).
    pub update: usize,
    /// The unnormalized `J` at the parameters the direction was computed at.
    pub j_before: f64,
    /// The unnormalized `J` after the update; `−∞` if the new gain is not discounted-stable.
    pub j: f64,
    /// `(1 − γ)` times [`j`](Self::j) (Eq. 2).
    pub j_norm: f64,
    /// Euclidean norm of the direction (the gradient or natural gradient of the ascended
    /// objective, in the policy's parameterization) before scaling by `α`.
    pub direction_norm: f64,
    /// The parameters θ after the update (after projection).
    pub theta: Vec<f64>,
    /// σ of each action after the update.
    pub sigma: Vec<f64>,
    /// Whether the projection into the admissible set changed the step.
    pub projected: bool,
}

impl UpdateInfo {
    /// Whether the updated policy is discounted-stable (`J > −∞`).
    pub fn stable(&self) -> bool {
        self.j > f64::NEG_INFINITY
    }
}

/// Why a [`run`](ExactAscent::run) ended.
#[derive(Debug, Clone, PartialEq)]
pub enum AscentTermination {
    /// The update budget `max_updates` was used up.
    Budget,
    /// The direction's norm fell below `gradient_tol`.
    Converged,
    /// Every σ fell below `sigma_stop` (Fig. 1's rule).
    SigmaBelow,
    /// An update left the stable set (`√γ ρ(A + BK) ≥ 1`, `J = −∞`).
    Diverged,
    /// The oracle or the policy refused (e.g. a natural gradient at σ = 0).
    Error(AlgoError),
}

/// The result of a [`run`](ExactAscent::run).
#[derive(Debug, Clone, PartialEq)]
pub struct AscentOutcome {
    /// Why the run ended.
    pub reason: AscentTermination,
    /// Total number of updates performed by the learner.
    pub updates: usize,
    /// The last reported `J` (unnormalized; `−∞` after a divergence; `J` of the initial
    /// policy if no update was made).
    pub j: f64,
    /// The final parameters θ.
    pub theta: Vec<f64>,
}

/// Exact vanilla or natural gradient ascent of a linear-Gaussian policy on an LQR (the
/// paper's "true" gradient baseline; Eq. 3, 4, 7).
///
/// ```
/// use nac_algo::true_gradient::{AscentKind, AscentTermination, ExactAscent, ExactAscentConfig};
/// use nac_env::{Lqr, LqrParams};
/// use nac_linalg::Matrix;
/// use nac_policy::{LinearGaussian, SigmaParam};
/// let one = |v: f64| Matrix::from_diag(&[v]);
/// // Fig. 1: x' = x + u, Q = 0.5, R = 0.05, γ = 0.95, x₀ ~ N(0.3, 1e-4)
/// let mut p = LqrParams::new(one(1.0), one(1.0), one(0.5), one(0.05), 0.95);
/// p.mu0 = Some(vec![0.3]);
/// p.s0 = Some(one(1e-4));
/// let lqr = Lqr::new(p).unwrap();
/// let pi = LinearGaussian::new(1, 1, &[-0.1], &[0.9], SigmaParam::Direct).unwrap();
/// let mut cfg = ExactAscentConfig::new(AscentKind::Vanilla, 0.025);
/// cfg.sigma_stop = Some(0.1);
/// let mut asc = ExactAscent::new(&lqr, pi, cfg).unwrap();
/// let out = asc.run();
/// assert_eq!(out.reason, AscentTermination::SigmaBelow);
/// assert_eq!(out.updates, 64); // premature: k ≈ −0.588, far from k* ≈ −0.912
/// ```
#[derive(Debug, Clone)]
pub struct ExactAscent<'a> {
    lqr: &'a Lqr,
    policy: LinearGaussian,
    config: ExactAscentConfig,
    updates: usize,
    gain: Matrix,
    sigma: Vec<f64>,
    dsigma: Vec<f64>,
    theta: Vec<f64>,
    /// The oracle's evaluation at the current parameters, kept from the end of the last
    /// [`step`](ExactAscent::step) so the next direction does not evaluate twice.
    cached: Option<Result<LqrEvaluation, EnvError>>,
}

fn check_fits(lqr: &Lqr, policy: &LinearGaussian) -> Result<(), AlgoError> {
    crate::error::check_dim("policy state dimension", lqr.n(), policy.state_dim())?;
    crate::error::check_dim("policy action dimension", lqr.m(), policy.action_dim())
}

impl<'a> ExactAscent<'a> {
    /// A learner starting from `policy`. Validates the config and the dimensions.
    pub fn new(lqr: &'a Lqr, policy: LinearGaussian, config: ExactAscentConfig) -> Result<Self, AlgoError> {
        config.validate()?;
        check_fits(lqr, &policy)?;
        let (n, m) = (lqr.n(), lqr.m());
        let p = policy.num_params();
        Ok(Self {
            lqr,
            policy,
            config,
            updates: 0,
            gain: Matrix::zeros(m, n),
            sigma: vec![0.0; m],
            dsigma: vec![0.0; m],
            theta: vec![0.0; p],
            cached: None,
        })
    }

    /// The current policy.
    pub fn policy(&self) -> &LinearGaussian {
        &self.policy
    }

    /// The validated config.
    pub fn config(&self) -> &ExactAscentConfig {
        &self.config
    }

    /// Number of updates performed so far.
    pub fn updates(&self) -> usize {
        self.updates
    }

    fn load_policy(&mut self) {
        self.gain.as_mut_slice().copy_from_slice(self.policy.gain());
        self.policy.sigmas(&mut self.sigma);
        for i in 0..self.sigma.len() {
            self.dsigma[i] = self.policy.dsigma_dparam(i);
        }
    }

    /// The exact `J` (unnormalized) of the current policy, `−∞` if it is not
    /// discounted-stable.
    pub fn expected_return(&mut self) -> Result<f64, AlgoError> {
        self.load_policy();
        Ok(self.lqr.expected_return(&self.gain, &self.sigma)?)
    }

    /// The exact ascent direction at the current parameters, in the policy's
    /// parameterization, and the current `J`: vanilla `(1 − γ)∇_p J = ∇_p J_norm`
    /// (`normalized`) or `∇_p J`; natural `w_p = F_p⁻¹∇_p J_norm` (`normalized`) or
    /// `w_p/(1 − γ)` (module docs).
    ///
    /// Errors: [`AlgoError::Diverged`] if the current policy is not discounted-stable,
    /// [`AlgoError::Env`] for other oracle refusals (e.g. the natural gradient at σ = 0).
    pub fn direction(&mut self) -> Result<(Vec<f64>, f64), AlgoError> {
        self.load_policy();
        let gamma = self.lqr.gamma();
        let evaluated = match self.cached.take() {
            Some(cached) => cached,
            None => self.lqr.evaluate(&self.gain, &self.sigma),
        };
        let ev = match evaluated {
            Ok(ev) => ev,
            Err(EnvError::UnstablePolicy { scaled_radius }) => {
                return Err(AlgoError::Diverged {
                    reason: format!("gain not discounted-stable: sqrt(gamma) rho(A + BK) = {scaled_radius}"),
                });
            }
            Err(e) => return Err(e.into()),
        };
        // grad_in_param is ∇J (unnormalized); natural_gradient_in_param is F⁻¹∇J_norm.
        let (mut dir, scale) = match (self.config.kind, self.config.normalized) {
            (AscentKind::Vanilla, true) => (ev.grad_in_param(&self.dsigma)?, 1.0 - gamma),
            (AscentKind::Vanilla, false) => (ev.grad_in_param(&self.dsigma)?, 1.0),
            (AscentKind::Natural, true) => (ev.natural_gradient_in_param(&self.dsigma)?, 1.0),
            (AscentKind::Natural, false) => {
                (ev.natural_gradient_in_param(&self.dsigma)?, 1.0 / (1.0 - gamma))
            }
        };
        if scale != 1.0 {
            dir.iter_mut().for_each(|d| *d *= scale);
        }
        Ok((dir, ev.j()))
    }

    /// One update `θ ← Π(θ + α·direction)` (`Π` the policy's projection), reporting `J`
    /// before and after. An update that lands on an unstable gain is still applied and
    /// reported with `j = −∞` ([`UpdateInfo::stable`] is false); a further `step` then fails
    /// with [`AlgoError::Diverged`].
    ///
    /// Errors: as [`direction`](Self::direction); [`AlgoError::Policy`] if the policy refuses
    /// the projected parameters (it is then unchanged).
    pub fn step(&mut self) -> Result<UpdateInfo, AlgoError> {
        let (dir, j_before) = self.direction()?;
        let alpha = self.config.learning_rate;
        self.theta.copy_from_slice(self.policy.params());
        for (t, d) in self.theta.iter_mut().zip(&dir) {
            *t += alpha * d;
        }
        let projected = self.policy.project_params(&mut self.theta);
        self.policy.set_params(&self.theta)?;
        self.updates += 1;
        self.load_policy();
        let evaluated = self.lqr.evaluate(&self.gain, &self.sigma);
        let j = match &evaluated {
            Ok(ev) => ev.j(),
            Err(EnvError::UnstablePolicy { .. }) => f64::NEG_INFINITY,
            Err(e) => return Err(e.clone().into()),
        };
        self.cached = Some(evaluated);
        Ok(UpdateInfo {
            update: self.updates,
            j_before,
            j,
            j_norm: (1.0 - self.lqr.gamma()) * j,
            direction_norm: norm2(&dir),
            theta: self.theta.clone(),
            sigma: self.sigma.clone(),
            projected,
        })
    }

    /// Updates until the budget, the convergence test, the σ test, a divergence or an error
    /// ends the run (checked in that order of precedence after each update: diverged, σ,
    /// converged, budget).
    pub fn run(&mut self) -> AscentOutcome {
        self.run_observed(|_| {})
    }

    /// [`run`](Self::run), calling `observe` after every update.
    pub fn run_observed(&mut self, mut observe: impl FnMut(&UpdateInfo)) -> AscentOutcome {
        let mut j = self.expected_return().unwrap_or(f64::NAN);
        let reason = loop {
            if self.updates >= self.config.max_updates {
                break AscentTermination::Budget;
            }
            let info = match self.step() {
                Ok(info) => info,
                Err(AlgoError::Diverged { .. }) => break AscentTermination::Diverged,
                Err(e) => break AscentTermination::Error(e),
            };
            observe(&info);
            j = info.j;
            if !info.stable() {
                break AscentTermination::Diverged;
            }
            if let Some(s) = self.config.sigma_stop
                && info.sigma.iter().all(|&si| si < s)
            {
                break AscentTermination::SigmaBelow;
            }
            if info.direction_norm < self.config.gradient_tol {
                break AscentTermination::Converged;
            }
        };
        AscentOutcome { reason, updates: self.updates, j, theta: self.policy.params().to_vec() }
    }
}

/// How one initial policy fared at one rate of a [`largest_convergent_rate`] search.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyRun {
    /// Index into the `initial_policies` slice.
    pub policy: usize,
    /// How its run ended.
    pub reason: AscentTermination,
    /// Updates performed.
    pub updates: usize,
    /// Final unnormalized `J`.
    pub j: f64,
}

/// The outcome at one grid rate.
#[derive(Debug, Clone, PartialEq)]
pub struct RateTrial {
    /// The learning rate tried.
    pub rate: f64,
    /// `true` iff no initial policy diverged or failed within the budget.
    pub passed: bool,
    /// The runs made, in policy order. A failing rate stops at the first failure, so its
    /// last entry is the policy that diverged (or errored).
    pub runs: Vec<PolicyRun>,
}

/// The result of [`largest_convergent_rate`].
#[derive(Debug, Clone, PartialEq)]
pub struct RateSearchResult {
    /// The largest grid rate at which no initial policy diverged; `None` if every rate failed.
    pub rate: Option<f64>,
    /// The rates tried, largest first (the search stops at the first passing rate).
    pub trials: Vec<RateTrial>,
}

/// The spec's rule for "the largest learning rate at which the true gradient still
/// converges": the largest rate on the fixed `grid` at which **no** initial policy diverges
/// (leaves the discounted-stable set, `J = −∞`) within `config.max_updates` updates.
///
/// The grid is tried from the largest rate down; at each rate every initial policy is run
/// with `config` (its `learning_rate` replaced by the grid rate) until its own termination
/// (budget, convergence, σ test); the first divergence (or oracle error, counted as a
/// failure) rejects the rate at once, and the first rate that every policy survives is the
/// answer. Runs that end by the budget without diverging count as convergent: the rule is
/// about staying admissible, not about reaching a target within the budget (report the
/// latter separately from [`RateTrial::runs`]).
///
/// Errors: an empty grid or a rate that is not finite and positive, an empty
/// `initial_policies`, an initial policy that is not discounted-stable or does not fit the
/// LQR ([`AlgoError::InvalidHyperparameter`], [`AlgoError::DimensionMismatch`]), an invalid
/// `config`.
pub fn largest_convergent_rate(
    lqr: &Lqr,
    grid: &[f64],
    initial_policies: &[LinearGaussian],
    config: &ExactAscentConfig,
) -> Result<RateSearchResult, AlgoError> {
    config.validate()?;
    if grid.is_empty() {
        return Err(AlgoError::InvalidHyperparameter { name: "grid", reason: "is empty".into() });
    }
    for &r in grid {
        check_positive("grid", r)?;
    }
    if initial_policies.is_empty() {
        return Err(AlgoError::InvalidHyperparameter { name: "initial_policies", reason: "is empty".into() });
    }
    for (i, p) in initial_policies.iter().enumerate() {
        let mut probe = ExactAscent::new(lqr, p.clone(), *config)?;
        if probe.expected_return()? == f64::NEG_INFINITY {
            return Err(AlgoError::InvalidHyperparameter {
                name: "initial_policies",
                reason: format!("policy {i} is not discounted-stable"),
            });
        }
    }
    let mut rates = grid.to_vec();
    rates.sort_by(|a, b| b.total_cmp(a));
    rates.dedup();
    let mut trials = Vec::new();
    for rate in rates {
        let cfg = ExactAscentConfig { learning_rate: rate, ..*config };
        let mut runs = Vec::with_capacity(initial_policies.len());
        let mut passed = true;
        for (i, p) in initial_policies.iter().enumerate() {
            let out = ExactAscent::new(lqr, p.clone(), cfg)?.run();
            let failed = matches!(out.reason, AscentTermination::Diverged | AscentTermination::Error(_));
            runs.push(PolicyRun { policy: i, reason: out.reason, updates: out.updates, j: out.j });
            if failed {
                passed = false;
                break;
            }
        }
        trials.push(RateTrial { rate, passed, runs });
        if passed {
            return Ok(RateSearchResult { rate: Some(rate), trials });
        }
    }
    Ok(RateSearchResult { rate: None, trials })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nac_env::LqrParams;
    use nac_policy::SigmaParam;

    fn one(v: f64) -> Matrix {
        Matrix::from_diag(&[v])
    }

    /// The Fig. 1 system of the spec (toolbox variant): x' = x + u, Q = 0.5, R = 0.05,
    /// γ = 0.95, x₀ ~ N(0.3, 1e-4).
    fn fig1() -> Lqr {
        let mut p = LqrParams::new(one(1.0), one(1.0), one(0.5), one(0.05), 0.95);
        p.mu0 = Some(vec![0.3]);
        p.s0 = Some(one(1e-4));
        Lqr::new(p).unwrap()
    }

    fn fig1_run(kind: AscentKind) -> (AscentOutcome, LinearGaussian) {
        let lqr = fig1();
        let pi = LinearGaussian::new(1, 1, &[-0.1], &[0.9], SigmaParam::Direct).unwrap();
        let mut cfg = ExactAscentConfig::new(kind, 0.025);
        cfg.sigma_stop = Some(0.1);
        let mut asc = ExactAscent::new(&lqr, pi, cfg).unwrap();
        let out = asc.run();
        (out, asc.policy().clone())
    }

    /// Spec, Fig. 1: vanilla stops after 64 steps at k = −0.588, σ = 0.098.
    #[test]
    fn fig1_vanilla_stops_prematurely() {
        let (out, pi) = fig1_run(AscentKind::Vanilla);
        assert_eq!(out.reason, AscentTermination::SigmaBelow);
        assert!(out.updates.abs_diff(64) <= 2, "updates {}", out.updates);
        assert!((pi.gain()[0] + 0.588).abs() < 0.005, "k = {}", pi.gain()[0]);
        assert!((pi.sigma(0) - 0.098).abs() < 0.002, "sigma = {}", pi.sigma(0));
    }

    /// Spec, Fig. 1: natural stops after 3 445 steps at k = −0.903 (k* ≈ −0.912).
    #[test]
    fn fig1_natural_reaches_the_optimum() {
        let (out, pi) = fig1_run(AscentKind::Natural);
        assert_eq!(out.reason, AscentTermination::SigmaBelow);
        assert!(out.updates.abs_diff(3445) <= 2, "updates {}", out.updates);
        assert!((pi.gain()[0] + 0.903).abs() < 0.005, "k = {}", pi.gain()[0]);
        let k_star = fig1().optimal().unwrap().k.get(0, 0);
        assert!((k_star + 0.912).abs() < 1e-3);
    }

    /// One step equals θ + α·(oracle direction) in the policy's parameterization (chain rule
    /// through dσ/dη for the bounded σ), for both kinds and both normalizations.
    #[test]
    fn step_follows_the_oracle_in_the_policy_parameterization() {
        let lqr = fig1();
        let gamma = lqr.gamma();
        for param in [SigmaParam::Direct, SigmaParam::Log, SigmaParam::nc2008()] {
            for kind in [AscentKind::Vanilla, AscentKind::Natural] {
                for normalized in [true, false] {
                    let pi = LinearGaussian::new(1, 1, &[-0.4], &[0.5], param).unwrap();
                    let ev = lqr.evaluate(&one(-0.4), &[0.5]).unwrap();
                    let d = [pi.dsigma_dparam(0)];
                    let theta0 = pi.params().to_vec();
                    let mut cfg = ExactAscentConfig::new(kind, 1e-3);
                    cfg.normalized = normalized;
                    let mut asc = ExactAscent::new(&lqr, pi, cfg).unwrap();
                    let info = asc.step().unwrap();
                    let expected = match kind {
                        AscentKind::Vanilla => {
                            let c = if normalized { 1.0 - gamma } else { 1.0 };
                            ev.grad_in_param(&d).unwrap().iter().map(|g| c * g).collect::<Vec<_>>()
                        }
                        AscentKind::Natural => {
                            let c = if normalized { 1.0 } else { 1.0 / (1.0 - gamma) };
                            ev.natural_gradient_in_param(&d).unwrap().iter().map(|g| c * g).collect()
                        }
                    };
                    for i in 0..2 {
                        let want = theta0[i] + 1e-3 * expected[i];
                        assert!(
                            (info.theta[i] - want).abs() <= 1e-14 * (1.0 + want.abs()),
                            "{param:?} {kind:?} {normalized}: {} vs {want}",
                            info.theta[i]
                        );
                    }
                    assert!(info.j > info.j_before, "an ascent step with a small rate improves J");
                    assert!((info.j_norm - (1.0 - gamma) * info.j).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn terminations_are_explicit() {
        let lqr = fig1();
        let pi = || LinearGaussian::new(1, 1, &[-0.5], &[0.3], SigmaParam::Direct).unwrap();
        // budget
        let mut cfg = ExactAscentConfig::new(AscentKind::Vanilla, 0.01);
        cfg.max_updates = 5;
        let out = ExactAscent::new(&lqr, pi(), cfg).unwrap().run();
        assert_eq!((out.reason, out.updates), (AscentTermination::Budget, 5));
        // converged: vanilla on J_norm with direct σ goes to (k*, σ floor) where ∇J → 0
        let mut cfg = ExactAscentConfig::new(AscentKind::Vanilla, 0.5);
        cfg.gradient_tol = 5e-6; // above the σ entry −2σH_uu(…) left at the σ floor 1e-6
        cfg.max_updates = 100_000;
        let out = ExactAscent::new(&lqr, pi(), cfg).unwrap().run();
        assert_eq!(out.reason, AscentTermination::Converged, "{out:?}");
        assert!((out.theta[0] - lqr.optimal().unwrap().k.get(0, 0)).abs() < 1e-3, "{out:?}");
        // diverged: a large rate throws the gain out of the stable set (|1 + k| < 1/√γ)
        let cfg = ExactAscentConfig::new(AscentKind::Vanilla, 50.0);
        let out = ExactAscent::new(&lqr, pi(), cfg).unwrap().run();
        assert_eq!(out.reason, AscentTermination::Diverged, "{out:?}");
        assert_eq!(out.j, f64::NEG_INFINITY);
        // a policy that does not fit the LQR is refused at construction
        let two = LinearGaussian::new(2, 1, &[0.0, 0.0], &[1.0], SigmaParam::Direct).unwrap();
        assert!(matches!(
            ExactAscent::new(&lqr, two, ExactAscentConfig::new(AscentKind::Vanilla, 0.1)),
            Err(AlgoError::DimensionMismatch { .. })
        ));
    }

    #[test]
    fn config_validation_is_typed() {
        let lqr = fig1();
        let pi = LinearGaussian::new(1, 1, &[-0.5], &[0.3], SigmaParam::Direct).unwrap();
        let bad = [
            ExactAscentConfig { learning_rate: 0.0, ..ExactAscentConfig::new(AscentKind::Vanilla, 1.0) },
            ExactAscentConfig { learning_rate: f64::NAN, ..ExactAscentConfig::new(AscentKind::Vanilla, 1.0) },
            ExactAscentConfig { max_updates: 0, ..ExactAscentConfig::new(AscentKind::Vanilla, 1.0) },
            ExactAscentConfig { gradient_tol: -1.0, ..ExactAscentConfig::new(AscentKind::Vanilla, 1.0) },
            ExactAscentConfig { sigma_stop: Some(0.0), ..ExactAscentConfig::new(AscentKind::Vanilla, 1.0) },
        ];
        for cfg in bad {
            assert!(
                matches!(
                    ExactAscent::new(&lqr, pi.clone(), cfg),
                    Err(AlgoError::InvalidHyperparameter { .. })
                ),
                "{cfg:?}"
            );
        }
    }

    /// The search returns the largest grid rate at which no initial policy diverges, and the
    /// next larger grid rate really makes one diverge.
    #[test]
    fn rate_search_finds_the_largest_admissible_rate() {
        let lqr = fig1();
        let inits: Vec<_> = [(-0.2, 0.5), (-0.9, 0.3), (-1.8, 0.2)]
            .iter()
            .map(|&(k, s)| LinearGaussian::new(1, 1, &[k], &[s], SigmaParam::Direct).unwrap())
            .collect();
        let mut cfg = ExactAscentConfig::new(AscentKind::Vanilla, 1.0);
        cfg.max_updates = 300;
        let grid = [0.1, 0.3, 1.0, 3.0, 10.0, 30.0];
        let res = largest_convergent_rate(&lqr, &grid, &inits, &cfg).unwrap();
        let rate = res.rate.expect("some rate converges");
        let pos = grid.iter().position(|&g| g == rate).unwrap();
        assert!(pos + 1 < grid.len(), "the test needs a failing rate above the answer");
        // independently: every policy survives `rate`, some policy diverges at every larger rate
        for &r in &grid[pos..] {
            let any_diverged = inits.iter().any(|p| {
                let c = ExactAscentConfig { learning_rate: r, ..cfg };
                ExactAscent::new(&lqr, p.clone(), c).unwrap().run().reason == AscentTermination::Diverged
            });
            assert_eq!(any_diverged, r > rate, "rate {r}");
        }
        assert!(res.trials.iter().all(|t| t.passed == (t.rate == rate)));
        assert_eq!(res.trials.last().unwrap().runs.len(), inits.len());
        // an unstable initial policy is refused
        let unstable = LinearGaussian::new(1, 1, &[0.5], &[0.3], SigmaParam::Direct).unwrap();
        assert!(matches!(
            largest_convergent_rate(&lqr, &grid, &[unstable], &cfg),
            Err(AlgoError::InvalidHyperparameter { name: "initial_policies", .. })
        ));
    }
}
