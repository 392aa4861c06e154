//! The versioned binary files of policies and learner checkpoints, written atomically.
//!
//! A file is `magic ‖ version (u32 LE) ‖ payload ‖ FNV-1a-64 of everything before (u64 LE)`;
//! numbers are little-endian, `f64` by their bits, so a round trip is exact. Reading checks
//! the magic (another kind of file), the version (a file of another format version) and
//! the checksum (a truncated or altered file) before parsing anything.

use std::io::Write;
use std::path::Path;

/// Why a policy or checkpoint file could not be read or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FileError {
    /// The file does not start with the expected magic bytes.
    #[error("not a {expected} file (its first bytes are not the {expected} magic)")]
    WrongKind {
        /// What kind of file was expected.
        expected: &'static str,
    },
    /// The file is of another format version.
    #[error("{kind} file of format version {found}; this build reads version {supported}")]
    Version {
        /// The kind of file.
        kind: &'static str,
        /// The version in the file.
        found: u32,
        /// The version this build reads and writes.
        supported: u32,
    },
    /// Truncated, altered or inconsistent content.
    #[error("corrupt {kind} file: {reason}")]
    Corrupt {
        /// The kind of file.
        kind: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
}

fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Builds a file's bytes: magic and version first, then the payload, then the checksum.
#[derive(Debug)]
pub struct ByteWriter {
    buf: Vec<u8>,
}

impl ByteWriter {
    /// A file of the given magic and version.
    pub fn new(magic: &[u8], version: u32) -> Self {
        let mut buf = magic.to_vec();
        buf.extend_from_slice(&version.to_le_bytes());
        Self { buf }
    }

    /// Appends a `u64`.
    pub fn u64(&mut self, v: u64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// Appends a `usize` as `u64`.
    pub fn usize(&mut self, v: usize) {
        self.u64(v as u64);
    }

    /// Appends an `f64` by its bits.
    pub fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }

    /// Appends a length and the values.
    pub fn f64s(&mut self, v: &[f64]) {
        self.usize(v.len());
        for &x in v {
            self.f64(x);
        }
    }

    /// Appends a length and the bytes.
    pub fn bytes(&mut self, v: &[u8]) {
        self.usize(v.len());
        self.buf.extend_from_slice(v);
    }

    /// The finished file (with its checksum).
    pub fn finish(mut self) -> Vec<u8> {
        let h = fnv1a(&self.buf);
        self.buf.extend_from_slice(&h.to_le_bytes());
        self.buf
    }
}

/// Reads a file's payload after checking its magic, version and checksum.
#[derive(Debug)]
pub struct ByteReader<'a> {
    kind: &'static str,
    buf: &'a [u8],
    pos: usize,
}

impl<'a> ByteReader<'a> {
    /// Checks `bytes` against `magic`, `version` and the checksum; `kind` names the file
    /// in errors.
    ///
    /// Errors: [`FileError::WrongKind`], [`FileError::Version`], [`FileError::Corrupt`].
    pub fn open(bytes: &'a [u8], kind: &'static str, magic: &[u8], version: u32) -> Result<Self, FileError> {
        if bytes.len() < magic.len() || &bytes[..magic.len()] != magic {
            return Err(FileError::WrongKind { expected: kind });
        }
        let head = magic.len() + 4;
        if bytes.len() < head + 8 {
            return Err(FileError::Corrupt { kind, reason: "truncated".into() });
        }
        let found = u32::from_le_bytes(bytes[magic.len()..head].try_into().expect("4 bytes"));
        if found != version {
            return Err(FileError::Version { kind, found, supported: version });
        }
        let (body, sum) = bytes.split_at(bytes.len() - 8);
        if fnv1a(body) != u64::from_le_bytes(sum.try_into().expect("8 bytes")) {
            return Err(FileError::Corrupt {
                kind,
                reason: "checksum mismatch (truncated or altered)".into(),
            });
        }
        Ok(Self { kind, buf: body, pos: head })
    }

    /// A corruption error of this file.
    pub fn corrupt(&self, reason: impl Into<String>) -> FileError {
        FileError::Corrupt { kind: self.kind, reason: reason.into() }
    }

    fn take(&mut self, k: usize) -> Result<&'a [u8], FileError> {
        if self.buf.len() - self.pos < k {
            return Err(self.corrupt("truncated payload"));
        }
        let s = &self.buf[self.pos..self.pos + k];
        self.pos += k;
        Ok(s)
    }

    /// Reads a `u64`.
    pub fn u64(&mut self) -> Result<u64, FileError> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }

    /// Reads a `usize` (at most `limit`, so a corrupt length cannot allocate without bound).
    pub fn usize(&mut self, limit: usize) -> Result<usize, FileError> {
        let v = self.u64()?;
        if v > limit as u64 {
            return Err(self.corrupt(format!("a length of {v} exceeds {limit}")));
        }
        Ok(v as usize)
    }

    /// Reads an `f64`.
    pub fn f64(&mut self) -> Result<f64, FileError> {
        Ok(f64::from_bits(self.u64()?))
    }

    /// Reads a length-prefixed vector of `f64` (its length must be `expected` when given).
    pub fn f64s(&mut self, expected: Option<usize>) -> Result<Vec<f64>, FileError> {
        let len = self.usize((self.buf.len() - self.pos) / 8)?;
        if let Some(e) = expected
            && e != len
        {
            return Err(self.corrupt(format!("a vector of length {len}, expected {e}")));
        }
        (0..len).map(|_| self.f64()).collect()
    }

    /// Reads length-prefixed bytes.
    pub fn bytes(&mut self) -> Result<&'a [u8], FileError> {
        let len = self.usize(self.buf.len() - self.pos)?;
        self.take(len)
    }

    /// Checks that the payload was read to its end.
    pub fn finish(self) -> Result<(), FileError> {
        if self.pos == self.buf.len() {
            Ok(())
        } else {
            Err(self.corrupt(format!("{} bytes left after the payload", self.buf.len() - self.pos)))
        }
    }
}

/// Writes `bytes` to `path` atomically: to a temporary file in the same directory, flushed
/// to disk, then renamed over `path`. A failure leaves any previous file intact.
///
/// Errors: [`FileError::Io`].
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), FileError> {
    let io = |source| FileError::Io { path: path.display().to_string(), source };
    let name = path.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    let res = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res.map_err(io)
}

/// Reads a whole file. Errors: [`FileError::Io`].
pub fn read(path: &Path) -> Result<Vec<u8>, FileError> {
    std::fs::read(path).map_err(|source| FileError::Io { path: path.display().to_string(), source })
}
