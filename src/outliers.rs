//! Binding of the core's `outliers` module: each point's mean distance to
//! its nearest neighbours, for the statistical outlier filter.

use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyArray1, PyArrayMethods};
use pyo3::prelude::*;

use crate::arrays;
use crate::errors::to_py;

/// Each point's mean distance (m) to its `k` nearest other points among
/// `points` (float64 (n, 3) C-contiguous, metres), on `threads` threads
/// (0 = all cores), GIL released. A float64 (n,) array.
#[pyfunction]
#[pyo3(signature = (points, *, k, threads = 0))]
pub fn mean_neighbour_distances<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    k: usize,
    threads: usize,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let points = arrays::points::<3>(points)?;
    let ro = points.readonly();
    let (xyz, _) = ro.as_slice()?.as_chunks::<3>();
    let d =
        crate::detach_and_release(py, || vdt::outliers::mean_neighbour_distances(xyz, k, threads)).map_err(to_py)?;
    Ok(Array1::from_vec(d).into_pyarray(py))
}
