//! Output helpers shared by `cargo xtask run`, `sweep`, `aggregate`, `reproduce` and
//! `motor`: atomic file writes, CSV tables, number formatting, JSON files, and [`Files`], the
//! one way a run's tables and figures are gathered and written (a figure and its CSV through
//! [`Files::figure`]; the drawing itself is [`crate::figure::Figure`]).

use crate::figure::Figure;
use serde::Serialize;
use std::path::Path;

/// Writes `contents` to `path` atomically: a temporary file in the same folder, then a
/// rename, so an interrupted run never leaves a half-written file.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), String> {
    let dir = path.parent().ok_or_else(|| format!("{}: no parent folder", path.display()))?;
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("out");
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let written = (|| {
        use std::io::Write;
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(contents)?;
        // the data reach the disk before the rename makes them visible under `path`
        f.sync_all()
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(format!("{}: {e}", tmp.display()));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        format!("{}: {e}", path.display())
    })
}

/// A CSV table built in memory (numbers printed with Rust's shortest round-trip format, so
/// equal values give equal bytes).
#[derive(Debug, Clone)]
pub struct Csv {
    text: String,
    columns: usize,
}

impl Csv {
    /// A table with the given header.
    pub fn new(header: &[&str]) -> Self {
        Self { text: format!("{}\n", header.join(",")), columns: header.len() }
    }

    /// Appends a row of cells (already formatted).
    pub fn row(&mut self, cells: &[String]) {
        debug_assert_eq!(cells.len(), self.columns);
        self.text.push_str(&cells.join(","));
        self.text.push('\n');
    }

    /// Data rows so far (the header not counted).
    pub fn len(&self) -> usize {
        self.text.lines().count() - 1
    }

    /// Whether the table has no data row.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Writes the table atomically.
    pub fn write(&self, path: &Path) -> Result<(), String> {
        write_atomic(path, self.text.as_bytes())
    }
}

/// Formats a number for CSV: `nan`, `inf`, `-inf` spelled out, others shortest round-trip.
pub fn fmt_num(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{v}")
    }
}

/// Writes `value` as pretty-printed JSON (with a final newline) atomically.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<(), String> {
    let mut s = serde_json::to_string_pretty(value).map_err(|e| e.to_string())?;
    s.push('\n');
    write_atomic(path, s.as_bytes())
}

/// The files of a run or a study, gathered in memory by path (relative to an output folder,
/// `/`-separated) and written together by [`Files::write_into`].
///
/// A study computes its files without touching the disk (so it can be called and tested as a
/// function); the command that ran it decides where they go. Paths keep the order in which
/// they were added; adding a path again replaces its contents in place.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Files {
    entries: Vec<(String, Vec<u8>)>,
}

impl Files {
    /// No file yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds (or replaces) the file `path` with `contents`.
    pub fn add(&mut self, path: impl Into<String>, contents: impl Into<Vec<u8>>) {
        let (path, contents) = (path.into(), contents.into());
        match self.entries.iter_mut().find(|(p, _)| *p == path) {
            Some(entry) => entry.1 = contents,
            None => self.entries.push((path, contents)),
        }
    }

    /// Adds a CSV table as `path`.
    pub fn csv(&mut self, path: impl Into<String>, table: &Csv) {
        self.add(path, table.text.as_bytes());
    }

    /// Adds `value` as pretty-printed JSON with a final newline (the bytes of [`write_json`]).
    pub fn json(&mut self, path: impl Into<String>, value: &impl Serialize) -> Result<(), String> {
        let mut s = serde_json::to_string_pretty(value).map_err(|e| e.to_string())?;
        s.push('\n');
        self.add(path, s);
        Ok(())
    }

    /// Adds a figure as `{stem}.svg`, after its table as `{stem}.csv` when there is one: the
    /// one way a figure and the numbers behind it are written.
    pub fn figure(&mut self, stem: &str, figure: &Figure, table: Option<&Csv>) -> Result<(), String> {
        if let Some(t) = table {
            self.csv(format!("{stem}.csv"), t);
        }
        self.add(format!("{stem}.svg"), figure.svg()?);
        Ok(())
    }

    /// The contents of `path`, if it was added.
    pub fn get(&self, path: &str) -> Option<&[u8]> {
        self.entries.iter().find(|(p, _)| p == path).map(|(_, c)| c.as_slice())
    }

    /// The paths, in the order they were added.
    pub fn paths(&self) -> impl Iterator<Item = &str> {
        self.entries.iter().map(|(p, _)| p.as_str())
    }

    /// `(path, contents)` of every file, in the order they were added.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &[u8])> {
        self.entries.iter().map(|(p, c)| (p.as_str(), c.as_slice()))
    }

    /// Number of files.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether there is no file.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Moves every file of `other` in after these (replacing any of the same path).
    pub fn extend(&mut self, other: Files) {
        for (p, c) in other.entries {
            self.add(p, c);
        }
    }

    /// Writes every file under `dir`, each atomically ([`write_atomic`]), in order. A path
    /// that is absolute or climbs out of `dir` (`..`) is refused before anything is written.
    pub fn write_into(&self, dir: &Path) -> Result<(), String> {
        for (p, _) in &self.entries {
            let rel = Path::new(p);
            if rel.is_absolute() || rel.components().any(|c| !matches!(c, std::path::Component::Normal(_))) {
                return Err(format!("{p}: not a path inside the output folder"));
            }
        }
        for (p, c) in &self.entries {
            write_atomic(&dir.join(p), c)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_keep_their_order_replace_in_place_and_write_what_they_hold() {
        let mut files = Files::new();
        let mut t = Csv::new(&["a", "b"]);
        t.row(&["1".into(), fmt_num(f64::NAN)]);
        files.csv("x/t.csv", &t);
        files.add("r.md", "first");
        files.json("s.json", &serde_json::json!({ "k": 1 })).unwrap();
        files.add("r.md", "second");
        assert_eq!(files.paths().collect::<Vec<_>>(), ["x/t.csv", "r.md", "s.json"]);
        assert_eq!(files.get("x/t.csv"), Some(&b"a,b\n1,nan\n"[..]));
        assert_eq!(files.get("r.md"), Some(&b"second"[..]));
        assert_eq!(files.get("s.json"), Some(&b"{\n  \"k\": 1\n}\n"[..]));
        let dir = std::env::temp_dir().join(format!("nac-files-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        files.write_into(&dir).unwrap();
        for (p, c) in files.iter() {
            assert_eq!(std::fs::read(dir.join(p)).unwrap(), c, "{p}");
        }
        // write_json and Files::json give the same bytes
        write_json(&dir.join("w.json"), &serde_json::json!({ "k": 1 })).unwrap();
        assert_eq!(std::fs::read(dir.join("w.json")).unwrap(), files.get("s.json").unwrap());
        // a path out of the folder is refused before anything is written
        let mut bad = Files::new();
        bad.add("ok.txt", "x");
        bad.add("../escape.txt", "x");
        assert!(bad.write_into(&dir).unwrap_err().contains("escape.txt"));
        assert!(!dir.join("ok.txt").exists());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
