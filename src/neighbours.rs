//! Binding of the core's `neighbours` module: the points within a radius
//! of each query, as one array of rows and its offsets.

use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyArrayMethods};
use pyo3::prelude::*;

use crate::arrays::{self, Pair};
use crate::errors::to_py;

/// The rows of `points` nearer than `radius` (m) to each of `queries` (both
/// float64 (n, 3) C-contiguous, metres), on `threads` threads (0 = all
/// cores), GIL released: `(rows, at)`, int64 arrays, query `i`'s rows
/// (ascending) being `rows[at[i]:at[i + 1]]`.
#[pyfunction]
#[pyo3(signature = (points, queries, *, radius, threads = 0))]
pub fn points_within<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    queries: &Bound<'py, PyAny>,
    radius: f64,
    threads: usize,
) -> PyResult<Pair<'py, i64>> {
    let (points, queries) = (arrays::points::<3>(points)?, arrays::points::<3>(queries)?);
    let (ro, qo) = (points.readonly(), queries.readonly());
    let (xyz, _) = ro.as_slice()?.as_chunks::<3>();
    let (q, _) = qo.as_slice()?.as_chunks::<3>();
    let w = crate::detach_and_release(py, || vdt::neighbours::points_within(xyz, q, radius, threads)).map_err(to_py)?;
    let as_i64 = |v: Vec<usize>| Array1::from_iter(v.into_iter().map(|x| x as i64)).into_pyarray(py);
    Ok((as_i64(w.rows), as_i64(w.at)))
}
