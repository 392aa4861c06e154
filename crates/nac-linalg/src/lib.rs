#![doc = include_str!("../README.md")]
//!
//! ## Contents
//!
//! The dense `f64` kernel of nac, built on [faer](https://docs.rs/faer) but exposing only
//! plain types ([`Matrix`], slices), so that calling crates compile fast and stay fast in
//! debug builds.
//!
//! | need | item | file |
//! |---|---|---|
//! | square solve (LU, partial pivoting) with condition check | [`solve()`], [`Lu`] | `solve.rs` |
//! | allocation-free in-place LU solve for hot loops | [`lu_solve_in_place`] | `dense_lu.rs` |
//! | matrix products on row-major slices (a batch's layers) | [`gemm()`], [`RowMajor`] | `gemm.rs` |
//! | SPD solve (Cholesky) with condition check | [`solve_spd`], [`solve_spd_with`] | `solve.rs` |
//! | ridge solve `(A + δI)x = b`, δ explicit | [`solve_ridge`] | `solve.rs` |
//! | least squares, minimum-norm least squares | [`lstsq()`], [`lstsq_min_norm`] | `lstsq.rs` |
//! | recursive inverse under `A ← βA + uvᵀ` | [`RecursiveInverse`] | `sherman_morrison.rs` |
//! | run-time instruction-set choice, the same bits on every path | [`simd`], [`KernelPath`] | `simd.rs` |
//! | `X = Q + γFᵀXF` | [`discounted_lyapunov`] | `lyapunov.rs` |
//! | discounted DARE | [`discounted_dare`] | `riccati.rs` |
//! | symmetric eigendecomposition with eigenvectors (faer; Jacobi as a second route) | [`symmetric_eigen`], [`jacobi_eigen_in_place`] | `eigen.rs` |
//! | Kronecker, symmetric part, spectral radius, parameter blocks | [`kron`], … | `helpers.rs` |
//!
//! Every failure is a [`LinalgError`] naming the quantity: a singular or ill-conditioned
//! matrix (with its condition number), a non-finite input, an unstable closed loop, a
//! non-stabilizable pair, an iteration that did not converge.

pub mod dense_lu;
pub mod eigen;
pub mod error;
pub mod gemm;
pub mod helpers;
pub mod lstsq;
pub mod lyapunov;
pub mod matrix;
pub mod riccati;
pub mod sherman_morrison;
pub mod simd;
pub mod solve;

pub use dense_lu::{condition_in_place, lu_invert_in_place, lu_solve_in_place, norm_1_row_major};
pub use eigen::{SymmetricEigen, jacobi_eigen_in_place, symmetric_eigen};
pub use error::{LinalgError, Result};
pub use gemm::{RowMajor, gemm};
pub use helpers::{
    block_from_params, block_into_params, kron, spectral_radius, symmetric_eigenvalues, symmetric_part,
};
pub use lstsq::{LstsqSolution, MinNormWorkspace, lstsq, lstsq_min_norm};
pub use lyapunov::{discounted_lyapunov, discounted_spectral_radius, lyapunov_residual};
pub use matrix::{Matrix, add_outer, dot, norm2, quadratic_form};
pub use riccati::{RiccatiSolution, discounted_dare, optimal_gain, riccati_residual};
pub use sherman_morrison::RecursiveInverse;
pub use simd::KernelPath;
pub use solve::{
    DEFAULT_MAX_CONDITION, Lu, SolveOptions, condition_number, inverse, is_positive_definite, solve,
    solve_ridge, solve_spd, solve_spd_with, solve_with,
};

#[cfg(test)]
pub(crate) mod testing;
