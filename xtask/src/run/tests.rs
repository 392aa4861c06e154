//! Tests of `cargo xtask run` (the command line over `nac_experiment`; the library's own
//! tests are in `crates/nac-experiment/src/tests.rs`) and property tests of `analyze`, and
//! the byte-identity of `cargo xtask reproduce --quick` across repeats and thread counts.

use super::*;
use proptest::prelude::*;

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

const HOSTILE_NUMBERS: &[&str] = &[
    "0",
    "-0",
    "-1",
    "1e308",
    "-1e308",
    "1e-320",
    "nan",
    "inf",
    "-inf",
    "9223372036854775807",
    "-9223372036854775808",
    "4294967296",
    "\"x\"",
    "[]",
    "[[]]",
    "{}",
    "true",
    "1.5",
    "0.999999999",
    "[1e308, -1e308]",
    "[[nan]]",
    "[[1.0, 2.0], [3.0]]",
];

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn analyze_never_panics_on_random_or_mutated_json(
        s in "\\PC{0,200}",
        cut in 0usize..400,
        len in 0usize..20,
        insert in "[-0-9.e\\[\\],:{}\"a-zA-Z ]{0,12}",
        value in proptest::sample::select(HOSTILE_NUMBERS),
        which in 0usize..12,
    ) {
        let _ = crate::analyze::analyze_str(&s);
        let base = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/examples/analyze-scalar.json")).unwrap();
        let mut chars: Vec<char> = base.chars().collect();
        let at = cut % (chars.len() + 1);
        let end = (at + len).min(chars.len());
        chars.splice(at..end, insert.chars());
        let _ = crate::analyze::analyze_str(&chars.into_iter().collect::<String>());
        // hostile values in each field
        let lines: Vec<&str> = base.lines().collect();
        let fields: Vec<usize> = (0..lines.len()).filter(|&i| lines[i].contains(':')).collect();
        let i = fields[which % fields.len()];
        let key = lines[i].split(':').next().unwrap();
        let comma = if lines[i].trim_end().ends_with(',') { "," } else { "" };
        let v = match value { "nan" | "inf" | "-inf" => "1e999", v => v };
        let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
        out[i] = format!("{key}: {v}{comma}");
        let _ = crate::analyze::analyze_str(&out.join("\n"));
        // a hostile value in place of one number inside a matrix or vector
        let numbers: Vec<(usize, usize)> = number_spans(&base);
        prop_assert!(numbers.len() >= 10, "found only {} numbers", numbers.len());
        let (a, b) = numbers[which % numbers.len()];
        let _ = crate::analyze::analyze_str(&format!("{}{v}{}", &base[..a], &base[b..]));
    }
}

/// Byte spans of the numeric literals in `text`.
fn number_spans(text: &str) -> Vec<(usize, usize)> {
    let bytes = text.as_bytes();
    let mut spans = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let starts = bytes[i].is_ascii_digit()
            || (bytes[i] == b'-' && bytes.get(i + 1).is_some_and(u8::is_ascii_digit));
        if starts {
            let j = (i + 1..bytes.len())
                .find(|&j| !matches!(bytes[j], b'0'..=b'9' | b'.' | b'e' | b'E' | b'-' | b'+'))
                .unwrap_or(bytes.len());
            spans.push((i, j));
            i = j;
        } else {
            i += 1;
        }
    }
    spans
}

/// All files under `dir` except `manifest.json`, by relative path.
fn tree(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().filter_map(Result::ok) {
            let p = e.path();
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

/// `cargo xtask reproduce --quick` of every experiment (including Fig. 2's parallel NAC
/// runs and learning-rate search, and Endnote 1's parallel Monte Carlo trajectories), twice
/// and with 1 and 2 threads: byte-identical outputs (the manifest, which holds the timings,
/// excepted).
#[test]
fn reproduce_quick_is_byte_identical_across_repeats_and_thread_counts() {
    use crate::reproduce::{Experiment, Options, run_experiments, write_summary};
    let run = |threads: usize, dir: &Path| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let opts = Options { quick: true, out: dir.to_path_buf(), seed: 2003, publish_docs: None };
            let outs = run_experiments(&Experiment::ALL, &opts).unwrap();
            write_summary(&outs, &opts, 0.0).unwrap();
        });
        tree(dir)
    };
    let (a, b, c) = (tmp_dir("rq-a"), tmp_dir("rq-b"), tmp_dir("rq-c"));
    let (one, again, two) = (run(1, &a), run(1, &b), run(2, &c));
    let got = |p: &str| one.iter().any(|f| f.0.replace('\\', "/") == p);
    for p in [
        "summary.json",
        "report.md",
        "fig2/by_update.svg",
        "fig2-noise/by_update.svg",
        "sec4/tabular_learning.svg",
    ] {
        assert!(got(p), "{p} missing: {:?}", one.iter().map(|f| &f.0).collect::<Vec<_>>());
    }
    let names = |v: &[(String, Vec<u8>)]| v.iter().map(|f| f.0.clone()).collect::<Vec<_>>();
    assert_eq!(names(&one), names(&two));
    for ((name, x), ((_, y), (_, z))) in one.iter().zip(again.iter().zip(&two)) {
        assert!(x == y, "{name} differs between two runs");
        assert!(x == z, "{name} differs between 1 and 2 threads");
    }
    for d in [a, b, c] {
        let _ = std::fs::remove_dir_all(d);
    }
}
