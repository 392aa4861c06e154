//! Tests of `cargo xtask run` (the command line over `nac_experiment`; the library's own
//! tests are in `crates/nac-experiment/src/tests.rs`).

use super::*;

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("nac-run-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A valid config with `gamma = 0.9` on line 9.
const GOOD: &str = r#"
seed = 1
[environment]
kind = "lqr"
a = [[1.0]]
b = [[1.0]]
q = [[1.0]]
r = [[0.1]]
gamma = 0.9
s0 = [[1.0]]
[policy]
kind = "linear_gaussian"
gain = [[-0.3]]
sigma = [0.5]
[basis]
kind = "quadratic"
[algorithm]
kind = "nac"
alpha = 0.1
solver = { kind = "recursive", delta = 1e-6 }
convergence = { kind = "one_step", epsilon = 0.0175, min_samples = 50 }
[budget]
max_steps = 2000
"#;

/// Replaces the first occurrence of `from` in [`GOOD`].
fn good_with(from: &str, to: &str) -> String {
    assert!(GOOD.contains(from), "{from}");
    GOOD.replacen(from, to, 1)
}

#[test]
fn the_cli_reports_bad_files_in_one_line() {
    let dir = tmp_dir("cli");
    std::fs::create_dir_all(&dir).unwrap();
    let missing = dir.join("missing.toml");
    assert!(run_file(&missing, &dir).unwrap_err().contains("cannot read"));
    let binary = dir.join("binary.toml");
    std::fs::write(&binary, [0xff, 0xfe, 0x00]).unwrap();
    let e = run_file(&binary, &dir).unwrap_err();
    assert!(e.contains("UTF-8") && !e.contains('\n'), "{e}");
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, good_with("gamma = 0.9", "gamma = 2")).unwrap();
    let e = run_file(&bad, &dir).unwrap_err();
    assert!(e.starts_with(&format!("{}:9:", bad.display())) && e.contains("environment.gamma"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
