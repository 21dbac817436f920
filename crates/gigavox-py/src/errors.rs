//! The exception classes and the mapping of library errors onto them.
//!
//! `gigavox.Error` is the base of everything the package raises on purpose; `ArgumentError` is also a
//! `ValueError` (bad arguments: the CLI's usage errors) and `FileError` also an `OSError` (files, stores,
//! URLs). They need two bases each, which PyO3's `create_exception!` cannot express, so the classes are
//! defined by a few lines of Python run once at import.

use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyModule, PyType};

const CLASSES: &str = r#"
class Error(Exception):
    """Base class of the errors gigavox raises."""

class ArgumentError(Error, ValueError):
    """A bad argument: wrong dtype, shape, camera, transfer function, pool size, ..."""

class FileError(Error, OSError):
    """A file, store or URL that cannot be read or written."""

class ConvergenceError(Error):
    """A still that stopped before every ray was done (``max_passes`` reached): the image would show
    coarser data or holes. ``image`` holds that unfinished image and ``stats`` the render's statistics
    (``stats["convergence"]`` says why it stopped)."""

    def __init__(self, message, image=None, stats=None):
        super().__init__(message)
        self.image = image
        self.stats = stats
"#;

static MODULE: PyOnceLock<Py<PyModule>> = PyOnceLock::new();

/// Defines the classes and adds them to the extension module.
pub fn register(py: Python<'_>, m: &Bound<'_, PyModule>) -> PyResult<()> {
    let classes = PyModule::from_code(
        py,
        &std::ffi::CString::new(CLASSES).map_err(|e| PyTypeError::new_err(e.to_string()))?,
        c"gigavox_errors.py",
        c"gigavox._errors",
    )?;
    for name in ["Error", "ArgumentError", "FileError", "ConvergenceError"] {
        let class = classes.getattr(name)?;
        class.setattr("__module__", "gigavox")?;
        m.add(name, class)?;
    }
    let _ = MODULE.set(py, classes.unbind());
    Ok(())
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `gigavox.Error` itself: failures that are not the caller's to fix (a backend that fails).
    Internal,
    /// `gigavox.ArgumentError` (a `ValueError`).
    Argument,
    /// `gigavox.FileError` (an `OSError`).
    File,
}

/// An error on its way to Python, built without the GIL (in a worker thread).
#[derive(Debug, Clone)]
pub struct Failure {
    pub kind: Kind,
    pub message: String,
}

impl Failure {
    pub fn argument(message: impl Into<String>) -> Self {
        Self {
            kind: Kind::Argument,
            message: message.into(),
        }
    }

    pub fn file(message: impl Into<String>) -> Self {
        Self {
            kind: Kind::File,
            message: message.into(),
        }
    }

    pub fn internal(message: impl Into<String>) -> Self {
        Self {
            kind: Kind::Internal,
            message: message.into(),
        }
    }

    /// A store-crate error: user errors about files and URLs are `FileError`, bad options
    /// `ArgumentError`, failures of the machine `FileError` too (they are I/O).
    pub fn store(e: &gigavox_store::Error) -> Self {
        use gigavox_store::Error as E;
        match e {
            E::BadOptions(_) => Self::argument(e.to_string()),
            _ => Self::file(e.to_string()),
        }
    }
}

impl From<Failure> for PyErr {
    fn from(f: Failure) -> PyErr {
        Python::attach(|py| {
            let name = match f.kind {
                Kind::Internal => "Error",
                Kind::Argument => "ArgumentError",
                Kind::File => "FileError",
            };
            let class = MODULE
                .get(py)
                .and_then(|m| m.bind(py).getattr(name).ok())
                .and_then(|c| c.cast_into::<PyType>().ok());
            match class {
                Some(class) => PyErr::from_type(class, f.message),
                None => pyo3::exceptions::PyRuntimeError::new_err(f.message),
            }
        })
    }
}

/// `Err(ArgumentError(message))`.
pub fn argument<T>(message: impl Into<String>) -> PyResult<T> {
    Err(Failure::argument(message).into())
}
