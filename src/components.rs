//! Binding of the core's `components` module: a slice split into connected
//! pieces by DBSCAN.

use numpy::{IntoPyArray, PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use vdt::components::{dbscan, k_distance_eps};

use crate::arrays;
use crate::errors::to_py;

/// DBSCAN labels of `points` (float64 `(n, 2)` C-contiguous, metres) and
/// the `eps` used (m): the given one, or by default three times the median
/// distance to the `min_samples - 1`-th nearest other point (at least
/// 1.5 cm). Labels are `0, 1, ...` by first core point, `-1` for noise.
#[pyfunction]
#[pyo3(signature = (points, *, eps = None, min_samples = 5))]
pub fn components<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    eps: Option<f64>,
    min_samples: usize,
) -> PyResult<(Bound<'py, PyArray1<i64>>, f64)> {
    let points = arrays::points::<2>(points)?;
    let ro = points.readonly();
    let (pairs, _) = ro.as_slice()?.as_chunks::<2>();
    let (labels, eps) = py
        .detach(|| {
            let eps = match eps {
                Some(e) => e,
                None => k_distance_eps(pairs, min_samples)?,
            };
            dbscan(pairs, eps, min_samples).map(|l| (l, eps))
        })
        .map_err(to_py)?;
    Ok((labels.into_pyarray(py), eps))
}
