//! Small helpers the oracles need: Kronecker product, symmetric part, spectral radius,
//! parameter blocks.

use crate::error::{LinalgError, Result};
use crate::matrix::{Matrix, check_square};

/// The Kronecker product `A ⊗ B`.
pub fn kron(a: &Matrix, b: &Matrix) -> Matrix {
    let (ar, ac, br, bc) = (a.rows(), a.cols(), b.rows(), b.cols());
    let mut out = Matrix::zeros(ar * br, ac * bc);
    for i in 0..ar {
        for j in 0..ac {
            let aij = a.get(i, j);
            for k in 0..br {
                for l in 0..bc {
                    out.set(i * br + k, j * bc + l, aij * b.get(k, l));
                }
            }
        }
    }
    out
}

/// The symmetric part `(A + Aᵀ)/2` of a square matrix.
pub fn symmetric_part(a: &Matrix) -> Result<Matrix> {
    check_square(a, "symmetric part")?;
    let n = a.rows();
    let mut s = a.clone();
    for i in 0..n {
        for j in 0..i {
            let m = 0.5 * (a.get(i, j) + a.get(j, i));
            s.set(i, j, m);
            s.set(j, i, m);
        }
    }
    Ok(s)
}

/// The spectral radius `max |λᵢ(A)|` of a square matrix (eigenvalues by faer).
///
/// The result is always finite: a NaN radius would read as "stable" in a `ρ ≥ 1` check.
/// Fails with [`LinalgError::NonFinite`] naming `"spectral radius"` when `A` has a NaN or
/// infinite entry, and naming `"spectral radius (eigenvalues)"` when an eigenvalue or the
/// radius is not finite (the radius of a finite matrix can exceed `f64::MAX`); with
/// [`LinalgError::NoConvergence`] if the eigenvalue iteration fails.
///
/// The eigenvalues are computed for `A` scaled by a power of two to `max|aᵢⱼ| ∈ [½, 1)`
/// (exact, bar entries that become subnormal, below `2⁻¹⁰²²·max|aᵢⱼ|`): faer's eigensolver
/// overflows internally for entries near `f64::MAX` and then returns wrong but finite
/// eigenvalues (`1e308·(1 ± i)` came back as `1e308`).
pub fn spectral_radius(a: &Matrix) -> Result<f64> {
    check_square(a, "spectral radius")?;
    a.check_finite("spectral radius")?;
    let amax = a.max_abs();
    if a.rows() == 0 || amax == 0.0 {
        return Ok(0.0);
    }
    // amax = f·2^e with f ∈ [½, 1); scaled in two halves since 2^±1024 is not representable
    let e = amax.log2().floor() as i32 + 1;
    let (e1, e2) = (e / 2, e - e / 2);
    let mut scaled = a.clone();
    scaled.as_mut_slice().iter_mut().for_each(|x| *x = *x * 2f64.powi(-e1) * 2f64.powi(-e2));
    let ev = scaled.view().eigenvalues().map_err(|_| LinalgError::NoConvergence {
        what: "eigenvalue decomposition",
        iterations: 0,
        residual: f64::NAN,
    })?;
    // every modulus is checked: `f64::max` would silently drop a NaN
    let mut rho = 0.0f64;
    for c in &ev {
        let m = c.re.hypot(c.im);
        if !m.is_finite() {
            return Err(LinalgError::NonFinite { what: "spectral radius (eigenvalues)" });
        }
        rho = rho.max(m);
    }
    let rho = rho * 2f64.powi(e1) * 2f64.powi(e2);
    if !rho.is_finite() {
        return Err(LinalgError::NonFinite { what: "spectral radius (eigenvalues)" });
    }
    Ok(rho)
}

/// The eigenvalues of a symmetric matrix, in non-decreasing order.
pub fn symmetric_eigenvalues(a: &Matrix) -> Result<Vec<f64>> {
    let s = symmetric_part(a)?;
    s.check_finite("symmetric eigenvalues")?;
    let mut ev = s.view().self_adjoint_eigenvalues(faer::Side::Lower).map_err(|_| {
        LinalgError::NoConvergence { what: "symmetric eigenvalues", iterations: 0, residual: f64::NAN }
    })?;
    ev.sort_by(f64::total_cmp);
    Ok(ev)
}

/// The end `offset + rows·cols` of a parameter block inside `len` parameters, or
/// [`LinalgError::DimensionMismatch`] when the block does not fit (or its end overflows
/// `usize`).
fn block_end(len: usize, offset: usize, rows: usize, cols: usize) -> Result<usize> {
    match rows.checked_mul(cols).and_then(|size| offset.checked_add(size)) {
        Some(end) if end <= len => Ok(end),
        Some(end) => Err(LinalgError::DimensionMismatch {
            what: "parameter block",
            expected: format!("at least {end} parameters"),
            found: format!("{len}"),
        }),
        None => Err(LinalgError::DimensionMismatch {
            what: "parameter block",
            expected: format!("a {rows}x{cols} block at offset {offset} (its end overflows usize)"),
            found: format!("{len} parameters"),
        }),
    }
}

/// The `rows × cols` block starting at `offset` of a flat parameter vector, read row-major
/// (the project's `vec(K)` layout).
///
/// Fails with [`LinalgError::DimensionMismatch`] when the block does not fit in `theta`,
/// including when `offset + rows·cols` overflows `usize`.
pub fn block_from_params(theta: &[f64], offset: usize, rows: usize, cols: usize) -> Result<Matrix> {
    let end = block_end(theta.len(), offset, rows, cols)?;
    Matrix::from_row_major(rows, cols, theta[offset..end].to_vec())
}

/// Writes a matrix row-major into a flat parameter vector at `offset`.
///
/// Fails with [`LinalgError::DimensionMismatch`], leaving `theta` unchanged, when the block
/// does not fit, including when `offset + rows·cols` overflows `usize`.
pub fn block_into_params(m: &Matrix, theta: &mut [f64], offset: usize) -> Result<()> {
    let end = block_end(theta.len(), offset, m.rows(), m.cols())?;
    theta[offset..end].copy_from_slice(m.as_slice());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::*;
    use proptest::prelude::*;

    #[test]
    fn kron_and_symmetric_part() {
        let a = Matrix::from_rows(&[vec![1.0, 2.0], vec![3.0, 4.0]]).unwrap();
        let k = kron(&a, &Matrix::identity(2));
        assert_eq!(k.rows(), 4);
        assert_eq!(k.get(2, 0), 3.0);
        assert_eq!(k.get(3, 1), 3.0);
        assert_eq!(k.get(2, 1), 0.0);
        let s = symmetric_part(&a).unwrap();
        assert_eq!(s.get(0, 1), 2.5);
        assert_eq!(s.get(1, 0), 2.5);
    }

    #[test]
    fn spectral_radius_of_rotation_and_triangular() {
        let rot = Matrix::from_rows(&[vec![0.0, -0.5], vec![0.5, 0.0]]).unwrap();
        assert!((spectral_radius(&rot).unwrap() - 0.5).abs() < 1e-14);
        let tri = Matrix::from_rows(&[vec![0.3, 100.0], vec![0.0, -0.7]]).unwrap();
        assert!((spectral_radius(&tri).unwrap() - 0.7).abs() < 1e-12);
    }

    #[test]
    fn spectral_radius_near_overflow() {
        // eigenvalues b(1 ± i), radius √2·b: correct up to f64::MAX, a typed error beyond
        let rot = |b: f64| Matrix::from_rows(&[vec![b, b], vec![-b, b]]).unwrap();
        for b in [1e-300, 1.0, 1e300, 1e308] {
            let rho = spectral_radius(&rot(b)).unwrap();
            assert!((rho / (2f64.sqrt() * b) - 1.0).abs() < 1e-14, "b = {b:e}: {rho:e}");
        }
        assert_eq!(
            spectral_radius(&rot(1.5e308)),
            Err(LinalgError::NonFinite { what: "spectral radius (eigenvalues)" })
        );
        assert_eq!(spectral_radius(&Matrix::from_diag(&[f64::MAX, -0.5])), Ok(f64::MAX));
        assert_eq!(spectral_radius(&Matrix::zeros(3, 3)), Ok(0.0));
        assert_eq!(spectral_radius(&Matrix::zeros(0, 0)), Ok(0.0));
    }

    proptest! {
        #[test]
        fn spectral_radius_rejects_non_finite_entries(
            (m, idx, bad) in (1usize..8).prop_flat_map(|n| (matrix(n, n), any::<prop::sample::Index>(), non_finite()))
        ) {
            let mut m = m;
            let k = idx.index(m.rows() * m.cols());
            m.as_mut_slice()[k] = bad;
            prop_assert_eq!(spectral_radius(&m), Err(LinalgError::NonFinite { what: "spectral radius" }));
        }
    }

    #[test]
    fn parameter_blocks_round_trip() {
        let theta = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 0.5];
        let k = block_from_params(&theta, 0, 2, 3).unwrap();
        assert_eq!(k.get(1, 0), 4.0);
        let mut out = [0.0; 7];
        block_into_params(&k, &mut out, 0).unwrap();
        assert_eq!(&out[..6], &theta[..6]);
        assert!(block_from_params(&theta, 2, 2, 3).is_err());
    }

    #[test]
    fn parameter_block_overflow_is_a_dimension_mismatch() {
        let theta = [1.0; 4];
        let mismatch =
            |r: Result<()>| matches!(r, Err(LinalgError::DimensionMismatch { what: "parameter block", .. }));
        // offset + rows·cols wraps to 1 without the check
        assert!(mismatch(block_from_params(&theta, usize::MAX, 1, 2).map(|_| ())));
        assert!(mismatch(block_from_params(&theta, 0, usize::MAX, 2).map(|_| ())));
        assert!(mismatch(block_from_params(&theta, 1, 2, 2).map(|_| ())));
        let mut out = [0.0; 4];
        let k = Matrix::zeros(1, 2);
        assert!(mismatch(block_into_params(&k, &mut out, usize::MAX)));
        assert!(mismatch(block_into_params(&k, &mut out, usize::MAX - 1)));
        assert!(mismatch(block_into_params(&k, &mut out, 3)));
        block_into_params(&Matrix::identity(2), &mut out, 0).unwrap();
        assert_eq!(out, [1.0, 0.0, 0.0, 1.0]);
        assert_eq!(block_from_params(&out, 2, 1, 2).unwrap().as_slice(), &[0.0, 1.0]);
    }
}
