//! A plain row-major `f64` matrix, the kernel's only public matrix type.

use crate::error::{LinalgError, Result};
use faer::{MatMut, MatRef};

/// A dense row-major `f64` matrix.
///
/// Row-major matches the project's parameter layout (`vec(K)` row-major). faer types never
/// appear in public signatures; the kernel views this storage as faer matrices internally.
///
/// Element access by `(i, j)` ([`get`](Self::get), [`set`](Self::set), indexing) checks
/// both indices against the shape and panics, like slice indexing, when either is out of
/// range; [`try_get`](Self::try_get) is the non-panicking form.
#[derive(Debug, Clone, PartialEq)]
pub struct Matrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

impl Matrix {
    /// A `rows × cols` matrix of zeros.
    ///
    /// # Panics
    ///
    /// When `rows · cols` overflows `usize` (as `Vec` panics on a capacity overflow); see
    /// [`try_zeros`](Self::try_zeros) for the checked form.
    pub fn zeros(rows: usize, cols: usize) -> Self {
        match Self::try_zeros(rows, cols) {
            Ok(m) => m,
            Err(_) => panic!("Matrix::zeros: {rows} x {cols} elements overflow usize"),
        }
    }

    /// A `rows × cols` matrix of zeros; fails with [`LinalgError::DimensionMismatch`] when
    /// `rows · cols` overflows `usize`.
    pub fn try_zeros(rows: usize, cols: usize) -> Result<Self> {
        let len = element_count(rows, cols, "Matrix::zeros")?;
        Ok(Self { rows, cols, data: vec![0.0; len] })
    }

    /// The `n × n` identity.
    pub fn identity(n: usize) -> Self {
        let mut m = Self::zeros(n, n);
        for i in 0..n {
            m.data[i * n + i] = 1.0;
        }
        m
    }

    /// A square diagonal matrix.
    pub fn from_diag(diag: &[f64]) -> Self {
        let n = diag.len();
        let mut m = Self::zeros(n, n);
        for (i, &d) in diag.iter().enumerate() {
            m.data[i * n + i] = d;
        }
        m
    }

    /// Wraps row-major data; fails with [`LinalgError::DimensionMismatch`] when
    /// `data.len() != rows * cols` or `rows * cols` overflows `usize`.
    pub fn from_row_major(rows: usize, cols: usize, data: Vec<f64>) -> Result<Self> {
        let len = element_count(rows, cols, "Matrix::from_row_major")?;
        if data.len() != len {
            return Err(LinalgError::DimensionMismatch {
                what: "Matrix::from_row_major",
                expected: format!("{len} elements"),
                found: format!("{} elements", data.len()),
            });
        }
        Ok(Self { rows, cols, data })
    }

    /// Builds a matrix from rows of equal length; fails on ragged input.
    pub fn from_rows(rows: &[Vec<f64>]) -> Result<Self> {
        let r = rows.len();
        let c = rows.first().map_or(0, Vec::len);
        // ragged input is refused before anything is allocated
        if let Some((i, row)) = rows.iter().enumerate().find(|(_, row)| row.len() != c) {
            return Err(LinalgError::DimensionMismatch {
                what: "Matrix::from_rows",
                expected: format!("{c} columns"),
                found: format!("{} columns in row {i}", row.len()),
            });
        }
        // every row holds `c` elements, so `r · c` fits in memory and cannot overflow
        let mut data = Vec::with_capacity(r * c);
        for row in rows {
            data.extend_from_slice(row);
        }
        Ok(Self { rows: r, cols: c, data })
    }

    /// The rows as nested vectors (for serialization).
    pub fn to_rows(&self) -> Vec<Vec<f64>> {
        self.data.chunks(self.cols.max(1)).take(self.rows).map(<[f64]>::to_vec).collect()
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// `true` when the matrix is square.
    pub fn is_square(&self) -> bool {
        self.rows == self.cols
    }

    /// The row-major storage.
    pub fn as_slice(&self) -> &[f64] {
        &self.data
    }

    /// The row-major storage, mutable.
    pub fn as_mut_slice(&mut self) -> &mut [f64] {
        &mut self.data
    }

    /// Consumes the matrix, returning its row-major storage.
    pub fn into_vec(self) -> Vec<f64> {
        self.data
    }

    /// Element `(i, j)`.
    ///
    /// # Panics
    ///
    /// When `i ≥ rows` or `j ≥ cols` (a column past the end never wraps into the next row);
    /// [`try_get`](Self::try_get) returns `None` instead.
    #[inline]
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.data[self.flat_index(i, j)]
    }

    /// Element `(i, j)`, or `None` when `i ≥ rows` or `j ≥ cols`.
    #[inline]
    pub fn try_get(&self, i: usize, j: usize) -> Option<f64> {
        (i < self.rows && j < self.cols).then(|| self.data[i * self.cols + j])
    }

    /// Sets element `(i, j)`.
    ///
    /// # Panics
    ///
    /// When `i ≥ rows` or `j ≥ cols`.
    #[inline]
    pub fn set(&mut self, i: usize, j: usize, v: f64) {
        let k = self.flat_index(i, j);
        self.data[k] = v;
    }

    /// Row `i` as a slice.
    ///
    /// # Panics
    ///
    /// When `i ≥ rows`.
    pub fn row(&self, i: usize) -> &[f64] {
        assert!(i < self.rows, "Matrix::row: row {i} out of range for a {}x{} matrix", self.rows, self.cols);
        &self.data[i * self.cols..(i + 1) * self.cols]
    }

    /// The position of `(i, j)` in the row-major storage, after checking both indices.
    #[inline]
    #[track_caller]
    fn flat_index(&self, i: usize, j: usize) -> usize {
        assert!(
            i < self.rows && j < self.cols,
            "Matrix index ({i}, {j}) out of range for a {}x{} matrix",
            self.rows,
            self.cols
        );
        i * self.cols + j
    }

    /// The transpose.
    pub fn transpose(&self) -> Self {
        let mut t = Self::zeros(self.cols, self.rows);
        for i in 0..self.rows {
            for j in 0..self.cols {
                t.data[j * self.rows + i] = self.data[i * self.cols + j];
            }
        }
        t
    }

    /// `self · other`; fails on incompatible shapes.
    pub fn matmul(&self, other: &Self) -> Result<Self> {
        if self.cols != other.rows {
            return Err(LinalgError::DimensionMismatch {
                what: "matmul",
                expected: format!("{} rows on the right", self.cols),
                found: format!("{}", other.rows),
            });
        }
        let mut out = Self::zeros(self.rows, other.cols);
        for i in 0..self.rows {
            for k in 0..self.cols {
                let a = self.data[i * self.cols + k];
                if a == 0.0 {
                    continue;
                }
                let orow = &other.data[k * other.cols..(k + 1) * other.cols];
                let dst = &mut out.data[i * other.cols..(i + 1) * other.cols];
                for (d, &o) in dst.iter_mut().zip(orow) {
                    *d += a * o;
                }
            }
        }
        Ok(out)
    }

    /// `self · x` for a vector `x`; fails on a length mismatch.
    pub fn matvec(&self, x: &[f64]) -> Result<Vec<f64>> {
        if x.len() != self.cols {
            return Err(LinalgError::DimensionMismatch {
                what: "matvec",
                expected: format!("vector of length {}", self.cols),
                found: format!("{}", x.len()),
            });
        }
        Ok((0..self.rows).map(|i| dot(self.row(i), x)).collect())
    }

    /// `self + other`; fails on a shape mismatch.
    pub fn add(&self, other: &Self) -> Result<Self> {
        self.zip_with(other, "add", |a, b| a + b)
    }

    /// `self − other`; fails on a shape mismatch.
    pub fn sub(&self, other: &Self) -> Result<Self> {
        self.zip_with(other, "sub", |a, b| a - b)
    }

    fn zip_with(&self, other: &Self, what: &'static str, f: impl Fn(f64, f64) -> f64) -> Result<Self> {
        if self.rows != other.rows || self.cols != other.cols {
            return Err(LinalgError::DimensionMismatch {
                what,
                expected: format!("{}x{}", self.rows, self.cols),
                found: format!("{}x{}", other.rows, other.cols),
            });
        }
        let data = self.data.iter().zip(&other.data).map(|(&a, &b)| f(a, b)).collect();
        Ok(Self { rows: self.rows, cols: self.cols, data })
    }

    /// `s · self`.
    pub fn scaled(&self, s: f64) -> Self {
        Self { rows: self.rows, cols: self.cols, data: self.data.iter().map(|v| v * s).collect() }
    }

    /// Frobenius norm.
    pub fn frobenius_norm(&self) -> f64 {
        self.data.iter().map(|v| v * v).sum::<f64>().sqrt()
    }

    /// Largest absolute entry.
    pub fn max_abs(&self) -> f64 {
        self.data.iter().fold(0.0, |m, v| m.max(v.abs()))
    }

    /// Maximum absolute column sum (the induced 1-norm).
    pub fn norm_1(&self) -> f64 {
        (0..self.cols).map(|j| (0..self.rows).map(|i| self.get(i, j).abs()).sum::<f64>()).fold(0.0, f64::max)
    }

    /// Trace (sum of the diagonal) of a square matrix.
    pub fn trace(&self) -> f64 {
        (0..self.rows.min(self.cols)).map(|i| self.get(i, i)).sum()
    }

    /// `true` when every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.data.iter().all(|v| v.is_finite())
    }

    /// Fails with [`LinalgError::NonFinite`] naming `what` if an entry is NaN or infinite.
    pub fn check_finite(&self, what: &'static str) -> Result<()> {
        if self.is_finite() { Ok(()) } else { Err(LinalgError::NonFinite { what }) }
    }

    /// Fails with [`LinalgError::DimensionMismatch`] unless the matrix is `rows × cols`.
    pub fn check_shape(&self, what: &'static str, rows: usize, cols: usize) -> Result<()> {
        if self.rows == rows && self.cols == cols {
            Ok(())
        } else {
            Err(LinalgError::DimensionMismatch {
                what,
                expected: format!("{rows}x{cols}"),
                found: format!("{}x{}", self.rows, self.cols),
            })
        }
    }

    /// A faer view of this matrix (row-major strides).
    pub(crate) fn view(&self) -> MatRef<'_, f64> {
        MatRef::from_row_major_slice(&self.data, self.rows, self.cols)
    }

    /// A mutable faer view of this matrix (row-major strides).
    #[allow(dead_code)]
    pub(crate) fn view_mut(&mut self) -> MatMut<'_, f64> {
        MatMut::from_row_major_slice_mut(&mut self.data, self.rows, self.cols)
    }

    /// Copies a faer matrix into a new row-major `Matrix`.
    pub(crate) fn from_faer(m: MatRef<'_, f64>) -> Self {
        let mut out = Self::zeros(m.nrows(), m.ncols());
        for i in 0..m.nrows() {
            for j in 0..m.ncols() {
                out.data[i * m.ncols() + j] = m[(i, j)];
            }
        }
        out
    }
}

impl std::ops::Index<(usize, usize)> for Matrix {
    type Output = f64;
    /// # Panics
    ///
    /// When `i ≥ rows` or `j ≥ cols`.
    #[inline]
    #[track_caller]
    fn index(&self, (i, j): (usize, usize)) -> &f64 {
        &self.data[self.flat_index(i, j)]
    }
}

impl std::ops::IndexMut<(usize, usize)> for Matrix {
    /// # Panics
    ///
    /// When `i ≥ rows` or `j ≥ cols`.
    #[inline]
    #[track_caller]
    fn index_mut(&mut self, (i, j): (usize, usize)) -> &mut f64 {
        let k = self.flat_index(i, j);
        &mut self.data[k]
    }
}

/// The order `n` of a square matrix, or [`LinalgError::DimensionMismatch`] naming `what`.
pub(crate) fn check_square(a: &Matrix, what: &'static str) -> Result<usize> {
    if !a.is_square() {
        return Err(LinalgError::DimensionMismatch {
            what,
            expected: "a square matrix".into(),
            found: format!("{}x{}", a.rows(), a.cols()),
        });
    }
    Ok(a.rows())
}

/// `rows · cols`, or [`LinalgError::DimensionMismatch`] naming `what` when it overflows.
fn element_count(rows: usize, cols: usize, what: &'static str) -> Result<usize> {
    rows.checked_mul(cols).ok_or_else(|| LinalgError::DimensionMismatch {
        what,
        expected: format!("at most {} elements", usize::MAX),
        found: format!("{rows} x {cols} elements (overflows usize)"),
    })
}

/// Dot product of two equally long slices (extra entries of the longer are ignored).
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Euclidean norm.
#[inline]
pub fn norm2(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// The quadratic form `xᵀMx` of a row-major `n × n` slice `m`, `n = x.len()` (extra entries
/// of `m` are ignored, as by [`dot`]). `O(n²)`, allocation-free: for the hot paths that keep
/// a matrix as a flat buffer (a Fisher estimate `Σψψᵀ`, say).
#[inline]
pub fn quadratic_form(m: &[f64], x: &[f64]) -> f64 {
    m.chunks_exact(x.len().max(1)).zip(x).map(|(row, xi)| xi * dot(row, x)).sum()
}

/// `M ← M + xxᵀ` for a row-major `n × n` slice `m`, `n = x.len()`. `O(n²)`,
/// allocation-free.
#[inline]
pub fn add_outer(m: &mut [f64], x: &[f64]) {
    for (row, &xi) in m.chunks_exact_mut(x.len().max(1)).zip(x) {
        row.iter_mut().zip(x).for_each(|(mij, &xj)| *mij += xi * xj);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quadratic_form_and_outer_product_agree_with_the_matrix_route() {
        let x = [1.5, -2.0, 0.25];
        let mut m = vec![0.0; 9];
        add_outer(&mut m, &x);
        add_outer(&mut m, &[0.0, 1.0, -1.0]);
        // against Matrix::matvec and dot, entry by entry
        let mm = Matrix::from_row_major(3, 3, m.clone()).unwrap();
        let y = [0.3, 0.7, -1.1];
        let via_matrix = dot(&y, &mm.matvec(&y).unwrap());
        assert!((quadratic_form(&m, &y) - via_matrix).abs() < 1e-15);
        // (xᵀy)² + (y₁ − y₂)² by hand
        let by_hand = dot(&x, &y).powi(2) + (y[1] - y[2]).powi(2);
        assert!((quadratic_form(&m, &y) - by_hand).abs() < 1e-14);
        assert_eq!(mm.get(0, 2), 1.5 * 0.25);
        assert_eq!(quadratic_form(&[], &[]), 0.0);
    }

    fn two_by_three() -> Matrix {
        Matrix::from_row_major(2, 3, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap()
    }

    #[test]
    fn element_access_checks_the_column() {
        let mut m = two_by_three();
        assert_eq!((m.get(1, 2), m[(0, 1)]), (6.0, 2.0));
        assert_eq!(m.try_get(1, 2), Some(6.0));
        // (0, 3) is storage position 3 = element (1, 0): refused, not wrapped
        assert_eq!(m.try_get(0, 3), None);
        assert_eq!(m.try_get(2, 0), None);
        assert_eq!(m.try_get(usize::MAX, usize::MAX), None);
        m.set(1, 0, -4.0);
        m[(0, 2)] = -3.0;
        assert_eq!(m.as_slice(), &[1.0, 2.0, -3.0, -4.0, 5.0, 6.0]);
    }

    #[test]
    #[should_panic(expected = "Matrix index (0, 3) out of range for a 2x3 matrix")]
    fn get_past_the_last_column_panics() {
        two_by_three().get(0, 3);
    }

    #[test]
    #[should_panic(expected = "Matrix index (0, 3) out of range for a 2x3 matrix")]
    fn set_past_the_last_column_panics() {
        two_by_three().set(0, 3, 1.0);
    }

    #[test]
    #[should_panic(expected = "Matrix index (1, 3) out of range for a 2x3 matrix")]
    fn index_past_the_last_column_panics() {
        let _ = two_by_three()[(1, 3)];
    }

    #[test]
    #[should_panic(expected = "Matrix index (0, 3) out of range for a 2x3 matrix")]
    fn index_mut_past_the_last_column_panics() {
        two_by_three()[(0, 3)] = 0.0;
    }

    #[test]
    #[should_panic(expected = "Matrix::row: row 2 out of range for a 2x3 matrix")]
    fn row_past_the_end_panics() {
        let m = two_by_three();
        let _ = m.row(2);
    }

    #[test]
    fn element_count_overflow_is_a_dimension_mismatch() {
        let big = usize::MAX / 2 + 1;
        assert!(matches!(
            Matrix::from_row_major(big, 2, vec![]),
            Err(LinalgError::DimensionMismatch { what: "Matrix::from_row_major", .. })
        ));
        assert!(matches!(
            Matrix::try_zeros(big, 4),
            Err(LinalgError::DimensionMismatch { what: "Matrix::zeros", .. })
        ));
        assert_eq!(Matrix::try_zeros(2, 3).unwrap(), Matrix::zeros(2, 3));
        assert!(matches!(
            Matrix::from_rows(&[vec![1.0, 2.0], vec![3.0]]),
            Err(LinalgError::DimensionMismatch { what: "Matrix::from_rows", .. })
        ));
    }

    #[test]
    #[should_panic(expected = "Matrix::zeros")]
    fn zeros_panics_on_overflow() {
        let _ = Matrix::zeros(usize::MAX, 2);
    }
}
