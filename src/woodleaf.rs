//! Binding of the core's `woodleaf` module: neighbourhood shape features of
//! a 3D cloud and a neighbour majority vote.

use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays;
use crate::errors::{to_py, wrong_type};

/// Eigenvalue features of every point's `k` nearest neighbours nearer than
/// `radius` (`inf` for plain k nearest neighbours) among `points` (float64
/// (n, 3) C-contiguous, metres), on `threads` threads (0 = all cores), GIL
/// released. A dict of float64 (n,) arrays: `linearity`, `planarity`,
/// `scattering`, `verticality`.
#[pyfunction]
#[pyo3(signature = (points, *, radius, k, threads = 0))]
pub fn eigen_features<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    radius: f64,
    k: usize,
    threads: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let points = arrays::points::<3>(points)?;
    let ro = points.readonly();
    let (xyz, _) = ro.as_slice()?.as_chunks::<3>();
    let f = crate::detach_and_release(py, || vdt::woodleaf::eigen_features(xyz, radius, k, threads)).map_err(to_py)?;
    let d = PyDict::new(py);
    d.set_item("linearity", Array1::from_vec(f.linearity).into_pyarray(py))?;
    d.set_item("planarity", Array1::from_vec(f.planarity).into_pyarray(py))?;
    d.set_item("scattering", Array1::from_vec(f.scattering).into_pyarray(py))?;
    d.set_item("verticality", Array1::from_vec(f.verticality).into_pyarray(py))?;
    Ok(d)
}

/// Each point's label replaced, `rounds` times, by the majority of its `k`
/// nearest neighbours nearer than `radius` (itself included; a tie keeps
/// its label). `labels` is a bool (n,) array; returns a new one.
#[pyfunction]
#[pyo3(signature = (points, labels, *, radius, k, rounds, threads = 0))]
pub fn majority_vote<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    labels: &Bound<'py, PyAny>,
    radius: f64,
    k: usize,
    rounds: usize,
    threads: usize,
) -> PyResult<Bound<'py, PyArray1<bool>>> {
    let points = arrays::points::<3>(points)?;
    let labels = labels
        .cast::<PyArray1<bool>>()
        .map_err(|_| wrong_type("labels must be a contiguous bool array of shape (n,)"))?;
    let (ro, lro) = (points.readonly(), labels.readonly());
    let (xyz, _) = ro.as_slice()?.as_chunks::<3>();
    let lab = lro.as_slice()?;
    let out = crate::detach_and_release(py, || {
        vdt::woodleaf::majority_vote(xyz, lab, radius, k, rounds, threads)
    })
    .map_err(to_py)?;
    Ok(Array1::from_vec(out).into_pyarray(py))
}
