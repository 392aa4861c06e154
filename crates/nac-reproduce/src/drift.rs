//! The drift study of `cargo xtask bench --only drift [--quick]`: how far the recursive critic's natural gradient
//! drifts from the one a fresh inverse gives, as a function of the number of Sherman–Morrison
//! updates since the inverse was last exact (the last LU rebuild, or the restart from `δI` at
//! an actor update with `β = 0`), on the NAC benchmark workload ([`nac_workload`]) without and
//! with transition noise. The command writes `DIR/drift.json`; the figures are in
//! `docs/performance.md`.
//!
//! Two runs per workload: rebuilds never, and every 100 samples (the default
//! `NacParams::rebuild_every`). Before every step at which the critic holds at least `d`
//! samples and `κ₁(A) ≤ 10⁸` (a well-posed system, where a fresh inverse is a good
//! reference), the solution from the maintained inverse,
//! `w_rec`, is compared with the solution after a rebuild of a copy of the critic, `w_fresh`
//! (an LU inverse of the same accumulated `A`): `‖w_rec − w_fresh‖₂ / ‖w_fresh‖₂`, grouped by
//! the updates since the inverse was last exact. Rounding errors of Sherman–Morrison steps
//! add rather than compound (`docs/kernel.md`), so the drift after `k` updates without a
//! rebuild is what an interval of `k` would allow. The copies are taken outside the learner:
//! each run's trajectory is its own.

use crate::workloads::nac_workload;
use nac_algo::StepEvent;
use nac_algo::lstd_q::{CriticSolver, LstdQ};
use rand_pcg::Pcg64;

/// Largest `κ₁(A)` (the critic's condition estimate) at which a state is measured: beyond it
/// the fresh inverse's own error `~κ₁(A)·ε` is not small against the drift.
const MAX_CONDITION: f64 = 1e8;

/// Upper ends of the groups of "updates since the inverse was last exact".
const GROUPS: [usize; 8] = [25, 50, 100, 200, 400, 1000, 2000, usize::MAX];

/// The relative error of the recursive solution against a fresh one, `None` when either
/// solve fails (too few samples, a singular `A`).
fn drift_of(critic: &LstdQ) -> Option<f64> {
    let mut recursive = critic.clone();
    // only well-posed systems: where κ₁(A)·ε is large, a fresh inverse is no better a reference
    let condition = recursive.condition_estimate();
    if condition.is_nan() || condition > MAX_CONDITION {
        return None;
    }
    recursive.solve().ok()?;
    let mut fresh = critic.clone();
    fresh.rebuild().ok()?;
    fresh.solve().ok()?;
    let (a, b) = (recursive.natural_gradient(), fresh.natural_gradient());
    let diff: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt();
    let norm: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    (norm > 0.0 && diff.is_finite()).then_some(diff / norm)
}

/// Median, 99th percentile and maximum of a group's errors.
fn summary(mut e: Vec<f64>) -> serde_json::Value {
    e.sort_by(f64::total_cmp);
    let q = |p: f64| e.get(((e.len() as f64 - 1.0) * p).round() as usize).copied();
    serde_json::json!({ "measured_steps": e.len(), "median": q(0.5), "p99": q(0.99), "max": e.last() })
}

/// One NAC run of the benchmark workload with rebuilds every `interval` samples (0 = never):
/// the errors grouped by the updates since the inverse was last exact.
fn run_one(noise_sd: f64, interval: usize, steps: usize) -> Result<serde_json::Value, String> {
    let (env, mut nac) = nac_workload(noise_sd, CriticSolver::Recursive { delta: 1e-12 }, Some(interval))?;
    let d = nac.critic().dim();
    let mut rng = Pcg64::new(42, 1);
    let mut groups: Vec<Vec<f64>> = vec![Vec::new(); GROUPS.len()];
    let mut updates = 0usize;
    for _ in 0..steps {
        let samples = nac.critic().samples();
        if samples >= d {
            let since_exact = if interval > 0 { samples % interval } else { samples };
            if let Some(e) = drift_of(nac.critic()) {
                let g = GROUPS.iter().position(|&hi| since_exact <= hi).unwrap_or(GROUPS.len() - 1);
                groups[g].push(e);
            }
        }
        if let StepEvent::Update(_) =
            nac.step(&env, &mut rng).map_err(|e| format!("rebuild_every {interval}: {e}"))?
        {
            updates += 1;
        }
    }
    let by_group: Vec<serde_json::Value> = GROUPS
        .iter()
        .zip(groups)
        .filter(|(_, e)| !e.is_empty())
        .map(|(&hi, e)| {
            serde_json::json!({ "updates_since_exact_at_most": (hi < usize::MAX).then_some(hi), "errors": summary(e) })
        })
        .collect();
    Ok(
        serde_json::json!({ "rebuild_every": interval, "actor_updates": updates, "by_updates_since_exact": by_group }),
    )
}

/// Runs the study (5 000 steps per run with `quick`, else 100 000): the report of
/// `drift.json` (`steps_per_run`, `runs`) and a summary, a line per group.
pub fn run(quick: bool) -> Result<(serde_json::Value, String), String> {
    let steps = if quick { 5_000 } else { 100_000 };
    let mut runs = Vec::new();
    let mut text = format!(
        "drift of the recursive critic's w against a fresh inverse, by updates since the inverse was exact ({steps} steps per run):\n"
    );
    for noise_sd in [0.0, 0.001] {
        for interval in [0, 100] {
            let r = run_one(noise_sd, interval, steps)?;
            let fmt = |v: &serde_json::Value| v.as_f64().map_or("-".to_string(), |x| format!("{x:.2e}"));
            for g in r["by_updates_since_exact"].as_array().into_iter().flatten() {
                let hi = g["updates_since_exact_at_most"]
                    .as_u64()
                    .map_or("more".to_string(), |h| format!("<= {h}"));
                text += &format!(
                    "  noise {noise_sd}, rebuild_every {interval:>3}, updates {hi:>7}: max {}  p99 {}  median {}  ({} steps)\n",
                    fmt(&g["errors"]["max"]),
                    fmt(&g["errors"]["p99"]),
                    fmt(&g["errors"]["median"]),
                    g["errors"]["measured_steps"],
                );
            }
            runs.push(serde_json::json!({ "noise_sd": noise_sd, "run": r }));
        }
    }
    Ok((serde_json::json!({ "steps_per_run": steps, "runs": runs }), text))
}
