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

use crate::{Claim, ClaimKind, Experiment, ExperimentOutput, Progress, median_opt, rng_for};
use nac_algo::{
    Budget, ConvergenceTest, CriticSolver, Executor, Nac, NacParams, NacUpdate, StepRule, Termination,
};
use nac_env::{CartPoleLinear, Lqr};
use nac_experiment::figure::{Figure, PlotSpec, Scale, Series};
use nac_experiment::output::{Csv, Files, fmt_num};
use nac_linalg::Matrix;
use nac_policy::{LinearGaussian, QuadraticBasis, SigmaParam};
use rand::RngExt;
use rayon::prelude::*;
use serde_json::json;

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

/// The policies of the full run, which the paper claim requires (`fig2.nac_vs_vanilla`).
pub const FULL_POLICIES: usize = 100;
/// The paper's speed-up: vanilla's median steps to the target at least this many times
/// NAC's (the full run measures 14.2).
pub const PAPER_RATIO: f64 = 5.0;
/// The speed-up the quick run requires. With 12 policies instead of 100 the success rule
/// locates a larger vanilla rate (fewer chances for one policy to diverge: 1.62 instead of
/// 0.70), so a quick ratio is biased low (4.8 in the quick run): the quick run checks that
/// NAC is at least 3 times faster, which a NAC that needed 60% more steps, or a vanilla
/// baseline 60% faster, would fail.
pub const QUICK_RATIO: f64 = 3.0;

/// The sizes of Fig. 2 or its noisy extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fig2Settings {
    /// The extension with transition noise of standard deviation 0.001.
    pub noise: bool,
    /// The quick run: its claim requires the vanilla/NAC ratio of [`QUICK_RATIO`] instead of
    /// [`PAPER_RATIO`] (see [`Fig2Settings::required_ratio`]) and does not require
    /// [`FULL_POLICIES`] policies.
    pub quick: bool,
    /// Initial policies.
    pub n_policies: usize,
    /// Environment steps of each NAC run.
    pub nac_step_budget: usize,
    /// Samples before NC-2008's one-step test may trigger an actor update.
    pub min_samples: usize,
    /// Updates of each vanilla run.
    pub vanilla_updates: usize,
    /// Policies (the first ones) also run with the window test (the noisy extension only).
    pub window_policies: usize,
}

impl Fig2Settings {
    /// The full run's sizes (100 policies) or the quick run's, without or with noise.
    pub fn new(quick: bool, noise: bool) -> Self {
        let (n_policies, nac_step_budget, min_samples, vanilla_updates, window_policies) =
            match (quick, noise) {
                (false, false) => (FULL_POLICIES, 100_000, 200, 60_000, 0),
                (false, true) => (FULL_POLICIES, 200_000, 1_000, 60_000, FULL_POLICIES),
                (true, false) => (12, 40_000, 200, 3_000, 0),
                (true, true) => (6, 60_000, 1_000, 1_000, 3),
            };
        Self { noise, quick, n_policies, nac_step_budget, min_samples, vanilla_updates, window_policies }
    }

    /// The smallest vanilla/NAC ratio of median steps the claim requires: [`PAPER_RATIO`], or
    /// [`QUICK_RATIO`] in the quick run.
    pub fn required_ratio(&self) -> f64 {
        if self.quick { QUICK_RATIO } else { PAPER_RATIO }
    }

    fn validate(&self) -> Result<(), String> {
        if self.n_policies == 0 || self.nac_step_budget == 0 || self.vanilla_updates == 0 {
            return Err(format!("fig2: every size must be at least 1 ({self:?})"));
        }
        if self.window_policies > self.n_policies || (self.window_policies > 0 && !self.noise) {
            return Err(format!(
                "fig2: the window test runs on at most the {} policies of the noisy extension, not {}",
                self.n_policies, self.window_policies
            ));
        }
        Ok(())
    }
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
    s: &Fig2Settings,
    restart: f64,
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
    let env = nac_env::Restarting::new(env.clone(), restart).map_err(|e| e.to_string())?;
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

mod vanilla;

pub use vanilla::{RateSearch, VanillaOutcome, VanillaTrial, bisect_rate};
use vanilla::{VanillaRun, vanilla_trial};

/// The pass rule of `fig2.nac_vs_vanilla` (given the full number of policies): no typed
/// failure, NAC's median within [`NAC_STEP_TARGET`] steps, at least 95% of NAC's runs within
/// it, and vanilla's median at least `min_ratio` × NAC's — where a vanilla median beyond the
/// budget (`None`) counts only if the median step count at the budget (`van_bound`) is
/// itself at least `min_ratio` × NAC's.
///
/// `min_ratio` is [`Fig2Settings::required_ratio`]: [`PAPER_RATIO`] in the full run,
/// [`QUICK_RATIO`] in the quick run (whose dozen policies bias the ratio low).
pub fn judge(
    nac_median: Option<f64>,
    van_median: Option<f64>,
    van_bound: Option<f64>,
    nac_success: f64,
    failures: &[String],
    min_ratio: f64,
) -> bool {
    let Some(nac) = nac_median else { return false };
    let ratio_ok = match van_median {
        Some(v) => v >= min_ratio * nac,
        None => van_bound.is_some_and(|b| b >= min_ratio * nac),
    };
    failures.is_empty() && nac <= NAC_STEP_TARGET as f64 && nac_success >= 0.95 && ratio_ok
}

/// Whether `n` policies are enough for the claim: the paper claim outside the quick run needs
/// the full run's [`FULL_POLICIES`]; the quick run and the noisy extension take any number.
pub fn enough_policies(s: &Fig2Settings, n: usize) -> bool {
    s.noise || s.quick || n == FULL_POLICIES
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

/// Runs Fig. 2 or its noisy extension (`s.noise`) from the master `seed`.
pub fn run(s: &Fig2Settings, seed: u64, progress: &dyn Progress) -> Result<ExperimentOutput, String> {
    s.validate()?;
    let noise = s.noise;
    let tag = if noise { "fig2noise" } else { "fig2" };
    let experiment = if noise { Experiment::Fig2Noise } else { Experiment::Fig2 };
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
    let policies = initial_policies(&lqr, &k_star, s.n_policies, seed);

    // NAC, one independent stream per initial policy
    progress.stage(policies.len(), &format!("{tag} NAC"));
    let nac_runs: Vec<NacRun> = policies
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let r = run_nac(
                &env,
                p,
                s,
                restart,
                ConvergenceTest::nc2008(s.min_samples),
                target,
                seed,
                &format!("{tag}-nac"),
                i,
            );
            progress.tick();
            r
        })
        .collect::<Result<_, _>>()?;
    progress.finish();

    // the noisy extension also runs the poster's window test (h > 0), which then decides
    // when to update, on the first `window_policies` policies
    let window_policies = s.window_policies;
    let window = ConvergenceTest::Window {
        epsilon: std::f64::consts::PI / 180.0,
        h: WINDOW_H,
        min_samples: WINDOW_MIN_SAMPLES,
    };
    progress.stage(window_policies, &format!("{tag} NAC window"));
    let window_runs: Vec<NacRun> = policies[..window_policies]
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let r = run_nac(&env, p, s, restart, window, target, seed, &format!("{tag}-nac-window"), i);
            progress.tick();
            r
        })
        .collect::<Result<_, _>>()?;
    progress.finish();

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
        let t = vanilla_trial(
            &lqr,
            &policies,
            rate,
            s.vanilla_updates,
            target,
            nac_success_count,
            true,
            tag,
            progress,
        )
        .map_err(|message| Fig2Error::Oracle { what: format!("vanilla trial at rate {rate}"), message })?;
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
            progress,
        )?),
        None => None,
    };
    // the baseline curves: every policy at the found rate for the whole budget
    let mut vanilla_runs: Vec<VanillaRun<'_>> = policies
        .iter()
        .map(|p| VanillaRun::new(&lqr, p, rate, s.vanilla_updates, false))
        .collect::<Result<_, _>>()?;
    let block = 500;
    progress.stage(s.vanilla_updates.div_ceil(block), &format!("{tag} vanilla {rate:.4}"));
    while !vanilla_runs.iter().all(VanillaRun::finished) {
        vanilla_runs.par_iter_mut().for_each(|r| r.advance(block, target));
        progress.tick();
    }
    progress.finish();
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
    let dir = experiment.name();
    let mut files = Files::new();
    files.csv(format!("{dir}/nac_curves.csv"), &nac_csv);
    files.csv(format!("{dir}/vanilla_curves.csv"), &van_csv);
    files.csv(format!("{dir}/per_policy.csv"), &per);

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
    let figure = Figure::lines(
        spec,
        vec![
            Series { name: "NAC".into(), points: nac_by_u, color: 0 },
            Series { name: format!("true vanilla gradient (rate {rate})"), points: van_by_u, color: 1 },
        ],
    );
    files.figure(&format!("{dir}/by_update"), &figure, None)?;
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
    let figure = Figure::lines(
        spec,
        vec![
            Series { name: "NAC".into(), points: to_secs(nac_by_t), color: 0 },
            Series {
                name: format!("true vanilla gradient (rate {rate})"),
                points: to_secs(van_by_t),
                color: 1,
            },
        ],
    );
    files.figure(&format!("{dir}/by_time"), &figure, None)?;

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
    let pass = enough_policies(s, n)
        && judge(nac_median, van_median, van_bound, success, &failures, s.required_ratio());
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
             {NAC_STEP_TARGET} steps, vanilla median >= {PAPER_RATIO}x NAC's at the bisected rate ({QUICK_RATIO}x in \
             the quick run, whose dozen policies bias the ratio low)"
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
                 "restart_probability": restart },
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
    Ok(ExperimentOutput { experiment, claims, files, settings, report })
}

#[cfg(test)]
mod tests;
