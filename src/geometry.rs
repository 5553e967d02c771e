//! Binding of the core's `geometry` module.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::errors::{wrong_type, wrong_value};

/// Convex hull of `(n, 2)` float64 points, counter-clockwise, shape `(h, 2)`.
#[pyfunction]
pub fn convex_hull<'py>(py: Python<'py>, points: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let points = points
        .cast::<PyArray2<f64>>()
        .map_err(|_| wrong_type("points must be a C-contiguous float64 array of shape (n, 2)"))?;
    if points.shape()[1] != 2 {
        return Err(wrong_value(format!(
            "points must have shape (n, 2), got {:?}",
            points.shape()
        )));
    }
    if !points.is_c_contiguous() {
        return Err(wrong_type(
            "points must be C-contiguous; pass np.ascontiguousarray(points)",
        ));
    }
    let ro = points.readonly();
    let flat = ro.as_slice().map_err(|_| wrong_type("points must be C-contiguous"))?;
    let (pairs, _) = flat.as_chunks::<2>();
    let hull = py.detach(|| vdt::geometry::convex_hull(pairs));
    let n = hull.len();
    let arr = Array2::from_shape_vec((n, 2), hull.into_iter().flatten().collect()).expect("h x 2");
    Ok(arr.into_pyarray(py))
}
