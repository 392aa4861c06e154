//! [`BatchGaussian`] as a [`Policy`]: the paper's learners (NAC with LSTD-Q(λ), episodic NAC,
//! REINFORCE/GPOMDP) on the batch natural gradient's policies, so that comparing them is a
//! matter of choosing the learner.
//!
//! The state `x` is the **raw observation** (`state_dim = obs_dim`); every method normalizes
//! it with the policy's own [`ObsNormalizer`](super::ObsNormalizer), which the trait never
//! changes: the normalization is frozen for as long as a learner holds the policy through this
//! trait. Give it statistics first, from observations of the initial policy
//! ([`BatchGaussian::initialize_normalization`]), or leave it at the identity.
//!
//! * sample, `log π` and the score are the type's own
//!   ([`sample_from_features`](BatchGaussian::sample_from_features),
//!   [`log_prob_from_features`](BatchGaussian::log_prob_from_features),
//!   [`score_from_features`](BatchGaussian::score_from_features)) on the feature row of `x`;
//!   for the MLP, whose features have parameters, the score is the type's backward pass
//!   ([`BatchGaussian::score`]);
//! * the point Fisher: for the linear and Fourier maps the closed form of the type's docs,
//!   block diagonal, `φ̃φ̃ᵀ/σ_i²` for row `i` of `W` and 2 for each `log σ_i`; for the MLP
//!   `JᵀΣ⁻¹J` over the mean's parameters (`J = ∂μ/∂θ`) and `2I` over `log σ`, with the rows
//!   of `J` read off `m` scores: at `u = μ(x) + σ_i e_i` the score's mean part is `J_iᵀ/σ_i`;
//! * [`project_params`](Policy::project_params) clamps each `log σ_i` into
//!   `[MIN_LOG_STD, MAX_LOG_STD]`, so an actor step never ends a run on the bound.
//!
//! # The feature row, without allocating
//!
//! Every method needs the row `φ̃(ô)` of length `F = dim φ + 1`, and the trait gives it no
//! buffer (`sample` and `log_prob` have none of that size, and the type has no interior
//! scratch: it is `Sync`, compared with `==`, and stored in files). The row lives on the stack:
//! a 32-entry array for the small linear policies (zeroing a 4 KB array per call would cost
//! more than the arithmetic), a [`STACK_FEATURE_ROW`]-entry array up to that length (every
//! linear policy of the MuJoCo suite, the default 300 random features). Longer rows fall back
//! to one scratch vector per thread, which grows once to the longest row the thread has seen
//! and is reused afterwards: no allocation per step, only at a thread's first call with a
//! longer row. A thread-local rather than a `RefCell` in the policy, so the policy stays
//! `Sync` and its equality and file format do not see a cache; the closure that reads the row
//! never re-enters this module, so the `RefCell` borrow cannot fail. The MLP's score and
//! Fisher need the type's [`Workspace`] (the forward pass's activations): one per thread
//! likewise, made at the thread's first call for a policy of those sizes (and again only when
//! the thread switches to a policy of other sizes).

use super::features::{FeatureMap, median_bandwidth};
use super::gaussian::{BatchGaussian, MAX_LOG_STD, MIN_LOG_STD, Workspace};
use crate::error::invalid;
use crate::{Policy, PolicyError};
use std::cell::RefCell;

/// The longest feature row `F` that [`BatchGaussian`]'s [`Policy`] methods keep on the stack
/// (4 KB); longer rows use a per-thread scratch (module docs).
pub const STACK_FEATURE_ROW: usize = 512;

/// The short stack tier (module docs).
const SMALL_ROW: usize = 32;

/// The sizes a [`Workspace`] scratch fits: `(n, first hidden layer, F, d, m)`.
type WorkspaceKey = (usize, usize, usize, usize, usize);

/// The MLP's per-thread scratch: its workspace, a score of length `d`, an action of length `m`.
struct MlpScratch {
    key: WorkspaceKey,
    ws: Workspace,
    psi: Vec<f64>,
    u: Vec<f64>,
}

thread_local! {
    static LONG_ROW: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
    static MLP_SCRATCH: RefCell<Option<MlpScratch>> = const { RefCell::new(None) };
}

/// Runs `f` with this thread's [`MlpScratch`] for `pi` (made on first use, or for a policy
/// of other sizes).
fn with_mlp_scratch<T>(pi: &BatchGaussian, f: impl FnOnce(&mut MlpScratch) -> T) -> T {
    let h1 = match pi.feature_map() {
        FeatureMap::Mlp(h) => h.hidden()[0],
        _ => 0,
    };
    let (m, d) = (BatchGaussian::action_dim(pi), BatchGaussian::num_params(pi));
    let key = (pi.obs_dim(), h1, pi.feature_dim(), d, m);
    MLP_SCRATCH.with(|cell| {
        let mut slot = cell.borrow_mut();
        if slot.as_ref().is_none_or(|s| s.key != key) {
            *slot = Some(MlpScratch { key, ws: pi.workspace(), psi: vec![0.0; d], u: vec![0.0; m] });
        }
        f(slot.as_mut().expect("made above"))
    })
}

/// Runs `f` on the feature row of the raw observation `x` in a stack array of `N` entries.
#[inline]
fn on_stack<const N: usize, T>(pi: &BatchGaussian, x: &[f64], f: impl FnOnce(&[f64]) -> T) -> T {
    let mut buf = [0.0; N];
    let row = &mut buf[..pi.feature_dim()];
    pi.features(x, row);
    f(row)
}

/// Runs `f` on the feature row `φ̃(ô)` of the raw observation `x` (module docs for where it
/// lives).
#[inline]
fn with_row<T>(pi: &BatchGaussian, x: &[f64], f: impl FnOnce(&[f64]) -> T) -> T {
    let len = pi.feature_dim();
    if len <= SMALL_ROW {
        on_stack::<SMALL_ROW, T>(pi, x, f)
    } else if len <= STACK_FEATURE_ROW {
        on_stack::<STACK_FEATURE_ROW, T>(pi, x, f)
    } else {
        LONG_ROW.with(|cell| {
            let mut v = cell.borrow_mut();
            if v.len() < len {
                v.resize(len, 0.0);
            }
            let row = &mut v[..len];
            pi.features(x, row);
            f(row)
        })
    }
}

impl BatchGaussian {
    /// Sets the normalization for a learner that keeps it frozen (the paper's learners through
    /// [`Policy`]): merges the raw observations `obs` (row-major `rows × n`, e.g. a batch
    /// collected with the initial policy) into the normalizer and, for the Fourier map, sets
    /// the bandwidth by the [`median_bandwidth`] of at most 400 normalized rows — what the
    /// batch learner does with its first batch. The merge preserves the mean action
    /// ([`merge_preserving`](BatchGaussian::merge_preserving)); the bandwidth does not, so
    /// call it on the initial policy (`W = 0`), before learning.
    ///
    /// Errors: [`PolicyError::InvalidArgument`] (`obs`) for a normalizer that already has
    /// statistics, no rows, or a length that is not a multiple of `n`;
    /// [`PolicyError::NonFinite`] for a non-finite entry. The policy is unchanged on error.
    pub fn initialize_normalization(&mut self, obs: &[f64]) -> Result<(), PolicyError> {
        let n = self.obs_dim();
        if self.normalizer().count() > 0.0 {
            return Err(invalid("obs", "the normalizer already has statistics"));
        }
        if obs.is_empty() || !obs.len().is_multiple_of(n) {
            return Err(invalid(
                "obs",
                format!("length {} is not a positive multiple of obs_dim {n}", obs.len()),
            ));
        }
        crate::error::check_finite("obs", obs)?;
        self.merge_preserving(obs);
        if matches!(self.feature_map(), FeatureMap::Fourier(_)) {
            let z = self.normalizer().clone();
            let mut zs = vec![0.0; obs.len()];
            for (o, d) in obs.chunks_exact(n).zip(zs.chunks_exact_mut(n)) {
                z.normalize(o, d);
            }
            if let Some(nu) = median_bandwidth(&zs, n, 400)
                && let FeatureMap::Fourier(ff) = self.feature_map_mut()
            {
                ff.set_bandwidth(nu)?;
            }
        }
        Ok(())
    }
}

impl Policy for BatchGaussian {
    fn state_dim(&self) -> usize {
        self.obs_dim()
    }

    fn action_dim(&self) -> usize {
        BatchGaussian::action_dim(self)
    }

    fn num_params(&self) -> usize {
        BatchGaussian::num_params(self)
    }

    fn params(&self) -> &[f64] {
        BatchGaussian::params(self)
    }

    fn set_params(&mut self, theta: &[f64]) -> Result<(), PolicyError> {
        BatchGaussian::set_params(self, theta)
    }

    #[inline]
    fn sample<R: rand::Rng + ?Sized>(&self, x: &[f64], rng: &mut R, u: &mut [f64]) {
        with_row(self, x, |phi| self.sample_from_features(phi, rng, u))
    }

    #[inline]
    fn log_prob(&self, x: &[f64], u: &[f64]) -> f64 {
        with_row(self, x, |phi| self.log_prob_from_features(phi, u))
    }

    #[inline]
    fn score(&self, x: &[f64], u: &[f64], psi: &mut [f64]) {
        if self.feature_map().has_params() {
            with_mlp_scratch(self, |s| BatchGaussian::score(self, x, u, &mut s.ws, psi))
        } else {
            with_row(self, x, |phi| self.score_from_features(phi, u, psi))
        }
    }

    /// Linear and Fourier maps: block diagonal, `φ̃φ̃ᵀ/σ_i²` for row `i` of `W`, 2 for each
    /// `log σ_i`. The MLP: `JᵀΣ⁻¹J` over the mean's parameters from `m` scores, `2I` over
    /// `log σ` (module docs).
    fn all_action_fisher(&self, x: &[f64], out: &mut [f64]) {
        let (m, f, d) =
            (BatchGaussian::action_dim(self), self.feature_dim(), BatchGaussian::num_params(self));
        debug_assert_eq!(out.len(), d * d);
        out.fill(0.0);
        let logs = self.log_std_range();
        if self.feature_map().has_params() {
            with_mlp_scratch(self, |s| {
                self.mean(x, &mut s.ws, &mut s.u);
                for i in 0..m {
                    let mu_i = s.u[i];
                    s.u[i] = mu_i + self.sigma(i);
                    BatchGaussian::score(self, x, &s.u, &mut s.ws, &mut s.psi);
                    s.u[i] = mu_i;
                    // v = J_iᵀ/σ_i outside the log σ entries: F += v vᵀ (the same bits in
                    // both triangles)
                    let v = &s.psi;
                    for k in (0..d).filter(|k| !logs.contains(k)) {
                        let row = &mut out[k * d..(k + 1) * d];
                        for l in (0..d).filter(|l| !logs.contains(l)) {
                            row[l] += v[k] * v[l];
                        }
                    }
                }
            });
            for k in logs {
                out[k * d + k] = 2.0;
            }
            return;
        }
        with_row(self, x, |phi| {
            for i in 0..m {
                let s = self.sigma(i);
                let inv_var = 1.0 / (s * s);
                for j in 0..f {
                    let row = &mut out[(i * f + j) * d + i * f..(i * f + j) * d + (i + 1) * f];
                    // (φ̃_j φ̃_k)/σ²: the same bits in both triangles
                    for (o, p) in row.iter_mut().zip(phi) {
                        *o = phi[j] * p * inv_var;
                    }
                }
            }
        });
        for i in 0..m {
            out[(m * f + i) * d + m * f + i] = 2.0;
        }
    }

    /// Clamps each `log σ_i` into `[MIN_LOG_STD, MAX_LOG_STD]` (non-finite entries are left
    /// for [`set_params`](Policy::set_params) to refuse).
    fn project_params(&self, theta: &mut [f64]) -> bool {
        let mut changed = false;
        for l in &mut theta[self.log_std_range()] {
            if l.is_finite() && !(MIN_LOG_STD..=MAX_LOG_STD).contains(l) {
                *l = l.clamp(MIN_LOG_STD, MAX_LOG_STD);
                changed = true;
            }
        }
        changed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{check_score_fd, fd_score};
    use rand_pcg::Pcg64;

    /// A linear, two Fourier (one with a row too long for the stack) and an MLP policy, with
    /// normalization statistics and generic parameters (every one nonzero: the MLP's layers
    /// get a gradient).
    fn policies() -> Vec<BatchGaussian> {
        let mut rng = Pcg64::new(11, 0);
        let obs = [0.0, 1.0, 2.0, 1.0, 3.0, -2.0, 0.5, 0.0, 0.0, -1.0, 2.0, 1.0];
        let mut v = vec![
            BatchGaussian::linear(3, 2, &[-0.3, 0.2]).unwrap(),
            BatchGaussian::fourier(3, 2, 7, &[0.1, -0.5], &mut rng).unwrap(),
            BatchGaussian::fourier(3, 1, STACK_FEATURE_ROW + 40, &[0.0], &mut rng).unwrap(),
            BatchGaussian::mlp(3, 2, [4, 3], &[0.1, -0.2], &mut rng).unwrap(),
        ];
        for pi in &mut v {
            pi.initialize_normalization(&obs).unwrap();
            let theta: Vec<f64> = (0..pi.num_params()).map(|k| ((k as f64) * 0.77).sin() * 0.4).collect();
            Policy::set_params(pi, &theta).unwrap();
        }
        v
    }

    /// Through the trait, the score is the finite-difference gradient of the trait's
    /// `log_prob` at raw observations (normalized inside); the sample, `log π` and score are
    /// bit for bit the type's own on the feature row, on the stack and on the long-row path;
    /// and a score with one sign flipped fails the same finite-difference check.
    #[test]
    fn the_score_is_the_gradient_of_log_prob_and_a_wrong_sign_is_caught() {
        let mut rng = Pcg64::new(5, 3);
        for pi in policies() {
            let (m, d) = (Policy::action_dim(&pi), Policy::num_params(&pi));
            assert_eq!(pi.state_dim(), 3);
            for x in [[0.4, 2.0, -1.0], [3.0, -1.0, 0.2]] {
                let mut u = vec![0.0; m];
                let mut rng2 = rng.clone();
                Policy::sample(&pi, &x, &mut rng, &mut u);
                let mut phi = vec![0.0; pi.feature_dim()];
                pi.features(&x, &mut phi);
                let mut u2 = vec![0.0; m];
                pi.sample_from_features(&phi, &mut rng2, &mut u2);
                assert_eq!(u, u2, "{}", pi.feature_map().name());
                assert_eq!(
                    Policy::log_prob(&pi, &x, &u).to_bits(),
                    pi.log_prob_from_features(&phi, &u).to_bits()
                );
                let (mut psi, mut own) = (vec![0.0; d], vec![0.0; d]);
                Policy::score(&pi, &x, &u, &mut psi);
                if pi.feature_map().has_params() {
                    BatchGaussian::score(&pi, &x, &u, &mut pi.workspace(), &mut own);
                } else {
                    pi.score_from_features(&phi, &u, &mut own);
                }
                assert_eq!(psi, own);
                check_score_fd(&pi, &x, &u, 1e-6);
                // the fault twin: one sign wrong, at the entry with the largest gradient
                let fd = fd_score(&pi, &x, &u);
                let k = (0..d).max_by(|&a, &b| fd[a].abs().total_cmp(&fd[b].abs())).unwrap();
                assert!(fd[k].abs() > 0.1, "a gradient entry large enough to tell a sign");
                let mut twin = psi.clone();
                twin[k] = -twin[k];
                let worst =
                    twin.iter().zip(&fd).map(|(a, b)| (a - b).abs() / (1.0 + b.abs())).fold(0.0, f64::max);
                assert!(worst > 1e-6, "a wrong sign passes the finite-difference check");
            }
        }
    }

    /// `all_action_fisher` against the Monte-Carlo mean of `ψψᵀ` under `π(·|x)`, fixed seed:
    /// each entry within 5 standard errors of the mean (the sample standard deviation of
    /// `ψ_kψ_l` over `√N`, plus 1e-12 for entries that are 0 exactly); the Fisher with one
    /// entry's sign flipped (the fault twin) lies outside those bounds.
    #[test]
    fn the_point_fisher_is_the_mean_of_the_score_outer_product_and_a_wrong_sign_is_caught() {
        for pi in policies().into_iter().filter(|pi| pi.feature_dim() <= STACK_FEATURE_ROW) {
            let d = Policy::num_params(&pi);
            let x = [1.0, 0.0, 0.3];
            let mut f = vec![0.0; d * d];
            pi.all_action_fisher(&x, &mut f);
            let reps = 100_000;
            let mut rng = Pcg64::new(8, 1);
            let (mut u, mut psi) = (vec![0.0; Policy::action_dim(&pi)], vec![0.0; d]);
            let (mut sum, mut sq) = (vec![0.0; d * d], vec![0.0; d * d]);
            for _ in 0..reps {
                Policy::sample(&pi, &x, &mut rng, &mut u);
                Policy::score(&pi, &x, &u, &mut psi);
                for k in 0..d {
                    for l in 0..d {
                        let p = psi[k] * psi[l];
                        sum[k * d + l] += p;
                        sq[k * d + l] += p * p;
                    }
                }
            }
            let n = reps as f64;
            let bound: Vec<f64> = (0..d * d)
                .map(|i| {
                    let mean = sum[i] / n;
                    let var = (sq[i] / n - mean * mean).max(0.0);
                    5.0 * (var / n).sqrt() + 1e-12
                })
                .collect();
            let outside = |g: &[f64]| (0..d * d).filter(|&i| (sum[i] / n - g[i]).abs() > bound[i]).count();
            assert_eq!(outside(&f), 0, "{}: entries outside 5 standard errors", pi.feature_map().name());
            // symmetric, and the log σ block is 2 I
            for k in 0..d {
                for l in 0..d {
                    assert_eq!(f[k * d + l], f[l * d + k]);
                }
            }
            for k in pi.log_std_range() {
                assert_eq!(f[k * d + k], 2.0);
            }
            let big = (0..d * d)
                .filter(|&i| i / d != i % d)
                .max_by(|&a, &b| f[a].abs().total_cmp(&f[b].abs()))
                .unwrap();
            let mut twin = f.clone();
            twin[big] = -twin[big];
            assert!(outside(&twin) > 0, "a Fisher entry of the wrong sign passes");
        }
    }

    #[test]
    fn the_normalization_is_set_once_and_the_projection_clamps_log_sigma() {
        let mut pi = BatchGaussian::linear(2, 1, &[0.0]).unwrap();
        assert!(pi.initialize_normalization(&[1.0, 2.0, 3.0]).is_err(), "3 entries, n = 2");
        assert!(matches!(
            pi.initialize_normalization(&[1.0, f64::NAN]),
            Err(PolicyError::NonFinite { index: 1, .. })
        ));
        assert_eq!(pi.normalizer().count(), 0.0, "unchanged on error");
        pi.initialize_normalization(&[1.0, 2.0, 3.0, 6.0]).unwrap();
        assert_eq!(pi.normalizer().mean(), &[2.0, 4.0]);
        assert!(pi.initialize_normalization(&[1.0, 2.0]).is_err(), "a second time");
        // the Fourier bandwidth is set from the normalized rows
        let mut rff = BatchGaussian::fourier(1, 1, 4, &[0.0], &mut Pcg64::new(1, 1)).unwrap();
        rff.initialize_normalization(&[0.0, 10.0, 30.0]).unwrap();
        let FeatureMap::Fourier(ff) = rff.feature_map() else { unreachable!() };
        let s = rff.normalizer().inv_std()[0];
        assert!((ff.bandwidth() - 20.0 * s).abs() < 1e-12, "the median distance 20, normalized");

        let mut theta = Policy::params(&pi).to_vec();
        assert!(!pi.project_params(&mut theta));
        theta[3] = 50.0;
        theta[0] = 1e9; // a mean weight is not bounded
        assert!(pi.project_params(&mut theta));
        assert_eq!((theta[3], theta[0]), (MAX_LOG_STD, 1e9));
        theta[3] = f64::NAN;
        assert!(!pi.project_params(&mut theta), "non-finite entries are set_params' to refuse");
        // the MLP's layers follow log σ in θ and are not bounded
        let mlp = BatchGaussian::mlp(2, 1, [2, 2], &[0.0], &mut Pcg64::new(2, 2)).unwrap();
        let mut theta = Policy::params(&mlp).to_vec();
        theta[mlp.log_std_range().end] = 50.0;
        assert!(!mlp.project_params(&mut theta));
        theta[mlp.log_std_range().start] = -50.0;
        assert!(mlp.project_params(&mut theta));
        assert_eq!(theta[mlp.log_std_range().start], MIN_LOG_STD);
        assert_eq!(pi.linear_gain(), None);
    }
}
