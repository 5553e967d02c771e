//! The checks of the point arrays the bindings take, in one place, so that
//! every function names the same fix for the same mistake.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::errors::{wrong_type, wrong_value};

/// Two arrays a binding gives back, e.g. rows and their offsets.
pub type Pair<'py, T> = (Bound<'py, PyArray1<T>>, Bound<'py, PyArray1<T>>);

/// `points` as a C-contiguous float64 `(n, D)` array, or a `TypeError` saying so.
pub fn points<'a, 'py, const D: usize>(points: &'a Bound<'py, PyAny>) -> PyResult<&'a Bound<'py, PyArray2<f64>>> {
    let wrong = || wrong_type(format!("points must be a C-contiguous float64 array of shape (n, {D})"));
    let arr = points.cast::<PyArray2<f64>>().map_err(|_| wrong())?;
    if arr.shape()[1] != D || !arr.is_c_contiguous() {
        return Err(wrong());
    }
    Ok(arr)
}

/// An int64 (n,) array as indices, or a `TypeError` naming it (a
/// `ValueError` for a negative value).
pub fn indices(a: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<usize>> {
    let arr = a
        .cast::<PyArray1<i64>>()
        .map_err(|_| wrong_type(format!("{name} must be a contiguous int64 array of shape (n,)")))?;
    let ro = arr.readonly();
    ro.as_slice()?
        .iter()
        .map(|&v| usize::try_from(v).map_err(|_| wrong_value(format!("{name} holds {v}, below 0"))))
        .collect()
}
