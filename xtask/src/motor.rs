//! `cargo xtask motor [--quick] [--out DIR] [--seeds N] [--threads N] [--publish-docs]`: the
//! motor-control scaling study (trials: `nac_motor::study`; tables and figures:
//! `nac_reproduce::motor`; user guide `docs/motor-control.md`).
//!
//! Writes into DIR (default `target/motor`, or `target/motor-quick`):
//! - the study's tables and figures (`trials.csv`, `scaling.csv`, `scaling.md`,
//!   `scaling.svg`, `curves-N{N}-K{K}.svg`, `movement-N{N}-K{K}.svg`; see `nac_reproduce::motor`);
//! - `manifest.json`: the settings, the seconds, the machine;
//! - `trials/METHOD-KEY/`: every finished trial (reused by the next run whose settings for
//!   that method have the same key, so an interrupted study resumes and more seeds, cells or
//!   methods run only the new trials).

use nac_experiment::output::write_json;
use nac_motor::study::{StudySettings, Trial, TrialSpec, run_trial, summarize};
use nac_reproduce::motor::{markdown_table, study_files};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options of the `motor` command.
pub struct Options {
    /// Reduced sizes for CI.
    pub quick: bool,
    /// Output folder.
    pub out: PathBuf,
    /// Seeds per (cell, method) instead of the settings' own.
    pub seeds: Option<usize>,
    /// Worker threads (default: all cores).
    pub threads: Option<usize>,
    /// Also copy the figures and tables into this docs folder.
    pub publish_docs: Option<PathBuf>,
}

/// Runs the study and writes its files; returns the report printed by the command.
pub fn run(opts: &Options) -> Result<String, String> {
    let mut settings = if opts.quick { StudySettings::quick() } else { StudySettings::full() };
    if let Some(s) = opts.seeds {
        settings.seeds = s;
    }
    settings.validate().map_err(|e| e.to_string())?;
    if opts.threads == Some(0) {
        return Err("--threads 0: must be at least 1".into());
    }
    std::fs::create_dir_all(&opts.out).map_err(|e| format!("cannot create {}: {e}", opts.out.display()))?;
    let n_trials = settings.trials().len();
    let start = Instant::now();
    let bar = indicatif::ProgressBar::new(n_trials as u64);
    let cache = opts.out.join("trials");
    let reused = std::sync::atomic::AtomicUsize::new(0);
    let go = || {
        settings
            .trials()
            .par_iter()
            .map(|&spec| {
                let r = cached_trial(&settings, spec, &cache, &reused);
                bar.inc(1);
                r
            })
            .collect::<Result<Vec<Trial>, String>>()
    };
    let trials = crate::with_threads(opts.threads, go)?;
    bar.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
    let summary = summarize(&trials, settings.target_fraction);
    let reused = reused.into_inner();
    study_files(&settings, &trials, &summary)?.write_into(&opts.out)?;
    let manifest = serde_json::json!({
        "command": "cargo xtask motor",
        "settings": settings,
        "trials": trials.len(),
        "trials_reused_from_the_cache": reused,
        "seconds_of_this_invocation": seconds,
        "threads": rayon::current_num_threads(),
        "cpu": crate::bench::cpu_model(),
    });
    write_json(&opts.out.join("manifest.json"), &manifest)?;
    if let Some(docs) = &opts.publish_docs {
        let dir = docs.join("motor-control");
        std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        for entry in std::fs::read_dir(&opts.out).map_err(|e| e.to_string())? {
            let path = entry.map_err(|e| e.to_string())?.path();
            let keep =
                matches!(path.extension().and_then(|e| e.to_str()), Some("svg" | "csv" | "md" | "json"));
            if keep && let Some(name) = path.file_name() {
                std::fs::copy(&path, dir.join(name)).map_err(|e| e.to_string())?;
            }
        }
    }
    Ok(format!(
        "motor study: {n_trials} trials ({reused} reused from {}) in {seconds:.1} s → {}\n{}",
        cache.display(),
        opts.out.display(),
        markdown_table(&summary)
    ))
}

/// A trial from the cache (`DIR/trials/METHOD-KEY/N…-K…-sSEED.json`, written atomically when
/// it finished), or run and stored: an interrupted study resumes where it stopped, and a study
/// with more seeds or methods runs only the new trials. Same settings key, same bits.
fn cached_trial(
    settings: &StudySettings,
    spec: TrialSpec,
    cache: &Path,
    reused: &std::sync::atomic::AtomicUsize,
) -> Result<Trial, String> {
    let dir = cache.join(format!("{}-{}", spec.method.id(), settings.trial_key(spec.method)));
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let path = dir.join(format!("N{}-K{}-s{}.json", spec.links, spec.basis, spec.seed));
    if let Ok(text) = std::fs::read_to_string(&path)
        && let Ok(t) = serde_json::from_str::<Trial>(&text)
        && t.spec == spec
    {
        reused.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        return Ok(t);
    }
    let t = run_trial(settings, spec).map_err(|e| format!("{spec:?}: {e}"))?;
    write_json(&path, &t)?;
    Ok(t)
}
