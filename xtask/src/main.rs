//! `cargo xtask`: the command-line entry points of nac.
//!
//! Subcommands: `reproduce [NAME…]` (the paper's figures and claims, `docs/reproduction.md`),
//! `analyze FILE` (an LQR question answered by the exact oracle, `docs/environments-lqr.md`),
//! `run FILE.toml` (an experiment from a config, `docs/configs.md`), `sweep FILE.toml` and
//! `aggregate DIR` (grids × seeds and their statistics, `docs/sweeps.md`), `bench` (the
//! headline performance figures, `docs/performance.md`), `motor` (the motor-control scaling
//! study, `docs/motor-control.md`), `test` (every test, Rust and
//! Python: the README's test command) and `python ARGS…` (the project's Python environment,
//! `docs/python.md`).

use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

mod bench;
mod motor;
mod progress;
mod python;
mod reproduce;
mod run;
mod sweep;

#[derive(Parser)]
#[command(name = "cargo xtask", about = "nac: Natural Actor-Critic reproduction and tools")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Answer an LQR question (J, gradient, Fisher, natural gradient, optimum) from a JSON file.
    Analyze {
        /// Path of the JSON file.
        file: PathBuf,
    },
    /// Regenerate the paper's figures and check its claims (all experiments by default).
    Reproduce {
        /// Experiments to run (default: all): fig1, fig2, fig2-noise, sec4, endnote1.
        #[arg(value_parser = experiment_parser())]
        experiments: Vec<nac_reproduce::Experiment>,
        /// Reduced sizes for CI (seconds in all).
        #[arg(long)]
        quick: bool,
        /// Output folder (default: target/reproduce, or target/reproduce-quick with --quick).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Master seed of every random stream.
        #[arg(long, default_value_t = 2003)]
        seed: u64,
        /// Also write docs/results.md and its figures (for the published full run).
        #[arg(long)]
        publish_docs: bool,
    },
    /// The motor-control scaling study: episodes to learn an N-link arm's reach against the
    /// number of primitive parameters, per method (docs/motor-control.md).
    Motor {
        /// The CI-sized study (N = 1, 2 links, K = 5, 3 seeds; seconds).
        #[arg(long)]
        quick: bool,
        /// Output folder (default: target/motor, or target/motor-quick with --quick).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Seeds per cell and method (default: 10, or 3 with --quick).
        #[arg(long)]
        seeds: Option<usize>,
        /// Worker threads (default: all cores, or RAYON_NUM_THREADS).
        #[arg(long)]
        threads: Option<usize>,
        /// Also copy the tables and figures into docs/motor-control/ (for the published run).
        #[arg(long)]
        publish_docs: bool,
    },
    /// Measure the headline performance figures (medians over repeats) into DIR/bench.json.
    Bench {
        /// Output directory (default: target/bench under the workspace root).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Timed repeats per figure; the median is reported.
        #[arg(long, default_value_t = 7)]
        repeats: usize,
        /// Run one workload only, without writing bench.json (for profiling).
        #[arg(long, value_enum)]
        only: Option<bench::Only>,
        /// Runs 20 times shorter (a smoke test; the figures are noisier).
        #[arg(long)]
        quick: bool,
        /// Count instructions per NAC step instead of timing: runs this binary's
        /// `bench --only nac` under `valgrind --tool=callgrind` with `--repeats 1` and
        /// `--repeats 2` and divides the difference by the steps of one run.
        #[arg(long)]
        instructions: bool,
    },
    /// Train any algorithm on any built-in environment from a TOML config (docs/configs.md).
    Run {
        /// Path of the TOML config.
        file: PathBuf,
        /// Output folder (default: `target/run/<file stem>`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Run a sweep (a config plus `[sweep]` axes and seeds), resumable and shardable (docs/sweeps.md).
    Sweep {
        /// Path of the sweep file.
        file: PathBuf,
        /// Output folder (default: `target/sweep/<file stem>`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Run only the trials k with k mod N = I (e.g. `--shard $SLURM_ARRAY_TASK_ID/8`).
        #[arg(long, value_name = "I/N")]
        shard: Option<String>,
        /// Worker threads (default: all cores, or RAYON_NUM_THREADS).
        #[arg(long)]
        threads: Option<usize>,
        /// Fault injection for the tests: abort just before publishing a trial once this many are.
        #[arg(long, hide = true)]
        abort_before_rename_after: Option<usize>,
    },
    /// Statistics across seeds of a sweep's trials: CSV, Markdown ranking, SVG curves (docs/sweeps.md).
    Aggregate {
        /// The sweep's output folder.
        dir: PathBuf,
        /// Where to write (default: DIR/aggregate).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Bootstrap resamples per interval.
        #[arg(long, default_value_t = 2000)]
        resamples: usize,
    },
    /// Run every test: `cargo test --workspace --release`, then the Python package's pytest
    /// suite in a virtual environment under target/ (created and filled on first use).
    Test {
        /// Only the Rust tests.
        #[arg(long, conflicts_with = "python_only")]
        rust_only: bool,
        /// Only the Python tests.
        #[arg(long)]
        python_only: bool,
    },
    /// Run the project's Python (target/py-venv, with the package installed) with ARGS.
    Python {
        /// Arguments for python (a script and its options).
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
}

/// The experiments by name, each with its line of help.
fn experiment_parser() -> impl clap::builder::TypedValueParser<Value = nac_reproduce::Experiment> {
    use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
    let values = nac_reproduce::Experiment::ALL.map(|e| PossibleValue::new(e.name()).help(e.about()));
    PossibleValuesParser::new(values).try_map(|s| s.parse::<nac_reproduce::Experiment>())
}

/// The repository root (the parent of this crate's folder).
pub(crate) fn project_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// Runs `go` on a rayon pool of `threads` workers (`None`: the global pool, all cores or
/// `RAYON_NUM_THREADS`); `Some(0)` is refused as `--threads 0`.
pub(crate) fn with_threads<T: Send>(
    threads: Option<usize>,
    go: impl FnOnce() -> Result<T, String> + Send,
) -> Result<T, String> {
    match threads {
        Some(0) => Err("--threads 0: must be at least 1".into()),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| format!("cannot start {n} threads: {e}"))?
            .install(go),
        None => go(),
    }
}

/// Prints a command's report on stdout; a closed pipe (`cargo xtask analyze … | head`) is
/// not an error (`println!` would panic on it).
fn emit(text: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if let Err(e) = writeln!(out, "{text}").and_then(|()| out.flush())
        && e.kind() != std::io::ErrorKind::BrokenPipe
    {
        eprintln!("error: cannot write to stdout: {e}");
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Analyze { file } => nac_experiment::analyze::analyze_file(&file).map(|out| emit(&out)),
        Command::Reproduce { experiments, quick, out, seed, publish_docs } => {
            let out = out.unwrap_or_else(|| {
                project_root().join("target").join(if quick { "reproduce-quick" } else { "reproduce" })
            });
            let docs = publish_docs.then(|| project_root().join("docs"));
            let opts = reproduce::Options { quick, out, seed, publish_docs: docs };
            match reproduce::run(&experiments, &opts) {
                Ok(true) => Ok(()),
                Ok(false) => Err("some of the paper's claims failed (see summary.json)".into()),
                Err(e) => Err(e),
            }
        }
        Command::Motor { quick, out, seeds, threads, publish_docs } => {
            let out = out.unwrap_or_else(|| {
                project_root().join("target").join(if quick { "motor-quick" } else { "motor" })
            });
            let publish_docs = publish_docs.then(|| project_root().join("docs"));
            motor::run(&motor::Options { quick, out, seeds, threads, publish_docs }).map(|s| emit(&s))
        }
        Command::Bench { out, instructions: true, quick, .. } => {
            let out = out.unwrap_or_else(|| project_root().join("target").join("bench"));
            bench::instructions_per_nac_step(&out, quick).map(|s| emit(&s))
        }
        Command::Bench { out, repeats, only, quick, .. } => {
            let out = out.unwrap_or_else(|| project_root().join("target").join("bench"));
            bench::run(&out, repeats, only, quick).map(|s| emit(&s))
        }
        Command::Run { file, out } => {
            let out = out.unwrap_or_else(|| run::default_out(&project_root(), &file));
            run::run_file(&file, &out).map(|s| emit(&s))
        }
        Command::Sweep { file, out, shard, threads, abort_before_rename_after } => {
            let out = out.unwrap_or_else(|| sweep::default_out(&project_root(), &file));
            let opts = nac_experiment::sweep::RunOptions { abort_before_rename_after };
            sweep::run(&file, &out, shard.as_deref(), threads, opts).map(|s| emit(&s))
        }
        Command::Aggregate { dir, out, resamples } => {
            sweep::aggregate_dir(&dir, out.as_deref(), resamples).map(|s| emit(&s))
        }
        Command::Test { rust_only, python_only } => python::test(&project_root(), !python_only, !rust_only),
        Command::Python { args } => python::run(&project_root(), &args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("error: {msg}");
            ExitCode::FAILURE
        }
    }
}
