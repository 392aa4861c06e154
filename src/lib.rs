//! # nac
//!
//! Umbrella crate of the Natural Actor-Critic workspace: it re-exports the focused crates so
//! that one dependency gives the whole toolbox. See `docs/architecture.md`.

pub use nac_algo as algo;
pub use nac_env as env;
pub use nac_linalg as linalg;
pub use nac_policy as policy;
