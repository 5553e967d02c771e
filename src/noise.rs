//! Binding of the core's `noise` module: local surface fits of many slices.

use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rayon::prelude::*;

use crate::arrays;
use crate::errors::{wrong_type, wrong_value};

/// Fits the surface of the slices `points[offsets[k]:offsets[k + 1]]`
/// (float64 (n, 2) C-contiguous, metres; int64 offsets) on `threads` threads
/// (0 = all cores), GIL released. One dict per slice: `points`, `normals`,
/// `residuals`, `sigma`, `window`.
#[pyfunction]
#[pyo3(signature = (points, offsets, *, threads = 0))]
pub fn fit_surfaces<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    offsets: &Bound<'py, PyAny>,
    threads: usize,
) -> PyResult<Bound<'py, PyList>> {
    let points = arrays::points::<2>(points)?;
    let offsets = offsets
        .cast::<PyArray1<i64>>()
        .map_err(|_| wrong_type("offsets must be an int64 array of shape (n_slices + 1,)"))?;
    let ro = points.readonly();
    let (pairs, _) = ro.as_slice()?.as_chunks::<2>();
    let oro = offsets.readonly();
    let offs = oro.as_slice()?;
    if offs.first() != Some(&0)
        || offs.last().copied() != Some(pairs.len() as i64)
        || offs.windows(2).any(|w| w[1] < w[0])
    {
        return Err(wrong_value("offsets must rise from 0 to the number of points"));
    }
    let offs: Vec<usize> = offs.iter().map(|&o| o as usize).collect();
    let fits = crate::detach_and_release(py, || {
        let one = |k: usize| vdt::noise::fit_surface(&pairs[offs[k]..offs[k + 1]]);
        let n = offs.len() - 1;
        if threads == 1 || n <= 1 {
            return Ok((0..n).map(one).collect::<Vec<_>>());
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map(|pool| pool.install(|| (0..n).into_par_iter().map(one).collect()))
            .map_err(|e| e.to_string())
    });
    let fits = fits.map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(format!("cannot start threads: {e}")))?;
    let out = PyList::empty(py);
    for f in fits {
        let d = PyDict::new(py);
        let n = f.points.len();
        let pts = Array2::from_shape_vec((n, 2), f.points.into_iter().flatten().collect()).expect("n x 2");
        let nrm = Array2::from_shape_vec((n, 2), f.normals.into_iter().flatten().collect()).expect("n x 2");
        d.set_item("points", pts.into_pyarray(py))?;
        d.set_item("normals", nrm.into_pyarray(py))?;
        d.set_item("residuals", Array1::from_vec(f.residuals).into_pyarray(py))?;
        d.set_item("sigma", f.sigma)?;
        d.set_item("window", f.window)?;
        out.append(d)?;
    }
    Ok(out)
}
