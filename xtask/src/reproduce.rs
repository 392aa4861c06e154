//! `cargo xtask reproduce [NAME…] [--quick] [--out DIR] [--seed N] [--publish-docs]`: runs the
//! paper's studies (`nac_reproduce`), shows their progress, and writes their CSV and SVG
//! files, `summary.json`, `report.md` and `manifest.json` (the only file with timings and the
//! machine) into DIR; with `--publish-docs` also `docs/results.md` and its figures.

use crate::progress::Bars;
use nac_experiment::output::{Files, write_atomic, write_json};
use nac_reproduce::{ClaimKind, Experiment, ExperimentOutput, report, run_study};
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

/// Options of the command.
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

fn command_output(cmd: &str, args: &[&str]) -> String {
    std::process::Command::new(cmd)
        .args(args)
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into())
}

/// The command: runs, writes, and returns whether every paper claim passed.
pub fn run(which: &[Experiment], opts: &Options) -> Result<bool, String> {
    let which: Vec<Experiment> = if which.is_empty() { Experiment::ALL.to_vec() } else { which.to_vec() };
    let t = Instant::now();
    let bars = Bars::default();
    let mut outs: Vec<ExperimentOutput> = Vec::new();
    let mut seconds = Vec::new();
    for &e in &which {
        let t = Instant::now();
        let out = run_study(e, opts.quick, opts.seed, &bars)?;
        out.files.write_into(&opts.out)?;
        seconds.push(t.elapsed().as_secs_f64());
        for c in &out.claims {
            let kind =
                if c.kind == ClaimKind::Extension { " (extension: reported, not a paper claim)" } else { "" };
            eprintln!("{} {:<28} {}{kind}", if c.pass { "PASS" } else { "FAIL" }, c.id, c.measured);
        }
        outs.push(out);
    }
    let total = t.elapsed().as_secs_f64();
    write_json(&opts.out.join("summary.json"), &report::summary(&outs))?;
    write_atomic(&opts.out.join("report.md"), report::report_md(&outs, opts.quick, opts.seed).as_bytes())?;
    let manifest = json!({
        "command": std::env::args().collect::<Vec<_>>(),
        "quick": opts.quick,
        "seed": opts.seed,
        "nac_version": env!("CARGO_PKG_VERSION"),
        "rustc": command_output("rustc", &["--version"]),
        "git_revision": command_output("git", &["rev-parse", "HEAD"]),
        "threads": rayon::current_num_threads(),
        "experiments": outs.iter().zip(&seconds).map(|(o, secs)| json!({
            "name": o.experiment.name(),
            "settings": o.settings,
            "files": o.files.paths().collect::<Vec<_>>(),
            "seconds": secs,
        })).collect::<Vec<_>>(),
        "total_seconds": total,
    });
    write_json(&opts.out.join("manifest.json"), &manifest)?;
    if let Some(docs) = &opts.publish_docs {
        let header = format!(
            "Written by `cargo xtask reproduce{} --publish-docs` (seed {}, nac {}, git {}). Total time {:.0} s on this machine; see `docs/reproduction.md` for what each experiment does.",
            if opts.quick { " --quick" } else { "" },
            opts.seed,
            env!("CARGO_PKG_VERSION"),
            command_output("git", &["rev-parse", "--short", "HEAD"]),
            seconds.iter().sum::<f64>(),
        );
        let files: Files = report::published(&outs, &header);
        files.write_into(docs)?;
    }
    let failed = report::failed_paper_claims(&outs);
    eprintln!("wrote {} ({total:.1} s)", opts.out.display());
    if failed.is_empty() {
        Ok(true)
    } else {
        eprintln!("paper claims that failed: {}", failed.join(", "));
        Ok(false)
    }
}
