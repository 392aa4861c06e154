//! `cargo xtask analyze FILE` (placeholder until the LQR oracle lands).

use std::path::Path;

/// Reads the JSON file at `path` and returns the answer as a JSON string, or a one-line error.
pub fn run(path: &Path) -> Result<String, String> {
    Err(format!("{}: analyze is not implemented yet", path.display()))
}
