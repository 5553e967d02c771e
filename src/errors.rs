//! The one place where errors of the core become Python exceptions.
//!
//! Bad input (the user can fix it) is a `ValueError`, as is a slice whose
//! raster would be over the cap; a failure inside vdt is a `RuntimeError`.

use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::PyErr;
use vdt::VdtError;

/// Maps a core error to the Python exception raised for it.
pub fn to_py(err: VdtError) -> PyErr {
    match err {
        VdtError::InvalidInput(_) | VdtError::RasterTooLarge { .. } => PyValueError::new_err(err.to_string()),
        VdtError::Internal(_) => PyRuntimeError::new_err(err.to_string()),
    }
}

/// A `TypeError` for an argument of the wrong kind, saying what to pass.
pub fn wrong_type(msg: impl Into<String>) -> PyErr {
    PyTypeError::new_err(msg.into())
}

/// A `ValueError` for an argument of the right kind but the wrong content.
pub fn wrong_value(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}
