//! numpy ↔ library conversions, each checking shape and finiteness and naming the argument.
//!
//! Inputs arrive as float64 arrays (the Python layer converts lists and integer arrays and
//! refuses other dtypes with a `TypeError`); any strides are accepted (read through an
//! ndarray view, so a transposed or sliced array gives the same answer as its copy).

use crate::errors::NacError;
use nac_linalg::Matrix;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

/// A 2-D array as a row-major [`Matrix`], refusing NaN/±inf and empty arrays by name.
pub fn matrix(name: &str, a: &PyReadonlyArray2<'_, f64>) -> PyResult<Matrix> {
    let view = a.as_array();
    let (r, c) = view.dim();
    if r == 0 || c == 0 {
        return Err(NacError::new_err(format!("{name}: the array is empty (shape ({r}, {c}))")));
    }
    let data: Vec<f64> = view.iter().copied().collect();
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        return Err(NacError::new_err(format!(
            "{name}: entry ({}, {}) is {} (every entry must be finite)",
            i / c,
            i % c,
            data[i]
        )));
    }
    Matrix::from_row_major(r, c, data).map_err(|e| NacError::new_err(format!("{name}: {e}")))
}

/// An optional 2-D array.
pub fn opt_matrix(name: &str, a: Option<&PyReadonlyArray2<'_, f64>>) -> PyResult<Option<Matrix>> {
    a.map(|a| matrix(name, a)).transpose()
}

/// A 1-D array as a vector, refusing NaN/±inf by name.
pub fn vector(name: &str, a: &PyReadonlyArray1<'_, f64>) -> PyResult<Vec<f64>> {
    let data: Vec<f64> = a.as_array().iter().copied().collect();
    finite(name, &data)?;
    Ok(data)
}

/// Checks that every entry of `data` is finite.
pub fn finite(name: &str, data: &[f64]) -> PyResult<()> {
    match data.iter().position(|v| !v.is_finite()) {
        Some(i) => {
            Err(NacError::new_err(format!("{name}: entry {i} is {} (every entry must be finite)", data[i])))
        }
        None => Ok(()),
    }
}

/// Checks a length.
pub fn check_len(name: &str, len: usize, expected: usize, what: &str) -> PyResult<()> {
    if len != expected {
        return Err(NacError::new_err(format!("{name}: has {len} entries, expected {expected} ({what})")));
    }
    Ok(())
}

/// A [`Matrix`] as a new 2-D numpy array.
pub fn to_py2<'py>(py: Python<'py>, m: &Matrix) -> PyResult<Bound<'py, PyArray2<f64>>> {
    PyArray1::from_slice(py, m.as_slice()).reshape([m.rows(), m.cols()])
}

/// A row-major buffer as a new `rows × cols` numpy array.
pub fn slice_to_py2<'py>(
    py: Python<'py>,
    data: &[f64],
    rows: usize,
    cols: usize,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    PyArray1::from_slice(py, data).reshape([rows, cols])
}

/// A slice as a new 1-D numpy array.
pub fn to_py1<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

/// The shape of a 2-D array, for error messages.
pub fn shape2(a: &PyReadonlyArray2<'_, f64>) -> (usize, usize) {
    let s = a.shape();
    (s[0], s[1])
}
