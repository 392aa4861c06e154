//! The scaling study of issue 15: how many episodes each policy-search method needs to learn
//! the reaching task, against the number of primitive parameters.
//!
//! # What is measured
//!
//! A *cell* is an arm of `N` links with `K` basis functions per joint, so
//! `dim θ = N·K + N` (weights and goal offsets, [`PrimitiveEpisode`]). In a cell, every
//! [`Method`] runs from `θ = 0` (the arm holds its start pose) for the same seeds and a
//! budget of episodes. After every update the **mean** of the method's search distribution
//! (the deterministic primitive, no exploration noise) is scored by
//! [`PrimitiveEpisode::evaluate`]: one noise-free episode whose return is the exact return of
//! that primitive (the task is deterministic), the same scale for every method whatever its
//! exploration. These evaluations are not counted as episodes.
//!
//! Returns are negative costs, so "95% of the best return" is read as 95% of the best
//! *improvement*: with `R₀` the return of `θ = 0` and `R*` the best return any method reached
//! in the cell (over all seeds and updates), a trial's score is the first episode count at
//! which its mean's return is at least `R₀ + 0.95 (R* − R₀)`; a trial that never gets there
//! is *censored* (counted as `+∞`: the median and quartiles are `+∞` when more than half,
//! resp. a quarter, of the seeds are censored).
//!
//! # Determinism
//!
//! Trial `(cell, method, seed)` draws from `Pcg64::new(master_seed, stream)` with a stream
//! number fixed by its indices, so every result is the same whatever the thread count and the
//! order the trials run in.

use crate::{Gains, MotorError, PrimitiveEpisode};
use nac_algo::AlgoError;
use nac_algo::{
    Baseline, Budget, CmaEs, CmaEsParams, CmaEsUpdate, EpisodicNac, EpisodicNacCriticConfig,
    EpisodicNacParams, EpisodicNacUpdate, Estimator, Executor, Horizon, Learner, PolicyGradientAscent,
    PolicyGradientEstimatorConfig, PolicyGradientParams, PolicyGradientUpdate, Power, PowerParams,
    PowerUpdate, StepRule, UpdateReport,
};
use nac_env::ReachParams;
use nac_policy::PolicyError;
use nac_policy::{DmpParams, GaussianParameters, Policy, PrimitivePolicy, SigmaMode};
use rand_pcg::Pcg64;

use rayon::prelude::*;

/// Why a study could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum StudyError {
    /// A setting of [`StudySettings`] is out of range.
    #[error("invalid study setting {name}: {reason}")]
    InvalidSetting {
        /// The field.
        name: &'static str,
        /// Why.
        reason: String,
    },
    /// A cell's task or primitive was refused.
    #[error(transparent)]
    Motor(#[from] MotorError),
    /// A learner refused its settings.
    #[error("learner: {0}")]
    Algo(#[from] AlgoError),
    /// A policy refused its parameters.
    #[error("policy: {0}")]
    Policy(#[from] PolicyError),
}

/// A policy-search method of the study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Episodic NAC over the parameters: one Gaussian perturbation of θ per episode
    /// ([`GaussianParameters`] on [`PrimitiveEpisode`]), KL-bounded steps.
    EnacParams,
    /// Episodic NAC over the actions: Gaussian torque noise every step
    /// ([`nac_policy::PrimitivePolicy`] on the reaching task), KL-bounded steps.
    EnacActions,
    /// Episodic REINFORCE with the variance-optimal baseline, torque noise every step.
    Reinforce,
    /// GPOMDP with the variance-optimal per-step baselines, torque noise every step.
    Gpomdp,
    /// PoWER (Kober & Peters): reward-weighted averaging of parameter perturbations.
    Power,
    /// CMA-ES (Hansen): the black-box reference over the parameters.
    CmaEs,
}

impl Method {
    /// Every method, in report order.
    pub const ALL: [Method; 6] = [
        Method::EnacParams,
        Method::EnacActions,
        Method::Reinforce,
        Method::Gpomdp,
        Method::Power,
        Method::CmaEs,
    ];

    /// The name in tables and plots.
    pub fn name(self) -> &'static str {
        match self {
            Method::EnacParams => "eNAC (parameter space)",
            Method::EnacActions => "eNAC (action space)",
            Method::Reinforce => "REINFORCE",
            Method::Gpomdp => "GPOMDP",
            Method::Power => "PoWER",
            Method::CmaEs => "CMA-ES",
        }
    }

    /// A short identifier (CSV, file names).
    pub fn id(self) -> &'static str {
        match self {
            Method::EnacParams => "enac_params",
            Method::EnacActions => "enac_actions",
            Method::Reinforce => "reinforce",
            Method::Gpomdp => "gpomdp",
            Method::Power => "power",
            Method::CmaEs => "cmaes",
        }
    }

    /// Whether the method explores in parameter space (one perturbation per episode).
    pub fn explores_parameters(self) -> bool {
        matches!(self, Method::EnacParams | Method::Power | Method::CmaEs)
    }
}

/// Settings of an episodic-NAC method.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnacSettings {
    /// Exploration σ, in radians of the primitive (see [`StudySettings`]).
    pub sigma: f64,
    /// The KL bound ε per update ([`StepRule::KlBounded`]).
    pub epsilon: f64,
    /// Rollouts per update as a multiple of the least number `dim θ + 2`.
    pub rollout_factor: f64,
}

/// Settings of REINFORCE and GPOMDP (both with the variance-optimal baselines).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VanillaSettings {
    /// Exploration σ, in radians of the primitive (torque noise `σ·Kp_ii` on joint `i`).
    pub sigma: f64,
    /// The fixed step size α of `θ ← θ + αĝ` (unnormalized gradient of the return).
    pub alpha: f64,
    /// Rollouts per update.
    pub rollouts: usize,
}

/// Settings of PoWER and CMA-ES (everything else is the learner's default).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchSettings {
    /// The initial exploration σ (PoWER's perturbation σ, CMA-ES's step size σ₀), rad.
    pub sigma: f64,
}

/// Every setting of a study ([`StudySettings::full`] is the published one).
///
/// Exploration is set in the primitive's own unit, radians (a DMP weight and a goal offset
/// are both displacements of the desired joint angle, `nac_policy::dmp`): parameter-space
/// methods perturb θ by `σ`; action-space methods add torque noise `σ·Kp_ii` on joint `i`,
/// the torque the PD controller makes for a tracking error of `σ` rad. So one σ means the same
/// for every arm, whatever its inertia.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudySettings {
    /// Numbers of links `N`.
    pub links: Vec<usize>,
    /// Numbers of basis functions `K` per joint.
    pub bases: Vec<usize>,
    /// Seeds per (cell, method).
    pub seeds: usize,
    /// The methods.
    pub methods: Vec<Method>,
    /// The episode budget of a trial: `episodes_per_param · (dim θ + 2)`, clamped to
    /// `[min_episodes, max_episodes]`.
    pub episodes_per_param: usize,
    /// Lower clamp of the budget.
    pub min_episodes: usize,
    /// Upper clamp of the budget.
    pub max_episodes: usize,
    /// Episodic NAC in parameter space.
    pub enac_params: EnacSettings,
    /// Episodic NAC in action space.
    pub enac_actions: EnacSettings,
    /// REINFORCE and GPOMDP.
    pub vanilla: VanillaSettings,
    /// PoWER.
    pub power: SearchSettings,
    /// CMA-ES.
    pub cmaes: SearchSettings,
    /// The fraction of the best improvement a trial must reach (0.95).
    pub target_fraction: f64,
    /// Master seed.
    pub master_seed: u64,
}

impl StudySettings {
    /// The published study: N = 1, 2, 4, 7, 10 links × K = 5, 10, 20, all methods, 10 seeds.
    ///
    /// The methods' settings come from a pilot on the 2-link, K = 5 cell with other seeds
    /// (`docs/motor-control.md`), then are held fixed for every cell.
    pub fn full() -> Self {
        Self {
            links: vec![1, 2, 4, 7, 10],
            bases: vec![5, 10, 20],
            seeds: 10,
            methods: Method::ALL.to_vec(),
            episodes_per_param: 25,
            min_episodes: 800,
            max_episodes: 4_000,
            enac_params: EnacSettings { sigma: 0.1, epsilon: 0.5, rollout_factor: 1.5 },
            enac_actions: EnacSettings { sigma: 0.02, epsilon: 5.0, rollout_factor: 2.0 },
            vanilla: VanillaSettings { sigma: 0.02, alpha: 0.3, rollouts: 50 },
            power: SearchSettings { sigma: 0.1 },
            cmaes: SearchSettings { sigma: 0.1 },
            target_fraction: 0.95,
            master_seed: 2008,
        }
    }

    /// The CI-sized study: N = 1, 2 links, K = 5, 3 seeds, 800 episodes per trial.
    pub fn quick() -> Self {
        Self { links: vec![1, 2], bases: vec![5], seeds: 3, max_episodes: 800, ..Self::full() }
    }

    /// Checks the settings (errors name the field).
    pub fn validate(&self) -> Result<(), StudyError> {
        let bad = |name: &'static str, reason: String| Err(StudyError::InvalidSetting { name, reason });
        if self.links.is_empty() || self.links.iter().any(|&n| n == 0 || n > nac_env::arm::MAX_LINKS) {
            return bad("links", format!("need 1..={} links, got {:?}", nac_env::arm::MAX_LINKS, self.links));
        }
        if self.bases.is_empty() || self.bases.contains(&0) {
            return bad("bases", format!("need at least one basis function, got {:?}", self.bases));
        }
        if self.seeds == 0 {
            return bad("seeds", "need at least one seed".into());
        }
        if self.methods.is_empty() {
            return bad("methods", "need at least one method".into());
        }
        if self.min_episodes == 0 || self.min_episodes > self.max_episodes {
            return bad(
                "min_episodes",
                format!("need 0 < min_episodes <= max_episodes = {}", self.max_episodes),
            );
        }
        for (name, v) in [
            ("enac_params.sigma", self.enac_params.sigma),
            ("enac_params.epsilon", self.enac_params.epsilon),
            ("enac_actions.sigma", self.enac_actions.sigma),
            ("enac_actions.epsilon", self.enac_actions.epsilon),
            ("vanilla.sigma", self.vanilla.sigma),
            ("vanilla.alpha", self.vanilla.alpha),
            ("power.sigma", self.power.sigma),
            ("cmaes.sigma", self.cmaes.sigma),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, format!("must be finite and > 0, got {v:?}"));
            }
        }
        for (name, v) in [
            ("enac_params.rollout_factor", self.enac_params.rollout_factor),
            ("enac_actions.rollout_factor", self.enac_actions.rollout_factor),
        ] {
            if !(v.is_finite() && v >= 1.0) {
                return bad(name, format!("must be >= 1, got {v:?}"));
            }
        }
        if self.vanilla.rollouts < 2 {
            return bad("vanilla.rollouts", format!("need at least 2, got {}", self.vanilla.rollouts));
        }
        if !(self.target_fraction > 0.0 && self.target_fraction <= 1.0) {
            return bad("target_fraction", format!("must be in (0, 1], got {:?}", self.target_fraction));
        }
        Ok(())
    }

    /// The episode budget of a cell with `dim θ = d`.
    pub fn budget(&self, d: usize) -> usize {
        (self.episodes_per_param * (d + 2)).clamp(self.min_episodes, self.max_episodes)
    }

    /// A key of every setting that changes the result of a trial of `method`: the budget,
    /// the master seed and that method's own settings. Trials stored under one key can be
    /// reused by any study with the same key. FNV-1a (64 bit) of those settings' JSON, in hex.
    pub fn trial_key(&self, method: Method) -> String {
        let own = match method {
            Method::EnacParams => serde_json::to_value(self.enac_params),
            Method::EnacActions => serde_json::to_value(self.enac_actions),
            Method::Reinforce | Method::Gpomdp => serde_json::to_value(self.vanilla),
            Method::Power => serde_json::to_value(self.power),
            Method::CmaEs => serde_json::to_value(self.cmaes),
        }
        .unwrap_or_default();
        let json = serde_json::json!({
            "method": method.id(),
            "own": own,
            "budget": [self.episodes_per_param, self.min_episodes, self.max_episodes],
            "master_seed": self.master_seed,
        })
        .to_string();
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in json.bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        format!("{h:016x}")
    }

    /// Every trial of the study, in a fixed order (cell-major, then method, then seed).
    pub fn trials(&self) -> Vec<TrialSpec> {
        let mut out = Vec::new();
        for &links in &self.links {
            for &basis in &self.bases {
                for &method in &self.methods {
                    for seed in 0..self.seeds {
                        out.push(TrialSpec { links, basis, method, seed });
                    }
                }
            }
        }
        out
    }
}

/// The primitive episode of a cell: the reaching task of `links` links, `basis` basis
/// functions per joint, default gains, learned goal offsets.
pub fn cell_episode(links: usize, basis: usize) -> Result<PrimitiveEpisode, MotorError> {
    PrimitiveEpisode::new(ReachParams::reaching(links), DmpParams::with_basis(basis), Gains::default())
}

/// One trial: a cell, a method, a seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct TrialSpec {
    /// Links `N`.
    pub links: usize,
    /// Basis functions `K` per joint.
    pub basis: usize,
    /// The method.
    pub method: Method,
    /// The seed index.
    pub seed: usize,
}

impl TrialSpec {
    /// The random stream of this trial (distinct for distinct trials).
    fn stream(&self) -> u64 {
        let m = Method::ALL.iter().position(|&m| m == self.method).unwrap_or(0) as u64;
        ((self.links as u64 * 1_000 + self.basis as u64) * 16 + m) * 1_000_000 + self.seed as u64
    }
}

/// What a trial gave.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Trial {
    /// Which trial.
    pub spec: TrialSpec,
    /// `dim θ`.
    pub params: usize,
    /// The episode budget.
    pub budget: usize,
    /// `(episodes used, return of the mean)` after every update, starting with `(0, R₀)`; a
    /// mean whose simulation diverged scores `−∞` (`null` in JSON).
    #[serde(with = "curve_serde")]
    pub curve: Vec<(usize, f64)>,
    /// The learned mean θ at the end.
    pub final_theta: Vec<f64>,
    /// The mean θ with the best return of the run (the first, on ties).
    pub best_theta: Vec<f64>,
    /// Why the run ended (the executor's termination, as text).
    pub termination: String,
}

/// `−∞` (a diverged mean) as `null`, which JSON can hold.
mod curve_serde {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(curve: &[(usize, f64)], s: S) -> Result<S::Ok, S::Error> {
        let v: Vec<(usize, Option<f64>)> =
            curve.iter().map(|&(e, r)| (e, r.is_finite().then_some(r))).collect();
        v.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<(usize, f64)>, D::Error> {
        let v: Vec<(usize, Option<f64>)> = Vec::deserialize(d)?;
        Ok(v.into_iter().map(|(e, r)| (e, r.unwrap_or(f64::NEG_INFINITY))).collect())
    }
}

impl Trial {
    /// The best return of the mean over the run.
    pub fn best_return(&self) -> f64 {
        self.curve.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max)
    }

    /// The return of the mean at the end.
    pub fn final_return(&self) -> f64 {
        self.curve.last().map_or(f64::NEG_INFINITY, |p| p.1)
    }

    /// Episodes until the mean's return first reached `threshold` (`None`: never).
    pub fn episodes_to(&self, threshold: f64) -> Option<usize> {
        self.curve.iter().find(|p| p.1 >= threshold).map(|p| p.0)
    }
}

/// The action-space policy of `episode` at θ = 0 with torque noise `σ·Kp_ii` on joint `i`
/// (module docs of [`StudySettings`]).
pub fn action_policy(episode: &PrimitiveEpisode, sigma: f64) -> Result<PrimitivePolicy, StudyError> {
    let ctrl = episode.controller();
    let n = ctrl.n_joints();
    let kp = ctrl.gains().0;
    let noise: Vec<f64> = (0..n).map(|i| sigma * kp[i * n + i]).collect();
    Ok(PrimitivePolicy::new(ctrl.clone(), &episode.initial_params(), &noise)?)
}

fn score(episode: &PrimitiveEpisode, theta: &[f64]) -> f64 {
    episode.evaluate(theta).map_or(f64::NEG_INFINITY, |e| e.ret)
}

/// Runs one learner through the executor, scoring its mean after every update.
fn drive<E, L, U>(
    learner: &mut L,
    env: &E,
    episode: &PrimitiveEpisode,
    budget_updates: usize,
    rng: &mut Pcg64,
    episodes_of: impl Fn(&U) -> usize,
    mean_of: impl Fn(&L) -> Vec<f64>,
) -> Driven
where
    E: ?Sized,
    L: Learner<E, Update = U>,
    U: UpdateReport,
{
    let theta0 = mean_of(learner);
    let mut curve = vec![(0, score(episode, &theta0))];
    let mut best = (curve[0].1, theta0);
    let mut episodes = 0;
    let summary = Executor::new(Budget::updates(budget_updates))
        .observe_every(1, |l: &L, u: &U| {
            episodes += episodes_of(u);
            let theta = mean_of(l);
            let r = score(episode, &theta);
            if r > best.0 {
                best = (r, theta);
            }
            curve.push((episodes, r));
            true
        })
        .run(learner, env, rng);
    Driven {
        curve,
        final_theta: mean_of(learner),
        best_theta: best.1,
        termination: format!("{:?}", summary.reason),
    }
}

/// What [`drive`] returns.
struct Driven {
    curve: Vec<(usize, f64)>,
    final_theta: Vec<f64>,
    best_theta: Vec<f64>,
    termination: String,
}

/// Runs one trial.
///
/// Errors: the cell's task or a learner refused its settings ([`MotorError`]); a learner's
/// failure during the run is not an error but ends the trial (its `termination` says why,
/// its curve stops there).
pub fn run_trial(settings: &StudySettings, spec: TrialSpec) -> Result<Trial, StudyError> {
    let episode = cell_episode(spec.links, spec.basis)?;
    let d = episode.num_params();
    let budget = settings.budget(d);
    let theta0 = episode.initial_params();
    let mut rng = Pcg64::new(settings.master_seed as u128, spec.stream() as u128);
    let horizon = episode.task().horizon();
    let driven = match spec.method {
        Method::EnacParams => {
            let cfg = settings.enac_params;
            let pi = GaussianParameters::new(1, &theta0, &vec![cfg.sigma; d], SigmaMode::Fixed)?;
            let rollouts = ((d + 2) as f64 * cfg.rollout_factor).ceil() as usize;
            let params = EpisodicNacParams {
                critic: EpisodicNacCriticConfig { horizon: Horizon::Fixed(1), baseline: true },
                step: StepRule::KlBounded { epsilon: cfg.epsilon },
                rollouts_per_update: Some(rollouts),
            };
            let mut l = EpisodicNac::new(params, &episode, pi)?;
            drive(
                &mut l,
                &episode,
                &episode,
                budget.div_ceil(rollouts),
                &mut rng,
                |u: &EpisodicNacUpdate| u.estimate.n_rollouts,
                |l: &EpisodicNac<GaussianParameters>| l.policy().mean().to_vec(),
            )
        }
        Method::EnacActions => {
            let cfg = settings.enac_actions;
            let pi = action_policy(&episode, cfg.sigma)?;
            let rollouts = ((d + 2) as f64 * cfg.rollout_factor).ceil() as usize;
            let params = EpisodicNacParams {
                critic: EpisodicNacCriticConfig { horizon: Horizon::Fixed(horizon), baseline: true },
                step: StepRule::KlBounded { epsilon: cfg.epsilon },
                rollouts_per_update: Some(rollouts),
            };
            let task = episode.task();
            let mut l = EpisodicNac::new(params, task, pi)?;
            drive(
                &mut l,
                task,
                &episode,
                budget.div_ceil(rollouts),
                &mut rng,
                |u: &EpisodicNacUpdate| u.estimate.n_rollouts,
                |l: &EpisodicNac<_>| l.policy().params().to_vec(),
            )
        }
        Method::Reinforce | Method::Gpomdp => {
            let cfg = settings.vanilla;
            let pi = action_policy(&episode, cfg.sigma)?;
            let estimator =
                if spec.method == Method::Reinforce { Estimator::Reinforce } else { Estimator::Gpomdp };
            let params = PolicyGradientParams {
                estimator: PolicyGradientEstimatorConfig {
                    estimator,
                    baseline: Baseline::VarianceOptimal,
                    horizon: Horizon::Fixed(horizon),
                },
                alpha: cfg.alpha,
                normalized: false,
                rollouts_per_update: cfg.rollouts,
            };
            let task = episode.task();
            let mut l = PolicyGradientAscent::new(params, task, pi)?;
            drive(
                &mut l,
                task,
                &episode,
                budget.div_ceil(cfg.rollouts),
                &mut rng,
                |u: &PolicyGradientUpdate| u.estimate.n_rollouts,
                |l: &PolicyGradientAscent<_>| l.policy().params().to_vec(),
            )
        }
        Method::Power => {
            let pi = GaussianParameters::new(1, &theta0, &vec![settings.power.sigma; d], SigmaMode::Fixed)?;
            let params = PowerParams::default();
            let per = params.rollouts_per_update;
            let mut l = Power::new(params, &episode, pi)?;
            drive(
                &mut l,
                &episode,
                &episode,
                budget.div_ceil(per),
                &mut rng,
                |_: &PowerUpdate| per,
                |l: &Power| l.mean().to_vec(),
            )
        }
        Method::CmaEs => {
            let params = CmaEsParams { sigma0: settings.cmaes.sigma, ..CmaEsParams::default() };
            let mut l = CmaEs::new(params, &episode, &theta0)?;
            let per = l.population();
            drive(
                &mut l,
                &episode,
                &episode,
                budget.div_ceil(per),
                &mut rng,
                |_: &CmaEsUpdate| per,
                |l: &CmaEs| l.mean().to_vec(),
            )
        }
    };
    let Driven { curve, final_theta, best_theta, termination } = driven;
    Ok(Trial { spec, params: d, budget, curve, final_theta, best_theta, termination })
}

/// Every trial of a study, run on rayon's pool (the order of the result is
/// [`StudySettings::trials`]'s, whatever the thread count); `progress` is called after each
/// trial with the number done.
pub fn run_study(
    settings: &StudySettings,
    progress: impl Fn(usize) + Sync,
) -> Result<Vec<Trial>, StudyError> {
    settings.validate()?;
    let specs = settings.trials();
    let done = std::sync::atomic::AtomicUsize::new(0);
    specs
        .par_iter()
        .map(|&spec| {
            let t = run_trial(settings, spec);
            progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
            t
        })
        .collect()
}

/// The summary of one (cell, method) over its seeds.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CellSummary {
    /// Links `N`.
    pub links: usize,
    /// Basis functions `K`.
    pub basis: usize,
    /// `dim θ`.
    pub params: usize,
    /// The method.
    pub method: Method,
    /// The episode budget.
    pub budget: usize,
    /// `R₀`, the return of `θ = 0`.
    pub initial_return: f64,
    /// `R*`, the best return of any method and seed in the cell.
    pub best_return: f64,
    /// `R₀ + f (R* − R₀)`.
    pub threshold: f64,
    /// Episodes to the threshold per seed (`None`: censored).
    pub episodes: Vec<Option<usize>>,
    /// Median of the episodes (`+∞` when more than half are censored).
    pub median: f64,
    /// First quartile.
    pub q25: f64,
    /// Third quartile.
    pub q75: f64,
    /// Median over the seeds of the final return of the mean.
    pub final_return_median: f64,
}

/// The `p`-quantile (linear interpolation between order statistics, `0 ≤ p ≤ 1`) of
/// `sorted` (ascending, `+∞` allowed, not empty).
pub fn quantile(sorted: &[f64], p: f64) -> f64 {
    let h = p * (sorted.len() - 1) as f64;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    if lo == hi || sorted[lo] == sorted[hi] {
        return sorted[lo];
    }
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Summarizes trials per (cell, method), in the order the cells and methods first appear.
pub fn summarize(trials: &[Trial], target_fraction: f64) -> Vec<CellSummary> {
    let mut cells: Vec<(usize, usize)> = Vec::new();
    let mut methods: Vec<Method> = Vec::new();
    for t in trials {
        if !cells.contains(&(t.spec.links, t.spec.basis)) {
            cells.push((t.spec.links, t.spec.basis));
        }
        if !methods.contains(&t.spec.method) {
            methods.push(t.spec.method);
        }
    }
    let mut out = Vec::new();
    for &(links, basis) in &cells {
        let in_cell: Vec<&Trial> =
            trials.iter().filter(|t| (t.spec.links, t.spec.basis) == (links, basis)).collect();
        let r0 = in_cell[0].curve[0].1;
        let best = in_cell.iter().map(|t| t.best_return()).fold(f64::NEG_INFINITY, f64::max);
        let threshold = r0 + target_fraction * (best - r0);
        for &method in &methods {
            let mine: Vec<&&Trial> = in_cell.iter().filter(|t| t.spec.method == method).collect();
            if mine.is_empty() {
                continue;
            }
            let episodes: Vec<Option<usize>> = mine.iter().map(|t| t.episodes_to(threshold)).collect();
            let mut v: Vec<f64> = episodes.iter().map(|e| e.map_or(f64::INFINITY, |e| e as f64)).collect();
            v.sort_by(f64::total_cmp);
            let mut finals: Vec<f64> = mine.iter().map(|t| t.final_return()).collect();
            finals.sort_by(f64::total_cmp);
            out.push(CellSummary {
                links,
                basis,
                params: mine[0].params,
                method,
                budget: mine[0].budget,
                initial_return: r0,
                best_return: best,
                threshold,
                episodes,
                median: quantile(&v, 0.5),
                q25: quantile(&v, 0.25),
                q75: quantile(&v, 0.75),
                final_return_median: quantile(&finals, 0.5),
            });
        }
    }
    out
}
