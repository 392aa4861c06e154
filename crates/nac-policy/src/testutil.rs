//! Shared checks for the policy tests.
//!
//! Finite-difference tolerance: a central difference with step `h` has truncation error
//! `h²/6 · |∂³ log π|` and rounding error about `ε_mach · |log π| / h`. With `h = 1e-5` (scaled
//! by `max(1, |θ_k|)`) and the bounded test inputs used here both are ≲ 1e-9, so a relative
//! tolerance of 1e-6 on `1 + |ψ_k|` leaves a wide margin, while any real mistake in a score
//! (a wrong factor, sign or missing chain-rule term) is off by `O(|ψ_k|)`.

use crate::Policy;

/// Central-difference step for parameter value `t`.
fn step(t: f64) -> f64 {
    1e-5 * t.abs().max(1.0)
}

/// Asserts `|a − b| ≤ tol · (1 + |b|)`, with a message.
#[track_caller]
pub(crate) fn assert_close(a: f64, b: f64, tol: f64, what: &str) {
    assert!(
        (a - b).abs() <= tol * (1.0 + b.abs()),
        "{what}: {a} vs {b} (diff {:e}, tol {tol:e})",
        (a - b).abs()
    );
}

/// The finite-difference gradient of `log π(u|x)` with respect to θ.
pub(crate) fn fd_score<P: Policy + Clone>(pi: &P, x: &[f64], u: &[f64]) -> Vec<f64> {
    let theta = pi.params().to_vec();
    let mut q = pi.clone();
    let mut t = theta.clone();
    (0..theta.len())
        .map(|k| {
            let h = step(theta[k]);
            t[k] = theta[k] + h;
            q.set_params(&t).expect("theta + h admissible");
            let lp = q.log_prob(x, u);
            t[k] = theta[k] - h;
            q.set_params(&t).expect("theta - h admissible");
            let lm = q.log_prob(x, u);
            t[k] = theta[k];
            (lp - lm) / (2.0 * h)
        })
        .collect()
}

/// The Hessian `∇²_θ log π(u|x)` by central differences of the score (row-major).
pub(crate) fn fd_hessian<P: Policy + Clone>(pi: &P, x: &[f64], u: &[f64]) -> Vec<f64> {
    let p = pi.num_params();
    let theta = pi.params().to_vec();
    let mut q = pi.clone();
    let mut t = theta.clone();
    let (mut sp, mut sm) = (vec![0.0; p], vec![0.0; p]);
    let mut h_out = vec![0.0; p * p];
    for k in 0..p {
        let h = step(theta[k]);
        t[k] = theta[k] + h;
        q.set_params(&t).expect("theta + h admissible");
        q.score(x, u, &mut sp);
        t[k] = theta[k] - h;
        q.set_params(&t).expect("theta - h admissible");
        q.score(x, u, &mut sm);
        t[k] = theta[k];
        for l in 0..p {
            h_out[k * p + l] = (sp[l] - sm[l]) / (2.0 * h);
        }
    }
    // Symmetrize: the two triangles carry independent rounding errors.
    for k in 0..p {
        for l in 0..k {
            let m = 0.5 * (h_out[k * p + l] + h_out[l * p + k]);
            h_out[k * p + l] = m;
            h_out[l * p + k] = m;
        }
    }
    h_out
}

/// Asserts that the score equals the finite-difference gradient of `log_prob`.
#[track_caller]
pub(crate) fn check_score_fd<P: Policy + Clone>(pi: &P, x: &[f64], u: &[f64], tol: f64) {
    let mut psi = vec![0.0; pi.num_params()];
    pi.score(x, u, &mut psi);
    let fd = fd_score(pi, x, u);
    for k in 0..psi.len() {
        assert_close(psi[k], fd[k], tol, &format!("score[{k}] vs finite difference"));
    }
}

/// `E_π[f(u)]` for a discrete policy, summed exactly over the actions.
fn discrete_expectation<P: Policy>(
    pi: &P,
    x: &[f64],
    n_actions: usize,
    len: usize,
    mut f: impl FnMut(&[f64], &mut [f64]),
) -> Vec<f64> {
    let mut acc = vec![0.0; len];
    let mut buf = vec![0.0; len];
    for a in 0..n_actions {
        let u = [a as f64];
        let w = pi.log_prob(x, &u).exp();
        f(&u, &mut buf);
        for (s, b) in acc.iter_mut().zip(&buf) {
            *s += w * b;
        }
    }
    acc
}

/// Asserts `Σ_a π(a|x) ψ(x, a) = 0` (Eq. 8) and `Σ_a π(a|x) = 1`.
#[track_caller]
pub(crate) fn check_discrete_mean_zero<P: Policy>(pi: &P, x: &[f64], n_actions: usize, tol: f64) {
    let total: f64 = (0..n_actions).map(|a| pi.log_prob(x, &[a as f64]).exp()).sum();
    assert_close(total, 1.0, tol, "sum of probabilities");
    let p = pi.num_params();
    let mut scale: f64 = 0.0;
    let mean = discrete_expectation(pi, x, n_actions, p, |u, psi| {
        pi.score(x, u, psi);
        scale = psi.iter().fold(scale, |m, v| m.max(v.abs()));
    });
    for (k, m) in mean.iter().enumerate() {
        assert!(m.abs() <= tol * (1.0 + scale), "E[psi][{k}] = {m:e}");
    }
}

/// Asserts `F(θ, x) = Σ_a π ψψᵀ` (to `tol_exact`) and `F = −Σ_a π ∇² log π` (Hessian by finite
/// differences of the score, to `tol_fd`).
#[track_caller]
pub(crate) fn check_discrete_fisher<P: Policy + Clone>(
    pi: &P,
    x: &[f64],
    n_actions: usize,
    tol_exact: f64,
    tol_fd: f64,
) {
    let p = pi.num_params();
    let mut f = vec![0.0; p * p];
    pi.all_action_fisher(x, &mut f);
    let scale = f.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut psi = vec![0.0; p];
    let outer = discrete_expectation(pi, x, n_actions, p * p, |u, out| {
        pi.score(x, u, &mut psi);
        for k in 0..p {
            for l in 0..p {
                out[k * p + l] = psi[k] * psi[l];
            }
        }
    });
    let hess = discrete_expectation(pi, x, n_actions, p * p, |u, out| {
        out.copy_from_slice(&fd_hessian(pi, x, u));
    });
    for i in 0..p * p {
        assert!(
            (outer[i] - f[i]).abs() <= tol_exact * (1.0 + scale),
            "E[psi psi^T][{i}] = {} vs F = {}",
            outer[i],
            f[i]
        );
        assert!(
            (-hess[i] - f[i]).abs() <= tol_fd * (1.0 + scale),
            "-E[hessian][{i}] = {} vs F = {}",
            -hess[i],
            f[i]
        );
    }
}

/// Asserts that sampled action frequencies match `probs` within 5 binomial standard errors.
#[track_caller]
pub(crate) fn check_discrete_sampling<P: Policy>(pi: &P, x: &[f64], probs: &[f64], seed: u64) {
    let n = 4000;
    let mut rng = rand_pcg::Pcg64::new(seed as u128, 0xa02b_db38_1b2c_e5d1);
    let mut counts = vec![0usize; probs.len()];
    let mut u = [0.0];
    for _ in 0..n {
        pi.sample(x, &mut rng, &mut u);
        assert!(u[0] >= 0.0 && u[0].fract() == 0.0 && (u[0] as usize) < probs.len());
        counts[u[0] as usize] += 1;
    }
    for (a, (&c, &p)) in counts.iter().zip(probs).enumerate() {
        let freq = c as f64 / n as f64;
        let se = (p * (1.0 - p) / n as f64).sqrt();
        // Plus 3 counts: for p ≪ 1/n the normal approximation fails (a probability of 1e-5
        // drawn twice in 4000 samples is not a bug), and proptest draws fresh seeds per run.
        assert!(
            (freq - p).abs() <= 5.0 * se + 3.0 / n as f64,
            "action {a}: frequency {freq} vs probability {p} (se {se})"
        );
    }
}

/// Running mean and standard error of a vector-valued Monte Carlo sample (Welford).
pub(crate) struct MeanSe {
    n: usize,
    mean: Vec<f64>,
    m2: Vec<f64>,
}

impl MeanSe {
    pub(crate) fn new(len: usize) -> Self {
        Self { n: 0, mean: vec![0.0; len], m2: vec![0.0; len] }
    }

    pub(crate) fn push(&mut self, v: &[f64]) {
        self.n += 1;
        let n = self.n as f64;
        for ((m, m2), &x) in self.mean.iter_mut().zip(&mut self.m2).zip(v) {
            let d = x - *m;
            *m += d / n;
            *m2 += d * (x - *m);
        }
    }

    /// Asserts `|mean_i − target_i| ≤ k · se_i + abs_tol` for every entry.
    #[track_caller]
    pub(crate) fn assert_matches(&self, target: &[f64], k: f64, abs_tol: f64, what: &str) {
        let n = self.n as f64;
        for i in 0..target.len() {
            let se = (self.m2[i] / (n - 1.0) / n).sqrt();
            assert!(
                (self.mean[i] - target[i]).abs() <= k * se + abs_tol,
                "{what}[{i}]: Monte Carlo mean {} vs {} ({} standard errors of {se:e})",
                self.mean[i],
                target[i],
                (self.mean[i] - target[i]).abs() / se
            );
        }
    }
}
