//! A validated experiment, ready to run: what [`prepare`](crate::prepare::prepare) makes of
//! a configuration and what every trial ([`crate::trial`]) starts from. The recipe of each
//! trial's initial policy ([`PolicyPlan`]), the algorithm as the library's own parameter
//! types ([`AlgoPlan`]), the limits of a trial ([`Limits`]), and the whole ([`Prepared`]).

use crate::build::{AnyBasis, AnyEnv, AnyPolicy, Oracle};
use crate::config::RunConfig;
use nac_algo::{
    ActorCriticParams, BradtkeParams, EpisodicNacParams, ExactAscentParams, NacParams, PolicyGradientParams,
    SarsaParams, TabularNaturalParams,
};
use nac_linalg::Matrix;
use nac_policy::{
    EpsilonSoft, GibbsLinear, GibbsTabular, LinearGaussian, OneHotActionFeatures, Policy, SigmaParam,
};
use rand::RngExt;

/// How the initial gain of a linear-Gaussian policy is chosen.
#[derive(Debug, Clone)]
pub enum GainInit {
    /// The given gain, row-major.
    Fixed(Vec<f64>),
    /// `K*·(1 + U(−s, s))`, redrawn until discounted-stable.
    Spread {
        /// `K*`, row-major.
        k_star: Vec<f64>,
        /// `s`.
        spread: f64,
    },
}

/// How the initial σ is chosen.
#[derive(Debug, Clone)]
pub enum SigmaInit {
    /// The given σ.
    Fixed(Vec<f64>),
    /// `U(lo, hi)` per action.
    Range(f64, f64),
}

/// The recipe for each trial's initial policy.
#[derive(Debug, Clone)]
pub enum PolicyPlan {
    /// A linear-Gaussian policy.
    Gaussian {
        /// State dimension.
        n: usize,
        /// Action dimension.
        m: usize,
        /// Initial gain.
        gain: GainInit,
        /// Initial σ.
        sigma: SigmaInit,
        /// σ parameterization.
        param: SigmaParam,
    },
    /// A tabular Gibbs policy.
    Gibbs {
        /// States.
        n_states: usize,
        /// Actions.
        n_actions: usize,
        /// Initial table.
        theta: Vec<f64>,
    },
    /// A softmax over linear state–action features `φ(s, a) = e_a ⊗ φ_B(s)`: the initial
    /// policy itself (the same in every trial).
    GibbsLinear(Box<GibbsLinear<OneHotActionFeatures<AnyBasis>>>),
    /// An ε-soft policy.
    Soft {
        /// States.
        n_states: usize,
        /// Actions.
        n_actions: usize,
        /// Initial Q-table.
        q: Vec<f64>,
        /// Temperature.
        epsilon: f64,
    },
}

/// The algorithm, as the library's own parameter types.
#[derive(Debug, Clone)]
pub enum AlgoPlan {
    /// NAC.
    Nac(NacParams),
    /// Exact ascent.
    TrueGradient(ExactAscentParams),
    /// REINFORCE / GPOMDP ascent.
    PolicyGradient(PolicyGradientParams),
    /// Episodic NAC.
    EpisodicNac(EpisodicNacParams),
    /// ε-soft SARSA.
    Sarsa(SarsaParams),
    /// Sutton's actor-critic.
    ActorCritic(ActorCriticParams),
    /// Exact tabular natural gradient ascent.
    TabularNatural(TabularNaturalParams),
    /// Bradtke's Q-learning.
    Bradtke(BradtkeParams),
}

/// The validated limits of a trial.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Environment-step cap (`usize::MAX` when not given).
    pub max_steps: usize,
    /// Update cap (`usize::MAX` when not given).
    pub max_updates: usize,
    /// The executor's convergence threshold on a parameter step.
    pub min_step_norm: f64,
    /// Curve resolution (updates, or steps for step-wise learners).
    pub record_every: usize,
}

/// A validated experiment.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The parsed configuration.
    pub config: RunConfig,
    /// The label of plots and the summary.
    pub name: String,
    /// The environment (shared by every trial).
    pub env: AnyEnv,
    /// Its oracle.
    pub oracle: Oracle,
    /// `J*`, when known.
    pub j_star: Option<f64>,
    /// The critic's basis (NAC).
    pub basis: Option<AnyBasis>,
    /// Each trial's initial policy.
    pub policy: PolicyPlan,
    /// The algorithm.
    pub algo: AlgoPlan,
    /// The limits.
    pub limits: Limits,
    /// Number of trials.
    pub trials: usize,
}

impl PolicyPlan {
    /// Number of policy parameters.
    pub fn num_params(&self) -> usize {
        match self {
            PolicyPlan::Gaussian { n, m, .. } => m * n + m,
            PolicyPlan::Gibbs { theta, .. } => theta.len(),
            PolicyPlan::GibbsLinear(p) => p.num_params(),
            PolicyPlan::Soft { q, .. } => q.len(),
        }
    }

    /// Trial `trial`'s initial policy; random parts draw from `rng` (the trial's init stream).
    pub fn initial<R: rand::Rng + ?Sized>(&self, oracle: &Oracle, rng: &mut R) -> Result<AnyPolicy, String> {
        match self {
            PolicyPlan::Gaussian { n, m, gain, sigma, param } => {
                let sigma = match sigma {
                    SigmaInit::Fixed(s) => s.clone(),
                    SigmaInit::Range(lo, hi) => {
                        (0..*m).map(|_| lo + (hi - lo) * rng.random::<f64>()).collect()
                    }
                };
                let k = match gain {
                    GainInit::Fixed(k) => k.clone(),
                    GainInit::Spread { k_star, spread } => {
                        let Oracle::Lqr(lqr) = oracle else {
                            return Err("gain_spread needs an LQR oracle".into());
                        };
                        let mut found = None;
                        for _ in 0..1000 {
                            let k: Vec<f64> = k_star
                                .iter()
                                .map(|k| k * (1.0 + spread * (2.0 * rng.random::<f64>() - 1.0)))
                                .collect();
                            let km = Matrix::from_row_major(*m, *n, k.clone()).map_err(|e| e.to_string())?;
                            if lqr.scaled_radius(&km).map_err(|e| e.to_string())? < 1.0 {
                                found = Some(k);
                                break;
                            }
                        }
                        found.ok_or("no discounted-stable gain in 1000 draws of gain_spread")?
                    }
                };
                LinearGaussian::new(*n, *m, &k, &sigma, *param)
                    .map(AnyPolicy::Gaussian)
                    .map_err(|e| e.to_string())
            }
            PolicyPlan::Gibbs { n_states, n_actions, theta } => {
                GibbsTabular::new(*n_states, *n_actions, theta)
                    .map(AnyPolicy::Gibbs)
                    .map_err(|e| e.to_string())
            }
            PolicyPlan::GibbsLinear(p) => Ok(AnyPolicy::GibbsLinear(p.clone())),
            PolicyPlan::Soft { n_states, n_actions, q, epsilon } => {
                EpsilonSoft::new(*n_states, *n_actions, q, *epsilon)
                    .map(AnyPolicy::Soft)
                    .map_err(|e| e.to_string())
            }
        }
    }
}
