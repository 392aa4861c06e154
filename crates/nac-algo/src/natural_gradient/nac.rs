//! The Natural Actor-Critic learner (Table 1): LSTD-Q(λ) critic, natural-gradient actor.
//!
//! Each environment step samples `u ~ π(·|x)`, observes `(r, x')`, feeds
//! `φ̂ = [φ(x); ψ(x,u)]` and `φ̃ = [φ(x'); 0]` to the [`LstdQ`] critic, solves for
//! `[v; w]`, and asks the [`ConvergenceMonitor`] whether `w` has settled. If so the actor
//! steps `θ ← θ + αw` (projected into the policy's admissible set), with `α` from the
//! [`StepRule`], and the critic forgets by `β`. The critic hands out `w` by name
//! ([`LstdQ::natural_gradient`]); nothing here slices its solution.
//!
//! [`Nac`] is a [`Learner`]: one [`Learner::next_update`] runs environment steps until the
//! actor moves; an [`Executor`](crate::Executor) owns the loop.
//!
//! ```
//! use nac_algo::prelude::*;
//! use nac_env::prelude::*;
//! use nac_policy::prelude::*;
//!
//! let m = |v: f64| Matrix::from_diag(&[v]);
//! let env = Lqr::new(LqrParams { a: m(1.0), b: m(1.0), q: m(1.0), r: m(0.1), gamma: 0.9,
//!     w: None, mu0: None, s0: Some(m(1.0)) }).unwrap();
//! let policy = LinearGaussian::new(1, 1, &[-0.3], &[0.5], SigmaParam::Log).unwrap();
//! let basis = QuadraticBasis::new(1, 1.0).unwrap();
//! let params = NacParams { step: StepRule::Fixed { alpha: 0.1 }, ..NacParams::default() };
//! let mut nac = Nac::new(params, &env, policy, basis).unwrap();
//! let summary = nac_algo::run(&mut nac, &env, &mut Pcg64::new(1, 1), Budget::steps(5_000));
//! assert!(summary.updates > 0);
//! ```

use crate::convergence::{ConvergenceMonitor, ConvergenceTest, angle_between};
use crate::error::{AlgoError, check_dim, check_discrete_fit, check_positive, check_unit_interval};
use crate::learner::{Iteration, Learner, Progress, UpdateReport, check_env_dims};
use crate::lstd_q::{CriticSolver, LstdQ, LstdQConfig, Next};
use crate::step_rule::StepRule;
use nac_env::Environment;
use nac_linalg::{LinalgError, add_outer, quadratic_form};
use nac_policy::{Basis, Policy, QuadraticBasis};
use rand::Rng;

/// Hyperparameters of the Natural Actor-Critic, checked against the environment by
/// [`Nac::new`]. The discount is the environment's ([`Environment::discount`]), never
/// asked for here.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NacParams {
    /// How the natural gradient `w` becomes a step `θ ← θ + αw` (Eq. 7; Table 1, step 4).
    pub step: StepRule,
    /// Forgetting `β ∈ [0, 1]` of the critic's statistics after each actor update.
    pub beta: f64,
    /// Trace parameter `λ ∈ [0, 1]` of LSTD-Q(λ) (the trace decays by `γλ`).
    pub lambda: f64,
    /// The critic's linear solver.
    pub solver: CriticSolver,
    /// When the actor steps.
    pub convergence: ConvergenceTest,
    /// Recursive critic only: recompute `A⁻¹` from the accumulated `A` every this many
    /// samples since the last actor update (0 = never). A rebuild is an allocation-free
    /// O(d³) LU inversion; it removes the rounding that Sherman–Morrison accumulates when `A`
    /// is ill-conditioned (on the cart-pole, cond(A) ≈ 10¹¹). A rebuild that finds `A`
    /// singular (too few samples yet) is skipped.
    pub rebuild_every: usize,
    /// A state whose Euclidean norm exceeds this ends the run as diverged.
    pub max_state_norm: f64,
    /// Opt-in limit on the critic's condition number ([`LstdQ::set_max_condition`];
    /// `+∞` = off). A solve above it counts as a failed solve and the learner keeps
    /// collecting samples, as for a singular system.
    pub max_condition: f64,
    /// Let the critic also fit the policy's advantage residual features
    /// ([`Policy::advantage_residuals`], [`LstdQ::with_residuals`]): for a linear-Gaussian
    /// policy with several inputs, the cross terms `ε_iε_j` of the advantage, which the
    /// compatible features cannot span and which otherwise enter `w` as noise. The estimate
    /// of `w` has the same population value either way; policies without such features
    /// (one input, the tabular and Gibbs policies) are unaffected.
    pub advantage_residuals: bool,
}

impl Default for NacParams {
    /// Valid for any environment: the KL-bounded step with `ε = 0.01`
    /// ([`StepRule::default`]), `β = 0`, `λ = 0`, recursive critic with `δ = 1e-12` rebuilt
    /// every 100 samples, NC-2008's one-step 1° test armed after 200 samples, divergence at
    /// `‖x‖ > 10⁶`, no conditioning limit.
    fn default() -> Self {
        Self {
            step: StepRule::default(),
            beta: 0.0,
            lambda: 0.0,
            solver: CriticSolver::Recursive { delta: 1e-12 },
            convergence: ConvergenceTest::nc2008(200),
            rebuild_every: 100,
            max_state_norm: 1e6,
            max_condition: f64::INFINITY,
            advantage_residuals: true,
        }
    }
}

impl NacParams {
    /// The paper's fixed step `α` with every other default.
    pub fn fixed(alpha: f64) -> Self {
        Self { step: StepRule::Fixed { alpha }, ..Self::default() }
    }

    /// Checks the step rule, `β`, `λ` and `max_state_norm` ([`Nac::new`] also checks the
    /// solver, the convergence test and `max_condition`, through the critic and the monitor).
    ///
    /// Errors: [`AlgoError::InvalidHyperparameter`] naming the field (`alpha`, `epsilon`,
    /// `beta`, `lambda`, `max_state_norm`).
    pub fn validate(&self) -> Result<(), AlgoError> {
        self.step.validate()?;
        check_unit_interval("beta", self.beta)?;
        check_unit_interval("lambda", self.lambda)?;
        check_positive("max_state_norm", self.max_state_norm)?;
        Ok(())
    }
}

/// What the learner reports at each actor update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NacUpdate {
    /// Actor updates so far, this one included.
    pub update: usize,
    /// Environment steps so far.
    pub step: usize,
    /// Environment steps since the previous actor update.
    pub steps_since_update: usize,
    /// `‖w‖` of the natural gradient the step followed.
    pub w_norm: f64,
    /// The step size `α` used (the fixed one, or the KL-bounded rule's).
    pub alpha: f64,
    /// The estimate of `wᵀFw` (mean squared compatible advantage `(ψᵀw)²` over the samples
    /// since the previous update); NaN when the step rule does not need it.
    pub w_fisher_w: f64,
    /// Angle (radians) between this update's `w` and the previous update's (NaN at the
    /// first update).
    pub angle_to_previous: f64,
    /// Cosine between the last two per-step critic estimates (the convergence test's view).
    pub last_cosine: f64,
    /// The critic's condition estimate before forgetting.
    pub critic_condition: f64,
    /// The critic's estimate of `J` (unnormalized): `φ̄₀ᵀv`, with `φ̄₀` the mean value
    /// features of the start states seen so far. It averages over the episodes actually
    /// started, so with few resets (a long trajectory that never leaves the admissible
    /// region) it is the value of those few start states, not of the start distribution;
    /// and the value block `v` is far less well determined than `w` when `γ` is near 1
    /// (the constant feature enters the TD equation with weight `1 − γ`).
    pub estimated_j: f64,
    /// `true` when the step had to be projected into the policy's admissible set (e.g. a
    /// bounded σ reached its bound).
    pub projected: bool,
    /// Critic solves that failed since the previous update (e.g. a singular `A`).
    pub failed_solves: usize,
}

impl UpdateReport for NacUpdate {
    /// `α‖w‖`.
    fn step_norm(&self) -> Option<f64> {
        Some(self.alpha * self.w_norm)
    }
    fn estimated_j(&self) -> Option<f64> {
        Some(self.estimated_j)
    }
    fn projected(&self) -> bool {
        self.projected
    }
}

/// What one call to [`Nac::step`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepEvent {
    /// A sample was absorbed; the actor did not move.
    Sample,
    /// The actor stepped.
    Update(NacUpdate),
}

/// The Natural Actor-Critic with an LSTD-Q(λ) critic (Table 1).
#[derive(Debug, Clone)]
pub struct Nac<P, B> {
    policy: P,
    basis: B,
    params: NacParams,
    critic: LstdQ,
    monitor: ConvergenceMonitor,
    x: Vec<f64>,
    x_next: Vec<f64>,
    u: Vec<f64>,
    /// The critic's features of the current step, `φ̂ = [φ(x); ψ(x, u); χ(x, u)]` (`χ`, the
    /// advantage residual features, empty when the critic has none), in one buffer that the
    /// basis and the policy write their parts into.
    features: Vec<f64>,
    /// The other feature buffer: its first `nv` entries receive `φ(x')`, and the two
    /// buffers trade places when `x'` becomes the current state.
    features_next: Vec<f64>,
    /// `features_next` starts with `φ(x)` for the current `x` (set by the reset and by a
    /// completed step), so the next step reuses it instead of evaluating the basis again.
    phi_next_is_current: bool,
    phi0_mean: Vec<f64>,
    starts: usize,
    theta: Vec<f64>,
    last_w: Vec<f64>,
    has_last_w: bool,
    /// `Σ ψψᵀ` (row-major `dim θ × dim θ`) over the samples since the last update, for the
    /// KL-bounded step; empty for a fixed step.
    fisher_sum: Vec<f64>,
    /// The weight of `fisher_sum` (samples since the last update, discounted by `β` at each
    /// update like the critic's statistics).
    fisher_samples: f64,
    needs_reset: bool,
    steps: usize,
    updates: usize,
    steps_since_update: usize,
    failed_solves: usize,
    solve_from: usize,
}

impl<P: Policy, B: Basis> Nac<P, B> {
    /// Checks the hyperparameters, and that environment, policy and basis fit together, and
    /// allocates every buffer the loop needs. The critic's discount is the environment's.
    ///
    /// Errors: [`AlgoError::InvalidHyperparameter`] naming the field
    /// ([`NacParams::validate`]; `gamma` for an environment whose discount is not in
    /// `[0, 1)`); [`AlgoError::DimensionMismatch`] for dimensions that differ, or, on a
    /// discrete environment, a policy over another number of actions or states
    /// (`Environment::discrete_sizes` vs `Policy::discrete_sizes`).
    pub fn new<E: Environment + ?Sized>(
        params: NacParams,
        env: &E,
        policy: P,
        basis: B,
    ) -> Result<Self, AlgoError> {
        params.validate()?;
        check_dim("policy state dimension", env.state_dim(), policy.state_dim())?;
        check_dim("policy action dimension", env.action_dim(), policy.action_dim())?;
        check_dim("basis input dimension", env.state_dim(), basis.input_dim())?;
        check_discrete_fit(env, &policy)?;
        let (n, m, np, nv) = (env.state_dim(), env.action_dim(), policy.num_params(), basis.dim());
        let critic_config =
            LstdQConfig { gamma: env.discount(), lambda: params.lambda, solver: params.solver };
        let nr = if params.advantage_residuals { policy.num_advantage_residuals() } else { 0 };
        let mut critic = LstdQ::with_residuals(nv, np, nr, critic_config)?;
        critic.set_max_condition(params.max_condition)?;
        let monitor = ConvergenceMonitor::new(params.convergence, np)?;
        let solve_from = match params.convergence {
            ConvergenceTest::OneStep { min_samples, .. } => min_samples.saturating_sub(1),
            ConvergenceTest::Window { min_samples, h, .. } => min_samples.saturating_sub(h + 1),
            ConvergenceTest::Every { n } => n,
        }
        .max(1);
        let theta = policy.params().to_vec();
        let fisher_sum = if params.step.needs_fisher() { vec![0.0; np * np] } else { Vec::new() };
        Ok(Self {
            policy,
            basis,
            params,
            critic,
            monitor,
            x: vec![0.0; n],
            x_next: vec![0.0; n],
            u: vec![0.0; m],
            features: vec![0.0; nv + np + nr],
            features_next: vec![0.0; nv + np + nr],
            phi_next_is_current: false,
            phi0_mean: vec![0.0; nv],
            starts: 0,
            theta,
            last_w: vec![0.0; np],
            has_last_w: false,
            fisher_sum,
            fisher_samples: 0.0,
            needs_reset: true,
            steps: 0,
            updates: 0,
            steps_since_update: 0,
            failed_solves: 0,
            solve_from,
        })
    }

    /// The policy being learned.
    pub fn policy(&self) -> &P {
        &self.policy
    }

    /// The critic's basis.
    pub fn basis(&self) -> &B {
        &self.basis
    }

    /// The critic.
    pub fn critic(&self) -> &LstdQ {
        &self.critic
    }

    /// The hyperparameters.
    pub fn params(&self) -> &NacParams {
        &self.params
    }

    /// Environment steps so far.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Actor updates so far.
    pub fn updates(&self) -> usize {
        self.updates
    }

    /// Critic solves that failed since the last actor update (e.g. a singular `A`). A run
    /// that ends with no update and a positive count never had a usable critic; the
    /// per-update count is [`NacUpdate::failed_solves`].
    pub fn failed_solves(&self) -> usize {
        self.failed_solves
    }

    /// The current state (after the last step; a reset is pending after a truncation).
    pub fn state(&self) -> &[f64] {
        &self.x
    }

    /// One environment step of Table 1, and an actor update if the critic has converged.
    /// Allocation-free with every critic solver, actor updates included, as long as the
    /// environment, policy and basis do not allocate (none of the workspace's do): the
    /// critic's solves, periodic rebuilds and condition estimate work in buffers sized by
    /// [`Nac::new`] (proved by `tests/no_alloc.rs`). Only the error values of a failing step
    /// allocate (e.g. the message of [`AlgoError::Diverged`]).
    ///
    /// Errors: as [`Learner::next_update`]; an environment of other dimensions than at
    /// construction is an [`AlgoError::DimensionMismatch`], one with another discount an
    /// [`AlgoError::InvalidHyperparameter`] named `gamma`.
    // inlined into the executor's loop (`next_update`) even where other callers exist
    #[inline]
    pub fn step<E: Environment + ?Sized, R: Rng + ?Sized>(
        &mut self,
        env: &E,
        rng: &mut R,
    ) -> Result<StepEvent, AlgoError> {
        check_env_dims(env, self.x.len(), self.u.len())?;
        let (nv, nw) = (self.phi0_mean.len(), self.last_w.len());
        if env.discount() != self.critic.config().gamma {
            return Err(AlgoError::InvalidHyperparameter {
                name: "gamma",
                reason: format!(
                    "the environment's discount {} is not the {} the critic was built for",
                    env.discount(),
                    self.critic.config().gamma
                ),
            });
        }
        if self.needs_reset {
            env.reset(rng, &mut self.x);
            if self.x.iter().any(|v| !v.is_finite()) {
                return Err(AlgoError::NonFinite { what: "start state" });
            }
            self.critic.clear_trace();
            self.needs_reset = false;
            self.basis.eval(&self.x, &mut self.features_next[..nv]);
            self.phi_next_is_current = true;
            self.starts += 1;
            let inv = 1.0 / self.starts as f64;
            for (mu, &p) in self.phi0_mean.iter_mut().zip(&self.features_next[..nv]) {
                *mu += (p - *mu) * inv;
            }
        }
        // φ(x) from the previous step (or the reset) by taking its buffer, else evaluated below
        let reused = self.phi_next_is_current;
        if reused {
            std::mem::swap(&mut self.features, &mut self.features_next);
            self.phi_next_is_current = false;
        }
        let (phi_x, rest) = self.features.split_at_mut(nv);
        let (psi, chi) = rest.split_at_mut(nw);
        self.policy.sample(&self.x, rng, &mut self.u);
        self.policy.score(&self.x, &self.u, psi);
        if !chi.is_empty() {
            self.policy.advantage_residuals(&self.x, &self.u, chi);
        }
        let outcome = env.step(&self.x, &self.u, rng, &mut self.x_next);
        if !outcome.reward.is_finite() {
            return Err(AlgoError::NonFinite { what: "reward" });
        }
        let norm = self.x_next.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !norm.is_finite() {
            return Err(AlgoError::NonFinite { what: "next state" });
        }
        if norm > self.params.max_state_norm {
            return Err(AlgoError::Diverged {
                reason: format!(
                    "state norm {norm:e} exceeds max_state_norm {:e}",
                    self.params.max_state_norm
                ),
            });
        }
        if !reused {
            self.basis.eval(&self.x, phi_x);
        }
        let phi_next = &mut self.features_next[..nv];
        let next = if outcome.terminated {
            Next::Terminated
        } else {
            self.basis.eval(&self.x_next, phi_next);
            if outcome.truncated { Next::Truncated(phi_next) } else { Next::Continue(phi_next) }
        };
        self.critic.observe_features(&self.features, outcome.reward, next)?;
        if !self.fisher_sum.is_empty() {
            add_outer(&mut self.fisher_sum, &self.features[nv..nv + nw]);
            self.fisher_samples += 1.0;
        }
        std::mem::swap(&mut self.x, &mut self.x_next);
        self.phi_next_is_current = !outcome.terminated;
        self.needs_reset = outcome.terminated || outcome.truncated;
        self.steps += 1;
        self.steps_since_update += 1;

        if self.params.rebuild_every > 0 && self.critic.samples().is_multiple_of(self.params.rebuild_every) {
            match self.critic.rebuild() {
                Ok(_)
                | Err(AlgoError::Critic(LinalgError::Singular { .. } | LinalgError::IllConditioned { .. })) =>
                    {}
                Err(AlgoError::Critic(LinalgError::NonFinite { .. })) => {
                    return Err(AlgoError::NonFinite {
                        what: "critic matrix A (states or features overflowed)",
                    });
                }
                Err(e) => return Err(e),
            }
        }
        if self.critic.samples() < self.solve_from {
            return Ok(StepEvent::Sample);
        }
        match self.critic.solve() {
            Ok(()) => {}
            // not yet identifiable (e.g. fewer samples than unknowns): keep collecting
            Err(AlgoError::Critic(LinalgError::Singular { .. } | LinalgError::IllConditioned { .. })) => {
                self.failed_solves += 1;
                return Ok(StepEvent::Sample);
            }
            Err(e) => return Err(e),
        }
        if !self.monitor.observe(self.critic.natural_gradient(), self.critic.samples()) {
            return Ok(StepEvent::Sample);
        }
        self.actor_update().map(StepEvent::Update)
    }

    /// `wᵀ(Σψψᵀ/n)w` over the samples since the last update.
    fn w_fisher_w(&self, w: &[f64]) -> f64 {
        quadratic_form(&self.fisher_sum, w) / self.fisher_samples.max(1.0)
    }

    /// Table 1, step 4: `θ ← θ + αw`, projection, forgetting.
    fn actor_update(&mut self) -> Result<NacUpdate, AlgoError> {
        // before `w` borrows the critic: the estimate needs the critic's scratch
        let critic_condition = self.critic.condition_estimate();
        let w = self.critic.natural_gradient();
        let w_norm = w.iter().map(|v| v * v).sum::<f64>().sqrt();
        let w_fisher_w = if self.fisher_sum.is_empty() { f64::NAN } else { self.w_fisher_w(w) };
        let alpha = self.params.step.alpha(w_fisher_w);
        let angle_to_previous =
            if self.has_last_w { angle_between(w, &self.last_w).unwrap_or(f64::NAN) } else { f64::NAN };
        let estimated_j: f64 =
            self.critic.value_weights().iter().zip(&self.phi0_mean).map(|(a, b)| a * b).sum();
        self.theta.copy_from_slice(self.policy.params());
        for (t, &wi) in self.theta.iter_mut().zip(w) {
            *t += alpha * wi;
        }
        if self.theta.iter().any(|v| !v.is_finite()) {
            return Err(AlgoError::NonFinite { what: "policy parameters after the actor step" });
        }
        let projected = self.policy.project_params(&mut self.theta);
        self.policy.set_params(&self.theta)?;
        self.last_w.copy_from_slice(w);
        self.has_last_w = true;
        self.critic.forget(self.params.beta)?;
        // read before the reset, which forgets the directions the cosine compares
        let last_cosine = self.monitor.last_cosine();
        self.monitor.reset();
        if !self.fisher_sum.is_empty() {
            // the Fisher estimate forgets with the critic's statistics
            let beta = self.params.beta;
            self.fisher_sum.iter_mut().for_each(|f| *f *= beta);
            self.fisher_samples *= beta;
        }
        self.updates += 1;
        let diag = NacUpdate {
            update: self.updates,
            step: self.steps,
            steps_since_update: self.steps_since_update,
            w_norm,
            alpha,
            w_fisher_w,
            angle_to_previous,
            last_cosine,
            critic_condition,
            estimated_j,
            projected,
            failed_solves: self.failed_solves,
        };
        self.steps_since_update = 0;
        self.failed_solves = 0;
        Ok(diag)
    }
}

/// The quadratic value basis a NAC critic gets by default on `env`: monomials of `x/scale`
/// with `scale` the environment's typical state size ([`Environment::state_scale`]: the
/// RMS of a start state, 0.1 on the cart-pole, 1 on an LQR started at `N(0, I)`), or 1 when
/// the environment does not know it. Features of order one keep LSTD-Q's matrix well
/// conditioned: on the cart-pole, scale 1 leaves the critic at condition 10⁹–10¹⁰, scale 0.1
/// at about 10⁴ (`docs/guide.md`, section 3).
pub fn default_quadratic_basis<E: Environment + ?Sized>(env: &E) -> QuadraticBasis {
    let scale = env.state_scale().filter(|s| s.is_finite() && *s > 0.0).unwrap_or(1.0);
    QuadraticBasis::new(env.state_dim().max(1), scale)
        .or_else(|_| QuadraticBasis::new(env.state_dim().max(1), 1.0))
        .expect("a positive finite scale and a dimension of at least 1 make a valid basis")
}

impl<E: Environment + ?Sized, P: Policy, B: Basis> Learner<E> for Nac<P, B> {
    type Policy = P;
    type Update = NacUpdate;

    /// Environment steps ([`Nac::step`]) until the actor moves, or `max_steps` of them.
    fn next_update<R: Rng + ?Sized>(
        &mut self,
        env: &E,
        rng: &mut R,
        max_steps: usize,
    ) -> Result<Iteration<NacUpdate>, AlgoError> {
        for _ in 0..max_steps {
            if let StepEvent::Update(u) = self.step(env, rng)? {
                return Ok(Iteration::updated(u));
            }
        }
        Ok(Iteration { update: None, conclusion: None })
    }

    fn progress(&self) -> Progress {
        Progress { steps: self.steps, updates: self.updates }
    }

    fn policy(&self) -> &P {
        &self.policy
    }

    fn final_radius(&self, env: &E) -> Option<f64> {
        crate::learner::radius_of(env, &self.policy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learner::{Budget, Executor, Termination};
    use nac_env::{CartPoleLinear, Lqr, LqrParams};
    use nac_linalg::Matrix;
    use nac_policy::{LinearGaussian, QuadraticBasis, SigmaParam};
    use rand_pcg::Pcg64;

    fn scalar_lqr(gamma: f64) -> Lqr {
        let m = |v: f64| Matrix::from_diag(&[v]);
        let mut p = LqrParams::new(m(1.0), m(1.0), m(1.0), m(0.1), gamma);
        p.s0 = Some(m(1.0));
        Lqr::new(p).unwrap()
    }

    fn two_state_lqr(m_inputs: usize, noise: f64) -> Lqr {
        let a = Matrix::from_rows(&[vec![1.0, 0.1], vec![0.0, 0.9]]).unwrap();
        let b = if m_inputs == 1 {
            Matrix::from_rows(&[vec![0.0], vec![0.5]]).unwrap()
        } else {
            Matrix::from_rows(&[vec![0.3, 0.1], vec![0.2, 0.5]]).unwrap()
        };
        let r = if m_inputs == 1 {
            Matrix::from_diag(&[0.1])
        } else {
            Matrix::from_rows(&[vec![0.2, 0.05], vec![0.05, 0.1]]).unwrap()
        };
        let mut p = LqrParams::new(a, b, Matrix::identity(2), r, 0.9);
        p.s0 = Some(Matrix::identity(2));
        if noise > 0.0 {
            p.w = Some(Matrix::identity(2).scaled(noise * noise));
        }
        Lqr::new(p).unwrap()
    }

    /// Runs the critic only (the actor never steps) and returns (critic w, oracle w).
    fn critic_estimate(
        lqr: Lqr,
        k: &[f64],
        sigma: &[f64],
        samples: usize,
        solver: CriticSolver,
    ) -> (Vec<f64>, Vec<f64>) {
        critic_estimate_seeded(lqr, k, sigma, samples, solver, 7, true)
    }

    /// [`critic_estimate`] with the sampling stream `Pcg64::new(seed, 11)`.
    fn critic_estimate_seeded(
        lqr: Lqr,
        k: &[f64],
        sigma: &[f64],
        samples: usize,
        solver: CriticSolver,
        seed: u128,
        advantage_residuals: bool,
    ) -> (Vec<f64>, Vec<f64>) {
        let (n, m) = (lqr.n(), lqr.m());
        let policy = LinearGaussian::new(n, m, k, sigma, SigmaParam::Direct).unwrap();
        let oracle = lqr
            .evaluate(&Matrix::from_row_major(m, n, k.to_vec()).unwrap(), sigma)
            .unwrap()
            .natural_gradient()
            .unwrap();
        let params = NacParams {
            solver,
            convergence: ConvergenceTest::Every { n: usize::MAX },
            advantage_residuals,
            ..NacParams::fixed(0.1)
        };
        let mut nac = Nac::new(params, &lqr, policy, QuadraticBasis::new(n, 1.0).unwrap()).unwrap();
        let mut rng = Pcg64::new(seed, 11);
        for _ in 0..samples {
            assert_eq!(nac.step(&lqr, &mut rng).unwrap(), StepEvent::Sample);
        }
        let mut critic = nac.critic().clone();
        critic.solve().unwrap();
        (critic.natural_gradient().to_vec(), oracle)
    }

    fn rel_err(a: &[f64], b: &[f64]) -> f64 {
        let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt();
        d / b.iter().map(|v| v * v).sum::<f64>().sqrt()
    }

    #[test]
    fn critic_recovers_the_exact_natural_gradient_without_noise() {
        // deterministic transitions, single input: LSTD-Q's w is the natural gradient to rounding
        for (lqr, k, sigma) in
            [(scalar_lqr(0.9), vec![-0.4], vec![0.5]), (two_state_lqr(1, 0.0), vec![-0.5, -0.8], vec![0.3])]
        {
            let (w, truth) = critic_estimate(lqr, &k, &sigma, 300, CriticSolver::Exact { ridge: 0.0 });
            assert!(rel_err(&w, &truth) < 1e-8, "w {w:?} vs oracle {truth:?}");
        }
    }

    /// Per-component check that LSTD-Q's `w` is centred on the oracle's natural gradient:
    /// over independent sampling streams, `|mean wᵢ − w*ᵢ| ≤ 4·SEᵢ` with `SEᵢ = sdᵢ/√K` the
    /// standard error of the mean over the K streams (LSTD's O(1/n) bias is far below SE at
    /// these n). Returns the RMS relative error over the streams.
    fn assert_centred_on_the_oracle(what: &str, runs: &[(Vec<f64>, Vec<f64>)]) -> f64 {
        let truth = &runs[0].1;
        let k = runs.len() as f64;
        for i in 0..truth.len() {
            let mean = runs.iter().map(|(w, _)| w[i]).sum::<f64>() / k;
            let sd = (runs.iter().map(|(w, _)| (w[i] - mean).powi(2)).sum::<f64>() / (k - 1.0)).sqrt();
            let se = sd / k.sqrt();
            assert!(
                (mean - truth[i]).abs() <= 4.0 * se,
                "{what}: component {i}: mean {mean} vs oracle {} (SE {se})",
                truth[i]
            );
        }
        (runs.iter().map(|(w, t)| rel_err(w, t).powi(2)).sum::<f64>() / k).sqrt()
    }

    #[test]
    fn critic_with_noise_and_multiple_inputs_is_consistent() {
        // process noise: LSTD-Q is consistent, not exact. Over 12 independent streams the
        // estimates are centred on the oracle within 4 standard errors, and the RMS error
        // falls with the sample size at the Monte Carlo rate (1/√n: 4× per 16× samples,
        // measured 4.1; asserted > 2, half the rate).
        // (the plain compatible critic: no advantage residual features)
        let runs = |lqr: fn() -> Lqr, k: &[f64], sigma: &[f64], n: usize| -> Vec<(Vec<f64>, Vec<f64>)> {
            (0..12u128)
                .map(|seed| {
                    critic_estimate_seeded(
                        lqr(),
                        k,
                        sigma,
                        n,
                        CriticSolver::Exact { ridge: 0.0 },
                        seed,
                        false,
                    )
                })
                .collect()
        };
        let noisy = || two_state_lqr(1, 0.02);
        let few =
            assert_centred_on_the_oracle("noise, 1 000 samples", &runs(noisy, &[-0.5, -0.8], &[0.3], 1_000));
        let many = assert_centred_on_the_oracle(
            "noise, 16 000 samples",
            &runs(noisy, &[-0.5, -0.8], &[0.3], 16_000),
        );
        eprintln!("noisy critic RMS relative error: {few:.4} at 1 000 samples, {many:.4} at 16 000");
        assert!(few / many > 2.0, "noisy critic: RMS error {few} -> {many} does not shrink like 1/√n");
        // two inputs with coupled H_uu, no noise: the advantage's cross term
        // 2·H_uu[0][1]·(u₀ − K₀x)(u₁ − K₁x) is not in the span of the compatible features, but
        // it has mean zero and is uncorrelated with them under π (odd Gaussian moments), so
        // it acts as noise: no longer exact sample by sample as with one input, but
        // consistent, centred on the oracle, and shrinking like 1/√n (measured RMS 0.045 at
        // 5 000 samples, 0.021 at 20 000, 0.005 at 320 000).
        let coupled = || two_state_lqr(2, 0.0);
        let (k2, s2) = ([-0.5, -0.3, -0.2, -0.6], [0.3, 0.4]);
        let few = assert_centred_on_the_oracle("two inputs, 5 000 samples", &runs(coupled, &k2, &s2, 5_000));
        let many =
            assert_centred_on_the_oracle("two inputs, 20 000 samples", &runs(coupled, &k2, &s2, 20_000));
        eprintln!("multi-input critic RMS relative error: {few:.4} at 5 000 samples, {many:.4} at 20 000");
        // far from rounding (the single-input case is exact to 1e-8) and shrinking: 2× per 4×
        // samples expected, asserted > 1.4
        assert!(few > 1e-3, "two inputs: an error of {few} means the cross term vanished");
        assert!(few / many > 1.4, "two inputs: RMS error {few} -> {many} does not shrink like 1/√n");
        // with the policy's advantage residual features ε₀ε₁/(σ₀σ₁) the cross term is in the
        // critic's span: exact again, sample by sample, from a few hundred samples
        for seed in 0..3u128 {
            let (w, truth) = critic_estimate_seeded(
                coupled(),
                &k2,
                &s2,
                500,
                CriticSolver::Exact { ridge: 0.0 },
                seed,
                true,
            );
            assert!(
                rel_err(&w, &truth) < 1e-8,
                "coupled inputs with residual features: w {w:?} vs {truth:?}"
            );
        }
        // with decoupled inputs (diagonal H_uu) the compatible features are exact again
        let mut p = LqrParams::new(
            Matrix::from_diag(&[1.0, 0.9]),
            Matrix::from_diag(&[0.5, 0.3]),
            Matrix::identity(2),
            Matrix::from_diag(&[0.1, 0.2]),
            0.9,
        );
        p.s0 = Some(Matrix::identity(2));
        // (the plain compatible critic, as the claim is about the compatible features alone)
        let (w, truth) = critic_estimate_seeded(
            Lqr::new(p).unwrap(),
            &[-0.5, 0.0, 0.0, -0.6],
            &[0.3, 0.4],
            500,
            CriticSolver::Exact { ridge: 0.0 },
            7,
            false,
        );
        assert!(rel_err(&w, &truth) < 1e-8, "decoupled multi-input: w {w:?} vs {truth:?}");
    }

    #[test]
    fn nac_learns_the_optimal_gain_on_a_scalar_lqr() {
        let lqr = scalar_lqr(0.9);
        let k_star = lqr.optimal().unwrap().k.get(0, 0);
        let policy = LinearGaussian::new(1, 1, &[-0.2], &[0.6], SigmaParam::nc2008()).unwrap();
        let params = NacParams {
            solver: CriticSolver::Recursive { delta: 1e-6 },
            convergence: ConvergenceTest::nc2008(50),
            ..NacParams::fixed(0.5)
        };
        let mut nac = Nac::new(params, &lqr, policy, QuadraticBasis::new(1, 1.0).unwrap()).unwrap();
        // the one-step test fires only when consecutive estimates are within its angle, and
        // each update reports the cosine that fired it
        let cos_eps = (std::f64::consts::PI / 180.0).cos() - 1e-12;
        let summary = Executor::new(Budget { max_steps: 200_000, max_updates: 300, min_step_norm: 0.0 })
            .observe_every(1, |_: &Nac<LinearGaussian, QuadraticBasis>, d: &NacUpdate| {
                assert!(d.last_cosine >= cos_eps, "update {}: cosine {}", d.update, d.last_cosine);
                true
            })
            .run(&mut nac, &lqr, &mut Pcg64::new(3, 5));
        assert_eq!(summary.reason, Termination::UpdateBudget, "{summary:?}");
        let k = nac.policy().gain()[0];
        assert!((k - k_star).abs() <= 0.01 * k_star.abs(), "k = {k}, k* = {k_star}");
    }

    #[test]
    fn nac_reaches_one_percent_of_j_star_on_the_cartpole() {
        let cp = CartPoleLinear::peters2003();
        let opt = cp.lqr().optimal().unwrap();
        let k0: Vec<f64> = opt.k.as_slice().iter().zip([1.3, 0.8, 1.2, 0.7]).map(|(k, f)| k * f).collect();
        let sp = SigmaParam::nc2008();
        let policy = LinearGaussian::new(4, 1, &k0, &[0.7], sp).unwrap();
        let params = NacParams {
            beta: 0.0,
            // the critic's A reaches condition numbers near 1e11 here, so the recursive
            // mode's regularization must be tiny (δ = 1e-6 biases w enough to stall NAC)
            solver: CriticSolver::Recursive { delta: 1e-12 },
            convergence: ConvergenceTest::nc2008(200),
            ..NacParams::fixed(30.0)
        };
        let basis = QuadraticBasis::new(4, 0.1).unwrap();
        let lqr = cp.lqr().clone();
        let mut nac = Nac::new(params, &cp, policy, basis).unwrap();
        let mut reached = None;
        let summary = Executor::new(Budget::steps(36_000))
            .observe_every(1, |n: &Nac<LinearGaussian, QuadraticBasis>, d: &NacUpdate| {
                let p = n.policy();
                let j = lqr
                    .expected_return(&Matrix::from_row_major(1, 4, p.gain().to_vec()).unwrap(), &[p.sigma(0)])
                    .unwrap();
                if j >= opt.j - 0.01 * opt.j.abs() {
                    reached = Some(d.step);
                    return false;
                }
                true
            })
            .run(&mut nac, &cp, &mut Pcg64::new(42, 1));
        assert!(reached.is_some(), "NAC did not reach 1% of J* = {} within 36 000 steps: {summary:?}", opt.j);
    }

    #[test]
    fn mismatched_parts_and_bad_hyperparameters_are_rejected() {
        let lqr = scalar_lqr(0.9);
        let policy = LinearGaussian::new(1, 1, &[-0.2], &[0.6], SigmaParam::Direct).unwrap();
        let good = NacParams::default();
        let basis2 = QuadraticBasis::new(2, 1.0).unwrap();
        assert!(matches!(
            Nac::new(good, &lqr, policy.clone(), basis2),
            Err(AlgoError::DimensionMismatch { .. })
        ));
        let basis = QuadraticBasis::new(1, 1.0).unwrap();
        // the defaults fit any environment's discount: the critic's γ is the environment's
        for gamma in [0.0, 0.5, 0.9, 0.99] {
            let nac = Nac::new(good, &scalar_lqr(gamma), policy.clone(), basis.clone()).unwrap();
            assert_eq!(nac.critic().config().gamma, gamma);
        }
        for (bad, name) in [
            (NacParams::fixed(0.0), "alpha"),
            (NacParams::fixed(f64::NAN), "alpha"),
            (NacParams { step: StepRule::KlBounded { epsilon: 0.0 }, ..good }, "epsilon"),
            (NacParams { beta: 1.5, ..good }, "beta"),
            (NacParams { lambda: -0.1, ..good }, "lambda"),
            (NacParams { max_state_norm: 0.0, ..good }, "max_state_norm"),
            (NacParams { max_condition: 0.5, ..good }, "max_condition"),
            (NacParams { solver: CriticSolver::Recursive { delta: -1.0 }, ..good }, "delta"),
        ] {
            match Nac::new(bad, &lqr, policy.clone(), basis.clone()) {
                Err(AlgoError::InvalidHyperparameter { name: n, .. }) => assert_eq!(n, name, "{bad:?}"),
                other => panic!("{bad:?}: {other:?}"),
            }
        }
    }

    #[test]
    fn an_environment_with_another_discount_is_refused() {
        // built for γ = 0.9; stepping a γ = 0.5 system would silently learn the wrong
        // objective (K* differs: −0.908 against −0.844)
        let policy = LinearGaussian::new(1, 1, &[-0.2], &[0.6], SigmaParam::Direct).unwrap();
        let basis = QuadraticBasis::new(1, 1.0).unwrap();
        let mut nac = Nac::new(NacParams::default(), &scalar_lqr(0.9), policy, basis).unwrap();
        let other = scalar_lqr(0.5);
        match nac.step(&other, &mut Pcg64::new(1, 1)) {
            Err(AlgoError::InvalidHyperparameter { name: "gamma", .. }) => {}
            e => panic!("{e:?}"),
        }
        let s = crate::learner::run(&mut nac, &other, &mut Pcg64::new(1, 1), Budget::steps(100));
        assert!(matches!(
            s.reason,
            Termination::Error(AlgoError::InvalidHyperparameter { name: "gamma", .. })
        ));
        assert_eq!(s.steps, 0);
        assert!(nac.step(&scalar_lqr(0.9), &mut Pcg64::new(1, 1)).is_ok());
    }

    #[test]
    fn a_blown_up_state_ends_the_run_as_diverged() {
        // an unstable gain makes the state grow until max_state_norm
        let lqr = scalar_lqr(0.9);
        let policy = LinearGaussian::new(1, 1, &[1.0], &[0.1], SigmaParam::Direct).unwrap();
        let params = NacParams {
            max_state_norm: 1e3,
            convergence: ConvergenceTest::Every { n: usize::MAX },
            ..NacParams::default()
        };
        let mut nac = Nac::new(params, &lqr, policy, QuadraticBasis::new(1, 1.0).unwrap()).unwrap();
        let s = crate::learner::run(&mut nac, &lqr, &mut Pcg64::new(1, 1), Budget::steps(10_000));
        assert!(matches!(s.reason, Termination::Diverged(_)), "{s:?}");
        assert!(s.steps < 100);
    }

    #[test]
    fn nac_with_the_min_norm_critic_solves_small_discrete_mdps() {
        // the tabular softmax makes LSTD-Q's A singular (one null direction per state): the
        // explicit minimum-norm solve handles it; NAC's greedy actions must be the optimal
        // ones and its return within 2% of the optimum
        use nac_env::DiscreteMdp;
        use nac_policy::{GibbsTabular, OneHotBasis};
        let mdps = [
            ("two_state", DiscreteMdp::two_state(0.9).unwrap()),
            ("chain5", DiscreteMdp::chain(5, 0.9).unwrap()),
            ("garnet", DiscreteMdp::garnet(6, 3, 3, 0.9, &mut Pcg64::new(4, 4)).unwrap()),
        ];
        for (name, mdp) in mdps {
            let (n, m) = (mdp.n_states(), mdp.n_actions());
            let opt = mdp.optimal().unwrap();
            let params = NacParams {
                solver: CriticSolver::MinNorm { rcond: 1e-10 },
                convergence: ConvergenceTest::Every { n: 1_000 },
                ..NacParams::fixed(0.5)
            };
            // restarts with probability 1 − γ: a single trajectory would never revisit the
            // chain's early states
            let env = nac_env::Restarting::discounted(mdp.clone()).unwrap();
            let mut nac =
                Nac::new(params, &env, GibbsTabular::uniform(n, m).unwrap(), OneHotBasis::new(n).unwrap())
                    .unwrap();
            let s = crate::learner::run(&mut nac, &env, &mut Pcg64::new(8, 2), Budget::steps(100_000));
            assert_eq!(s.reason, Termination::StepBudget, "{name}: {s:?}");
            let theta = nac.policy().params();
            let mut pi = vec![0.0; n * m];
            for st in 0..n {
                let row = &theta[st * m..(st + 1) * m];
                let mx = row.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                let z: f64 = row.iter().map(|t| (t - mx).exp()).sum();
                for a in 0..m {
                    pi[st * m + a] = (row[a] - mx).exp() / z;
                }
            }
            let j = mdp.evaluate(&pi).unwrap().j;
            let greedy: Vec<usize> = (0..n)
                .map(|st| (0..m).max_by(|&a, &b| theta[st * m + a].total_cmp(&theta[st * m + b])).unwrap())
                .collect();
            let gap = (opt.j - j) / opt.j.abs();
            assert_eq!(greedy, opt.actions, "{name}");
            assert!(gap <= 0.02, "{name}: gap {gap}");
        }
    }
}
