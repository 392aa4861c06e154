//! `aggregate`: statistics of a sweep's trials across seeds, per grid point, from the trial
//! directories alone (wherever they were produced: one machine, shards of a job array, Ray).
//!
//! Per grid point, over the seeds whose trial finished without error: the final `J/J*` and
//! the environment steps (updates, for the sample-free learners) until the policy is within
//! 1% of `J*` (`(J* − J)/|J*| ≤ 0.01`; `+∞` for a trial that never gets there), each as
//! median, mean and interquartile mean with percentile-bootstrap 95% intervals from seeded
//! generators ([`crate::stats`]). A trial that ended with `termination = "error"` is counted
//! in `errors` and never averaged in; a trial not (yet) run is counted in `missing`.
//!
//! Outputs (in `OUT`, default `DIR/aggregate`): `aggregate.csv` (every number),
//! `ranking.md` (the grid points ranked by the median final `J/J*`, closest to 1 first) and
//! `curves*.svg` (median `(J* − J)/|J*|` over seeds with its 95% band, one line per value of
//! the first axis, one figure per combination of the other axes' values). The same trials
//! give the same bytes, whatever produced them.

use crate::figure::{Band, Figure, PlotSpec, Scale};
use crate::output::{Csv, fmt_num, write_atomic};
use crate::seed::rng_for;
use crate::stats::{Estimate, Statistic, bootstrap};
use crate::sweep::{SWEEP_FILE, SweepError, TRIAL_FILE, TRIALS_DIR};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Master seed of the bootstrap's generators.
pub const BOOTSTRAP_SEED: u64 = 2003;
/// The threshold of "steps to reach 1% of `J*`".
pub const THRESHOLD: f64 = 0.01;
/// Points of the curves' common x grid.
const CURVE_POINTS: usize = 101;

/// Options of [`aggregate`].
#[derive(Debug, Clone, Copy)]
pub struct AggregateOptions {
    /// Bootstrap resamples per interval (default 2000).
    pub resamples: usize,
}

impl Default for AggregateOptions {
    fn default() -> Self {
        Self { resamples: 2000 }
    }
}

/// `(field, value)` per axis.
type AxisValues = Vec<(String, Value)>;

/// One finished trial, as read from its directory.
#[derive(Debug, Clone)]
struct TrialData {
    error: bool,
    ratio: Option<f64>,
    j_star: Option<f64>,
    /// `(update, steps, j)` rows of the curve.
    curve: Vec<(f64, f64, Option<f64>)>,
}

/// One grid point's statistics.
#[derive(Debug, Clone)]
pub struct PointStats {
    /// Grid index.
    pub point: usize,
    /// `(field, value)` per axis.
    pub values: Vec<(String, Value)>,
    /// Trials of the point (its seeds).
    pub trials: usize,
    /// Finished without error (the sample of the statistics).
    pub finished: usize,
    /// Ended with `termination = "error"`.
    pub errors: usize,
    /// Not found in the directory.
    pub missing: usize,
    /// Final `J/J*`: median, mean, IQM.
    pub ratio: [Estimate; 3],
    /// Steps (or updates) to reach 1% of `J*`: median, mean, IQM.
    pub to_threshold: [Estimate; 3],
    /// Trials that reached 1% of `J*`.
    pub reached: usize,
}

/// What [`aggregate`] computed and wrote.
#[derive(Debug, Clone)]
pub struct AggregateReport {
    /// Per grid point, in grid order.
    pub points: Vec<PointStats>,
    /// The Markdown ranking (also `ranking.md`).
    pub markdown: String,
    /// Files written, relative to the output directory.
    pub files: Vec<String>,
}

fn jnum(v: &Value) -> Option<f64> {
    match v {
        Value::Number(n) => n.as_f64(),
        Value::String(s) => match s.as_str() {
            "inf" => Some(f64::INFINITY),
            "-inf" => Some(f64::NEG_INFINITY),
            "nan" => Some(f64::NAN),
            _ => None,
        },
        _ => None,
    }
}

fn read_json(path: &Path) -> Result<Value, SweepError> {
    let text = std::fs::read_to_string(path).map_err(|e| SweepError::Io {
        path: path.to_path_buf(),
        message: format!("not a finished trial: {e}"),
    })?;
    serde_json::from_str(&text).map_err(|e| SweepError::Io {
        path: path.to_path_buf(),
        message: format!("not a finished trial: {e}"),
    })
}

fn bad(path: &Path, message: impl Into<String>) -> SweepError {
    SweepError::Io { path: path.to_path_buf(), message: message.into() }
}

fn read_trial(dir: &Path, id: &str, key: &str) -> Result<TrialData, SweepError> {
    let record = read_json(&dir.join(TRIAL_FILE))?;
    if record["sweep_id"].as_str() != Some(id) || record["key"].as_str() != Some(key) {
        return Err(bad(&dir.join(TRIAL_FILE), format!("is not trial {key} of sweep {id}")));
    }
    let summary = read_json(&dir.join("summary.json"))?;
    let result = &summary["results"][0];
    let error = record["termination"].as_str() == Some("error");
    if !error && result.is_null() {
        return Err(bad(&dir.join("summary.json"), "not a finished trial: no result"));
    }
    let csv_path = dir.join("curve.csv");
    let csv = std::fs::read_to_string(&csv_path)
        .map_err(|e| bad(&csv_path, format!("not a finished trial: {e}")))?;
    let mut lines = csv.lines();
    if lines.next() != Some("trial,update,steps,j,j_estimate") {
        return Err(bad(&csv_path, "not a finished trial: unexpected header"));
    }
    let mut curve = Vec::new();
    for (i, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        let parse = |s: &str| -> Option<f64> {
            match s {
                "inf" => Some(f64::INFINITY),
                "-inf" => Some(f64::NEG_INFINITY),
                s => s.parse().ok(),
            }
        };
        let (Some(u), Some(s)) = (cells.get(1).and_then(|c| parse(c)), cells.get(2).and_then(|c| parse(c)))
        else {
            return Err(bad(&csv_path, format!("not a finished trial: bad row {}", i + 2)));
        };
        curve.push((u, s, cells.get(3).and_then(|c| parse(c))));
    }
    Ok(TrialData {
        error,
        ratio: jnum(&result["final_j_over_j_star"]),
        j_star: jnum(&summary["j_star"]),
        curve,
    })
}

/// The gap `(J* − J)/|J*|` of a row.
fn gap(j: Option<f64>, j_star: f64) -> Option<f64> {
    j.map(|j| if j == f64::NEG_INFINITY { f64::INFINITY } else { (j_star - j) / j_star.abs() })
}

/// The gap at `x` of a trial: its last recorded row at or before `x` (the policy in force).
fn gap_at(curve: &[(f64, f64, Option<f64>)], by_steps: bool, x: f64, j_star: f64) -> Option<f64> {
    let xs = |r: &(f64, f64, Option<f64>)| if by_steps { r.1 } else { r.0 };
    let i = curve.partition_point(|r| xs(r) <= x);
    (i > 0).then(|| gap(curve[i - 1].2, j_star)).flatten()
}

fn estimates(values: &[f64], tag: &str, point: usize, resamples: usize) -> [Estimate; 3] {
    Statistic::ALL.map(|s| {
        let mut rng = rng_for(BOOTSTRAP_SEED, &format!("aggregate/{tag}/{}", s.name()), point as u64);
        bootstrap(values, s, resamples, &mut rng)
    })
}

/// A number for the Markdown table: 4 significant digits.
fn short(v: f64) -> String {
    if !v.is_finite() {
        return fmt_num(v);
    }
    if v == 0.0 {
        return "0".into();
    }
    let digits = (3 - v.abs().log10().floor() as i32).max(0) as usize;
    if v.abs() >= 1e6 || v.abs() < 1e-3 { format!("{v:.3e}") } else { format!("{v:.digits$}") }
}

fn value_text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        v => v.to_string(),
    }
}

/// Aggregates the sweep in `dir` (its `sweep.json` and `trials/`) into `out`.
///
/// Errors: a missing or foreign `sweep.json`, or a trial directory that is not a finished
/// trial of this sweep ([`SweepError::Io`], naming the file).
pub fn aggregate(dir: &Path, out: &Path, opts: &AggregateOptions) -> Result<AggregateReport, SweepError> {
    let manifest = read_json(&dir.join(SWEEP_FILE))
        .map_err(|_| bad(&dir.join(SWEEP_FILE), "missing or unreadable: not a sweep directory"))?;
    let id = manifest["id"].as_str().ok_or_else(|| bad(&dir.join(SWEEP_FILE), "has no id"))?.to_string();
    let name = manifest["name"].as_str().unwrap_or("sweep").to_string();
    let seeds = manifest["seeds"].as_u64().unwrap_or(0) as usize;
    let axes: Vec<(String, Vec<Value>)> = manifest["axes"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|x| {
                    (
                        x["path"].as_str().unwrap_or("").to_string(),
                        x["values"].as_array().cloned().unwrap_or_default(),
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    let points = manifest["points"].as_array().cloned().unwrap_or_default();
    let trials = manifest["trials"].as_array().cloned().unwrap_or_default();
    let mut data: Vec<Vec<Option<TrialData>>> = vec![Vec::new(); points.len()];
    for t in &trials {
        let key = t["key"].as_str().unwrap_or_default();
        let p = t["point"].as_u64().unwrap_or(u64::MAX) as usize;
        if key.is_empty() || p >= points.len() {
            return Err(bad(&dir.join(SWEEP_FILE), format!("malformed trial entry {t}")));
        }
        let tdir: PathBuf = dir.join(TRIALS_DIR).join(key);
        data[p].push(if tdir.is_dir() { Some(read_trial(&tdir, &id, key)?) } else { None });
    }
    let all: Vec<&TrialData> = data.iter().flatten().flatten().filter(|t| !t.error).collect();
    let by_steps = all.iter().any(|t| t.curve.iter().any(|r| r.1 > 0.0));
    let unit = if by_steps { "steps" } else { "updates" };
    let x_max = all
        .iter()
        .filter_map(|t| t.curve.last().map(|r| if by_steps { r.1 } else { r.0 }))
        .fold(0.0f64, f64::max);

    let mut stats = Vec::with_capacity(points.len());
    let mut curves: Vec<Vec<(f64, f64, f64, f64)>> = Vec::with_capacity(points.len());
    for (p, (pt, trials)) in points.iter().zip(&data).enumerate() {
        let vi: Vec<usize> = pt["value_index"]
            .as_array()
            .map(|a| a.iter().map(|v| v.as_u64().unwrap_or(0) as usize).collect())
            .unwrap_or_default();
        let values: Vec<(String, Value)> = axes
            .iter()
            .zip(&vi)
            .map(|((path, vals), &i)| (path.clone(), vals.get(i).cloned().unwrap_or(Value::Null)))
            .collect();
        let ok: Vec<&TrialData> = trials.iter().flatten().filter(|t| !t.error).collect();
        let ratios: Vec<f64> = ok.iter().filter_map(|t| t.ratio).collect();
        let reach: Vec<f64> = ok
            .iter()
            .filter_map(|t| {
                let js = t.j_star?;
                Some(
                    t.curve
                        .iter()
                        .find(|r| gap(r.2, js).is_some_and(|g| g <= THRESHOLD))
                        .map_or(f64::INFINITY, |r| if by_steps { r.1 } else { r.0 }),
                )
            })
            .collect();
        let mut rng = rng_for(BOOTSTRAP_SEED, "aggregate/curve", p as u64);
        let curve: Vec<(f64, f64, f64, f64)> = (0..CURVE_POINTS)
            .filter_map(|i| {
                let x = x_max * i as f64 / (CURVE_POINTS - 1) as f64;
                let gaps: Vec<f64> =
                    ok.iter().filter_map(|t| gap_at(&t.curve, by_steps, x, t.j_star?)).collect();
                if gaps.is_empty() {
                    return None;
                }
                let e = bootstrap(&gaps, Statistic::Median, opts.resamples, &mut rng);
                Some((x, e.lo, e.value, e.hi))
            })
            .collect();
        curves.push(curve);
        stats.push(PointStats {
            point: p,
            values,
            trials: trials.len(),
            finished: ok.len(),
            errors: trials.iter().flatten().filter(|t| t.error).count(),
            missing: trials.iter().filter(|t| t.is_none()).count(),
            ratio: estimates(&ratios, "ratio", p, opts.resamples),
            to_threshold: estimates(&reach, "to_threshold", p, opts.resamples),
            reached: reach.iter().filter(|v| v.is_finite()).count(),
        });
    }

    std::fs::create_dir_all(out).map_err(|e| bad(out, format!("cannot create: {e}")))?;
    let mut files = Vec::new();
    // the CSV: every number
    let mut header: Vec<String> = vec!["point".into()];
    header.extend(axes.iter().map(|(p, _)| p.clone()));
    header.extend(["trials", "finished", "errors", "missing", "reached_1pct"].map(String::from));
    for m in ["final_j_over_j_star", &format!("{unit}_to_1pct")] {
        for s in Statistic::ALL {
            for part in ["", "_lo", "_hi"] {
                header.push(format!("{m}_{}{part}", s.name()));
            }
        }
    }
    let mut csv = Csv::new(&header.iter().map(String::as_str).collect::<Vec<_>>());
    let cell = |v: f64| if v.is_nan() { String::new() } else { fmt_num(v) };
    for s in &stats {
        let mut row = vec![s.point.to_string()];
        row.extend(s.values.iter().map(|(_, v)| value_text(v)));
        row.extend([s.trials, s.finished, s.errors, s.missing, s.reached].map(|n| n.to_string()));
        for e in s.ratio.iter().chain(&s.to_threshold) {
            row.extend([cell(e.value), cell(e.lo), cell(e.hi)]);
        }
        csv.row(&row);
    }
    csv.write(&out.join("aggregate.csv")).map_err(|e| bad(out, e))?;
    files.push("aggregate.csv".to_string());

    // the figures: lines = values of the first axis, one figure per combination of the others
    let mut groups: Vec<(AxisValues, Vec<usize>)> = Vec::new();
    for s in &stats {
        let rest: Vec<(String, Value)> = s.values.iter().skip(1).cloned().collect();
        match groups.iter_mut().find(|(r, _)| *r == rest) {
            Some((_, members)) => members.push(s.point),
            None => groups.push((rest, vec![s.point])),
        }
    }
    let mut figures = Vec::new();
    for (g, (rest, members)) in groups.iter().enumerate() {
        let file = if groups.len() == 1 { "curves.svg".to_string() } else { format!("curves-{g}.svg") };
        let bands: Vec<Band> = members
            .iter()
            .enumerate()
            .map(|(i, &p)| Band {
                name: stats[p]
                    .values
                    .first()
                    .map_or_else(|| name.clone(), |(path, v)| format!("{} = {}", path, value_text(v))),
                points: curves[p].clone(),
                color: i,
            })
            .collect();
        let others =
            rest.iter().map(|(p, v)| format!("{p} = {}", value_text(v))).collect::<Vec<_>>().join(", ");
        let title = if others.is_empty() {
            format!("{name}: median over {seeds} seeds, 95% CI")
        } else {
            format!("{name} ({others}): median over {seeds} seeds, 95% CI")
        };
        let spec = PlotSpec {
            title: &title,
            x_label: if by_steps { "environment steps" } else { "updates" },
            y_label: "(J* - J) / |J*|",
            x_scale: Scale::Linear,
            y_scale: Scale::Log,
        };
        let svg = Figure::bands(spec, bands).svg().map_err(|e| bad(out, e))?;
        write_atomic(&out.join(&file), svg.as_bytes()).map_err(|e| bad(out, e))?;
        figures.push((file.clone(), others));
        files.push(file);
    }

    // the ranking: closest median final J/J* to 1 first (J ≤ J*, so |J/J* − 1| is the gap)
    let mut order: Vec<usize> = (0..stats.len()).collect();
    let key = |s: &PointStats| {
        let m = s.ratio[0].value;
        if m.is_nan() { f64::INFINITY } else { (m - 1.0).abs() }
    };
    order.sort_by(|&a, &b| key(&stats[a]).total_cmp(&key(&stats[b])).then(a.cmp(&b)));
    let ci = |e: &Estimate| {
        if e.value.is_nan() {
            "–".to_string()
        } else {
            format!("{} [{}, {}]", short(e.value), short(e.lo), short(e.hi))
        }
    };
    let mut md = format!(
        "# Sweep `{name}`: aggregate over {seeds} seed(s)\n\n\
         Sweep id `{id}`, {} grid point(s), {} trial(s). Per grid point, over the seeds whose trial \
         finished without error: the final `J/J*` and the {unit} until `(J* − J)/|J*| ≤ 1%` \
         (`inf` when a trial never got there), as median, interquartile mean (IQM) and mean, each \
         with a percentile-bootstrap 95% interval ({} resamples, seeded). Ranked by the median \
         final `J/J*`, closest to 1 first. Errored trials are counted, never averaged in.\n\n",
        points.len(),
        trials.len(),
        opts.resamples
    );
    let mut head = String::from("| rank |");
    for (p, _) in &axes {
        head.push_str(&format!(" `{p}` |"));
    }
    head.push_str(&format!(
        " final J/J*: median [95% CI] | IQM [95% CI] | mean [95% CI] | {unit} to 1%: median [95% CI] | IQM [95% CI] | reached 1% | errors | missing |\n"
    ));
    md.push_str(&head);
    md.push('|');
    for _ in 0..(axes.len() + 9) {
        md.push_str("---|");
    }
    md.push('\n');
    for (rank, &p) in order.iter().enumerate() {
        let s = &stats[p];
        md.push_str(&format!("| {} |", rank + 1));
        for (_, v) in &s.values {
            md.push_str(&format!(" {} |", value_text(v)));
        }
        md.push_str(&format!(
            " {} | {} | {} | {} | {} | {}/{} | {} | {} |\n",
            ci(&s.ratio[0]),
            ci(&s.ratio[2]),
            ci(&s.ratio[1]),
            ci(&s.to_threshold[0]),
            ci(&s.to_threshold[2]),
            s.reached,
            s.finished,
            s.errors,
            s.missing
        ));
    }
    md.push_str("\nFigures (median `(J* − J)/|J*|` over seeds, shaded: its 95% bootstrap interval):\n\n");
    for (file, others) in &figures {
        let what = if others.is_empty() { String::new() } else { format!(" ({others})") };
        md.push_str(&format!("- `{file}`{what}\n"));
    }
    write_atomic(&out.join("ranking.md"), md.as_bytes()).map_err(|e| bad(out, e))?;
    files.push("ranking.md".to_string());
    Ok(AggregateReport { points: stats, markdown: md, files })
}
