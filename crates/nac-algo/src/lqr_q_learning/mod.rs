//! Bradtke's LQR Q-learning (Section 4.2, Eq. 13–14): policy iteration on a
//! linear-quadratic problem with an LSTD(0) quadratic Q-critic, and its exact equivalence
//! with one natural-gradient step of size `α = 1/(2σ²h)`.
//!
//! - [`bradtke`]: the learner, its Q-critic and the greedy improvement.

pub mod bradtke;
