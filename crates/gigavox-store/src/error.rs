//! The one error type of the store crate.
//!
//! Every error names what it is about (the file, the key, the offending value) so the CLI can print it on
//! one line. [`Error::is_user_error`] separates problems with the user's input or arguments — the CLI maps
//! those to exit code 2 — from failures of the machine (a disk that fills up, a permission that changes
//! mid-run), which are exit code 1.

use std::path::PathBuf;

use thiserror::Error;

pub type Result<T, E = Error> = std::result::Result<T, E>;

#[derive(Debug, Error)]
pub enum Error {
    /// The input is malformed or inconsistent: a header that does not parse, a size that does not match.
    #[error("{path}: {reason}")]
    BadInput { path: PathBuf, reason: String },
    /// The input is well formed but uses something gigavox does not read.
    #[error("{path}: unsupported: {reason}")]
    Unsupported { path: PathBuf, reason: String },
    /// The options given do not describe a valid conversion (missing `--dims`, a bad brick size…).
    #[error("{0}")]
    BadOptions(String),
    /// The input (file, folder or URL) cannot be opened at all.
    #[error("cannot open {path}: {source}")]
    Open {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A URL that does not answer or answers with an error.
    #[error("cannot reach {url}: {reason}")]
    Unreachable { url: String, reason: String },
    /// A headerless raw file given without its layout. Structured so that each front end can name its
    /// own flags or arguments (the CLI's `--dims`, Python's `shape=` in z, y, x order).
    #[error(
        "{}: a raw file needs {} (e.g. --dims 512,512,361 --dtype i16)",
        path.display(),
        match (needs_dims, needs_dtype) {
            (true, true) => "--dims and --dtype",
            (true, false) => "--dims",
            _ => "--dtype",
        }
    )]
    RawLayoutMissing {
        path: PathBuf,
        needs_dims: bool,
        needs_dtype: bool,
    },
    /// A file whose samples are fewer or more than its dims (x, y, z) and sample type need: `have`
    /// bytes against `expected`; `ended` when a compressed stream ran out early.
    #[error(
        "{}: {} {have} bytes of samples but dims {dims:?} of {dtype} need {expected}",
        path.display(),
        if *ended { "ends after" } else { "holds" }
    )]
    SizeMismatch {
        path: PathBuf,
        have: u64,
        expected: u64,
        dims: [usize; 3],
        dtype: String,
        ended: bool,
    },
    /// The output already exists and `force` was not given.
    #[error("{0} already exists (use --force to replace it)")]
    OutputExists(PathBuf),
    /// An existing store is not one gigavox can read (bad metadata, missing levels…).
    #[error("{location}: {reason}")]
    BadStore { location: String, reason: String },
    /// Reading or writing failed after the input was accepted.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The zarr library failed while writing the store.
    #[error("writing {location}: {reason}")]
    Write { location: String, reason: String },
}

impl Error {
    /// True when the error comes from what the user gave (input data, options, a location) rather than
    /// from the machine; the CLI exits with code 2 for these.
    pub fn is_user_error(&self) -> bool {
        !matches!(self, Error::Io { .. } | Error::Write { .. })
    }

    #[cfg_attr(not(feature = "native"), allow(dead_code))] // the format readers' and the writer's
    pub(crate) fn bad(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Error::BadInput {
            path: path.into(),
            reason: reason.into(),
        }
    }

    pub(crate) fn unsupported(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Error::Unsupported {
            path: path.into(),
            reason: reason.into(),
        }
    }

    #[cfg_attr(not(feature = "native"), allow(dead_code))] // the format readers' and the writer's
    pub(crate) fn open(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Open {
            path: path.into(),
            source,
        }
    }

    #[cfg_attr(not(feature = "native"), allow(dead_code))] // the format readers' and the writer's
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn bad_store(location: impl Into<String>, reason: impl ToString) -> Self {
        Error::BadStore {
            location: location.into(),
            reason: reason.to_string(),
        }
    }

    #[cfg_attr(not(feature = "native"), allow(dead_code))] // the format readers' and the writer's
    pub(crate) fn write(location: impl Into<String>, reason: impl ToString) -> Self {
        Error::Write {
            location: location.into(),
            reason: reason.to_string(),
        }
    }
}
