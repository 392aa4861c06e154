//! The vanilla policy gradients the paper compares against (Section 3.1, Eq. 4; Section 5).
//!
//! - [`true_gradient`]: exact gradient ascent on the LQR oracle, the vanilla baseline of
//!   Fig. 1 and Fig. 2 (with its exact natural counterpart for the same comparison) and the
//!   learning-rate search.
//! - [`reinforce`]: the sample-based estimators, episodic REINFORCE and GPOMDP with and
//!   without the variance-optimal baseline, and a learner that ascends them.

pub mod reinforce;
pub mod true_gradient;
