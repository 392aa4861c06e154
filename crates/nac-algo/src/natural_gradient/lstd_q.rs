//! The LSTD-Q(λ) critic of the Natural Actor-Critic (Table 1, Eq. 9–11).
//!
//! The critic fits the Bellman equation in advantage form,
//! `ψ(x_t,u_t)ᵀw + φ(x_t)ᵀv = r_t + γφ(x_{t+1})ᵀv` (Eq. 10), by least-squares temporal
//! differences over the basis `φ̂_t = [φ(x_t); ψ(x_t,u_t)]` and `φ̃_t = [φ(x_{t+1}); 0]`
//! (Eq. 11):
//!
//! ```text
//! z ← γλ z + φ̂_t,   A ← A + z (φ̂_t − γ φ̃_t)ᵀ,   b ← b + z r_t,   [v; w] = A⁻¹ b
//! ```
//!
//! The trace decays by `γλ`, as in Boyan's LSTD(λ), not by `λ` as Table 1 prints: only this
//! form keeps the λ = 1 property (the estimate of `w` does not depend on the value basis)
//! for `γ < 1`. The two agree for λ = 0. The solution is ordered **value block first**,
//! `[v; w]`, the same order as `φ̂` (the poster prints `[w; v]`).
//!
//! Transitions end in one of three ways ([`Next`]): a continuing transition bootstraps from
//! `φ(x_{t+1})`; a truncated one (e.g. the cart-pole reset on leaving its admissible region)
//! also bootstraps from the real next state and then clears the trace; a terminated one
//! enters with `φ̃ = 0` and clears the trace.

use crate::error::{AlgoError, check_discount, check_positive, check_unit_interval};
use nac_linalg::lstsq::MinNormWorkspace;
use nac_linalg::{LinalgError, RecursiveInverse, condition_in_place, dot, lu_solve_in_place};

/// How the critic solves its linear system.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum CriticSolver {
    /// Accumulate `A` and `b` and solve `(A + δI)[v; w] = b` by LU at each request
    /// (O(d³), allocation-free). `ridge = δ ≥ 0` is an explicit regularization added to a
    /// scratch copy, never to the stored `A`; with `δ = 0` the system is singular until
    /// `d` independent samples have arrived, which is reported as an error.
    Exact {
        /// Ridge regularization `δ ≥ 0`.
        ridge: f64,
    },
    /// Accumulate `A` and `b` and take the minimum-norm least-squares solution, dropping
    /// singular values below `rcond·σ_max`: the documented choice for problems that are
    /// singular by construction (the tabular softmax, whose scores sum to zero per state).
    /// An O(d³) SVD per solve into buffers sized at construction
    /// ([`MinNormWorkspace`]): allocation-free, but an order of magnitude slower than the
    /// exact critic's LU (divan `lstd_q_min_norm` against `lstd_q_exact`).
    MinNorm {
        /// Relative singular-value cut-off in `(0, 1)`.
        rcond: f64,
    },
    /// Keep `A⁻¹` by Sherman–Morrison from `A₀ = δI` (O(d²) per step, allocation-free).
    /// `δ > 0` is a regularization whose influence decays as samples accumulate (and is
    /// forgotten along with `A` by the actor's `β`).
    Recursive {
        /// Initial regularization `δ > 0`.
        delta: f64,
    },
}

/// Hyperparameters of LSTD-Q(λ).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LstdQConfig {
    /// Discount `γ ∈ [0, 1)`.
    pub gamma: f64,
    /// Trace parameter `λ ∈ [0, 1]`; the trace decays by `γλ`.
    pub lambda: f64,
    /// The linear solver.
    pub solver: CriticSolver,
}

/// How a transition ends.
#[derive(Debug, Clone, Copy)]
pub enum Next<'a> {
    /// The rollout continues from `x_{t+1}`, whose features are given.
    Continue(&'a [f64]),
    /// The rollout was cut at `x_{t+1}` (a real state with a value): bootstrap from its
    /// features, then clear the trace.
    Truncated(&'a [f64]),
    /// The task ended: `φ̃ = 0`, then clear the trace.
    Terminated,
}

/// The accumulated statistics and every buffer a solve or a condition estimate needs, all
/// sized at construction.
#[derive(Debug, Clone)]
enum Store {
    /// `Exact` and `MinNorm`: `A` itself, a `d × d` scratch copy (the LU's factors), the
    /// inverse and the permutation of the condition estimate, and for `MinNorm` the SVD's
    /// workspace.
    Dense {
        a: Vec<f64>,
        scratch: Vec<f64>,
        inv: Vec<f64>,
        perm: Vec<usize>,
        svd: Option<MinNormWorkspace>,
    },
    Recursive(RecursiveInverse),
}

impl Store {
    fn dense(d: usize, svd: Option<MinNormWorkspace>) -> Self {
        Store::Dense {
            a: vec![0.0; d * d],
            scratch: vec![0.0; d * d],
            inv: vec![0.0; d * d],
            perm: vec![0; d],
            svd,
        }
    }
}

/// Which finiteness checks of [`Prepare`] passed.
struct Finite {
    /// `φ(x)`, `ψ` and `χ`.
    features: bool,
    /// `φ(x')` (true without one).
    next: bool,
}

/// LSTD-Q's per-step vectors before the matrix update, from `φ̂ = [φ(x); ψ; χ]`:
/// `z_next = decay·z + φ̂`, `diff = φ̂ − γ·[φ(x'); 0]` (`φ̂` without a next state), element by
/// element; and whether the inputs are finite (checked without a branch per entry, so the
/// loops vectorize). Compiled per instruction set by `pulp`, in its explicit vectors: every
/// element gets the same two roundings in every lane width (no fused multiply-add).
struct Prepare<'a> {
    diff: &'a mut [f64],
    z_next: &'a mut [f64],
    z: &'a [f64],
    features: &'a [f64],
    phi_next: Option<&'a [f64]>,
    gamma: f64,
    decay: f64,
}

impl pulp::WithSimd for Prepare<'_> {
    type Output = Finite;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) -> Finite {
        let Prepare { diff, z_next, z, features, phi_next, gamma, decay } = self;
        let d = features.len();
        // finiteness without a branch per entry: `x·0` is ±0 for finite `x` and NaN
        // otherwise, so the sum of those products is zero exactly when every entry is finite
        let zero = simd.splat_f64s(0.0);
        let (mut fin_f, mut fin_q, mut tail_f, mut tail_q) = (zero, zero, 0.0, 0.0);
        let (f_h, f_t) = S::as_simd_f64s(features);
        let (z_h, z_t) = S::as_simd_f64s(&z[..d]);
        let (zn_h, zn_t) = S::as_mut_simd_f64s(&mut z_next[..d]);
        let (d_h, d_t) = S::as_mut_simd_f64s(&mut diff[..d]);
        // over all of φ̂: the trace, and `diff = φ̂` (the value part is overwritten below
        // when there is a next state)
        let dec = simd.splat_f64s(decay);
        for (((zn, dv), &fv), &zv) in zn_h.iter_mut().zip(d_h).zip(f_h).zip(z_h) {
            *zn = simd.add_f64s(simd.mul_f64s(dec, zv), fv);
            *dv = fv;
            fin_f = simd.add_f64s(fin_f, simd.mul_f64s(fv, zero));
        }
        for (((zn, dv), &fv), &zv) in zn_t.iter_mut().zip(d_t).zip(f_t).zip(z_t) {
            *zn = decay * zv + fv;
            *dv = fv;
            tail_f += fv * 0.0;
        }
        if let Some(q) = phi_next {
            let nv = q.len();
            let (f_h, f_t) = S::as_simd_f64s(&features[..nv]);
            let (q_h, q_t) = S::as_simd_f64s(q);
            let (d_h, d_t) = S::as_mut_simd_f64s(&mut diff[..nv]);
            let g = simd.splat_f64s(gamma);
            for ((dv, &fv), &qv) in d_h.iter_mut().zip(f_h).zip(q_h) {
                *dv = simd.sub_f64s(fv, simd.mul_f64s(g, qv));
                fin_q = simd.add_f64s(fin_q, simd.mul_f64s(qv, zero));
            }
            for ((dv, &fv), &qv) in d_t.iter_mut().zip(f_t).zip(q_t) {
                *dv = fv - gamma * qv;
                tail_q += qv * 0.0;
            }
        }
        let finite = |v: S::f64s, tail: f64| simd.reduce_sum_f64s(v) + tail == 0.0;
        Finite { features: finite(fin_f, tail_f), next: finite(fin_q, tail_q) }
    }
}

/// The arithmetic of [`LstdQ::observe_features`] after its argument checks, as one
/// dispatched operation: [`Prepare`], the matrix update (`A += z dᵀ`, or the recursive
/// inverse's Sherman–Morrison step inlined through `rank_one_update_with`), the trace swap
/// and `b += z·r`. Leaves the statistics unchanged on every error.
struct ObserveOp<'a> {
    critic: &'a mut LstdQ,
    features: &'a [f64],
    phi_next: Option<&'a [f64]>,
    reward: f64,
}

impl pulp::WithSimd for ObserveOp<'_> {
    type Output = Result<(), AlgoError>;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) -> Result<(), AlgoError> {
        let ObserveOp { critic: c, features, phi_next, reward } = self;
        let finite = Prepare {
            diff: &mut c.diff,
            z_next: &mut c.z_next,
            z: &c.z,
            features,
            phi_next,
            gamma: c.config.gamma,
            decay: c.config.gamma * c.config.lambda,
        }
        .with_simd(simd);
        if !finite.features {
            return Err(AlgoError::NonFinite { what: "critic features" });
        }
        if !finite.next {
            return Err(AlgoError::NonFinite { what: "next value features" });
        }
        match &mut c.store {
            // `A += z dᵀ` by rows, skipping zero `zᵢ` (same bits on every path)
            Store::Dense { a, .. } => nac_linalg::simd::add_outer_product(a, &c.z_next, &c.diff),
            // a failed update leaves the inverse, the trace and `b` unchanged
            Store::Recursive(inv) => inv.rank_one_update_with(simd, &c.z_next, &c.diff)?,
        }
        std::mem::swap(&mut c.z, &mut c.z_next);
        AddScaled { y: &mut c.b, x: &c.z, a: reward }.with_simd(simd);
        Ok(())
    }
}

/// `y += a·x`, element by element, compiled per instruction set by `pulp`.
struct AddScaled<'a> {
    y: &'a mut [f64],
    x: &'a [f64],
    a: f64,
}

impl pulp::WithSimd for AddScaled<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        let n = self.y.len();
        let (y_h, y_t) = S::as_mut_simd_f64s(self.y);
        let (x_h, x_t) = S::as_simd_f64s(&self.x[..n]);
        let a = simd.splat_f64s(self.a);
        for (y, &x) in y_h.iter_mut().zip(x_h) {
            *y = simd.add_f64s(*y, simd.mul_f64s(x, a));
        }
        for (y, &x) in y_t.iter_mut().zip(x_t) {
            *y += x * self.a;
        }
    }
}

/// The LSTD-Q(λ) critic: estimates the value weights `v` and the natural gradient `w`.
#[derive(Debug, Clone)]
pub struct LstdQ {
    nv: usize,
    nw: usize,
    /// Advantage residual features after `ψ` ([`LstdQ::with_residuals`]).
    nr: usize,
    config: LstdQConfig,
    store: Store,
    z: Vec<f64>,
    /// The next trace, built here first so that a failed recursive update leaves `z` as it was.
    z_next: Vec<f64>,
    b: Vec<f64>,
    /// `φ̂` assembled by [`LstdQ::observe_with_residuals`] from its three parts.
    features: Vec<f64>,
    diff: Vec<f64>,
    /// The instruction set the per-step loops run on (`nac_linalg::simd::default_path`).
    arch: pulp::Arch,
    solution: Vec<f64>,
    samples: usize,
    solved: bool,
    max_condition: f64,
    /// Min-norm mode: the rank the last solve kept (`dim` in the other modes once solved).
    rank: usize,
    /// Min-norm mode: the smallest rank a solve may keep ([`LstdQ::set_min_rank`]).
    min_rank: usize,
}

impl LstdQ {
    /// A critic over `nv` value features and `nw` compatible features (the policy's
    /// parameter count). Fails on invalid hyperparameters or zero dimensions.
    pub fn new(nv: usize, nw: usize, config: LstdQConfig) -> Result<Self, AlgoError> {
        Self::with_residuals(nv, nw, 0, config)
    }

    /// A critic that also fits `nr` advantage residual features `χ(x, u)`
    /// ([`nac_policy::Policy::advantage_residuals`]): `φ̂ = [φ(x); ψ(x,u); χ(x,u)]`,
    /// `φ̃ = [φ(x'); 0; 0]`, solution `[v; w; c]`. The features are uncorrelated with `ψ`
    /// under the policy, so `w` estimates the same natural gradient; what they remove is the
    /// part of the advantage the compatible features cannot span, which otherwise enters `w`
    /// as noise (with `nr = 0` this is [`LstdQ::new`]).
    pub fn with_residuals(nv: usize, nw: usize, nr: usize, config: LstdQConfig) -> Result<Self, AlgoError> {
        check_discount("gamma", config.gamma)?;
        check_unit_interval("lambda", config.lambda)?;
        if nw == 0 {
            return Err(AlgoError::InvalidHyperparameter {
                name: "compatible features",
                reason: "the policy has no parameters".into(),
            });
        }
        let d = nv + nw + nr;
        let store = match config.solver {
            CriticSolver::Exact { ridge } => {
                if !(ridge.is_finite() && ridge >= 0.0) {
                    return Err(AlgoError::InvalidHyperparameter {
                        name: "ridge",
                        reason: format!("must be finite and >= 0, got {ridge:?}"),
                    });
                }
                Store::dense(d, None)
            }
            CriticSolver::MinNorm { rcond } => {
                if !(rcond.is_finite() && rcond > 0.0 && rcond < 1.0) {
                    return Err(AlgoError::InvalidHyperparameter {
                        name: "rcond",
                        reason: format!("must lie in (0, 1), got {rcond:?}"),
                    });
                }
                Store::dense(d, Some(MinNormWorkspace::new(d)?))
            }
            CriticSolver::Recursive { delta } => {
                check_positive("delta", delta)?;
                Store::Recursive(RecursiveInverse::new(d, delta)?)
            }
        };
        Ok(Self {
            nv,
            nw,
            nr,
            config,
            store,
            z: vec![0.0; d],
            z_next: vec![0.0; d],
            b: vec![0.0; d],
            features: vec![0.0; d],
            diff: vec![0.0; d],
            arch: match nac_linalg::simd::default_path() {
                nac_linalg::simd::KernelPath::Portable => pulp::Arch::Scalar,
                nac_linalg::simd::KernelPath::Native => pulp::Arch::new(),
            },
            solution: vec![0.0; d],
            samples: 0,
            solved: false,
            max_condition: f64::INFINITY,
            rank: 0,
            min_rank: 1,
        })
    }

    /// Opt-in limit on the conditioning of the critic's system (default `+∞`: off, so only a
    /// system singular to working precision fails). With a finite `limit`, [`solve`](Self::solve)
    /// fails with [`AlgoError::Critic`]`(LinalgError::IllConditioned { what: "LSTD-Q critic", .. })`
    /// when the mode's own estimate exceeds it, and keeps the previous solution: exact mode
    /// the exact `κ₁` of `A + ridge·I` from an allocation-free inversion, whose inverse then
    /// gives the solution (in place of the LU solve); recursive mode `‖A‖₁‖A⁻¹‖₁` from the kept matrices (O(d²) per solve); min-norm mode
    /// the ratio of the largest to the smallest kept singular value. The learners treat
    /// this like a singular system: keep collecting samples. `limit` must be `≥ 1` or `+∞`.
    pub fn set_max_condition(&mut self, limit: f64) -> Result<(), AlgoError> {
        if limit.is_nan() || limit < 1.0 {
            return Err(AlgoError::InvalidHyperparameter {
                name: "max_condition",
                reason: format!("must be >= 1 or +inf, got {limit:?}"),
            });
        }
        self.max_condition = limit;
        Ok(())
    }

    /// The conditioning limit of [`set_max_condition`](Self::set_max_condition).
    pub fn max_condition(&self) -> f64 {
        self.max_condition
    }

    /// The hyperparameters.
    pub fn config(&self) -> &LstdQConfig {
        &self.config
    }

    /// Dimension `d = dim φ + dim ψ` of the system.
    pub fn dim(&self) -> usize {
        self.nv + self.nw + self.nr
    }

    /// Samples observed since construction or the last full forgetting (`β = 0`) — or,
    /// with `β > 0`, since the last [`LstdQ::forget`].
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// Table 1, step 2: absorbs one transition `(x_t, u_t, r_t, x_{t+1})` given `φ(x_t)`,
    /// `ψ(x_t, u_t)` and how the transition ended. Allocation-free, O(d²).
    ///
    /// Fails on wrong lengths or non-finite inputs, and in recursive mode when the update
    /// would make `A` singular; after a failure the statistics — `A` (or its inverse), `b`,
    /// the trace `z` and the sample count — are left unchanged.
    pub fn observe(
        &mut self,
        phi_x: &[f64],
        psi: &[f64],
        reward: f64,
        next: Next<'_>,
    ) -> Result<(), AlgoError> {
        self.observe_with_residuals(phi_x, psi, &[], reward, next)
    }

    /// [`LstdQ::observe`] for a critic with advantage residual features: `chi` is `χ(x_t, u_t)`
    /// (length `nr` of [`LstdQ::with_residuals`]; empty for a plain critic).
    pub fn observe_with_residuals(
        &mut self,
        phi_x: &[f64],
        psi: &[f64],
        chi: &[f64],
        reward: f64,
        next: Next<'_>,
    ) -> Result<(), AlgoError> {
        let nv = self.nv;
        if chi.len() != self.nr {
            return Err(AlgoError::DimensionMismatch {
                what: "advantage residual features",
                expected: self.nr,
                found: chi.len(),
            });
        }
        if phi_x.len() != nv {
            return Err(AlgoError::DimensionMismatch {
                what: "value features",
                expected: nv,
                found: phi_x.len(),
            });
        }
        if psi.len() != self.nw {
            return Err(AlgoError::DimensionMismatch { what: "score", expected: self.nw, found: psi.len() });
        }
        let mut features = std::mem::take(&mut self.features);
        features[..nv].copy_from_slice(phi_x);
        features[nv..nv + self.nw].copy_from_slice(psi);
        features[nv + self.nw..].copy_from_slice(chi);
        let result = self.observe_features(&features, reward, next);
        self.features = features;
        result
    }

    /// [`LstdQ::observe_with_residuals`] with the features of `(x_t, u_t)` in one slice,
    /// `φ̂ = [φ(x_t); ψ(x_t, u_t); χ(x_t, u_t)]` of length [`LstdQ::dim`] (so a caller that
    /// evaluates the basis and the score into the parts of one buffer passes it without a
    /// copy; [`Nac`](crate::Nac) does). The same arithmetic, the same bits.
    ///
    /// Errors: as [`LstdQ::observe`]; a `features` of another length is an
    /// [`AlgoError::DimensionMismatch`] named `"critic features"`.
    pub fn observe_features(
        &mut self,
        features: &[f64],
        reward: f64,
        next: Next<'_>,
    ) -> Result<(), AlgoError> {
        let nv = self.nv;
        if features.len() != self.dim() {
            return Err(AlgoError::DimensionMismatch {
                what: "critic features",
                expected: self.dim(),
                found: features.len(),
            });
        }
        if !reward.is_finite() {
            return Err(AlgoError::NonFinite { what: "reward" });
        }
        let phi_next = match next {
            Next::Continue(phi_next) | Next::Truncated(phi_next) => {
                if phi_next.len() != nv {
                    return Err(AlgoError::DimensionMismatch {
                        what: "next value features",
                        expected: nv,
                        found: phi_next.len(),
                    });
                }
                Some(phi_next)
            }
            Next::Terminated => None,
        };
        let clear = !matches!(next, Next::Continue(_));
        // the whole update in one dispatch to the instruction set found at construction
        // (`nac_linalg::simd`): the per-step vectors, the matrix update, `b`
        let arch = self.arch;
        arch.dispatch(ObserveOp { critic: self, features, phi_next, reward })?;
        if clear {
            self.z.fill(0.0);
        }
        self.samples += 1;
        self.solved = false;
        Ok(())
    }

    /// Clears the eligibility trace (at an episode boundary handled by the caller).
    pub fn clear_trace(&mut self) {
        self.z.fill(0.0);
    }

    /// Table 1, step 3: solves for `[v; w]`. Recursive mode: O(d²) from the kept inverse;
    /// exact mode: an O(d³) LU; min-norm mode: an O(d³) SVD. Allocation-free in every mode
    /// (the buffers are sized at construction).
    ///
    /// A singular system (e.g. fewer than `d` samples with no regularization) is
    /// [`AlgoError::Critic`] with `LinalgError::Singular`; the previous solution is kept
    /// but [`LstdQ::is_solved`] turns false.
    pub fn solve(&mut self) -> Result<(), AlgoError> {
        let d = self.dim();
        let limit = self.max_condition;
        let ill = |condition: f64| {
            AlgoError::Critic(LinalgError::IllConditioned { what: "LSTD-Q critic", condition, limit })
        };
        match &mut self.store {
            Store::Recursive(inv) => {
                if limit.is_finite() {
                    let condition = inv.condition_estimate();
                    if condition.is_nan() || condition > limit {
                        return Err(ill(condition));
                    }
                }
                inv.try_solve_into(&self.b, &mut self.solution)?
            }
            Store::Dense { a, scratch, inv, perm, svd } => match self.config.solver {
                CriticSolver::Exact { ridge } => {
                    copy_with_ridge(a, ridge, scratch, d);
                    if limit.is_finite() {
                        // one inversion serves the limit and the solve: x = (A + ridge·I)⁻¹ b
                        let condition = condition_in_place(scratch, inv, perm, d);
                        if condition.is_nan() || condition > limit {
                            return Err(ill(condition));
                        }
                        for (x, row) in self.diff.iter_mut().zip(inv.chunks_exact(d)) {
                            *x = dot(row, &self.b);
                        }
                    } else {
                        self.diff.copy_from_slice(&self.b);
                        lu_solve_in_place(scratch, &mut self.diff, d)?;
                    }
                    self.solution.copy_from_slice(&self.diff);
                }
                CriticSolver::MinNorm { rcond } => {
                    let ws = svd.as_mut().expect("the min-norm store has its SVD workspace");
                    // into `diff` first: a failed solve keeps the previous solution
                    let info = ws.solve(a, &self.b, rcond, &mut self.diff)?;
                    if limit.is_finite() && (info.condition.is_nan() || info.condition > limit) {
                        return Err(ill(info.condition));
                    }
                    if info.rank < self.min_rank {
                        // the solve would silently zero the dropped directions of [v; w]
                        return Err(AlgoError::Critic(LinalgError::Singular {
                            what: "LSTD-Q critic (min-norm): the SVD kept fewer singular values than \
                                   the minimum rank",
                            condition: info.condition,
                        }));
                    }
                    self.rank = info.rank;
                    self.solution.copy_from_slice(&self.diff);
                }
                CriticSolver::Recursive { .. } => unreachable!("dense store is never recursive"),
            },
        }
        if self.solution.iter().any(|v| !v.is_finite()) {
            self.solved = false;
            return Err(AlgoError::NonFinite { what: "critic solution" });
        }
        if !matches!(self.config.solver, CriticSolver::MinNorm { .. }) {
            self.rank = d;
        }
        self.solved = true;
        Ok(())
    }

    /// Min-norm mode: the smallest number of singular values a [`solve`](Self::solve) may
    /// keep (default 1). A solve whose SVD keeps fewer fails with [`AlgoError::Critic`]
    /// (`LinalgError::Singular`) and keeps the previous solution, instead of silently
    /// zeroing the dropped directions. Set it to the rank the features should have, e.g.
    /// `dim − |S|` for one-hot values with the tabular Gibbs scores (one null direction per
    /// state). Ignored by the other modes, which need full rank anyway.
    ///
    /// Errors: [`AlgoError::InvalidHyperparameter`] for `0` or more than [`dim`](Self::dim).
    pub fn set_min_rank(&mut self, rank: usize) -> Result<(), AlgoError> {
        if rank == 0 || rank > self.dim() {
            return Err(AlgoError::InvalidHyperparameter {
                name: "min_rank",
                reason: format!("must lie in 1..={}, got {rank:?}", self.dim()),
            });
        }
        self.min_rank = rank;
        Ok(())
    }

    /// The rank of the last successful solve: the singular values the min-norm SVD kept, or
    /// `dim` in the other modes (0 before any solve).
    pub fn rank(&self) -> usize {
        self.rank
    }

    /// `true` when the current solution reflects every observed sample.
    pub fn is_solved(&self) -> bool {
        self.solved
    }

    /// The value weights `v` of `V(x) = φ(x)ᵀv` (the first block of the solution).
    pub fn value_weights(&self) -> &[f64] {
        &self.solution[..self.nv]
    }

    /// The natural-gradient estimate `w` (the second block of the solution, Eq. 7), in the
    /// policy's parameter layout.
    pub fn natural_gradient(&self) -> &[f64] {
        &self.solution[self.nv..self.nv + self.nw]
    }

    /// The weights `c` of the advantage residual features (the third block; empty for a
    /// plain critic).
    pub fn residual_weights(&self) -> &[f64] {
        &self.solution[self.nv + self.nw..]
    }

    /// The number of advantage residual features.
    pub fn num_residuals(&self) -> usize {
        self.nr
    }

    /// The whole solution `[v; w]` (`[v; w; c]` with residual features).
    pub fn solution(&self) -> &[f64] {
        &self.solution
    }

    /// The accumulated right-hand side `b`.
    pub fn rhs(&self) -> &[f64] {
        &self.b
    }

    /// The accumulated matrix `A` (row-major; includes `δI` in recursive mode). Takes
    /// `&mut self` because the recursive critic adds the updates it keeps in a short log
    /// first ([`RecursiveInverse::matrix`]).
    pub fn matrix(&mut self) -> &[f64] {
        match &mut self.store {
            Store::Dense { a, .. } => a,
            Store::Recursive(inv) => inv.matrix(),
        }
    }

    /// Forgetting after an actor update (Table 1, step 4): `z ← βz`, `A ← βA`, `b ← βb`.
    /// `β = 0` restarts the statistics (in recursive mode from `δI`).
    pub fn forget(&mut self, beta: f64) -> Result<(), AlgoError> {
        check_unit_interval("beta", beta)?;
        self.z.iter_mut().for_each(|v| *v *= beta);
        self.b.iter_mut().for_each(|v| *v *= beta);
        match &mut self.store {
            Store::Dense { a, .. } => a.iter_mut().for_each(|v| *v *= beta),
            Store::Recursive(inv) => inv.forget(beta)?,
        }
        self.samples = 0;
        self.solved = false;
        Ok(())
    }

    /// Recomputes the recursive inverse from the accumulated `A` (removes drift) without
    /// allocating; a no-op returning `Ok(None)` for the dense solvers. Returns the LU's
    /// pivot ratio `min|uᵢᵢ|/max|uᵢᵢ|`.
    pub fn rebuild(&mut self) -> Result<Option<f64>, AlgoError> {
        match &mut self.store {
            Store::Recursive(inv) => Ok(Some(inv.rebuild()?)),
            Store::Dense { .. } => Ok(None),
        }
    }

    /// The critic's condition estimate `‖A‖₁‖A⁻¹‖₁`. Recursive mode: from the kept matrices
    /// (O(d²)). Dense modes: the exact 1-norm condition number of the accumulated `A` (the
    /// ridge is not included), with `A⁻¹` from the in-place LU
    /// ([`nac_linalg::lu_invert_in_place`]) on the preallocated scratch, O(d³); `inf` when `A` is
    /// singular to working precision (a pivot below `d·ε·max|aᵢⱼ|`, a non-finite inverse,
    /// or `κ·ε ≥ 1`). Allocation-free in every mode; meant for per-update diagnostics
    /// rather than per step. Takes `&mut self` only for the scratch: the statistics and the
    /// solution are unchanged.
    pub fn condition_estimate(&mut self) -> f64 {
        let d = self.dim();
        match &mut self.store {
            Store::Recursive(inv) => inv.condition_estimate(),
            Store::Dense { a, scratch, inv, perm, .. } => {
                scratch.copy_from_slice(a);
                condition_in_place(scratch, inv, perm, d)
            }
        }
    }
}

/// `scratch = A + ridge·I` (row-major `d × d`).
fn copy_with_ridge(a: &[f64], ridge: f64, scratch: &mut [f64], d: usize) {
    scratch.copy_from_slice(a);
    for i in 0..d {
        scratch[i * d + i] += ridge;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(solver: CriticSolver) -> LstdQConfig {
        LstdQConfig { gamma: 0.5, lambda: 0.0, solver }
    }

    /// A recursive update that would make `A` singular fails and leaves the trace, `b` and
    /// the sample count as they were (the docs promise unchanged statistics).
    #[test]
    fn a_failed_recursive_update_leaves_the_trace_unchanged() {
        let config = LstdQConfig { gamma: 0.5, lambda: 0.5, solver: CriticSolver::Recursive { delta: 1.0 } };
        let mut t = LstdQ::new(1, 1, config).unwrap();
        t.observe(&[1.0], &[1.0], 1.0, Next::Continue(&[0.0])).unwrap();
        let (z, b, n) = (t.z.clone(), t.b.clone(), t.samples());
        assert!(z.iter().any(|v| *v != 0.0));
        // A = [[2, 1], [1, 2]] after the first sample (δ = 1); with φ̂ = [1, 0] the new trace
        // is [1.25, 0.25], and φ(x') = 14/3 makes 1 + diffᵀA⁻¹z vanish
        let err = t.observe(&[1.0], &[0.0], 3.0, Next::Continue(&[14.0 / 3.0])).unwrap_err();
        assert!(matches!(err, AlgoError::Critic(LinalgError::Singular { .. })), "{err:?}");
        assert_eq!((&t.z, &t.b, t.samples()), (&z, &b, n));
        // and the critic goes on from there
        t.observe(&[1.0], &[0.0], 3.0, Next::Continue(&[1.0])).unwrap();
        assert_eq!(t.samples(), n + 1);
    }

    /// The min-norm critic reports the rank its SVD kept and, with a minimum rank, refuses a
    /// solve that keeps fewer singular values instead of silently zeroing directions.
    #[test]
    fn the_min_norm_critic_checks_the_rank_it_keeps() {
        let mut t = LstdQ::new(1, 2, cfg(CriticSolver::MinNorm { rcond: 1e-10 })).unwrap();
        // ψ₂ = 2ψ₁ always: the system has rank 2 of 3
        for (phi, psi, r) in [(1.0, 1.0, 1.0), (0.5, -1.0, 2.0), (2.0, 0.3, -1.0), (1.5, 0.7, 0.5)] {
            t.observe(&[phi], &[psi, 2.0 * psi], r, Next::Terminated).unwrap();
        }
        t.solve().unwrap();
        assert_eq!(t.rank(), 2);
        let kept = t.solution().to_vec();
        t.set_min_rank(3).unwrap();
        match t.solve() {
            Err(AlgoError::Critic(LinalgError::Singular { what, .. })) => assert!(what.contains("min-norm")),
            other => panic!("expected a rank failure, got {other:?}"),
        }
        assert_eq!(t.solution(), &kept[..], "a failed solve keeps the previous solution");
        assert!(t.set_min_rank(0).is_err() && t.set_min_rank(4).is_err());
    }

    /// A nearly singular system: two samples whose features are almost parallel.
    fn nearly_singular(solver: CriticSolver) -> LstdQ {
        let mut t = LstdQ::new(1, 1, cfg(solver)).unwrap();
        t.observe(&[1.0], &[1.0], 1.0, Next::Terminated).unwrap();
        t.observe(&[1.0], &[1.0 + 1e-4], 2.0, Next::Terminated).unwrap();
        t
    }

    #[test]
    fn the_opt_in_condition_limit_reports_an_ill_conditioned_critic_in_every_mode() {
        for solver in [
            CriticSolver::Exact { ridge: 0.0 },
            CriticSolver::MinNorm { rcond: 1e-15 },
            CriticSolver::Recursive { delta: 1e-12 },
        ] {
            // off by default: the system solves
            let mut t = nearly_singular(solver);
            assert_eq!(t.max_condition(), f64::INFINITY);
            t.solve().unwrap_or_else(|e| panic!("{solver:?}: {e}"));
            let solved = t.natural_gradient().to_vec();
            // a limit far below the system's conditioning (≈ 1e8): a typed error
            // naming the critic, carrying the estimate, and the previous solution is kept
            t.set_max_condition(100.0).unwrap();
            match t.solve() {
                Err(AlgoError::Critic(LinalgError::IllConditioned { what, condition, limit })) => {
                    assert_eq!(what, "LSTD-Q critic");
                    assert!(condition > 1e4, "{solver:?}: estimate {condition}");
                    assert_eq!(limit, 100.0);
                }
                other => panic!("{solver:?}: expected IllConditioned, got {other:?}"),
            }
            assert_eq!(t.natural_gradient(), &solved[..], "{solver:?}: solution changed");
            // a well-conditioned system passes the same limit
            let mut w = LstdQ::new(1, 1, cfg(solver)).unwrap();
            w.set_max_condition(100.0).unwrap();
            w.observe(&[1.0], &[0.0], 1.0, Next::Terminated).unwrap();
            w.observe(&[0.0], &[1.0], 2.0, Next::Terminated).unwrap();
            w.solve().unwrap_or_else(|e| panic!("{solver:?}: {e}"));
            // invalid limits are refused
            for bad in [f64::NAN, 0.5, -1.0] {
                assert!(matches!(t.set_max_condition(bad), Err(AlgoError::InvalidHyperparameter { .. })));
            }
        }
    }

    #[test]
    fn terminated_enters_with_zero_next_features_and_truncated_bootstraps() {
        let exact = CriticSolver::Exact { ridge: 0.0 };
        // one value feature, one compatible feature: φ̂ = [1; 2], φ(x') = [3]
        let mut t = LstdQ::new(1, 1, cfg(exact)).unwrap();
        t.observe(&[1.0], &[2.0], -1.0, Next::Terminated).unwrap();
        // A = φ̂ φ̂ᵀ (φ̃ = 0)
        assert_eq!(t.matrix(), &[1.0, 2.0, 2.0, 4.0]);
        assert_eq!(t.rhs(), &[-1.0, -2.0]);
        let mut c = LstdQ::new(1, 1, cfg(exact)).unwrap();
        c.observe(&[1.0], &[2.0], -1.0, Next::Truncated(&[3.0])).unwrap();
        // A = φ̂ (φ̂ − γφ̃)ᵀ with φ̃ = [3; 0]: [1 − 1.5, 2] in the first row
        assert_eq!(c.matrix(), &[-0.5, 2.0, -1.0, 4.0]);
        // both cleared the trace; a continuing transition keeps it
        let lam = LstdQConfig { gamma: 0.5, lambda: 1.0, solver: exact };
        let mut k = LstdQ::new(1, 1, lam).unwrap();
        k.observe(&[1.0], &[0.0], 0.0, Next::Continue(&[0.0])).unwrap();
        k.observe(&[0.0], &[1.0], 1.0, Next::Continue(&[0.0])).unwrap();
        // z = γλ·[1; 0] + [0; 1] = [0.5; 1] ⇒ b = [0.5; 1]
        assert_eq!(k.rhs(), &[0.5, 1.0]);
        let mut cut = LstdQ::new(1, 1, lam).unwrap();
        cut.observe(&[1.0], &[0.0], 0.0, Next::Truncated(&[0.0])).unwrap();
        cut.observe(&[0.0], &[1.0], 1.0, Next::Continue(&[0.0])).unwrap();
        assert_eq!(cut.rhs(), &[0.0, 1.0]);
    }

    #[test]
    fn exact_and_recursive_modes_agree() {
        // the same stream into Exact{ridge: δ}, Recursive{δ} (identical systems), and
        // Exact{ridge: 0} (differs by a perturbation of size δ)
        let delta = 1e-6;
        let mut ex = LstdQ::new(3, 2, cfg(CriticSolver::Exact { ridge: delta })).unwrap();
        let mut rc = LstdQ::new(3, 2, cfg(CriticSolver::Recursive { delta })).unwrap();
        let mut ex0 = LstdQ::new(3, 2, cfg(CriticSolver::Exact { ridge: 0.0 })).unwrap();
        let mut s: u64 = 12345;
        let mut rnd = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for _ in 0..200 {
            let phi = [1.0, rnd(), rnd()];
            let psi = [rnd(), rnd()];
            let next = [1.0, rnd(), rnd()];
            let r = rnd();
            for c in [&mut ex, &mut rc, &mut ex0] {
                c.observe(&phi, &psi, r, Next::Continue(&next)).unwrap();
            }
        }
        ex.solve().unwrap();
        rc.solve().unwrap();
        ex0.solve().unwrap();
        let cond = ex0.condition_estimate();
        let scale = ex.solution().iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let same = ex.solution().iter().zip(rc.solution()).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(same <= 1e-12 * cond * scale, "identical systems differ by {same}");
        // first-order perturbation bound: ‖Δx‖/‖x‖ ≲ κ · δ / ‖A‖
        let a_norm = ex0.matrix().iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let diff = ex0.solution().iter().zip(rc.solution()).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        let bound = 2.0 * cond * delta / a_norm * scale;
        assert!(diff <= bound, "ridge-free and regularized differ by {diff} > {bound}");
        assert!(diff > 0.0, "the regularization must have some effect");
    }

    #[test]
    fn dense_condition_estimate_is_the_exact_1_norm_condition_number() {
        let mut s: u64 = 99;
        let mut rnd = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for solver in [CriticSolver::Exact { ridge: 0.0 }, CriticSolver::MinNorm { rcond: 1e-10 }] {
            let mut c = LstdQ::new(3, 2, cfg(solver)).unwrap();
            assert_eq!(c.condition_estimate(), f64::INFINITY, "A = 0");
            c.observe(&[1.0, 0.5, 0.2], &[0.3, -0.1], 1.0, Next::Terminated).unwrap();
            assert_eq!(c.condition_estimate(), f64::INFINITY, "rank one");
            for _ in 0..50 {
                let (phi, psi, next) = ([1.0, rnd(), rnd()], [rnd(), rnd()], [1.0, rnd(), rnd()]);
                c.observe(&phi, &psi, rnd(), Next::Continue(&next)).unwrap();
            }
            let d = c.dim();
            let reference = nac_linalg::condition_number(
                &nac_linalg::Matrix::from_row_major(d, d, c.matrix().to_vec()).unwrap(),
            )
            .unwrap();
            let before = c.matrix().to_vec();
            let estimate = c.condition_estimate();
            assert!((estimate - reference).abs() <= 1e-10 * reference, "{estimate} vs {reference}");
            assert_eq!(c.matrix(), &before[..], "the estimate must not touch A");
        }
    }

    /// The branch-free finiteness check (`Σ x·0`) finds a non-finite entry wherever it is —
    /// in a block of four or in the tail of every part, and in `φ(x')` — names the right
    /// input, leaves the critic unchanged, and accepts the largest finite values.
    #[test]
    fn every_non_finite_feature_is_found_and_named() {
        let (nv, nw, nr) = (11, 5, 2);
        let config = LstdQConfig { gamma: 0.9, lambda: 0.5, solver: CriticSolver::Recursive { delta: 1.0 } };
        let fresh = || {
            let mut c = LstdQ::with_residuals(nv, nw, nr, config).unwrap();
            let (phi, psi, chi) = (vec![0.5; nv], vec![0.25; nw], vec![0.1; nr]);
            c.observe_with_residuals(&phi, &psi, &chi, 1.0, Next::Continue(&phi)).unwrap();
            c
        };
        let (phi, psi, chi, next) = (vec![0.5; nv], vec![0.25; nw], vec![0.1; nr], vec![0.3; nv]);
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for part in 0..4 {
                let len = [nv, nw, nr, nv][part];
                for k in 0..len {
                    let mut v = [phi.clone(), psi.clone(), chi.clone(), next.clone()];
                    v[part][k] = bad;
                    let mut c = fresh();
                    let before = (c.samples(), c.b.clone(), c.z.clone());
                    let e = c.observe_with_residuals(&v[0], &v[1], &v[2], 1.0, Next::Continue(&v[3]));
                    let want = if part == 3 { "next value features" } else { "critic features" };
                    assert!(
                        matches!(e, Err(AlgoError::NonFinite { what }) if what == want),
                        "{bad} in part {part} at {k}: {e:?}"
                    );
                    assert_eq!((c.samples(), c.b.clone(), c.z.clone()), before);
                }
            }
        }
        let huge = [vec![f64::MAX; nv], vec![-f64::MAX; nw], vec![f64::MIN_POSITIVE; nr]];
        let mut c = LstdQ::with_residuals(nv, nw, nr, config).unwrap();
        let e = c.observe_with_residuals(&huge[0], &huge[1], &huge[2], 0.0, Next::Truncated(&huge[0]));
        assert!(
            !matches!(e, Err(AlgoError::NonFinite { what: "critic features" | "next value features" })),
            "{e:?}"
        );
    }

    #[test]
    fn errors_are_typed() {
        assert!(
            LstdQ::new(1, 1, LstdQConfig { gamma: 1.0, ..cfg(CriticSolver::Exact { ridge: 0.0 }) }).is_err()
        );
        assert!(
            LstdQ::new(1, 1, LstdQConfig { lambda: -0.1, ..cfg(CriticSolver::Exact { ridge: 0.0 }) })
                .is_err()
        );
        assert!(LstdQ::new(1, 1, cfg(CriticSolver::Recursive { delta: 0.0 })).is_err());
        assert!(LstdQ::new(1, 1, cfg(CriticSolver::Exact { ridge: -1.0 })).is_err());
        assert!(LstdQ::new(1, 1, cfg(CriticSolver::MinNorm { rcond: 1.0 })).is_err());
        assert!(LstdQ::new(1, 0, cfg(CriticSolver::Exact { ridge: 0.0 })).is_err());
        let mut c = LstdQ::new(1, 1, cfg(CriticSolver::Exact { ridge: 0.0 })).unwrap();
        assert!(matches!(
            c.observe(&[1.0, 2.0], &[1.0], 0.0, Next::Terminated),
            Err(AlgoError::DimensionMismatch { .. })
        ));
        assert!(matches!(
            c.observe(&[1.0], &[1.0], f64::NAN, Next::Terminated),
            Err(AlgoError::NonFinite { .. })
        ));
        assert!(matches!(
            c.observe(&[1.0], &[f64::INFINITY], 0.0, Next::Terminated),
            Err(AlgoError::NonFinite { .. })
        ));
        // a singular system (one sample, two unknowns) is reported, not solved into ±inf
        c.observe(&[1.0], &[1.0], 1.0, Next::Terminated).unwrap();
        assert!(matches!(c.solve(), Err(AlgoError::Critic(_))));
        assert!(!c.is_solved());
        assert!(c.forget(1.5).is_err());
    }
}
