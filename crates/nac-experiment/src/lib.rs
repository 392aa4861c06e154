#![doc = include_str!("../README.md")]
//!
//! ## In detail
//!
//! Experiments from configs: the library behind `cargo xtask run`, `cargo xtask sweep` and
//! the Python package.
//!
//! One config (TOML text, or a JSON value of the same schema) fully determines an
//! experiment: environment, policy, critic basis, algorithm, budget, master seed, number of
//! trials (the schema is [`config::RunConfig`], the user guide `docs/configs.md`). This crate
//!
//! - parses and validates it into a checked, resolved [`Experiment`] ([`Experiment::from_toml`],
//!   [`Experiment::from_json`]), refusing bad input with an [`InvalidConfig`] whose `Display`
//!   is one line naming the field and its place (`FILE:LINE:COL: algorithm.alpha: …`);
//! - runs it in memory ([`Experiment::run`], trials in parallel) or one trial at a time
//!   ([`Experiment::run_trial`], with an optional per-update observer
//!   [`Experiment::run_trial_observed`] that can stream the curve and stop the trial),
//!   returning per trial the recorded [`UpdateRow`]s, the final parameters, the termination
//!   and the oracle's `J`, with `J*` where an oracle exists ([`Experiment::j_star`]);
//! - writes a finished run's files into a directory ([`Experiment::write`]: `curve.csv`,
//!   `summary.json`, `curve.svg`, `config.toml`, `manifest.json`).
//!
//! Every learner runs through the library's one `Learner` trait and `Executor`
//! (`nac_algo::learner`). Trial `i` draws its initial policy and its learning from two
//! `Pcg64` streams derived from the master seed and `i` ([`seed::rng_for`]), so a trial is
//! the same bits whether it runs alone, among others, or on any number of threads.

pub mod aggregate;
pub mod analyze;
pub mod build;
pub mod config;
pub mod figure;
pub mod locate;
pub mod output;
pub mod plan;
pub mod prepare;
pub mod run;
pub mod seed;
pub mod stats;
pub mod sweep;
pub mod trial;

#[cfg(test)]
mod sweep_tests;
#[cfg(test)]
mod tests;

pub use config::RunConfig;
pub use prepare::{ConfigError, InvalidConfig, Overrides, Prepared};
pub use run::{OUTPUT_FILES, RunReport, run_source};
pub use seed::{rng_for, stream_seed};
pub use trial::{Observer, TrialOutcome, UpdateRow};

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Everything that can go wrong with an experiment, after its config has been accepted or
/// while accepting it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExperimentError {
    /// The config was refused (before anything ran).
    #[error(transparent)]
    Invalid(#[from] InvalidConfig),
    /// A trial index outside `0..trials`.
    #[error("trial {trial} does not exist: the experiment has {trials} trial(s) (0 to {})", trials.saturating_sub(1))]
    NoSuchTrial {
        /// The index asked for.
        trial: usize,
        /// The experiment's number of trials.
        trials: usize,
    },
    /// Writing an output failed.
    #[error("cannot write the outputs into {}: {message}", dir.display())]
    Write {
        /// The output directory.
        dir: PathBuf,
        /// What failed.
        message: String,
    },
}

/// How a config is read, besides its text.
#[derive(Debug, Clone, Default)]
pub struct ReadOptions {
    /// The run's name when the config gives none (default: the label's file stem).
    pub default_name: Option<String>,
    /// Caps applied after validation (tiny budgets for tests and smoke runs).
    pub overrides: Overrides,
}

/// A validated experiment, ready to run: the parsed config, its environment and oracle, and
/// the recipe of every trial.
#[derive(Debug, Clone)]
pub struct Experiment {
    prepared: Prepared,
    source: String,
    label: String,
}

/// A finished run in memory: every trial's outcome, in trial order, with the wall time.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The trials, in trial order.
    pub outcomes: Vec<TrialOutcome>,
    /// Wall time of the run (s); not part of any result.
    pub seconds: f64,
    /// Threads of the pool the trials ran on.
    pub threads: usize,
}

fn stem(label: &str) -> String {
    Path::new(label).file_stem().and_then(|s| s.to_str()).unwrap_or("run").to_string()
}

/// Drops the `null`s of a JSON value (an absent field, as Python's `None` means), so that it
/// can be written as TOML.
fn strip_nulls(v: &Value) -> Value {
    match v {
        Value::Object(m) => Value::Object(
            m.iter().filter(|(_, v)| !v.is_null()).map(|(k, v)| (k.clone(), strip_nulls(v))).collect(),
        ),
        Value::Array(a) => Value::Array(a.iter().map(strip_nulls).collect()),
        v => v.clone(),
    }
}

impl Experiment {
    /// An experiment from its validated parts (the sweeps' trials).
    pub(crate) fn from_parts(prepared: Prepared, source: String, label: String) -> Self {
        Self { prepared, source, label }
    }

    /// Parses and validates TOML text (the schema of [`RunConfig`]); `label` names the source
    /// in errors (a file name) and gives the default run name (its stem).
    ///
    /// Errors: [`InvalidConfig`], one line naming the field and its line and column.
    pub fn from_toml(src: &str, label: &str) -> Result<Self, InvalidConfig> {
        Self::from_toml_with(src, label, &ReadOptions::default())
    }

    /// [`Experiment::from_toml`] with a default name and overrides.
    pub fn from_toml_with(src: &str, label: &str, opts: &ReadOptions) -> Result<Self, InvalidConfig> {
        let name = opts.default_name.clone().unwrap_or_else(|| stem(label));
        let prepared = prepare::prepare(src, &name, opts.overrides).map_err(|e| e.locate(label, src))?;
        Ok(Self { prepared, source: src.to_string(), label: label.to_string() })
    }

    /// Parses and validates a JSON value of the same schema (a Python dict: tables are
    /// objects, `kind` picks a variant, `null` means absent). Errors name the field's dotted
    /// path (`LABEL: algorithm.alpha: …`), without a line.
    pub fn from_json(value: &Value, label: &str) -> Result<Self, InvalidConfig> {
        Self::from_json_with(value, label, &ReadOptions::default())
    }

    /// [`Experiment::from_json`] with a default name and overrides.
    pub fn from_json_with(value: &Value, label: &str, opts: &ReadOptions) -> Result<Self, InvalidConfig> {
        let refuse = |message: String| InvalidConfig {
            label: label.to_string(),
            line: None,
            column: None,
            path: String::new(),
            message,
        };
        if !value.is_object() {
            return Err(refuse(format!("the config must be an object (a table of fields), got {value}")));
        }
        // one parser and one validation: the value is written as TOML and read as such
        let src = toml::to_string(&strip_nulls(value))
            .map_err(|e| refuse(format!("not representable as a config: {e}")))?;
        let name = opts.default_name.clone().unwrap_or_else(|| label.to_string());
        let prepared = prepare::prepare(&src, &name, opts.overrides).map_err(|e| {
            // the line of a generated text means nothing to the caller: keep the path only
            InvalidConfig { line: None, column: None, ..e.locate(label, &src) }
        })?;
        Ok(Self { prepared, source: src, label: label.to_string() })
    }

    /// The parsed config (defaults filled in).
    pub fn config(&self) -> &RunConfig {
        &self.prepared.config
    }

    /// The validated experiment: environment, oracle, policy and algorithm plans, limits.
    pub fn prepared(&self) -> &Prepared {
        &self.prepared
    }

    /// The config as TOML text (the input, or the TOML written from a JSON value).
    pub fn source(&self) -> &str {
        &self.source
    }

    /// The label the config was read under.
    pub fn label(&self) -> &str {
        &self.label
    }

    /// The run's name (the config's `name`, or the default).
    pub fn name(&self) -> &str {
        &self.prepared.name
    }

    /// The number of trials.
    pub fn trials(&self) -> usize {
        self.prepared.trials
    }

    /// The oracle's optimal `J*` (σ → 0), where the environment has an oracle.
    pub fn j_star(&self) -> Option<f64> {
        self.prepared.j_star
    }

    fn check_trial(&self, trial: usize) -> Result<(), ExperimentError> {
        if trial < self.trials() {
            Ok(())
        } else {
            Err(ExperimentError::NoSuchTrial { trial, trials: self.trials() })
        }
    }

    /// Runs trial `trial` (in `0..trials`) alone: the same bits as in [`Experiment::run`].
    /// A numerical failure does not error: it ends the trial with termination `error` or
    /// `diverged` and the reason in [`TrialOutcome::detail`].
    pub fn run_trial(&self, trial: usize) -> Result<TrialOutcome, ExperimentError> {
        self.check_trial(trial)?;
        Ok(trial::run_trial(&self.prepared, trial))
    }

    /// [`Experiment::run_trial`], showing each recorded [`UpdateRow`] to `observer` as it is
    /// recorded (the initial policy's row first); the observer returns `false` to stop the
    /// trial there (termination `stopped`). It cannot change the trial's numbers.
    pub fn run_trial_observed(
        &self,
        trial: usize,
        observer: &mut dyn FnMut(&UpdateRow) -> bool,
    ) -> Result<TrialOutcome, ExperimentError> {
        self.check_trial(trial)?;
        Ok(trial::run_trial_observed(&self.prepared, trial, Some(observer)))
    }

    /// Runs every trial, in parallel on the current rayon pool, gathered in trial order.
    pub fn run(&self) -> RunResult {
        let t = Instant::now();
        let outcomes = run::execute(&self.prepared);
        RunResult { outcomes, seconds: t.elapsed().as_secs_f64(), threads: rayon::current_num_threads() }
    }

    /// [`run`](Self::run) that gives up once `cancel` is set (from another thread, e.g. on
    /// Ctrl-C): running trials stop at their next update, and the result is `None`.
    pub fn run_cancellable(&self, cancel: &std::sync::atomic::AtomicBool) -> Option<RunResult> {
        let t = Instant::now();
        let outcomes = run::execute_cancellable(&self.prepared, cancel)?;
        Some(RunResult {
            outcomes,
            seconds: t.elapsed().as_secs_f64(),
            threads: rayon::current_num_threads(),
        })
    }

    /// Writes a finished run's files into `dir` (created if missing), each atomically:
    /// `config.toml`, `curve.csv`, `summary.json`, `curve.svg` (byte-identical for the same
    /// config whatever the thread count) and `manifest.json` (timings and the command line).
    pub fn write(&self, result: &RunResult, dir: &Path) -> Result<(), ExperimentError> {
        let fail = |message: String| ExperimentError::Write { dir: dir.to_path_buf(), message };
        run::write_outputs(&self.prepared, &result.outcomes, &self.source, dir).map_err(fail)?;
        run::write_manifest(dir, &self.label, result.threads, result.seconds).map_err(fail)
    }

    /// The `summary.json` value of a finished run (what [`Experiment::write`] writes).
    pub fn summary(&self, outcomes: &[TrialOutcome]) -> Result<Value, String> {
        run::summary(&self.prepared, outcomes)
    }
}
