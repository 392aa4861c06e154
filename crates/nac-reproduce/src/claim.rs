//! What a study returns: its claims (each a comparison of two quantities computed by
//! different routes, with its pass rule), its files, its settings and its report section.

use crate::Experiment;
use nac_experiment::output::Files;
use serde::Serialize;
use serde_json::Value;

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

/// What one study produced.
#[derive(Debug, Clone)]
pub struct ExperimentOutput {
    /// Which experiment.
    pub experiment: Experiment,
    /// Its claims.
    pub claims: Vec<Claim>,
    /// Its tables and figures, by path relative to the output folder
    /// (`{experiment}/{name}`), in memory: the caller writes them.
    pub files: Files,
    /// The settings used (for the report and manifest).
    pub settings: Value,
    /// A markdown section for `report.md` (figures linked by bare file name).
    pub report: String,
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
