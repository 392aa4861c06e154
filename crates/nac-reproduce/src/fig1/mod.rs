//! Fig. 1: vanilla against natural gradients on the 1-D LQR `x' = x + u`.
//!
//! The landscape `J(k, σ)` of the policy `u ~ N(kx, σ²)` and the two exact gradient fields
//! (each arrow normalized: only direction matters; on the `σ = 0` row both fields are drawn
//! at `σ = 10⁻³`, where the natural gradient exists), with the two learning runs from
//! `(k, σ) = (−0.1, 0.9)`: `θ ← θ + 0.025·∇J_norm` and `θ ← θ + 0.025·w`, stopped when
//! `σ < 0.1`. The vanilla run ends on the `σ → 0` plateau before `k` is optimal; the natural
//! run reaches the optimum. Two variants: the toolbox's costs (`Q = 0.5`, `R = 0.05`,
//! `k* ≈ −0.912`), which the claims use, and the published figure's apparent ratio
//! `R/Q = 0.01` (`k* ≈ −0.990`).

mod field_plot;

pub use field_plot::{FieldPlot, field_plot_svg};

use crate::{Claim, ClaimKind, Experiment, ExperimentOutput};
use nac_algo::{
    AscentKind, Budget, ExactAscent, ExactAscentParams, ExactAscentUpdate, Executor, Pcg64, Termination,
};
use nac_env::{Lqr, LqrParams};
use nac_experiment::figure::Series;
use nac_experiment::output::{Csv, Files, fmt_num};
use nac_linalg::Matrix;
use nac_policy::{LinearGaussian, SigmaParam};
use serde_json::{Value, json};

/// The sizes of Fig. 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fig1Params {
    /// Points per axis of the landscape `J(k, σ)`.
    pub grid: usize,
    /// Arrows per axis of the gradient fields.
    pub arrows: usize,
}

impl Fig1Params {
    /// The full run's sizes (41 × 41 landscape, 21 × 21 arrows), or the quick run's (21, 11).
    pub fn new(quick: bool) -> Self {
        if quick { Self { grid: 21, arrows: 11 } } else { Self { grid: 41, arrows: 21 } }
    }
}

struct Variant {
    name: &'static str,
    q: f64,
    r: f64,
    k_range: (f64, f64),
    sigma_range: (f64, f64),
}

const VARIANTS: [Variant; 2] = [
    Variant { name: "toolbox", q: 0.5, r: 0.05, k_range: (-1.7, -0.1), sigma_range: (0.0, 1.0) },
    Variant { name: "published", q: 0.5, r: 0.005, k_range: (-2.0, 0.0), sigma_range: (0.0, 0.5) },
];

fn lqr(v: &Variant) -> Result<Lqr, String> {
    let one = |x: f64| Matrix::from_diag(&[x]);
    let mut p = LqrParams::new(one(1.0), one(1.0), one(v.q), one(v.r), 0.95);
    p.mu0 = Some(vec![0.3]);
    p.s0 = Some(one(1e-4));
    Lqr::new(p).map_err(|e| e.to_string())
}

struct RunResult {
    path: Vec<(f64, f64)>,
    steps: usize,
    reason: Termination,
}

fn learn(lqr: &Lqr, kind: AscentKind, max_updates: usize) -> Result<RunResult, String> {
    let policy = LinearGaussian::new(1, 1, &[-0.1], &[0.9], SigmaParam::Direct).map_err(|e| e.to_string())?;
    let mut params = ExactAscentParams::new(kind, 0.025);
    params.normalized = true;
    params.sigma_stop = Some(0.1);
    let mut asc = ExactAscent::new(params, lqr, policy).map_err(|e| e.to_string())?;
    let mut path = vec![(-0.1, 0.9)];
    // the exact learner draws no random number; the executor's interface takes a generator
    let out = Executor::new(Budget::updates(max_updates))
        .observe_every(1, |_: &ExactAscent, u: &ExactAscentUpdate| {
            path.push((u.theta[0], u.theta[1]));
            true
        })
        .run(&mut asc, lqr, &mut Pcg64::new(0, 0));
    Ok(RunResult { path, steps: out.updates, reason: out.reason })
}

/// Normalized direction of the vanilla (`natural = false`) or natural gradient at `(k, σ)`.
fn direction(lqr: &Lqr, k: f64, sigma: f64, natural: bool) -> Option<(f64, f64)> {
    let ev = lqr.evaluate(&Matrix::from_diag(&[k]), &[sigma]).ok()?;
    let d = if natural { ev.natural_gradient().ok()? } else { ev.grad_j_norm() };
    let n = (d[0] * d[0] + d[1] * d[1]).sqrt();
    (n > 0.0 && n.is_finite()).then(|| (d[0] / n, d[1] / n))
}

/// Runs Fig. 1: both variants' landscapes, fields and learning runs, and the claims (on the
/// toolbox variant). The exact learners draw no random number, so there is no seed.
pub fn run(params: &Fig1Params) -> Result<ExperimentOutput, String> {
    let (grid_n, arrows_n) = (params.grid, params.arrows);
    let mut claims = Vec::new();
    let mut files = Files::new();
    let mut report = String::new();
    let mut settings = Vec::new();
    for v in &VARIANTS {
        let lqr = lqr(v)?;
        let k_star = lqr.optimal().map_err(|e| e.to_string())?.k.get(0, 0);
        // the landscape J(k, σ)
        let mut land = Csv::new(&["k", "sigma", "J"]);
        let mut cells = Vec::new();
        let (k0, k1) = v.k_range;
        let (s0, s1) = v.sigma_range;
        let dk = (k1 - k0) / (grid_n - 1) as f64;
        let ds = (s1 - s0) / (grid_n - 1) as f64;
        for i in 0..grid_n {
            for j in 0..grid_n {
                let (k, s) = (k0 + i as f64 * dk, s0 + j as f64 * ds);
                let jv = lqr.expected_return(&Matrix::from_diag(&[k]), &[s]).unwrap_or(f64::NAN);
                land.row(&[fmt_num(k), fmt_num(s), fmt_num(jv)]);
                cells.push((k, s, jv));
            }
        }
        files.csv(format!("fig1/{}_landscape.csv", v.name), &land);
        // the two normalized fields on the arrow grid (k ∈ [−2, 0] for both variants)
        let mut field =
            Csv::new(&["k", "sigma", "vanilla_dk", "vanilla_dsigma", "natural_dk", "natural_dsigma"]);
        let (ak0, ak1) = (-2.0, 0.0);
        let mut arrows = [Vec::new(), Vec::new()];
        let len = 0.6 * (ak1 - ak0) / arrows_n as f64;
        let slen = 0.6 * (s1 - s0) / arrows_n as f64;
        for i in 0..arrows_n {
            for j in 0..arrows_n {
                let k = ak0 + (i as f64 + 0.5) * (ak1 - ak0) / arrows_n as f64;
                let s = (s0 + j as f64 * (s1 - s0) / (arrows_n - 1) as f64).max(1e-3);
                let van = direction(&lqr, k, s, false);
                let nat = direction(&lqr, k, s, true);
                let f = |d: Option<(f64, f64)>| {
                    d.map_or(("nan".to_string(), "nan".to_string()), |(a, b)| (fmt_num(a), fmt_num(b)))
                };
                let (va, vb) = f(van);
                let (na, nb) = f(nat);
                field.row(&[fmt_num(k), fmt_num(s), va, vb, na, nb]);
                for (slot, d) in [van, nat].into_iter().enumerate() {
                    if let Some((a, b)) = d {
                        // arrows in plot units: scale each axis by its range
                        let (ua, ub) = (a * len, b * slen);
                        let norm = ((ua / len).powi(2) + (ub / slen).powi(2)).sqrt().max(1e-12);
                        arrows[slot].push((k, s, ua / norm, ub / norm));
                    }
                }
            }
        }
        files.csv(format!("fig1/{}_fields.csv", v.name), &field);
        let vanilla = learn(&lqr, AscentKind::Vanilla, 100_000)?;
        let natural = learn(&lqr, AscentKind::Natural, 100_000)?;
        let mut runs = Csv::new(&["method", "step", "k", "sigma"]);
        for (name, r) in [("vanilla", &vanilla), ("natural", &natural)] {
            for (t, &(k, s)) in r.path.iter().enumerate() {
                runs.row(&[name.into(), t.to_string(), fmt_num(k), fmt_num(s)]);
            }
        }
        files.csv(format!("fig1/{}_runs.csv", v.name), &runs);
        for (slot, title) in [(0, "vanilla"), (1, "natural")] {
            let svg = field_plot_svg(&FieldPlot {
                title: &format!("Fig. 1 ({} variant): {title} gradient field and learning runs", v.name),
                x_label: "gain k",
                y_label: "exploration σ",
                cells: cells.clone(),
                cell_half: (dk / 2.0, ds / 2.0),
                arrows: arrows[slot].clone(),
                paths: vec![
                    Series {
                        name: format!("vanilla ({} steps)", vanilla.steps),
                        points: vanilla.path.clone(),
                        color: 1,
                    },
                    Series {
                        name: format!("natural ({} steps)", natural.steps),
                        points: natural.path.clone(),
                        color: 2,
                    },
                    Series {
                        name: format!("k* = {k_star:.3}"),
                        points: vec![(k_star, s0), (k_star, s1)],
                        color: 4,
                    },
                ],
                x_range: (-2.0, 0.0),
                y_range: (s0, s1),
            })?;
            files.add(format!("fig1/{}_{title}.svg", v.name), svg);
        }
        let measured = |r: &RunResult| -> Value {
            let (k, s) = *r.path.last().unwrap_or(&(f64::NAN, f64::NAN));
            json!({ "final_k": k, "final_sigma": s, "k_star": k_star, "steps": r.steps })
        };
        report.push_str(&format!(
            "### {} variant (Q = {}, R = {}, k* = {k_star:.3})\n\n![vanilla]({}_vanilla.svg)\n\n![natural]({}_natural.svg)\n\n\
             Vanilla: {} steps to k = {:.3}, σ = {:.3} (stopped: {:?}). Natural: {} steps to k = {:.3}, \
             σ = {:.3} (stopped: {:?}).\n\n",
            v.name,
            v.q,
            v.r,
            v.name,
            v.name,
            vanilla.steps,
            vanilla.path.last().map_or(f64::NAN, |p| p.0),
            vanilla.path.last().map_or(f64::NAN, |p| p.1),
            vanilla.reason,
            natural.steps,
            natural.path.last().map_or(f64::NAN, |p| p.0),
            natural.path.last().map_or(f64::NAN, |p| p.1),
            natural.reason,
        ));
        settings.push(json!({ "variant": v.name, "Q": v.q, "R": v.r, "gamma": 0.95, "x0": "N(0.3, 1e-4)",
                              "start": [-0.1, 0.9], "rate": 0.025, "stop": "sigma < 0.1", "objective": "J_norm" }));
        if v.name == "toolbox" {
            let vk = vanilla.path.last().map_or(f64::NAN, |p| p.0);
            let nk = natural.path.last().map_or(f64::NAN, |p| p.0);
            claims.push(Claim {
                id: "fig1.vanilla".into(),
                description: "Vanilla gradients reach the sigma -> 0 plateau before k is optimal (premature convergence)".into(),
                target: "|final_k - k_star| >= 0.2 |k_star| (the run stops when sigma < 0.1)".into(),
                measured: measured(&vanilla),
                pass: (vk - k_star).abs() >= 0.2 * k_star.abs(),
                kind: ClaimKind::Paper,
            });
            claims.push(Claim {
                id: "fig1.natural".into(),
                description: "Natural gradients lead to the optimum".into(),
                target: "|final_k - k_star| <= 0.03 |k_star| (the run stops when sigma < 0.1)".into(),
                measured: measured(&natural),
                pass: (nk - k_star).abs() <= 0.03 * k_star.abs(),
                kind: ClaimKind::Paper,
            });
        }
    }
    Ok(ExperimentOutput { experiment: Experiment::Fig1, claims, files, settings: json!(settings), report })
}
