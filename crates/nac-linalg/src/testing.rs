//! proptest strategies shared by the kernel's tests.

use crate::Matrix;
use proptest::prelude::*;

/// An `r × c` matrix with entries in `[-1, 1]`.
pub fn matrix(r: usize, c: usize) -> impl Strategy<Value = Matrix> {
    proptest::collection::vec(-1.0f64..1.0, r * c).prop_map(move |d| Matrix::from_row_major(r, c, d).unwrap())
}

/// A well-conditioned square matrix: random entries plus a dominant diagonal.
pub fn well_conditioned(n: usize) -> impl Strategy<Value = Matrix> {
    matrix(n, n).prop_map(move |mut m| {
        for i in 0..n {
            m[(i, i)] += if m[(i, i)] >= 0.0 { n as f64 } else { -(n as f64) };
        }
        m
    })
}

/// A symmetric positive-definite matrix `MMᵀ + I`.
pub fn spd(n: usize) -> impl Strategy<Value = Matrix> {
    matrix(n, n).prop_map(move |m| m.matmul(&m.transpose()).unwrap().add(&Matrix::identity(n)).unwrap())
}

/// A vector with entries in `[-1, 1]`.
pub fn vector(n: usize) -> impl Strategy<Value = Vec<f64>> {
    proptest::collection::vec(-1.0f64..1.0, n)
}

/// `max_i |a_i − b_i|`.
pub fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// NaN, `+inf` or `-inf`.
pub fn non_finite() -> impl Strategy<Value = f64> {
    prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)]
}
