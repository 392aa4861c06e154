//! Endnote 1: the all-action matrix `F(θ)` equals the Fisher information of the trajectory
//! distribution.
//!
//! Trajectories start from the start distribution and stop with probability `1 − γ` after
//! each step (a geometric horizon). Then `Ĝ = (1 − γ) · mean[(Σ_t ψ_t)(Σ_t ψ_t)ᵀ]`, the
//! scaled outer product of the *summed* scores (the trajectory Fisher information), is an
//! unbiased estimate of the normalized all-action matrix `F` of the LQR oracle, because the
//! cross terms `E[ψ_s ψ_tᵀ]`, `s ≠ t`, vanish. The two are compared block by block, since
//! one relative Frobenius error over the whole matrix is dominated by the σ block (`2/σ²`
//! per input) and would hide a large error in the gain block: the gain block
//! `‖Ĝ_KK − F_KK‖_F/‖F_KK‖_F`, the σ block likewise, and the cross terms (zero in `F`)
//! relative to the geometric mean of the two diagonal blocks' norms,
//! `‖Ĝ_Kσ‖_F/√(‖F_KK‖_F‖F_σσ‖_F)`. Each must be within tolerance.

use crate::{Claim, ClaimKind, Experiment, ExperimentOutput, Progress, rng_for};
use nac_env::{Environment, Lqr, LqrParams};
use nac_experiment::figure::{Figure, PlotSpec, Scale, Series};
use nac_experiment::output::{Csv, Files, fmt_num};
use nac_linalg::Matrix;
use nac_policy::{LinearGaussian, Policy, SigmaParam};
use rand::RngExt;
use rayon::prelude::*;
use serde_json::json;

/// Trajectories per parallel chunk (each chunk has its own random stream).
const CHUNK: usize = 2_000;
/// The tolerance of each block's relative error.
pub const BLOCK_TOLERANCE: f64 = 0.05;

/// Relative errors of the estimate `g` against the oracle `f` by block, for parameters
/// `θ = [vec(K) (first `nk`); σ (the rest)]`: `(gain block, σ block, cross terms)` (see the
/// module documentation).
pub fn block_errors(g: &[f64], f: &[f64], np: usize, nk: usize) -> (f64, f64, f64) {
    let mut sums = [0.0f64; 3]; // squared differences: KK, σσ, cross
    let mut norms = [0.0f64; 2]; // squared norms of F_KK, F_σσ
    for i in 0..np {
        for j in 0..np {
            let (d, fv) = (g[i * np + j] - f[i * np + j], f[i * np + j]);
            let block = match (i < nk, j < nk) {
                (true, true) => 0,
                (false, false) => 1,
                _ => 2,
            };
            sums[block] += d * d;
            if block < 2 {
                norms[block] += fv * fv;
            }
        }
    }
    let (nkk, nss) = (norms[0].sqrt(), norms[1].sqrt());
    (sums[0].sqrt() / nkk, sums[1].sqrt() / nss, sums[2].sqrt() / (nkk * nss).sqrt())
}

struct Case {
    name: &'static str,
    lqr: Lqr,
    k: Vec<f64>,
    sigma: Vec<f64>,
}

fn cases() -> Result<Vec<Case>, String> {
    let e = |e: nac_env::EnvError| e.to_string();
    let one = |v: f64| Matrix::from_diag(&[v]);
    // the Fig. 1 system
    let mut p1 = LqrParams::new(one(1.0), one(1.0), one(0.5), one(0.05), 0.95);
    p1.mu0 = Some(vec![0.3]);
    p1.s0 = Some(one(1e-4));
    // a two-state, two-input system with process noise
    let a = Matrix::from_rows(&[vec![0.9, 0.2], vec![-0.1, 0.8]]).map_err(|e| e.to_string())?;
    let b = Matrix::from_rows(&[vec![1.0, 0.0], vec![0.3, 0.5]]).map_err(|e| e.to_string())?;
    let mut p2 = LqrParams::new(a, b, Matrix::identity(2), Matrix::from_diag(&[0.1, 0.2]), 0.9);
    p2.s0 = Some(Matrix::identity(2));
    p2.w = Some(Matrix::identity(2).scaled(0.01));
    Ok(vec![
        Case { name: "fig1-lqr", lqr: Lqr::new(p1).map_err(e)?, k: vec![-0.5], sigma: vec![0.5] },
        Case {
            name: "two-input-lqr",
            lqr: Lqr::new(p2).map_err(e)?,
            k: vec![-0.4, -0.1, 0.0, -0.3],
            sigma: vec![0.4, 0.6],
        },
    ])
}

/// Sums of `(Σψ)(Σψ)ᵀ` over `count` geometric-horizon trajectories of one stream.
fn chunk_sum(case: &Case, policy: &LinearGaussian, count: usize, seed: u64, index: u64) -> Vec<f64> {
    let (n, m, np) = (case.lqr.n(), case.lqr.m(), policy.num_params());
    let gamma = case.lqr.gamma();
    let mut rng = rng_for(seed, &format!("endnote1-{}", case.name), index);
    let (mut x, mut xn, mut u) = (vec![0.0; n], vec![0.0; n], vec![0.0; m]);
    let (mut psi, mut total) = (vec![0.0; np], vec![0.0; np]);
    let mut acc = vec![0.0; np * np];
    for _ in 0..count {
        case.lqr.reset(&mut rng, &mut x);
        total.fill(0.0);
        loop {
            policy.sample(&x, &mut rng, &mut u);
            policy.score(&x, &u, &mut psi);
            for (t, p) in total.iter_mut().zip(&psi) {
                *t += p;
            }
            case.lqr.step(&x, &u, &mut rng, &mut xn);
            std::mem::swap(&mut x, &mut xn);
            if rng.random::<f64>() >= gamma {
                break;
            }
        }
        for i in 0..np {
            for j in 0..np {
                acc[i * np + j] += total[i] * total[j];
            }
        }
    }
    acc
}

/// The size of the Endnote 1 check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Endnote1Params {
    /// Trajectories per case (a multiple of the chunk of 2 000 trajectories per stream).
    pub trajectories: usize,
}

impl Endnote1Params {
    /// 400 000 trajectories per case, or 40 000 in the quick run.
    pub fn new(quick: bool) -> Self {
        Self { trajectories: if quick { 40_000 } else { 400_000 } }
    }
}

/// Runs the Endnote 1 check from the master `seed`.
pub fn run(params: &Endnote1Params, seed: u64, progress: &dyn Progress) -> Result<ExperimentOutput, String> {
    let n_traj = params.trajectories;
    if n_traj < CHUNK {
        return Err(format!("endnote1: {n_traj} trajectories, fewer than one chunk of {CHUNK}"));
    }
    let mut case_lines = String::from(
        "| case | dim θ | trajectories | relative Frobenius error | gain block | σ block | cross terms |\n|---|---|---|---|---|---|---|\n",
    );
    let mut worst: f64 = 0.0;
    let mut worst_blocks = [0.0f64; 3];
    let mut per_case = Vec::new();
    let mut entries = Csv::new(&["case", "row", "col", "oracle_F", "monte_carlo_G"]);
    let mut conv = Csv::new(&["case", "trajectories", "relative_frobenius_error"]);
    let mut series = Vec::new();
    for (ci, case) in cases()?.into_iter().enumerate() {
        let (n, m) = (case.lqr.n(), case.lqr.m());
        let policy =
            LinearGaussian::new(n, m, &case.k, &case.sigma, SigmaParam::Direct).map_err(|e| e.to_string())?;
        let kmat = Matrix::from_row_major(m, n, case.k.clone()).map_err(|e| e.to_string())?;
        let f =
            case.lqr.evaluate(&kmat, &case.sigma).and_then(|ev| ev.fisher()).map_err(|e| e.to_string())?;
        let np = policy.num_params();
        let chunks = n_traj / CHUNK;
        progress.stage(chunks, &format!("endnote1 {}", case.name));
        let sums: Vec<Vec<f64>> = (0..chunks)
            .into_par_iter()
            .map(|c| {
                let s = chunk_sum(&case, &policy, CHUNK, seed, c as u64);
                progress.tick();
                s
            })
            .collect();
        progress.finish();
        // running estimate after each chunk, accumulated in chunk order (deterministic)
        let gamma = case.lqr.gamma();
        let mut acc = vec![0.0; np * np];
        let mut err = f64::NAN;
        let fnorm = f.frobenius_norm();
        let mut pts = Vec::new();
        for (c, s) in sums.iter().enumerate() {
            for (a, v) in acc.iter_mut().zip(s) {
                *a += v;
            }
            let count = ((c + 1) * CHUNK) as f64;
            let diff: f64 = acc
                .iter()
                .zip(f.as_slice())
                .map(|(a, fv)| {
                    let g = (1.0 - gamma) * a / count;
                    (g - fv) * (g - fv)
                })
                .sum::<f64>()
                .sqrt();
            err = diff / fnorm;
            conv.row(&[case.name.into(), format!("{}", (c + 1) * CHUNK), fmt_num(err)]);
            pts.push((count, err));
        }
        let count = (chunks * CHUNK) as f64;
        let g: Vec<f64> = acc.iter().map(|a| (1.0 - gamma) * a / count).collect();
        let (e_kk, e_ss, e_x) = block_errors(&g, f.as_slice(), np, n * m);
        for (w, e) in worst_blocks.iter_mut().zip([e_kk, e_ss, e_x]) {
            *w = w.max(e);
        }
        per_case
            .push(json!({ "case": case.name, "gain_block": e_kk, "sigma_block": e_ss, "cross_terms": e_x,
                              "frobenius": err }));
        for i in 0..np {
            for j in 0..np {
                entries.row(&[
                    case.name.into(),
                    i.to_string(),
                    j.to_string(),
                    fmt_num(f.get(i, j)),
                    fmt_num((1.0 - gamma) * acc[i * np + j] / count),
                ]);
            }
        }
        series.push(Series { name: format!("{} (dim θ = {np})", case.name), points: pts, color: ci });
        worst = worst.max(err);
        case_lines.push_str(&format!(
            "| {} | {np} | {} | {err:.4} | {e_kk:.4} | {e_ss:.4} | {e_x:.4} |\n",
            case.name,
            chunks * CHUNK
        ));
    }
    let mut files = Files::new();
    files.csv("endnote1/fisher_entries.csv", &entries);
    // the 1/√N reference line through the first point of the first series
    if let Some(&(x0, y0)) = series.first().and_then(|s| s.points.first()) {
        let last = series[0].points.last().map_or(x0, |p| p.0);
        series.push(Series {
            name: "∝ 1/√N".into(),
            points: vec![(x0, y0), (last, y0 * (x0 / last).sqrt())],
            color: 5,
        });
    }
    let figure = Figure::lines(
        PlotSpec {
            title: "Endnote 1: trajectory Fisher information vs all-action matrix",
            x_label: "trajectories N",
            y_label: "relative Frobenius error ‖Ĝ − F‖ / ‖F‖",
            x_scale: Scale::Log,
            y_scale: Scale::Log,
        },
        series,
    );
    files.figure("endnote1/convergence", &figure, Some(&conv))?;
    let claim = Claim {
        id: "endnote1.fisher".into(),
        description: "The Monte Carlo trajectory Fisher information (1 - gamma) mean[(sum psi)(sum psi)^T] over \
                      geometric-horizon trajectories compared with the LQR oracle's all-action matrix F (Eq. 6), \
                      block by block"
            .into(),
        target: format!(
            "on every case: gain-block, sigma-block and cross-term relative errors each <= {BLOCK_TOLERANCE}"
        ),
        measured: json!({ "gain_block": worst_blocks[0], "sigma_block": worst_blocks[1], "cross_terms": worst_blocks[2],
                          "max_rel_frobenius": worst, "per_case": per_case, "trajectories_per_case": n_traj }),
        pass: worst_blocks.iter().all(|e| *e <= BLOCK_TOLERANCE),
        kind: ClaimKind::Paper,
    };
    Ok(ExperimentOutput {
        experiment: Experiment::Endnote1,
        claims: vec![claim],
        files,
        settings: json!({ "trajectories": n_traj, "horizon": "geometric, stop with probability 1 - gamma after each step",
                          "estimator": "(1 - gamma) * mean of outer products of summed scores" }),
        report: format!(
            "![convergence](convergence.svg)\n\n{case_lines}\nLargest relative Frobenius error over the cases: \
             {worst:.4} with {n_traj} trajectories each; the error falls like 1/√N, as a Monte Carlo error should. \
             Largest block errors: gain {:.4}, σ {:.4}, cross terms {:.4} (each must be ≤ {BLOCK_TOLERANCE}).",
            worst_blocks[0], worst_blocks[1], worst_blocks[2]
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 32% error in the gain block of a Fig. 1-like F (F_kk small, F_σσ = 2/σ² large)
    /// passes a whole-matrix Frobenius rule at 5% but fails the per-block rule.
    #[test]
    fn a_gain_block_error_fails_even_when_the_whole_matrix_looks_close() {
        let f: [f64; 4] = [0.36, 0.0, 0.0, 8.0];
        let g: [f64; 4] = [0.36 * 1.32, 0.0, 0.0, 8.0];
        let whole = (g[0] - f[0]).abs() / (f[0] * f[0] + f[3] * f[3]).sqrt();
        assert!(whole < BLOCK_TOLERANCE);
        let (kk, ss, x) = block_errors(&g, &f, 2, 1);
        assert!((kk - 0.32).abs() < 1e-12 && ss == 0.0 && x == 0.0);
        // a cross term the size of 10% of the geometric mean fails too
        let g = [0.36, 0.17, 0.17, 8.0];
        let (_, _, x) = block_errors(&g, &f, 2, 1);
        assert!(x > BLOCK_TOLERANCE);
    }
}
