//! Sweeps: an experiment config plus a `[sweep]` table of axes over dotted config fields and
//! a number of seeds (user guide: `docs/sweeps.md`).
//!
//! ```toml
//! [sweep]
//! seeds = 10
//! [sweep.axes]
//! "algorithm.alpha" = [10.0, 30.0, 45.0]
//! "algorithm.convergence.min_samples" = [100, 200]
//! ```
//!
//! The grid points are the Cartesian product of the axes (the last axis varies fastest,
//! axes in file order); each point runs `seeds` trials, seed index `s` with the config's
//! `seed + s` (so the same initial policies meet every grid point). Trial `k` is seed
//! `k mod seeds` of point `k div seeds`. Every trial is a complete one-trial config, and its
//! results (the `cargo xtask run` files plus `trial.json`) go into `DIR/trials/<key>/`, where
//! `key` is a SHA-256 of the crate version and the resolved config (seed included): the
//! directory is written under a temporary name and renamed when complete, so a directory
//! under its key is a finished trial and nothing else ever is. A rerun skips every finished
//! trial and recomputes the others; a shard `I/N` runs the trials with `k mod N = I`.
//! `DIR/sweep.json` names the sweep (its id hashes every trial key), so a directory holding
//! another sweep's trials is refused before anything runs.
//!
//! ```
//! use nac_experiment::aggregate::{aggregate, AggregateOptions};
//! use nac_experiment::sweep::{RunOptions, Shard, Sweep};
//!
//! let src = r#"
//! seed = 1
//! [environment]
//! kind = "lqr"
//! a = [[1.0]]
//! b = [[1.0]]
//! q = [[1.0]]
//! r = [[0.1]]
//! gamma = 0.9
//! s0 = [[1.0]]
//! [policy]
//! kind = "linear_gaussian"
//! gain = [[-0.3]]
//! sigma_range = [0.3, 0.8]
//! [algorithm]
//! kind = "true_gradient"
//! direction = "natural"
//! alpha = 0.1
//! [budget]
//! max_updates = 40
//! [sweep]
//! seeds = 3
//! [sweep.axes]
//! "algorithm.alpha" = [0.05, 0.2]
//! "#;
//! let sweep = Sweep::from_toml(src, "example.toml")?;
//! assert_eq!(sweep.trials().len(), 6);
//! let dir = std::env::temp_dir().join(format!("nac-sweep-doc-{}", std::process::id()));
//! // two shards (e.g. two machines sharing `dir`), then one aggregate
//! for i in 0..2 {
//!     let report = sweep.run(&dir, Shard { index: i, count: 2 }, &RunOptions::default())?;
//!     assert_eq!(report.ran, 3);
//! }
//! // a rerun has nothing left to do
//! assert_eq!(sweep.run(&dir, Shard::ALL, &RunOptions::default())?.skipped, 6);
//! let agg = aggregate(&dir, &dir.join("aggregate"), &AggregateOptions::default())?;
//! let median_ratio = agg.points[1].ratio[0].value; // α = 0.2: median final J/J*
//! assert!(median_ratio >= 1.0 && agg.points[1].finished == 3);
//! std::fs::remove_dir_all(&dir).ok();
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::locate::{line_col, span_of};
use crate::output::{write_atomic, write_json};
use crate::prepare::{self, ConfigError, InvalidConfig, Overrides, Prepared};
use crate::{Experiment, RunResult, TrialOutcome, UpdateRow};
use rayon::prelude::*;
use serde_json::{Value, json};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;
use toml::{Table, Value as TomlValue};

/// Largest number of seeds per grid point.
pub const MAX_SEEDS: usize = 10_000;
/// Largest number of trials of a sweep.
pub const MAX_SWEEP_TRIALS: usize = 1_000_000;
/// The file in a sweep directory that names its sweep.
pub const SWEEP_FILE: &str = "sweep.json";
/// The sub-directory of the trial directories.
pub const TRIALS_DIR: &str = "trials";
/// The file of a trial directory that says which trial of which sweep it holds.
pub const TRIAL_FILE: &str = "trial.json";

/// What can go wrong with a sweep: every variant's `Display` is one line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SweepError {
    /// The sweep file was refused (before anything ran): `FILE:LINE:COL: FIELD: what`.
    #[error(transparent)]
    Invalid(#[from] InvalidConfig),
    /// A bad `--shard I/N`.
    #[error("--shard {spec}: {reason}")]
    Shard {
        /// The spec as given.
        spec: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The output directory holds another sweep's trials.
    #[error("{}: holds the trials of another sweep ({other}), not of {this}: give another --out or empty it", dir.display())]
    OtherSweep {
        /// The directory.
        dir: PathBuf,
        /// The sweep found there (name and id).
        other: String,
        /// This sweep (name and id).
        this: String,
    },
    /// A trial index outside the sweep.
    #[error("trial {trial} does not exist: the sweep has {trials} trial(s)")]
    NoSuchTrial {
        /// The index asked for.
        trial: usize,
        /// The sweep's number of trials.
        trials: usize,
    },
    /// Reading or writing a file failed, or a file is not what it should be.
    #[error("{}: {message}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What failed.
        message: String,
    },
}

fn io(path: &Path) -> impl Fn(String) -> SweepError + '_ {
    move |message| SweepError::Io { path: path.to_path_buf(), message }
}

/// `--shard I/N`: the trials `k` with `k mod N = I`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// `I`, in `0..N`.
    pub index: usize,
    /// `N ≥ 1`.
    pub count: usize,
}

impl Shard {
    /// Every trial (`0/1`).
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Whether trial `k` belongs to this shard.
    pub fn contains(&self, k: usize) -> bool {
        k % self.count == self.index
    }
}

impl FromStr for Shard {
    type Err = SweepError;

    /// Parses `I/N` with `0 ≤ I < N`.
    fn from_str(spec: &str) -> Result<Self, SweepError> {
        let bad = |reason: &str| SweepError::Shard { spec: spec.to_string(), reason: reason.to_string() };
        let (i, n) = spec.split_once('/').ok_or_else(|| bad("expected I/N, e.g. 0/4"))?;
        let parse = |s: &str, what: &str| {
            s.trim().parse::<usize>().map_err(|_| bad(&format!("{what} {s:?} is not a non-negative integer")))
        };
        let (index, count) = (parse(i, "the index")?, parse(n, "the count")?);
        if count == 0 {
            return Err(bad("the count N must be at least 1"));
        }
        if index >= count {
            return Err(bad(&format!("the index must lie in 0..{count} (0 ≤ I < N), got {index:?}")));
        }
        Ok(Shard { index, count })
    }
}

/// One axis: a dotted config field and its values.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The dotted field, e.g. `algorithm.alpha`.
    pub path: String,
    /// Its values, in file order.
    pub values: Vec<TomlValue>,
}

/// One grid point: a value index per axis, and the validated config.
#[derive(Debug, Clone)]
pub struct GridPoint {
    /// Index in grid order.
    pub index: usize,
    /// The index into each axis' values.
    pub value_index: Vec<usize>,
    /// The resolved config (without `trials`; `seed` is the base seed).
    table: Table,
    /// The validated experiment at the base seed.
    prepared: Prepared,
}

impl GridPoint {
    /// The validated experiment of this point (at the base seed).
    pub fn prepared(&self) -> &Prepared {
        &self.prepared
    }
}

/// One trial of a sweep.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SweepTrial {
    /// Index in enumeration order.
    pub index: usize,
    /// Its grid point.
    pub point: usize,
    /// Its seed index `s` in `0..seeds`.
    pub seed_index: usize,
    /// The config's master seed, `seed + s`.
    pub seed: u64,
    /// The content hash naming its directory.
    pub key: String,
}

/// A validated sweep: every grid point's config checked, every trial enumerated.
#[derive(Debug, Clone)]
pub struct Sweep {
    label: String,
    source: String,
    name: String,
    seeds: usize,
    axes: Vec<Axis>,
    points: Vec<GridPoint>,
    trials: Vec<SweepTrial>,
    id: String,
}

fn sha256_hex(parts: &[&str]) -> String {
    let mut h = Sha256::new();
    for p in parts {
        h.update(p.as_bytes());
        h.update([0u8]);
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// The content hash of a trial: the crate version and the resolved config (its canonical
/// JSON, defaults filled in, seed included). 24 hex digits (96 bits).
pub fn trial_key(config: &crate::RunConfig) -> String {
    let canonical = serde_json::to_string(config).unwrap_or_default();
    sha256_hex(&["nac-experiment sweep trial", env!("CARGO_PKG_VERSION"), &canonical])[..24].to_string()
}

/// The sweep file's error at `path` (a dotted path of the file), located in `src`.
fn at_file(label: &str, src: &str, path: &str, shown: &str, message: String) -> InvalidConfig {
    let (line, column) = span_of(src, path).map(|s| line_col(src, s.start)).unzip();
    InvalidConfig { label: label.to_string(), line, column, path: shown.to_string(), message }
}

/// How an axis is shown in errors: `sweep.axes."algorithm.alpha"`.
fn axis_shown(path: &str) -> String {
    format!("sweep.axes.\"{path}\"")
}

/// Sets the dotted `path` of `table` to `value`, creating missing tables.
fn set_path(table: &mut Table, path: &str, value: TomlValue) -> Result<(), String> {
    let parts: Vec<&str> = path.split('.').collect();
    let mut t = table;
    for (i, key) in parts[..parts.len() - 1].iter().enumerate() {
        let entry = t.entry(key.to_string()).or_insert_with(|| TomlValue::Table(Table::new()));
        t = match entry {
            TomlValue::Table(inner) => inner,
            _ => return Err(format!("{} is not a table of the config", parts[..=i].join("."))),
        };
    }
    t.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

fn describe(v: &TomlValue) -> String {
    match v {
        TomlValue::String(s) => format!("{s:?}"),
        v => v.to_string(),
    }
}

impl Sweep {
    /// Parses and validates a sweep file: the `[sweep]` table, and the config of every grid
    /// point (each built as `cargo xtask run` would, the library's checks included), before
    /// anything runs. `label` names the file in errors and gives the default name.
    ///
    /// Errors: [`SweepError::Invalid`], one line naming the field and its place in the
    /// file: a sweep field (`sweep.seeds`), an axis value (`sweep.axes."algorithm.alpha"[2]`,
    /// with the config field and what is wrong with the value), or a field of the config.
    pub fn from_toml(src: &str, label: &str) -> Result<Self, SweepError> {
        let refuse = |path: &str, shown: &str, message: String| at_file(label, src, path, shown, message);
        if src.len() > prepare::MAX_FILE_BYTES {
            return Err(
                refuse("", "", format!("the file is larger than {} bytes", prepare::MAX_FILE_BYTES)).into()
            );
        }
        let mut base: Table = toml::from_str(src).map_err(|e| {
            let (line, column) = e.span().map(|s| line_col(src, s.start)).unzip();
            InvalidConfig {
                label: label.to_string(),
                line,
                column,
                path: String::new(),
                message: prepare::one_line(e.message()),
            }
        })?;
        let Some(sweep) = base.remove("sweep") else {
            return Err(refuse(
                "",
                "",
                "missing table `[sweep]` (its `seeds` and `[sweep.axes]`; see docs/sweeps.md)".into(),
            )
            .into());
        };
        let TomlValue::Table(mut sweep) = sweep else {
            return Err(refuse("sweep", "sweep", "must be a table".into()).into());
        };
        let seeds = match sweep.remove("seeds") {
            None => {
                return Err(
                    refuse("sweep", "sweep", "missing field `seeds` (trials per grid point)".into()).into()
                );
            }
            Some(TomlValue::Integer(n)) if (1..=MAX_SEEDS as i64).contains(&n) => n as usize,
            Some(v) => {
                return Err(refuse(
                    "sweep.seeds",
                    "sweep.seeds",
                    format!("must be an integer in [1, {MAX_SEEDS}], got {}", describe(&v)),
                )
                .into());
            }
        };
        let axes_table = match sweep.remove("axes") {
            None => Table::new(),
            Some(TomlValue::Table(t)) => t,
            Some(_) => {
                return Err(refuse(
                    "sweep.axes",
                    "sweep.axes",
                    "must be a table of `\"dotted.field\" = [values]`".into(),
                )
                .into());
            }
        };
        if let Some(k) = sweep.keys().next() {
            return Err(refuse(
                &format!("sweep.{k}"),
                &format!("sweep.{k}"),
                format!("unknown field `{k}`, expected `seeds` or `axes`"),
            )
            .into());
        }
        if base.contains_key("trials") {
            return Err(refuse(
                "trials",
                "trials",
                "a sweep runs one trial per seed: remove `trials` and set `sweep.seeds`".into(),
            )
            .into());
        }
        // axes in file order
        let mut axes: Vec<(usize, Axis)> = Vec::new();
        for (path, values) in axes_table {
            let file_path = format!("sweep.axes.{path}");
            let shown = axis_shown(&path);
            let bad = |m: String| -> SweepError { refuse(&file_path, &shown, m).into() };
            if path.is_empty() || path.split('.').any(str::is_empty) || path.contains(['[', ']', ' ']) {
                return Err(bad("must be a dotted config field like \"algorithm.alpha\"".into()));
            }
            let head = path.split('.').next().unwrap_or_default();
            if head == "sweep" || path == "trials" {
                return Err(bad(format!("cannot sweep `{path}` (the trials are `sweep.seeds`)")));
            }
            let TomlValue::Array(values) = values else {
                return Err(bad("must be an array of the field's values, e.g. [10.0, 30.0]".into()));
            };
            if values.is_empty() {
                return Err(bad("must list at least one value".into()));
            }
            for (i, v) in values.iter().enumerate() {
                if let Some(j) = values[..i].iter().position(|w| w == v) {
                    let e = at_file(
                        label,
                        src,
                        &format!("{file_path}[{i}]"),
                        &format!("{shown}[{i}]"),
                        format!("repeats value {j} ({})", describe(v)),
                    );
                    return Err(e.into());
                }
            }
            let pos = span_of(src, &file_path).map_or(usize::MAX, |s| s.start);
            axes.push((pos, Axis { path, values }));
        }
        axes.sort_by_key(|(p, _)| *p);
        let axes: Vec<Axis> = axes.into_iter().map(|(_, a)| a).collect();
        let name = match base.get("name") {
            Some(TomlValue::String(n)) => n.clone(),
            Some(_) => String::new(), // the config's own check names the field
            None => Path::new(label).file_stem().and_then(|s| s.to_str()).unwrap_or("sweep").to_string(),
        };
        if !base.contains_key("name") {
            base.insert("name".into(), TomlValue::String(name.clone()));
        }
        let n_points = axes.iter().try_fold(1usize, |acc, a| acc.checked_mul(a.values.len()));
        if n_points.and_then(|p| p.checked_mul(seeds)).is_none_or(|t| t > MAX_SWEEP_TRIALS) {
            return Err(refuse("sweep", "sweep", format!("more than {MAX_SWEEP_TRIALS} trials")).into());
        }
        let n_points = n_points.unwrap_or(0);

        let mut points = Vec::with_capacity(n_points);
        for index in 0..n_points {
            // mixed radix, the last axis fastest
            let mut value_index = vec![0; axes.len()];
            let mut rest = index;
            for (a, axis) in axes.iter().enumerate().rev() {
                value_index[a] = rest % axis.values.len();
                rest /= axis.values.len();
            }
            let mut table = base.clone();
            for (a, axis) in axes.iter().enumerate() {
                let vi = value_index[a];
                set_path(&mut table, &axis.path, axis.values[vi].clone()).map_err(|m| {
                    at_file(
                        label,
                        src,
                        &format!("sweep.axes.{}[{vi}]", axis.path),
                        &format!("{}[{vi}]", axis_shown(&axis.path)),
                        m,
                    )
                })?;
            }
            let text = toml::to_string(&table)
                .map_err(|e| refuse("", "", format!("cannot write the config: {e}")))?;
            let prepared = prepare::prepare(&text, &name, Overrides::default())
                .map_err(|e| Self::point_error(label, src, &axes, &value_index, e))?;
            points.push(GridPoint { index, value_index, table, prepared });
        }
        let mut trials = Vec::with_capacity(n_points * seeds);
        for p in &points {
            let base_seed = p.prepared.config.seed;
            for s in 0..seeds {
                let seed =
                    base_seed.checked_add(s as u64).filter(|v| *v <= i64::MAX as u64).ok_or_else(|| {
                        refuse("seed", "seed", format!("seed + seeds − 1 must be at most {}", i64::MAX))
                    })?;
                let mut config = p.prepared.config.clone();
                config.seed = seed;
                trials.push(SweepTrial {
                    index: trials.len(),
                    point: p.index,
                    seed_index: s,
                    seed,
                    key: trial_key(&config),
                });
            }
        }
        let keys: Vec<&str> = trials.iter().map(|t| t.key.as_str()).collect();
        let id = sha256_hex(&[&["nac-experiment sweep", &name], &keys[..]].concat())[..16].to_string();
        Ok(Sweep { label: label.to_string(), source: src.to_string(), name, seeds, axes, points, trials, id })
    }

    /// Places a grid point's config error in the sweep file: at the axis value when the
    /// field is the axis' (or inside it), else at the config's own field, naming the point.
    fn point_error(
        label: &str,
        src: &str,
        axes: &[Axis],
        value_index: &[usize],
        e: ConfigError,
    ) -> InvalidConfig {
        let message = prepare::one_line(&e.message);
        let owns = |a: &Axis| {
            e.path == a.path
                || e.path.starts_with(&format!("{}.", a.path))
                || e.path.starts_with(&format!("{}[", a.path))
        };
        if let Some((a, axis)) = axes.iter().enumerate().find(|(_, a)| owns(a)) {
            let vi = value_index[a];
            return at_file(
                label,
                src,
                &format!("sweep.axes.{}[{vi}]", axis.path),
                &format!("{}[{vi}]", axis_shown(&axis.path)),
                format!("{}: {message}", e.path),
            );
        }
        let point: Vec<String> = axes
            .iter()
            .zip(value_index)
            .map(|(a, &vi)| format!("{} = {}", a.path, describe(&a.values[vi])))
            .collect();
        let message = if point.is_empty() {
            message
        } else {
            format!("{message} (at grid point {})", point.join(", "))
        };
        let e = ConfigError { message, span: None, ..e };
        e.locate(label, src)
    }

    /// The sweep's name (the config's `name`, or the file's stem).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The label the sweep file was read under.
    pub fn label(&self) -> &str {
        &self.label
    }

    /// The sweep file's text.
    pub fn source(&self) -> &str {
        &self.source
    }

    /// The id: a hash of every trial key, in order (16 hex digits).
    pub fn id(&self) -> &str {
        &self.id
    }

    /// Seeds per grid point.
    pub fn seeds(&self) -> usize {
        self.seeds
    }

    /// The axes, in file order.
    pub fn axes(&self) -> &[Axis] {
        &self.axes
    }

    /// The grid points, in grid order.
    pub fn points(&self) -> &[GridPoint] {
        &self.points
    }

    /// Every trial, in enumeration order.
    pub fn trials(&self) -> &[SweepTrial] {
        &self.trials
    }

    /// The trial `k`.
    pub fn trial(&self, k: usize) -> Result<&SweepTrial, SweepError> {
        self.trials.get(k).ok_or(SweepError::NoSuchTrial { trial: k, trials: self.trials.len() })
    }

    /// The values of point `p`'s axes, as `(field, value)`.
    pub fn point_values(&self, p: usize) -> Vec<(String, TomlValue)> {
        let point = &self.points[p];
        self.axes
            .iter()
            .zip(&point.value_index)
            .map(|(a, &vi)| (a.path.clone(), a.values[vi].clone()))
            .collect()
    }

    /// The one-trial experiment of trial `k`: its config (`seed + s`) and its TOML text, which
    /// `cargo xtask run` reproduces alone.
    pub fn experiment(&self, k: usize) -> Result<Experiment, SweepError> {
        let t = self.trial(k)?;
        let point = &self.points[t.point];
        let mut table = point.table.clone();
        table.insert("seed".into(), TomlValue::Integer(t.seed as i64));
        let text = toml::to_string(&table).map_err(|e| io(Path::new(&self.label))(e.to_string()))?;
        let mut prepared = point.prepared.clone();
        prepared.config.seed = t.seed;
        Ok(Experiment::from_parts(prepared, text, format!("{}#{}", self.label, t.key)))
    }

    /// Runs trial `k` in memory (never panics: a panic inside the library is recorded as an
    /// `error` termination with its message), showing each recorded row to `observer`.
    pub fn run_trial(
        &self,
        k: usize,
        observer: Option<&mut dyn FnMut(&UpdateRow) -> bool>,
    ) -> Result<TrialOutcome, SweepError> {
        let exp = self.experiment(k)?;
        let run = std::panic::AssertUnwindSafe(|| match observer {
            Some(f) => exp.run_trial_observed(0, f),
            None => exp.run_trial(0),
        });
        Ok(match std::panic::catch_unwind(run) {
            Ok(Ok(o)) => o,
            Ok(Err(e)) => TrialOutcome::failed(0, e.to_string()),
            Err(payload) => {
                let msg = payload
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| payload.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "unknown panic".into());
                TrialOutcome::failed(0, format!("panic: {msg}"))
            }
        })
    }

    /// The `sweep.json` of this sweep.
    pub fn manifest(&self) -> Value {
        let tv = |v: &TomlValue| serde_json::to_value(v).unwrap_or(Value::Null);
        json!({
            "name": self.name,
            "id": self.id,
            "nac_version": env!("CARGO_PKG_VERSION"),
            "seeds": self.seeds,
            "axes": self.axes.iter().map(|a| json!({
                "path": a.path,
                "values": a.values.iter().map(tv).collect::<Vec<_>>(),
            })).collect::<Vec<_>>(),
            "points": self.points.iter().map(|p| json!({
                "point": p.index,
                "value_index": p.value_index,
                "j_star": p.prepared.j_star.map_or(Value::Null, crate::trial::num),
            })).collect::<Vec<_>>(),
            "trials": self.trials.iter().map(|t| json!({
                "trial": t.index,
                "point": t.point,
                "seed_index": t.seed_index,
                "seed": t.seed,
                "key": t.key,
            })).collect::<Vec<_>>(),
        })
    }

    /// Makes `dir` this sweep's directory: refuses one that holds another sweep's trials,
    /// then writes `sweep.json` and `sweep.toml` (a copy of the file) if they are not there.
    pub fn open_dir(&self, dir: &Path) -> Result<(), SweepError> {
        std::fs::create_dir_all(dir.join(TRIALS_DIR)).map_err(|e| io(dir)(format!("cannot create: {e}")))?;
        let file = dir.join(SWEEP_FILE);
        let mine = format!("{} {}", self.name, self.id);
        if file.exists() {
            let text = std::fs::read_to_string(&file).map_err(|e| io(&file)(e.to_string()))?;
            let v: Value =
                serde_json::from_str(&text).map_err(|e| io(&file)(format!("not a sweep file: {e}")))?;
            if v["id"].as_str() != Some(self.id.as_str()) {
                let other =
                    format!("{} {}", v["name"].as_str().unwrap_or("?"), v["id"].as_str().unwrap_or("?"));
                return Err(SweepError::OtherSweep { dir: dir.to_path_buf(), other, this: mine });
            }
        } else {
            let foreign = std::fs::read_dir(dir.join(TRIALS_DIR))
                .map_err(|e| io(dir)(e.to_string()))?
                .filter_map(Result::ok)
                .any(|e| !e.file_name().to_string_lossy().starts_with('.'));
            if foreign {
                return Err(SweepError::OtherSweep {
                    dir: dir.to_path_buf(),
                    other: "trial directories without a sweep.json".into(),
                    this: mine,
                });
            }
            write_json(&file, &self.manifest()).map_err(io(&file))?;
        }
        let copy = dir.join("sweep.toml");
        if !copy.exists() {
            write_atomic(&copy, self.source.as_bytes()).map_err(io(&copy))?;
        }
        Ok(())
    }

    /// The directory of trial `k` under `dir`.
    pub fn trial_dir(&self, dir: &Path, k: usize) -> Result<PathBuf, SweepError> {
        Ok(dir.join(TRIALS_DIR).join(&self.trial(k)?.key))
    }

    /// Whether trial `k` is finished in `dir` (its directory exists under its key).
    pub fn is_finished(&self, dir: &Path, k: usize) -> Result<bool, SweepError> {
        Ok(self.trial_dir(dir, k)?.is_dir())
    }

    /// The `trial.json` of trial `k` with its outcome.
    pub fn trial_record(&self, k: usize, outcome: &TrialOutcome) -> Result<Value, SweepError> {
        let t = self.trial(k)?;
        let tv = |v: &TomlValue| serde_json::to_value(v).unwrap_or(Value::Null);
        Ok(json!({
            "sweep": self.name,
            "sweep_id": self.id,
            "key": t.key,
            "trial": t.index,
            "point": t.point,
            "axes": self.point_values(t.point).iter().map(|(p, v)| json!({"path": p, "value": tv(v)})).collect::<Vec<_>>(),
            "seed_index": t.seed_index,
            "seed": t.seed,
            "termination": outcome.termination,
            "detail": outcome.detail,
            "nac_version": env!("CARGO_PKG_VERSION"),
        }))
    }

    /// Writes trial `k`'s directory under `dir` atomically: every file into a temporary
    /// directory `.tmp-<key>-<pid>`, synced, then renamed to `<key>`. Returns `false` (and
    /// writes nothing) when the trial is already finished there. `before_rename` runs just
    /// before the rename (the fault-injection hook of the tests; `None` in use).
    pub fn write_trial(
        &self,
        dir: &Path,
        k: usize,
        outcome: &TrialOutcome,
        seconds: f64,
        before_rename: Option<&(dyn Fn() + Sync)>,
    ) -> Result<bool, SweepError> {
        let t = self.trial(k)?;
        let trials = dir.join(TRIALS_DIR);
        let done = trials.join(&t.key);
        if done.is_dir() {
            return Ok(false);
        }
        let tmp = trials.join(format!(".tmp-{}-{}", t.key, std::process::id()));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(|e| io(&tmp)(e.to_string()))?;
        }
        let exp = self.experiment(k)?;
        let result =
            RunResult { outcomes: vec![outcome.clone()], seconds, threads: rayon::current_num_threads() };
        exp.write(&result, &tmp).map_err(|e| io(&tmp)(e.to_string()))?;
        write_json(&tmp.join(TRIAL_FILE), &self.trial_record(k, outcome)?).map_err(io(&tmp))?;
        // the directory's entries reach the disk before the rename publishes it
        std::fs::File::open(&tmp).and_then(|f| f.sync_all()).map_err(|e| io(&tmp)(e.to_string()))?;
        if let Some(hook) = before_rename {
            hook();
        }
        match std::fs::rename(&tmp, &done) {
            Ok(()) => Ok(true),
            // another process finished the same trial first: its copy has the same bytes
            Err(_) if done.is_dir() => {
                let _ = std::fs::remove_dir_all(&tmp);
                Ok(false)
            }
            Err(e) => Err(io(&done)(e.to_string())),
        }
    }

    /// Runs the unfinished trials of `shard` in parallel (the current rayon pool) and writes
    /// their directories under `dir` (see [`Sweep::open_dir`], which runs first). Leftover
    /// temporary directories of those trials (a killed run's) are removed first.
    pub fn run(&self, dir: &Path, shard: Shard, opts: &RunOptions) -> Result<SweepReport, SweepError> {
        self.open_dir(dir)?;
        let t0 = Instant::now();
        let mine: Vec<usize> = (0..self.trials.len()).filter(|&k| shard.contains(k)).collect();
        let mut pending = Vec::new();
        for &k in &mine {
            if !self.is_finished(dir, k)? {
                pending.push(k);
            }
        }
        let trials_dir = dir.join(TRIALS_DIR);
        let stale: std::collections::HashSet<&str> =
            pending.iter().map(|&k| self.trials[k].key.as_str()).collect();
        for e in
            std::fs::read_dir(&trials_dir).map_err(|e| io(&trials_dir)(e.to_string()))?.filter_map(Result::ok)
        {
            let name = e.file_name().to_string_lossy().into_owned();
            if let Some(rest) = name.strip_prefix(".tmp-")
                && rest.rsplit_once('-').is_some_and(|(key, _)| stale.contains(key))
            {
                std::fs::remove_dir_all(e.path()).map_err(|er| io(&e.path())(er.to_string()))?;
            }
        }
        let written = AtomicUsize::new(0);
        let hook = || {
            if opts.abort_before_rename_after.is_some_and(|n| written.load(Ordering::SeqCst) >= n) {
                // a crash at the worst moment: every file written, the directory not published
                std::process::abort();
            }
        };
        let results: Vec<Result<(usize, &'static str), SweepError>> = pending
            .par_iter()
            .map(|&k| {
                let t = Instant::now();
                let outcome = self.run_trial(k, None)?;
                let hook_ref: &(dyn Fn() + Sync) = &hook;
                let hook = opts.abort_before_rename_after.map(|_| hook_ref);
                self.write_trial(dir, k, &outcome, t.elapsed().as_secs_f64(), hook)?;
                written.fetch_add(1, Ordering::SeqCst);
                Ok((k, outcome.termination))
            })
            .collect();
        let mut report = SweepReport {
            in_shard: mine.len(),
            skipped: mine.len() - pending.len(),
            ran: 0,
            errors: 0,
            seconds: 0.0,
        };
        for r in results {
            let (_, termination) = r?;
            report.ran += 1;
            report.errors += usize::from(termination == "error");
        }
        report.seconds = t0.elapsed().as_secs_f64();
        Ok(report)
    }
}

/// Options of [`Sweep::run`].
#[derive(Debug, Clone, Copy, Default)]
pub struct RunOptions {
    /// Fault injection for the tests: abort the process (as a kill would) just before the
    /// rename that publishes a trial directory, once this many have been published.
    pub abort_before_rename_after: Option<usize>,
}

/// What [`Sweep::run`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepReport {
    /// Trials of the shard.
    pub in_shard: usize,
    /// Of those, already finished (skipped).
    pub skipped: usize,
    /// Run now.
    pub ran: usize,
    /// Of those run now, ended with `termination = "error"` (recorded, not averaged in).
    pub errors: usize,
    /// Wall time (s).
    pub seconds: f64,
}
