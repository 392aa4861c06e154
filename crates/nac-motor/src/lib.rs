#![doc = include_str!("../README.md")]
//!
//! ## Contents
//!
//! Motor control with the workspace's learners (issue 15): the planar arm's reaching tasks
//! (`nac_env::ReachingTask`) driven by dynamic movement primitives
//! (`nac_policy::dmp`), in the two formulations of policy search for motor skills:
//!
//! - **action space** (per-step torque noise): the environment is the `ReachingTask`, the
//!   policy `nac_policy::PrimitivePolicy` ([`PrimitiveEpisode::action_space_policy`]);
//!   learners roll out with `Horizon::Fixed(horizon)`;
//! - **parameter space** (one perturbation of the primitive's parameters per episode): the
//!   environment is [`PrimitiveEpisode`], a one-step environment whose action is the whole
//!   parameter vector and whose reward is the episode's return; learners roll out with
//!   `Horizon::Fixed(1)`.
//!
//! Both use one [`nac_policy::PrimitiveController`], so the same θ has the same return on
//! both routes when the noise is zero. See `docs/environments-arm.md`.
//!
//! [`study`] is the scaling study of `docs/motor-control.md` (`cargo xtask motor`): episodes
//! to learn the reach for six methods against the number of primitive parameters.

pub mod episode;
pub mod study;

pub use episode::{Evaluation, Frame, Gains, MotorError, PrimitiveEpisode};
