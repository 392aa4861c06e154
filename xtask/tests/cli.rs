//! The command line as a user meets it: exit status and the one-line error on stderr.

use std::path::PathBuf;
use std::process::Command;

fn xtask() -> Command {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
}

fn tmp(name: &str, contents: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nac-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, contents).unwrap();
    p
}

/// Runs the command and returns (exit success, stdout, stderr).
fn run(args: &[&str]) -> (bool, String, String) {
    let out = xtask().args(args).output().expect("run xtask");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

fn assert_one_line_error(args: &[&str], needle: &str) {
    let (ok, stdout, stderr) = run(args);
    assert!(!ok, "{args:?} exited successfully");
    assert!(stdout.is_empty(), "{args:?} wrote to stdout: {stdout}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "{args:?}: expected one line on stderr, got {stderr:?}");
    assert!(lines[0].contains(needle), "{args:?}: {:?} does not name {needle:?}", lines[0]);
    assert!(!stderr.contains("panicked"), "{args:?} panicked: {stderr}");
}

const SCALAR: &str = include_str!("../../docs/examples/analyze-scalar.json");

#[test]
fn analyze_answers_on_stdout_and_exits_zero() {
    let f = tmp("ok.json", SCALAR);
    let (ok, stdout, _) = run(&["analyze", f.to_str().unwrap()]);
    assert!(ok);
    let v: serde_json::Value = serde_json::from_str(&stdout).expect("stdout is one JSON object");
    assert_eq!(v["stable"], true);
    assert!(v["J"].as_f64().is_some_and(|j| j < 0.0));
}

#[test]
fn analyze_bad_input_exits_nonzero_with_one_line() {
    assert_one_line_error(&["analyze", "/nonexistent/in.json"], "cannot read");
    let cases = [
        ("syntax.json", "{ not json".to_string(), "invalid input"),
        ("gamma.json", SCALAR.replace("0.95", "1.5"), "gamma"),
        ("sigma.json", SCALAR.replace("[0.2]", "[-0.2]"), "sigma[0]"),
        ("r.json", SCALAR.replace("[[0.05]]", "[[-1.0]]"), "positive definite"),
        ("unknown.json", SCALAR.replace("\"gamma\"", "\"extra\": 1, \"gamma\""), "unknown field `extra`"),
        ("overflow.json", SCALAR.replace("0.95", "1e400"), "out of range"),
        ("dims.json", SCALAR.replace("\"K\": [[-0.5]]", "\"K\": [[-0.5, 1.0]]"), "dimension mismatch in K"),
    ];
    for (name, text, needle) in cases {
        assert_ne!(text, SCALAR, "{name}: the edit did not apply");
        let f = tmp(name, &text);
        assert_one_line_error(&["analyze", f.to_str().unwrap()], needle);
    }
}

#[test]
fn run_bad_config_exits_nonzero_with_one_line() {
    let shipped = include_str!("../../docs/configs/nac-cartpole.toml");
    let bad = shipped.replace("noise_sd = 0.0", "noise_sd = -1.0");
    assert_ne!(bad, shipped, "the edit did not apply");
    let f = tmp("bad.toml", &bad);
    let out = std::env::temp_dir().join(format!("nac-cli-run-{}", std::process::id()));
    assert_one_line_error(&["run", f.to_str().unwrap(), "--out", out.to_str().unwrap()], "noise_sd");
    let f = tmp("unknown.toml", &shipped.replace("noise_sd = 0.0", "noise_sd = 0.0\nfriction = 1.0"));
    assert_one_line_error(&["run", f.to_str().unwrap(), "--out", out.to_str().unwrap()], "friction");
}

/// `cargo xtask motor --quick`: the study's files, with the bytes recorded in
/// `motor-quick.sha256` (the `sha256sum` of the files but `manifest.json`, recorded before the
/// study's tables and figures moved to `nac_reproduce::motor`), then a rerun that reuses
/// every trial and writes the same table; bad options are one-line errors.
#[test]
fn motor_quick_writes_the_study_and_resumes_from_its_trials() {
    let dir = std::env::temp_dir().join(format!("nac-cli-motor-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.to_str().unwrap();
    let (ok, first, stderr) = run(&["motor", "--quick", "--out", out]);
    assert!(ok, "{stderr}");
    assert!(first.contains("36 trials (0 reused"), "{first}");
    for f in [
        "trials.csv",
        "scaling.csv",
        "scaling.md",
        "scaling.svg",
        "curves-N2-K5.svg",
        "movement-N2-K5.svg",
        "manifest.json",
    ] {
        let p = dir.join(f);
        assert!(std::fs::metadata(&p).is_ok_and(|m| m.len() > 0), "{f} missing");
    }
    let csv = std::fs::read_to_string(dir.join("scaling.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2 * 6, "{csv}");
    for line in include_str!("motor-quick.sha256").lines() {
        use sha2::{Digest, Sha256};
        let (hash, file) = line.split_once("  ").unwrap();
        let got: String = Sha256::digest(std::fs::read(dir.join(file)).unwrap())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(got, hash, "{file} differs from the recorded bytes");
    }
    let table = std::fs::read_to_string(dir.join("scaling.md")).unwrap();
    let (ok, second, _) = run(&["motor", "--quick", "--out", out]);
    assert!(ok);
    assert!(second.contains("36 trials (36 reused"), "{second}");
    assert_eq!(std::fs::read_to_string(dir.join("scaling.md")).unwrap(), table);
    assert_one_line_error(&["motor", "--quick", "--out", out, "--threads", "0"], "--threads 0");
    assert_one_line_error(&["motor", "--quick", "--out", out, "--seeds", "0"], "seeds");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A report piped into a reader that stops early (`cargo xtask analyze … | head -c 1`) is not
/// a panic.
#[test]
fn a_closed_stdout_pipe_is_not_a_panic() {
    use std::io::Read;
    let f = tmp("pipe.json", SCALAR);
    let mut child = xtask()
        .args(["analyze", f.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader goes away before the report is written
    let status = child.wait().unwrap();
    let mut stderr = String::new();
    child.stderr.take().unwrap().read_to_string(&mut stderr).unwrap();
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(status.success(), "{stderr}");
}

/// `bench --only drift --quick` writes its study, and the study sees what the rebuild is for:
/// with noise (updates after 2 000 samples), the natural gradient from the maintained inverse
/// stays within 1e-10 of a fresh inverse's (median, up to 100 updates since the last
/// rebuild) when rebuilding every 100 samples, and drifts beyond 1e-7 without rebuilds.
/// A rebuild that did nothing would give both runs the same drift and fail the first bound.
#[test]
fn the_drift_study_sees_the_rebuild_remove_the_drift() {
    let dir = std::env::temp_dir().join(format!("nac-cli-drift-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (ok, stdout, stderr) = run(&["bench", "--only", "drift", "--quick", "--out", dir.to_str().unwrap()]);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("rebuild_every 100"), "{stdout}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("drift.json")).unwrap()).unwrap();
    let runs = json["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4);
    let median = |noise: f64, interval: u64, at_most: u64| {
        let run = runs
            .iter()
            .find(|r| {
                r["noise_sd"].as_f64() == Some(noise) && r["run"]["rebuild_every"].as_u64() == Some(interval)
            })
            .unwrap();
        let groups = run["run"]["by_updates_since_exact"].as_array().unwrap();
        let g = groups.iter().find(|g| g["updates_since_exact_at_most"].as_u64() == Some(at_most)).unwrap();
        g["errors"]["median"].as_f64().unwrap()
    };
    assert!(median(0.001, 100, 100) < 1e-10, "rebuilt: {}", median(0.001, 100, 100));
    for at_most in [200, 400, 1000] {
        assert!(
            median(0.001, 0, at_most) > 1e-7,
            "never rebuilt, <= {at_most}: {}",
            median(0.001, 0, at_most)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
