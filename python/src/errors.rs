//! Core errors as the Python exceptions a caller expects (a missing file is `FileNotFoundError`, a bad
//! value `ValueError`), and argument names put in front of messages.

use kd::scene::SceneError;
use pyo3::exceptions::{PyFileNotFoundError, PyIsADirectoryError, PyOSError, PyTypeError, PyValueError};
use pyo3::prelude::*;

/// A scene loading error: I/O errors by their kind, the rest `ValueError`.
pub fn scene_err(e: SceneError) -> PyErr {
    match &e {
        SceneError::Io { err, .. } if err.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(e.to_string())
        }
        SceneError::Io { .. } => PyOSError::new_err(e.to_string()),
        SceneError::Folder { .. } => PyIsADirectoryError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// Any core error: scene errors as [`scene_err`], the rest `ValueError`.
pub fn core_err(e: kd::Error) -> PyErr {
    match e {
        kd::Error::Scene(s) => scene_err(s),
        e => PyValueError::new_err(e.to_string()),
    }
}

/// `e` with its message prefixed by `prefix` (same exception type).
pub fn prefixed(py: Python<'_>, e: PyErr, prefix: &str) -> PyErr {
    let msg = format!("{prefix}{}", e.value(py));
    if e.is_instance_of::<PyTypeError>(py) { PyTypeError::new_err(msg) } else { PyValueError::new_err(msg) }
}
