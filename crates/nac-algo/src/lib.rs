#![doc = include_str!("../README.md")]
//!
//! ## The families, with their modules
//!
//! | family (module) | paper | what it holds |
//! |---|---|---|
//! | [`natural_gradient`] | Section 3, Table 1; NC-2008 Table 2 | the Natural Actor-Critic ([`nac`]), its LSTD-Q(λ) critic ([`lstd_q`]) and convergence test ([`convergence`]); episodic NAC ([`episodic_nac`]) |
//! | [`vanilla_gradient`] | Section 3.1 (Eq. 4), Fig. 1–2 | exact gradient ascent on the LQR oracle and its rate search ([`true_gradient`]); REINFORCE and GPOMDP ([`reinforce`]) |
//! | [`tabular`] | Section 4.1 | Sutton's actor-critic ([`actor_critic`]), ε-soft SARSA ([`sarsa`]), the exact tabular natural gradient ([`tabular_natural`]) |
//! | [`lqr_q_learning`] | Section 4.2 (Eq. 13–14) | Bradtke's LQR Q-learning ([`bradtke`]) |
//! | [`policy_search`] | beyond the paper (Kober & Peters; Hansen) | PoWER ([`power`]) and CMA-ES ([`cmaes`]) |
//!
//! Shared by all, at the top level: the [`Learner`] trait, the [`Executor`], [`Budget`] and
//! [`Termination`] (`learner.rs`); the step-size rules, fixed or KL-bounded ([`StepRule`],
//! `step_rule.rs`); the crate's error ([`AlgoError`], `error.rs`).
//!
//! The old flat module paths (`nac_algo::nac`, `nac_algo::reinforce`, …) are re-exports of
//! the modules inside their family, so `nac_algo::nac::Nac` and
//! `nac_algo::natural_gradient::nac::Nac` name the same type.

pub mod error;
pub mod learner;
pub mod lqr_q_learning;
pub mod natural_gradient;
pub mod policy_search;
pub mod step_rule;
pub mod tabular;
pub mod vanilla_gradient;

// the old flat module paths, kept as re-exports of the moved modules
pub use lqr_q_learning::bradtke;
pub use natural_gradient::{convergence, episodic_nac, lstd_q, nac};
pub use policy_search::{cmaes, power};
pub use tabular::{actor_critic, sarsa, tabular_natural};
pub use vanilla_gradient::{reinforce, true_gradient};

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
pub use actor_critic::{ActorCritic, ActorCriticParams};
pub use sarsa::{Sarsa, SarsaParams};
pub use tabular::{RunStats, Schedule, Transition};
pub use tabular_natural::{TabularNatural, TabularNaturalParams, TabularNaturalUpdate, TabularSolve};

// Section 4.2: Bradtke's LQR Q-learning
pub use bradtke::{BradtkeIteration, BradtkeLearner, BradtkeParams, QCritic, TargetAction};

// parameter-space policy search: PoWER and CMA-ES
pub use cmaes::{CmaEs, CmaEsParams, CmaEsUpdate};
pub use power::{Power, PowerParams, PowerUpdate, ReturnTransform};

/// Everything a first program needs: `use nac_algo::prelude::*;` (with `nac_env::prelude`
/// and `nac_policy::prelude` for the environments and policies).
pub mod prelude {
    pub use crate::{
        AlgoError, AscentKind, Baseline, BradtkeLearner, BradtkeParams, Budget, Conclusion, ConvergenceTest,
        CriticSolver, EpisodicNac, EpisodicNacCriticConfig, EpisodicNacParams, Estimator, ExactAscent,
        ExactAscentParams, Executor, Horizon, Iteration, Learner, Nac, NacParams, NacUpdate, Pcg64,
        PolicyGradientAscent, PolicyGradientParams, Progress, RunSummary, StepRule, Termination,
        UpdateReport, default_quadratic_basis, run,
    };
    // Section 4.1: the tabular learners
    pub use crate::{
        ActorCritic, ActorCriticParams, Sarsa, SarsaParams, Schedule, TabularNatural, TabularNaturalParams,
        TabularNaturalUpdate, TabularSolve, Transition,
    };
    // parameter-space policy search
    pub use crate::{CmaEs, CmaEsParams, Power, PowerParams, ReturnTransform};
}
