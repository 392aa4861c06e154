//! Fig. 2: NAC against the true vanilla gradient on the Peters 2003 cart-pole.
//!
//! Both methods start from the same random initial policies (spec: `K = K*(1 + U(−½, ½))`
//! per component, redrawn until discounted-stable; `σ₀ ~ U(0.5, 1)`; `σ = 0.1 + 1/(1+e^η)`).
//! NAC learns from noise-free simulated transitions (the truncating reset when the pole
//! leaves `|θ| ≤ π/6` or the cart `|x| ≤ 1.5`). The vanilla baseline ascends the exact
//! gradient of the unnormalized `J` from the LQR oracle. Its learning rate is judged by the
//! rule NAC is judged by: the largest rate at which at least NAC's success fraction of the
//! initial policies reaches 1% of `J*` within vanilla's update budget, bracketed on a fixed
//! grid and then bisected to 2% relative width ([`bisect_rate`]). Vanilla is updated once per
//! NAC actor update: its step count at its `i`-th update is NAC's at NAC's `i`-th update,
//! continued at NAC's mean steps per update after NAC's run ends ([`vanilla_steps`]).
//!
//! Nothing here becomes a NaN: an oracle refusal, a NAC run without an update (whose
//! vanilla step count is undefined) or a NaN in a median is a [`Fig2Error`], listed in the
//! claim's `typed_failures`, and any of them fails the claim.

use super::output::{Csv, PlotSpec, Scale, Series, fmt_num, write_line_plot};
use super::{Claim, ClaimKind, Experiment, ExperimentOutput, Options, median_opt, progress, rng_for};
use nac_algo::{
    AscentKind, Budget, ConvergenceTest, CriticSolver, ExactAscent, ExactAscentParams, ExactAscentUpdate,
    Executor, Nac, NacParams, NacUpdate, Pcg64, StepRule, Termination,
};
use nac_env::{CartPoleLinear, Lqr};
use nac_linalg::Matrix;
use nac_policy::{LinearGaussian, QuadraticBasis, SigmaParam};
use rand::RngExt;
use rayon::prelude::*;
use serde_json::json;
use std::path::Path;

/// NC-2008's published optimal gain.
pub const PUBLISHED_GAIN: [f64; 4] = [5.71, 11.3, -82.1, -21.6];
/// NC-2008: NAC converges within 10 minutes of simulated time at 60 Hz.
pub const NAC_STEP_TARGET: usize = 36_000;
/// The learning-rate grid that brackets the vanilla baseline's rate (on the unnormalized
/// `J`) before the bisection.
pub const VANILLA_RATE_GRID: [f64; 9] = [0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0];
/// A vanilla run whose parameter step `‖Δθ‖` falls below this has converged (its `J` then
/// differs from its limit by far less than the plots resolve); it stops there and its
/// curve holds its last `J` (before, every run went on to the update budget, most of the
/// experiment's time).
pub const CONVERGED_STEP_NORM: f64 = 1e-9;
/// The bisection of the vanilla rate stops when `(hi − lo)/lo ≤` this.
pub const RATE_RELATIVE_WIDTH: f64 = 0.02;

/// Why a Fig. 2 number could not be computed. Each one fails the claim (it is listed in the
/// claim's `typed_failures`); none is turned into a NaN or counted as a success.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Fig2Error {
    /// NAC made no actor update, so vanilla's step count (NAC's steps per update) is undefined.
    #[error("NAC made no actor update: vanilla's step count at update {update} is undefined")]
    NoNacUpdate {
        /// The vanilla update whose step count was asked for.
        update: usize,
    },
    /// The LQR oracle refused a policy (other than by reporting it unstable, `J = −∞`).
    #[error("the LQR oracle failed on {what}: {message}")]
    Oracle {
        /// Whose policy.
        what: String,
        /// The oracle's error.
        message: String,
    },
    /// A median over a sample that contains NaN.
    #[error("the median of {what} is undefined: the sample contains NaN")]
    NanInMedian {
        /// Which sample.
        what: &'static str,
    },
    /// The rate search found no rate that passes.
    #[error("no vanilla learning rate on the grid {grid:?} passes the success rule")]
    NoPassingRate {
        /// The grid tried.
        grid: Vec<f64>,
    },
}

struct Settings {
    n_policies: usize,
    nac_step_budget: usize,
    min_samples: usize,
    restart: f64,
    vanilla_updates: usize,
}

/// One initial policy: gain and σ.
#[derive(Debug, Clone)]
pub struct InitialPolicy {
    /// The gain `K` (1 × 4).
    pub k: Vec<f64>,
    /// The exploration σ.
    pub sigma: f64,
}

/// Draws the spec's initial policies, rejecting gains that are not discounted-stable.
pub fn initial_policies(lqr: &Lqr, k_star: &[f64], n: usize, seed: u64) -> Vec<InitialPolicy> {
    let mut rng = rng_for(seed, "fig2-initial-policies", 0);
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let k: Vec<f64> = k_star.iter().map(|&ks| ks * (1.0 + rng.random_range(-0.5..0.5))).collect();
        let sigma = rng.random_range(0.5..1.0);
        let km = Matrix::from_row_major(1, 4, k.clone()).expect("1x4");
        if lqr.scaled_radius(&km).is_ok_and(|r| r < 1.0) {
            out.push(InitialPolicy { k, sigma });
        }
    }
    out
}

fn policy_of(p: &InitialPolicy) -> Result<LinearGaussian, String> {
    LinearGaussian::new(4, 1, &p.k, &[p.sigma], SigmaParam::nc2008()).map_err(|e| e.to_string())
}

/// The oracle's `J` of `policy` (`−∞` when it is not discounted-stable); an oracle refusal
/// is a [`Fig2Error::Oracle`], never a NaN.
fn j_of(lqr: &Lqr, policy: &LinearGaussian, what: &str) -> Result<f64, Fig2Error> {
    let oracle = |message: String| Fig2Error::Oracle { what: what.to_string(), message };
    let k = Matrix::from_row_major(1, 4, policy.gain().to_vec()).map_err(|e| oracle(e.to_string()))?;
    let j = lqr.expected_return(&k, &[policy.sigma(0)]).map_err(|e| oracle(e.to_string()))?;
    if j.is_nan() {
        return Err(oracle("J is NaN".into()));
    }
    Ok(j)
}

/// The window test of the noisy extension's second NAC run: `h` and the minimum samples.
pub const WINDOW_H: usize = 50;
/// Minimum samples of the window run (the window then decides when to update).
pub const WINDOW_MIN_SAMPLES: usize = 200;

/// The NAC hyperparameters of this experiment, with its actor-update rule (NC-2008's
/// one-step angle test, or the window test of the noisy extension).
pub fn nac_config_with(convergence: ConvergenceTest) -> NacParams {
    NacParams {
        step: StepRule::Fixed { alpha: 30.0 },
        beta: 0.0,
        lambda: 0.0,
        solver: CriticSolver::Exact { ridge: 0.0 },
        convergence,
        rebuild_every: 0,
        max_state_norm: 1e6,
        max_condition: f64::INFINITY,
        advantage_residuals: true,
    }
}

/// A learning curve: `(update, steps, J)` after each update.
type Curve = Vec<(usize, usize, f64)>;

struct NacRun {
    curve: Curve,
    reached: Option<usize>,
    reason: String,
    /// An oracle failure that stopped the run (the claim then fails).
    failure: Option<Fig2Error>,
}

fn run_nac(
    env: &CartPoleLinear,
    p: &InitialPolicy,
    s: &Settings,
    convergence: ConvergenceTest,
    target: f64,
    seed: u64,
    tag: &str,
    i: usize,
) -> Result<NacRun, String> {
    let lqr = env.lqr().clone();
    let basis = QuadraticBasis::new(4, 0.1).map_err(|e| e.to_string())?;
    // the noisy extension restarts with probability 1 − γ (a truncation), which the spec's
    // prototype found to help under noise; the paper's noise-free setting does not restart
    let env = nac_env::Restarting::new(env.clone(), s.restart).map_err(|e| e.to_string())?;
    let mut nac =
        Nac::new(nac_config_with(convergence), &env, policy_of(p)?, basis).map_err(|e| e.to_string())?;
    let mut rng = rng_for(seed, tag, i as u64);
    let what = format!("NAC policy {i}");
    let mut curve = vec![(0, 0, j_of(&lqr, nac.policy(), &what).map_err(|e| e.to_string())?)];
    let mut reached = None;
    let mut failure = None;
    let summary = Executor::new(Budget::steps(s.nac_step_budget))
        .observe_every(1, |n: &Nac<LinearGaussian, QuadraticBasis>, d: &NacUpdate| {
            let j = match j_of(&lqr, n.policy(), &what) {
                Ok(j) => j,
                Err(e) => {
                    failure = Some(e);
                    return false;
                }
            };
            curve.push((d.update, d.step, j));
            if reached.is_none() && j >= target {
                reached = Some(d.step);
            }
            // keep learning for the whole budget, so the curves show where NAC settles
            true
        })
        .run(&mut nac, &env, &mut rng);
    let reason = match (&failure, summary.reason) {
        (Some(e), _) => e.to_string(),
        (None, Termination::Stopped | Termination::StepBudget) => "ok".to_string(),
        (None, other) => format!("{other:?}"),
    };
    Ok(NacRun { curve, reached, reason, failure })
}

/// One vanilla learner: exact gradient ascent, advanced in blocks.
struct VanillaRun<'a> {
    lqr: &'a Lqr,
    asc: ExactAscent,
    budget: usize,
    curve: Vec<(usize, f64)>,
    reached_update: Option<usize>,
    diverged: bool,
    /// Stop at the first update that reaches the target (the rate trials need no more).
    stop_at_target: bool,
    /// The run converged (a step below [`CONVERGED_STEP_NORM`]); its curve holds its last `J`.
    converged: bool,
    /// An oracle failure (the claim then fails).
    failure: Option<Fig2Error>,
}

impl<'a> VanillaRun<'a> {
    fn new(
        lqr: &'a Lqr,
        p: &InitialPolicy,
        rate: f64,
        max_updates: usize,
        stop_at_target: bool,
    ) -> Result<Self, String> {
        let mut params = ExactAscentParams::new(AscentKind::Vanilla, rate);
        params.normalized = false;
        let mut asc = ExactAscent::new(params, lqr, policy_of(p)?).map_err(|e| e.to_string())?;
        let j0 = asc.expected_return(lqr).map_err(|e| e.to_string())?;
        Ok(Self {
            lqr,
            asc,
            budget: max_updates,
            curve: vec![(0, j0)],
            reached_update: None,
            diverged: false,
            stop_at_target,
            converged: false,
            failure: None,
        })
    }

    /// Whether the run can make no further progress (diverged, failed, reached the target
    /// when asked to stop there, or at its budget).
    fn finished(&self) -> bool {
        self.diverged
            || self.converged
            || self.failure.is_some()
            || (self.stop_at_target && self.reached_update.is_some())
            || self.asc.updates() >= self.budget
    }

    /// Advances up to `block` updates through the library's executor (stopping at a
    /// divergence, the budget, or — when asked — the target).
    fn advance(&mut self, block: usize, target: f64) {
        if self.finished() {
            return;
        }
        let limit = (self.asc.updates() + block).min(self.budget);
        let stop_at_target = self.stop_at_target;
        let (curve, reached) = (&mut self.curve, &mut self.reached_update);
        let summary = Executor::new(Budget::updates(limit).with_min_step_norm(CONVERGED_STEP_NORM))
            .observe_every(1, |_: &ExactAscent, info: &ExactAscentUpdate| {
                let u = info.update;
                // keep the CSV small: every update up to 100, then about 100 per decade
                let first_reach = reached.is_none() && info.j >= target;
                if u <= 100 || u.is_multiple_of((u / 100).max(1)) || first_reach {
                    curve.push((u, info.j));
                }
                if first_reach {
                    *reached = Some(u);
                }
                !(stop_at_target && first_reach)
            })
            // the exact learner draws no random number
            .run(&mut self.asc, self.lqr, &mut Pcg64::new(0, 0));
        match summary.reason {
            Termination::Diverged(_) => self.diverged = true,
            Termination::Converged => {
                self.converged = true;
                // the converged point closes the curve
                if self.curve.last().map(|c| c.0) != Some(self.asc.updates())
                    && let Ok(j) = self.asc.expected_return(self.lqr)
                {
                    self.curve.push((self.asc.updates(), j));
                }
            }
            Termination::Error(e) => {
                self.failure =
                    Some(Fig2Error::Oracle { what: "vanilla ascent".into(), message: e.to_string() })
            }
            _ => {}
        }
    }
}

/// How one initial policy fared at one vanilla rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VanillaOutcome {
    /// Reached the target at this update.
    Reached(usize),
    /// Left the stable set (or the oracle refused it) before reaching the target.
    Failed,
    /// Neither within the update budget.
    Budget,
}

/// One trial of the rate search: every policy at one rate.
#[derive(Debug, Clone, PartialEq)]
pub struct VanillaTrial {
    /// The rate tried.
    pub rate: f64,
    /// Per policy, in policy order.
    pub outcomes: Vec<VanillaOutcome>,
    /// Policies that had to reach the target for the rate to pass.
    pub required: usize,
    /// Whether at least `required` policies reached the target within the budget.
    pub pass: bool,
    /// Whether the trial stopped as soon as its verdict was certain (then `Budget` entries
    /// may be runs that were cut short).
    pub decided_early: bool,
}

impl VanillaTrial {
    /// Policies that reached the target.
    pub fn reached(&self) -> usize {
        self.outcomes.iter().filter(|o| matches!(o, VanillaOutcome::Reached(_))).count()
    }

    /// Policies that diverged.
    pub fn failed(&self) -> usize {
        self.outcomes.iter().filter(|o| **o == VanillaOutcome::Failed).count()
    }

    fn evidence(&self) -> serde_json::Value {
        json!({ "rate": self.rate, "pass": self.pass, "reached": self.reached(), "diverged": self.failed(),
                "required": self.required, "policies": self.outcomes.len(), "decided_early": self.decided_early })
    }
}

/// Runs every initial policy at `rate` (in lockstep blocks, in parallel), each until it
/// reaches the target, diverges or exhausts `budget` updates. With `early` the trial stops
/// as soon as the verdict "at least `required` reach the target" is certain.
fn vanilla_trial(
    lqr: &Lqr,
    policies: &[InitialPolicy],
    rate: f64,
    budget: usize,
    target: f64,
    required: usize,
    early: bool,
    tag: &str,
) -> Result<VanillaTrial, String> {
    let mut runs: Vec<VanillaRun<'_>> =
        policies.iter().map(|p| VanillaRun::new(lqr, p, rate, budget, true)).collect::<Result<_, _>>()?;
    let block = 500;
    let pb = progress(budget.div_ceil(block), &format!("{tag} trial {rate:.4}"));
    let mut decided_early = false;
    while !runs.iter().all(VanillaRun::finished) {
        runs.par_iter_mut().for_each(|r| r.advance(block, target));
        pb.inc(1);
        let reached = runs.iter().filter(|r| r.reached_update.is_some()).count();
        let open = runs.iter().filter(|r| !r.finished()).count();
        if early && (reached >= required || reached + open < required) && open > 0 {
            decided_early = true;
            break;
        }
    }
    pb.finish_and_clear();
    let outcomes: Vec<VanillaOutcome> = runs
        .iter()
        .map(|r| match (r.reached_update, r.diverged || r.failure.is_some()) {
            (Some(u), _) => VanillaOutcome::Reached(u),
            (None, true) => VanillaOutcome::Failed,
            (None, false) => VanillaOutcome::Budget,
        })
        .collect();
    let reached = outcomes.iter().filter(|o| matches!(o, VanillaOutcome::Reached(_))).count();
    Ok(VanillaTrial { rate, outcomes, required, pass: reached >= required, decided_early })
}

/// The result of [`bisect_rate`].
#[derive(Debug, Clone, PartialEq)]
pub struct RateSearch {
    /// The largest rate found to pass (`lo` of the final bracket).
    pub rate: f64,
    /// The smallest rate found to fail (`hi` of the final bracket); `None` when the largest
    /// grid rate passes (the rate is then not bracketed from above).
    pub first_failing: Option<f64>,
    /// Every rate tried and its verdict, in order.
    pub trials: Vec<(f64, bool)>,
}

/// The largest rate that passes `trial`, assuming a pass is monotone in the rate (every
/// rate below a passing one passes): the grid is tried from its largest rate down until one
/// passes, which brackets the answer between it and the grid rate above; the bracket is then
/// bisected at its geometric midpoint until `(hi − lo)/lo ≤ rel_width`.
///
/// Errors: an empty grid, a rate that is not finite and positive or a `rel_width` that is
/// not positive (`Fig2Error::NoPassingRate` with the grid); no passing rate on the grid;
/// the first error of `trial`.
pub fn bisect_rate<F>(grid: &[f64], rel_width: f64, mut trial: F) -> Result<RateSearch, Fig2Error>
where
    F: FnMut(f64) -> Result<bool, Fig2Error>,
{
    let mut rates = grid.to_vec();
    if rates.is_empty()
        || rates.iter().any(|r| !(r.is_finite() && *r > 0.0))
        || rel_width.is_nan()
        || rel_width <= 0.0
    {
        return Err(Fig2Error::NoPassingRate { grid: grid.to_vec() });
    }
    rates.sort_by(|a, b| b.total_cmp(a));
    rates.dedup();
    let mut trials = Vec::new();
    let mut hi = None;
    let mut lo = None;
    for &r in &rates {
        let pass = trial(r)?;
        trials.push((r, pass));
        if pass {
            lo = Some(r);
            break;
        }
        hi = Some(r);
    }
    let Some(mut lo) = lo else { return Err(Fig2Error::NoPassingRate { grid: grid.to_vec() }) };
    if let Some(mut h) = hi {
        while (h - lo) / lo > rel_width {
            let mid = (lo * h).sqrt();
            let pass = trial(mid)?;
            trials.push((mid, pass));
            if pass {
                lo = mid;
            } else {
                h = mid;
            }
        }
        hi = Some(h);
    }
    Ok(RateSearch { rate: lo, first_failing: hi, trials })
}

/// The pass rule of `fig2.nac_vs_vanilla` (given the full number of policies): no typed
/// failure, NAC's median within [`NAC_STEP_TARGET`] steps, at least 95% of NAC's runs within
/// it, and vanilla's median at least 5× NAC's — where a vanilla median beyond the budget
/// (`None`) counts only if the median step count at the budget (`van_bound`) is itself at
/// least 5× NAC's.
///
/// `require_ratio` is false in the quick run only: with a dozen policies the success rule
/// locates a larger vanilla rate than with 100 (fewer chances to diverge), so the ratio of
/// a quick run says nothing about the paper's claim; it is still reported.
pub fn judge(
    nac_median: Option<f64>,
    van_median: Option<f64>,
    van_bound: Option<f64>,
    nac_success: f64,
    failures: &[String],
    require_ratio: bool,
) -> bool {
    let Some(nac) = nac_median else { return false };
    let ratio_ok = !require_ratio
        || match van_median {
            Some(v) => v >= 5.0 * nac,
            None => van_bound.is_some_and(|b| b >= 5.0 * nac),
        };
    failures.is_empty() && nac <= NAC_STEP_TARGET as f64 && nac_success >= 0.95 && ratio_ok
}

/// Vanilla's step count at its `u`-th update (see the module docs): NAC's step count at
/// NAC's `u`-th update while NAC made that many, then continued at NAC's mean steps per
/// update.
///
/// Errors: [`Fig2Error::NoNacUpdate`] when NAC made no update (the curve holds only the
/// initial policy, or nothing), since there is no step count per update to borrow.
pub fn vanilla_steps(nac_curve: &[(usize, usize, f64)], u: usize) -> Result<f64, Fig2Error> {
    let n = nac_curve.len().saturating_sub(1); // entry 0 is the initial policy
    if n == 0 {
        return Err(Fig2Error::NoNacUpdate { update: u });
    }
    if u <= n {
        return Ok(nac_curve[u].1 as f64);
    }
    let last = nac_curve[n].1 as f64;
    Ok(last + (u - n) as f64 * last / n as f64)
}

/// Runs Fig. 2 (`noise = false`) or its noisy extension (`noise = true`).
pub fn run(opts: &Options, dir: &Path, noise: bool) -> Result<ExperimentOutput, String> {
    let tag = if noise { "fig2noise" } else { "fig2" };
    let env = if noise {
        CartPoleLinear::peters2003().with_noise_sd(0.001).map_err(|e| e.to_string())?
    } else {
        CartPoleLinear::peters2003()
    };
    let lqr = env.lqr().clone();
    let opt = lqr.optimal().map_err(|e| e.to_string())?;
    let k_star = opt.k.as_slice().to_vec();
    let target = opt.j - 0.01 * opt.j.abs();
    let restart = if noise { 1.0 - lqr.gamma() } else { 0.0 };
    let s = match (opts.quick, noise) {
        (false, false) => Settings {
            n_policies: 100,
            nac_step_budget: 100_000,
            min_samples: 200,
            restart,
            vanilla_updates: 60_000,
        },
        (false, true) => Settings {
            n_policies: 100,
            nac_step_budget: 200_000,
            min_samples: 1_000,
            restart,
            vanilla_updates: 60_000,
        },
        (true, false) => Settings {
            n_policies: 12,
            nac_step_budget: 40_000,
            min_samples: 200,
            restart,
            vanilla_updates: 3_000,
        },
        (true, true) => Settings {
            n_policies: 6,
            nac_step_budget: 60_000,
            min_samples: 1_000,
            restart,
            vanilla_updates: 1_000,
        },
    };
    let policies = initial_policies(&lqr, &k_star, s.n_policies, opts.seed);

    // NAC, one independent stream per initial policy
    let pb = progress(policies.len(), &format!("{tag} NAC"));
    let nac_runs: Vec<NacRun> = policies
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let r = run_nac(
                &env,
                p,
                &s,
                ConvergenceTest::nc2008(s.min_samples),
                target,
                opts.seed,
                &format!("{tag}-nac"),
                i,
            );
            pb.inc(1);
            r
        })
        .collect::<Result<_, _>>()?;
    pb.finish_and_clear();

    // the noisy extension also runs the poster's window test (h > 0), which then decides
    // when to update, on the first `window_policies` policies
    let window_policies = if noise { if opts.quick { 3 } else { 100 } } else { 0 };
    let window = ConvergenceTest::Window {
        epsilon: std::f64::consts::PI / 180.0,
        h: WINDOW_H,
        min_samples: WINDOW_MIN_SAMPLES,
    };
    let pb = progress(window_policies, &format!("{tag} NAC window"));
    let window_runs: Vec<NacRun> = policies[..window_policies]
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let r = run_nac(&env, p, &s, window, target, opts.seed, &format!("{tag}-nac-window"), i);
            pb.inc(1);
            r
        })
        .collect::<Result<_, _>>()?;
    pb.finish_and_clear();

    // NAC's success rule, which the vanilla rate is judged by
    let n = policies.len();
    let nac_success_count =
        nac_runs.iter().filter(|r| r.reached.is_some_and(|x| x <= NAC_STEP_TARGET)).count();
    let mut failures: Vec<String> = nac_runs
        .iter()
        .enumerate()
        .filter_map(|(i, r)| r.failure.as_ref().map(|e| format!("policy {i}: {e}")))
        .collect();
    failures.extend(
        window_runs
            .iter()
            .enumerate()
            .filter_map(|(i, r)| r.failure.as_ref().map(|e| format!("window run {i}: {e}"))),
    );

    // the vanilla rate: bracketed on the grid, then bisected, each trial judged by NAC's rule
    let mut trials: Vec<VanillaTrial> = Vec::new();
    let search = bisect_rate(&VANILLA_RATE_GRID, RATE_RELATIVE_WIDTH, |rate| {
        let t = vanilla_trial(&lqr, &policies, rate, s.vanilla_updates, target, nac_success_count, true, tag)
            .map_err(|message| Fig2Error::Oracle {
                what: format!("vanilla trial at rate {rate}"),
                message,
            })?;
        let pass = t.pass;
        trials.push(t);
        Ok(pass)
    })
    .map_err(|e| e.to_string())?;
    let rate = search.rate;
    // the ratio at the first failing rate: that trial run to the end (no early verdict)
    let failing_trial = match search.first_failing {
        Some(hi) => Some(vanilla_trial(
            &lqr,
            &policies,
            hi,
            s.vanilla_updates,
            target,
            nac_success_count,
            false,
            tag,
        )?),
        None => None,
    };
    // the baseline curves: every policy at the found rate for the whole budget
    let mut vanilla_runs: Vec<VanillaRun<'_>> = policies
        .iter()
        .map(|p| VanillaRun::new(&lqr, p, rate, s.vanilla_updates, false))
        .collect::<Result<_, _>>()?;
    let block = 500;
    let pb = progress(s.vanilla_updates.div_ceil(block), &format!("{tag} vanilla {rate:.4}"));
    while !vanilla_runs.iter().all(VanillaRun::finished) {
        vanilla_runs.par_iter_mut().for_each(|r| r.advance(block, target));
        pb.inc(1);
    }
    pb.finish_and_clear();
    failures.extend(
        vanilla_runs
            .iter()
            .enumerate()
            .filter_map(|(i, r)| r.failure.as_ref().map(|e| format!("vanilla policy {i}: {e}"))),
    );

    // tables
    let mut nac_csv = Csv::new(&["policy", "update", "steps", "J", "J_over_Jstar"]);
    let mut van_csv = Csv::new(&["policy", "update", "steps", "J", "J_over_Jstar"]);
    let mut per = Csv::new(&[
        "policy",
        "k0",
        "k1",
        "k2",
        "k3",
        "sigma0",
        "J0",
        "nac_steps_to_1pct",
        "vanilla_updates_to_1pct",
        "vanilla_steps_to_1pct",
        "nac_end",
    ]);
    let mut nac_steps = Vec::new();
    let mut van_steps = Vec::new();
    // vanilla's step count, with a typed failure recorded (and the entry left empty)
    let steps_or_record =
        |i: usize, curve: &Curve, u: usize, failures: &mut Vec<String>| match vanilla_steps(curve, u) {
            Ok(v) => Some(v),
            Err(e) => {
                let msg = format!("policy {i}: {e}");
                if !failures.contains(&msg) {
                    failures.push(msg);
                }
                None
            }
        };
    for (i, ((p, nr), vr)) in policies.iter().zip(&nac_runs).zip(&vanilla_runs).enumerate() {
        for &(u, st, j) in &nr.curve {
            nac_csv.row(&[i.to_string(), u.to_string(), st.to_string(), fmt_num(j), fmt_num(j / opt.j)]);
        }
        for &(u, j) in &vr.curve {
            let st = steps_or_record(i, &nr.curve, u, &mut failures);
            van_csv.row(&[
                i.to_string(),
                u.to_string(),
                st.map_or("".into(), fmt_num),
                fmt_num(j),
                fmt_num(j / opt.j),
            ]);
        }
        let vs = vr.reached_update.and_then(|u| steps_or_record(i, &nr.curve, u, &mut failures));
        nac_steps.push(nr.reached.map(|x| x as f64));
        van_steps.push(vs);
        per.row(&[
            i.to_string(),
            fmt_num(p.k[0]),
            fmt_num(p.k[1]),
            fmt_num(p.k[2]),
            fmt_num(p.k[3]),
            fmt_num(p.sigma),
            fmt_num(nr.curve[0].2),
            nr.reached.map_or("".into(), |x| x.to_string()),
            vr.reached_update.map_or("".into(), |x| x.to_string()),
            vs.map_or("".into(), fmt_num),
            nr.reason.clone(),
        ]);
    }
    // vanilla's steps to the target at the first failing rate, and its lower bound at the
    // budget for policies that never reach it (for a median beyond the budget)
    let failing_steps: Option<Vec<Option<f64>>> = failing_trial.as_ref().map(|t| {
        t.outcomes
            .iter()
            .zip(&nac_runs)
            .enumerate()
            .map(|(i, (o, nr))| match o {
                VanillaOutcome::Reached(u) => steps_or_record(i, &nr.curve, *u, &mut failures),
                _ => None,
            })
            .collect()
    });
    let budget_steps: Vec<Option<f64>> = nac_runs
        .iter()
        .enumerate()
        .map(|(i, nr)| steps_or_record(i, &nr.curve, s.vanilla_updates, &mut failures))
        .collect();
    nac_csv.write(&dir.join("nac_curves.csv"))?;
    van_csv.write(&dir.join("vanilla_curves.csv"))?;
    per.write(&dir.join("per_policy.csv"))?;

    // median curves over policies, by update and by simulated time
    let median_curve = |curves: Vec<Vec<(f64, f64)>>, grid: &[f64]| -> Vec<(f64, f64)> {
        grid.iter()
            .map(|&x| {
                let mut ys: Vec<f64> = curves
                    .iter()
                    .filter_map(|c| c.iter().take_while(|p| p.0 <= x).last().map(|p| p.1))
                    .collect();
                ys.sort_by(f64::total_cmp);
                (x, if ys.is_empty() { f64::NAN } else { ys[ys.len() / 2] })
            })
            .collect()
    };
    let rel = |j: f64| if j.is_finite() { j / opt.j - 1.0 } else { f64::NAN };
    let max_u = vanilla_runs.iter().map(|v| v.curve.last().map_or(0, |c| c.0)).max().unwrap_or(1).max(1);
    let ugrid: Vec<f64> = (0..=200).map(|i| (max_u as f64).powf(i as f64 / 200.0)).collect();
    let nac_by_u = median_curve(
        nac_runs.iter().map(|r| r.curve.iter().map(|&(u, _, j)| (u as f64, rel(j))).collect()).collect(),
        &ugrid,
    );
    let van_by_u = median_curve(
        vanilla_runs.iter().map(|r| r.curve.iter().map(|&(u, j)| (u as f64, rel(j))).collect()).collect(),
        &ugrid,
    );
    let spec = PlotSpec {
        title: "Cart-pole: median (J/J* − 1) over initial policies, by update",
        x_label: "actor updates",
        y_label: "J/J* − 1 (relative excess cost)",
        x_scale: Scale::Log,
        y_scale: Scale::Log,
    };
    write_line_plot(
        &dir.join("by_update.svg"),
        &spec,
        &[
            Series { name: "NAC".into(), points: nac_by_u, color: 0 },
            Series { name: format!("true vanilla gradient (rate {rate})"), points: van_by_u, color: 1 },
        ],
    )?;
    let max_t = vanilla_runs
        .iter()
        .zip(&nac_runs)
        .map(|(v, n)| v.curve.last().and_then(|c| vanilla_steps(&n.curve, c.0).ok()).unwrap_or(0.0))
        .fold(1.0, f64::max);
    let tgrid: Vec<f64> = (0..=200).map(|i| (60.0 * max_t.max(60.0) / 60.0).powf(i as f64 / 200.0)).collect();
    let secs = |steps: f64| steps / 60.0;
    let nac_by_t = median_curve(
        nac_runs.iter().map(|r| r.curve.iter().map(|&(_, st, j)| (st as f64, rel(j))).collect()).collect(),
        &tgrid,
    );
    let van_by_t = median_curve(
        vanilla_runs
            .iter()
            .zip(&nac_runs)
            // a failed step count (recorded above) leaves its point out of the plot
            .map(|(v, n)| {
                v.curve
                    .iter()
                    .filter_map(|&(u, j)| Some((vanilla_steps(&n.curve, u).ok()?, rel(j))))
                    .collect()
            })
            .collect(),
        &tgrid,
    );
    let spec = PlotSpec {
        title: "Cart-pole: median (J/J* − 1) over initial policies, by simulated time",
        x_label: "simulated time (s, 60 Hz)",
        y_label: "J/J* − 1 (relative excess cost)",
        x_scale: Scale::Log,
        y_scale: Scale::Log,
    };
    let to_secs = |v: Vec<(f64, f64)>| v.into_iter().map(|(x, y)| (secs(x), y)).collect();
    write_line_plot(
        &dir.join("by_time.svg"),
        &spec,
        &[
            Series { name: "NAC".into(), points: to_secs(nac_by_t), color: 0 },
            Series {
                name: format!("true vanilla gradient (rate {rate})"),
                points: to_secs(van_by_t),
                color: 1,
            },
        ],
    )?;

    let median_or_record =
        |v: &[Option<f64>], what: &'static str, failures: &mut Vec<String>| match median_opt(v) {
            Ok(m) => m,
            Err(()) => {
                failures.push(Fig2Error::NanInMedian { what }.to_string());
                None
            }
        };
    let nac_median = median_or_record(&nac_steps, "NAC's steps to the target", &mut failures);
    let van_median = median_or_record(&van_steps, "vanilla's steps to the target", &mut failures);
    // a vanilla median beyond the budget is bounded below by the median step count at the budget
    let van_bound = median_or_record(&budget_steps, "vanilla's steps at its budget", &mut failures);
    let success = nac_success_count as f64 / n as f64;
    let van_success = van_steps.iter().filter(|s| s.is_some()).count() as f64 / n as f64;
    let ratio = |nac: Option<f64>, van: Option<f64>| match (nac, van) {
        (Some(a), Some(b)) => Some(b / a),
        _ => None,
    };
    let ratio_at_rate = ratio(nac_median, van_median);
    let ratio_bound = ratio(nac_median, van_bound);
    let failing_median = failing_steps
        .as_ref()
        .and_then(|v| median_or_record(v, "vanilla's steps at the first failing rate", &mut failures));
    let failing_ratio = ratio(nac_median, failing_median);
    let full_n = if noise { true } else { opts.quick || n == 100 };
    let pass = full_n && judge(nac_median, van_median, van_bound, success, &failures, !opts.quick);
    let mut claims = Vec::new();
    if !noise {
        let gains: Vec<f64> = k_star.clone();
        let gain_ok = gains.iter().zip(PUBLISHED_GAIN).all(|(k, p)| ((k - p) / p).abs() <= 0.01);
        claims.push(Claim {
            id: "cartpole.optimal_gain".into(),
            description: "The Riccati gain of our inferred cart-pole model (discounted Riccati equation) compared with \
                          the optimum NC-2008 publishes"
                .into(),
            target: "each component within 1% of [5.71, 11.3, -82.1, -21.6]".into(),
            measured: json!({ "K": gains }),
            pass: gain_ok,
            kind: ClaimKind::Paper,
        });
    }
    let search_evidence: Vec<serde_json::Value> = trials.iter().map(VanillaTrial::evidence).collect();
    claims.push(Claim {
        id: if noise { "fig2noise.nac_vs_vanilla".into() } else { "fig2.nac_vs_vanilla".into() },
        description: format!(
            "{}NAC's sampled learning (steps until the oracle's J is within 1% of J*) compared with the exact vanilla \
             gradient's at its largest rate by the same rule: the largest rate at which at least NAC's success \
             fraction of the policies reaches 1% of J* within vanilla's update budget, bisected to {}% relative \
             width; vanilla's steps are NAC's steps per update",
            if noise { "Extension (transition noise sd 0.001, not a claim of the paper): " } else { "" },
            RATE_RELATIVE_WIDTH * 100.0
        ),
        target: format!(
            "100 policies (full run), no typed failure, NAC median <= {NAC_STEP_TARGET} steps, >= 95% of policies within \
             {NAC_STEP_TARGET} steps, vanilla median >= 5x NAC's at the bisected rate (full run only: a quick run's \
             dozen policies cannot locate the rate)"
        ),
        measured: json!({
            "n_policies": n,
            "nac_median_steps": nac_median,
            "vanilla_median_steps": van_median,
            "vanilla_over_nac": ratio_at_rate,
            "vanilla_over_nac_lower_bound_at_budget": if van_median.is_none() { ratio_bound } else { None },
            "nac_success_fraction": success,
            "vanilla_success_fraction": van_success,
            "vanilla_rate": rate,
            "vanilla_rate_bracket": [rate, search.first_failing],
            "first_failing_rate": {
                "rate": search.first_failing,
                "vanilla_median_steps": failing_median,
                "vanilla_over_nac": failing_ratio,
                "reached": failing_trial.as_ref().map(VanillaTrial::reached),
                "diverged": failing_trial.as_ref().map(VanillaTrial::failed),
            },
            "rate_search": search_evidence,
            "vanilla_update_budget": s.vanilla_updates,
            "typed_failures": failures,
            "j_star": opt.j,
        }),
        pass,
        kind: if noise { ClaimKind::Extension } else { ClaimKind::Paper },
    });
    if noise {
        // median steps to the target and samples per update, window run vs the fixed batch
        // (the one-step test armed after min_samples), on the same policies
        let per_update = |r: &NacRun| {
            let (u, st) = r.curve.last().map_or((0, 0), |c| (c.0, c.1));
            (u > 0).then(|| st as f64 / u as f64)
        };
        let summarize = |runs: &[NacRun], failures: &mut Vec<String>| {
            let reached: Vec<Option<f64>> = runs.iter().map(|r| r.reached.map(|x| x as f64)).collect();
            let spu: Vec<Option<f64>> = runs.iter().map(per_update).collect();
            (
                median_or_record(&reached, "steps to the target (window comparison)", failures),
                median_or_record(&spu, "samples per update (window comparison)", failures),
                runs.iter().filter(|r| r.reached.is_some_and(|x| x <= NAC_STEP_TARGET)).count() as f64
                    / runs.len().max(1) as f64,
            )
        };
        let (w_med, w_spu, w_succ) = summarize(&window_runs, &mut failures);
        let (f_med, f_spu, f_succ) = summarize(&nac_runs[..window_policies], &mut failures);
        // the window test is at work when it, not the minimum sample count, sets the batch
        let at_work = w_spu.is_some_and(|x| x > 1.5 * WINDOW_MIN_SAMPLES as f64);
        claims.push(Claim {
            id: "fig2noise.window_test".into(),
            description: format!(
                "Extension: NAC under transition noise with the poster's window test (h = {WINDOW_H}, epsilon = 1 deg, \
                 armed after {WINDOW_MIN_SAMPLES} samples) deciding when to update, compared with the fixed batch (one-step \
                 test armed after {} samples) on the same {window_policies} policies: median steps to 1% of J*",
                s.min_samples
            ),
            target: format!("the window test sets the batch: median samples per update > 1.5 x {WINDOW_MIN_SAMPLES}"),
            measured: json!({
                "policies": window_policies,
                "window": { "median_steps": w_med, "median_samples_per_update": w_spu, "success_fraction": w_succ },
                "fixed_batch": { "median_steps": f_med, "median_samples_per_update": f_spu, "success_fraction": f_succ },
            }),
            pass: at_work,
            kind: ClaimKind::Extension,
        });
    }
    let settings = json!({
        "noise_sd": if noise { 0.001 } else { 0.0 },
        "n_policies": n,
        "nac": { "alpha": 30.0, "beta": 0.0, "lambda": 0.0, "epsilon_deg": 1.0, "min_samples": s.min_samples,
                 "critic": "exact (allocation-free LU at every step), no ridge", "basis": "quadratic monomials of x/0.1 plus constant (11)",
                 "sigma": "0.1 + 1/(1+e^eta), |eta| <= 5", "step_budget": s.nac_step_budget,
                 "restart_probability": s.restart },
        "vanilla": { "objective": "unnormalized J", "bracketing_grid": VANILLA_RATE_GRID,
                     "rule": "largest rate at which at least NAC's success count of policies reaches the target within the update budget",
                     "relative_width": RATE_RELATIVE_WIDTH, "rate": rate, "first_failing_rate": search.first_failing,
                     "update_budget": s.vanilla_updates },
        "initial_policies": "K = K*(1 + U(-0.5, 0.5)) per component, discounted-stable; sigma0 ~ U(0.5, 1)",
        "j_star": opt.j,
    });
    let fmt_steps = |m: Option<f64>| m.map_or("more than the budget".to_string(), |m| format!("{m:.0}"));
    let report = format!(
        "![by update](by_update.svg)\n\n![by simulated time](by_time.svg)\n\n\
         {n} initial policies. NAC reached J within 1% of J* = {:.4} after a median of {} steps \
         ({:.0}% within {NAC_STEP_TARGET}); the true vanilla gradient at its bisected rate {rate:.4} (the largest at \
         which at least {nac_success_count} of the {n} policies reach the target within {} updates; first failing \
         rate {}) after a median of {} steps ({:.0}% within its budget), {} times NAC's; at the first failing rate \
         the median is {} steps ({} times NAC's).",
        opt.j,
        nac_median.map_or("—".into(), |m| format!("{m:.0}")),
        100.0 * success,
        s.vanilla_updates,
        search.first_failing.map_or("none on the grid".into(), |r| format!("{r:.4}")),
        fmt_steps(van_median),
        100.0 * van_success,
        ratio_at_rate.map_or("—".into(), |r| format!("{r:.1}")),
        fmt_steps(failing_median),
        failing_ratio.map_or("—".into(), |r| format!("{r:.1}")),
    );
    Ok(ExperimentOutput {
        experiment: if noise { Experiment::Fig2Noise } else { Experiment::Fig2 },
        claims,
        files: ["nac_curves.csv", "vanilla_curves.csv", "per_policy.csv", "by_update.svg", "by_time.svg"]
            .iter()
            .map(|f| format!("{}/{f}", dir.file_name().and_then(|d| d.to_str()).unwrap_or("")))
            .collect(),
        settings,
        report,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A NAC curve of `n` updates, 200 steps each after a first one of `first` steps.
    fn curve(n: usize, first: usize) -> Curve {
        let mut c = vec![(0, 0, -20.0)];
        for u in 1..=n {
            c.push((u, first + 200 * (u - 1), -11.0));
        }
        c
    }

    #[test]
    fn vanilla_steps_borrow_nacs_count_then_continue_at_its_mean() {
        let c = curve(4, 500); // steps 500, 700, 900, 1100
        // u ≤ n: NAC's own step count at its u-th update (u = 0 is the start)
        assert_eq!(vanilla_steps(&c, 0), Ok(0.0));
        assert_eq!(vanilla_steps(&c, 1), Ok(500.0));
        assert_eq!(vanilla_steps(&c, 4), Ok(1100.0));
        // u > n: continued at NAC's mean steps per update, 1100/4 = 275
        assert_eq!(vanilla_steps(&c, 5), Ok(1375.0));
        assert_eq!(vanilla_steps(&c, 14), Ok(1100.0 + 10.0 * 275.0));
        // n = 0: NAC made no update, so there is no step count to borrow — a typed error
        assert_eq!(vanilla_steps(&curve(0, 0), 3), Err(Fig2Error::NoNacUpdate { update: 3 }));
        assert_eq!(vanilla_steps(&[], 0), Err(Fig2Error::NoNacUpdate { update: 0 }));
    }

    #[test]
    fn a_typed_failure_or_nan_fails_the_claim_never_passes_it() {
        let ok = |f: &[String]| judge(Some(3500.0), Some(300_000.0), None, 0.97, f, true);
        assert!(ok(&[]));
        assert!(!ok(&["policy 3: NAC made no actor update".into()]));
        // a NaN in a median is an error, never "beyond the budget"
        assert_eq!(median_opt(&[Some(1.0), Some(f64::NAN), None]), Err(()));
        // a vanilla median beyond the budget passes only if the bound at the budget does
        assert!(judge(Some(3500.0), None, Some(20_000.0), 0.97, &[], true));
        assert!(!judge(Some(3500.0), None, Some(10_000.0), 0.97, &[], true));
        assert!(!judge(Some(3500.0), None, None, 0.97, &[], true));
        // no NAC median, too few NAC successes, a ratio below 5
        assert!(!judge(None, Some(1e6), None, 0.97, &[], true));
        assert!(!judge(Some(3500.0), Some(1e6), None, 0.94, &[], true));
        assert!(!judge(Some(3500.0), Some(17_000.0), None, 0.97, &[], true));
        // the quick run reports the ratio without requiring it, and nothing else is relaxed
        assert!(judge(Some(3500.0), Some(17_000.0), None, 0.97, &[], false));
        assert!(!judge(Some(3500.0), Some(17_000.0), None, 0.94, &[], false));
        assert!(!judge(Some(3500.0), Some(17_000.0), None, 0.97, &["x".into()], false));
    }

    /// A synthetic monotone success rule with a known threshold.
    fn search_with_threshold(threshold: f64) -> (RateSearch, usize) {
        let mut calls = 0;
        let r = bisect_rate(&VANILLA_RATE_GRID, RATE_RELATIVE_WIDTH, |rate| {
            calls += 1;
            Ok(rate <= threshold)
        })
        .unwrap();
        (r, calls)
    }

    #[test]
    fn the_rate_bisection_brackets_the_threshold_to_two_percent() {
        for threshold in [0.17, 0.1234, 0.29, 0.0011, 0.5] {
            let (r, calls) = search_with_threshold(threshold);
            let hi = r.first_failing.unwrap();
            assert!(r.rate <= threshold && threshold < hi, "{threshold}: [{}, {hi})", r.rate);
            assert!((hi - r.rate) / r.rate <= RATE_RELATIVE_WIDTH, "{threshold}: [{}, {hi}]", r.rate);
            // every trial is consistent with the rule, and the bisection is logarithmic
            assert!(r.trials.iter().all(|&(rate, pass)| pass == (rate <= threshold)));
            assert_eq!(calls, r.trials.len());
            assert!(calls <= VANILLA_RATE_GRID.len() + 8, "{calls} trials");
        }
        // exactly a grid rate: it passes, the bracket is [grid rate, the next midpoint)
        let (r, _) = search_with_threshold(0.1);
        assert!(r.rate <= 0.1 && r.first_failing.unwrap() > 0.1);
    }

    #[test]
    fn the_rate_search_reports_unbracketed_and_failing_grids() {
        // the largest grid rate passes: no failing rate is known
        let (r, calls) = search_with_threshold(50.0);
        assert_eq!((r.rate, r.first_failing, calls), (10.0, None, 1));
        // no grid rate passes: an error, not a rate
        let e = bisect_rate(&VANILLA_RATE_GRID, 0.02, |_| Ok(false)).unwrap_err();
        assert!(matches!(e, Fig2Error::NoPassingRate { .. }));
        // a trial's error is passed on
        let e =
            bisect_rate(&VANILLA_RATE_GRID, 0.02, |_| Err(Fig2Error::NoNacUpdate { update: 1 })).unwrap_err();
        assert_eq!(e, Fig2Error::NoNacUpdate { update: 1 });
        // bad inputs
        assert!(bisect_rate(&[], 0.02, |_| Ok(true)).is_err());
        assert!(bisect_rate(&[0.1, f64::NAN], 0.02, |_| Ok(true)).is_err());
        assert!(bisect_rate(&[0.1], 0.0, |_| Ok(true)).is_err());
    }

    /// The trial on the real cart-pole: at a tiny rate nobody diverges and, within a short
    /// budget, nobody reaches the target; at a huge one everybody diverges.
    #[test]
    fn vanilla_trials_count_reached_and_diverged_policies() {
        let env = CartPoleLinear::peters2003();
        let lqr = env.lqr().clone();
        let opt = lqr.optimal().unwrap();
        let policies = initial_policies(&lqr, opt.k.as_slice(), 6, 2003);
        let target = opt.j - 0.01 * opt.j.abs();
        let slow = vanilla_trial(&lqr, &policies, 1e-6, 50, target, 6, false, "test").unwrap();
        assert_eq!((slow.reached(), slow.failed(), slow.pass), (0, 0, false));
        assert!(slow.outcomes.iter().all(|o| *o == VanillaOutcome::Budget));
        let wild = vanilla_trial(&lqr, &policies, 100.0, 50, target, 1, false, "test").unwrap();
        assert_eq!((wild.reached(), wild.failed(), wild.pass), (0, 6, false));
    }
}
