//! The checks of the point arrays the bindings take, in one place, so that
//! every function names the same fix for the same mistake.

use numpy::{PyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::errors::wrong_type;

/// `points` as a C-contiguous float64 `(n, D)` array, or a `TypeError` saying so.
pub fn points<'a, 'py, const D: usize>(points: &'a Bound<'py, PyAny>) -> PyResult<&'a Bound<'py, PyArray2<f64>>> {
    let wrong = || wrong_type(format!("points must be a C-contiguous float64 array of shape (n, {D})"));
    let arr = points.cast::<PyArray2<f64>>().map_err(|_| wrong())?;
    if arr.shape()[1] != D || !arr.is_c_contiguous() {
        return Err(wrong());
    }
    Ok(arr)
}
