//! `cargo xtask reproduce [NAME…] [--quick] [--out DIR] [--seed N]`: regenerates the
//! paper's results, checks its claims, and writes CSV, SVG, `summary.json`, `report.md`
//! and `manifest.json`.
//!
//! Every experiment is deterministic given `--seed`: independent trials run in parallel
//! (rayon) but each draws from its own `Pcg64` stream derived from the seed and the trial
//! index, and results are gathered in trial order, so the outputs are byte-identical
//! whatever the thread count. Timings appear only in `manifest.json`.

pub mod endnote1;
pub mod fig1;
pub mod fig2;
pub mod output;
pub mod sec4;

use output::write_atomic;
use serde::Serialize;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The experiments, by the names the command line accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Experiment {
    /// Fig. 1: vanilla vs natural gradient on the 1-D LQR.
    Fig1,
    /// Fig. 2: NAC vs the true vanilla gradient on the Peters 2003 cart-pole.
    Fig2,
    /// Extension: Fig. 2 with transition noise of standard deviation 0.001.
    #[value(name = "fig2-noise")]
    Fig2Noise,
    /// Section 4: Bradtke's Q-learning, Sutton's actor-critic and ε-soft SARSA.
    Sec4,
    /// Endnote 1: the all-action matrix equals the trajectory Fisher information.
    Endnote1,
}

impl Experiment {
    /// All experiments, in report order.
    pub const ALL: [Experiment; 5] =
        [Experiment::Fig1, Experiment::Fig2, Experiment::Fig2Noise, Experiment::Sec4, Experiment::Endnote1];

    /// The command-line name (also the output sub-folder).
    pub fn name(self) -> &'static str {
        match self {
            Experiment::Fig1 => "fig1",
            Experiment::Fig2 => "fig2",
            Experiment::Fig2Noise => "fig2-noise",
            Experiment::Sec4 => "sec4",
            Experiment::Endnote1 => "endnote1",
        }
    }
}

/// Options shared by every experiment.
#[derive(Debug, Clone)]
pub struct Options {
    /// Reduced sizes for CI (a minute or less in all).
    pub quick: bool,
    /// Output folder.
    pub out: PathBuf,
    /// Master seed.
    pub seed: u64,
    /// When set, also write `results.md` and the figures into this docs folder.
    pub publish_docs: Option<PathBuf>,
}

/// Whether a claim is one of the paper's or one of ours.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ClaimKind {
    /// A claim of the paper: failing it fails the command.
    Paper,
    /// An extension beyond the paper: reported, never fails the command.
    Extension,
}

/// One checked claim of `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Claim {
    /// Stable identifier, e.g. `fig2.nac_vs_vanilla`.
    pub id: String,
    /// What is claimed.
    pub description: String,
    /// The pass rule, in words.
    pub target: String,
    /// The measured numbers.
    pub measured: Value,
    /// Whether the rule holds.
    pub pass: bool,
    /// Paper claim or extension.
    pub kind: ClaimKind,
}

/// What one experiment produced.
#[derive(Debug, Clone)]
pub struct ExperimentOutput {
    /// Which experiment.
    pub experiment: Experiment,
    /// Its claims.
    pub claims: Vec<Claim>,
    /// Files written, relative to the output folder.
    pub files: Vec<String>,
    /// The settings used (for the report and manifest).
    pub settings: Value,
    /// A markdown section for `report.md` (figures and discussion).
    pub report: String,
}

pub use nac_experiment::rng_for;
#[cfg(test)]
use nac_experiment::stream_seed;

/// A progress bar over `n` items (hidden when stderr is not a terminal).
pub fn progress(n: usize, what: &str) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new(n as u64);
    if let Ok(style) = indicatif::ProgressStyle::with_template("{msg:>14} [{bar:40}] {pos}/{len} ({elapsed})")
    {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(what.to_string());
    pb
}

/// Runs the given experiments and returns their outputs (without writing the summary).
pub fn run_experiments(which: &[Experiment], opts: &Options) -> Result<Vec<(ExperimentOutput, f64)>, String> {
    let mut outs = Vec::new();
    for &e in which {
        let t = Instant::now();
        let dir = opts.out.join(e.name());
        let out = match e {
            Experiment::Fig1 => fig1::run(opts, &dir)?,
            Experiment::Fig2 => fig2::run(opts, &dir, false)?,
            Experiment::Fig2Noise => fig2::run(opts, &dir, true)?,
            Experiment::Sec4 => sec4::run(opts, &dir)?,
            Experiment::Endnote1 => endnote1::run(opts, &dir)?,
        };
        let secs = t.elapsed().as_secs_f64();
        for c in &out.claims {
            let kind =
                if c.kind == ClaimKind::Extension { " (extension: reported, not a paper claim)" } else { "" };
            eprintln!("{} {:<28} {}{kind}", if c.pass { "PASS" } else { "FAIL" }, c.id, c.measured);
        }
        outs.push((out, secs));
    }
    Ok(outs)
}

fn command_output(cmd: &str, args: &[&str]) -> String {
    std::process::Command::new(cmd)
        .args(args)
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into())
}

/// Writes `summary.json`, `report.md` and `manifest.json`.
pub fn write_summary(
    outs: &[(ExperimentOutput, f64)],
    opts: &Options,
    total_secs: f64,
) -> Result<(), String> {
    let claims: Vec<&Claim> = outs.iter().flat_map(|(o, _)| &o.claims).collect();
    let summary = json!({ "claims": claims });
    write_json(&opts.out.join("summary.json"), &summary)?;

    let mut md = String::from("# nac: reproduction report\n\n");
    md.push_str(&format!(
        "Generated by `cargo xtask reproduce{}` with seed {}.\n\n",
        if opts.quick { " --quick" } else { "" },
        opts.seed
    ));
    md.push_str("## Claims\n\n| id | kind | target | measured | pass |\n|---|---|---|---|---|\n");
    for c in &claims {
        md.push_str(&format!(
            "| `{}` | {} | {} | `{}` | {} |\n",
            c.id,
            match c.kind {
                ClaimKind::Paper => "paper",
                ClaimKind::Extension => "extension",
            },
            c.target.replace('|', "\\|"),
            c.measured,
            if c.pass { "yes" } else { "**no**" }
        ));
    }
    for (o, _) in outs {
        // the experiment's report links its figures by bare file name; from `OUT/report.md`
        // they live under the experiment's folder (`f` is relative to `OUT`)
        let section = relink_figures(o, "");
        md.push_str(&format!("\n## {}\n\n{}\n\nSettings: `{}`\n", o.experiment.name(), section, o.settings));
    }
    write_atomic(&opts.out.join("report.md"), md.as_bytes())?;

    let manifest = json!({
        "command": std::env::args().collect::<Vec<_>>(),
        "quick": opts.quick,
        "seed": opts.seed,
        "nac_version": env!("CARGO_PKG_VERSION"),
        "rustc": command_output("rustc", &["--version"]),
        "git_revision": command_output("git", &["rev-parse", "HEAD"]),
        "threads": rayon::current_num_threads(),
        "experiments": outs.iter().map(|(o, secs)| json!({
            "name": o.experiment.name(),
            "settings": o.settings,
            "files": o.files,
            "seconds": secs,
        })).collect::<Vec<_>>(),
        "total_seconds": total_secs,
    });
    write_json(&opts.out.join("manifest.json"), &manifest)
}

/// Writes `docs/results.md` (claims table and figures) and copies the SVG figures into
/// `docs/results/`, for the repository's record of the latest full run.
pub fn publish_results(outs: &[(ExperimentOutput, f64)], opts: &Options, docs: &Path) -> Result<(), String> {
    let mut md = String::from(
        "# Latest reproduction results

",
    );
    md.push_str(&format!(
        "Written by `cargo xtask reproduce{} --publish-docs` (seed {}, nac {}, git {}). Total time {:.0} s on this machine; see `docs/reproduction.md` for what each experiment does.\n\n",
        if opts.quick { " --quick" } else { "" },
        opts.seed,
        env!("CARGO_PKG_VERSION"),
        command_output("git", &["rev-parse", "--short", "HEAD"]),
        outs.iter().map(|(_, s)| s).sum::<f64>(),
    ));
    md.push_str("| claim | kind | target | measured | pass |\n|---|---|---|---|---|\n");
    for (o, _) in outs {
        for c in &o.claims {
            md.push_str(&format!(
                "| `{}` | {} | {} | `{}` | {} |\n",
                c.id,
                if c.kind == ClaimKind::Paper { "paper" } else { "extension" },
                c.target.replace('|', "\\|"),
                c.measured,
                if c.pass { "yes" } else { "**no**" }
            ));
        }
    }
    for (o, _) in outs {
        md.push_str(&format!("\n## {}\n\n", o.experiment.name()));
        for f in o.files.iter().filter(|f| f.ends_with(".svg")) {
            let svg = std::fs::read(opts.out.join(f)).map_err(|e| format!("{f}: {e}"))?;
            write_atomic(&docs.join("results").join(f), &svg)?;
        }
        let section = relink_figures(o, "results/");
        md.push_str(&section);
        md.push('\n');
    }
    write_atomic(&docs.join("results.md"), md.as_bytes())
}

/// The experiment's report text with each figure link `](name.svg)` rewritten to
/// `]({prefix}{file})`, where `file` is the figure's path relative to `--out`
/// (`{experiment}/{name}`).
fn relink_figures(o: &ExperimentOutput, prefix: &str) -> String {
    let mut section = o.report.clone();
    for f in o.files.iter().filter(|f| f.ends_with(".svg")) {
        let name = Path::new(f).file_name().and_then(|n| n.to_str()).unwrap_or("");
        section = section.replace(&format!("]({name})"), &format!("]({prefix}{f})"));
    }
    section
}

pub use nac_experiment::output::write_json;

/// The command: runs, writes, and returns whether every paper claim passed.
pub fn run(which: &[Experiment], opts: &Options) -> Result<bool, String> {
    let which: Vec<Experiment> = if which.is_empty() { Experiment::ALL.to_vec() } else { which.to_vec() };
    let t = Instant::now();
    let outs = run_experiments(&which, opts)?;
    let total = t.elapsed().as_secs_f64();
    write_summary(&outs, opts, total)?;
    if let Some(docs) = &opts.publish_docs {
        publish_results(&outs, opts, docs)?;
    }
    let failed: Vec<&str> = outs
        .iter()
        .flat_map(|(o, _)| &o.claims)
        .filter(|c| c.kind == ClaimKind::Paper && !c.pass)
        .map(|c| c.id.as_str())
        .collect();
    eprintln!("wrote {} ({total:.1} s)", opts.out.display());
    if failed.is_empty() {
        Ok(true)
    } else {
        eprintln!("paper claims that failed: {}", failed.join(", "));
        Ok(false)
    }
}

/// Median of a sample in which `None` counts as +∞ (beyond the budget): `Ok(None)` when the
/// sample is empty or the median is +∞.
///
/// Errors: `Err(())` when an entry is NaN (a NaN has no place in an order, and would
/// otherwise sort above +∞ and pass for "beyond the budget").
#[allow(clippy::result_unit_err)]
pub fn median_opt(values: &[Option<f64>]) -> Result<Option<f64>, ()> {
    if values.is_empty() {
        return Ok(None);
    }
    let mut v: Vec<f64> = values.iter().map(|x| x.unwrap_or(f64::INFINITY)).collect();
    if v.iter().any(|x| x.is_nan()) {
        return Err(());
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let m = if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) };
    Ok(m.is_finite().then_some(m))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `cargo xtask reproduce --quick` passes every paper claim and writes every output.
    #[test]
    fn quick_reproduction_passes_every_paper_claim() {
        let out = std::env::temp_dir().join(format!("nac-reproduce-test-{}", std::process::id()));
        let opts = Options { quick: true, out: out.clone(), seed: 2003, publish_docs: None };
        assert!(run(&[], &opts).unwrap(), "a paper claim failed in the quick run");
        let summary: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
        let ids: Vec<&str> =
            summary["claims"].as_array().unwrap().iter().map(|c| c["id"].as_str().unwrap()).collect();
        for id in [
            "cartpole.optimal_gain",
            "fig1.vanilla",
            "fig1.natural",
            "fig2.nac_vs_vanilla",
            "fig2noise.nac_vs_vanilla",
            "sec4.bradtke_step",
            "sec4.bradtke_learning",
            "sec4.natural_gradient",
            "sec4.actor_critic",
            "endnote1.fisher",
        ] {
            assert!(ids.contains(&id), "summary.json lacks {id}");
        }
        for f in [
            "report.md",
            "manifest.json",
            "fig1/toolbox_natural.svg",
            "fig2/by_update.svg",
            "sec4/tabular_learning.svg",
        ] {
            assert!(out.join(f).is_file(), "{f} missing");
        }
        // every figure linked from report.md exists at the linked path
        let report = std::fs::read_to_string(out.join("report.md")).unwrap();
        let links: Vec<&str> = report
            .split("](")
            .skip(1)
            .filter_map(|r| r.split(')').next())
            .filter(|l| l.ends_with(".svg"))
            .collect();
        assert!(links.len() >= 5, "report.md links only {} figures", links.len());
        for l in links {
            assert!(out.join(l).is_file(), "report.md links {l}, which does not exist");
        }
        // docs/results.md names every current claim with its current pass rule (regenerate it
        // with `cargo xtask reproduce --publish-docs` when a claim changes)
        let results =
            std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/results.md"))
                .unwrap();
        for c in summary["claims"].as_array().unwrap() {
            let (id, target) = (c["id"].as_str().unwrap(), c["target"].as_str().unwrap());
            let row = results
                .lines()
                .find(|l| l.starts_with(&format!("| `{id}` |")))
                .unwrap_or_else(|| panic!("docs/results.md has no row for the claim {id}"));
            assert!(
                row.contains(&target.replace('|', "\\|")),
                "docs/results.md states another target for {id} than the code: {target}"
            );
        }
        std::fs::remove_dir_all(&out).ok();
    }

    #[test]
    fn stream_seeds_differ_between_experiments_and_trials() {
        assert_ne!(stream_seed(1, "fig2-nac", 0), stream_seed(1, "fig2noise-nac", 0));
        assert_ne!(stream_seed(1, "fig2-nac", 0), stream_seed(1, "fig2-nac", 1));
        assert_eq!(median_opt(&[Some(1.0), None, Some(3.0)]), Ok(Some(3.0)));
        assert_eq!(median_opt(&[Some(1.0), None, None]), Ok(None));
        assert_eq!(median_opt(&[Some(1.0), Some(f64::NAN), None]), Err(()));
    }
}
