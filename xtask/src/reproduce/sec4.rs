//! (in progress)
use super::{ExperimentOutput, Options};
use std::path::Path;

/// Runs the experiment.
pub fn run(_opts: &Options, _dir: &Path) -> Result<ExperimentOutput, String> {
    Err("sec4: not implemented yet".into())
}
