//! # nac-algo
//!
//! The learning algorithms of the paper and their relatives, all written against the public
//! traits ([`nac_env::Environment`], [`nac_policy::Policy`], [`nac_policy::Basis`]) so they
//! run on any environment, policy and basis that fit.
//!
//! | algorithm | file |
//! |---|---|
//! | LSTD-Q(λ) critic (Table 1), exact and recursive | `lstd_q.rs` |
//! | convergence tests of the actor (angle test, window) | `convergence.rs` |
//! | Natural Actor-Critic learner loop (Table 1) | `nac.rs` |
//! | episodic NAC (NC-2008 Table 2) | `episodic_nac.rs` |
//! | true vanilla gradient ascent and its learning-rate search | `true_gradient.rs` |
//! | REINFORCE and GPOMDP, with and without the optimal baseline | `reinforce.rs` |
//! | Sutton's actor-critic (Section 4.1) | `actor_critic.rs` |
//! | ε-soft SARSA (Section 4.1) | `sarsa.rs` |
//! | natural gradient of the tabular Gibbs policy (exact, Section 4.1) | `tabular_natural.rs` |
//! | Bradtke's LQR Q-learning (Section 4.2) | `bradtke.rs` |

pub mod actor_critic;
mod batch_loop;
pub mod bradtke;
pub mod convergence;
pub mod episodic_nac;
pub mod error;
pub mod lstd_q;
pub mod nac;
pub mod reinforce;
pub mod sarsa;
mod tabular_loop;
pub mod tabular_natural;
pub mod true_gradient;

pub use error::AlgoError;

// exact ascent, REINFORCE/GPOMDP, episodic NAC
pub use episodic_nac::{EpisodicNac, EpisodicNacConfig, EpisodicNacCritic, EpisodicNacEstimate};
pub use reinforce::{GradientEstimate, PolicyGradientAscent, PolicyGradientConfig, PolicyGradientEstimator};
pub use true_gradient::{
    AscentKind, AscentTermination, ExactAscent, ExactAscentConfig, RateSearchResult, largest_convergent_rate,
};

// Section 4.1: Sutton's actor-critic, ε-soft SARSA, the exact tabular natural gradient
pub use actor_critic::{ActorCritic, ActorCriticConfig, Schedule};
pub use sarsa::{Sarsa, SarsaConfig};
pub use tabular_natural::TabularSolve;
