//! # nac-algo
//!
//! The learning algorithms of the paper and their relatives, all written against the public
//! traits ([`nac_env::Environment`], [`nac_policy::Policy`], [`nac_policy::Basis`]) so they
//! run on any environment, policy and basis that fit.
//!
//! | algorithm | file |
//! |---|---|
//! | the `Learner` trait, the `Executor`, `Budget`, `Termination` | `learner.rs` |
//! | step-size rules (fixed, KL-bounded) | `step_rule.rs` |
//! | LSTD-Q(λ) critic (Table 1), exact and recursive | `lstd_q.rs` |
//! | convergence tests of the actor (angle test, window) | `convergence.rs` |
//! | Natural Actor-Critic learner loop (Table 1) | `nac.rs` |
//! | episodic NAC (NC-2008 Table 2) | `episodic_nac.rs` |
//! | true vanilla gradient ascent and its learning-rate search | `true_gradient.rs` |
//! | REINFORCE and GPOMDP, with and without the optimal baseline | `reinforce.rs` |
//! | Sutton's actor-critic (Section 4.1) | `actor_critic.rs` |
//! | ε-soft SARSA (Section 4.1) | `sarsa.rs` |
//! | natural gradient of the tabular Gibbs policy and its exact ascent (Section 4.1) | `tabular_natural.rs` |
//! | Bradtke's LQR Q-learning (Section 4.2) | `bradtke.rs` |
//! | PoWER, reward-weighted parameter-space search (Kober & Peters 2008/2011) | `power.rs` |
//! | CMA-ES, the black-box reference (Hansen 2016) | `cmaes.rs` |

pub mod actor_critic;
pub mod bradtke;
pub mod cmaes;
pub mod convergence;
pub mod episodic_nac;
pub mod error;
pub mod learner;
pub mod lstd_q;
pub mod nac;
pub mod power;
pub mod reinforce;
pub mod sarsa;
pub mod step_rule;
mod tabular_loop;
pub mod tabular_natural;
pub mod true_gradient;

pub use error::AlgoError;

// the learner interface
pub use learner::{
    Budget, Conclusion, Executor, Iteration, Learner, Progress, RunSummary, Termination, UpdateReport, run,
};
pub use step_rule::StepRule;

// the Natural Actor-Critic (Table 1) and its parts
pub use convergence::ConvergenceTest;
pub use lstd_q::{CriticSolver, LstdQ, LstdQConfig};
pub use nac::{Nac, NacParams, NacUpdate, StepEvent, default_quadratic_basis};
/// The random generator the workspace's tests and examples use (any `rand::Rng` works).
pub use rand_pcg::Pcg64;

// exact ascent, REINFORCE/GPOMDP, episodic NAC
pub use episodic_nac::{
    EpisodicNac, EpisodicNacCritic, EpisodicNacCriticConfig, EpisodicNacEstimate, EpisodicNacParams,
    EpisodicNacUpdate,
};
pub use reinforce::{
    Baseline, Estimator, GradientEstimate, Horizon, PolicyGradientAscent, PolicyGradientEstimator,
    PolicyGradientEstimatorConfig, PolicyGradientParams, PolicyGradientUpdate,
};
pub use true_gradient::{
    AscentKind, ExactAscent, ExactAscentParams, ExactAscentUpdate, PolicyRun, RateSearchResult, RateTrial,
    largest_convergent_rate,
};

// Section 4.1: Sutton's actor-critic, ε-soft SARSA, the exact tabular natural gradient
pub use actor_critic::{ActorCritic, ActorCriticParams, RunStats, Schedule, Transition};
pub use sarsa::{Sarsa, SarsaParams};
pub use tabular_natural::{TabularNatural, TabularNaturalParams, TabularNaturalUpdate, TabularSolve};

// Section 4.2: Bradtke's LQR Q-learning
pub use bradtke::{BradtkeIteration, BradtkeLearner, BradtkeParams, QCritic, TargetAction};

// parameter-space policy search: PoWER and CMA-ES
/// The user guide's example, compiled and run as a doc-test.
#[cfg(doctest)]
#[doc = include_str!("../../../docs/algorithms-policy-search.md")]
pub struct PolicySearchGuide;
pub use cmaes::{CmaEs, CmaEsParams, CmaEsUpdate};
pub use power::{Power, PowerParams, PowerUpdate, ReturnTransform};

/// Everything a first program needs: `use nac_algo::prelude::*;` (with `nac_env::prelude`
/// and `nac_policy::prelude` for the environments and policies).
pub mod prelude {
    pub use crate::{
        AlgoError, AscentKind, Baseline, BradtkeLearner, BradtkeParams, Budget, Conclusion, ConvergenceTest,
        CriticSolver, EpisodicNac, EpisodicNacCriticConfig, EpisodicNacParams, Estimator, ExactAscent,
        ExactAscentParams, Executor, Horizon, Iteration, Learner, Nac, NacParams, NacUpdate, Pcg64,
        default_quadratic_basis,
        PolicyGradientAscent, PolicyGradientParams, Progress, RunSummary, StepRule, Termination,
        UpdateReport, run,
    };
    // Section 4.1: the tabular learners
    pub use crate::{
        ActorCritic, ActorCriticParams, Sarsa, SarsaParams, Schedule, TabularNatural, TabularNaturalParams,
        TabularNaturalUpdate, TabularSolve, Transition,
    };
    // parameter-space policy search
    pub use crate::{CmaEs, CmaEsParams, Power, PowerParams, ReturnTransform};
}
