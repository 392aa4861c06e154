//! `cargo xtask run FILE.toml [--out DIR]`: trains any algorithm on any built-in environment
//! with any fitting policy and basis, from a TOML config that fully determines the run
//! (schema in `nac_experiment::config`, user guide in `docs/configs.md`; the parsing,
//! validation, trial driver and output writer are the `nac_experiment` library).
//!
//! Outputs in `DIR`: `curve.csv` (the learning curve of every trial), `summary.json` (final
//! parameters and returns, the oracle's `J` where one exists, with `J*`), `curve.svg`,
//! `config.toml` (a copy of the input) and `manifest.json` (timings and the machine; the
//! only file that differs between two runs of the same config).
//!
//! Trials run in parallel (rayon), each with its own `Pcg64` streams derived from the seed
//! and the trial index, and are gathered in trial order: every output except the manifest
//! is byte-identical whatever the thread count.

#[cfg(test)]
mod tests;

use nac_experiment::prepare::{self, Overrides};
pub use nac_experiment::run_source;
use std::path::{Path, PathBuf};

/// `ROOT/target/run/<stem of file>`.
pub fn default_out(root: &Path, file: &Path) -> PathBuf {
    let stem = file.file_stem().and_then(|s| s.to_str()).unwrap_or("run");
    root.join("target").join("run").join(stem)
}

/// The command: reads `file`, runs it, writes into `out`, and returns a short report.
pub fn run_file(file: &Path, out: &Path) -> Result<String, String> {
    let label = file.display().to_string();
    let meta = std::fs::metadata(file).map_err(|e| format!("cannot read {label}: {e}"))?;
    if meta.len() > prepare::MAX_FILE_BYTES as u64 {
        return Err(format!("{label}: the file is larger than {} bytes", prepare::MAX_FILE_BYTES));
    }
    let bytes = std::fs::read(file).map_err(|e| format!("cannot read {label}: {e}"))?;
    let src = String::from_utf8(bytes).map_err(|e| format!("{label}: not UTF-8 text ({e})"))?;
    let stem = file.file_stem().and_then(|s| s.to_str()).unwrap_or("run");
    let report = run_source(&src, &label, stem, out, Overrides::default())?;
    let failed = report.outcomes.iter().filter(|o| o.termination == "error").count();
    if failed > 0 && failed == report.outcomes.len() {
        // outputs are written (they say what went wrong), but the command failed
        let first = prepare::one_line(
            report.outcomes.iter().find_map(|o| o.detail.as_deref()).unwrap_or("unknown error"),
        );
        return Err(format!(
            "{label}: every trial ({failed}) ended with an error, the first: {first} (outputs in {})",
            out.display()
        ));
    }
    if failed > 0 {
        return Ok(format!(
            "{}
{failed} trial(s) ended with an error (see summary.json)",
            report.text
        ));
    }
    Ok(report.text)
}
