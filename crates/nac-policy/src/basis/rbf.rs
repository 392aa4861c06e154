//! Gaussian radial basis functions.

use crate::{Basis, PolicyError};

/// Gaussian RBFs `φ_k(x) = exp(−½ Σ_j ((x_j − c_kj) / w_j)²)`, optionally normalized to sum to
/// one (`φ_k / Σ_l φ_l`).
///
/// Centers are row-major `k × n`; the widths `w_j` are per input coordinate and shared by all
/// centers (coordinates such as cart position and pole angle have different units). The
/// normalized form is computed after subtracting the largest exponent, so it stays finite far
/// from every center (it tends to the one-hot vector of the nearest center).
///
/// So far away that every squared distance `q_k = Σ_j ((x_j − c_kj)/w_j)²` overflows `f64`,
/// the normalized form is still computed, never NaN: as the softmax of
/// `Σ_j (c_kj/w_j)(x_j/w_j − c_kj/(2w_j))`, which equals that of `−q_k/2` with the common
/// term cancelled, so it stays finite much further out (in practice the one-hot vector of
/// the center the state lies furthest towards). Should even that overflow, the result is the
/// one-hot vector of the nearest center, distances compared in the log domain (exactly tied
/// centers share the mass equally). The unnormalized form underflows to zeros there. A
/// non-finite `x` gives NaN features (`eval` does not validate its input).
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianRbfBasis {
    n: usize,
    centers: Vec<f64>,
    inv_widths: Vec<f64>,
    normalized: bool,
}

impl GaussianRbfBasis {
    /// RBFs at `centers` (row-major `k × n`, `k ≥ 1`) with per-coordinate `widths` (length `n`).
    ///
    /// Errors: `n = 0`, no centers, `centers.len()` not a multiple of `n` or non-finite,
    /// widths of the wrong length, non-finite or not positive.
    pub fn new(n: usize, centers: &[f64], widths: &[f64], normalized: bool) -> Result<Self, PolicyError> {
        super::check_input_dim(n)?;
        if centers.is_empty() || !centers.len().is_multiple_of(n) {
            return Err(crate::error::invalid(
                "centers",
                format!("length {} is not a positive multiple of n = {n}", centers.len()),
            ));
        }
        super::check_dim(Some(centers.len() / n))?;
        crate::error::check_finite("centers", centers)?;
        crate::error::check_len("widths", widths, n)?;
        Ok(Self {
            n,
            centers: centers.to_vec(),
            inv_widths: super::inverse_scales(widths).map_err(|e| rename(e, "widths"))?,
            normalized,
        })
    }

    /// A regular grid of `counts[j]` centers per coordinate spanning `[lo_j, hi_j]` (a single
    /// center sits at the midpoint), with the width of each coordinate equal to its grid
    /// spacing (`hi_j − lo_j` for a single center). Centers are ordered with coordinate 0 the
    /// slowest-varying.
    pub fn grid(lo: &[f64], hi: &[f64], counts: &[usize], normalized: bool) -> Result<Self, PolicyError> {
        let n = lo.len();
        super::check_input_dim(n)?;
        crate::error::check_vec("lo", lo, n)?;
        crate::error::check_vec("hi", hi, n)?;
        if counts.len() != n {
            return Err(PolicyError::WrongLength { what: "counts", expected: n, found: counts.len() });
        }
        for j in 0..n {
            if hi[j] <= lo[j] {
                return Err(crate::error::invalid(
                    "hi",
                    format!("hi[{j}] = {} must exceed lo[{j}] = {}", hi[j], lo[j]),
                ));
            }
            if counts[j] == 0 {
                return Err(crate::error::invalid("counts", "every count must be at least 1"));
            }
        }
        let k = super::check_dim(counts.iter().try_fold(1usize, |a, &c| a.checked_mul(c)))?;
        let axis = |j: usize, i: usize| {
            if counts[j] == 1 {
                0.5 * (lo[j] + hi[j])
            } else {
                lo[j] + (hi[j] - lo[j]) * i as f64 / (counts[j] - 1) as f64
            }
        };
        let mut centers = Vec::with_capacity(k * n);
        for idx in 0..k {
            let mut rest = idx;
            let start = centers.len();
            centers.resize(start + n, 0.0);
            for j in (0..n).rev() {
                centers[start + j] = axis(j, rest % counts[j]);
                rest /= counts[j];
            }
        }
        let widths: Vec<f64> = (0..n).map(|j| (hi[j] - lo[j]) / (counts[j].max(2) - 1) as f64).collect();
        Self::new(n, &centers, &widths, normalized)
    }

    /// The centers, row-major `dim × n`.
    pub fn centers(&self) -> &[f64] {
        &self.centers
    }

    /// Whether the features are normalized to sum to one.
    pub fn is_normalized(&self) -> bool {
        self.normalized
    }
}

impl GaussianRbfBasis {
    /// The normalized features when every squared distance overflowed (or `x` is not
    /// finite). Allocation-free (uses `out` as scratch), and off the hot path.
    ///
    /// The softmax of `−q_k/2` equals the softmax of `s_k = Σ_j a_kj (y_j − a_kj/2)` with
    /// `a_kj = c_kj/w_j`, `y_j = x_j/w_j`: the common term `Σ_j y_j²/2` cancels, so `s_k`
    /// stays finite far beyond the overflow of `q_k` (and `s_k = −inf` is a weight of zero).
    /// Only when some `s_k` overflows upwards (or is NaN) is the nearest center picked by
    /// comparing `ln q_k`, which cannot overflow, with exact ties sharing the mass.
    #[cold]
    #[inline(never)]
    fn normalized_beyond_overflow(&self, x: &[f64], out: &mut [f64]) {
        if x.iter().any(|v| !v.is_finite()) {
            out.fill(f64::NAN);
            return;
        }
        let mut max = f64::NEG_INFINITY;
        let mut comparable = true;
        for (o, c) in out.iter_mut().zip(self.centers.chunks_exact(self.n)) {
            let mut s = 0.0;
            for j in 0..self.n {
                let a = c[j] * self.inv_widths[j];
                s += a * (x[j] * self.inv_widths[j] - 0.5 * a);
            }
            *o = s;
            comparable &= !(s.is_nan() || s == f64::INFINITY);
            max = max.max(s);
        }
        if comparable && max.is_finite() {
            let mut sum = 0.0;
            for o in out.iter_mut() {
                *o = (*o - max).exp();
                sum += *o;
            }
            for o in out.iter_mut() {
                *o /= sum;
            }
            return;
        }
        // ln d_kj² = 2(ln|x_j/2 − c_kj/2| + ln 2 + ln(1/w_j)): finite (or −inf for d = 0) for
        // every finite x, c and accepted width
        let log_sq = |xj: f64, cj: f64, j: usize| {
            2.0 * ((0.5 * xj - 0.5 * cj).abs().ln() + std::f64::consts::LN_2 + self.inv_widths[j].ln())
        };
        let mut best = f64::INFINITY;
        for (o, c) in out.iter_mut().zip(self.centers.chunks_exact(self.n)) {
            // ln q_k = m + ln Σ_j exp(ln d_kj² − m), m = max_j ln d_kj²
            let m = (0..self.n).map(|j| log_sq(x[j], c[j], j)).fold(f64::NEG_INFINITY, f64::max);
            *o = if m == f64::NEG_INFINITY {
                m
            } else {
                m + (0..self.n).map(|j| (log_sq(x[j], c[j], j) - m).exp()).sum::<f64>().ln()
            };
            best = best.min(*o);
        }
        let ties = out.iter().filter(|&&l| l == best).count();
        let share = 1.0 / ties as f64;
        for o in out.iter_mut() {
            *o = if *o == best { share } else { 0.0 };
        }
    }
}

fn rename(e: PolicyError, what: &'static str) -> PolicyError {
    match e {
        PolicyError::NonFinite { index, .. } => PolicyError::NonFinite { what, index },
        PolicyError::OutOfBounds { index, value, lo, hi, .. } => {
            PolicyError::OutOfBounds { what, index, value, lo, hi }
        }
        other => other,
    }
}

impl Basis for GaussianRbfBasis {
    fn input_dim(&self) -> usize {
        self.n
    }
    fn dim(&self) -> usize {
        self.centers.len() / self.n
    }
    fn eval(&self, x: &[f64], out: &mut [f64]) {
        debug_assert_eq!(x.len(), self.n);
        debug_assert_eq!(out.len(), self.dim());
        let mut max = f64::NEG_INFINITY;
        for (o, c) in out.iter_mut().zip(self.centers.chunks_exact(self.n)) {
            let mut q = 0.0;
            for j in 0..self.n {
                let d = (x[j] - c[j]) * self.inv_widths[j];
                q += d * d;
            }
            *o = -0.5 * q;
            max = max.max(*o);
        }
        if self.normalized {
            if max == f64::NEG_INFINITY {
                // every squared distance overflowed (or x is not finite): `o − max` would be NaN
                self.normalized_beyond_overflow(x, out);
                return;
            }
            let mut sum = 0.0;
            for o in out.iter_mut() {
                *o = (*o - max).exp();
                sum += *o;
            }
            for o in out.iter_mut() {
                *o /= sum;
            }
        } else {
            for o in out.iter_mut() {
                *o = o.exp();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_values() {
        let b = GaussianRbfBasis::new(2, &[0.0, 0.0, 1.0, 2.0], &[1.0, 2.0], false).unwrap();
        assert_eq!((b.input_dim(), b.dim()), (2, 2));
        let mut out = [0.0; 2];
        b.eval(&[1.0, 2.0], &mut out);
        // distance² to center 0 in width units: 1 + 1 = 2
        assert!((out[0] - (-1.0f64).exp()).abs() < 1e-15);
        assert_eq!(out[1], 1.0);
        let nb = GaussianRbfBasis::new(2, &[0.0, 0.0, 1.0, 2.0], &[1.0, 2.0], true).unwrap();
        nb.eval(&[1.0, 2.0], &mut out);
        let e = (-1.0f64).exp();
        assert!((out[0] - e / (1.0 + e)).abs() < 1e-15);
        assert!((out[0] + out[1] - 1.0).abs() < 1e-15);
        // far away: finite, one-hot on the nearest center
        nb.eval(&[1e3, 2e3], &mut out);
        assert!(out.iter().all(|v| v.is_finite()));
        assert!((out[1] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn normalized_features_beyond_overflow_are_the_nearest_center() {
        let nb = GaussianRbfBasis::new(2, &[0.0, 0.0, 1.0, 2.0, -3.0, 1.0], &[1.0, 2.0], true).unwrap();
        let mut out = [0.0; 3];
        // ((1e200 − c)/w)² overflows for every center: previously all NaN
        nb.eval(&[1e200, 1e200], &mut out);
        assert_eq!(out, [0.0, 1.0, 0.0]);
        nb.eval(&[-1e200, 0.0], &mut out);
        assert_eq!(out, [0.0, 0.0, 1.0]);
        nb.eval(&[f64::MAX, -f64::MAX], &mut out);
        assert_eq!(out, [0.0, 1.0, 0.0]);
        // exactly tied centers share the mass
        let tied = GaussianRbfBasis::new(1, &[-1.0, 1.0, 1.0], &[1.0], true).unwrap();
        tied.eval(&[1e300], &mut out);
        assert_eq!(out, [0.0, 0.5, 0.5]);
        // tiny widths: overflow at moderate distances
        let narrow = GaussianRbfBasis::new(1, &[0.0, 1.0], &[f64::MIN_POSITIVE], true).unwrap();
        let mut two = [0.0; 2];
        narrow.eval(&[0.75], &mut two);
        assert_eq!(two, [0.0, 1.0]);
        // near f64::MAX the cancelled scores are still finite: the right center
        nb.eval(&[f64::MAX / 4.0, -f64::MAX / 4.0], &mut out);
        assert_eq!(out, [0.0, 1.0, 0.0]);
        // the features always sum to one
        nb.eval(&[1e-154, 1e200], &mut out);
        assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-15 && out.iter().all(|v| v.is_finite()));
        // a non-finite state is not validated by `eval`: NaN, not a made-up answer
        nb.eval(&[f64::NAN, 0.0], &mut out);
        assert!(out.iter().all(|v| v.is_nan()));
        nb.eval(&[f64::INFINITY, 0.0], &mut out);
        assert!(out.iter().all(|v| v.is_nan()));
        // the unnormalized form underflows to zero there
        let b = GaussianRbfBasis::new(2, &[0.0, 0.0, 1.0, 2.0, -3.0, 1.0], &[1.0, 2.0], false).unwrap();
        b.eval(&[1e200, 1e200], &mut out);
        assert_eq!(out, [0.0; 3]);
    }

    #[test]
    fn grid_layout() {
        let b = GaussianRbfBasis::grid(&[0.0, -1.0], &[1.0, 1.0], &[2, 3], true).unwrap();
        assert_eq!(b.dim(), 6);
        assert!(b.is_normalized());
        assert_eq!(b.centers(), &[0.0, -1.0, 0.0, 0.0, 0.0, 1.0, 1.0, -1.0, 1.0, 0.0, 1.0, 1.0]);
        let mut out = [0.0; 6];
        b.eval(&[0.3, 0.2], &mut out);
        assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-14);
        let single = GaussianRbfBasis::grid(&[0.0], &[2.0], &[1], false).unwrap();
        assert_eq!(single.centers(), &[1.0]);
        let mut o = [0.0];
        single.eval(&[3.0], &mut o); // width 2, distance 2 → exp(−½)
        assert!((o[0] - (-0.5f64).exp()).abs() < 1e-15);
    }

    #[test]
    fn invalid_arguments() {
        assert!(matches!(
            GaussianRbfBasis::new(2, &[0.0; 3], &[1.0; 2], false),
            Err(PolicyError::InvalidArgument { name: "centers", .. })
        ));
        assert!(matches!(
            GaussianRbfBasis::new(2, &[], &[1.0; 2], false),
            Err(PolicyError::InvalidArgument { name: "centers", .. })
        ));
        assert_eq!(
            GaussianRbfBasis::new(1, &[f64::NAN], &[1.0], false),
            Err(PolicyError::NonFinite { what: "centers", index: 0 })
        );
        assert_eq!(
            GaussianRbfBasis::new(2, &[0.0; 2], &[1.0], false),
            Err(PolicyError::WrongLength { what: "widths", expected: 2, found: 1 })
        );
        assert!(matches!(
            GaussianRbfBasis::new(1, &[0.0], &[0.0], false),
            Err(PolicyError::OutOfBounds { what: "widths", .. })
        ));
        // subnormal widths (1/w may be inf) are refused, given or from a grid spacing
        for w in [5e-324, 1e-309] {
            assert!(matches!(
                GaussianRbfBasis::new(1, &[0.0], &[w], true),
                Err(PolicyError::OutOfBounds { what: "widths", index: 0, .. })
            ));
            assert!(matches!(
                GaussianRbfBasis::grid(&[0.0], &[w], &[2], true),
                Err(PolicyError::OutOfBounds { what: "widths", index: 0, .. })
            ));
        }
        assert!(matches!(
            GaussianRbfBasis::grid(&[0.0], &[0.0], &[2], false),
            Err(PolicyError::InvalidArgument { name: "hi", .. })
        ));
        assert!(matches!(
            GaussianRbfBasis::grid(&[0.0], &[1.0], &[0], false),
            Err(PolicyError::InvalidArgument { name: "counts", .. })
        ));
    }
}
