//! `cargo xtask test` and `cargo xtask python`: the Python side of the workspace.
//!
//! The virtual environment lives in `target/py-venv`, created with the machine's `python3`
//! (3.10 or newer) and filled from `crates/nac-py/requirements-test.txt`; the package is
//! then installed with the README's command, `pip install ./crates/nac-py` (maturin builds
//! it). Nothing is installed outside `target/`.

use std::path::{Path, PathBuf};
use std::process::Command;

fn status(cmd: &mut Command, what: &str) -> Result<(), String> {
    let st = cmd.status().map_err(|e| format!("{what}: cannot start ({e})"))?;
    if st.success() { Ok(()) } else { Err(format!("{what}: failed ({st})")) }
}

/// The interpreter that creates the virtual environment: `$NAC_PYTHON`, else `python3`.
fn base_python() -> String {
    std::env::var("NAC_PYTHON").unwrap_or_else(|_| "python3".to_string())
}

/// The virtual environment's `python`, creating the environment and installing the test
/// requirements and the package (the README's command) first.
pub fn prepare(root: &Path) -> Result<PathBuf, String> {
    let venv = root.join("target").join("py-venv");
    let python = venv.join("bin").join("python");
    if !python.exists() {
        eprintln!("== creating {}", venv.display());
        status(Command::new(base_python()).args(["-m", "venv"]).arg(&venv), "python3 -m venv")?;
    }
    let reqs = root.join("crates").join("nac-py").join("requirements-test.txt");
    eprintln!("== pip install -r {}", reqs.display());
    status(
        Command::new(&python)
            .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check", "-r"])
            .arg(&reqs),
        "pip install (test requirements)",
    )?;
    eprintln!("== pip install ./crates/nac-py (the README's install command)");
    status(
        Command::new(&python).current_dir(root).args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "./crates/nac-py",
        ]),
        "pip install ./crates/nac-py",
    )?;
    Ok(python)
}

/// The README's test command: the Rust tests, then the Python tests.
pub fn test(root: &Path, rust: bool, python: bool) -> Result<(), String> {
    if rust {
        eprintln!("== cargo test --workspace --release");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string());
        status(
            Command::new(cargo).current_dir(root).args(["test", "--workspace", "--release"]),
            "cargo test",
        )?;
    }
    if python {
        let py = prepare(root)?;
        eprintln!("== pytest crates/nac-py/tests");
        status(
            Command::new(py).current_dir(root).args(["-m", "pytest", "-q", "crates/nac-py/tests"]),
            "pytest",
        )?;
    }
    Ok(())
}

/// Runs the virtual environment's `python` with `args` (after [`prepare`]).
pub fn run(root: &Path, args: &[String]) -> Result<(), String> {
    let py = prepare(root)?;
    status(Command::new(py).current_dir(root).args(args), "python")
}
