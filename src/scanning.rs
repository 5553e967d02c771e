//! Binding of the core's `scanning` module: a laser scanner in a meshed scene.

use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use vdt::scanning::{scan as scan_one, ScanSettings, Scene};

use crate::errors::{to_py, wrong_type, wrong_value};

/// Scans the mesh (`vertices` float64 (V, 3), `triangles` uint32 (T, 3),
/// optional `object` uint32 (T,): the object of each triangle, for mixed
/// pixels) from every row of `origins` (S, 3). Returns one dict of arrays per scan
/// position: `points` (N, 3), `triangle` (N,), `range` (N,),
/// `cos_incidence` (N,), `mixed` (N,). Scan `k` uses seed `seed + k`.
#[pyfunction]
#[pyo3(signature = (
    vertices, triangles, origins, *, object = None, step = 1e-3, elevation_min = -std::f64::consts::FRAC_PI_4,
    elevation_max = std::f64::consts::FRAC_PI_2, min_range = 0.1, max_range = 100.0, range_sigma = 0.004,
    angle_sigma = 60e-6, beam_exit_diameter = 0.0045, beam_divergence = 1e-4, mixed_pixels = false,
    seed = 0, threads = 0
))]
#[allow(clippy::too_many_arguments)]
pub fn scan<'py>(
    py: Python<'py>,
    vertices: &Bound<'py, PyAny>,
    triangles: &Bound<'py, PyAny>,
    origins: &Bound<'py, PyAny>,
    object: Option<&Bound<'py, PyAny>>,
    step: f64,
    elevation_min: f64,
    elevation_max: f64,
    min_range: f64,
    max_range: f64,
    range_sigma: f64,
    angle_sigma: f64,
    beam_exit_diameter: f64,
    beam_divergence: f64,
    mixed_pixels: bool,
    seed: u64,
    threads: usize,
) -> PyResult<Bound<'py, PyList>> {
    let vertices = c_array::<f64>(vertices, "vertices", "float64", 3)?;
    let triangles = c_array::<u32>(triangles, "triangles", "uint32", 3)?;
    let origins = c_array::<f64>(origins, "origins", "float64", 3)?;
    let object = match object {
        Some(obj) => {
            let a = obj
                .cast::<numpy::PyArray1<u32>>()
                .map_err(|_| wrong_type("object must be a uint32 numpy array with one id per triangle"))?;
            Some(a.readonly().as_slice()?.to_vec())
        }
        None => None,
    };
    let (v, t, o) = (vertices.readonly(), triangles.readonly(), origins.readonly());
    let (v, t, o) = (v.as_slice()?, t.as_slice()?, o.as_slice()?);
    let (v, _) = v.as_chunks::<3>();
    let (t, _) = t.as_chunks::<3>();
    let (o, _) = o.as_chunks::<3>();
    let base = ScanSettings {
        origin: [0.0; 3],
        step,
        elevation_range: (elevation_min, elevation_max),
        range_limits: (min_range, max_range),
        range_sigma,
        angle_sigma,
        beam_exit_diameter,
        beam_divergence,
        mixed_pixels,
        seed,
    };
    let scans = crate::detach_and_release(py, || -> vdt::Result<Vec<_>> {
        let scene = Scene::new(v, t, object.as_deref())?;
        o.iter()
            .enumerate()
            .map(|(k, origin)| {
                let s = ScanSettings {
                    origin: *origin,
                    seed: seed.wrapping_add(k as u64),
                    ..base.clone()
                };
                scan_one(&scene, &s, threads)
            })
            .collect()
    })
    .map_err(to_py)?;
    let out = PyList::empty(py);
    for r in scans {
        let d = PyDict::new(py);
        let n = r.points.len();
        let pts = Array2::from_shape_vec((n, 3), r.points.into_iter().flatten().collect()).expect("n x 3");
        d.set_item("points", pts.into_pyarray(py))?;
        d.set_item("triangle", Array1::from_vec(r.triangle).into_pyarray(py))?;
        d.set_item("range", Array1::from_vec(r.range).into_pyarray(py))?;
        d.set_item("cos_incidence", Array1::from_vec(r.cos_incidence).into_pyarray(py))?;
        d.set_item("mixed", Array1::from_vec(r.mixed).into_pyarray(py))?;
        out.append(d)?;
    }
    Ok(out)
}

fn c_array<'a, 'py, T: numpy::Element>(
    obj: &'a Bound<'py, PyAny>,
    name: &str,
    dtype: &str,
    cols: usize,
) -> PyResult<&'a Bound<'py, PyArray2<T>>> {
    let arr = obj
        .cast::<PyArray2<T>>()
        .map_err(|_| wrong_type(format!("{name} must be a {dtype} numpy array of shape (n, {cols})")))?;
    if arr.shape()[1] != cols {
        return Err(wrong_value(format!(
            "{name} must have shape (n, {cols}), got {:?}",
            arr.shape()
        )));
    }
    if !arr.is_c_contiguous() {
        return Err(wrong_type(format!(
            "{name} must be C-contiguous; pass np.ascontiguousarray({name})"
        )));
    }
    Ok(arr)
}
