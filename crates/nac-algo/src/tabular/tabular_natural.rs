//! The exact natural gradient of a tabular-state policy on a [`DiscreteMdp`] (Section 4.1).
//!
//! Everything here is computed from the discrete oracle ([`DiscreteMdp::evaluate`]: `d^π`,
//! `A^π`, `J_norm`) and from the policy's own score and point Fisher
//! ([`Policy::score`], [`Policy::all_action_fisher`]); no value, distribution or advantage
//! is re-derived. This file is the one home of the exact tabular gradient:
//!
//! * `∇J_norm = Σ_s d^π(s) Σ_a π(a|s) ψ(s,a) A^π(s,a)` (policy-gradient theorem, Eq. 4, with
//!   the baseline `b = V^π`), for `J_norm = (1−γ)J` (Eq. 2) and the normalized `d^π`. For the
//!   tabular Gibbs policy it reduces to `∂J_norm/∂θ_sa = d^π(s) π(a|s) A^π(s,a)`.
//! * `F = Σ_s d^π(s) F(θ, s)` (Eq. 6), `F(θ, s)` the policy's closed-form point Fisher.
//! * `w = F⁻¹∇J_norm` (Eq. 3, 7). For the Gibbs table, `F` has a null direction per state
//!   (`π` is invariant to adding a constant to a state's row), so `w` is defined only up to
//!   a per-state constant and the solve must say how it picks one ([`TabularSolve`]): a fixed
//!   reference action per state, or an explicit minimum-norm solve. There is no silent
//!   pseudo-inverse fallback.
//!
//! **The scaling.** With `J_norm` and the normalized `d^π`, the natural gradient of the Gibbs
//! table is the (unnormalized) advantage itself, `w_sa = A^π(s,a) + c_s`: block `s` of `Fw`
//! is `d^π(s)(diag π − ππᵀ)(A_s + c_s 1) = d^π(s) π ⊙ A_s` because `πᵀA_s = 0`. With the
//! unnormalized `J = J_norm/(1−γ)` it would be `A/(1−γ)`. For the ε-soft policy over a
//! Q-table (`θ = Q`, score and Fisher scaled by `1/ε` and `1/ε²`) it is `w = εA`.
//!
//! ```
//! use nac_algo::tabular_natural::{Centering, TabularSolve, max_abs_diff_modulo_state_constant, natural_gradient};
//! use nac_env::DiscreteMdp;
//! use nac_policy::GibbsTabular;
//! let mdp = DiscreteMdp::two_state(0.9).unwrap();
//! let pi = GibbsTabular::new(2, 2, &[0.3, -0.2, 1.0, 0.0]).unwrap();
//! let ng = natural_gradient(&mdp, &pi, TabularSolve::ReferenceAction(0)).unwrap();
//! let diff = max_abs_diff_modulo_state_constant(&ng.w, &ng.evaluation.advantage, 2, Centering::Uniform).unwrap();
//! assert!(diff < 1e-10);
//! ```
//!
//! [`TabularNatural`] is the exact natural-gradient ascent `θ ← θ + α w` built on it, a
//! sample-free [`Learner`] on a [`DiscreteMdp`]:
//!
//! ```
//! use nac_algo::tabular_natural::{TabularNatural, TabularNaturalParams};
//! use nac_algo::{Budget, Pcg64, Termination, run};
//! use nac_env::DiscreteMdp;
//! use nac_policy::{GibbsTabular, Policy};
//! let mdp = DiscreteMdp::two_state(0.9).unwrap();
//! let policy = GibbsTabular::uniform(2, 2).unwrap();
//! let mut npi = TabularNatural::new(TabularNaturalParams::default(), &mdp, policy).unwrap();
//! let summary = run(&mut npi, &mdp, &mut Pcg64::new(1, 1), Budget::updates(20));
//! assert_eq!((summary.reason, summary.steps), (Termination::UpdateBudget, 0));
//! let greedy = nac_algo::tabular_natural::greedy_actions(npi.policy().params(), 2).unwrap();
//! assert_eq!(greedy, mdp.optimal().unwrap().actions);
//! ```

use super::table::{argmax, check_sizes};
use crate::error::{Against, AlgoError, check_dim, check_policy_sizes};
use crate::learner::{Iteration, Learner, Progress, UpdateReport};
use crate::step_rule::StepRule;
use nac_env::{DiscreteEvaluation, DiscreteMdp};
use nac_linalg::{LinalgError, Lu, Matrix, SolveOptions, lstsq_min_norm, quadratic_form};
use nac_policy::Policy;
use rand::Rng;

/// A relative singular-value cutoff for [`TabularSolve::MinimumNorm`]. It separates the
/// per-state null directions of `F` (singular values at rounding level, `≲ 1e-15 σ_max`)
/// from the rest of the spectrum, whose smallest values are of order
/// `min_s d^π(s) · min_a π(a|s)`; a policy so nearly deterministic that these fall below
/// `1e-12 σ_max` makes the solve fail by name (rank check) rather than lose directions.
pub const DEFAULT_RCOND: f64 = 1e-12;

/// How [`natural_gradient`] resolves the null directions of the tabular all-action matrix.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum TabularSolve {
    /// Fix `θ_{s,a_ref}` in every state: solve `F_red w_red = ∇J_norm,red` on the other
    /// `|S|(|A|−1)` parameters (the rows and columns of `a_ref` removed) by the kernel's
    /// checked LU and set `w_{s,a_ref} = 0`. Then `w_sa = A(s,a) − A(s,a_ref)`.
    ///
    /// Needs the state-major table layout `θ[s·|A| + a]` (as in
    /// [`GibbsTabular`](nac_policy::GibbsTabular) and [`EpsilonSoft`](nac_policy::EpsilonSoft)).
    /// Fails with [`AlgoError::Critic`] when the reduced matrix is singular or
    /// ill-conditioned, e.g. when some state has `d^π(s) = 0`.
    ReferenceAction(usize),
    /// As [`ReferenceAction`](Self::ReferenceAction), with each state's reference the most
    /// probable action under the current policy (first maximum of `π(·|s)`).
    ///
    /// Better conditioned when the policy is far from uniform: block `s` of the reduced
    /// matrix is `d^π(s)(diag π_f − π_f π_fᵀ)` over the free actions `f`, whose smallest
    /// eigenvalue is of order `d^π(s) · π(a_ref|s) · min_f π(f|s)`; a rarely chosen reference
    /// makes it nearly singular.
    MostProbableReference,
    /// The explicit minimum-norm solution `w = F⁺∇J_norm` by the kernel's
    /// [`lstsq_min_norm`], dropping singular values below `rcond · σ_max`. For the Gibbs table
    /// the shortest solution has rows summing to zero, i.e. `w_sa = A(s,a) − mean_b A(s,b)`
    /// (centred under the uniform distribution).
    ///
    /// The expected rank is `|S|(|A|−1)`, one null direction per state; if more singular
    /// values fall below the cutoff (a state with `d^π(s) ≈ 0`, a nearly deterministic
    /// row), the solve would silently zero part of the gradient, so it fails with
    /// [`AlgoError::Critic`] instead.
    MinimumNorm {
        /// Relative cutoff in `(0, 1)`; [`DEFAULT_RCOND`] is a good default.
        rcond: f64,
    },
}

/// The exact natural gradient of a tabular-state policy and everything it was built from.
#[derive(Debug, Clone, PartialEq)]
pub struct TabularNaturalGradient {
    /// The oracle's evaluation of the policy (`V`, `Q`, `A`, `J`, `J_norm`, `d^π`).
    pub evaluation: DiscreteEvaluation,
    /// `∇_θ J_norm` (Eq. 4), length `num_params`.
    pub gradient: Vec<f64>,
    /// The all-action matrix `F = Σ_s d^π(s) F(θ,s)` (Eq. 6), `num_params × num_params`.
    pub fisher: Matrix,
    /// The natural gradient `w = F⁻¹∇J_norm` (Eq. 7), with the per-state constant fixed by
    /// [`solve`](Self::solve).
    pub w: Vec<f64>,
    /// How the null directions were handled.
    pub solve: TabularSolve,
    /// Rank of the system actually solved (reduced dimension, or the number of kept singular
    /// values).
    pub rank: usize,
    /// Condition number of the system solved (1-norm for the LU, 2-norm for the SVD).
    pub condition: f64,
}

/// The policy table `π(a|s) = exp(log π(a|s))`, row-major `[s][a]`, of a policy over
/// discrete states and actions (`x = [s]`, `u = [a]`).
///
/// Errors: [`AlgoError::DimensionMismatch`] unless `state_dim() == action_dim() == 1` and
/// the policy is over exactly `n_actions` actions (and `n_states` states, if it reports
/// them: [`Policy::discrete_sizes`]); [`AlgoError::InvalidHyperparameter`] for zero sizes or
/// an overflowing `n_states · n_actions`.
pub fn policy_table<P: Policy>(policy: &P, n_states: usize, n_actions: usize) -> Result<Vec<f64>, AlgoError> {
    let len = check_sizes(n_states, n_actions)?;
    check_policy(policy)?;
    check_policy_sizes(policy, n_states, n_actions, Against::Table)?;
    let mut pi = vec![0.0; len];
    for s in 0..n_states {
        for a in 0..n_actions {
            pi[s * n_actions + a] = policy.log_prob(&[s as f64], &[a as f64]).exp();
        }
    }
    Ok(pi)
}

/// The exact `∇_θ J_norm = Σ_s d^π(s) Σ_a π(a|s) ψ(s,a) A^π(s,a)` (Eq. 4 with baseline
/// `V^π`, normalized objective of Eq. 2) from an oracle evaluation of the same policy.
///
/// For [`GibbsTabular`](nac_policy::GibbsTabular) this is `d^π(s) π(a|s) A^π(s,a)` in
/// component `(s,a)`. Any parameter layout works (the score supplies it).
///
/// Errors: an evaluation whose fields do not fit together ([`AlgoError::Env`], from
/// [`DiscreteEvaluation::validate`]); [`AlgoError::DimensionMismatch`] if the policy's
/// dimensions or discrete sizes differ from the evaluation's.
pub fn exact_gradient<P: Policy>(policy: &P, evaluation: &DiscreteEvaluation) -> Result<Vec<f64>, AlgoError> {
    evaluation.validate()?;
    let (n, m) = (evaluation.n_states, evaluation.n_actions);
    check_policy(policy)?;
    check_policy_sizes(policy, n, m, Against::Table)?;
    let mut grad = vec![0.0; policy.num_params()];
    let mut psi = vec![0.0; policy.num_params()];
    for s in 0..n {
        let d = evaluation.state_distribution[s];
        if d == 0.0 {
            continue;
        }
        for a in 0..m {
            let weight = d * evaluation.policy[s * m + a] * evaluation.advantage[s * m + a];
            if weight == 0.0 {
                continue;
            }
            policy.score(&[s as f64], &[a as f64], &mut psi);
            for (g, p) in grad.iter_mut().zip(&psi) {
                *g += weight * p;
            }
        }
    }
    Ok(grad)
}

/// The all-action matrix `F = Σ_s d^π(s) F(θ, s)` (Eq. 6) of a policy over discrete states,
/// from the policy's closed-form point Fisher and a state distribution (normally the
/// oracle's `d^π`), row-major `num_params × num_params`.
///
/// Errors: [`AlgoError::DimensionMismatch`] if the policy is not over discrete states and
/// actions, or covers another number of states than `state_distribution` has entries (when
/// it reports them, [`Policy::discrete_sizes`]); [`AlgoError::NonFinite`] or
/// [`AlgoError::InvalidHyperparameter`] for a non-finite or negative entry.
pub fn all_action_matrix<P: Policy>(policy: &P, state_distribution: &[f64]) -> Result<Matrix, AlgoError> {
    check_policy(policy)?;
    match policy.discrete_sizes() {
        None => {
            return Err(AlgoError::DimensionMismatch {
                what: "policy over discrete actions (the policy reports no discrete sizes)",
                expected: 1,
                found: 0,
            });
        }
        Some((Some(states), _)) => {
            check_dim("state distribution length vs policy states |S|", states, state_distribution.len())?
        }
        Some((None, _)) => {}
    }
    if state_distribution.iter().any(|d| !d.is_finite()) {
        return Err(AlgoError::NonFinite { what: "state distribution" });
    }
    if let Some(d) = state_distribution.iter().find(|d| **d < 0.0) {
        return Err(AlgoError::InvalidHyperparameter {
            name: "state distribution",
            reason: format!("entries must be nonnegative, found {d}"),
        });
    }
    let p = policy.num_params();
    let mut f = Matrix::zeros(p, p);
    let mut point = vec![0.0; p * p];
    for (s, &d) in state_distribution.iter().enumerate() {
        if d == 0.0 {
            continue;
        }
        policy.all_action_fisher(&[s as f64], &mut point);
        for (fij, pij) in f.as_mut_slice().iter_mut().zip(&point) {
            *fij += d * pij;
        }
    }
    Ok(f)
}

/// The exact natural gradient `w = F⁻¹∇J_norm` (Eq. 3, 7) of a policy over the states and
/// actions of `mdp`, with the null directions of `F` handled as `solve` says.
///
/// Evaluates the policy with the oracle, builds [`exact_gradient`] and
/// [`all_action_matrix`], and solves. For the tabular Gibbs policy the result equals the
/// advantage table modulo a per-state constant (see the module documentation).
///
/// Errors: dimension mismatches, including a policy over other actions or states than `mdp`
/// ([`AlgoError::DimensionMismatch`], checked before the policy is evaluated anywhere); an
/// oracle failure ([`AlgoError::Env`]); a singular or
/// ill-conditioned system, or a minimum-norm solve that dropped more than one direction per
/// state ([`AlgoError::Critic`]); an invalid reference action or `rcond`
/// ([`AlgoError::InvalidHyperparameter`]).
pub fn natural_gradient<P: Policy>(
    mdp: &DiscreteMdp,
    policy: &P,
    solve_with: TabularSolve,
) -> Result<TabularNaturalGradient, AlgoError> {
    let (n, m) = (mdp.n_states(), mdp.n_actions());
    check_policy(policy)?;
    check_policy_sizes(policy, n, m, Against::Environment)?;
    let pi = policy_table(policy, n, m)?;
    let evaluation = mdp.evaluate(&pi)?;
    let gradient = exact_gradient(policy, &evaluation)?;
    let fisher = all_action_matrix(policy, &evaluation.state_distribution)?;
    let p = policy.num_params();
    let (w, rank, condition) = match solve_with {
        TabularSolve::ReferenceAction(reference) => {
            if reference >= m {
                return Err(AlgoError::InvalidHyperparameter {
                    name: "reference action",
                    reason: format!("{reference} is not an action in 0..{m}"),
                });
            }
            solve_reduced(&fisher, &gradient, n, m, &vec![reference; n])?
        }
        TabularSolve::MostProbableReference => {
            let refs: Vec<usize> = pi.chunks_exact(m).map(argmax).collect();
            solve_reduced(&fisher, &gradient, n, m, &refs)?
        }
        TabularSolve::MinimumNorm { rcond } => {
            if !(rcond.is_finite() && rcond > 0.0 && rcond < 1.0) {
                return Err(AlgoError::InvalidHyperparameter {
                    name: "rcond",
                    reason: format!("must lie in (0, 1), got {rcond:?}"),
                });
            }
            check_dim("policy parameters (tabular layout |S|·|A|)", n * m, p)?;
            let expected = n * (m - 1);
            if expected == 0 {
                (vec![0.0; p], 0, 1.0)
            } else {
                let sol = lstsq_min_norm(&fisher, &gradient, rcond)?;
                if sol.rank != expected {
                    return Err(AlgoError::Critic(LinalgError::Singular {
                        what: "tabular all-action matrix: the minimum-norm solve would drop more than \
                               one null direction per state (kept rank differs from |S|(|A|-1))",
                        condition: sol.condition,
                    }));
                }
                (sol.x, sol.rank, sol.condition)
            }
        }
    };
    if w.iter().any(|v| !v.is_finite()) {
        return Err(AlgoError::NonFinite { what: "tabular natural gradient" });
    }
    Ok(TabularNaturalGradient { evaluation, gradient, fisher, w, solve: solve_with, rank, condition })
}

/// The weights under which [`center_per_state`] removes each state's constant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Centering<'a> {
    /// Subtract each row's plain mean `(1/|A|) Σ_b t(s,b)` (what the minimum-norm solve
    /// produces for the Gibbs table).
    Uniform,
    /// Subtract each row's mean under a policy table `π(·|s)` (row-major `[s][a]`), so that
    /// `Σ_a π(a|s) t(s,a) = 0`: the convention of the advantage `A^π` itself.
    Policy(&'a [f64]),
}

/// `t(s,a) − Σ_b c(b|s) t(s,b)` with the weights `c` of `centering`: the representative of a
/// table modulo a per-state constant.
///
/// Two tables that differ by a per-state constant have identical centred versions under any
/// weights summing to one per state; so comparing centred tables compares them "modulo a
/// per-state constant", whichever centering is chosen.
///
/// Errors: [`AlgoError::DimensionMismatch`] if the length is not a multiple of
/// `n_actions` (or `n_actions = 0`), or the policy table's length differs;
/// [`AlgoError::NonFinite`] for a non-finite entry of either table or a centred value that
/// overflows; [`AlgoError::InvalidHyperparameter`] for a policy row with a negative entry or
/// without positive mass (its weighted mean would be `0/0`).
pub fn center_per_state(
    table: &[f64],
    n_actions: usize,
    centering: Centering<'_>,
) -> Result<Vec<f64>, AlgoError> {
    check_table_shape(table, n_actions)?;
    if table.iter().any(|t| !t.is_finite()) {
        return Err(AlgoError::NonFinite { what: "centred table" });
    }
    if let Centering::Policy(pi) = centering {
        check_dim("centering policy table", table.len(), pi.len())?;
        if pi.iter().any(|p| !p.is_finite()) {
            return Err(AlgoError::NonFinite { what: "centering policy table" });
        }
        for (s, row) in pi.chunks_exact(n_actions).enumerate() {
            let sum: f64 = row.iter().sum();
            if row.iter().any(|p| *p < 0.0) || !(sum > 0.0 && sum.is_finite()) {
                return Err(AlgoError::InvalidHyperparameter {
                    name: "centering policy table",
                    reason: format!(
                        "row {s} must be nonnegative with positive finite mass, got {row:?} (sum {sum})"
                    ),
                });
            }
        }
    }
    let mut out = table.to_vec();
    for (s, row) in out.chunks_exact_mut(n_actions).enumerate() {
        let mean = match centering {
            Centering::Uniform => row.iter().sum::<f64>() / n_actions as f64,
            Centering::Policy(pi) => {
                let w = &pi[s * n_actions..(s + 1) * n_actions];
                row.iter().zip(w).map(|(t, p)| t * p).sum::<f64>() / w.iter().sum::<f64>()
            }
        };
        row.iter_mut().for_each(|t| *t -= mean);
    }
    if out.iter().any(|t| !t.is_finite()) {
        return Err(AlgoError::NonFinite { what: "centred table (overflow)" });
    }
    Ok(out)
}

/// Refuses `n_actions = 0` and a table length that is not a multiple of it.
fn check_table_shape(table: &[f64], n_actions: usize) -> Result<(), AlgoError> {
    if n_actions == 0 || !table.len().is_multiple_of(n_actions) {
        return Err(AlgoError::DimensionMismatch {
            what: "table length (a multiple of n_actions >= 1)",
            expected: n_actions.max(1) * table.len().div_ceil(n_actions.max(1)),
            found: table.len(),
        });
    }
    Ok(())
}

/// `max_{s,a} |ā(s,a) − b̄(s,a)|` for the tables centred per state ([`center_per_state`]):
/// the distance between two advantage-like tables modulo a per-state constant.
///
/// Errors: as [`center_per_state`], or tables of different lengths.
pub fn max_abs_diff_modulo_state_constant(
    a: &[f64],
    b: &[f64],
    n_actions: usize,
    centering: Centering<'_>,
) -> Result<f64, AlgoError> {
    check_dim("compared tables", a.len(), b.len())?;
    let ca = center_per_state(a, n_actions, centering)?;
    let cb = center_per_state(b, n_actions, centering)?;
    let diff = ca.iter().zip(&cb).fold(0.0, |acc, (x, y)| f64::max(acc, (x - y).abs()));
    if !diff.is_finite() {
        return Err(AlgoError::NonFinite { what: "difference of the centred tables (overflow)" });
    }
    Ok(diff)
}

/// The greedy action of each state of a table (first maximum), e.g. of Gibbs preferences or
/// a Q-table, row-major `[s][a]`.
///
/// Errors: `n_actions = 0` or a length that is not a multiple of it
/// ([`AlgoError::DimensionMismatch`]); a NaN entry, which has no order
/// ([`AlgoError::NonFinite`]).
pub fn greedy_actions(table: &[f64], n_actions: usize) -> Result<Vec<usize>, AlgoError> {
    check_table_shape(table, n_actions)?;
    if table.iter().any(|t| t.is_nan()) {
        return Err(AlgoError::NonFinite { what: "table of greedy_actions (NaN)" });
    }
    Ok(table.chunks_exact(n_actions).map(argmax).collect())
}

/// Solves `F w = g` on the parameters other than `θ_{s, refs[s]}` (tabular layout
/// `θ[s·|A| + a]`) and sets `w_{s, refs[s]} = 0`. Returns `(w, reduced dimension, κ₁)`.
fn solve_reduced(
    fisher: &Matrix,
    gradient: &[f64],
    n: usize,
    m: usize,
    refs: &[usize],
) -> Result<(Vec<f64>, usize, f64), AlgoError> {
    let p = gradient.len();
    check_dim("policy parameters (tabular layout |S|·|A|)", n * m, p)?;
    let free: Vec<usize> = (0..p).filter(|k| k % m != refs[k / m]).collect();
    let mut w = vec![0.0; p];
    if free.is_empty() {
        // One action per state: the policy has nothing to learn.
        return Ok((w, 0, 1.0));
    }
    let r = free.len();
    let mut reduced = Matrix::zeros(r, r);
    for (i, &ki) in free.iter().enumerate() {
        for (j, &kj) in free.iter().enumerate() {
            reduced[(i, j)] = fisher[(ki, kj)];
        }
    }
    let rhs: Vec<f64> = free.iter().map(|&k| gradient[k]).collect();
    let lu = Lu::new(&reduced, SolveOptions::default())?;
    let sol = lu.solve(&rhs)?;
    for (&k, v) in free.iter().zip(sol) {
        w[k] = v;
    }
    Ok((w, r, lu.condition()))
}

fn check_policy<P: Policy>(policy: &P) -> Result<(), AlgoError> {
    check_dim("policy state_dim (discrete states carry one index)", 1, policy.state_dim())?;
    check_dim("policy action_dim (discrete actions carry one index)", 1, policy.action_dim())
}

/// Hyperparameters of [`TabularNatural`], validated once by [`TabularNatural::new`]. The
/// discount is the MDP's; the number of updates is the executor's
/// ([`Budget`](crate::Budget)).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TabularNaturalParams {
    /// How `w` becomes the step `θ ← θ + α w`: a fixed `α`, or the KL-bounded rule with the
    /// exact `wᵀFw` of the all-action matrix (Eq. 6).
    pub step: StepRule,
    /// How the null directions of the all-action matrix are resolved.
    pub solve: TabularSolve,
}

impl Default for TabularNaturalParams {
    /// A fixed `α = 1` and [`TabularSolve::MostProbableReference`], valid for any MDP: with
    /// the Gibbs table `w` is the advantage, so `α = 1` is a soft policy-iteration step
    /// `θ_sa += A^π(s,a)` (the return increases monotonically, see the tests). The policy
    /// sharpens towards a deterministic one, whose all-action matrix is singular: after a
    /// few dozen updates the solve is too ill-conditioned and the run ends with
    /// [`AlgoError::Critic`] (measured: after 24 updates on `chain(6)`, 40 on an 8×3 GARNET,
    /// 150 on `two_state`, by then within 0.3% of `J*` on the GARNET); give an update budget
    /// below that, or stop on the return.
    fn default() -> Self {
        Self { step: StepRule::Fixed { alpha: 1.0 }, solve: TabularSolve::MostProbableReference }
    }
}

impl TabularNaturalParams {
    /// Checks the step rule and the solve against an MDP with `n_actions` actions.
    ///
    /// Errors: [`AlgoError::InvalidHyperparameter`] naming `alpha` or `epsilon` (not finite
    /// and `> 0`)
    /// or `solve` (a reference action not in `0..n_actions`, an `rcond` outside `(0, 1)`).
    pub fn validate(&self, n_actions: usize) -> Result<(), AlgoError> {
        self.step.validate()?;
        match self.solve {
            TabularSolve::ReferenceAction(reference) if reference >= n_actions => {
                Err(AlgoError::InvalidHyperparameter {
                    name: "solve",
                    reason: format!("reference action {reference} is not an action in 0..{n_actions}"),
                })
            }
            TabularSolve::MinimumNorm { rcond } if !(rcond.is_finite() && rcond > 0.0 && rcond < 1.0) => {
                Err(AlgoError::InvalidHyperparameter {
                    name: "solve",
                    reason: format!("rcond must lie in (0, 1), got {rcond:?}"),
                })
            }
            _ => Ok(()),
        }
    }
}

/// What one update of [`TabularNatural`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TabularNaturalUpdate {
    /// Updates so far, this one included.
    pub update: usize,
    /// `‖w‖` of the exact natural gradient followed.
    pub w_norm: f64,
    /// The step size `α`.
    pub alpha: f64,
    /// The exact `J` (unnormalized) of the policy *before* this update's step (the
    /// evaluation the gradient was computed from).
    pub j: f64,
    /// The exact `J_norm = (1−γ)J` of the policy before the step.
    pub j_norm: f64,
    /// Rank of the system solved for `w`.
    pub rank: usize,
    /// Condition number of the system solved for `w`.
    pub condition: f64,
}

/// No [`UpdateReport::estimated_j`]: the learner estimates nothing, its `J` is the oracle's
/// ([`TabularNaturalUpdate::j`]).
impl UpdateReport for TabularNaturalUpdate {
    /// `α‖w‖`.
    fn step_norm(&self) -> Option<f64> {
        Some(self.alpha * self.w_norm)
    }
}

/// Exact natural-gradient ascent on a [`DiscreteMdp`] (Section 4.1 with an exact critic):
/// each update computes [`natural_gradient`] of the current policy from the oracle and
/// steps `θ ← θ + α w`. Sample-free ([`Progress::steps`] stays 0).
///
/// The policy is any [`Policy`] over one state index and one action index whose θ is the
/// state-major `|S| × |A|` table (the layout every [`TabularSolve`] needs), e.g.
/// [`GibbsTabular`](nac_policy::GibbsTabular); for the Gibbs table with `α = 1` this is
/// natural policy iteration.
#[derive(Debug, Clone)]
pub struct TabularNatural<P> {
    params: TabularNaturalParams,
    policy: P,
    n_states: usize,
    n_actions: usize,
    theta: Vec<f64>,
    updates: usize,
}

impl<P: Policy> TabularNatural<P> {
    /// A learner starting from `policy` on `mdp`.
    ///
    /// Errors: invalid hyperparameters ([`TabularNaturalParams::validate`],
    /// [`AlgoError::InvalidHyperparameter`]); a policy that is not over one state index and
    /// one action index, over other states or actions than `mdp`, or whose θ is not the
    /// `|S| × |A|` table ([`AlgoError::DimensionMismatch`]).
    pub fn new(params: TabularNaturalParams, mdp: &DiscreteMdp, policy: P) -> Result<Self, AlgoError> {
        let (n_states, n_actions) = (mdp.n_states(), mdp.n_actions());
        params.validate(n_actions)?;
        let len = check_sizes(n_states, n_actions)?;
        check_policy(&policy)?;
        check_policy_sizes(&policy, n_states, n_actions, Against::Environment)?;
        check_dim("policy parameters (tabular layout |S|·|A|)", len, policy.num_params())?;
        let theta = policy.params().to_vec();
        Ok(Self { params, policy, n_states, n_actions, theta, updates: 0 })
    }

    /// The hyperparameters.
    pub fn params(&self) -> &TabularNaturalParams {
        &self.params
    }

    /// The current policy.
    pub fn policy(&self) -> &P {
        &self.policy
    }

    /// Consumes the learner, returning the policy.
    pub fn into_policy(self) -> P {
        self.policy
    }

    /// Updates made so far.
    pub fn updates(&self) -> usize {
        self.updates
    }
}

impl<P: Policy> Learner<DiscreteMdp> for TabularNatural<P> {
    type Policy = P;
    type Update = TabularNaturalUpdate;

    /// One exact step `θ ← θ + α w`, `w` the [`natural_gradient`] of the current policy
    /// (`max_steps` is irrelevant: no environment step is taken). Concludes nothing: the
    /// executor's budget (or its `min_step_norm` on `α‖w‖`) ends the run.
    ///
    /// Errors: an MDP of other sizes than at construction
    /// ([`AlgoError::DimensionMismatch`]); those of [`natural_gradient`] (a singular or
    /// ill-conditioned solve as the policy becomes nearly deterministic,
    /// [`AlgoError::Critic`]); a parameter vector the policy refuses ([`AlgoError::Policy`]).
    fn next_update<R: Rng + ?Sized>(
        &mut self,
        mdp: &DiscreteMdp,
        _rng: &mut R,
        _max_steps: usize,
    ) -> Result<Iteration<TabularNaturalUpdate>, AlgoError> {
        check_dim("MDP states (vs construction)", self.n_states, mdp.n_states())?;
        check_dim("MDP actions (vs construction)", self.n_actions, mdp.n_actions())?;
        let ng = natural_gradient(mdp, &self.policy, self.params.solve)?;
        let w_fisher_w = if self.params.step.needs_fisher() {
            quadratic_form(ng.fisher.as_slice(), &ng.w)
        } else {
            f64::NAN
        };
        let alpha = self.params.step.alpha(w_fisher_w);
        self.theta.copy_from_slice(self.policy.params());
        for (t, w) in self.theta.iter_mut().zip(&ng.w) {
            *t += alpha * w;
        }
        self.policy.set_params(&self.theta)?;
        self.updates += 1;
        Ok(Iteration::updated(TabularNaturalUpdate {
            update: self.updates,
            w_norm: nac_linalg::norm2(&ng.w),
            alpha,
            j: ng.evaluation.j,
            j_norm: ng.evaluation.j_norm,
            rank: ng.rank,
            condition: ng.condition,
        }))
    }

    /// `false`: sample-free, the executor asks for an update budget.
    fn samples_environment(&self) -> bool {
        false
    }

    /// `steps = 0` (sample-free), `updates` so far.
    fn progress(&self) -> Progress {
        Progress { steps: 0, updates: self.updates }
    }

    fn policy(&self) -> &P {
        &self.policy
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nac_policy::{EpsilonSoft, GibbsTabular};
    use proptest::prelude::*;
    use rand::RngExt;
    use rand_pcg::Pcg64;

    fn garnet(seed: u64, n: usize, m: usize, b: usize, gamma: f64) -> DiscreteMdp {
        DiscreteMdp::garnet(n, m, b, gamma, &mut Pcg64::new(seed as u128, 0xa11ce)).unwrap()
    }

    fn random_gibbs(seed: u64, n: usize, m: usize, scale: f64) -> GibbsTabular {
        let mut rng = Pcg64::new(seed as u128, 0xb0b);
        let theta: Vec<f64> = (0..n * m).map(|_| scale * (2.0 * rng.random::<f64>() - 1.0)).collect();
        GibbsTabular::new(n, m, &theta).unwrap()
    }

    fn case() -> impl Strategy<Value = (u64, usize, usize, usize, f64)> {
        (any::<u64>(), 2usize..8, 2usize..5, 0.5f64..0.95)
            .prop_flat_map(|(seed, n, m, g)| (Just(seed), Just(n), Just(m), 1..=n, Just(g)))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// **An identity of the solver**, not a measurement: `∇J_norm` is built from the
        /// oracle's advantage, and for the Gibbs table `∇J = F·A` holds for *any* table `A`,
        /// so `F⁺∇J` is `A` modulo a per-state constant whatever `A` is. This checks that the
        /// three null-space handlings solve that system to rounding (and how they pick the
        /// constant); the measured Section 4.1 claim compares *sampled* natural gradients with
        /// the oracle's advantage (`sec4.natural_gradient` of `cargo xtask reproduce`), and
        /// the finite-difference test below checks the gradient itself.
        #[test]
        fn identity_natural_gradient_solves_recover_the_advantage((seed, n, m, b, g) in case()) {
            let mdp = garnet(seed, n, m, b, g);
            let pi = random_gibbs(seed, n, m, 2.0);
            let reference = (seed % m as u64) as usize;
            let by_ref = natural_gradient(&mdp, &pi, TabularSolve::ReferenceAction(reference)).unwrap();
            let by_svd = natural_gradient(&mdp, &pi, TabularSolve::MinimumNorm { rcond: DEFAULT_RCOND }).unwrap();
            let by_greedy = natural_gradient(&mdp, &pi, TabularSolve::MostProbableReference).unwrap();
            let adv = &by_ref.evaluation.advantage;
            for ng in [&by_ref, &by_svd, &by_greedy] {
                for c in [Centering::Uniform, Centering::Policy(&ng.evaluation.policy)] {
                    let diff = max_abs_diff_modulo_state_constant(&ng.w, adv, m, c).unwrap();
                    prop_assert!(diff <= 1e-8, "{:?}: diff {diff:e}", ng.solve);
                }
            }
            // The representatives: w_{s,ref} = 0 exactly, so w = A − A(·, ref);
            // the minimum-norm rows sum to zero, so w = A − mean A.
            for s in 0..n {
                prop_assert_eq!(by_ref.w[s * m + reference], 0.0);
                let row_sum: f64 = by_svd.w[s * m..(s + 1) * m].iter().sum();
                prop_assert!(row_sum.abs() <= 1e-8, "row {s} sums to {row_sum:e}");
                for a in 0..m {
                    let want = adv[s * m + a] - adv[s * m + reference];
                    prop_assert!((by_ref.w[s * m + a] - want).abs() <= 1e-8);
                }
            }
            prop_assert_eq!(by_ref.rank, n * (m - 1));
            prop_assert_eq!(by_svd.rank, n * (m - 1));
        }

        /// The ε-soft policy over a Q-table: w = εA modulo a per-state constant (the step that
        /// SARSA's TD update approximates, Section 4.1).
        #[test]
        fn epsilon_soft_natural_gradient_is_epsilon_times_advantage(
            (seed, n, m, b, g) in case(), eps in 0.2f64..3.0,
        ) {
            let mdp = garnet(seed, n, m, b, g);
            let gibbs = random_gibbs(seed, n, m, 2.0);
            let q: Vec<f64> = gibbs.params().iter().map(|t| t * eps).collect();
            let pi = EpsilonSoft::new(n, m, &q, eps).unwrap();
            let ng = natural_gradient(&mdp, &pi, TabularSolve::ReferenceAction(0)).unwrap();
            let eps_adv: Vec<f64> = ng.evaluation.advantage.iter().map(|a| eps * a).collect();
            let diff = max_abs_diff_modulo_state_constant(&ng.w, &eps_adv, m, Centering::Uniform).unwrap();
            prop_assert!(diff <= 1e-8 * eps.max(1.0), "diff {diff:e}");
        }
    }

    /// `∇J_norm` against central differences of the oracle's `J_norm` (not `J`): this fixes
    /// the normalization (a gradient of the unnormalized `J` is off by `1/(1−γ)` = 10 here).
    #[test]
    fn gradient_matches_finite_differences_of_j_norm() {
        let (n, m) = (5, 3);
        let mdp = garnet(3, n, m, 3, 0.9);
        let pi = random_gibbs(4, n, m, 1.5);
        let eval = mdp.evaluate(&policy_table(&pi, n, m).unwrap()).unwrap();
        let grad = exact_gradient(&pi, &eval).unwrap();
        let h = 1e-6;
        let mut max_err: f64 = 0.0;
        let mut max_grad: f64 = 0.0;
        for k in 0..n * m {
            let mut theta = pi.params().to_vec();
            theta[k] += h;
            let jp = mdp
                .evaluate(&policy_table(&GibbsTabular::new(n, m, &theta).unwrap(), n, m).unwrap())
                .unwrap();
            theta[k] -= 2.0 * h;
            let jm = mdp
                .evaluate(&policy_table(&GibbsTabular::new(n, m, &theta).unwrap(), n, m).unwrap())
                .unwrap();
            let fd = (jp.j_norm - jm.j_norm) / (2.0 * h);
            max_err = max_err.max((fd - grad[k]).abs());
            max_grad = max_grad.max(grad[k].abs());
            // The Gibbs closed form d(s) π(a|s) A(s,a).
            let s = k / m;
            let closed = eval.state_distribution[s] * eval.policy[k] * eval.advantage[k];
            assert!((closed - grad[k]).abs() < 1e-14, "closed form at {k}");
        }
        // Central-difference error ~ h² |∂³J| + ε|J|/h ≈ 1e-10 here; the gradient is O(1e-2).
        assert!(max_grad > 1e-3, "a degenerate test case");
        assert!(max_err < 1e-8, "max error {max_err:e} (max |grad| {max_grad:e})");
    }

    /// The oracle's expected TD error of the true values is the advantage, hence the natural
    /// gradient: `E[δ | s, a] = A(s,a) = w_sa` modulo a per-state constant.
    #[test]
    fn expected_td_error_is_the_natural_gradient() {
        let (n, m) = (6, 3);
        let mdp = garnet(9, n, m, 2, 0.9);
        let pi = random_gibbs(10, n, m, 1.0);
        let ng = natural_gradient(&mdp, &pi, TabularSolve::MinimumNorm { rcond: DEFAULT_RCOND }).unwrap();
        let td = mdp.expected_td_error(&ng.evaluation.v).unwrap();
        let diff = max_abs_diff_modulo_state_constant(&td, &ng.w, m, Centering::Uniform).unwrap();
        assert!(diff < 1e-9, "{diff:e}");
        // … and a wrong value table gives a different expected TD error.
        let v: Vec<f64> = ng.evaluation.v.iter().enumerate().map(|(s, v)| v + 0.5 * s as f64).collect();
        let td = mdp.expected_td_error(&v).unwrap();
        assert!(max_abs_diff_modulo_state_constant(&td, &ng.w, m, Centering::Uniform).unwrap() > 0.1);
    }

    /// The all-action matrix has exactly one null direction per state, the per-state
    /// constant, and the gradient is orthogonal to it.
    #[test]
    fn fisher_null_space_is_the_per_state_constant() {
        let (n, m) = (4, 3);
        let mdp = garnet(21, n, m, 4, 0.8);
        let pi = random_gibbs(22, n, m, 1.0);
        let ng = natural_gradient(&mdp, &pi, TabularSolve::ReferenceAction(1)).unwrap();
        for s in 0..n {
            let mut ones = vec![0.0; n * m];
            ones[s * m..(s + 1) * m].fill(1.0);
            let f1 = ng.fisher.matvec(&ones).unwrap();
            assert!(f1.iter().all(|v| v.abs() < 1e-15));
            let g1: f64 = ng.gradient[s * m..(s + 1) * m].iter().sum();
            assert!(g1.abs() < 1e-15);
        }
        let eig = nac_linalg::symmetric_eigenvalues(&ng.fisher).unwrap();
        let small = eig.iter().filter(|e| e.abs() < 1e-12).count();
        assert_eq!(small, n, "eigenvalues {eig:?}");
    }

    /// An unreachable state (`d^π(s) = 0`) has a zero Fisher block: both solves refuse by
    /// name rather than return a silently truncated answer.
    #[test]
    fn unreachable_state_is_an_explicit_error() {
        // Chain of 3 with a 4th state nobody enters and μ0 on state 0.
        let mut p = vec![0.0; 4 * 2 * 4];
        for s in 0..4usize {
            p[(s * 2) * 4 + s.saturating_sub(1).min(2)] = 1.0;
            p[(s * 2 + 1) * 4 + (s + 1).min(2)] = 1.0;
        }
        let mdp =
            DiscreteMdp::new(4, 2, &p, &[0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.5, 0.5], &[1.0, 0.0, 0.0, 0.0], 0.9)
                .unwrap();
        let pi = GibbsTabular::uniform(4, 2).unwrap();
        let e = natural_gradient(&mdp, &pi, TabularSolve::ReferenceAction(0)).unwrap_err();
        assert!(matches!(e, AlgoError::Critic(LinalgError::Singular { .. })), "{e}");
        let e = natural_gradient(&mdp, &pi, TabularSolve::MinimumNorm { rcond: DEFAULT_RCOND }).unwrap_err();
        assert!(matches!(e, AlgoError::Critic(LinalgError::Singular { .. })), "{e}");
        assert!(e.to_string().contains("null direction"), "{e}");
    }

    #[test]
    fn invalid_arguments_are_typed() {
        let mdp = DiscreteMdp::two_state(0.9).unwrap();
        let pi = GibbsTabular::uniform(2, 2).unwrap();
        let e = natural_gradient(&mdp, &pi, TabularSolve::ReferenceAction(2)).unwrap_err();
        assert!(matches!(e, AlgoError::InvalidHyperparameter { name: "reference action", .. }));
        for rcond in [0.0, 1.0, f64::NAN] {
            let e = natural_gradient(&mdp, &pi, TabularSolve::MinimumNorm { rcond }).unwrap_err();
            assert!(matches!(e, AlgoError::InvalidHyperparameter { name: "rcond", .. }));
        }
        let wrong = GibbsTabular::uniform(3, 2).unwrap();
        assert!(natural_gradient(&mdp, &wrong, TabularSolve::ReferenceAction(0)).is_err());
        assert!(center_per_state(&[1.0, 2.0, 3.0], 2, Centering::Uniform).is_err());
        assert!(max_abs_diff_modulo_state_constant(&[1.0, 2.0], &[1.0], 2, Centering::Uniform).is_err());
        // Single-action MDP: nothing to learn, w = 0 by both methods.
        let one = DiscreteMdp::new(1, 1, &[1.0], &[1.0], &[1.0], 0.5).unwrap();
        let pi1 = GibbsTabular::uniform(1, 1).unwrap();
        for solve in [TabularSolve::ReferenceAction(0), TabularSolve::MinimumNorm { rcond: DEFAULT_RCOND }] {
            assert_eq!(natural_gradient(&one, &pi1, solve).unwrap().w, vec![0.0]);
        }
    }

    /// Undersized or swapped policies, a policy of another layout, bad state distributions
    /// and bad tables: typed errors, never an out-of-bounds panic, a `0/0` or a swallowed NaN.
    #[test]
    fn misfits_and_bad_tables_are_typed_errors() {
        let mdp = DiscreteMdp::garnet(3, 2, 2, 0.9, &mut Pcg64::new(1, 1)).unwrap();
        let small = GibbsTabular::uniform(2, 2).unwrap(); // fewer states than the MDP
        let swapped = GibbsTabular::uniform(2, 3).unwrap(); // |S|·|A| = 6 as well
        for pi in [&small, &swapped] {
            for solve in [
                TabularSolve::ReferenceAction(0),
                TabularSolve::MostProbableReference,
                TabularSolve::MinimumNorm { rcond: DEFAULT_RCOND },
            ] {
                let e = natural_gradient(&mdp, pi, solve).unwrap_err();
                assert!(matches!(e, AlgoError::DimensionMismatch { .. }), "{solve:?}: {e}");
            }
            assert!(matches!(policy_table(pi, 3, 2), Err(AlgoError::DimensionMismatch { .. })));
        }
        assert!(matches!(policy_table(&small, 0, 2), Err(AlgoError::InvalidHyperparameter { .. })));
        let e = all_action_matrix(&small, &[0.5, 0.3, 0.2]).unwrap_err();
        assert_eq!(
            e,
            AlgoError::DimensionMismatch {
                what: "state distribution length vs policy states |S|",
                expected: 2,
                found: 3
            }
        );
        assert!(matches!(all_action_matrix(&small, &[f64::NAN, 1.0]), Err(AlgoError::NonFinite { .. })));
        assert!(matches!(
            all_action_matrix(&small, &[-0.5, 1.5]),
            Err(AlgoError::InvalidHyperparameter { .. })
        ));
        let pi3 = GibbsTabular::uniform(3, 2).unwrap();
        let mut eval = mdp.evaluate(&policy_table(&pi3, 3, 2).unwrap()).unwrap();
        assert!(exact_gradient(&small, &eval).is_err());
        eval.state_distribution.pop();
        assert!(matches!(exact_gradient(&pi3, &eval), Err(AlgoError::Env(_))));
        // A policy whose θ is not the |S|·|A| table (one shared weight per action): the
        // minimum-norm branch refuses it as the reference branches do.
        let features = nac_policy::OneHotActionFeatures::new(nac_policy::ConstantBasis::new(1), 2).unwrap();
        let shared = nac_policy::GibbsLinear::zeros(features).unwrap();
        let e =
            natural_gradient(&mdp, &shared, TabularSolve::MinimumNorm { rcond: DEFAULT_RCOND }).unwrap_err();
        assert!(
            matches!(
                e,
                AlgoError::DimensionMismatch { what: "policy parameters (tabular layout |S|·|A|)", .. }
            ),
            "{e}"
        );
        // Tables: NaN is not swallowed, an all-zero policy row is not divided by, n_actions
        // = 0 is refused.
        let t = [1.0, 2.0, 3.0, 4.0];
        let e = max_abs_diff_modulo_state_constant(&t, &[1.0, f64::NAN, 3.0, 4.0], 2, Centering::Uniform);
        assert!(matches!(e, Err(AlgoError::NonFinite { .. })), "{e:?}");
        let e = center_per_state(&t, 2, Centering::Policy(&[0.5, 0.5, 0.0, 0.0])).unwrap_err();
        assert!(matches!(e, AlgoError::InvalidHyperparameter { name: "centering policy table", .. }), "{e}");
        let e = center_per_state(&t, 2, Centering::Policy(&[0.5, 0.5, f64::NAN, 1.0])).unwrap_err();
        assert!(matches!(e, AlgoError::NonFinite { .. }), "{e}");
        let e =
            max_abs_diff_modulo_state_constant(&[f64::MAX, -f64::MAX], &[0.0, 0.0], 2, Centering::Uniform);
        assert!(e.is_ok(), "{e:?}"); // the mean is 0: finite
        let e = center_per_state(&[f64::MAX, f64::MAX], 2, Centering::Uniform).unwrap_err();
        assert!(matches!(e, AlgoError::NonFinite { .. }), "{e}");
        assert!(matches!(greedy_actions(&t, 0), Err(AlgoError::DimensionMismatch { .. })));
        assert!(matches!(greedy_actions(&t, 3), Err(AlgoError::DimensionMismatch { .. })));
        assert!(matches!(greedy_actions(&[f64::NAN, 1.0], 2), Err(AlgoError::NonFinite { .. })));
        assert_eq!(greedy_actions(&[], 2).unwrap(), Vec::<usize>::new());
    }

    #[test]
    fn centering_removes_exactly_a_per_state_constant() {
        let t = [1.0, 2.0, 4.0, -1.0, 0.0, 1.0];
        let shifted = [11.0, 12.0, 14.0, -4.0, -3.0, -2.0];
        let pi = [0.2, 0.3, 0.5, 0.6, 0.2, 0.2];
        for c in [Centering::Uniform, Centering::Policy(&pi)] {
            assert!(max_abs_diff_modulo_state_constant(&t, &shifted, 3, c).unwrap() < 1e-14);
        }
        let not_shifted = [1.0, 2.0, 4.5, -1.0, 0.0, 1.0];
        assert!(max_abs_diff_modulo_state_constant(&t, &not_shifted, 3, Centering::Uniform).unwrap() > 0.3);
        let cp = center_per_state(&t, 3, Centering::Policy(&pi)).unwrap();
        assert!((0.2 * cp[0] + 0.3 * cp[1] + 0.5 * cp[2]).abs() < 1e-15);
        assert_eq!(greedy_actions(&t, 3).unwrap(), vec![2, 2]);
    }

    /// Relative gap to `J*` at which the natural-policy-iteration test stops. Tighter targets
    /// are out of reach of the *solve*, not of the iteration: as π becomes nearly
    /// deterministic the smallest non-null eigenvalues of `F` shrink like `d^π(s) π_min(s)`,
    /// and the reduced system passes `κ₁ = 10¹²` (where the kernel refuses it by name) at a
    /// gap of about 2·10⁻³ on RiverSwim (γ = 0.95) and 6·10⁻³ on the 8×4 GARNET below, for
    /// any step size α (both the gap and `π_min` shrink geometrically in α·iterations).
    const NPI_TARGET: f64 = 1e-2;

    /// Exact natural policy iteration θ ← θ + α w (Section 4.1 with an exact critic), the
    /// [`TabularNatural`] learner under the generic [`Executor`](crate::Executor): the return
    /// increases monotonically and reaches the oracle's optimum.
    ///
    /// The observer sees each update's `J_norm` of the policy before its step and stops the
    /// run once it is within the target; monotonicity makes the final policy (one step
    /// further) at least as good.
    #[test]
    fn natural_policy_iteration_converges_to_the_optimum() {
        use crate::learner::{Budget, Executor, Termination};
        let mdps = [
            ("two_state", DiscreteMdp::two_state(0.9).unwrap()),
            ("chain6", DiscreteMdp::chain(6, 0.9).unwrap()),
            ("riverswim", DiscreteMdp::riverswim(0.95).unwrap()),
            ("garnet 10x3", garnet(5, 10, 3, 3, 0.9)),
            ("garnet 8x4", garnet(6, 8, 4, 2, 0.95)),
        ];
        for (name, mdp) in mdps {
            let (n, m) = (mdp.n_states(), mdp.n_actions());
            let opt = mdp.optimal().unwrap();
            let pi = GibbsTabular::uniform(n, m).unwrap();
            let params = TabularNaturalParams {
                step: StepRule::Fixed { alpha: 1.0 },
                solve: TabularSolve::MostProbableReference,
            };
            let mut learner = TabularNatural::new(params, &mdp, pi).unwrap();
            let mut last = f64::NEG_INFINITY;
            let mut iterations = 0;
            let summary = Executor::new(Budget::updates(500))
                .observe_every(1, |_, u: &TabularNaturalUpdate| {
                    let (it, j) = (u.update - 1, u.j_norm);
                    assert!(j >= last - 1e-12, "{name}: J_norm decreased at iteration {it}: {last} -> {j}");
                    last = j;
                    iterations = it;
                    (opt.j_norm - j).abs() > NPI_TARGET * opt.j_norm.abs()
                })
                .run(&mut learner, &mdp, &mut Pcg64::new(0, 0));
            assert!(
                matches!(summary.reason, Termination::Stopped | Termination::UpdateBudget),
                "{summary:?}"
            );
            assert_eq!(summary.steps, 0, "sample-free");
            let gap = (opt.j_norm - last) / opt.j_norm.abs();
            assert!(gap <= NPI_TARGET, "{name}: relative gap {gap:e} after {iterations} iterations");
            let pi = learner.policy();
            let j_final = mdp.evaluate(&policy_table(pi, n, m).unwrap()).unwrap().j_norm;
            assert!(j_final >= last - 1e-12, "{name}: the last step lowered J_norm: {last} -> {j_final}");
            assert_eq!(greedy_actions(pi.params(), m).unwrap(), opt.actions, "{name}");
            eprintln!(
                "natural policy iteration on {name}: relative gap {gap:.2e} after {iterations} iterations"
            );
        }
    }

    /// The learner's update is the xtask loop's arithmetic: `θ.copy_from_slice(params)`,
    /// `θ += α w`, `set_params`, bit for bit, and its diagnostics are the evaluation's.
    #[test]
    fn tabular_natural_steps_exactly_theta_plus_alpha_w() {
        let (n, m) = (6, 3);
        let mdp = garnet(12, n, m, 2, 0.9);
        let start = random_gibbs(13, n, m, 0.5);
        for solve in [
            TabularSolve::ReferenceAction(1),
            TabularSolve::MostProbableReference,
            TabularSolve::MinimumNorm { rcond: DEFAULT_RCOND },
        ] {
            let alpha = 0.3;
            let mut manual = start.clone();
            let mut theta = manual.params().to_vec();
            let mut learner = TabularNatural::new(
                TabularNaturalParams { step: StepRule::Fixed { alpha }, solve },
                &mdp,
                start.clone(),
            )
            .unwrap();
            let mut rng = Pcg64::new(1, 1);
            for k in 1..=5 {
                let ng = natural_gradient(&mdp, &manual, solve).unwrap();
                theta.copy_from_slice(manual.params());
                for (t, w) in theta.iter_mut().zip(&ng.w) {
                    *t += alpha * w;
                }
                manual.set_params(&theta).unwrap();
                let it = learner.next_update(&mdp, &mut rng, usize::MAX).unwrap();
                assert_eq!(it.conclusion, None);
                let u = it.update.unwrap();
                assert_eq!(learner.policy().params(), manual.params(), "{solve:?} update {k}");
                assert_eq!(u.update, k);
                assert_eq!((u.j, u.j_norm), (ng.evaluation.j, ng.evaluation.j_norm));
                assert_eq!(u.w_norm, nac_linalg::norm2(&ng.w));
                assert_eq!(u.step_norm(), Some(alpha * u.w_norm));
                assert_eq!(u.estimated_j(), None, "exact, not estimated");
                assert_eq!((u.rank, u.condition), (ng.rank, ng.condition));
            }
            assert_eq!(learner.progress(), Progress { steps: 0, updates: 5 });
        }
    }

    /// Bad step sizes and solves are refused by field name, policies that do not fit by
    /// type, and an MDP of other sizes at the update.
    #[test]
    fn tabular_natural_checks_its_inputs() {
        let mdp = DiscreteMdp::two_state(0.9).unwrap();
        let pi = GibbsTabular::uniform(2, 2).unwrap();
        for (params, field) in [
            (TabularNaturalParams { step: StepRule::Fixed { alpha: 0.0 }, ..Default::default() }, "alpha"),
            (
                TabularNaturalParams { step: StepRule::Fixed { alpha: f64::NAN }, ..Default::default() },
                "alpha",
            ),
            (
                TabularNaturalParams { step: StepRule::KlBounded { epsilon: 0.0 }, ..Default::default() },
                "epsilon",
            ),
            (TabularNaturalParams { solve: TabularSolve::ReferenceAction(2), ..Default::default() }, "solve"),
            (
                TabularNaturalParams {
                    solve: TabularSolve::MinimumNorm { rcond: 1.0 },
                    ..Default::default()
                },
                "solve",
            ),
        ] {
            let e = TabularNatural::new(params, &mdp, pi.clone()).unwrap_err();
            assert!(matches!(e, AlgoError::InvalidHyperparameter { name, .. } if name == field), "{e}");
        }
        let e =
            TabularNatural::new(TabularNaturalParams::default(), &mdp, GibbsTabular::uniform(3, 2).unwrap())
                .unwrap_err();
        assert!(matches!(e, AlgoError::DimensionMismatch { .. }), "{e}");
        let features = nac_policy::OneHotActionFeatures::new(nac_policy::ConstantBasis::new(1), 2).unwrap();
        let shared = nac_policy::GibbsLinear::zeros(features).unwrap();
        let e = TabularNatural::new(TabularNaturalParams::default(), &mdp, shared).unwrap_err();
        assert!(matches!(e, AlgoError::DimensionMismatch { .. }), "{e}");
        let mut learner = TabularNatural::new(TabularNaturalParams::default(), &mdp, pi).unwrap();
        let big = DiscreteMdp::chain(3, 0.9).unwrap();
        let e = learner.next_update(&big, &mut Pcg64::new(1, 1), 1).unwrap_err();
        assert!(matches!(e, AlgoError::DimensionMismatch { expected: 2, found: 3, .. }), "{e}");
        assert_eq!(learner.progress().updates, 0);
    }

    /// The KL-bounded step (`α = sqrt(2ε / wᵀFw)`, Eq. 6's `F`) against the divergence it
    /// bounds, computed another way: the exact `Σ_s d^π(s) KL(π_old(·|s) ‖ π_new(·|s))`
    /// between the policy tables before and after the step. They agree to second order, so
    /// the relative error vanishes with ε (measured 1.9e-3, 1.7e-4, 1.3e-4 at ε = 1e-2,
    /// 1e-3, 1e-4; asserted below 2√ε, and at least 3× smaller at the smallest ε).
    #[test]
    fn kl_bounded_step_moves_the_policy_by_epsilon_in_kl() {
        let mdp = garnet(5, 6, 3, 3, 0.9);
        let (n, m) = (6, 3);
        let start = random_gibbs(7, n, m, 0.5);
        let mut errors = Vec::new();
        for epsilon in [1e-2, 1e-3, 1e-4] {
            let params = TabularNaturalParams {
                step: StepRule::KlBounded { epsilon },
                solve: TabularSolve::MinimumNorm { rcond: DEFAULT_RCOND },
            };
            let mut l = TabularNatural::new(params, &mdp, start.clone()).unwrap();
            let before = policy_table(&start, n, m).unwrap();
            let d = mdp.evaluate(&before).unwrap().state_distribution;
            let u = l.next_update(&mdp, &mut Pcg64::new(0, 0), 0).unwrap().update.unwrap();
            let after = policy_table(l.policy(), n, m).unwrap();
            let kl: f64 = (0..n)
                .map(|s| {
                    d[s] * (0..m)
                        .map(|a| before[s * m + a] * (before[s * m + a] / after[s * m + a]).ln())
                        .sum::<f64>()
                })
                .sum();
            let rel = (kl - epsilon).abs() / epsilon;
            assert!(u.alpha > 0.0 && rel < 2.0 * epsilon.sqrt(), "ε = {epsilon}: KL {kl} (rel {rel})");
            errors.push(rel);
        }
        eprintln!("KL-bounded step: relative errors {errors:?} at ε = 1e-2, 1e-3, 1e-4");
        assert!(errors[0] / errors[2] > 3.0, "no second-order agreement: {errors:?}");
    }
}
