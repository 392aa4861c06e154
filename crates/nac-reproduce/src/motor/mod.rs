//! The motor-control scaling study's tables and figures (`nac_motor::study` runs the trials;
//! user guide `docs/motor-control.md`), from its settings and finished trials:
//!
//! - `trials.csv`: one row per trial (cell, method, seed: episodes to the threshold, final
//!   and best return of the mean, why the run ended);
//! - `scaling.csv` and `scaling.md`: per cell and method, the median and quartiles of the
//!   episodes to 95% of the best improvement; `scaling.svg`: those medians against `dim θ`,
//!   log–log, one line per method (a median that was not reached is drawn at the trial
//!   budget, a lower bound);
//! - `curves-N{N}-K{K}.svg`: the median learning curve of each method in the smallest
//!   multi-link cell (the fraction of the best improvement against episodes);
//! - `movement-N{N}-K{K}.svg`: frame strips of the learned movements (the best primitive
//!   any trial found) for N = 2 and the largest N of the run.
//!
//! Each figure is built in one place, from the numbers of its table.

mod movement;

pub use movement::movement_svg;

use nac_experiment::figure::{Figure, PlotSpec, Scale, Series};
use nac_experiment::output::{Csv, Files, fmt_num};
use nac_motor::study::{CellSummary, StudySettings, Trial, quantile};

fn cell_label(n: usize, k: usize) -> String {
    format!("N{n}-K{k}")
}

fn fmt_episodes(v: f64) -> String {
    if v.is_finite() { format!("{v:.0}") } else { "not reached".into() }
}

/// The Markdown table of the summary (one row per cell and method).
pub fn markdown_table(summary: &[CellSummary]) -> String {
    let mut s = String::from(
        "| N | K | dim θ | method | episodes to 95% (median) | IQR | reached | R₀ | best R* | final R (median) |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
    );
    for c in summary {
        let reached = c.episodes.iter().filter(|e| e.is_some()).count();
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | [{}, {}] | {}/{} | {:.4} | {:.4} | {:.4} |\n",
            c.links,
            c.basis,
            c.params,
            c.method.name(),
            fmt_episodes(c.median),
            fmt_episodes(c.q25),
            fmt_episodes(c.q75),
            reached,
            c.episodes.len(),
            c.initial_return,
            c.best_return,
            c.final_return_median,
        ));
    }
    s
}

/// The study's files (module docs) from its settings, its finished trials and their
/// summary (`nac_motor::study::summarize`).
pub fn study_files(
    settings: &StudySettings,
    trials: &[Trial],
    summary: &[CellSummary],
) -> Result<Files, String> {
    let mut files = Files::new();
    // per trial
    let mut csv = Csv::new(&[
        "links",
        "basis",
        "params",
        "method",
        "seed",
        "budget",
        "episodes_to_threshold",
        "final_return",
        "best_return",
        "updates",
        "termination",
    ]);
    for t in trials {
        let thr = summary
            .iter()
            .find(|c| (c.links, c.basis) == (t.spec.links, t.spec.basis))
            .map_or(f64::INFINITY, |c| c.threshold);
        csv.row(&[
            t.spec.links.to_string(),
            t.spec.basis.to_string(),
            t.params.to_string(),
            t.spec.method.id().into(),
            t.spec.seed.to_string(),
            t.budget.to_string(),
            t.episodes_to(thr).map_or_else(|| "inf".into(), |e| e.to_string()),
            fmt_num(t.final_return()),
            fmt_num(t.best_return()),
            (t.curve.len() - 1).to_string(),
            t.termination.clone(),
        ]);
    }
    files.csv("trials.csv", &csv);
    // per cell and method
    let mut csv = Csv::new(&[
        "links",
        "basis",
        "params",
        "method",
        "seeds",
        "reached",
        "budget",
        "median_episodes",
        "q25_episodes",
        "q75_episodes",
        "initial_return",
        "best_return",
        "threshold",
        "final_return_median",
    ]);
    for c in summary {
        csv.row(&[
            c.links.to_string(),
            c.basis.to_string(),
            c.params.to_string(),
            c.method.id().into(),
            c.episodes.len().to_string(),
            c.episodes.iter().filter(|e| e.is_some()).count().to_string(),
            c.budget.to_string(),
            fmt_num(c.median),
            fmt_num(c.q25),
            fmt_num(c.q75),
            fmt_num(c.initial_return),
            fmt_num(c.best_return),
            fmt_num(c.threshold),
            fmt_num(c.final_return_median),
        ]);
    }
    let scaling_csv = csv;
    // scaling plot: one line per method (and basis count), median episodes against dim θ
    let mut series = Vec::new();
    for (i, &m) in settings.methods.iter().enumerate() {
        // a censored median is drawn at the trial's budget: a lower bound, said in the title
        let mut pts: Vec<(f64, f64)> = summary
            .iter()
            .filter(|c| c.method == m)
            .map(|c| (c.params as f64, if c.median.is_finite() { c.median } else { c.budget as f64 }))
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        series.push(Series { name: m.name().into(), points: pts, color: i });
    }
    let spec = PlotSpec {
        title: "Episodes to 95% of the best improvement (median over seeds; not reached: drawn at the budget)",
        x_label: "number of primitive parameters dim θ = N·K + N",
        y_label: "episodes",
        x_scale: Scale::Log,
        y_scale: Scale::Log,
    };
    files.figure("scaling", &Figure::lines(spec, series), Some(&scaling_csv))?;
    files.add("scaling.md", markdown_table(summary));
    // learning curves of the smallest multi-link cell (or the only cell)
    let (n, k) = pick_cell(settings, 2);
    let in_cell: Vec<&Trial> = trials.iter().filter(|t| (t.spec.links, t.spec.basis) == (n, k)).collect();
    if let Some(c) = summary.iter().find(|c| (c.links, c.basis) == (n, k)) {
        let (r0, best) = (c.initial_return, c.best_return);
        let mut series = Vec::new();
        for (i, &m) in settings.methods.iter().enumerate() {
            let mine: Vec<&&Trial> = in_cell.iter().filter(|t| t.spec.method == m).collect();
            if mine.is_empty() {
                continue;
            }
            series.push(Series { name: m.name().into(), points: median_curve(&mine, r0, best), color: i });
        }
        let title = format!("Learning curves, N = {n} links, K = {k} (median over seeds)");
        let spec = PlotSpec {
            title: &title,
            x_label: "episodes",
            y_label: "fraction of the best improvement (R − R₀)/(R* − R₀)",
            x_scale: Scale::Log,
            y_scale: Scale::Linear,
        };
        files.figure(&format!("curves-{}", cell_label(n, k)), &Figure::lines(spec, series), None)?;
    }
    // movements
    let mut drawn = Vec::new();
    for links in [2, *settings.links.iter().max().unwrap_or(&2)] {
        let (n, k) = pick_cell(settings, links);
        if drawn.contains(&(n, k)) {
            continue;
        }
        drawn.push((n, k));
        if let Some(svg) = movement_svg(trials, n, k)? {
            files.add(format!("movement-{}.svg", cell_label(n, k)), svg);
        }
    }
    Ok(files)
}

/// The cell with `links` links (or the nearest number of links in the run) and the middle
/// basis count of the run.
fn pick_cell(settings: &StudySettings, links: usize) -> (usize, usize) {
    let n = *settings.links.iter().min_by_key(|&&n| n.abs_diff(links)).unwrap_or(&links);
    let mut bases = settings.bases.clone();
    bases.sort_unstable();
    (n, bases[bases.len() / 2])
}

/// The median over trials of the fraction of the best improvement, on the union of their
/// episode counts (each trial's curve is a step function: its last value so far).
fn median_curve(trials: &[&&Trial], r0: f64, best: f64) -> Vec<(f64, f64)> {
    let mut xs: Vec<usize> = trials.iter().flat_map(|t| t.curve.iter().map(|p| p.0)).collect();
    xs.sort_unstable();
    xs.dedup();
    let scale = if best > r0 { best - r0 } else { 1.0 };
    xs.into_iter()
        .filter(|&x| x > 0)
        .map(|x| {
            let mut v: Vec<f64> = trials
                .iter()
                .map(|t| {
                    let r = t.curve.iter().take_while(|p| p.0 <= x).last().map_or(r0, |p| p.1);
                    ((r - r0) / scale).max(-1.0)
                })
                .collect();
            v.sort_by(f64::total_cmp);
            (x as f64, quantile(&v, 0.5))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nac_motor::study::{Method, TrialSpec, summarize};

    /// A finished trial with the given curve (θ of the right length for the cell, all zeros).
    fn trial(links: usize, basis: usize, method: Method, seed: usize, curve: Vec<(usize, f64)>) -> Trial {
        let params = links * basis + links;
        Trial {
            spec: TrialSpec { links, basis, method, seed },
            params,
            budget: 100,
            curve,
            final_theta: vec![0.0; params],
            best_theta: vec![0.0; params],
            termination: "EpisodeBudget".into(),
        }
    }

    #[test]
    fn the_median_curve_steps_each_trial_forward_and_takes_the_middle() {
        let a = trial(2, 5, Method::Power, 0, vec![(0, -1.0), (10, 0.0), (30, 1.0)]);
        let b = trial(2, 5, Method::Power, 1, vec![(0, -1.0), (20, 1.0)]);
        let c = trial(2, 5, Method::Power, 2, vec![(0, -1.0), (40, 0.0)]);
        let (ra, rb, rc) = (&a, &b, &c);
        let curve = median_curve(&[&ra, &rb, &rc], -1.0, 1.0);
        // fractions of the best improvement (R − R₀)/(R* − R₀) with R₀ = −1, R* = 1
        assert_eq!(curve, vec![(10.0, 0.0), (20.0, 0.5), (30.0, 1.0), (40.0, 1.0)]);
    }

    #[test]
    fn the_cells_drawn_are_the_nearest_links_and_the_middle_basis() {
        let mut s = StudySettings::quick();
        s.links = vec![1, 3, 7];
        s.bases = vec![20, 5, 10];
        assert_eq!(pick_cell(&s, 2), (1, 10));
        assert_eq!(pick_cell(&s, 10), (7, 10));
    }

    /// The study's files from synthetic trials: every table and figure, the per-trial rows,
    /// a median that was not reached written `inf` in the table and drawn at the budget.
    #[test]
    fn study_files_hold_every_table_and_figure() {
        let mut s = StudySettings::quick();
        s.links = vec![2];
        s.bases = vec![5];
        s.methods = vec![Method::Power, Method::Reinforce];
        let trials = vec![
            trial(2, 5, Method::Power, 0, vec![(0, -1.0), (20, -0.1), (40, 0.0)]),
            trial(2, 5, Method::Power, 1, vec![(0, -1.0), (30, -0.05)]),
            trial(2, 5, Method::Reinforce, 0, vec![(0, -1.0), (100, -0.9)]),
        ];
        let summary = summarize(&trials, s.target_fraction);
        let files = study_files(&s, &trials, &summary).unwrap();
        let paths: Vec<&str> = files.paths().collect();
        for p in [
            "trials.csv",
            "scaling.csv",
            "scaling.svg",
            "scaling.md",
            "curves-N2-K5.svg",
            "movement-N2-K5.svg",
        ] {
            assert!(paths.contains(&p), "{p} missing from {paths:?}");
        }
        let text = |p: &str| std::str::from_utf8(files.get(p).unwrap()).unwrap().to_string();
        assert_eq!(text("trials.csv").lines().count(), 1 + trials.len());
        let reinforce = text("scaling.csv").lines().find(|l| l.contains(",reinforce,")).unwrap().to_string();
        assert!(reinforce.contains(",inf,"), "{reinforce}");
        assert!(text("scaling.md").contains("not reached"));
        assert_eq!(text("scaling.md"), markdown_table(&summary));
        assert!(text("scaling.svg").starts_with("<svg"));
        assert!(text("movement-N2-K5.svg").contains("<polyline"));
    }
}
