//! The quick reproduction (`cargo xtask reproduce --quick`) through the library: every paper
//! claim passes, every output is there, the outputs are the same bytes across repeats and
//! thread counts, and they are the bytes the reproduction wrote before it became a library
//! (`quick-run.sha256`, the `sha256sum` of every file of the quick run but `manifest.json`,
//! recorded from `cargo xtask reproduce --quick` on the code before the move).

use nac_experiment::output::Files;
use nac_reproduce::{Experiment, Silent, report, run_study};
use serde_json::Value;
use sha2::{Digest, Sha256};
use std::path::Path;
use std::sync::OnceLock;

/// Every file of the quick run (the manifest, which holds timings, aside), on `threads`
/// worker threads.
fn quick_run(threads: usize) -> Files {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let outs: Vec<_> =
            Experiment::ALL.iter().map(|&e| run_study(e, true, 2003, &Silent).unwrap()).collect();
        let mut files = Files::new();
        for o in &outs {
            files.extend(o.files.clone());
        }
        files.json("summary.json", &report::summary(&outs)).unwrap();
        files.add("report.md", report::report_md(&outs, true, 2003));
        files
    })
}

/// The quick run on one thread, shared by the tests.
fn one_thread() -> &'static Files {
    static RUN: OnceLock<Files> = OnceLock::new();
    RUN.get_or_init(|| quick_run(1))
}

#[test]
fn quick_reproduction_passes_every_paper_claim() {
    let files = one_thread();
    let summary: Value = serde_json::from_slice(files.get("summary.json").unwrap()).unwrap();
    let claims = summary["claims"].as_array().unwrap();
    for c in claims {
        assert!(c["kind"] != "paper" || c["pass"] == true, "a paper claim failed in the quick run: {c}");
    }
    let ids: Vec<&str> = claims.iter().map(|c| c["id"].as_str().unwrap()).collect();
    for id in [
        "cartpole.optimal_gain",
        "fig1.vanilla",
        "fig1.natural",
        "fig2.nac_vs_vanilla",
        "fig2noise.nac_vs_vanilla",
        "sec4.bradtke_step",
        "sec4.bradtke_learning",
        "sec4.natural_gradient",
        "sec4.actor_critic",
        "endnote1.fisher",
    ] {
        assert!(ids.contains(&id), "summary.json lacks {id}");
    }
    for f in ["report.md", "fig1/toolbox_natural.svg", "fig2/by_update.svg", "sec4/tabular_learning.svg"] {
        assert!(files.get(f).is_some(), "{f} missing");
    }
    // every figure linked from report.md exists at the linked path
    let report = std::str::from_utf8(files.get("report.md").unwrap()).unwrap();
    let links: Vec<&str> = report
        .split("](")
        .skip(1)
        .filter_map(|r| r.split(')').next())
        .filter(|l| l.ends_with(".svg"))
        .collect();
    assert!(links.len() >= 5, "report.md links only {} figures", links.len());
    for l in links {
        assert!(files.get(l).is_some(), "report.md links {l}, which does not exist");
    }
    // docs/results.md names every current claim with its current pass rule (regenerate it
    // with `cargo xtask reproduce --publish-docs` when a claim changes)
    let results =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/results.md")).unwrap();
    for c in claims {
        let (id, target) = (c["id"].as_str().unwrap(), c["target"].as_str().unwrap());
        let row = results
            .lines()
            .find(|l| l.starts_with(&format!("| `{id}` |")))
            .unwrap_or_else(|| panic!("docs/results.md has no row for the claim {id}"));
        assert!(
            row.contains(&target.replace('|', "\\|")),
            "docs/results.md states another target for {id} than the code: {target}"
        );
    }
}

/// Every experiment of the quick run (including Fig. 2's parallel NAC runs and learning-rate
/// search, and Endnote 1's parallel Monte Carlo trajectories), twice on one thread and once
/// on two: the same bytes.
#[test]
fn quick_reproduction_is_byte_identical_across_repeats_and_thread_counts() {
    let (one, again, two) = (one_thread(), quick_run(1), quick_run(2));
    for p in [
        "summary.json",
        "report.md",
        "fig2/by_update.svg",
        "fig2-noise/by_update.svg",
        "sec4/tabular_learning.svg",
    ] {
        assert!(one.get(p).is_some(), "{p} missing: {:?}", one.paths().collect::<Vec<_>>());
    }
    assert_eq!(one.paths().collect::<Vec<_>>(), two.paths().collect::<Vec<_>>());
    for (name, x) in one.iter() {
        assert!(Some(x) == again.get(name), "{name} differs between two runs");
        assert!(Some(x) == two.get(name), "{name} differs between 1 and 2 threads");
    }
}

/// The quick run writes the bytes recorded in `quick-run.sha256` (from the command before
/// the reproduction became a library). When a change of the outputs is intended, record
/// them again:
/// `cargo xtask reproduce --quick && cd target/reproduce-quick && find . -type f ! -name
/// manifest.json -printf '%P\n' | LC_ALL=C sort | xargs sha256sum >
/// ../../crates/nac-reproduce/tests/quick-run.sha256`.
#[test]
fn quick_reproduction_writes_the_recorded_bytes() {
    let recorded = include_str!("quick-run.sha256");
    let mut expected: Vec<(&str, &str)> = recorded
        .lines()
        .map(|l| {
            let (hash, path) = l.split_once("  ").expect("sha256sum format: HASH, two spaces, PATH");
            (path, hash)
        })
        .collect();
    expected.sort();
    let files = one_thread();
    let mut got: Vec<(&str, String)> = files
        .iter()
        .map(|(p, c)| (p, Sha256::digest(c).iter().map(|b| format!("{b:02x}")).collect::<String>()))
        .collect();
    got.sort();
    let paths = |v: &[(&str, String)]| v.iter().map(|f| f.0.to_string()).collect::<Vec<_>>();
    assert_eq!(
        paths(&got),
        expected.iter().map(|f| f.0.to_string()).collect::<Vec<_>>(),
        "the quick run's files are not the recorded ones"
    );
    let differ: Vec<&str> = got.iter().zip(&expected).filter(|(g, e)| g.1 != e.1).map(|(g, _)| g.0).collect();
    assert!(differ.is_empty(), "these files of the quick run differ from the recorded bytes: {differ:?}");
}
