//! Where in a TOML file a field is: dotted paths ↔ byte spans ↔ `line:column`.
//!
//! Serde's errors carry a byte span (from `toml`) but not always the field's path; the
//! runner's own validation knows the path (`algorithm.alpha`) but not the span. Both are
//! resolved here against the spanned document tree that `toml::de::DeTable` parses, so
//! every error message can name the field *and* its place in the file.

use std::ops::Range;
use toml::Spanned;
use toml::de::{DeTable, DeValue};

/// 1-based line and column (in characters) of byte offset `pos` in `src`.
pub fn line_col(src: &str, pos: usize) -> (usize, usize) {
    let pos = pos.min(src.len());
    // step back to a char boundary so slicing cannot panic
    let mut p = pos;
    while p > 0 && !src.is_char_boundary(p) {
        p -= 1;
    }
    let before = &src[..p];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// A scalar of the document, for matching serde's "invalid type: …" messages.
#[derive(Debug, Clone, PartialEq)]
enum Leaf {
    Str(String),
    Int(i128),
    Float(f64),
    Bool(bool),
    Other,
}

/// One key (or array element) of the document with its dotted path and spans.
#[derive(Debug, Clone)]
struct Entry {
    path: String,
    key: Option<Range<usize>>,
    span: Range<usize>,
    leaf: Leaf,
}

fn leaf_of(v: &DeValue<'_>) -> Leaf {
    match v {
        DeValue::String(s) => Leaf::Str(s.to_string()),
        DeValue::Integer(i) => i128::from_str_radix(i.as_str(), i.radix()).map_or(Leaf::Other, Leaf::Int),
        DeValue::Float(f) => f.as_str().replace('_', "").parse().map_or(Leaf::Other, Leaf::Float),
        DeValue::Boolean(b) => Leaf::Bool(*b),
        _ => Leaf::Other,
    }
}

fn walk(path: &str, key: Option<Range<usize>>, v: &Spanned<DeValue<'_>>, out: &mut Vec<Entry>) {
    out.push(Entry { path: path.to_string(), key, span: v.span(), leaf: leaf_of(v.get_ref()) });
    match v.get_ref() {
        DeValue::Table(t) => walk_table(path, t, out),
        DeValue::Array(a) => {
            for (i, e) in a.iter().enumerate() {
                walk(&format!("{path}[{i}]"), None, e, out);
            }
        }
        _ => {}
    }
}

fn walk_table(prefix: &str, t: &DeTable<'_>, out: &mut Vec<Entry>) {
    for (k, v) in t.iter() {
        let path =
            if prefix.is_empty() { k.get_ref().to_string() } else { format!("{prefix}.{}", k.get_ref()) };
        walk(&path, Some(k.span()), v, out);
    }
}

/// Every key and array element of `src`, in document order (empty if `src` is not TOML).
fn entries(src: &str) -> Vec<Entry> {
    let Ok(root) = DeTable::parse(src) else { return Vec::new() };
    let mut out = Vec::new();
    walk_table("", root.get_ref(), &mut out);
    out.sort_by_key(|e| e.key.as_ref().map_or(e.span.start, |k| k.start));
    out
}

/// The span of `path`'s value, or of its deepest existing ancestor (`None` when not even the
/// first key exists or `src` is not TOML).
pub fn span_of(src: &str, path: &str) -> Option<Range<usize>> {
    let all = entries(src);
    let mut p = path;
    loop {
        if let Some(e) = all.iter().find(|e| e.path == p) {
            return Some(e.span.clone());
        }
        let cut = p.rfind(['.', '['])?;
        p = &p[..cut];
    }
}

/// The dotted path of the deepest key or array element whose key or value contains `pos`.
pub fn path_at(src: &str, pos: usize) -> Option<String> {
    entries(src)
        .into_iter()
        .filter(|e| e.span.contains(&pos) || e.key.as_ref().is_some_and(|k| k.contains(&pos)))
        .max_by_key(|e| e.path.len())
        .map(|e| e.path)
}

/// Serde's errors inside tagged tables carry only the table's span. Narrows such an error
/// to the field it is about, from its message: the key of an unknown field, or the first
/// value (in document order) that a "invalid type/value: …" or "unknown variant" message
/// quotes. Returns the field's path and span.
pub fn refine(src: &str, table: &str, message: &str) -> Option<(String, Range<usize>)> {
    let quoted = |start: &str, open: char, close: char| -> Option<String> {
        let rest = &message[message.find(start)? + start.len()..];
        let rest = rest.strip_prefix(open)?;
        Some(rest[..rest.find(close)?].to_string())
    };
    let under = |e: &Entry| {
        table.is_empty()
            || e.path.starts_with(&format!("{table}."))
            || e.path.starts_with(&format!("{table}["))
    };
    let all = entries(src);
    if let Some(field) = quoted("unknown field ", '`', '`') {
        let want = if table.is_empty() { field } else { format!("{table}.{field}") };
        return all.into_iter().find(|e| e.path == want).map(|e| (e.path, e.key.unwrap_or(e.span)));
    }
    let target =
        if let Some(s) = quoted(": string ", '"', '"').or_else(|| quoted("unknown variant ", '`', '`')) {
            Leaf::Str(s)
        } else if let Some(i) = quoted(": integer ", '`', '`') {
            Leaf::Int(i.parse().ok()?)
        } else if let Some(f) = quoted(": floating point ", '`', '`') {
            Leaf::Float(f.parse().ok()?)
        } else if let Some(b) = quoted(": boolean ", '`', '`') {
            Leaf::Bool(b == "true")
        } else {
            return None;
        };
    let same = |l: &Leaf| match (l, &target) {
        (Leaf::Float(a), Leaf::Float(b)) => a == b || (a.is_nan() && b.is_nan()),
        (Leaf::Int(a), Leaf::Float(b)) => *a as f64 == *b,
        (a, b) => a == b,
    };
    all.into_iter().find(|e| under(e) && same(&e.leaf)).map(|e| (e.path, e.span))
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOC: &str =
        "seed = 1\n[environment]\nkind = \"lqr\"\na = [[1.0, 2.0], [3.0, 4.0]]\n[algorithm]\nalpha = -1\n";

    #[test]
    fn line_and_column_are_one_based() {
        assert_eq!(line_col(DOC, 0), (1, 1));
        let p = DOC.find("alpha").unwrap();
        assert_eq!(line_col(DOC, p), (6, 1));
        assert_eq!(line_col("é = 1\nx", 100), (2, 2));
        // inside a multi-byte character: no panic
        assert_eq!(line_col("é", 1), (1, 1));
    }

    #[test]
    fn paths_resolve_to_spans_and_back() {
        let s = span_of(DOC, "algorithm.alpha").unwrap();
        assert_eq!(&DOC[s.clone()], "-1");
        assert_eq!(path_at(DOC, s.start).as_deref(), Some("algorithm.alpha"));
        let s = span_of(DOC, "environment.a[1][0]").unwrap();
        assert_eq!(&DOC[s.clone()], "3.0");
        assert_eq!(path_at(DOC, s.start).as_deref(), Some("environment.a[1][0]"));
        // a missing leaf falls back to its table
        assert_eq!(span_of(DOC, "algorithm.beta"), span_of(DOC, "algorithm"));
        assert!(span_of(DOC, "budget.max_steps").is_none());
        assert!(span_of("not [ toml", "a").is_none());
    }

    #[test]
    fn table_errors_are_narrowed_to_the_field() {
        let src = "[algorithm]\nkind = \"nac\"\nbeta = 2\nalpha = \"fast\"\nsolver = { kind = \"exact\", ridge = 1.5 }\nflag = true\n";
        let at = |m: &str| refine(src, "algorithm", m).map(|(p, s)| (p, line_col(src, s.start).0));
        assert_eq!(at("unknown field `beta`, expected one of"), Some(("algorithm.beta".into(), 3)));
        assert_eq!(at("invalid type: string \"fast\", expected f64"), Some(("algorithm.alpha".into(), 4)));
        assert_eq!(at("invalid type: integer `2`, expected a string"), Some(("algorithm.beta".into(), 3)));
        assert_eq!(
            at("invalid type: floating point `1.5`, expected usize"),
            Some(("algorithm.solver.ridge".into(), 5))
        );
        assert_eq!(at("invalid type: boolean `true`, expected f64"), Some(("algorithm.flag".into(), 6)));
        assert_eq!(at("unknown variant `exact`, expected one of"), Some(("algorithm.solver.kind".into(), 5)));
        assert_eq!(at("missing field `alpha`"), None);
        assert_eq!(refine(src, "budget", "invalid type: integer `2`"), None);
    }
}
