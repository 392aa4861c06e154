//! The sweep shipped in `docs/sweeps/fig2-alpha.toml`: it is valid, a reduced copy runs and
//! aggregates, and its full run gives exactly the aggregate published in
//! `docs/sweeps/fig2-alpha/` and quoted in `docs/sweeps.md`.
//!
//! These tests read the repository's `docs/`, so they live in this unpublished crate, not in
//! `nac-experiment` (a packaged crate cannot read files outside itself).

use nac_experiment::aggregate::{AggregateOptions, aggregate};
use nac_experiment::sweep::{RunOptions, Shard, Sweep};
use std::path::{Path, PathBuf};

const FAST: AggregateOptions = AggregateOptions { resamples: 200 };

fn docs_sweeps() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/sweeps")
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("nac-docs-sweep-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The shipped sweep parses into its 12 grid points × 10 seeds, and a reduced copy of it
/// (fewer steps and seeds, for the test's time) runs and aggregates; its full run is the
/// figure in docs/sweeps.md.
#[test]
fn the_shipped_sweep_is_valid_and_a_reduced_copy_runs() {
    let src = std::fs::read_to_string(docs_sweeps().join("fig2-alpha.toml")).unwrap();
    let s = Sweep::from_toml(&src, "fig2-alpha.toml").unwrap();
    assert_eq!((s.points().len(), s.seeds(), s.trials().len()), (12, 10, 120));
    assert_eq!(
        s.axes().iter().map(|a| a.path.as_str()).collect::<Vec<_>>(),
        ["algorithm.alpha", "algorithm.convergence.min_samples"]
    );
    let small = src.replace("max_steps = 36000", "max_steps = 3000").replace("seeds = 10", "seeds = 2");
    let s = Sweep::from_toml(&small, "fig2-alpha.toml").unwrap();
    let d = tmp_dir("shipped");
    let r = s.run(&d, Shard::ALL, &RunOptions::default()).unwrap();
    assert_eq!((r.ran, r.errors), (24, 0));
    let a = aggregate(&d, &d.join("aggregate"), &FAST).unwrap();
    assert_eq!(a.points.len(), 12);
    assert_eq!(a.files, ["aggregate.csv", "curves-0.svg", "curves-1.svg", "curves-2.svg", "ranking.md"]);
    for p in &a.points {
        // J ≤ J*: the ratio of two negative returns is at least 1
        assert!(p.ratio[0].value >= 1.0 && p.ratio[0].lo <= p.ratio[0].value, "{p:?}");
    }
    let svg = std::fs::read_to_string(d.join("aggregate/curves-1.svg")).unwrap();
    assert!(svg.contains("<polygon") || svg.contains("<path"), "no band drawn");
    let _ = std::fs::remove_dir_all(d);
}

/// The shipped sweep's full run (120 trials, seconds in a release build) gives exactly the
/// table and figures published in docs/sweeps/fig2-alpha/ (and quoted in docs/sweeps.md).
#[test]
fn the_published_aggregate_of_the_shipped_sweep_is_reproduced() {
    let docs = docs_sweeps();
    let src = std::fs::read_to_string(docs.join("fig2-alpha.toml")).unwrap();
    let s = Sweep::from_toml(&src, "docs/sweeps/fig2-alpha.toml").unwrap();
    let d = tmp_dir("published");
    let r = s.run(&d, Shard::ALL, &RunOptions::default()).unwrap();
    assert_eq!((r.ran, r.errors), (120, 0));
    let a = aggregate(&d, &d.join("aggregate"), &AggregateOptions::default()).unwrap();
    for f in &a.files {
        let got = std::fs::read(d.join("aggregate").join(f)).unwrap();
        let published = std::fs::read(docs.join("fig2-alpha").join(f)).unwrap();
        assert!(got == published, "docs/sweeps/fig2-alpha/{f} is not what the sweep gives");
    }
    // the guide quotes the table's rows
    let guide = std::fs::read_to_string(docs.join("../sweeps.md")).unwrap();
    for row in a.markdown.lines().filter(|l| l.starts_with("| 1 |") || l.starts_with("| 12 |")) {
        assert!(guide.contains(row), "docs/sweeps.md lacks the row {row}");
    }
    let _ = std::fs::remove_dir_all(d);
}
