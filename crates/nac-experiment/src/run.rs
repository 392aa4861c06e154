//! Running a prepared experiment's trials (in parallel, gathered in trial order) and writing
//! a finished run's files: `curve.csv`, `summary.json`, `curve.svg`, `config.toml` and
//! `manifest.json` (the outputs of `cargo xtask run`, documented in `docs/configs.md`).

use crate::build;
use crate::figure::{Figure, PlotSpec, Scale, Series};
use crate::output::{Csv, Files, fmt_num, write_atomic, write_json};
use crate::prepare::{self, Overrides, Prepared};
use crate::trial::{self, TrialOutcome, num};
use rayon::prelude::*;
use serde_json::{Value, json};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Files every run writes, besides `manifest.json`.
pub const OUTPUT_FILES: [&str; 4] = ["config.toml", "curve.csv", "summary.json", "curve.svg"];

/// At most this many trials are drawn in the plot.
const PLOTTED_TRIALS: usize = 10;

/// What a finished run reports.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// A few lines for the terminal.
    pub text: String,
    /// The trials.
    pub outcomes: Vec<TrialOutcome>,
}

/// Validates, runs and writes one config given as text. `label` names the file in error
/// messages; every error is one line.
pub fn run_source(
    src: &str,
    label: &str,
    default_name: &str,
    out: &Path,
    ov: Overrides,
) -> Result<RunReport, String> {
    let p = prepare::prepare(src, default_name, ov).map_err(|e| e.render(label, src))?;
    let t = Instant::now();
    let outcomes = execute(&p);
    let seconds = t.elapsed().as_secs_f64();
    write_outputs(&p, &outcomes, src, out)?;
    write_manifest(out, label, rayon::current_num_threads(), seconds)?;
    for o in outcomes.iter().filter(|o| matches!(o.termination, "error" | "diverged")) {
        eprintln!("trial {}: {}: {}", o.trial, o.termination, o.detail.as_deref().unwrap_or(""));
    }
    let text = report_text(&p, &outcomes, seconds, out);
    Ok(RunReport { text, outcomes })
}

/// The terminal report of a finished run written into `out`.
pub fn report_text(p: &Prepared, outcomes: &[TrialOutcome], seconds: f64, out: &Path) -> String {
    let finals: Vec<f64> = outcomes.iter().filter_map(TrialOutcome::final_j).collect();
    let mut text = format!(
        "{}: {} trial(s) of {} on {} in {seconds:.1} s",
        p.name,
        outcomes.len(),
        p.config.algorithm.kind(),
        p.config.environment.kind()
    );
    if let Some(m) = median(&finals) {
        text.push_str(&format!("; median final J = {}", fmt_num(m)));
    }
    if let Some(js) = p.j_star {
        text.push_str(&format!(" (J* = {})", fmt_num(js)));
    }
    text.push_str(&format!("\nwrote {}", out.display()));
    text
}

/// Writes `manifest.json`: the command line, the config's label, the thread count, the wall
/// time and the crate version (the only file that differs between two runs of a config).
pub fn write_manifest(out: &Path, label: &str, threads: usize, seconds: f64) -> Result<(), String> {
    let manifest = json!({
        "command": std::env::args().collect::<Vec<_>>(),
        "config": label,
        "threads": threads,
        "seconds": seconds,
        "nac_version": env!("CARGO_PKG_VERSION"),
    });
    write_json(&out.join("manifest.json"), &manifest)
}

/// Runs every trial in parallel; the result is in trial order (the same bits whatever the
/// thread count: each trial draws only from its own streams).
pub fn execute(p: &Prepared) -> Vec<TrialOutcome> {
    (0..p.trials).into_par_iter().map(|t| trial::run_trial(p, t)).collect()
}

/// [`execute`] that gives up once `cancel` is set: the running trials stop at their next
/// update, the others do not start, and the result is `None` (nothing to write).
pub fn execute_cancellable(p: &Prepared, cancel: &AtomicBool) -> Option<Vec<TrialOutcome>> {
    let outcomes: Vec<TrialOutcome> = (0..p.trials)
        .into_par_iter()
        .map(|t| {
            if cancel.load(Ordering::Relaxed) {
                TrialOutcome::failed(t, "cancelled".into())
            } else {
                trial::run_trial_cancellable(p, t, cancel)
            }
        })
        .collect();
    (!cancel.load(Ordering::Relaxed)).then_some(outcomes)
}

/// The median of `v` (the mean of the middle two for an even count), `None` when empty.
pub fn median(v: &[f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    Some(if n % 2 == 1 { s[n / 2] } else { 0.5 * (s[n / 2 - 1] + s[n / 2]) })
}

fn opt_num(v: Option<f64>) -> Value {
    v.map_or(Value::Null, num)
}

fn cell(v: Option<f64>) -> String {
    v.map(fmt_num).unwrap_or_default()
}

/// Writes `config.toml` (a copy of `src`), `curve.csv`, `summary.json` and `curve.svg` of the
/// finished trials `outcomes` into `out` (created if missing), each file atomically.
pub fn write_outputs(p: &Prepared, outcomes: &[TrialOutcome], src: &str, out: &Path) -> Result<(), String> {
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    write_atomic(&out.join("config.toml"), src.as_bytes())?;

    let mut csv = Csv::new(&["trial", "update", "steps", "j", "j_estimate"]);
    for o in outcomes {
        for pt in &o.curve {
            csv.row(&[
                o.trial.to_string(),
                pt.update.to_string(),
                pt.steps.to_string(),
                cell(pt.j),
                cell(pt.j_estimate),
            ]);
        }
    }
    write_json(&out.join("summary.json"), &summary(p, outcomes)?)?;
    let mut files = Files::new();
    files.figure("curve", &figure(p, outcomes), Some(&csv))?;
    files.write_into(out)
}

/// The `summary.json` of a run: per trial the termination, counts, parameters, `J` and
/// `J/J*`, diagnostics; the aggregate; the parsed config.
pub fn summary(p: &Prepared, outcomes: &[TrialOutcome]) -> Result<Value, String> {
    let j_star = p.j_star;
    let ratio = |j: Option<f64>| match (j, j_star) {
        (Some(j), Some(s)) if s != 0.0 => Some(j / s),
        _ => None,
    };
    let finals: Vec<f64> = outcomes.iter().filter_map(TrialOutcome::final_j).collect();
    let count = |t: &str| outcomes.iter().filter(|o| o.termination == t).count();
    let trials: Vec<Value> = outcomes
        .iter()
        .map(|o| {
            let fj = o.final_j();
            json!({
                "trial": o.trial,
                "termination": o.termination,
                "detail": o.detail,
                "steps": o.steps,
                "updates": o.updates,
                "initial_params": o.initial_params.iter().map(|v| num(*v)).collect::<Vec<_>>(),
                "final_params": o.final_params.iter().map(|v| num(*v)).collect::<Vec<_>>(),
                "initial_j": opt_num(o.curve.first().and_then(|p| p.j)),
                "final_j": opt_num(fj),
                "final_j_over_j_star": opt_num(ratio(fj)),
                "final_policy_stable": o.final_policy_stable,
                "diagnostics": Value::Object(o.diagnostics.clone()),
            })
        })
        .collect();
    let mut terminations = serde_json::Map::new();
    for t in outcomes.iter().map(|o| o.termination) {
        terminations.entry(t.to_string()).or_insert_with(|| Value::from(count(t)));
    }
    Ok(json!({
        "name": p.name,
        "algorithm": p.config.algorithm.kind(),
        "environment": p.config.environment.kind(),
        "seed": p.config.seed,
        "trials": outcomes.len(),
        "j_star": opt_num(j_star),
        "j_is": if matches!(p.oracle, build::Oracle::None) { "none (no oracle for this environment)" }
                else if matches!(p.algo, prepare::AlgoPlan::Bradtke(_)) { "the oracle's J of the greedy gain with sigma = 0" }
                else { "the oracle's J (unnormalized) of the current policy" },
        "aggregate": {
            "final_j_median": opt_num(median(&finals)),
            "final_j_min": opt_num(finals.iter().copied().reduce(f64::min)),
            "final_j_max": opt_num(finals.iter().copied().reduce(f64::max)),
            "final_j_over_j_star_median": opt_num(ratio(median(&finals))),
            "terminations": terminations,
        },
        "results": trials,
        "config": serde_json::to_value(&p.config).map_err(|e| e.to_string())?,
    }))
}

/// The run's figure: the first trials' curves, `(J* − J)/|J*|` where `J*` is known.
fn figure(p: &Prepared, outcomes: &[TrialOutcome]) -> Figure {
    let by_steps = p.config.algorithm.samples();
    let gap = p.j_star.filter(|s| s.is_finite() && *s != 0.0);
    let series: Vec<Series> = outcomes
        .iter()
        .take(PLOTTED_TRIALS)
        .map(|o| Series {
            name: format!("trial {}", o.trial),
            points: o
                .curve
                .iter()
                .filter_map(|pt| {
                    let x = if by_steps { pt.steps as f64 } else { pt.update as f64 };
                    let y = match gap {
                        Some(s) => pt.j.map(|j| (s - j) / s.abs()),
                        None => pt.j.or(pt.j_estimate),
                    }?;
                    Some((x, y))
                })
                .collect(),
            color: o.trial,
        })
        .collect();
    let shown = if outcomes.len() > PLOTTED_TRIALS {
        format!(" (first {PLOTTED_TRIALS} of {} trials)", outcomes.len())
    } else {
        String::new()
    };
    let title =
        format!("{}: {} on {}{shown}", p.name, p.config.algorithm.kind(), p.config.environment.kind());
    let spec = PlotSpec {
        title: &title,
        x_label: if by_steps { "environment steps" } else { "updates" },
        y_label: match (gap, matches!(p.oracle, build::Oracle::None)) {
            (Some(_), _) => "(J* - J) / |J*|",
            (None, true) => "estimated J",
            (None, false) => "J",
        },
        x_scale: Scale::Linear,
        y_scale: if gap.is_some() { Scale::Log } else { Scale::Linear },
    };
    Figure::lines(spec, series)
}
