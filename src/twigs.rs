//! Binding of the core's `twigs` module: how evenly points fill the tube
//! round each line of the twig search.

use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyArrayMethods};
use pyo3::prelude::*;

use crate::arrays::{self, Pair};
use crate::errors::to_py;

/// For each line of `lines` (float64 (m, 3) unit directions, from the
/// source `line_source[l]` of `sources`), the `step`-long steps of its
/// first `span` (m) that hold a point of `points` within `tube` (m) of it,
/// and the points its tube holds, among its source's points
/// `points[rows[at[s]:at[s + 1]]]`; on `threads` threads (0 = all cores),
/// GIL released. `(steps, held)`, uint32 (m,) arrays.
#[pyfunction]
#[pyo3(signature = (points, sources, rows, at, lines, line_source, *, tube, span, step, threads = 0))]
#[allow(clippy::too_many_arguments)]
pub fn tube_cover<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    sources: &Bound<'py, PyAny>,
    rows: &Bound<'py, PyAny>,
    at: &Bound<'py, PyAny>,
    lines: &Bound<'py, PyAny>,
    line_source: &Bound<'py, PyAny>,
    tube: f64,
    span: f64,
    step: f64,
    threads: usize,
) -> PyResult<Pair<'py, u32>> {
    let (points, sources, lines) = (
        arrays::points::<3>(points)?,
        arrays::points::<3>(sources)?,
        arrays::points::<3>(lines)?,
    );
    let (rows, at, line_source) = (
        arrays::indices(rows, "rows")?,
        arrays::indices(at, "at")?,
        arrays::indices(line_source, "line_source")?,
    );
    let (po, so, lo) = (points.readonly(), sources.readonly(), lines.readonly());
    let (p, _) = po.as_slice()?.as_chunks::<3>();
    let (s, _) = so.as_slice()?.as_chunks::<3>();
    let (l, _) = lo.as_slice()?.as_chunks::<3>();
    let c = crate::detach_and_release(py, || {
        vdt::twigs::tube_cover(p, s, &rows, &at, l, &line_source, tube, span, step, threads)
    })
    .map_err(to_py)?;
    Ok((
        Array1::from_vec(c.steps).into_pyarray(py),
        Array1::from_vec(c.held).into_pyarray(py),
    ))
}
