//! Binding of the core's tape: `measure_slices` over one contiguous point array.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyList;
use vdt::{Method, TapeParams};

use crate::errors::{to_py, wrong_type, wrong_value};
use crate::measurement::slice_to_dict;

/// Measures the slices `points[offsets[k]:offsets[k + 1]]` with the tape.
///
/// Returns a list in input order holding, per slice, a dict of results or the
/// exception that slice raised (to be raised or recorded by the caller). The
/// GIL is released while the slices are measured, on `threads` threads
/// (0 = all cores).
#[pyfunction]
#[pyo3(signature = (
    points, offsets, *, method = "walk", detector_radius = None, point_radius = 0.0005,
    cell = None, margin = None, seed = 0, tol = 1e-4, window = 1000, max_bounces = 200_000,
    max_cells = 67_108_864, closed_min_fraction = 0.5, keep_footprint = true, threads = 0
))]
#[allow(clippy::too_many_arguments)]
pub fn measure_slices<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    offsets: &Bound<'py, PyAny>,
    method: &str,
    detector_radius: Option<&Bound<'py, PyAny>>,
    point_radius: f64,
    cell: Option<&Bound<'py, PyAny>>,
    margin: Option<&Bound<'py, PyAny>>,
    seed: u64,
    tol: f64,
    window: u32,
    max_bounces: u64,
    max_cells: u64,
    closed_min_fraction: f64,
    keep_footprint: bool,
    threads: usize,
) -> PyResult<Bound<'py, PyList>> {
    let points = points.cast::<PyArray2<f64>>().map_err(|_| {
        wrong_type(format!(
            "points must be a float64 numpy array of shape (n, 2), got {}; convert with \
             np.ascontiguousarray(points, dtype=np.float64)",
            describe(points)
        ))
    })?;
    let offsets = offsets.cast::<PyArray1<i64>>().map_err(|_| {
        wrong_type(format!(
            "offsets must be an int64 numpy array of shape (n_slices + 1,), got {}",
            describe(offsets)
        ))
    })?;
    if points.shape()[1] != 2 {
        return Err(wrong_value(format!(
            "points must have shape (n, 2) (x, y in metres), got {:?}",
            points.shape()
        )));
    }
    // `as_slice` also accepts Fortran order, whose memory holds all x before all y.
    if !points.is_c_contiguous() {
        return Err(wrong_type(
            "points must be C-contiguous; pass np.ascontiguousarray(points, dtype=np.float64)",
        ));
    }
    let points = points.readonly();
    let flat = points
        .as_slice()
        .map_err(|_| wrong_type("points must be C-contiguous"))?;
    let (pairs, _) = flat.as_chunks::<2>();
    let offsets = offsets.readonly();
    let offs = offsets
        .as_slice()
        .map_err(|_| wrong_type("offsets must be C-contiguous; pass np.ascontiguousarray(offsets)"))?;
    if let Some(o) = offs.iter().find(|&&o| o < 0) {
        return Err(wrong_value(format!("offsets must not be negative, got {o}")));
    }
    let offs: Vec<usize> = offs.iter().map(|&o| o as usize).collect();
    let n = offs.len().saturating_sub(1);
    let detector_radius = per_slice("detector_radius", detector_radius, n)?;
    let cell = per_slice("cell", cell, n)?;
    let margin = per_slice("margin", margin, n)?;
    let base = TapeParams {
        method: Method::parse(method).map_err(to_py)?,
        point_radius,
        seed,
        tol,
        window,
        max_bounces,
        max_cells,
        closed_min_fraction,
        keep_footprint,
        ..Default::default()
    };
    let sets = detector_radius.len().max(cell.len()).max(margin.len()).max(1);
    let at = |v: &[Option<f64>], k: usize| {
        if v.len() <= 1 {
            v.first().copied().flatten()
        } else {
            v[k]
        }
    };
    let params: Vec<TapeParams> = (0..sets)
        .map(|k| TapeParams {
            detector_radius: at(&detector_radius, k),
            cell: at(&cell, k),
            margin: at(&margin, k),
            ..base.clone()
        })
        .collect();
    let results =
        crate::detach_and_release(py, || vdt::measure_slices_each(pairs, &offs, &params, threads)).map_err(to_py)?;
    let out = PyList::empty(py);
    for r in results {
        match r {
            Ok(m) => out.append(slice_to_dict(py, m)?)?,
            Err(e) => out.append(to_py(e).into_value(py))?,
        }
    }
    Ok(out)
}

/// A setting given as one number, `None`, or one value per slice (`NaN` = default).
fn per_slice(name: &str, value: Option<&Bound<'_, PyAny>>, n: usize) -> PyResult<Vec<Option<f64>>> {
    let Some(v) = value else { return Ok(vec![None]) };
    if v.is_none() {
        return Ok(vec![None]);
    }
    if let Ok(x) = v.extract::<f64>() {
        return Ok(vec![Some(x)]);
    }
    let arr = v.cast::<PyArray1<f64>>().map_err(|_| {
        wrong_type(format!(
            "{name} must be a number, None, or a float64 array with one value per slice"
        ))
    })?;
    let ro = arr.readonly();
    let vals = ro.as_slice()?;
    if vals.len() != n {
        return Err(wrong_value(format!("{name} has {} values for {n} slices", vals.len())));
    }
    Ok(vals.iter().map(|&x| (!x.is_nan()).then_some(x)).collect())
}

fn describe(obj: &Bound<'_, PyAny>) -> String {
    let dtype = obj
        .getattr("dtype")
        .map(|d| d.to_string())
        .unwrap_or_else(|_| obj.get_type().to_string());
    let shape = obj.getattr("shape").map(|s| s.to_string()).unwrap_or_default();
    format!("{dtype} {shape}").trim().to_string()
}

/// The settings `measure_slices` would use for the points `points` (n, 2)
/// with default `detector_radius`, `cell` and `margin`: a dict with those
/// and the point `spacing` (metres).
#[pyfunction]
#[pyo3(signature = (points, *, detector_radius = None, point_radius = 0.0005, cell = None, margin = None))]
pub fn default_params<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    detector_radius: Option<f64>,
    point_radius: f64,
    cell: Option<f64>,
    margin: Option<f64>,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    let points = points.cast::<PyArray2<f64>>().map_err(|_| {
        wrong_type(format!(
            "points must be a float64 numpy array of shape (n, 2), got {}",
            describe(points)
        ))
    })?;
    if points.shape()[1] != 2 || !points.is_c_contiguous() {
        return Err(wrong_type(
            "points must be a C-contiguous float64 array of shape (n, 2)",
        ));
    }
    let ro = points.readonly();
    let (pairs, _) = ro.as_slice()?.as_chunks::<2>();
    let params = TapeParams {
        detector_radius,
        point_radius,
        cell,
        margin,
        ..Default::default()
    };
    let r = py
        .detach(|| vdt::Slice::new(pairs).and_then(|s| params.resolve(&s)))
        .map_err(to_py)?;
    let d = pyo3::types::PyDict::new(py);
    d.set_item("detector_radius", r.detector_radius)?;
    d.set_item("point_radius", r.point_radius)?;
    d.set_item("cell", r.cell)?;
    d.set_item("margin", r.margin)?;
    d.set_item("spacing", r.spacing)?;
    Ok(d)
}
