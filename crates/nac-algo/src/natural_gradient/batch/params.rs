//! The hyperparameters of the batch natural-gradient learner, with the defaults of the docs.

use super::solve::FisherKind;
use crate::error::{AlgoError, check_positive, check_unit_interval};
use crate::step_rule::StepRule;

/// How the natural gradient `w = F⁻¹ĝ` is solved.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum NgSolver {
    /// Direct for `d ≤ max_direct`, conjugate gradients otherwise.
    Auto {
        /// The largest parameter count solved directly.
        max_direct: usize,
        /// Conjugate-gradient iterations for larger `d`.
        cg_iterations: usize,
    },
    /// Form `F` (`O(Nd²)`) and solve by Cholesky with the ridge.
    Direct,
    /// Conjugate gradients on the matrix-free `Fv` (`O(Nd)` per iteration), warm-started
    /// from `ĝ`, stopped at `iterations` or a relative residual of `1e-10`.
    ConjugateGradient {
        /// The iteration cap.
        iterations: usize,
    },
}

/// Optional backtracking of a step: accept `θ + βΔ` only if the batch's mean KL divergence
/// from the old policy is at most `max_kl_ratio · ε` and the importance-weighted surrogate
/// `mean(π_new/π_old · Â)` did not decrease; else shrink `β` by `shrink`, at most `max_tries`
/// times (no step if none is accepted).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Backtracking {
    /// The factor applied to `β` after a refused step (in (0, 1)).
    pub shrink: f64,
    /// The number of tries.
    pub max_tries: usize,
    /// The accepted sampled KL over the bound `ε`.
    pub max_kl_ratio: f64,
}

impl Default for Backtracking {
    /// sb3-contrib's TRPO line search: ×0.8, 10 tries; KL within 1.5 ε.
    fn default() -> Self {
        Self { shrink: 0.8, max_tries: 10, max_kl_ratio: 1.5 }
    }
}

/// The hyperparameters of [`BatchNaturalGradient`](super::BatchNaturalGradient).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BatchNgParams {
    /// Environment copies stepped side by side (`≥ 1`).
    pub num_envs: usize,
    /// Transitions per iteration over all copies (`num_envs · T` with `T` vector steps).
    pub batch_steps: usize,
    /// The discount `γ` of GAE (`None`: the environment's, for Rust environments).
    pub gamma: Option<f64>,
    /// GAE's `λ`.
    pub lambda: f64,
    /// The step rule (the KL-bounded rule of [`StepRule`]: `Δ = √(2ε/wᵀF̂w) · w`).
    pub step: StepRule,
    /// Which Fisher matrix.
    pub fisher: FisherKind,
    /// How `w` is solved.
    pub solver: NgSolver,
    /// The ridge on the Fisher matrix, relative: `ridge · tr(F̂)/d` is added to its diagonal.
    pub ridge: f64,
    /// An absolute ridge on the Fisher matrix, added to the relative one: the natural
    /// gradient solves `(F̂ + λI) w = ĝ` with `λ = ridge · tr(F̂)/d + damping` (TRPO's
    /// `cg_damping` is this with `ridge = 0`). The step length reads the undamped `wᵀF̂w`
    /// unless [`damped_step`](Self::damped_step).
    pub damping: f64,
    /// Take the step length from the damped quadratic form, `α = √(2ε / wᵀ(F̂ + λI)w)`, as
    /// TRPO does (its predicted KL then stays below `ε`); `false`: from `wᵀF̂w`, so the
    /// quadratic model's KL is `ε` whatever the ridge.
    pub damped_step: bool,
    /// Optional backtracking (`None`: take the KL-bounded step as computed).
    pub backtracking: Option<Backtracking>,
    /// Standardize the advantages per batch (mean 0, sd 1).
    pub normalize_advantages: bool,
    /// The relative ridge of the value baseline's least squares (raised ×10 until it solves).
    pub baseline_ridge: f64,
    /// The time scale `H` of the baseline's time features `t/H` (episode length of the
    /// task, e.g. a time limit).
    pub horizon: f64,
    /// `K`, random Fourier features of the normalized observation added to the baseline's
    /// features (0: the quadratic-and-time baseline alone).
    pub baseline_features: usize,
    /// The seed of the baseline's random Fourier projection (read only when
    /// `baseline_features > 0`).
    pub baseline_seed: u64,
    /// `Some`: the MLP critic instead of the linear baseline (its layers drawn from
    /// `baseline_seed`; `baseline_features` must then be 0).
    pub baseline_mlp: Option<super::mlp_baseline::MlpBaselineParams>,
    /// The floor under each `log σ` after a step.
    pub min_log_std: f64,
    /// `k`: the Gauss–Newton Fisher's products (the MLP with [`FisherKind::Analytic`]) read
    /// every `k`-th row of the batch only (TRPO's subsampled Fisher: the products cost `1/k`,
    /// `ĝ` and the ridge's trace still come from every row); 1: every row. Any other pairing
    /// of policy and Fisher refuses `k > 1` ([`BatchNaturalGradient::new`]).
    ///
    /// [`BatchNaturalGradient::new`]: super::BatchNaturalGradient::new
    pub fisher_subsample: usize,
}

impl Default for BatchNgParams {
    fn default() -> Self {
        Self {
            num_envs: 1,
            batch_steps: 4000,
            gamma: None,
            lambda: 0.97,
            step: StepRule::KlBounded { epsilon: 0.05 },
            fisher: FisherKind::Empirical,
            solver: NgSolver::Auto { max_direct: 256, cg_iterations: 25 },
            ridge: 1e-4,
            damping: 0.0,
            damped_step: false,
            backtracking: None,
            normalize_advantages: true,
            baseline_ridge: 1e-5,
            horizon: 1000.0,
            baseline_features: 0,
            baseline_seed: 0,
            baseline_mlp: None,
            min_log_std: -5.0,
            fisher_subsample: 1,
        }
    }
}

impl BatchNgParams {
    /// Checks every field. Errors: [`AlgoError::InvalidHyperparameter`] naming it.
    pub fn validate(&self) -> Result<(), AlgoError> {
        let bad = |name, reason: String| Err(AlgoError::InvalidHyperparameter { name, reason });
        if self.num_envs == 0 {
            return bad("num_envs", "must be at least 1".into());
        }
        if self.batch_steps < self.num_envs {
            return bad(
                "batch_steps",
                format!("{} is fewer than num_envs = {}", self.batch_steps, self.num_envs),
            );
        }
        if self.baseline_mlp.is_some() && self.baseline_features > 0 {
            return bad(
                "baseline_features",
                format!(
                    "{} random Fourier features belong to the linear baseline; the MLP critic has none",
                    self.baseline_features
                ),
            );
        }
        if let Some(g) = self.gamma {
            check_unit_interval("gamma", g)?;
        }
        check_unit_interval("lambda", self.lambda)?;
        self.step.validate()?;
        if !(self.ridge.is_finite() && self.ridge >= 0.0) {
            return bad("ridge", format!("must be finite and ≥ 0, got {}", self.ridge));
        }
        if !(self.damping.is_finite() && self.damping >= 0.0) {
            return bad("damping", format!("must be finite and ≥ 0, got {}", self.damping));
        }
        check_positive("baseline_ridge", self.baseline_ridge)?;
        check_positive("horizon", self.horizon)?;
        if self.fisher_subsample == 0 {
            return bad("fisher_subsample", "must be at least 1 (1: every row)".into());
        }
        if !self.min_log_std.is_finite() {
            return bad("min_log_std", "must be finite".into());
        }
        match self.solver {
            NgSolver::Auto { cg_iterations: 0, .. } | NgSolver::ConjugateGradient { iterations: 0 } => {
                return bad("solver", "conjugate gradients need at least one iteration".into());
            }
            _ => {}
        }
        if let Some(b) = self.backtracking {
            if !(b.shrink > 0.0 && b.shrink < 1.0) {
                return bad("backtracking.shrink", format!("must lie in (0, 1), got {}", b.shrink));
            }
            if b.max_tries == 0 {
                return bad("backtracking.max_tries", "must be at least 1".into());
            }
            check_positive("backtracking.max_kl_ratio", b.max_kl_ratio)?;
        }
        Ok(())
    }

    /// `T`, the vector steps per iteration (`batch_steps / num_envs`, rounded down).
    pub fn steps_per_env(&self) -> usize {
        self.batch_steps / self.num_envs
    }
}
