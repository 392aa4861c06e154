//! `cargo xtask sweep` / `aggregate` as a user meets them: a sweep killed mid-run and rerun
//! gives the aggregate of an uninterrupted one (recomputing nothing that had finished), a
//! crash just before a trial is published leaves nothing that is read as a result, shards
//! add up to the whole, and bad input is one line on stderr before anything runs.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn xtask() -> Command {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("nac-sweep-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// NAC on the cart-pole, 2 step sizes × 12 seeds: long enough (24 trials on one thread) to
/// be killed in the middle.
const SWEEP: &str = r#"
name = "kill"
seed = 11
[environment]
kind = "cartpole_linear"
[policy]
kind = "linear_gaussian"
gain_spread = 0.4
sigma_range = [0.5, 1.0]
sigma_param = "bounded"
[basis]
kind = "quadratic"
scale = 0.1
[algorithm]
kind = "nac"
alpha = 30.0
solver = { kind = "recursive", delta = 1e-12 }
convergence = { kind = "one_step", epsilon = 0.0175, min_samples = 200 }
[budget]
max_steps = 20000
[sweep]
seeds = 12
[sweep.axes]
"algorithm.alpha" = [20.0, 40.0]
"#;

fn write_sweep(dir: &Path) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let f = dir.join("kill.toml");
    std::fs::write(&f, SWEEP).unwrap();
    f
}

fn ok(args: &[&str]) -> String {
    let out = xtask().args(args).output().unwrap();
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Finished trial directories (not the temporary ones) with their inode and mtime.
fn finished(dir: &Path) -> Vec<(String, u64, std::time::SystemTime)> {
    use std::os::unix::fs::MetadataExt;
    let Ok(rd) = std::fs::read_dir(dir.join("trials")) else { return Vec::new() };
    let mut v: Vec<_> = rd
        .filter_map(Result::ok)
        .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
        .map(|e| {
            let m = e.metadata().unwrap();
            (e.file_name().to_string_lossy().into_owned(), m.ino(), m.modified().unwrap())
        })
        .collect();
    v.sort();
    v
}

/// Every file under `dir`, except manifests (timings), by relative path.
fn tree(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().filter_map(Result::ok) {
            let p = e.path();
            if e.file_name().to_string_lossy().starts_with('.') {
                continue;
            }
            if p.is_dir() {
                stack.push(p);
            } else if e.file_name() != "manifest.json" {
                out.push((
                    p.strip_prefix(dir).unwrap().to_string_lossy().into_owned(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn a_killed_sweep_resumes_to_the_uninterrupted_aggregate() {
    let root = tmp("kill");
    let file = write_sweep(&root);
    let (full, cut, shards) = (root.join("full"), root.join("cut"), root.join("shards"));
    let f = file.to_str().unwrap();
    ok(&["sweep", f, "--out", full.to_str().unwrap()]);
    ok(&["aggregate", full.to_str().unwrap(), "--resamples", "300"]);

    // kill -9 in the middle of the run, on one thread
    let mut child = xtask()
        .args(["sweep", f, "--out", cut.to_str().unwrap(), "--threads", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while finished(&cut).len() < 3 {
        assert!(t.elapsed() < Duration::from_secs(120), "no trial finished in 2 minutes");
        assert!(child.try_wait().unwrap().is_none(), "the sweep ended before it could be killed");
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let before = finished(&cut);
    assert!((3..24).contains(&before.len()), "killed after {} of 24 trials", before.len());
    // the interrupted directory aggregates what finished, and counts the rest as missing
    let partial = ok(&["aggregate", cut.to_str().unwrap(), "--resamples", "300"]);
    assert!(partial.contains(&format!("{} trial(s) not finished yet", 24 - before.len())), "{partial}");

    let rerun = ok(&["sweep", f, "--out", cut.to_str().unwrap()]);
    assert!(
        rerun.contains(&format!("ran {}, skipped {} finished", 24 - before.len(), before.len())),
        "{rerun}"
    );
    let after = finished(&cut);
    assert_eq!(after.len(), 24);
    for b in &before {
        assert!(after.contains(b), "finished trial {} was rewritten", b.0);
    }
    ok(&["aggregate", cut.to_str().unwrap(), "--resamples", "300"]);
    assert!(tree(&cut) == tree(&full), "the resumed sweep differs from the uninterrupted one");

    // a crash just before publishing trial 6 (abort, as a kill would): 5 published, the
    // sixth's complete temporary directory is never read; two shards then finish the sweep
    let out = xtask()
        .args(["sweep", f, "--out", shards.to_str().unwrap(), "--threads", "1", "--shard", "0/2"])
        .arg("--abort-before-rename-after=5")
        .output()
        .unwrap();
    assert!(!out.status.success(), "the injected crash did not happen");
    assert_eq!(finished(&shards).len(), 5);
    let tmp_dirs = std::fs::read_dir(shards.join("trials"))
        .unwrap()
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().starts_with(".tmp-"))
        .count();
    assert_eq!(tmp_dirs, 1, "the crash should leave one temporary directory");
    let partial = ok(&["aggregate", shards.to_str().unwrap(), "--resamples", "300"]);
    assert!(partial.contains("19 trial(s) not finished yet"), "{partial}");
    let s0 = ok(&["sweep", f, "--out", shards.to_str().unwrap(), "--shard", "0/2"]);
    assert!(s0.contains("has 12 trial(s): ran 7, skipped 5 finished"), "{s0}");
    let s1 = ok(&["sweep", f, "--out", shards.to_str().unwrap(), "--shard", "1/2", "--threads", "2"]);
    assert!(s1.contains("has 12 trial(s): ran 12, skipped 0 finished"), "{s1}");
    ok(&["aggregate", shards.to_str().unwrap(), "--resamples", "300"]);
    assert!(tree(&shards) == tree(&full), "two shards differ from the unsharded sweep");
    let _ = std::fs::remove_dir_all(root);
}

fn one_line_error(args: &[&str], needle: &str) {
    let out = xtask().args(args).output().unwrap();
    assert!(!out.status.success(), "{args:?} succeeded");
    let stderr = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "{args:?}: {stderr}");
    assert!(lines[0].contains(needle), "{args:?}: {:?} lacks {needle:?}", lines[0]);
}

#[test]
fn bad_sweep_input_is_one_line_before_anything_runs() {
    let root = tmp("bad");
    let file = write_sweep(&root);
    let f = file.to_str().unwrap();
    let out = root.join("out");
    let o = out.to_str().unwrap();
    one_line_error(&["sweep", f, "--out", o, "--shard", "3/2"], "--shard 3/2: the index must lie in 0..2");
    one_line_error(&["sweep", f, "--out", o, "--threads", "0"], "--threads 0");
    let bad = root.join("bad.toml");
    std::fs::write(&bad, SWEEP.replace("\"algorithm.alpha\"", "\"algorithm.alpah\"")).unwrap();
    one_line_error(
        &["sweep", bad.to_str().unwrap(), "--out", o],
        &format!(
            "{}:24:22: sweep.axes.\"algorithm.alpah\"[0]: algorithm.alpah: unknown field",
            bad.display()
        ),
    );
    assert!(!out.exists(), "a refused sweep wrote {}", out.display());
    one_line_error(&["aggregate", o], "not a sweep directory");
    // another sweep's directory
    let other = root.join("other.toml");
    std::fs::write(
        &other,
        SWEEP.replace("seeds = 12", "seeds = 1").replace("max_steps = 20000", "max_steps = 500"),
    )
    .unwrap();
    ok(&["sweep", other.to_str().unwrap(), "--out", o]);
    one_line_error(&["sweep", f, "--out", o, "--shard", "1/5"], "holds the trials of another sweep");
    let _ = std::fs::remove_dir_all(root);
}

/// The Slurm array script of docs/sweeps/ runs as the array's tasks would (the environment
/// Slurm sets): two tasks, then one aggregate, equal to the unsharded sweep.
#[test]
fn the_slurm_array_script_runs_the_shards() {
    let root = tmp("slurm");
    let file = write_sweep(&root);
    let small = SWEEP.replace("seeds = 12", "seeds = 3").replace("max_steps = 20000", "max_steps = 2000");
    std::fs::write(&file, small).unwrap();
    let f = file.to_str().unwrap();
    let (whole, array) = (root.join("whole"), root.join("array"));
    ok(&["sweep", f, "--out", whole.to_str().unwrap()]);
    ok(&["aggregate", whole.to_str().unwrap(), "--resamples", "300"]);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/sweeps/slurm-array.sh");
    for task in ["0", "1"] {
        let out = Command::new("bash")
            .arg(&script)
            .env("SWEEP", f)
            .env("OUT", &array)
            .env("NAC_XTASK", env!("CARGO_BIN_EXE_xtask"))
            .env("SLURM_ARRAY_TASK_ID", task)
            .env("SLURM_ARRAY_TASK_MIN", "0")
            .env("SLURM_ARRAY_TASK_MAX", "1")
            .env("SLURM_CPUS_PER_TASK", "1")
            .output()
            .unwrap();
        assert!(out.status.success(), "task {task}: {}", String::from_utf8_lossy(&out.stderr));
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains(&format!("shard {task}/2 has 3 trial(s): ran 3")), "{text}");
    }
    ok(&["aggregate", array.to_str().unwrap(), "--resamples", "300"]);
    assert!(tree(&array) == tree(&whole), "the array's sweep differs from the unsharded one");
    let _ = std::fs::remove_dir_all(root);
}
