//! Section 4: earlier algorithms as special cases of the natural actor-critic.
//!
//! - **Bradtke (4.2):** one step along the exact natural gradient with `α = 1/(2σ²h)`,
//!   `h = R + γbᵀPb`, lands exactly on Bradtke's greedy gain `−(R + γbᵀPb)⁻¹γbᵀPA`
//!   (single input), checked on the cart-pole and on random stable systems; and Bradtke's
//!   Q-learning itself converges to the Riccati gain on the cart-pole.
//! - **Sutton's actor-critic (4.1):** for the tabular Gibbs policy the natural gradient is
//!   the advantage table modulo a per-state constant (checked exactly on random GARNET
//!   MDPs), so the actor-critic's update `θ_xu += αδ` (with `E[δ|x,u] = A(x,u)`) follows the
//!   natural gradient in expectation. On a GARNET MDP, Sutton's actor-critic, ε-soft SARSA
//!   and NAC (LSTD-Q with the explicit minimum-norm solve) are compared by the oracle's
//!   return of their learned policies.

use super::output::{Csv, PlotSpec, Scale, Series, fmt_num, write_line_plot};
use super::{Claim, ClaimKind, Experiment, ExperimentOutput, Options, rng_for};
use nac_algo::bradtke::{bradtke_step_from_natural_gradient, greedy_gain};
use nac_algo::convergence::ConvergenceTest;
use nac_algo::lstd_q::CriticSolver;
use nac_algo::tabular_natural::{
    Centering, DEFAULT_RCOND, TabularSolve, max_abs_diff_modulo_state_constant, natural_gradient,
    policy_table,
};
use nac_algo::{
    ActorCritic, ActorCriticParams, BradtkeIteration, BradtkeLearner, BradtkeParams, Budget, Executor, Nac,
    NacParams, NacUpdate, Sarsa, SarsaParams, Schedule, Termination,
};
use nac_env::{CartPoleLinear, DiscreteMdp, Environment, Lqr, LqrParams};
use nac_linalg::Matrix;
use nac_policy::{GibbsTabular, OneHotBasis, Policy};
use rand::RngExt;
use serde_json::json;
use std::path::Path;

/// A curve of `(x, y)` points.
type Curve = Vec<(f64, f64)>;

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Max |NAC step − greedy gain| over the cart-pole and random single-input systems.
fn bradtke_step(opts: &Options, csv: &mut Csv) -> Result<f64, String> {
    let mut worst: f64 = 0.0;
    let mut check = |name: String, lqr: &Lqr, k: &[f64], sigma: f64| -> Result<(), String> {
        let n = lqr.n();
        let ev =
            lqr.evaluate(&Matrix::from_row_major(1, n, k.to_vec()).map_err(err)?, &[sigma]).map_err(err)?;
        let step = bradtke_step_from_natural_gradient(&ev).map_err(err)?;
        let greedy = greedy_gain(lqr, &ev).map_err(err)?;
        let d = step.sub(&greedy).map_err(err)?.max_abs();
        worst = worst.max(d);
        csv.row(&[name, fmt_num(sigma), fmt_num(d)]);
        Ok(())
    };
    let cp = CartPoleLinear::peters2003();
    let k_star = cp.lqr().optimal().map_err(err)?.k.into_vec();
    for (i, (f, sigma)) in [(1.0, 0.1), (1.2, 0.5), (0.8, 1.0)].into_iter().enumerate() {
        let k: Vec<f64> = k_star.iter().map(|v| v * f).collect();
        check(format!("cartpole-{i}"), cp.lqr(), &k, sigma)?;
    }
    let mut rng = rng_for(opts.seed, "sec4-bradtke-systems", 0);
    let mut made = 0;
    while made < if opts.quick { 20 } else { 200 } {
        let n = rng.random_range(1..=4usize);
        let a = Matrix::from_row_major(n, n, (0..n * n).map(|_| rng.random_range(-1.0..1.0)).collect())
            .map_err(err)?;
        let b = Matrix::from_row_major(n, 1, (0..n).map(|_| rng.random_range(-1.0..1.0)).collect())
            .map_err(err)?;
        let mut p = LqrParams::new(a, b, Matrix::identity(n), Matrix::from_diag(&[0.1]), 0.9);
        p.s0 = Some(Matrix::identity(n));
        let lqr = Lqr::new(p).map_err(err)?;
        let Ok(opt) = lqr.optimal() else { continue };
        let k: Vec<f64> = opt.k.as_slice().iter().map(|v| v * rng.random_range(0.7..1.3)).collect();
        let km = Matrix::from_row_major(1, n, k.clone()).map_err(err)?;
        if !lqr.scaled_radius(&km).is_ok_and(|r| r < 0.98) {
            continue;
        }
        check(format!("random-{made}"), &lqr, &k, rng.random_range(0.1..1.0))?;
        made += 1;
    }
    Ok(worst)
}

/// Bradtke's Q-learning on the cart-pole: (relative gain error, iterations, per-iteration errors).
fn bradtke_learning(opts: &Options) -> Result<(f64, usize, Curve), String> {
    let cp = CartPoleLinear::peters2003();
    let k_star = cp.lqr().optimal().map_err(err)?.k.into_vec();
    let k0: Vec<f64> = k_star.iter().zip([1.3, 0.7, 1.3, 1.3]).map(|(k, f)| k * f).collect();
    let params = BradtkeParams {
        sigma_explore: 0.5,
        samples_per_iteration: 200,
        rollout_length: 100,
        feature_scales: Some(vec![0.1, 0.1, 0.1, 0.1, 1.0]),
        ..BradtkeParams::default()
    };
    let mut learner = BradtkeLearner::new(params, &cp, &k0).map_err(err)?;
    let mut history = Vec::new();
    // the policy-iteration budget the library's default used to carry
    Executor::new(Budget::updates(50))
        .observe_every(1, |_: &BradtkeLearner, it: &BradtkeIteration| {
            history.push(it.gain.clone());
            true
        })
        .run(&mut learner, &cp, &mut rng_for(opts.seed, "sec4-bradtke-learning", 0));
    let rel = |k: &[f64]| {
        let d: f64 = k.iter().zip(&k_star).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
        d / k_star.iter().map(|v| v * v).sum::<f64>().sqrt()
    };
    let curve = history.iter().enumerate().map(|(i, g)| ((i + 1) as f64, rel(g))).collect();
    Ok((rel(learner.gain()), history.len(), curve))
}

/// Max over random GARNETs and Gibbs tables of |w − A| modulo a per-state constant.
fn natural_gradient_is_advantage(opts: &Options) -> Result<f64, String> {
    let mut worst: f64 = 0.0;
    for i in 0..if opts.quick { 5 } else { 50 } {
        let mut rng = rng_for(opts.seed, "sec4-garnet-check", i);
        let (n, m) = (rng.random_range(2..=10usize), rng.random_range(2..=4usize));
        let mdp = DiscreteMdp::garnet(n, m, m.min(n), 0.9, &mut rng).map_err(err)?;
        let theta: Vec<f64> = (0..n * m).map(|_| rng.random_range(-2.0..2.0)).collect();
        let pi = GibbsTabular::new(n, m, &theta).map_err(err)?;
        let ng =
            natural_gradient(&mdp, &pi, TabularSolve::MinimumNorm { rcond: DEFAULT_RCOND }).map_err(err)?;
        let d = max_abs_diff_modulo_state_constant(&ng.w, &ng.evaluation.advantage, m, Centering::Uniform)
            .map_err(err)?;
        worst = worst.max(d);
    }
    Ok(worst)
}

fn j_norm_of<P: Policy>(mdp: &DiscreteMdp, policy: &P) -> Result<f64, String> {
    let (n, m) = (mdp.n_states(), mdp.n_actions());
    Ok(mdp.evaluate(&policy_table(policy, n, m).map_err(err)?).map_err(err)?.j_norm)
}

/// Learning curves `(steps, J_norm)` of the three tabular learners on one GARNET.
fn tabular_learning(opts: &Options) -> Result<(f64, [Curve; 3]), String> {
    let mdp =
        DiscreteMdp::garnet(8, 3, 3, 0.9, &mut rng_for(opts.seed, "sec4-garnet-learning", 0)).map_err(err)?;
    let (n, m) = (mdp.n_states(), mdp.n_actions());
    let j_star = mdp.optimal().map_err(err)?.j_norm;
    let total: u64 = 300_000;
    let chunk: u64 = 5_000;
    let r_max = mdp.rewards().iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let v0 = r_max / (1.0 - mdp.discount());
    let decay =
        |initial: f64, tau: f64, power: f64, floor: f64| Schedule::Decaying { initial, tau, power, floor };

    // Sutton's actor-critic: tabular Gibbs actor, TD(0) critic (optimistic start)
    let ac_cfg = ActorCriticParams {
        actor_step: decay(0.1, 1e4, 0.6, 0.0),
        critic_step: decay(0.5, 1e4, 0.6, 0.0),
        restart_probability: 1.0 - mdp.discount(),
        ..ActorCriticParams::default()
    };
    let mut ac = ActorCritic::new(ac_cfg, &mdp, GibbsTabular::uniform(n, m).map_err(err)?).map_err(err)?;
    ac.set_values(&vec![v0; n]).map_err(err)?;
    let mut rng = rng_for(opts.seed, "sec4-actor-critic", 0);
    let mut ac_curve = vec![(0.0, j_norm_of(&mdp, ac.policy())?)];
    // ε-soft SARSA with an annealed temperature
    let sarsa_cfg = SarsaParams {
        step: decay(0.5, 1e4, 0.6, 0.0),
        temperature: decay(1.0, 2e3, 1.0, 0.002),
        restart_probability: 1.0 - mdp.discount(),
        ..SarsaParams::default()
    };
    let mut sarsa = Sarsa::with_q(sarsa_cfg, &mdp, &vec![v0; n * m]).map_err(err)?;
    let mut rng_s = rng_for(opts.seed, "sec4-sarsa", 0);
    let mut sarsa_curve = vec![(0.0, j_norm_of(&mdp, sarsa.policy())?)];
    let mut t = 0;
    while t < total {
        t += chunk;
        // chunks of the one executor; a chunk that ends early is a failure here
        for (summary, name) in [
            (nac_algo::run(&mut ac, &mdp, &mut rng, Budget::steps(t as usize)), "actor-critic"),
            (nac_algo::run(&mut sarsa, &mdp, &mut rng_s, Budget::steps(t as usize)), "SARSA"),
        ] {
            if summary.reason != Termination::StepBudget {
                return Err(format!("sec4: {name} on the GARNET ended with {:?}", summary.reason));
            }
        }
        ac_curve.push((t as f64, j_norm_of(&mdp, ac.policy())?));
        sarsa_curve.push((t as f64, j_norm_of(&mdp, sarsa.policy())?));
    }
    // NAC: LSTD-Q over one-hot value features and the Gibbs scores, minimum-norm solve
    // (the tabular softmax makes A singular, one null direction per state)
    let config = NacParams {
        beta: 0.0,
        solver: CriticSolver::MinNorm { rcond: 1e-10 },
        convergence: ConvergenceTest::Every { n: 2_000 },
        rebuild_every: 0,
        max_state_norm: 1e9,
        ..NacParams::fixed(0.5)
    };
    let mut nac =
        Nac::new(config, &mdp, GibbsTabular::uniform(n, m).map_err(err)?, OneHotBasis::new(n).map_err(err)?)
            .map_err(err)?;
    let mut nac_curve = vec![(0.0, j_norm_of(&mdp, nac.policy())?)];
    let mut evals = Vec::new();
    let summary = Executor::new(Budget::steps(total as usize))
        .observe_every(1, |l: &Nac<GibbsTabular, OneHotBasis>, d: &NacUpdate| {
            evals.push((d.step as f64, j_norm_of(&mdp, l.policy())));
            true
        })
        .run(&mut nac, &mdp, &mut rng_for(opts.seed, "sec4-nac", 0));
    for (s, j) in evals {
        nac_curve.push((s, j?));
    }
    if summary.reason != Termination::StepBudget {
        return Err(format!("sec4: NAC on the GARNET ended with {:?}", summary.reason));
    }
    Ok((j_star, [ac_curve, sarsa_curve, nac_curve]))
}

/// Runs Section 4.
pub fn run(opts: &Options, dir: &Path) -> Result<ExperimentOutput, String> {
    let mut step_csv = Csv::new(&["system", "sigma", "max_abs_diff"]);
    let step_diff = bradtke_step(opts, &mut step_csv)?;
    step_csv.write(&dir.join("bradtke_step.csv"))?;
    let (gain_err, iterations, gain_curve) = bradtke_learning(opts)?;
    let mut gcsv = Csv::new(&["iteration", "relative_gain_error"]);
    for &(i, e) in &gain_curve {
        gcsv.row(&[fmt_num(i), fmt_num(e)]);
    }
    gcsv.write(&dir.join("bradtke_learning.csv"))?;
    write_line_plot(
        &dir.join("bradtke_learning.svg"),
        &PlotSpec {
            title: "Bradtke's Q-learning on the cart-pole",
            x_label: "policy-iteration step",
            y_label: "‖K − K*‖ / ‖K*‖",
            x_scale: Scale::Linear,
            y_scale: Scale::Log,
        },
        &[Series { name: "Bradtke (LSTD on quadratic Q features)".into(), points: gain_curve, color: 0 }],
    )?;
    let ng_diff = natural_gradient_is_advantage(opts)?;
    let (j_star, curves) = tabular_learning(opts)?;
    let names = ["Sutton's actor-critic", "epsilon-soft SARSA", "NAC (LSTD-Q, min-norm)"];
    let mut lcsv = Csv::new(&["method", "steps", "J_norm", "relative_gap"]);
    let mut series = Vec::new();
    let mut gaps = Vec::new();
    for (i, (name, c)) in names.iter().zip(&curves).enumerate() {
        for &(s, j) in c {
            lcsv.row(&[name.to_string(), fmt_num(s), fmt_num(j), fmt_num((j_star - j) / j_star.abs())]);
        }
        let pts = c.iter().map(|&(s, j)| (s.max(1.0), ((j_star - j) / j_star.abs()).max(1e-6))).collect();
        series.push(Series { name: name.to_string(), points: pts, color: i });
        gaps.push(c.last().map_or(f64::NAN, |&(_, j)| (j_star - j) / j_star.abs()));
    }
    lcsv.write(&dir.join("tabular_learning.csv"))?;
    write_line_plot(
        &dir.join("tabular_learning.svg"),
        &PlotSpec {
            title: "GARNET(8 states, 3 actions): relative return gap of the learned policy",
            x_label: "environment steps",
            y_label: "(J* − J)/|J*| (normalized return)",
            x_scale: Scale::Log,
            y_scale: Scale::Log,
        },
        &series,
    )?;
    let claims = vec![
        Claim {
            id: "sec4.bradtke_step".into(),
            description: "One NAC step along the exact natural gradient with alpha = 1/(2 sigma^2 h) equals Bradtke's greedy gain".into(),
            target: "max_abs_diff <= 1e-8".into(),
            measured: json!({ "max_abs_diff": step_diff }),
            pass: step_diff <= 1e-8,
            kind: ClaimKind::Paper,
        },
        Claim {
            id: "sec4.bradtke_learning".into(),
            description: "Bradtke's Q-learning converges to the Riccati gain on the cart-pole".into(),
            target: "gain_rel_error <= 1e-3".into(),
            measured: json!({ "gain_rel_error": gain_err, "iterations": iterations }),
            pass: gain_err <= 1e-3,
            kind: ClaimKind::Paper,
        },
        Claim {
            id: "sec4.actor_critic".into(),
            description: "For the tabular Gibbs policy the natural gradient is the advantage (mod a per-state constant); Sutton's actor-critic learns a policy within 2% of the optimum".into(),
            target: "max_abs_diff <= 1e-8, final_return_gap <= 0.02".into(),
            measured: json!({ "max_abs_diff": ng_diff, "final_return_gap": gaps[0],
                              "sarsa_return_gap": gaps[1], "nac_return_gap": gaps[2] }),
            pass: ng_diff <= 1e-8 && gaps[0] <= 0.02,
            kind: ClaimKind::Paper,
        },
    ];
    let report = format!(
        "![Bradtke](bradtke_learning.svg)\n\n![tabular](tabular_learning.svg)\n\n\
         NAC step vs Bradtke's greedy gain: max |difference| {step_diff:.2e}. Bradtke's Q-learning: relative gain \
         error {gain_err:.2e} after {iterations} policy-iteration steps. Natural gradient vs advantage (mod per-state \
         constant): {ng_diff:.2e}. Final relative return gaps: actor-critic {:.4}, SARSA {:.4}, NAC {:.4}.",
        gaps[0], gaps[1], gaps[2]
    );
    Ok(ExperimentOutput {
        experiment: Experiment::Sec4,
        claims,
        files: [
            "bradtke_step.csv",
            "bradtke_learning.csv",
            "bradtke_learning.svg",
            "tabular_learning.csv",
            "tabular_learning.svg",
        ]
        .iter()
        .map(|f| format!("sec4/{f}"))
        .collect(),
        settings: json!({
            "bradtke": { "sigma_explore": 0.5, "samples_per_iteration": 200, "start": "K*(1.3, 0.7, 1.3, 1.3)" },
            "garnet": { "states": 8, "actions": 3, "branching": 3, "gamma": 0.9, "steps": 300_000 },
            "actor_critic": "alpha1 = 0.1/(1+t/1e4)^0.6, alpha2 = 0.5/(1+t/1e4)^0.6, restart 1-gamma, V0 = max R/(1-gamma)",
            "sarsa": "alpha = 0.5/(1+t/1e4)^0.6, temperature 1/(1+t/2e3) floored at 0.002, Q0 = max R/(1-gamma)",
            "nac": "alpha 0.5, beta 0, lambda 0, actor step every 2000 samples, min-norm LSTD-Q (rcond 1e-10)",
        }),
        report,
    })
}
