//! The Rust code of the guides under `docs/`, compiled and run as doctests by
//! `cargo test --workspace` (this crate is not published: the guides are outside every
//! published crate, and a packaged crate cannot read a file outside itself).
//!
//! Each guide is the documentation of one item below, built only for doctests.
//!
//! The crate's integration tests (`tests/`) test the other files shipped under `docs/`, for
//! the same reason: `shipped_configs.rs` runs every config of `docs/configs/` (two of them
//! to their published numbers) and mutates them in property tests, `shipped_sweep.rs`
//! checks the sweep `docs/sweeps/fig2-alpha.toml` and reproduces its published aggregate.

/// `docs/algorithms-policy-search.md`: CMA-ES and PoWER on the rotated ellipsoid.
#[cfg(doctest)]
#[doc = include_str!("../../../docs/algorithms-policy-search.md")]
pub struct PolicySearchGuide;

/// `docs/environments-arm.md`: the planar arm's reaching task on both routes.
#[cfg(doctest)]
#[doc = include_str!("../../../docs/environments-arm.md")]
pub struct EnvironmentsArmGuide;

/// `docs/motor-control.md`: one trial of the motor-control scaling study.
#[cfg(doctest)]
#[doc = include_str!("../../../docs/motor-control.md")]
pub struct MotorControlGuide;
