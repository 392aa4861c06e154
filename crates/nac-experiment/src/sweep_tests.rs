//! Tests of sweeps and their aggregate: byte-identical outputs whatever the thread count and
//! the sharding, resumption that recomputes nothing finished, faults (a killed writer, a
//! half-written directory, an errored trial), bad input refused by name before anything runs.
//!
//! Nothing here reads a file outside the crate (the tests must pass from the packaged
//! `.crate`): the tests of the sweep shipped in the repository's `docs/sweeps/` and of its
//! published aggregate are in the unpublished crate `nac-docs`,
//! `crates/nac-docs/tests/shipped_sweep.rs`.

use crate::aggregate::{AggregateOptions, aggregate};
use crate::sweep::{RunOptions, Shard, Sweep, SweepError};
use std::path::{Path, PathBuf};

/// NAC on the 1-D LQR: 2 step sizes × 3 seeds, from random σ (so the seeds differ).
const TINY: &str = r#"
name = "tiny"
seed = 5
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
sigma_range = [0.3, 0.8]
[basis]
kind = "quadratic"
[algorithm]
kind = "nac"
alpha = 0.1
solver = { kind = "recursive", delta = 1e-6 }
convergence = { kind = "one_step", epsilon = 0.0175, min_samples = 50 }
[budget]
max_steps = 1500
[sweep]
seeds = 3
[sweep.axes]
"algorithm.alpha" = [0.05, 0.2]
"#;

const FAST: AggregateOptions = AggregateOptions { resamples: 200 };

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("nac-sweep-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Every file under `dir` except `manifest.json` (timings) and temporary directories.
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
            } else if p.file_name().is_some_and(|n| n != "manifest.json") {
                let rel = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
                out.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(f)
}

fn sweep(src: &str) -> Sweep {
    Sweep::from_toml(src, "tiny.toml").unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn trials_are_enumerated_point_major_with_seed_offsets() {
    let s = sweep(TINY);
    assert_eq!((s.points().len(), s.seeds(), s.trials().len()), (2, 3, 6));
    let t: Vec<(usize, usize, u64)> = s.trials().iter().map(|t| (t.point, t.seed_index, t.seed)).collect();
    assert_eq!(t, vec![(0, 0, 5), (0, 1, 6), (0, 2, 7), (1, 0, 5), (1, 1, 6), (1, 2, 7)]);
    let keys: std::collections::BTreeSet<&str> = s.trials().iter().map(|t| t.key.as_str()).collect();
    assert_eq!(keys.len(), 6, "keys collide");
    assert_eq!(s.point_values(1)[0].1.as_float(), Some(0.2));
    // the key is a content hash: the same trial in another sweep file has the same key, a
    // changed field gives another
    let again = sweep(&TINY.replace("\"algorithm.alpha\" = [0.05, 0.2]", "\"algorithm.alpha\" = [0.2]"));
    assert_eq!(again.trials()[0].key, s.trials()[3].key);
    let other = sweep(&TINY.replace("max_steps = 1500", "max_steps = 1501"));
    assert_ne!(other.trials()[0].key, s.trials()[0].key);
    assert_ne!(other.id(), s.id());
}

/// Shards `k mod N = I` partition the trials.
#[test]
fn shards_parse_and_partition() {
    let s: Shard = "1/3".parse().unwrap();
    assert_eq!((s.index, s.count), (1, 3));
    let covered: Vec<usize> =
        (0..3).map(|i| (0..10).filter(|&k| Shard { index: i, count: 3 }.contains(k)).count()).collect();
    assert_eq!(covered, vec![4, 3, 3]);
    for (spec, words) in [
        ("3/2", "0 ≤ I < N"),
        ("2/2", "0 ≤ I < N"),
        ("1/0", "at least 1"),
        ("2", "expected I/N"),
        ("a/2", "the index \"a\""),
        ("1/-4", "the count \"-4\""),
        ("", "expected I/N"),
    ] {
        let e = spec.parse::<Shard>().unwrap_err();
        assert!(matches!(e, SweepError::Shard { .. }));
        let m = e.to_string();
        assert!(m.starts_with(&format!("--shard {spec}: ")) && m.contains(words) && !m.contains('\n'), "{m}");
    }
}

/// One thread, two threads, two shards (run with different thread counts into one
/// directory): every file byte-identical, the aggregate too. Each trial directory's
/// `config.toml` reproduces its trial alone with `cargo xtask run`.
#[test]
fn outputs_are_byte_identical_whatever_the_threads_and_the_sharding() {
    let s = sweep(TINY);
    let (a, b, c) = (tmp_dir("one"), tmp_dir("two"), tmp_dir("shards"));
    in_pool(1, || s.run(&a, Shard::ALL, &RunOptions::default())).unwrap();
    in_pool(2, || s.run(&b, Shard::ALL, &RunOptions::default())).unwrap();
    let r0 = in_pool(2, || s.run(&c, Shard { index: 0, count: 2 }, &RunOptions::default())).unwrap();
    let r1 = in_pool(1, || s.run(&c, Shard { index: 1, count: 2 }, &RunOptions::default())).unwrap();
    assert_eq!((r0.in_shard, r0.ran, r1.in_shard, r1.ran), (3, 3, 3, 3));
    for d in [&a, &b, &c] {
        aggregate(d, &d.join("aggregate"), &FAST).unwrap();
    }
    let (ta, tb, tc) = (tree(&a), tree(&b), tree(&c));
    // 6 trials × 6 files, sweep.json, sweep.toml, aggregate: csv, md, svg
    assert_eq!(ta.len(), 6 * 5 + 2 + 3, "{:?}", ta.iter().map(|f| &f.0).collect::<Vec<_>>());
    assert!(ta == tb, "1 and 2 threads differ");
    assert!(ta == tc, "sharded and unsharded differ");
    // the seeds really differ
    let curves: std::collections::BTreeSet<&Vec<u8>> =
        ta.iter().filter(|f| f.0.ends_with("curve.csv")).map(|f| &f.1).collect();
    assert_eq!(curves.len(), 6);
    // a trial's config.toml alone gives the same curve
    let k = 4;
    let dir = s.trial_dir(&a, k).unwrap();
    let src = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    let alone = tmp_dir("alone");
    crate::run_source(&src, "t", "t", &alone, crate::Overrides::default()).unwrap();
    assert_eq!(
        std::fs::read(alone.join("curve.csv")).unwrap(),
        std::fs::read(dir.join("curve.csv")).unwrap()
    );
    for d in [a, b, c, alone] {
        let _ = std::fs::remove_dir_all(d);
    }
}

fn modified(dir: &Path) -> Vec<(String, std::time::SystemTime)> {
    let mut v: Vec<(String, std::time::SystemTime)> = std::fs::read_dir(dir.join("trials"))
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| (e.file_name().to_string_lossy().into_owned(), e.metadata().unwrap().modified().unwrap()))
        .collect();
    v.sort();
    v
}

/// A crash just before a trial is published leaves a complete temporary directory that is
/// never read as a result; a rerun recomputes only the unfinished trials, touches none of
/// the finished ones, and gives the aggregate of an uninterrupted sweep.
#[test]
fn an_interrupted_sweep_resumes_to_the_same_aggregate() {
    let s = sweep(TINY);
    let (full, cut) = (tmp_dir("full"), tmp_dir("cut"));
    s.run(&full, Shard::ALL, &RunOptions::default()).unwrap();
    let want = aggregate(&full, &full.join("aggregate"), &FAST).unwrap();
    // the state a kill leaves: 2 trials published, a third written but not renamed
    in_pool(1, || s.run(&cut, Shard { index: 0, count: 3 }, &RunOptions::default())).unwrap();
    let k = 2;
    let done = s.trial_dir(&cut, k).unwrap();
    s.write_trial(&cut, k, &s.run_trial(k, None).unwrap(), 0.0, None).unwrap();
    let tmp = cut.join("trials").join(format!(".tmp-{}-99999", s.trials()[k].key));
    std::fs::rename(&done, &tmp).unwrap();
    let before = modified(&cut);
    // the aggregate of the interrupted sweep sees 2 trials, counts 4 missing, ignores the tmp
    let partial = aggregate(&cut, &cut.join("aggregate"), &FAST).unwrap();
    let (fin, miss): (usize, usize) =
        partial.points.iter().fold((0, 0), |a, p| (a.0 + p.finished, a.1 + p.missing));
    assert_eq!((fin, miss), (2, 4));
    let r = s.run(&cut, Shard::ALL, &RunOptions::default()).unwrap();
    assert_eq!((r.skipped, r.ran), (2, 4));
    assert!(!tmp.exists(), "the stale temporary directory is left");
    let after = modified(&cut);
    for (name, t) in before.iter().filter(|(n, _)| !n.starts_with('.')) {
        assert!(after.contains(&(name.clone(), *t)), "finished trial {name} was rewritten");
    }
    let got = aggregate(&cut, &cut.join("aggregate"), &FAST).unwrap();
    assert_eq!(got.markdown, want.markdown);
    assert!(tree(&cut) == tree(&full));
    // a second rerun does nothing
    let r = s.run(&cut, Shard::ALL, &RunOptions::default()).unwrap();
    assert_eq!((r.skipped, r.ran), (6, 0));
    for d in [full, cut] {
        let _ = std::fs::remove_dir_all(d);
    }
}

/// The check that a trial directory is finished can fail: a directory published before its
/// files were complete (what a non-atomic writer would leave) is refused by name, not read.
#[test]
fn a_half_written_trial_directory_is_refused() {
    let s = sweep(TINY);
    let d = tmp_dir("half");
    s.run(&d, Shard::ALL, &RunOptions::default()).unwrap();
    let victim = s.trial_dir(&d, 1).unwrap();
    let summary = victim.join("summary.json");
    let text = std::fs::read_to_string(&summary).unwrap();
    std::fs::write(&summary, &text[..text.len() / 2]).unwrap();
    let e = aggregate(&d, &d.join("aggregate"), &FAST).unwrap_err().to_string();
    assert!(e.contains("summary.json") && e.contains("not a finished trial"), "{e}");
    std::fs::remove_file(victim.join("trial.json")).unwrap();
    let e = aggregate(&d, &d.join("aggregate"), &FAST).unwrap_err().to_string();
    assert!(e.contains("trial.json") && e.contains("not a finished trial"), "{e}");
    let _ = std::fs::remove_dir_all(d);
}

/// An errored trial is recorded with its reason and counted apart: marking one finished
/// trial as errored removes exactly it from the statistics.
#[test]
fn errored_trials_are_counted_not_averaged() {
    let src = TINY.replace("\"algorithm.alpha\" = [0.05, 0.2]", "\"algorithm.alpha\" = [0.05, 1e300]");
    let s = sweep(&src);
    let d = tmp_dir("errors");
    let r = s.run(&d, Shard::ALL, &RunOptions::default()).unwrap();
    assert_eq!((r.ran, r.errors), (6, 3));
    let rec: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(s.trial_dir(&d, 3).unwrap().join("trial.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(rec["termination"], "error");
    assert!(rec["detail"].as_str().unwrap().contains("non-finite"), "{rec}");
    let a = aggregate(&d, &d.join("aggregate"), &FAST).unwrap();
    assert_eq!((a.points[1].errors, a.points[1].finished), (3, 0));
    assert!(a.points[1].ratio[0].value.is_nan());
    assert_eq!((a.points[0].errors, a.points[0].finished), (0, 3));
    let ratio_of = |k: usize| -> f64 {
        let v: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(s.trial_dir(&d, k).unwrap().join("summary.json")).unwrap(),
        )
        .unwrap();
        v["results"][0]["final_j_over_j_star"].as_f64().unwrap()
    };
    // mark trial 0 as errored: point 0's mean is then the mean of trials 1 and 2
    let p = s.trial_dir(&d, 0).unwrap().join("trial.json");
    let text = std::fs::read_to_string(&p)
        .unwrap()
        .replace("\"termination\": \"step_budget\"", "\"termination\": \"error\"");
    assert!(text.contains("\"error\""));
    std::fs::write(&p, text).unwrap();
    let b = aggregate(&d, &d.join("aggregate"), &FAST).unwrap();
    assert_eq!((b.points[0].errors, b.points[0].finished), (1, 2));
    assert_eq!(b.points[0].ratio[1].value, (ratio_of(1) + ratio_of(2)) / 2.0);
    assert!(b.markdown.contains("| 1 | 0 |") || b.markdown.contains(" 1 | 0 |\n"), "{}", b.markdown);
    let _ = std::fs::remove_dir_all(d);
}

/// A directory holding another sweep's trials is refused before anything runs.
#[test]
fn another_sweeps_directory_is_refused() {
    let d = tmp_dir("other");
    sweep(TINY).run(&d, Shard { index: 0, count: 6 }, &RunOptions::default()).unwrap();
    let other = sweep(&TINY.replace("seeds = 3", "seeds = 2"));
    let e = other.run(&d, Shard::ALL, &RunOptions::default()).unwrap_err();
    assert!(matches!(e, SweepError::OtherSweep { .. }), "{e}");
    let m = e.to_string();
    assert!(
        m.contains("holds the trials of another sweep") && m.contains("tiny") && !m.contains('\n'),
        "{m}"
    );
    assert_eq!(std::fs::read_dir(d.join("trials")).unwrap().count(), 1, "something ran");
    // trial directories without a sweep.json are foreign too
    std::fs::remove_file(d.join("sweep.json")).unwrap();
    let e = sweep(TINY).run(&d, Shard::ALL, &RunOptions::default()).unwrap_err().to_string();
    assert!(e.contains("without a sweep.json"), "{e}");
    let _ = std::fs::remove_dir_all(d);
}

fn refusal(src: &str) -> String {
    match Sweep::from_toml(src, "s.toml") {
        Ok(_) => panic!("accepted: {src}"),
        Err(e) => e.to_string(),
    }
}

/// Bad sweep files: one line naming the field and its line and column, before anything
/// runs (nothing is written: `from_toml` touches no file).
#[test]
fn bad_sweep_files_are_refused_by_name() {
    let axes = "\"algorithm.alpha\" = [0.05, 0.2]";
    let line_of = |src: &str, needle: &str| src.lines().position(|l| l.contains(needle)).unwrap() + 1;
    // (replacement of the axes line, expected path, words, the line holding the field)
    let cases: &[(&str, &str, &str, &str)] = &[
        (
            "\"algorithm.alphx\" = [0.1]",
            "sweep.axes.\"algorithm.alphx\"[0]",
            "algorithm.alphx: unknown field",
            "alphx",
        ),
        (
            "\"algorithm.alpha\" = [0.1, \"fast\"]",
            "sweep.axes.\"algorithm.alpha\"[1]",
            "algorithm.alpha: invalid type",
            "fast",
        ),
        (
            "\"algorithm.alpha\" = [0.1, -2.0]",
            "sweep.axes.\"algorithm.alpha\"[1]",
            "algorithm.alpha: invalid hyperparameter",
            "-2.0",
        ),
        (
            "\"budget.max_steps\" = [10, 2.5]",
            "sweep.axes.\"budget.max_steps\"[1]",
            "budget.max_steps: invalid type",
            "2.5",
        ),
        (
            "\"algorithm.alpha\" = 0.1",
            "sweep.axes.\"algorithm.alpha\"",
            "must be an array",
            "\"algorithm.alpha\"",
        ),
        (
            "\"algorithm.alpha\" = []",
            "sweep.axes.\"algorithm.alpha\"",
            "at least one value",
            "\"algorithm.alpha\"",
        ),
        (
            "\"algorithm.alpha\" = [0.1, 0.1]",
            "sweep.axes.\"algorithm.alpha\"[1]",
            "repeats value 0",
            "\"algorithm.alpha\"",
        ),
        (
            "\"algorithm.alpha.x\" = [1]",
            "sweep.axes.\"algorithm.alpha.x\"[0]",
            "algorithm.alpha is not a table",
            "alpha.x",
        ),
        ("\"trials\" = [1, 2]", "sweep.axes.\"trials\"", "sweep.seeds", "\"trials\""),
        ("\"algorithm..alpha\" = [1]", "sweep.axes.\"algorithm..alpha\"", "dotted config field", "..alpha"),
    ];
    for &(to, path, words, needle) in cases {
        let src = TINY.replace(axes, to);
        let e = refusal(&src);
        let line = line_of(&src, needle);
        assert!(!e.contains('\n'), "{e}");
        assert!(e.starts_with(&format!("s.toml:{line}:")), "{to}: expected line {line}: {e}");
        assert!(e.contains(&format!(": {path}: ")), "{to}: expected {path}: {e}");
        assert!(e.contains(words), "{to}: expected {words:?}: {e}");
    }
    // the sweep table itself, and the config outside the axes
    for (from, to, path, words) in [
        ("seeds = 3", "seeds = 0", "sweep.seeds", "[1, 10000]"),
        ("seeds = 3", "seeds = \"many\"", "sweep.seeds", "integer"),
        ("seeds = 3", "seeds = 3\nrepeats = 2", "sweep.repeats", "unknown field"),
        ("seeds = 3\n", "", "sweep", "missing field `seeds`"),
        ("seed = 5", "seed = 5\ntrials = 4", "trials", "sweep.seeds"),
        ("gamma = 0.9", "gamma = 1.5", "environment.gamma", "[0, 1)"),
    ] {
        let src = TINY.replacen(from, to, 1);
        let e = refusal(&src);
        assert!(!e.contains('\n'), "{e}");
        assert!(e.contains(&format!(": {path}: ")) && e.contains(words), "{to}: {e}");
        assert!(e.starts_with("s.toml:"), "{e}");
    }
    let e = refusal(&TINY.replace("[sweep]\nseeds = 3\n[sweep.axes]\n", "").replace(axes, ""));
    assert!(e.contains("missing table `[sweep]`"), "{e}");
    let e = refusal("seed = \n[sweep");
    assert!(e.starts_with("s.toml:2:7: unclosed table") && !e.contains('\n'), "{e}");
    // a field of the base config that another axis value makes unknown: at the field, naming
    // the grid point
    let src = TINY.replace(axes, "\"environment.kind\" = [\"lqr\", \"chain\"]");
    let e = refusal(&src);
    assert!(e.starts_with("s.toml:6:5: environment.a: unknown field"), "{e}");
    assert!(e.ends_with("(at grid point environment.kind = \"chain\")"), "{e}");
    // a base-config error names the grid point where it appears
    let e = refusal(&TINY.replace("gamma = 0.9", "gamma = 1.5"));
    assert!(e.contains("(at grid point algorithm.alpha = 0.05)"), "{e}");
}
