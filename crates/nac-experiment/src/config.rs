//! The TOML schema of `cargo xtask run` (documented for users in `docs/configs.md`).
//!
//! Every table rejects unknown fields. Tagged tables choose their variant by `kind`.
//! Numbers are checked after parsing by [`crate::prepare`], which names the field's dotted
//! path and its line and column in the file.

use nac_algo::{ConvergenceTest, CriticSolver, NacParams, StepRule};
use serde::{Deserialize, Serialize};

/// A whole run: what to learn, on what, with what, for how long, how many times.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// A label for plots and the summary (default: the file's stem).
    #[serde(default)]
    pub name: Option<String>,
    /// Master seed: trial `i` draws from its own `Pcg64` stream derived from it and `i`.
    pub seed: u64,
    /// Independent trials (run in parallel), `1 ≤ trials ≤ 10 000`.
    #[serde(default = "one")]
    pub trials: usize,
    /// The environment.
    pub environment: EnvConfig,
    /// The policy and its initial parameters.
    pub policy: PolicyConfig,
    /// The critic's value basis (NAC only).
    #[serde(default)]
    pub basis: Option<BasisConfig>,
    /// The algorithm and its hyperparameters.
    pub algorithm: AlgoConfig,
    /// Limits of each trial.
    pub budget: BudgetConfig,
}

fn one() -> usize {
    1
}
fn yes() -> bool {
    true
}

/// The built-in environments.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum EnvConfig {
    /// A general discounted LQR `x' = Ax + Bu + w`, reward `−(xᵀQx + uᵀRu)`.
    Lqr {
        /// `A` (n×n), rows.
        a: Vec<Vec<f64>>,
        /// `B` (n×m), rows.
        b: Vec<Vec<f64>>,
        /// `Q ⪰ 0` (n×n), rows.
        q: Vec<Vec<f64>>,
        /// `R ≻ 0` (m×m), rows.
        r: Vec<Vec<f64>>,
        /// `γ ∈ [0, 1)`.
        gamma: f64,
        /// Transition-noise covariance (n×n); default zero.
        #[serde(default)]
        w: Option<Vec<Vec<f64>>>,
        /// Start mean (length n); default zero.
        #[serde(default)]
        mu0: Option<Vec<f64>>,
        /// Start covariance (n×n); default zero (a fixed start).
        #[serde(default)]
        s0: Option<Vec<Vec<f64>>>,
    },
    /// The Peters 2003 linear cart-pole, 60 Hz, cart-acceleration input.
    CartpoleLinear {
        /// Transition-noise standard deviation (default 0).
        #[serde(default)]
        noise_sd: f64,
    },
    /// The nonlinear cart-pole (no oracle).
    CartpoleNonlinear {
        /// Transition-noise standard deviation (default 0).
        #[serde(default)]
        noise_sd: f64,
    },
    /// The 2-state, 2-action MDP of `DiscreteMdp::two_state`.
    TwoState {
        /// `γ ∈ [0, 1)`.
        gamma: f64,
    },
    /// The deterministic chain of `DiscreteMdp::chain`.
    Chain {
        /// Number of states, `2 ≤ n ≤ 1000`.
        n_states: usize,
        /// `γ ∈ [0, 1)`.
        gamma: f64,
    },
    /// The 6-state RiverSwim of `DiscreteMdp::riverswim`.
    Riverswim {
        /// `γ ∈ [0, 1)`.
        gamma: f64,
    },
    /// A random GARNET MDP, generated once from its own seed (the same MDP in every trial).
    Garnet {
        /// Number of states, `1 ≤ n ≤ 1000`.
        n_states: usize,
        /// Number of actions, `1 ≤ m ≤ 100`.
        n_actions: usize,
        /// Successors per state-action pair, `1 ≤ branching ≤ n_states`.
        branching: usize,
        /// `γ ∈ [0, 1)`.
        gamma: f64,
        /// Seed of the generator `Pcg64::new(seed, 0)`.
        seed: u64,
    },
}

/// How σ is parameterized in θ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SigmaKind {
    /// `θ_σ = σ`.
    #[default]
    Direct,
    /// `θ_σ = log σ`.
    Log,
    /// `σ = σ_min + 1/(1 + e^η)`, `|η| ≤ η_max` (NC-2008).
    Bounded,
}

/// The policies.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PolicyConfig {
    /// `u ~ N(Kx, diag σ²)` for the continuous environments.
    LinearGaussian {
        /// The initial gain `K` (m×n), rows. Exclusive with `gain_spread`.
        #[serde(default)]
        gain: Option<Vec<Vec<f64>>>,
        /// Per trial, `K = K*·(1 + U(−s, s))` per entry, redrawn until discounted-stable
        /// (needs an LQR oracle). Exclusive with `gain`.
        #[serde(default)]
        gain_spread: Option<f64>,
        /// The initial σ (length m). Exclusive with `sigma_range`.
        #[serde(default)]
        sigma: Option<Vec<f64>>,
        /// Per trial, every σ drawn from `U(lo, hi)`. Exclusive with `sigma`.
        #[serde(default)]
        sigma_range: Option<[f64; 2]>,
        /// `direct` (default), `log` or `bounded`.
        #[serde(default)]
        sigma_param: SigmaKind,
        /// Bounded σ only: the floor `σ_min ≥ 0` (default 0.1).
        #[serde(default)]
        sigma_min: Option<f64>,
        /// Bounded σ only: the bound `η_max > 0` (default 5).
        #[serde(default)]
        eta_max: Option<f64>,
    },
    /// Softmax over a table `θ[s·|A| + a]` for the discrete environments.
    GibbsTabular {
        /// Initial table (default zeros: the uniform policy).
        #[serde(default)]
        theta: Option<Vec<f64>>,
    },
    /// Softmax over linear state–action features `φ(s, a) = e_a ⊗ φ_B(s)` (one copy of a
    /// state basis per action; `GibbsLinear` over `OneHotActionFeatures`), for the discrete
    /// environments. θ is action-major: block `a` holds the weights of action `a`. With
    /// `features = { kind = "one_hot" }` it is the tabular softmax, reparameterized.
    /// Fits the generic learners (`nac`, `policy_gradient`, `episodic_nac`); the tabular
    /// learners (`actor_critic`, `tabular_natural`, `sarsa`) need their own table policies.
    GibbsLinear {
        /// The state basis `φ_B` (any `[basis]` kind that fits a discrete environment:
        /// `constant`, `one_hot`, `polynomial`, `rbf_grid`, `fourier` over the state index).
        features: BasisConfig,
        /// Initial θ (length `|A|·dim φ_B`; default zeros: the uniform policy).
        #[serde(default)]
        theta: Option<Vec<f64>>,
    },
    /// Boltzmann over a Q-table with temperature ε (for SARSA).
    EpsilonSoft {
        /// Temperature `ε > 0`.
        epsilon: f64,
        /// Initial Q-table (default zeros).
        #[serde(default)]
        q: Option<Vec<f64>>,
    },
}

/// The critic's state basis `φ(x)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum BasisConfig {
    /// `φ = 1`.
    Constant {},
    /// Upper-triangle monomials `x_i x_j/(s_i s_j)` plus a constant.
    Quadratic {
        /// One scale for every coordinate (default: the environment's typical state size,
        /// the RMS of a start state: 0.1 on the cart-pole; 1 where it has none). Exclusive
        /// with `scales`.
        #[serde(default)]
        scale: Option<f64>,
        /// Per-coordinate scales. Exclusive with `scale`.
        #[serde(default)]
        scales: Option<Vec<f64>>,
    },
    /// Indicator of the state index (discrete environments).
    OneHot {},
    /// All monomials of `x/scale` up to `degree`.
    Polynomial {
        /// Total degree.
        degree: u32,
        /// Scale of every coordinate (default: as the quadratic basis's).
        #[serde(default)]
        scale: Option<f64>,
    },
    /// Gaussian RBFs on a grid.
    RbfGrid {
        /// Lower corner.
        lo: Vec<f64>,
        /// Upper corner.
        hi: Vec<f64>,
        /// Centers per coordinate.
        counts: Vec<usize>,
        /// Normalize the features to sum to one.
        #[serde(default)]
        normalized: bool,
    },
    /// The Fourier cosine basis on a box.
    Fourier {
        /// Lower corner.
        lo: Vec<f64>,
        /// Upper corner.
        hi: Vec<f64>,
        /// Order per coordinate.
        order: usize,
    },
}

/// Exact ascent direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// `∇J`.
    Vanilla,
    /// `F⁻¹∇J`.
    Natural,
}

/// Likelihood-ratio estimator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimatorKind {
    /// Episodic REINFORCE.
    Reinforce,
    /// GPOMDP.
    Gpomdp,
}

/// Baseline of the likelihood-ratio estimators.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BaselineKind {
    /// No baseline.
    None,
    /// The variance-optimal baseline.
    #[default]
    VarianceOptimal,
}

/// Rollout horizon of the sample-based gradients.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum HorizonConfig {
    /// Stop with probability `1 − γ` after every step (unbiased for `J`).
    Geometric {
        /// Cap on a rollout's length.
        max_steps: usize,
    },
    /// Exactly `steps` steps, discounted rewards.
    Fixed {
        /// Rollout length.
        steps: usize,
    },
}

/// A step-size schedule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ScheduleConfig {
    /// `c(t) = value`.
    Constant {
        /// The value, `> 0`.
        value: f64,
    },
    /// `c(t) = max(floor, initial/(1 + t/tau)^power)`.
    Decaying {
        /// `c(0) > 0`.
        initial: f64,
        /// Time scale `> 0` (steps).
        tau: f64,
        /// Exponent `> 0`.
        power: f64,
        /// Lower bound in `[0, initial]`.
        #[serde(default)]
        floor: f64,
    },
}

/// How the exact tabular natural gradient fixes each state's free constant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TabularSolveConfig {
    /// Fix `θ_{s,a}` of one action in every state.
    ReferenceAction {
        /// The reference action.
        action: usize,
    },
    /// Fix each state's most probable action.
    MostProbable {},
    /// The minimum-norm solution.
    MinNorm {
        /// Relative singular-value cut-off in `(0, 1)`.
        rcond: f64,
    },
}

/// Bradtke's LSTD(0) target action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TargetKind {
    /// `u' = Kx'`.
    #[default]
    CurrentGain,
    /// `u'` sampled from the exploring policy.
    Sampled,
}

/// Bradtke's least-squares solver.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum QCriticConfig {
    /// Checked LU once per iteration.
    Exact {},
    /// Sherman–Morrison from `δI`.
    Recursive {
        /// `δ > 0`.
        delta: f64,
    },
}

impl Default for TabularSolveConfig {
    fn default() -> Self {
        TabularSolveConfig::MostProbable {}
    }
}

impl Default for QCriticConfig {
    fn default() -> Self {
        QCriticConfig::Exact {}
    }
}

fn default_rebuild_every() -> usize {
    NacParams::default().rebuild_every
}
fn default_solver() -> CriticSolver {
    NacParams::default().solver
}
fn default_convergence() -> ConvergenceTest {
    NacParams::default().convergence
}

fn default_max_state_norm() -> f64 {
    1e6
}
fn default_ac_threshold() -> f64 {
    1e8
}
fn default_gain_tolerance() -> f64 {
    1e-6
}
fn default_rollout_length() -> usize {
    100
}
fn default_max_condition() -> f64 {
    nac_linalg::DEFAULT_MAX_CONDITION
}

/// The algorithms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum AlgoConfig {
    /// The Natural Actor-Critic with an LSTD-Q(λ) critic (Table 1).
    Nac {
        /// The paper's fixed actor learning rate `α > 0` (shorthand for
        /// `step = { kind = "fixed", alpha = ... }`; exclusive with `step`; `learning_rate`
        /// is accepted as an alias).
        #[serde(default, alias = "learning_rate")]
        alpha: Option<f64>,
        /// The step rule (`fixed` with `alpha`, `kl_bounded` with `epsilon`); default: the
        /// library's `NacParams::default()` step.
        #[serde(default)]
        step: Option<StepRule>,
        /// Forgetting `β ∈ [0, 1]` after each actor update.
        #[serde(default)]
        beta: f64,
        /// Trace `λ ∈ [0, 1]`.
        #[serde(default)]
        lambda: f64,
        /// The critic's solver (`exact`, `min_norm`, `recursive`); default the library's.
        #[serde(default = "default_solver")]
        solver: CriticSolver,
        /// When the actor steps (`one_step`, `window`, `every`); default the library's.
        #[serde(default = "default_convergence")]
        convergence: ConvergenceTest,
        /// Recursive solver: rebuild `A⁻¹` every this many samples (0 = never; default 100,
        /// the library's `NacParams::default()`).
        #[serde(default = "default_rebuild_every")]
        rebuild_every: usize,
        /// A state norm above this ends the trial as diverged.
        #[serde(default = "default_max_state_norm")]
        max_state_norm: f64,
        /// Opt-in limit on the critic's condition estimate (`NacParams::max_condition`;
        /// default: off). A solve above it counts as failed and the learner keeps sampling.
        #[serde(default)]
        max_condition: Option<f64>,
        /// Let the critic fit the policy's advantage residual features (default true;
        /// `NacParams::advantage_residuals`).
        #[serde(default = "yes")]
        advantage_residuals: bool,
    },
    /// Exact vanilla or natural gradient ascent on the LQR oracle.
    TrueGradient {
        /// `vanilla` or `natural`.
        direction: Direction,
        /// Step size `α > 0` (`learning_rate` is accepted as an alias).
        #[serde(alias = "learning_rate")]
        alpha: f64,
        /// Ascend `J_norm = (1−γ)J` (default true) or `J`.
        #[serde(default = "yes")]
        normalized: bool,
        /// Converged when the direction's norm falls below this (0 = never).
        #[serde(default)]
        gradient_tol: f64,
        /// Stop when every σ is below this (Fig. 1's rule).
        #[serde(default)]
        sigma_stop: Option<f64>,
    },
    /// Sample-based vanilla gradient ascent (REINFORCE or GPOMDP).
    PolicyGradient {
        /// `reinforce` or `gpomdp`.
        estimator: EstimatorKind,
        /// `variance_optimal` (default) or `none`.
        #[serde(default)]
        baseline: BaselineKind,
        /// Rollout horizon.
        horizon: HorizonConfig,
        /// Step size `α > 0` (`learning_rate` is accepted as an alias).
        #[serde(alias = "learning_rate")]
        alpha: f64,
        /// Step along `(1−γ)ĝ` (true) or `ĝ` (default false).
        #[serde(default)]
        normalized: bool,
        /// Rollouts per update, `≥ 2`.
        rollouts_per_update: usize,
    },
    /// Episodic NAC (NC-2008 Table 2): a regression of returns on summed scores.
    EpisodicNac {
        /// Rollout horizon.
        horizon: HorizonConfig,
        /// Regress with the constant (the variance-optimal baseline; default true).
        #[serde(default = "yes")]
        baseline: bool,
        /// Fixed step size `α > 0` of `θ ← θ + αw` (`learning_rate` is accepted as an
        /// alias; exclusive with `step`).
        #[serde(default, alias = "learning_rate")]
        alpha: Option<f64>,
        /// The step rule (`fixed` or `kl_bounded`); default the library's.
        #[serde(default)]
        step: Option<StepRule>,
        /// Rollouts per update, at least `dim θ + 2` (with the baseline); default
        /// `10(dim θ + 2)` (`EpisodicNacParams::rollouts_per_update`).
        #[serde(default)]
        rollouts_per_update: Option<usize>,
    },
    /// ε-soft SARSA on a Q-table (Section 4.1); the policy must be `epsilon_soft`.
    Sarsa {
        /// Step size schedule.
        step: ScheduleConfig,
        /// Temperature schedule (default: constant `policy.epsilon`); its value at `t = 0`
        /// must equal `policy.epsilon`.
        #[serde(default)]
        temperature: Option<ScheduleConfig>,
        /// Restart probability per step, in `[0, 1)`.
        #[serde(default)]
        restart_probability: f64,
        /// `|Q|` above this ends the trial as diverged.
        #[serde(default = "default_ac_threshold")]
        divergence_threshold: f64,
        /// Stop once no greedy action changed for this many steps.
        #[serde(default)]
        greedy_stable_steps: Option<u64>,
    },
    /// Sutton's tabular actor-critic (Section 4.1).
    ActorCritic {
        /// Actor step size schedule.
        actor_step: ScheduleConfig,
        /// Critic step size schedule.
        critic_step: ScheduleConfig,
        /// Restart probability per step, in `[0, 1)`.
        #[serde(default)]
        restart_probability: f64,
        /// `|θ|` or `|v|` above this ends the trial as diverged.
        #[serde(default = "default_ac_threshold")]
        divergence_threshold: f64,
        /// Stop once no greedy action changed for this many steps.
        #[serde(default)]
        greedy_stable_steps: Option<u64>,
    },
    /// Exact natural gradient ascent of a tabular policy on the discrete oracle.
    TabularNatural {
        /// Fixed step size `α > 0` (`learning_rate` is accepted as an alias; exclusive with
        /// `step`).
        #[serde(default, alias = "learning_rate")]
        alpha: Option<f64>,
        /// The step rule (`fixed` or `kl_bounded` with the exact `wᵀFw`); default the
        /// library's (a fixed `α = 1`).
        #[serde(default)]
        step: Option<StepRule>,
        /// How the free per-state constant is fixed.
        #[serde(default)]
        solve: TabularSolveConfig,
    },
    /// Bradtke's LQR Q-learning by policy iteration (Section 4.2).
    Bradtke {
        /// Exploration σ > 0.
        sigma_explore: f64,
        /// Transitions per policy evaluation.
        samples_per_iteration: usize,
        /// Settled when the relative gain change falls below this.
        #[serde(default = "default_gain_tolerance")]
        gain_tolerance: f64,
        /// Redraw the start state after this many steps.
        #[serde(default = "default_rollout_length")]
        rollout_length: usize,
        /// `max |x_i|` above this is a divergence.
        #[serde(default = "default_max_state_norm")]
        divergence_threshold: f64,
        /// Scales of `[x; u]` inside the quadratic basis (length n + m).
        #[serde(default)]
        feature_scales: Option<Vec<f64>>,
        /// Largest accepted condition number of the exact critic.
        #[serde(default = "default_max_condition")]
        max_condition: f64,
        /// `current_gain` (default) or `sampled`.
        #[serde(default)]
        target_action: TargetKind,
        /// `exact` (default) or `recursive` with `delta`.
        #[serde(default)]
        critic: QCriticConfig,
    },
}

impl AlgoConfig {
    /// The `kind` string.
    pub fn kind(&self) -> &'static str {
        match self {
            AlgoConfig::Nac { .. } => "nac",
            AlgoConfig::TrueGradient { .. } => "true_gradient",
            AlgoConfig::PolicyGradient { .. } => "policy_gradient",
            AlgoConfig::EpisodicNac { .. } => "episodic_nac",
            AlgoConfig::Sarsa { .. } => "sarsa",
            AlgoConfig::ActorCritic { .. } => "actor_critic",
            AlgoConfig::TabularNatural { .. } => "tabular_natural",
            AlgoConfig::Bradtke { .. } => "bradtke",
        }
    }

    /// Whether the algorithm samples the environment (its curve is plotted over steps).
    pub fn samples(&self) -> bool {
        !matches!(self, AlgoConfig::TrueGradient { .. } | AlgoConfig::TabularNatural { .. })
    }
}

/// Limits of a trial.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BudgetConfig {
    /// Environment steps (required by nac, actor_critic and sarsa; a cap for the others).
    #[serde(default)]
    pub max_steps: Option<usize>,
    /// Actor updates / policy-iteration steps (required by true_gradient,
    /// policy_gradient, episodic_nac, tabular_natural and bradtke; a cap for nac).
    #[serde(default)]
    pub max_updates: Option<usize>,
    /// Converged when a parameter step (`‖αw‖` for NAC) falls below this (0 = never; not
    /// for actor_critic and sarsa).
    #[serde(default)]
    pub min_step_norm: f64,
    /// Record every k-th update in the curve (every k-th step for actor_critic and sarsa;
    /// default: 1, or `max_steps/200` for those two).
    #[serde(default)]
    pub record_every: Option<usize>,
}

impl EnvConfig {
    /// The `kind` string.
    pub fn kind(&self) -> &'static str {
        match self {
            EnvConfig::Lqr { .. } => "lqr",
            EnvConfig::CartpoleLinear { .. } => "cartpole_linear",
            EnvConfig::CartpoleNonlinear { .. } => "cartpole_nonlinear",
            EnvConfig::TwoState { .. } => "two_state",
            EnvConfig::Chain { .. } => "chain",
            EnvConfig::Riverswim { .. } => "riverswim",
            EnvConfig::Garnet { .. } => "garnet",
        }
    }
}
