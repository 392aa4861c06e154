//! The batch natural-gradient learner: its state, the push interface (one call per vector
//! step, one per iteration) and the update.

use super::baseline::{LinearBaseline, explained_variance};
use super::baseline_slot::{BaselineFit, BaselineSlot};
use super::forward::BatchForward;
use super::gae::{StepEnd, gae};
use super::gauss_newton::GaussNewton;
use super::mlp_baseline::MlpBaseline;
use super::params::{BatchNgParams, NgSolver};
use super::solve::{CgScratch, FisherBatch, FisherKind, cholesky_solve, conjugate_gradient, dot};
use super::value_baseline::Baseline;
use crate::error::{AlgoError, check_discount};
use crate::learner::{Progress, UpdateReport};
use nac_policy::batch::{BatchGaussian, FeatureMap, MAX_LOG_STD, Workspace, median_bandwidth};
use rand::Rng;

/// The diagnostics of one iteration of [`BatchNaturalGradient`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BatchNgUpdate {
    /// Iterations made, this one included.
    pub iteration: usize,
    /// Environment transitions over the learner's life, this batch included.
    pub steps: usize,
    /// Transitions in this batch.
    pub batch_steps: usize,
    /// Episodes that ended (terminated or truncated by the environment) in this batch.
    pub episodes: usize,
    /// Their mean undiscounted return (NaN when none ended).
    pub mean_return: f64,
    /// The mean reward per transition of the batch.
    pub mean_reward: f64,
    /// The batch's mean KL divergence `KL(π_old ‖ π_new)` of the step taken (exact per
    /// state, averaged over the batch's states).
    pub kl: f64,
    /// The KL the quadratic model predicted, `½ΔᵀF̂Δ`.
    pub predicted_kl: f64,
    /// The policy's entropy after the step (nats).
    pub entropy: f64,
    /// `‖Δθ‖` of the step taken.
    pub step_norm: f64,
    /// `‖w‖` of the natural gradient.
    pub w_norm: f64,
    /// Conjugate-gradient iterations (0 for a direct solve).
    pub cg_iterations: usize,
    /// The solve's relative residual `‖ĝ − (F̂ + λI)w‖/‖ĝ‖`.
    pub residual: f64,
    /// The `λ` of that solve, in absolute terms: `ridge · tr(F̂)/d + damping`, or the larger
    /// one a direct solve raised it to when the factorization failed.
    pub damping: f64,
    /// How much of the variance of the batch's value targets (the λ-returns) the baseline
    /// explained before it was refitted on them, `1 − Var(y − V)/Var(y)`: an out-of-sample
    /// measure of the critic (1: perfect, 0: no better than a constant, negative: worse;
    /// NaN when the targets do not vary).
    pub baseline_explained_variance: f64,
    /// Whether the baseline was refitted on this batch. `Some(false)`: the fit failed (the
    /// linear baseline found no ridge up to `1e6` that gave a finite solution; the MLP
    /// critic's fit produced a non-finite weight) and the baseline kept its previous state,
    /// which the next batch's advantages use. `None`: the fit runs concurrently
    /// ([`BatchNaturalGradient::set_concurrent_baseline`]) and
    /// [`BatchNaturalGradient::baseline_fit`] reports it once it has been joined.
    pub baseline_fitted: Option<bool>,
    /// Backtracking shrinks applied (0 without backtracking or when the full step passed).
    pub backtracks: usize,
    /// Whether a step was taken (backtracking may refuse every try).
    pub stepped: bool,
}

impl UpdateReport for BatchNgUpdate {
    fn step_norm(&self) -> Option<f64> {
        Some(self.step_norm)
    }
}

/// The batch natural-gradient learner (module docs): GAE(γ, λ) advantages over a linear
/// value baseline, the natural gradient as the compatible regression of the advantages on
/// the scores, a KL-bounded step.
///
/// Two ways to drive it: as a [`Learner`](crate::Learner) on the library's executor over
/// `num_envs` copies of a Rust [`Environment`](nac_env::Environment), or through the push
/// interface — [`begin_batch`](Self::begin_batch), then per vector step
/// [`act`](Self::act) and [`observe`](Self::observe), then [`update`](Self::update) — for
/// environments stepped elsewhere (Python's Gymnasium vector environments).
#[derive(Debug, Clone)]
pub struct BatchNaturalGradient {
    pub(super) params: BatchNgParams,
    pub(super) gamma: f64,
    pub(super) policy: BatchGaussian,
    pub(super) baseline: BaselineSlot,
    concurrent_baseline: bool,
    pub(super) progress: Progress,
    n: usize,
    m: usize,
    f: usize,
    d: usize,
    e: usize,

    // the batch, env i's k-th transition at row i·T + k until compacted
    obs: Vec<f64>,
    phi: Vec<f64>,
    act: Vec<f64>,
    rew: Vec<f64>,
    time: Vec<f64>,
    ends: Vec<StepEnd>,
    next_obs: Vec<f64>,
    count: Vec<usize>,
    ep_time: Vec<usize>,
    ep_ret: Vec<f64>,
    pending: Vec<bool>,
    segments: Vec<(usize, usize)>,
    episodes: usize,
    return_sum: f64,
    // update scratch
    values: Vec<f64>,
    boot: Vec<f64>,
    bootstrap: Bootstrap,
    adv: Vec<f64>,
    psi: Vec<f64>,
    psi_rows: usize,
    grad: Vec<f64>,
    w: Vec<f64>,
    fv: Vec<f64>,
    tmp: Vec<f64>,
    rowtmp: Vec<f64>,
    theta: Vec<f64>,
    mu_old: Vec<f64>,
    mu_new: Vec<f64>,
    logp_old: Vec<f64>,
    ws: Workspace,
    cg: CgScratch,
    gauss_newton: GaussNewton,
    candidate_pass: BatchForward,
    fisher_obs: Vec<f64>,
    // the last update's solve, wall seconds (timing only: no diagnostic depends on it)
    solve_seconds: f64,
    pub(super) rollout: super::scratch::RolloutScratch,
}

/// The truncated rows of a batch, whose last states' values bootstrap their returns: gathered
/// so that the baseline values them in one pass.
#[derive(Debug, Clone, Default)]
struct Bootstrap {
    rows: Vec<usize>,
    obs: Vec<f64>,
    time: Vec<f64>,
    values: Vec<f64>,
}

/// Whether the update takes the Gauss–Newton route ([`GaussNewton`]): the analytic Fisher of
/// a policy whose features are learned (the MLP). Only there are the Fisher's products
/// matrix products over the batch, Ψ left unformed, and `fisher_subsample` meaningful.
fn uses_gauss_newton(fisher: FisherKind, policy: &BatchGaussian) -> bool {
    fisher == FisherKind::Analytic && policy.feature_map().has_params()
}

impl BatchNaturalGradient {
    /// A learner for `policy` with discount `gamma` (`params.gamma` overrides it).
    ///
    /// Errors: [`AlgoError::InvalidHyperparameter`] for invalid `params`, `γ ∉ [0, 1)`, or a
    /// `fisher_subsample > 1` with another Fisher than the MLP's analytic one (the only one
    /// whose products it cuts).
    pub fn new(params: BatchNgParams, policy: BatchGaussian, gamma: f64) -> Result<Self, AlgoError> {
        params.validate()?;
        if params.fisher_subsample > 1 && !uses_gauss_newton(params.fisher, &policy) {
            return Err(AlgoError::InvalidHyperparameter {
                name: "fisher_subsample",
                reason: format!(
                    "{} applies to the MLP policy's analytic Fisher only (this learner: {:?} Fisher, {} policy)",
                    params.fisher_subsample,
                    params.fisher,
                    if policy.feature_map().has_params() { "an MLP" } else { "a fixed-feature" }
                ),
            });
        }
        let gamma = params.gamma.unwrap_or(gamma);
        check_discount("gamma", gamma)?;
        let (n, m) = (policy.obs_dim(), policy.action_dim());
        let (f, d) = (policy.feature_dim(), policy.num_params());
        let e = params.num_envs;
        let t = params.steps_per_env();
        let cap = e * t;
        let ws = policy.workspace();
        let baseline = match params.baseline_mlp {
            None => Baseline::Linear(LinearBaseline::with_fourier(
                n,
                params.horizon,
                params.baseline_ridge,
                params.baseline_features,
                params.baseline_seed,
            )),
            Some(p) => Baseline::Mlp(Box::new(
                MlpBaseline::new(n, params.horizon, p, params.baseline_seed)
                    .map_err(|reason| AlgoError::InvalidHyperparameter { name: "baseline_mlp", reason })?,
            )),
        };
        Ok(Self {
            baseline: BaselineSlot::new(baseline),
            concurrent_baseline: false,
            params,
            gamma,
            policy,
            progress: Progress::default(),
            n,
            m,
            f,
            d,
            e,

            obs: vec![0.0; cap * n],
            phi: vec![0.0; cap * f],
            act: vec![0.0; cap * m],
            rew: vec![0.0; cap],
            time: vec![0.0; cap],
            ends: vec![StepEnd::Continues; cap],
            next_obs: vec![0.0; cap * n],
            count: vec![0; e],
            ep_time: vec![0; e],
            ep_ret: vec![0.0; e],
            pending: vec![false; e],
            segments: Vec::with_capacity(e),
            episodes: 0,
            return_sum: 0.0,
            values: vec![0.0; cap],
            boot: vec![0.0; cap],
            bootstrap: Bootstrap::default(),
            adv: vec![0.0; cap],
            psi: Vec::new(),
            psi_rows: 0,
            grad: vec![0.0; d],
            w: vec![0.0; d],
            fv: vec![0.0; d],
            tmp: vec![0.0; cap],
            rowtmp: vec![0.0; cap],
            theta: vec![0.0; d],
            mu_old: vec![0.0; cap * m],
            mu_new: vec![0.0; cap * m],
            logp_old: vec![0.0; cap],
            ws,
            cg: CgScratch::default(),
            gauss_newton: GaussNewton::new(),
            candidate_pass: BatchForward::new(),
            fisher_obs: Vec::new(),
            solve_seconds: 0.0,
            rollout: super::scratch::RolloutScratch::new(e, n, m),
        })
    }

    /// The hyperparameters.
    pub fn params(&self) -> &BatchNgParams {
        &self.params
    }

    /// The discount `γ` in use.
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// The policy being learned.
    pub fn policy(&self) -> &BatchGaussian {
        &self.policy
    }

    /// A copy of the value baseline (after a concurrent fit in flight has finished).
    pub fn baseline(&self) -> Baseline {
        self.baseline.copy()
    }

    /// Whether the baseline's fit runs on a thread of its own, beside the collection of the
    /// next batch (`false` unless set). The fit on batch `k` is first needed by update
    /// `k + 1`, for the values of batch `k + 1`; every read of the baseline before then
    /// waits for it. The run's bits are the same either way: only the time the caller waits
    /// changes (the fit's time is hidden behind the environment's when a second core is
    /// free).
    pub fn set_concurrent_baseline(&mut self, on: bool) {
        self.concurrent_baseline = on;
    }

    /// Whether the baseline's fit runs concurrently ([`set_concurrent_baseline`](Self::set_concurrent_baseline)).
    pub fn concurrent_baseline(&self) -> bool {
        self.concurrent_baseline
    }

    /// How the latest fit of the baseline went: with `wait`, after a concurrent fit in flight
    /// has finished; without, the latest fit already joined (a concurrent fit is joined by
    /// the next update, or by any read of the baseline). `None` before the first fit.
    pub fn baseline_fit(&self, wait: bool) -> Option<BaselineFit> {
        if wait { self.baseline.wait() } else { self.baseline.last_joined() }
    }

    /// The wall time, in seconds, of the last [`update`](Self::update)'s solve for the
    /// natural gradient `w` (the conjugate gradient with its Fisher products, or the direct
    /// factorization), 0 before the first update: a measurement for a run's time budget, kept
    /// out of [`BatchNgUpdate`], whose fields are the same in every run of a seed.
    pub fn last_solve_seconds(&self) -> f64 {
        self.solve_seconds
    }

    /// Steps and iterations over the learner's life.
    pub fn progress(&self) -> Progress {
        self.progress
    }

    /// `T`, the vector steps of one iteration.
    pub fn steps_per_env(&self) -> usize {
        self.params.steps_per_env()
    }

    /// Starts a batch: every copy starts a new episode (the caller resets the environments).
    pub fn begin_batch(&mut self) {
        self.count.iter_mut().for_each(|c| *c = 0);
        self.ep_time.iter_mut().for_each(|c| *c = 0);
        self.ep_ret.iter_mut().for_each(|c| *c = 0.0);
        self.pending.iter_mut().for_each(|c| *c = false);
        self.episodes = 0;
        self.return_sum = 0.0;
    }

    fn collected(&self) -> usize {
        self.count.iter().sum()
    }

    fn non_finite(&self, what: &'static str, env: usize, index: usize) -> AlgoError {
        AlgoError::NonFiniteInput {
            what,
            iteration: self.progress.updates,
            step: self.progress.steps + self.collected(),
            env,
            index,
        }
    }

    /// Samples the actions of one vector step: `obs` holds one observation per copy
    /// (row-major `num_envs × n`), `actions` receives one unclipped action per copy
    /// (`num_envs × m`, to be clipped to the action bounds only when sent).
    ///
    /// Errors: [`AlgoError::DimensionMismatch`] for wrong lengths,
    /// [`AlgoError::NonFiniteInput`] for a NaN or infinite observation (with the iteration,
    /// the step and the copy), [`AlgoError::InvalidHyperparameter`] (`batch_steps`) when a
    /// copy's share of the batch is full.
    pub fn act<R: Rng + ?Sized>(
        &mut self,
        obs: &[f64],
        rng: &mut R,
        actions: &mut [f64],
    ) -> Result<(), AlgoError> {
        let (n, m, f, t) = (self.n, self.m, self.f, self.steps_per_env());
        crate::error::check_dim("observations (num_envs × obs_dim)", self.e * n, obs.len())?;
        crate::error::check_dim("actions (num_envs × action_dim)", self.e * m, actions.len())?;
        if let Some(k) = obs.iter().position(|v| !v.is_finite()) {
            return Err(self.non_finite("observation", k / n, k % n));
        }
        for i in 0..self.e {
            if self.count[i] >= t {
                return Err(AlgoError::InvalidHyperparameter {
                    name: "batch_steps",
                    reason: format!("copy {i} already holds its {t} transitions of this batch: call update"),
                });
            }
            let row = i * t + self.count[i];
            let o = &obs[i * n..(i + 1) * n];
            self.obs[row * n..(row + 1) * n].copy_from_slice(o);
            let phi = &mut self.phi[row * f..(row + 1) * f];
            self.policy.features_in(o, &mut self.ws, phi);
            let a = &mut self.act[row * m..(row + 1) * m];
            self.policy.sample_from_features(phi, rng, a);
            actions[i * m..(i + 1) * m].copy_from_slice(a);
            self.pending[i] = true;
        }
        Ok(())
    }

    /// Completes the transitions of the last [`act`](Self::act): per copy the reward, the
    /// end flags and the next observation (the true one — Gymnasium's `final_obs` where an
    /// episode ended — used to bootstrap a truncation and the batch's cut). `valid[i] =
    /// false` drops copy `i`'s transition (the reset step of Gymnasium's NEXT_STEP autoreset,
    /// which is not experience) and starts its new episode.
    ///
    /// Errors: [`AlgoError::DimensionMismatch`] for wrong lengths,
    /// [`AlgoError::NonFiniteInput`] for a NaN or infinite reward or next observation.
    pub fn observe(
        &mut self,
        rewards: &[f64],
        terminated: &[bool],
        truncated: &[bool],
        next_obs: &[f64],
        valid: Option<&[bool]>,
    ) -> Result<(), AlgoError> {
        let (n, t, e) = (self.n, self.steps_per_env(), self.e);
        crate::error::check_dim("rewards (num_envs)", e, rewards.len())?;
        crate::error::check_dim("terminated (num_envs)", e, terminated.len())?;
        crate::error::check_dim("truncated (num_envs)", e, truncated.len())?;
        crate::error::check_dim("next observations (num_envs × obs_dim)", e * n, next_obs.len())?;
        if let Some(v) = valid {
            crate::error::check_dim("valid (num_envs)", e, v.len())?;
        }
        for i in 0..e {
            let ok = valid.is_none_or(|v| v[i]);
            if !(self.pending[i] && ok) {
                continue;
            }
            if !rewards[i].is_finite() {
                return Err(self.non_finite("reward", i, 0));
            }
            if let Some(k) = next_obs[i * n..(i + 1) * n].iter().position(|v| !v.is_finite()) {
                return Err(self.non_finite("observation", i, k));
            }
        }
        for i in 0..e {
            if !self.pending[i] {
                continue;
            }
            self.pending[i] = false;
            if !valid.is_none_or(|v| v[i]) {
                self.ep_time[i] = 0;
                self.ep_ret[i] = 0.0;
                continue;
            }
            let row = i * t + self.count[i];
            self.rew[row] = rewards[i];
            self.time[row] = self.ep_time[i] as f64;
            self.next_obs[row * n..(row + 1) * n].copy_from_slice(&next_obs[i * n..(i + 1) * n]);
            self.ep_ret[i] += rewards[i];
            self.ends[row] = if terminated[i] {
                StepEnd::Terminated
            } else if truncated[i] {
                StepEnd::Truncated
            } else {
                StepEnd::Continues
            };
            if terminated[i] || truncated[i] {
                self.episodes += 1;
                self.return_sum += self.ep_ret[i];
                self.ep_ret[i] = 0.0;
                self.ep_time[i] = 0;
            } else {
                self.ep_time[i] += 1;
            }
            self.count[i] += 1;
        }
        Ok(())
    }

    /// Moves every copy's transitions to the front, in copy order, and cuts each copy's last
    /// unfinished episode as a truncation (its bootstrap is the last next observation).
    fn compact(&mut self) -> usize {
        let (n, m, f, t) = (self.n, self.m, self.f, self.steps_per_env());
        self.segments.clear();
        let mut off = 0;
        for i in 0..self.e {
            let (src, c) = (i * t, self.count[i]);
            if c == 0 {
                continue;
            }
            if src != off {
                self.obs.copy_within(src * n..(src + c) * n, off * n);
                self.next_obs.copy_within(src * n..(src + c) * n, off * n);
                self.phi.copy_within(src * f..(src + c) * f, off * f);
                self.act.copy_within(src * m..(src + c) * m, off * m);
                self.rew.copy_within(src..src + c, off);
                self.time.copy_within(src..src + c, off);
                self.ends.copy_within(src..src + c, off);
            }
            if self.ends[off + c - 1] == StepEnd::Continues {
                self.ends[off + c - 1] = StepEnd::Truncated;
            }
            self.segments.push((off, c));
            off += c;
        }
        off
    }

    /// The first batch of a fresh policy (no statistics, `W = 0`, so the batch's actions did
    /// not depend on the normalization) sets the normalizer and the Fourier bandwidth before
    /// the scores are formed.
    fn initialize_from_first_batch(&mut self, rows: usize) -> bool {
        let fresh =
            self.policy.normalizer().count() == 0.0 && self.policy.weights().iter().all(|w| *w == 0.0);
        if !fresh {
            return false;
        }
        let n = self.n;
        self.policy.normalizer_mut().merge_batch(&self.obs[..rows * n]);
        if matches!(self.policy.feature_map(), FeatureMap::Fourier(_)) {
            let z = self.policy.normalizer().clone();
            let mut zs = vec![0.0; rows * n];
            for (o, d) in self.obs[..rows * n].chunks_exact(n).zip(zs.chunks_exact_mut(n)) {
                z.normalize(o, d);
            }
            if let Some(nu) = median_bandwidth(&zs, n, 400)
                && let FeatureMap::Fourier(ff) = self.policy.feature_map_mut()
            {
                ff.set_bandwidth(nu).expect("a positive finite median");
            }
        }
        let f = self.f;
        for r in 0..rows {
            let (o, phi) = (&self.obs[r * n..(r + 1) * n], &mut self.phi[r * f..(r + 1) * f]);
            self.policy.features(o, phi);
        }
        true
    }

    /// The iteration's update from the collected batch (module docs): advantages, scores,
    /// the natural gradient, the KL-bounded step, then the normalizer's merge and the
    /// baseline's fit (in place, or started on its own thread with
    /// [`set_concurrent_baseline`](Self::set_concurrent_baseline), after waiting for the
    /// previous one). Starts the next batch.
    ///
    /// Errors: [`AlgoError::InvalidHyperparameter`] (`batch_steps`) for an empty batch.
    pub fn update(&mut self) -> Result<BatchNgUpdate, AlgoError> {
        let pending_cut = self.pending.iter().any(|p| *p);
        if pending_cut {
            // act without observe: the last actions have no outcome, drop them
            self.pending.iter_mut().for_each(|p| *p = false);
        }
        let rows = self.compact();
        if rows == 0 {
            return Err(AlgoError::InvalidHyperparameter {
                name: "batch_steps",
                reason: "the batch holds no transition (observe was never called with a valid step)".into(),
            });
        }
        let (n, m, f, d) = (self.n, self.m, self.f, self.d);
        let merged = self.initialize_from_first_batch(rows);

        // values and bootstraps from the baseline fitted on earlier batches
        let z = self.policy.normalizer().clone();
        let baseline = self.baseline.get_mut();
        baseline.values(&z, &self.obs[..rows * n], &self.time[..rows], &mut self.values[..rows]);
        let bootstrap = &mut self.bootstrap;
        bootstrap.rows.clear();
        bootstrap.obs.clear();
        bootstrap.time.clear();
        for r in (0..rows).filter(|&r| self.ends[r] == StepEnd::Truncated) {
            bootstrap.rows.push(r);
            bootstrap.obs.extend_from_slice(&self.next_obs[r * n..(r + 1) * n]);
            bootstrap.time.push(self.time[r] + 1.0);
        }
        bootstrap.values.clear();
        bootstrap.values.resize(bootstrap.rows.len(), 0.0);
        baseline.values(&z, &bootstrap.obs, &bootstrap.time, &mut bootstrap.values);
        for (&r, v) in bootstrap.rows.iter().zip(&bootstrap.values) {
            self.boot[r] = *v;
        }
        for &(s, c) in &self.segments {
            let e = s + c;
            gae(
                &self.rew[s..e],
                &self.values[s..e],
                &self.boot[s..e],
                &self.ends[s..e],
                self.gamma,
                self.params.lambda,
                &mut self.adv[s..e],
            );
        }
        // the baseline's targets (λ-returns) before the advantages are standardized
        for r in 0..rows {
            self.tmp[r] = self.adv[r] + self.values[r];
        }
        let baseline_explained_variance = explained_variance(&self.tmp[..rows], &self.values[..rows]);
        let adv = &mut self.adv[..rows];
        if self.params.normalize_advantages {
            let mean = adv.iter().sum::<f64>() / rows as f64;
            let var = adv.iter().map(|a| (a - mean) * (a - mean)).sum::<f64>() / rows as f64;
            let inv = 1.0 / (var.sqrt() + 1e-8);
            adv.iter_mut().for_each(|a| *a = (*a - mean) * inv);
        }

        // the scores' moments ĝ = ΨᵀÂ/N and tr(ΨᵀΨ)/N. The MLP with the analytic Fisher takes
        // them from the Gauss–Newton operator's pass over the batch, without forming Ψ (for
        // Hopper's 64-64 network 2 048 × 5 123 entries, 84 MB); every other pairing forms Ψ
        // (rows × d) once, from the stored feature rows (the MLP's through its backward pass).
        let learned = self.policy.feature_map().has_params();
        let gauss_newton = uses_gauss_newton(self.params.fisher, &self.policy);
        let inv_var: Vec<f64> = (0..m).map(|i| 1.0 / (self.policy.sigma(i) * self.policy.sigma(i))).collect();
        let gn_trace = if gauss_newton {
            self.psi_rows = 0;
            self.gauss_newton.prepare(&self.policy, &self.obs[..rows * n])?;
            let trace =
                self.gauss_newton.score_moments(&self.act[..rows * m], &self.adv[..rows], &mut self.grad);
            let k = self.params.fisher_subsample;
            if k > 1 {
                // the Fisher's products on every k-th row (ĝ and the trace above used them all)
                self.fisher_obs.clear();
                for o in self.obs[..rows * n].chunks_exact(n).step_by(k) {
                    self.fisher_obs.extend_from_slice(o);
                }
                self.gauss_newton.prepare(&self.policy, &self.fisher_obs)?;
            }
            Some(trace)
        } else {
            self.psi_rows = rows;
            if self.psi.len() < rows * d {
                self.psi.resize(rows * d, 0.0); // once: the batch's size is fixed
            }
            for r in 0..rows {
                let (phi, a) = (&self.phi[r * f..(r + 1) * f], &self.act[r * m..(r + 1) * m]);
                let psi = &mut self.psi[r * d..(r + 1) * d];
                if learned {
                    self.policy.score(&self.obs[r * n..(r + 1) * n], a, &mut self.ws, psi);
                } else {
                    self.policy.score_from_features(phi, a, psi);
                }
            }
            self.grad.iter_mut().for_each(|g| *g = 0.0);
            for r in 0..rows {
                super::solve::axpy(self.adv[r] / rows as f64, &self.psi[r * d..(r + 1) * d], &mut self.grad);
            }
            None
        };

        // the natural gradient w = (F̂ + λI)⁻¹ ĝ; the analytic Fisher of a policy whose
        // features have parameters is the Gauss–Newton product (gauss_newton.rs), its trace
        // for the ridge estimated by the empirical one's (tr ΨᵀΨ/N, the same expectation)
        let fb = FisherBatch {
            kind: self.params.fisher,
            rows,
            psi: &self.psi[..self.psi_rows * d],
            phi: &self.phi[..rows * f],
            f,
            inv_var: &inv_var,
        };
        let gn = &mut self.gauss_newton;
        let mut apply = |v: &[f64], tmp: &mut [f64], out: &mut [f64]| {
            if gauss_newton { gn.apply(v, out) } else { fb.apply(v, tmp, out) }
        };
        let trace = gn_trace.unwrap_or_else(|| fb.trace());
        let mut ridge = self.params.ridge * trace / d as f64 + self.params.damping;
        let direct = match self.params.solver {
            NgSolver::Direct => true,
            NgSolver::ConjugateGradient { .. } => false,
            NgSolver::Auto { max_direct, .. } => d <= max_direct,
        };
        let mut cg_iterations = 0;
        let solve_start = std::time::Instant::now();
        if direct {
            // F once; each try with a larger ridge factors a fresh copy of it
            let mut f_batch = vec![0.0; d * d];
            if gauss_newton {
                // one product per unit vector (a small network: d ≤ max_direct)
                let (mut e, mut col) = (vec![0.0; d], vec![0.0; d]);
                for k in 0..d {
                    e[k] = 1.0;
                    apply(&e, &mut self.rowtmp[..rows], &mut col);
                    e[k] = 0.0;
                    for (r, c) in col.iter().enumerate() {
                        f_batch[r * d + k] = *c;
                    }
                }
            } else {
                fb.matrix(&mut f_batch);
            }
            let mut fmat = vec![0.0; d * d];
            let mut lam = ridge;
            loop {
                fmat.copy_from_slice(&f_batch);
                self.w.copy_from_slice(&self.grad);
                if cholesky_solve(&mut fmat, d, lam, &mut self.w) {
                    break;
                }
                lam = if lam > 0.0 { lam * 10.0 } else { 1e-12 * trace.max(1.0) };
            }
            ridge = lam;
        } else {
            let iters = match self.params.solver {
                NgSolver::ConjugateGradient { iterations } => iterations,
                NgSolver::Auto { cg_iterations, .. } => cg_iterations,
                NgSolver::Direct => unreachable!("direct handled above"),
            };
            self.w.copy_from_slice(&self.grad);
            let rep = conjugate_gradient(
                &mut apply,
                rows,
                ridge,
                &self.grad,
                &mut self.w,
                iters,
                1e-10,
                &mut self.cg,
            );
            cg_iterations = rep.iterations;
        }
        self.solve_seconds = solve_start.elapsed().as_secs_f64();
        // the residual, and wᵀF̂w (without the ridge) for the step
        apply(&self.w, &mut self.rowtmp[..rows], &mut self.fv);
        let w_f_w = dot(&self.w, &self.fv);
        let gnorm = dot(&self.grad, &self.grad).sqrt();
        let residual = if gnorm > 0.0 {
            let mut s = 0.0;
            for k in 0..d {
                let r = self.grad[k] - self.fv[k] - ridge * self.w[k];
                s += r * r;
            }
            s.sqrt() / gnorm
        } else {
            0.0
        };
        let w_w = dot(&self.w, &self.w);
        let step_form = if self.params.damped_step { w_f_w + ridge * w_w } else { w_f_w };
        let alpha = self.params.step.alpha(step_form);
        let predicted_kl = 0.5 * alpha * alpha * w_f_w;

        // the step, with optional backtracking on the sampled KL and the surrogate
        let theta0 = self.policy.params().to_vec();
        let kl_bound = match self.params.step {
            crate::StepRule::KlBounded { epsilon } => Some(epsilon),
            crate::StepRule::Fixed { .. } => None,
        };
        // the old policy's means and log-probabilities, from the rows (of θ₀ for every map)
        for r in 0..rows {
            let (phi, mu) = (&self.phi[r * f..(r + 1) * f], &mut self.mu_old[r * m..(r + 1) * m]);
            self.policy.mean_from_features(phi, mu);
            self.logp_old[r] = self.policy.log_prob_from_features(phi, &self.act[r * m..(r + 1) * m]);
        }
        let old = self.policy.clone();
        let mut beta = 1.0;
        let mut backtracks = 0;
        let mut stepped = false;
        let mut kl = 0.0;
        let tries = self.params.backtracking.map_or(1, |b| b.max_tries);
        for _ in 0..tries {
            self.candidate(&theta0, alpha * beta);
            if self.policy.feature_map().has_params() {
                // the candidate's feature rows, for its KL and surrogate
                self.candidate_pass.run(&self.policy, &self.obs[..rows * self.n])?;
            }
            kl = self.sampled_kl(&old, rows);
            let Some(b) = self.params.backtracking else {
                stepped = true;
                break;
            };
            let kl_ok = kl_bound.is_none_or(|eps| kl <= b.max_kl_ratio * eps);
            if kl_ok && self.surrogate_gain(rows) >= 0.0 {
                stepped = true;
                break;
            }
            beta *= b.shrink;
            backtracks += 1;
        }
        if !stepped {
            self.policy.set_params(&theta0).expect("the old parameters are admissible");
            kl = 0.0;
        }
        let step_norm =
            self.policy.params().iter().zip(&theta0).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();

        // the normalizer takes this batch, the baseline is fitted on it (after the advantages)
        if !merged {
            self.policy.merge_preserving(&self.obs[..rows * n]);
        }
        self.progress.steps += rows;
        self.progress.updates += 1;
        let baseline_fitted = self
            .baseline
            .fit(
                self.policy.normalizer(),
                &self.obs[..rows * n],
                &self.time[..rows],
                &self.tmp[..rows],
                self.progress.updates,
                self.concurrent_baseline,
            )
            .map(|fit| fit.fitted);
        let mean_reward = self.rew[..rows].iter().sum::<f64>() / rows as f64;
        let update = BatchNgUpdate {
            iteration: self.progress.updates,
            steps: self.progress.steps,
            batch_steps: rows,
            episodes: self.episodes,
            mean_return: if self.episodes > 0 { self.return_sum / self.episodes as f64 } else { f64::NAN },
            mean_reward,
            kl,
            predicted_kl: if stepped { predicted_kl * beta * beta } else { 0.0 },
            entropy: self.policy.entropy(),
            step_norm,
            w_norm: w_w.sqrt(),
            cg_iterations,
            residual,
            damping: ridge,
            baseline_explained_variance,
            baseline_fitted,
            backtracks,
            stepped,
        };
        self.begin_batch();
        Ok(update)
    }

    /// Sets the policy to `θ₀ + α w`, with each `log σ` kept in `[min_log_std, MAX_LOG_STD]`.
    fn candidate(&mut self, theta0: &[f64], alpha: f64) {
        for k in 0..self.d {
            self.theta[k] = theta0[k] + alpha * self.w[k];
        }
        for l in &mut self.theta[self.policy.log_std_range()] {
            *l = l.clamp(self.params.min_log_std, MAX_LOG_STD);
        }
        if self.policy.set_params(&self.theta).is_err() {
            self.policy.set_params(theta0).expect("the old parameters are admissible");
        }
    }

    /// The batch's mean `KL(π_old ‖ π)` over its states, exact per state for Gaussians
    /// (the candidate's means from the stored feature rows, or, when the features moved with
    /// θ, from the candidate's pass over the batch, `candidate_pass`).
    fn sampled_kl(&mut self, old: &BatchGaussian, rows: usize) -> f64 {
        let (m, f) = (self.m, self.f);
        if self.policy.feature_map().has_params() {
            self.candidate_pass.means(&self.policy, &mut self.mu_new[..rows * m]);
        } else {
            for r in 0..rows {
                let mu = &mut self.mu_new[r * m..(r + 1) * m];
                self.policy.mean_from_features(&self.phi[r * f..(r + 1) * f], mu);
            }
        }
        let mut total = 0.0;
        for r in 0..rows {
            let mu = &self.mu_new[r * m..(r + 1) * m];
            for i in 0..m {
                let (s0, s1) = (old.sigma(i), self.policy.sigma(i));
                let dm = self.mu_old[r * m + i] - mu[i];
                total += (s1 / s0).ln() + (s0 * s0 + dm * dm) / (2.0 * s1 * s1) - 0.5;
            }
        }
        total / rows as f64
    }

    /// `mean((π/π_old − 1) Â)`: the importance-weighted surrogate's gain over the old policy
    /// (the candidate's feature rows as in [`sampled_kl`](Self::sampled_kl)).
    fn surrogate_gain(&mut self, rows: usize) -> f64 {
        let (m, f) = (self.m, self.f);
        let rows_phi = if self.policy.feature_map().has_params() {
            self.candidate_pass.features()
        } else {
            &self.phi[..rows * f]
        };
        let mut s = 0.0;
        for r in 0..rows {
            let (phi, a) = (&rows_phi[r * f..(r + 1) * f], &self.act[r * m..(r + 1) * m]);
            let logp = self.policy.log_prob_from_features(phi, a);
            let ratio = (logp - self.logp_old[r]).exp();
            s += (ratio - 1.0) * self.adv[r];
        }
        s / rows as f64
    }

    /// The batch's scores `Ψ` (`rows × d`), feature rows `Φ` (`rows × F`) and advantages
    /// of the last update (for tests and diagnostics). `Ψ` is empty where the update did not
    /// form it: the MLP with the analytic Fisher takes `ĝ` from a backward pass over the
    /// batch ([`GaussNewton::score_moments`]).
    pub fn last_batch(&self) -> (usize, &[f64], &[f64], &[f64]) {
        let rows: usize = self.segments.iter().map(|s| s.1).sum();
        (rows, &self.psi[..self.psi_rows.min(rows) * self.d], &self.phi[..rows * self.f], &self.adv[..rows])
    }

    /// The batch's raw observations (`rows × n`) and actions as drawn (`rows × m`) of the last
    /// update (for tests and diagnostics).
    pub fn last_transitions(&self) -> (&[f64], &[f64]) {
        let rows: usize = self.segments.iter().map(|s| s.1).sum();
        (&self.obs[..rows * self.n], &self.act[..rows * self.m])
    }

    /// The natural gradient `w` of the last update.
    pub fn last_natural_gradient(&self) -> &[f64] {
        &self.w
    }
}
