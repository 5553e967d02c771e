//! Binding of the core's `circle` module: the geometric circle fit.

use numpy::PyArrayMethods;
use pyo3::prelude::*;
use vdt::circle::fit_geometric;

use crate::arrays;
use crate::errors::to_py;

/// The geometric circle fit of `points` (float64 `(n, 2)` C-contiguous,
/// metres) from `start = (cx, cy, r)`, in at most `max_evaluations`
/// evaluations. Returns `((cx, cy, r), evaluations, converged)`.
#[pyfunction]
#[pyo3(signature = (points, start, *, max_evaluations = 100))]
pub fn fit_circle_geometric<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    start: [f64; 3],
    max_evaluations: usize,
) -> PyResult<((f64, f64, f64), usize, bool)> {
    let points = arrays::points::<2>(points)?;
    let ro = points.readonly();
    let (pairs, _) = ro.as_slice()?.as_chunks::<2>();
    let fit = py
        .detach(|| fit_geometric(pairs, start, max_evaluations))
        .map_err(to_py)?;
    Ok((
        (fit.centre[0], fit.centre[1], fit.radius),
        fit.evaluations,
        fit.converged,
    ))
}
