//! Umbrella crate of the Natural Actor-Critic workspace: it re-exports the focused crates so
//! that one dependency gives the whole toolbox (`nac::algo`, `nac::env`, `nac::linalg`,
//! `nac::policy`). See `docs/architecture.md`. Its documentation is the README, whose code
//! is compiled and run as a doctest:
//!
#![doc = include_str!("../README.md")]

pub use nac_algo as algo;
pub use nac_env as env;
pub use nac_linalg as linalg;
pub use nac_policy as policy;
