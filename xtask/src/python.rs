//! `cargo xtask test` and `cargo xtask python`: the Python side of the workspace, tested as a
//! user installs it — from a wheel, with no Rust toolchain in reach.
//!
//! Two virtual environments under `target/`, both made with the machine's `python3` (3.10 or
//! newer, or `$NAC_PYTHON`):
//!
//! - `target/py-build` holds the build tool (`crates/nac-py/requirements-build.txt`:
//!   maturin). It builds the sdist (`maturin sdist`), unpacks it, and builds the abi3 wheel
//!   from the unpacked sdist (`maturin build --release`), so one build proves both;
//! - `target/py-venv` holds only what the package and its tests need
//!   (`crates/nac-py/requirements-test.txt`). The wheel is installed into it, and pytest runs
//!   in it, with every directory holding `cargo` or `rustc` removed from `PATH`. The tests
//!   that compare Python with the Rust command line find cargo through `$CARGO` (and rustc
//!   through `$RUSTC`) only, and `tests/test_wheel.py` checks that the package itself has no
//!   toolchain in reach and is imported from the installed wheel.
//!
//! Nothing is installed outside `target/`.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// The name of the Python distribution (the import name is `nac`); its files start with the
/// normalized form `nac_rl`.
const DIST_FILE_STEM: &str = "nac_rl";

fn status(cmd: &mut Command, what: &str) -> Result<(), String> {
    let st = cmd.status().map_err(|e| format!("{what}: cannot start ({e})"))?;
    if st.success() { Ok(()) } else { Err(format!("{what}: failed ({st})")) }
}

/// The interpreter that creates the virtual environments: `$NAC_PYTHON`, else `python3`.
fn base_python() -> String {
    std::env::var("NAC_PYTHON").unwrap_or_else(|_| "python3".to_string())
}

/// The `python` of the virtual environment `target/NAME`, created on first use and filled
/// from `requirements` (pip skips what is already installed).
fn venv(root: &Path, name: &str, requirements: &Path) -> Result<PathBuf, String> {
    let dir = root.join("target").join(name);
    let python = dir.join("bin").join("python");
    if !python.exists() {
        eprintln!("== creating {}", dir.display());
        status(Command::new(base_python()).args(["-m", "venv"]).arg(&dir), "python3 -m venv")?;
    }
    eprintln!("== pip install -r {} (into {})", requirements.display(), dir.display());
    status(
        Command::new(&python)
            .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check", "-r"])
            .arg(requirements),
        "pip install -r",
    )?;
    Ok(python)
}

/// The files in `dir` whose names start with `nac_rl-` and end with `suffix`.
fn dist_files(dir: &Path, suffix: &str) -> Vec<PathBuf> {
    let prefix = format!("{DIST_FILE_STEM}-");
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut out: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with(&prefix) && n.ends_with(suffix))
        })
        .collect();
    out.sort();
    out
}

/// Builds the sdist, then the abi3 wheel from the unpacked sdist, into `target/wheels`;
/// returns the wheel's path.
pub fn build_wheel(root: &Path) -> Result<PathBuf, String> {
    let started = Instant::now();
    let py = venv(root, "py-build", &root.join("crates/nac-py/requirements-build.txt"))?;
    let out = root.join("target").join("wheels");
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    for old in dist_files(&out, ".whl").into_iter().chain(dist_files(&out, ".tar.gz")) {
        std::fs::remove_file(&old).map_err(|e| format!("{}: {e}", old.display()))?;
    }

    eprintln!("== maturin sdist (crates/nac-py)");
    status(
        Command::new(&py)
            .current_dir(root)
            .args(["-m", "maturin", "sdist", "--manifest-path", "crates/nac-py/Cargo.toml", "--out"])
            .arg(&out),
        "maturin sdist",
    )?;
    let sdist = match dist_files(&out, ".tar.gz").as_slice() {
        [one] => one.clone(),
        found => {
            return Err(format!(
                "maturin sdist: expected one {DIST_FILE_STEM}-*.tar.gz in {}, found {found:?}",
                out.display()
            ));
        }
    };

    // unpack it where no workspace encloses it, and build the wheel from it (the same
    // target directory, so the crates.io dependencies are not compiled again)
    let unpacked = root.join("target").join("py-sdist");
    if unpacked.exists() {
        std::fs::remove_dir_all(&unpacked).map_err(|e| format!("{}: {e}", unpacked.display()))?;
    }
    status(
        Command::new(&py)
            // every file gets the time of unpacking: the sdist's timestamps are fixed, and cargo,
            // seeing old times, would reuse the previous build of changed sources
            .args([
                "-c",
                "import os, sys, tarfile; tarfile.open(sys.argv[1]).extractall(sys.argv[2], filter='data'); \
                 [os.utime(os.path.join(d, f)) for d, _, fs in os.walk(sys.argv[2]) for f in fs]",
            ])
            .arg(&sdist)
            .arg(&unpacked),
        "unpacking the sdist",
    )?;
    let name = sdist.file_name().and_then(|n| n.to_str()).unwrap_or_default();
    let tree = unpacked.join(name.trim_end_matches(".tar.gz"));
    eprintln!("== maturin build --release (from the sdist {})", sdist.display());
    status(
        Command::new(&py)
            .current_dir(&tree)
            .env("CARGO_TARGET_DIR", root.join("target"))
            .args(["-m", "maturin", "build", "--release", "--out"])
            .arg(&out),
        "maturin build --release",
    )?;
    let wheel = match dist_files(&out, ".whl").as_slice() {
        [one] => one.clone(),
        found => {
            return Err(format!(
                "maturin build: expected one {DIST_FILE_STEM}-*.whl in {}, found {found:?}",
                out.display()
            ));
        }
    };
    let file = wheel.file_name().and_then(|n| n.to_str()).unwrap_or_default();
    if !file.contains("-abi3-") {
        return Err(format!("{file}: not an abi3 wheel"));
    }
    eprintln!(
        "== built {} and {} in {:.0} s",
        sdist.display(),
        wheel.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(wheel)
}

/// `PATH` without the directories that hold a `cargo` or `rustc`.
fn path_without_rust() -> OsString {
    let path = std::env::var_os("PATH").unwrap_or_default();
    let kept: Vec<PathBuf> = std::env::split_paths(&path)
        .filter(|dir| !["cargo", "rustc"].iter().any(|tool| dir.join(tool).exists()))
        .collect();
    std::env::join_paths(kept).unwrap_or_default()
}

/// The first `tool` on `PATH`, as an absolute path.
fn which(tool: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join(tool)).find(|p| p.is_file())
}

/// A command of the test environment: `PATH` without Rust, and no Rust variable but the
/// explicit `$CARGO`/`$RUSTC` the cross-route tests use for their references.
fn without_rust(python: &Path) -> Command {
    let mut cmd = Command::new(python);
    cmd.env("PATH", path_without_rust());
    for var in ["CARGO", "RUSTC", "RUSTDOC", "RUSTUP_TOOLCHAIN", "CARGO_MANIFEST_DIR"] {
        cmd.env_remove(var);
    }
    cmd
}

/// The test environment's `python` with the freshly built wheel installed (without Rust on
/// `PATH`).
pub fn prepare(root: &Path) -> Result<PathBuf, String> {
    let wheel = build_wheel(root)?;
    let py = venv(root, "py-venv", &root.join("crates/nac-py/requirements-test.txt"))?;
    eprintln!("== pip install {} (no cargo or rustc on PATH)", wheel.display());
    status(
        without_rust(&py)
            .args([
                "-m",
                "pip",
                "install",
                "--quiet",
                "--disable-pip-version-check",
                "--force-reinstall",
                "--no-deps",
            ])
            .arg(&wheel),
        "pip install (the wheel)",
    )?;
    // its dependencies (numpy, gymnasium) are those of the requirements: pip says if they fit
    status(without_rust(&py).args(["-m", "pip", "check", "--disable-pip-version-check"]), "pip check")?;
    Ok(py)
}

/// The README's test command: the Rust tests, then the Python tests against the wheel.
pub fn test(root: &Path, rust: bool, python: bool) -> Result<(), String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string());
    if rust {
        eprintln!("== cargo test --workspace --release");
        status(
            Command::new(&cargo).current_dir(root).args(["test", "--workspace", "--release"]),
            "cargo test",
        )?;
    }
    if python {
        let started = Instant::now();
        let py = prepare(root)?;
        eprintln!("== pytest crates/nac-py/tests (the installed wheel; no cargo or rustc on PATH)");
        let mut cmd = without_rust(&py);
        // the references of the cross-route tests (Python against `cargo run -p xtask …`)
        cmd.env("CARGO", which("cargo").unwrap_or_else(|| PathBuf::from(&cargo)));
        if let Some(rustc) = which("rustc") {
            cmd.env("RUSTC", rustc);
        }
        cmd.env("NAC_WHEEL_TEST", "1");
        status(cmd.current_dir(root).args(["-m", "pytest", "-q", "crates/nac-py/tests"]), "pytest")?;
        eprintln!("== the Python half took {:.0} s", started.elapsed().as_secs_f64());
    }
    Ok(())
}

/// Runs the test environment's `python` with `args` (after [`prepare`]).
pub fn run(root: &Path, args: &[String]) -> Result<(), String> {
    let py = prepare(root)?;
    status(Command::new(py).current_dir(root).args(args), "python")
}
