//! Fig. 2: NAC against the true vanilla gradient on the Peters 2003 cart-pole.
//!
//! Both methods start from the same random initial policies (spec: `K = K*(1 + U(−½, ½))`
//! per component, redrawn until discounted-stable; `σ₀ ~ U(0.5, 1)`; `σ = 0.1 + 1/(1+e^η)`).
//! NAC learns from noise-free simulated transitions (the truncating reset when the pole
//! leaves `|θ| ≤ π/6` or the cart `|x| ≤ 1.5`). The vanilla baseline ascends the exact
//! gradient of the unnormalized `J` from the LQR oracle with the largest learning rate on a
//! fixed grid at which no initial policy diverges within the update budget, and is updated
//! once per NAC actor update: its step count at its `i`-th update is NAC's at NAC's `i`-th
//! update, continued at NAC's mean steps per update after NAC's run ends.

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
/// The fixed learning-rate grid of the vanilla baseline (on the unnormalized `J`).
pub const VANILLA_RATE_GRID: [f64; 7] = [0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0];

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

fn j_of(lqr: &Lqr, policy: &LinearGaussian) -> f64 {
    let k = Matrix::from_row_major(1, 4, policy.gain().to_vec()).expect("1x4");
    lqr.expected_return(&k, &[policy.sigma(0)]).unwrap_or(f64::NAN)
}

/// The NAC hyperparameters of this experiment.
pub fn nac_config(min_samples: usize) -> NacParams {
    NacParams {
        step: StepRule::Fixed { alpha: 30.0 },
        beta: 0.0,
        lambda: 0.0,
        solver: CriticSolver::Exact { ridge: 0.0 },
        convergence: ConvergenceTest::nc2008(min_samples),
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
}

fn run_nac(
    env: &CartPoleLinear,
    p: &InitialPolicy,
    s: &Settings,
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
        Nac::new(nac_config(s.min_samples), &env, policy_of(p)?, basis).map_err(|e| e.to_string())?;
    let mut rng = rng_for(seed, tag, i as u64);
    let mut curve = vec![(0, 0, j_of(&lqr, nac.policy()))];
    let mut reached = None;
    let summary = Executor::new(Budget::steps(s.nac_step_budget))
        .observe_every(1, |n: &Nac<LinearGaussian, QuadraticBasis>, d: &NacUpdate| {
            let j = j_of(&lqr, n.policy());
            curve.push((d.update, d.step, j));
            if reached.is_none() && j >= target {
                reached = Some(d.step);
            }
            // keep learning for the whole budget, so the curves show where NAC settles
            true
        })
        .run(&mut nac, &env, &mut rng);
    let reason = match summary.reason {
        Termination::Stopped | Termination::StepBudget => "ok".to_string(),
        other => format!("{other:?}"),
    };
    Ok(NacRun { curve, reached, reason })
}

/// One vanilla learner of the rate search: exact gradient ascent, advanced in blocks.
struct VanillaRun<'a> {
    lqr: &'a Lqr,
    asc: ExactAscent,
    budget: usize,
    curve: Vec<(usize, f64)>,
    reached_update: Option<usize>,
    diverged: bool,
}

impl<'a> VanillaRun<'a> {
    fn new(lqr: &'a Lqr, p: &InitialPolicy, rate: f64, max_updates: usize) -> Result<Self, String> {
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
        })
    }

    /// Advances up to `block` updates through the library's executor (stopping at a
    /// divergence or the budget).
    fn advance(&mut self, block: usize, target: f64) {
        if self.diverged {
            return;
        }
        let limit = (self.asc.updates() + block).min(self.budget);
        let (curve, reached) = (&mut self.curve, &mut self.reached_update);
        let summary = Executor::new(Budget::updates(limit))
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
                true
            })
            // the exact learner draws no random number
            .run(&mut self.asc, self.lqr, &mut Pcg64::new(0, 0));
        if matches!(summary.reason, Termination::Diverged(_) | Termination::Error(_)) {
            self.diverged = true;
        }
    }
}

/// The spec's rule: the largest rate of the grid at which no initial policy diverges within
/// the update budget. All policies advance in lockstep blocks, so a failing rate stops at
/// its first divergence; the runs of the passing rate are returned as the baseline.
fn vanilla_search<'a>(
    lqr: &'a Lqr,
    policies: &[InitialPolicy],
    budget: usize,
    target: f64,
    tag: &str,
) -> Result<(f64, Vec<VanillaRun<'a>>, Vec<serde_json::Value>), String> {
    let mut grid = VANILLA_RATE_GRID.to_vec();
    grid.sort_by(|a, b| b.total_cmp(a));
    let mut log = Vec::new();
    let block = 500;
    for &rate in &grid {
        let mut runs: Vec<VanillaRun<'a>> =
            policies.iter().map(|p| VanillaRun::new(lqr, p, rate, budget)).collect::<Result<_, _>>()?;
        let pb = progress(budget.div_ceil(block), &format!("{tag} vanilla {rate}"));
        let mut done = 0;
        while done < budget && !runs.iter().any(|r| r.diverged) {
            runs.par_iter_mut().for_each(|r| r.advance(block, target));
            done += block;
            pb.inc(1);
        }
        pb.finish_and_clear();
        let diverged = runs.iter().filter(|r| r.diverged).count();
        log.push(json!({ "rate": rate, "diverged_policies": diverged, "updates_checked": done.min(budget) }));
        if diverged == 0 {
            return Ok((rate, runs, log));
        }
    }
    Err("no vanilla learning rate on the grid keeps every initial policy stable".into())
}

/// Vanilla's step count at its `u`-th update (see the module docs).
fn vanilla_steps(nac_curve: &Curve, u: usize) -> f64 {
    let n = nac_curve.len() - 1; // entry 0 is the initial policy
    if n == 0 {
        return f64::NAN;
    }
    if u <= n {
        return nac_curve[u].1 as f64;
    }
    let last = nac_curve[n].1 as f64;
    last + (u - n) as f64 * last / n as f64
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
            let r = run_nac(&env, p, &s, target, opts.seed, &format!("{tag}-nac"), i);
            pb.inc(1);
            r
        })
        .collect::<Result<_, _>>()?;
    pb.finish_and_clear();

    // the vanilla baseline at the largest convergent rate
    let (rate, vanilla_runs, search_log) = vanilla_search(&lqr, &policies, s.vanilla_updates, target, tag)?;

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
    for (i, ((p, nr), vr)) in policies.iter().zip(&nac_runs).zip(&vanilla_runs).enumerate() {
        for &(u, st, j) in &nr.curve {
            nac_csv.row(&[i.to_string(), u.to_string(), st.to_string(), fmt_num(j), fmt_num(j / opt.j)]);
        }
        for &(u, j) in &vr.curve {
            van_csv.row(&[
                i.to_string(),
                u.to_string(),
                fmt_num(vanilla_steps(&nr.curve, u)),
                fmt_num(j),
                fmt_num(j / opt.j),
            ]);
        }
        let vs = vr.reached_update.map(|u| vanilla_steps(&nr.curve, u));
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
        .map(|(v, n)| v.curve.last().map_or(0.0, |c| vanilla_steps(&n.curve, c.0)))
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
            .map(|(v, n)| v.curve.iter().map(|&(u, j)| (vanilla_steps(&n.curve, u), rel(j))).collect())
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

    let n = policies.len();
    let nac_median = median_opt(&nac_steps);
    let van_median = median_opt(&van_steps);
    let success =
        nac_steps.iter().filter(|s| s.is_some_and(|x| x <= NAC_STEP_TARGET as f64)).count() as f64 / n as f64;
    let van_success = van_steps.iter().filter(|s| s.is_some()).count() as f64 / n as f64;
    let ratio_ok = match (nac_median, van_median) {
        (Some(a), Some(b)) => b >= 5.0 * a,
        (Some(_), None) => true,
        _ => false,
    };
    let full_n = if noise { true } else { opts.quick || n == 100 };
    let pass =
        full_n && nac_median.is_some_and(|m| m <= NAC_STEP_TARGET as f64) && success >= 0.95 && ratio_ok;
    let mut claims = Vec::new();
    if !noise {
        let gains: Vec<f64> = k_star.clone();
        let gain_ok = gains.iter().zip(PUBLISHED_GAIN).all(|(k, p)| ((k - p) / p).abs() <= 0.01);
        claims.push(Claim {
            id: "cartpole.optimal_gain".into(),
            description:
                "The Riccati gain of the inferred cart-pole model matches NC-2008's published optimum".into(),
            target: "each component within 1% of [5.71, 11.3, -82.1, -21.6]".into(),
            measured: json!({ "K": gains }),
            pass: gain_ok,
            kind: ClaimKind::Paper,
        });
    }
    claims.push(Claim {
        id: if noise { "fig2noise.nac_vs_vanilla".into() } else { "fig2.nac_vs_vanilla".into() },
        description: if noise {
            "Extension: Fig. 2 with transition noise sd 0.001 (not a claim of the paper)".into()
        } else {
            "NAC reaches 1% of J* far faster than the true vanilla gradient at its largest convergent rate".into()
        },
        target: format!(
            "n_policies = {}{}, NAC median <= {NAC_STEP_TARGET} steps, >= 95% of policies within {NAC_STEP_TARGET} steps, vanilla median >= 5x NAC's",
            if opts.quick { n } else { 100 },
            if opts.quick { " (quick run)" } else { "" }
        ),
        measured: json!({
            "n_policies": n,
            "nac_median_steps": nac_median,
            "vanilla_median_steps": van_median,
            "nac_success_fraction": success,
            "vanilla_success_fraction": van_success,
            "vanilla_rate": rate,
            "vanilla_update_budget": s.vanilla_updates,
            "j_star": opt.j,
        }),
        pass,
        kind: if noise { ClaimKind::Extension } else { ClaimKind::Paper },
    });
    let settings = json!({
        "noise_sd": if noise { 0.001 } else { 0.0 },
        "n_policies": n,
        "nac": { "alpha": 30.0, "beta": 0.0, "lambda": 0.0, "epsilon_deg": 1.0, "min_samples": s.min_samples,
                 "critic": "exact (allocation-free LU at every step), no ridge", "basis": "quadratic monomials of x/0.1 plus constant (11)",
                 "sigma": "0.1 + 1/(1+e^eta), |eta| <= 5", "step_budget": s.nac_step_budget,
                 "restart_probability": s.restart },
        "vanilla": { "objective": "unnormalized J", "grid": VANILLA_RATE_GRID,
                     "rate": rate, "search": search_log, "update_budget": s.vanilla_updates },
        "initial_policies": "K = K*(1 + U(-0.5, 0.5)) per component, discounted-stable; sigma0 ~ U(0.5, 1)",
        "j_star": opt.j,
    });
    let report = format!(
        "![by update](by_update.svg)\n\n![by simulated time](by_time.svg)\n\n\
         {n} initial policies. NAC reached J within 1% of J* = {:.4} after a median of {} steps \
         ({:.0}% within {NAC_STEP_TARGET}); the true vanilla gradient at its largest convergent rate {rate} \
         after a median of {} steps ({:.0}% within its budget of {} updates).",
        opt.j,
        nac_median.map_or("—".into(), |m| format!("{m:.0}")),
        100.0 * success,
        van_median.map_or("more than the budget".into(), |m| format!("{m:.0}")),
        100.0 * van_success,
        s.vanilla_updates,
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
