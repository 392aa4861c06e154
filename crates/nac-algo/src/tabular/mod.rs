//! The tabular learners of Section 4.1: earlier algorithms as special cases of the natural
//! actor-critic on a discrete MDP.
//!
//! - [`actor_critic`]: Sutton's actor-critic (tabular Gibbs actor, TD(0) critic), whose
//!   update is NAC's in expectation (`w_xu = A(x,u)`).
//! - [`sarsa`]: ε-soft SARSA, whose TD update approximates the step `w_xu = ε A(x,u)`.
//! - [`tabular_natural`]: the exact tabular natural gradient from the discrete oracle, and
//!   the learner that ascends it.
//! - [`Schedule`]: the step-size and temperature schedules of the two TD learners.
//! - `tabular_loop` (crate-private): the per-transition skeleton the two TD learners share,
//!   and what it reports ([`Transition`], [`RunStats`]).
//! - `table` (crate-private): the `|S| × |A|` table's size and index checks and its argmax.

pub mod actor_critic;
pub mod sarsa;
mod schedule;
mod table;
pub(crate) mod tabular_loop;
pub mod tabular_natural;

pub use schedule::Schedule;
pub use tabular_loop::{RunStats, Transition};
