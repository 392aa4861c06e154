//! Matrix products on row-major slices, `C ← αAB (+ C)`, by faer's blocked kernels.
//!
//! For the batch learners, whose matrices are slices they own (`rows × cols`, row-major) and
//! whose products are too large for hand-written loops to be fast: the MLP's Gauss–Newton
//! product over a batch is a handful of `N × 64 × 64` products per conjugate-gradient step.
//! Sequential (faer's `Par::Seq`): the bits do not depend on a thread count, and a batch
//! learner already shares the machine with its environments. faer chooses the kernel by the
//! instruction set at run time, so the last bits can differ between machines of different
//! instruction sets (never between two runs on one machine).

use crate::error::{LinalgError, Result};
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// A row-major `rows × cols` operand, read as itself or as its transpose.
#[derive(Debug, Clone, Copy)]
pub struct RowMajor<'a> {
    data: &'a [f64],
    rows: usize,
    cols: usize,
    // the distance between the starts of two rows (`cols` unless a block of columns)
    stride: usize,
    transposed: bool,
}

impl<'a> RowMajor<'a> {
    /// `data` as a row-major `rows × cols` matrix.
    ///
    /// Errors: [`LinalgError::DimensionMismatch`] when `data.len() ≠ rows · cols`.
    pub fn new(data: &'a [f64], rows: usize, cols: usize) -> Result<Self> {
        if rows.checked_mul(cols) != Some(data.len()) {
            return Err(LinalgError::DimensionMismatch {
                what: "RowMajor",
                expected: format!("{rows}x{cols} = {} entries", rows.saturating_mul(cols)),
                found: format!("{}", data.len()),
            });
        }
        Ok(Self { data, rows, cols, stride: cols, transposed: false })
    }

    /// The columns `start..end` of the stored matrix (before any transpose), every row:
    /// a view with the rows' stride of the whole.
    ///
    /// Errors: [`LinalgError::DimensionMismatch`] when the range is empty, reversed or past
    /// the stored columns.
    pub fn columns(self, start: usize, end: usize) -> Result<Self> {
        if start >= end || end > self.cols {
            return Err(LinalgError::DimensionMismatch {
                what: "RowMajor::columns",
                expected: format!("start < end <= {}", self.cols),
                found: format!("{start}..{end}"),
            });
        }
        Ok(Self { data: &self.data[start..], cols: end - start, ..self })
    }

    /// The same storage read as the transpose.
    pub fn t(self) -> Self {
        Self { transposed: !self.transposed, ..self }
    }

    /// Rows of the operand as read (after any transpose).
    pub fn nrows(&self) -> usize {
        if self.transposed { self.cols } else { self.rows }
    }

    /// Columns of the operand as read (after any transpose).
    pub fn ncols(&self) -> usize {
        if self.transposed { self.rows } else { self.cols }
    }

    fn view(&self) -> MatRef<'a, f64> {
        let m = if self.stride == self.cols {
            MatRef::from_row_major_slice(self.data, self.rows, self.cols)
        } else {
            let len = (self.rows - 1) * self.stride + self.cols;
            MatRef::from_row_major_slice_with_stride(&self.data[..len], self.rows, self.cols, self.stride)
        };
        if self.transposed { m.transpose() } else { m }
    }
}

/// `C ← α·A·B`, or `C ← C + α·A·B` with `accumulate`, for `C` row-major
/// (`a.nrows() × b.ncols()`).
///
/// Errors: [`LinalgError::DimensionMismatch`] when `A`'s columns are not `B`'s rows or `C`
/// has not `a.nrows() · b.ncols()` entries.
pub fn gemm(c: &mut [f64], accumulate: bool, alpha: f64, a: RowMajor<'_>, b: RowMajor<'_>) -> Result<()> {
    if a.ncols() != b.nrows() {
        return Err(LinalgError::DimensionMismatch {
            what: "gemm: A's columns and B's rows",
            expected: format!("{}", a.ncols()),
            found: format!("{}", b.nrows()),
        });
    }
    let (m, n) = (a.nrows(), b.ncols());
    if m.checked_mul(n) != Some(c.len()) {
        return Err(LinalgError::DimensionMismatch {
            what: "gemm: C",
            expected: format!("{m}x{n}"),
            found: format!("{} entries", c.len()),
        });
    }
    let dst = MatMut::from_row_major_slice_mut(c, m, n);
    let beta = if accumulate { Accum::Add } else { Accum::Replace };
    matmul(dst, beta, a.view(), b.view(), alpha, Par::Seq);
    clear_upper_vector_state();
    Ok(())
}

/// Clears the upper halves of the vector registers (`vzeroupper`) after faer's kernel.
///
/// faer's kernels (AVX-512 where the CPU has it) return with the upper halves dirty, and the
/// code that runs next, compiled for the baseline x86-64 target (SSE2), then pays a
/// transition penalty on its vector instructions. Measured (`cargo bench -p nac-algo --bench
/// algo -- batch_ng`, AMD EPYC of 2026-12-25): the MLP critic's fit, a `128 × 64 · 64 × 64`
/// product then `tanh` over the result, 320 times, ran 4 ms of products and 26 ms of `tanh`
/// apart but 122 ms together, and 30 ms with this call between them.
#[inline]
fn clear_upper_vector_state() {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: `zero_upper` needs AVX, and the CPU has it (checked on the line above).
        #[allow(unsafe_code)]
        unsafe {
            zero_upper();
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn zero_upper() {
    std::arch::x86_64::_mm256_zeroupper();
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plain(
        a: &[f64],
        (ar, ac): (usize, usize),
        ta: bool,
        b: &[f64],
        (br, bc): (usize, usize),
        tb: bool,
    ) -> Vec<f64> {
        let at = |i: usize, k: usize| if ta { a[k * ac + i] } else { a[i * ac + k] };
        let bt = |k: usize, j: usize| if tb { b[j * bc + k] } else { b[k * bc + j] };
        let (m, kk) = if ta { (ac, ar) } else { (ar, ac) };
        let n = if tb { br } else { bc };
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                c[i * n + j] = (0..kk).map(|k| at(i, k) * bt(k, j)).sum();
            }
        }
        c
    }

    /// A block of columns (a strided view) read as itself and transposed, against the
    /// triple loop on the block copied out; an empty or out-of-range block is a typed error.
    #[test]
    fn a_block_of_columns_multiplies_as_its_copy() {
        let (r, c, n) = (23, 9, 5);
        let a: Vec<f64> = (0..r * c).map(|i| ((i * 31) % 17) as f64 / 8.0 - 1.0).collect();
        let b: Vec<f64> = (0..r * n).map(|i| ((i * 13) % 11) as f64 / 5.0 - 1.0).collect();
        let (s, e) = (2, 7);
        let block: Vec<f64> = a.chunks_exact(c).flat_map(|row| row[s..e].to_vec()).collect();
        let view = RowMajor::new(&a, r, c).unwrap().columns(s, e).unwrap();
        assert_eq!((view.nrows(), view.ncols()), (r, e - s));
        // Aᵀ B over the block: (e − s) × n
        let mut got = vec![0.0; (e - s) * n];
        gemm(&mut got, false, 1.0, view.t(), RowMajor::new(&b, r, n).unwrap()).unwrap();
        let want = plain(&block, (r, e - s), true, &b, (r, n), false);
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).abs() <= 1e-12, "{g} vs {w}");
        }
        // the block itself times a (e − s) × 3 matrix
        let b2: Vec<f64> = (0..(e - s) * 3).map(|i| i as f64 * 0.25 - 1.0).collect();
        let mut got = vec![0.0; r * 3];
        gemm(&mut got, false, 1.0, view, RowMajor::new(&b2, e - s, 3).unwrap()).unwrap();
        let want = plain(&block, (r, e - s), false, &b2, (e - s, 3), false);
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).abs() <= 1e-12, "{g} vs {w}");
        }
        let m = RowMajor::new(&a, r, c).unwrap();
        for (s, e) in [(3, 3), (4, 2), (0, c + 1)] {
            assert!(matches!(m.columns(s, e), Err(LinalgError::DimensionMismatch { .. })), "{s}..{e}");
        }
    }

    /// Every transpose combination against the triple loop, replacing and accumulating, on
    /// shapes past faer's small-matrix path; and every shape error is typed.
    #[test]
    fn products_match_the_triple_loop_and_bad_shapes_are_typed_errors() {
        let (m, k, n) = (37, 70, 19);
        let a: Vec<f64> = (0..m * k).map(|i| ((i * 7919) % 113) as f64 / 57.0 - 1.0).collect();
        let b: Vec<f64> = (0..k * n).map(|i| ((i * 104729) % 97) as f64 / 49.0 - 1.0).collect();
        for (ta, tb) in [(false, false), (true, false), (false, true), (true, true)] {
            // the same numbers, stored so that the transposed read gives A (m × k) and B (k × n)
            let a_st: Vec<f64> =
                if ta { (0..k * m).map(|i| a[(i % m) * k + i / m]).collect() } else { a.clone() };
            let b_st: Vec<f64> =
                if tb { (0..n * k).map(|i| b[(i % k) * n + i / k]).collect() } else { b.clone() };
            let (ash, bsh) = (if ta { (k, m) } else { (m, k) }, if tb { (n, k) } else { (k, n) });
            let mut av = RowMajor::new(&a_st, ash.0, ash.1).unwrap();
            let mut bv = RowMajor::new(&b_st, bsh.0, bsh.1).unwrap();
            if ta {
                av = av.t();
            }
            if tb {
                bv = bv.t();
            }
            let want = plain(&a_st, ash, ta, &b_st, bsh, tb);
            let mut c = vec![1.0; m * n];
            gemm(&mut c, false, 2.0, av, bv).unwrap();
            for (x, y) in c.iter().zip(&want) {
                assert!((x - 2.0 * y).abs() < 1e-12, "{ta} {tb}: {x} vs {}", 2.0 * y);
            }
            gemm(&mut c, true, -1.0, av, bv).unwrap();
            for (x, y) in c.iter().zip(&want) {
                assert!((x - y).abs() < 1e-12, "accumulate {ta} {tb}: {x} vs {y}");
            }
        }
        let a = RowMajor::new(&[0.0; 6], 2, 3).unwrap();
        assert!(RowMajor::new(&[0.0; 5], 2, 3).is_err());
        assert!(matches!(gemm(&mut [0.0; 4], false, 1.0, a, a), Err(LinalgError::DimensionMismatch { .. })));
        assert!(matches!(
            gemm(&mut [0.0; 5], false, 1.0, a, a.t()),
            Err(LinalgError::DimensionMismatch { .. })
        ));
        gemm(&mut [0.0; 4], false, 1.0, a, a.t()).unwrap();
    }
}
