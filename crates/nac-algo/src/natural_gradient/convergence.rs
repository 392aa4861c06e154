//! When has the critic's `w` converged? The actor's update rule (Table 1, step 4).
//!
//! The paper updates the actor when the direction of `w` has settled:
//! `∠(w_{t+1}, w_{t−τ}) ≤ ε` for all `τ ∈ [0, h]` (the poster's window), or — NC-2008 —
//! just `∠(w_{t+1}, w_t) ≤ ε` with `ε = π/180`. "Converged" means the cosine is **greater
//! than or equal to** `cos ε` (one public library has this comparison inverted; a test
//! below fails if it is).
//!
//! The one-step form fires on a freshly reset critic after a handful of samples, when its
//! estimate is still meaningless, and NAC then diverges (seen in an independent
//! prototype); both variants therefore also require a minimum number of samples since the
//! last actor update (≈200 noise-free on the cart-pole in that prototype).

use crate::error::AlgoError;

/// Largest accepted window `h` (the monitor stores `h + 1` directions).
pub const MAX_WINDOW: usize = 100_000;

/// The rule that decides when the actor steps.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ConvergenceTest {
    /// NC-2008's test `∠(w_t, w_{t−1}) ≤ ε`, armed only after `min_samples` samples
    /// since the last actor update.
    OneStep {
        /// Angle tolerance `ε` in radians (NC-2008: `π/180`).
        epsilon: f64,
        /// Samples required since the last actor update before the test may fire.
        min_samples: usize,
    },
    /// The poster's window: `∠(w_{t+1}, w_{t−τ}) ≤ ε` for every `τ ∈ [0, h]` (h + 1
    /// comparisons; `h = 0` is the one-step test), armed after `min_samples` samples. Checked oldest lag first, stopping at the first failure, so
    /// a step usually costs O(d) and only a passing test costs O(h·d).
    Window {
        /// Angle tolerance `ε` in radians.
        epsilon: f64,
        /// Window length `h ≥ 0`: the newest `w` is compared with the `h + 1` before it.
        h: usize,
        /// Samples required since the last actor update before the test may fire.
        min_samples: usize,
    },
    /// Step every `n` samples regardless of the angle (a fixed batch; the baseline used
    /// to isolate the effect of the angle test).
    Every {
        /// Samples per actor update, `n ≥ 1`.
        n: usize,
    },
}

impl ConvergenceTest {
    /// NC-2008's one-step test with `ε = 1°` and the given minimum sample count.
    pub fn nc2008(min_samples: usize) -> Self {
        Self::OneStep { epsilon: std::f64::consts::PI / 180.0, min_samples }
    }

    fn validate(&self) -> Result<(), AlgoError> {
        let check_eps = |e: f64| {
            if e.is_finite() && e > 0.0 && e < std::f64::consts::PI {
                Ok(())
            } else {
                Err(AlgoError::InvalidHyperparameter {
                    name: "epsilon",
                    reason: format!("angle tolerance must lie in (0, pi) radians, got {e:?}"),
                })
            }
        };
        match *self {
            Self::OneStep { epsilon, .. } => check_eps(epsilon),
            Self::Window { epsilon, h, .. } => {
                check_eps(epsilon)?;
                if h > MAX_WINDOW {
                    return Err(AlgoError::InvalidHyperparameter {
                        name: "h",
                        reason: format!("window must be at most {MAX_WINDOW}, got {h:?}"),
                    });
                }
                Ok(())
            }
            Self::Every { n } => {
                if n == 0 {
                    return Err(AlgoError::InvalidHyperparameter {
                        name: "n",
                        reason: "must be >= 1".into(),
                    });
                }
                Ok(())
            }
        }
    }
}

/// The state of a [`ConvergenceTest`]: the recent directions of `w`.
#[derive(Debug, Clone)]
pub struct ConvergenceMonitor {
    test: ConvergenceTest,
    d: usize,
    cos_eps: f64,
    /// ring buffer of unit vectors, `lags × d`
    ring: Vec<f64>,
    lags: usize,
    head: usize,
    filled: usize,
    unit: Vec<f64>,
    last_cosine: f64,
}

impl ConvergenceMonitor {
    /// A monitor for vectors of length `d`.
    pub fn new(test: ConvergenceTest, d: usize) -> Result<Self, AlgoError> {
        test.validate()?;
        let (lags, eps) = match test {
            ConvergenceTest::OneStep { epsilon, .. } => (1, epsilon),
            ConvergenceTest::Window { epsilon, h, .. } => (h + 1, epsilon),
            ConvergenceTest::Every { .. } => (1, std::f64::consts::FRAC_PI_2),
        };
        Ok(Self {
            test,
            d,
            cos_eps: eps.cos(),
            ring: vec![0.0; lags * d],
            lags,
            head: 0,
            filled: 0,
            unit: vec![0.0; d],
            last_cosine: f64::NAN,
        })
    }

    /// The test in force.
    pub fn test(&self) -> ConvergenceTest {
        self.test
    }

    /// Forgets the stored directions (after an actor update).
    pub fn reset(&mut self) {
        self.filled = 0;
        self.head = 0;
        self.last_cosine = f64::NAN;
    }

    /// The cosine between the last two directions seen (NaN until two were seen).
    pub fn last_cosine(&self) -> f64 {
        self.last_cosine
    }

    /// The length of the vectors this monitor compares.
    pub fn dim(&self) -> usize {
        self.d
    }

    /// Feeds the newest `w` (after `samples` samples since the last actor update) and
    /// returns `true` when the actor should step. Allocation-free.
    ///
    /// A zero or non-finite `w` is not stored and never counts as converged; a finite `w`
    /// whose squared norm over- or underflows is normalized with scaling, so the test stays
    /// armed for any finite `w ≠ 0`.
    ///
    /// **Panics** if `w.len()` differs from the length the monitor was built for (an `O(1)`
    /// check in every build: a wrong length would compare against stale entries); use
    /// [`try_observe`](Self::try_observe) for a typed error instead.
    pub fn observe(&mut self, w: &[f64], samples: usize) -> bool {
        assert_eq!(
            w.len(),
            self.d,
            "ConvergenceMonitor::observe: w has length {}, the monitor compares vectors of length {}",
            w.len(),
            self.d
        );
        self.observe_unchecked(w, samples)
    }

    /// [`observe`](Self::observe) with a typed error for a wrong length.
    ///
    /// Errors: [`AlgoError::DimensionMismatch`] (`expected` the monitor's length); the
    /// monitor is then unchanged.
    pub fn try_observe(&mut self, w: &[f64], samples: usize) -> Result<bool, AlgoError> {
        crate::error::check_dim("ConvergenceMonitor: length of w", self.d, w.len())?;
        Ok(self.observe_unchecked(w, samples))
    }

    fn observe_unchecked(&mut self, w: &[f64], samples: usize) -> bool {
        let mut norm = w.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(norm.is_finite() && norm > 0.0) {
            // The plain sum of squares over- or underflowed (or `w` is zero or not finite):
            // only then the scaled norm, so every result on ordinary input is unchanged.
            norm = scaled_norm(w);
        }
        let valid = norm.is_finite() && norm > 0.0;
        if valid {
            for (u, &v) in self.unit.iter_mut().zip(w) {
                *u = v / norm;
            }
        }
        let d = self.d;
        let verdict = match self.test {
            ConvergenceTest::Every { n } => samples >= n,
            ConvergenceTest::OneStep { min_samples, .. } | ConvergenceTest::Window { min_samples, .. } => {
                valid && samples >= min_samples && self.filled == self.lags && {
                    // oldest lag first: it is the one most likely to fail
                    let mut ok = true;
                    for k in 0..self.lags {
                        let slot = (self.head + k) % self.lags;
                        let c = cosine(&self.unit, &self.ring[slot * d..(slot + 1) * d]);
                        if c < self.cos_eps {
                            ok = false;
                            break;
                        }
                    }
                    ok
                }
            }
        };
        if valid {
            if self.filled > 0 {
                let newest = (self.head + self.lags - 1) % self.lags;
                self.last_cosine = cosine(&self.unit, &self.ring[newest * d..(newest + 1) * d]);
            }
            let slot = self.head;
            self.ring[slot * d..(slot + 1) * d].copy_from_slice(&self.unit);
            self.head = (self.head + 1) % self.lags;
            self.filled = (self.filled + 1).min(self.lags);
        }
        verdict
    }
}

#[inline]
fn cosine(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `‖v‖₂` computed as `m·‖v/m‖₂` with `m = max |v_i|`, which neither overflows nor
/// underflows for finite `v`; `0` for `v = 0`, NaN if an entry is not finite.
fn scaled_norm(v: &[f64]) -> f64 {
    let m = v.iter().fold(0.0f64, |m, x| if x.abs() > m || x.is_nan() { x.abs() } else { m });
    if m == 0.0 || !m.is_finite() {
        return if v.iter().all(|x| x.is_finite()) { 0.0 } else { f64::NAN };
    }
    m * v.iter().map(|x| (x / m) * (x / m)).sum::<f64>().sqrt()
}

/// The angle in radians between two vectors of the same length (NaN if either is zero or
/// has a non-finite entry). Vectors whose norms or dot product over- or underflow are
/// compared after scaling each by its largest entry.
///
/// Errors: [`AlgoError::DimensionMismatch`] for vectors of different lengths.
pub fn angle_between(a: &[f64], b: &[f64]) -> Result<f64, AlgoError> {
    crate::error::check_dim("angle_between: length of the second vector", a.len(), b.len())?;
    let na = a.iter().map(|v| v * v).sum::<f64>().sqrt();
    let nb = b.iter().map(|v| v * v).sum::<f64>().sqrt();
    let dot = cosine(a, b);
    // `na·nb` finite and positive implies both norms are; otherwise compare unit-scale
    // copies `a/‖a‖`, `b/‖b‖` (without allocating)
    let (dot, scale) = if (na * nb).is_finite() && na * nb > 0.0 && dot.is_finite() {
        (dot, na * nb)
    } else {
        let (ma, mb) = (scaled_norm(a), scaled_norm(b));
        if !(ma.is_finite() && mb.is_finite()) || ma == 0.0 || mb == 0.0 {
            return Ok(f64::NAN);
        }
        (a.iter().zip(b).map(|(x, y)| (x / ma) * (y / mb)).sum::<f64>(), 1.0)
    };
    Ok((dot / scale).clamp(-1.0, 1.0).acos())
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEG: f64 = std::f64::consts::PI / 180.0;

    fn dir(angle: f64) -> [f64; 2] {
        [angle.cos(), angle.sin()]
    }

    #[test]
    fn parallel_directions_converge_and_orthogonal_ones_do_not() {
        let mut m =
            ConvergenceMonitor::new(ConvergenceTest::OneStep { epsilon: DEG, min_samples: 0 }, 2).unwrap();
        assert!(!m.observe(&dir(0.0), 1), "needs a previous direction");
        assert!(m.observe(&dir(0.5 * DEG), 2), "0.5 degrees apart must count as converged");
        assert!(!m.observe(&dir(90.0 * DEG), 3), "90 degrees apart must not count as converged");
        // an inverted comparison (cos < cos ε) would accept this and reject the 0.5° case
        assert!(!m.observe(&dir(92.0 * DEG), 4) || m.last_cosine() >= DEG.cos());
        assert!((m.last_cosine() - (2.0 * DEG).cos()).abs() < 1e-12);
    }

    #[test]
    fn min_samples_arms_the_test() {
        let mut m = ConvergenceMonitor::new(ConvergenceTest::nc2008(5), 2).unwrap();
        for s in 1..5 {
            assert!(!m.observe(&dir(0.0), s));
        }
        assert!(m.observe(&dir(0.0), 5));
    }

    #[test]
    fn window_requires_every_lag() {
        let mut m =
            ConvergenceMonitor::new(ConvergenceTest::Window { epsilon: DEG, h: 2, min_samples: 0 }, 2)
                .unwrap();
        // a slow drift of 0.6° per step: each step is within 1°, but the lag-3 comparison is
        // 1.8° away (h = 2 compares with the three previous directions)
        assert!(!m.observe(&dir(0.0), 1));
        assert!(!m.observe(&dir(0.6 * DEG), 2));
        assert!(!m.observe(&dir(1.2 * DEG), 3));
        assert!(!m.observe(&dir(1.8 * DEG), 4), "the oldest direction is 1.8 degrees away");
        // now hold still: 1.2° to the oldest still fails, then every lag is within 1°
        assert!(!m.observe(&dir(1.8 * DEG), 5), "the oldest direction is 1.2 degrees away");
        assert!(m.observe(&dir(1.8 * DEG), 6));
        // the same drift passes the one-step test
        let mut one =
            ConvergenceMonitor::new(ConvergenceTest::OneStep { epsilon: DEG, min_samples: 0 }, 2).unwrap();
        one.observe(&dir(0.0), 1);
        assert!(one.observe(&dir(0.6 * DEG), 2));
    }

    #[test]
    fn reset_forgets_directions_and_zero_vectors_never_converge() {
        let mut m = ConvergenceMonitor::new(ConvergenceTest::nc2008(0), 2).unwrap();
        m.observe(&dir(0.0), 1);
        m.reset();
        assert!(!m.observe(&dir(0.0), 2));
        assert!(!m.observe(&[0.0, 0.0], 3));
        assert!(!m.observe(&[f64::NAN, 0.0], 4));
    }

    #[test]
    fn invalid_tests_are_rejected() {
        assert!(
            ConvergenceMonitor::new(ConvergenceTest::OneStep { epsilon: 0.0, min_samples: 0 }, 2).is_err()
        );
        assert!(
            ConvergenceMonitor::new(ConvergenceTest::OneStep { epsilon: f64::NAN, min_samples: 0 }, 2)
                .is_err()
        );
        assert!(
            ConvergenceMonitor::new(
                ConvergenceTest::Window { epsilon: DEG, h: MAX_WINDOW + 1, min_samples: 0 },
                2
            )
            .is_err()
        );
        assert!(ConvergenceMonitor::new(ConvergenceTest::Every { n: 0 }, 2).is_err());
        assert!((angle_between(&[1.0, 0.0], &[0.0, 2.0]).unwrap() - 90.0 * DEG).abs() < 1e-12);
    }

    /// A finite ‖w‖ beyond 1e154 (‖w‖² = inf) or below 1e-154 (‖w‖² = 0) keeps the test
    /// armed, with the verdicts of the same directions at unit scale.
    #[test]
    fn huge_and_tiny_finite_vectors_are_compared_by_direction() {
        for scale in [1e200, 1e-200, f64::MAX / 2.0] {
            let mut m = ConvergenceMonitor::new(ConvergenceTest::OneStep { epsilon: DEG, min_samples: 0 }, 2)
                .unwrap();
            let d0 = dir(0.0).map(|v| v * scale);
            let d1 = dir(0.5 * DEG).map(|v| v * scale);
            let d2 = dir(90.0 * DEG).map(|v| v * scale);
            assert!(!m.observe(&d0, 1));
            assert!(m.observe(&d1, 2), "scale {scale:e}: 0.5 degrees apart must converge");
            assert!((m.last_cosine() - (0.5 * DEG).cos()).abs() < 1e-12, "scale {scale:e}");
            assert!(!m.observe(&d2, 3), "scale {scale:e}");
            let angle = angle_between(&d0, &d1).unwrap();
            assert!((angle - 0.5 * DEG).abs() < 1e-9, "scale {scale:e}: {angle}");
        }
        assert!(angle_between(&[0.0, 0.0], &[1.0, 0.0]).unwrap().is_nan());
        assert!(angle_between(&[f64::INFINITY, 0.0], &[1.0, 0.0]).unwrap().is_nan());
    }

    #[test]
    fn wrong_lengths_are_refused() {
        let mut m =
            ConvergenceMonitor::new(ConvergenceTest::OneStep { epsilon: DEG, min_samples: 0 }, 2).unwrap();
        assert_eq!(m.dim(), 2);
        let e = m.try_observe(&[1.0, 0.0, 0.0], 1).unwrap_err();
        assert_eq!(
            e,
            AlgoError::DimensionMismatch { what: "ConvergenceMonitor: length of w", expected: 2, found: 3 }
        );
        assert!(!m.try_observe(&[1.0, 0.0], 1).unwrap());
        assert!(m.try_observe(&[1.0, 1e-3], 2).unwrap());
        let caught = std::panic::catch_unwind(move || m.observe(&[1.0], 3));
        let msg = caught.unwrap_err().downcast_ref::<String>().cloned().unwrap_or_default();
        assert!(msg.contains("w has length 1, the monitor compares vectors of length 2"), "{msg}");
        let e = angle_between(&[1.0, 0.0], &[1.0, 0.0, 5.0]).unwrap_err();
        assert!(matches!(e, AlgoError::DimensionMismatch { expected: 2, found: 3, .. }), "{e}");
    }
}
