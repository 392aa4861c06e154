// Hostile input for the never-panic property tests, in one place for both suites that use it:
// `include!`d by this crate's tests (src/tests.rs, mutating the configs embedded there) and by
// the unpublished `nac-docs` (tests/shipped_configs.rs, mutating docs/configs/). Not a module:
// plain items, no paths into either crate.

/// Values that break naive parsers and checks (also used by `analyze`'s property test).
pub(crate) const HOSTILE_NUMBERS: &[&str] = &[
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

/// `base` with the characters `cut .. cut + len` (taken modulo its length, clipped at its
/// end) replaced by `insert`.
fn splice_text(base: &str, cut: usize, len: usize, insert: &str) -> String {
    let mut chars: Vec<char> = base.chars().collect();
    let at = cut % (chars.len() + 1);
    let end = (at + len).min(chars.len());
    chars.splice(at..end, insert.chars());
    chars.into_iter().collect()
}

/// `base` with the value of its `which`-th (modulo their number) `key = value` line replaced
/// by `value`; `None` when it has no such line.
fn with_value(base: &str, which: usize, value: &str) -> Option<String> {
    let lines: Vec<&str> = base.lines().collect();
    let assigns: Vec<usize> = (0..lines.len()).filter(|&i| lines[i].contains(" = ")).collect();
    let i = *assigns.get(which % assigns.len().max(1))?;
    let key = lines[i].split(" = ").next().unwrap_or_default();
    let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    out[i] = format!("{key} = {value}");
    Some(out.join("\n"))
}
