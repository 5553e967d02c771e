//! Results of the core's `measurement` module as Python objects.

use numpy::ndarray::Array2;
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use vdt::{Region, SliceMeasurement, TapeRun};

fn points_array<'py>(py: Python<'py>, pts: Vec<[f64; 2]>) -> PyResult<Bound<'py, PyAny>> {
    let n = pts.len();
    let flat: Vec<f64> = pts.into_iter().flatten().collect();
    let arr = Array2::from_shape_vec((n, 2), flat).expect("n x 2 points");
    Ok(arr.into_pyarray(py).into_any())
}

fn region<'py>(py: Python<'py>, r: Region) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("area", r.area)?;
    d.set_item("perimeter", r.perimeter)?;
    d.set_item("hull_perimeter", r.hull_perimeter)?;
    d.set_item("centre", (r.centre[0], r.centre[1]))?;
    d.set_item("cells", r.cells)?;
    d.set_item("contour", points_array(py, r.contour)?)?;
    Ok(d)
}

/// One measured slice as a dict of plain values and numpy arrays (moved, not copied).
pub fn slice_to_dict<'py>(py: Python<'py>, m: SliceMeasurement) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let p = &m.params;
    let params = PyDict::new(py);
    params.set_item("method", p.method.name())?;
    params.set_item("detector_radius", p.detector_radius)?;
    params.set_item("point_radius", p.point_radius)?;
    params.set_item("cell", p.cell)?;
    params.set_item("margin", p.margin)?;
    params.set_item("spacing", p.spacing)?;
    params.set_item("seed", p.seed)?;
    params.set_item("tol", p.tol)?;
    params.set_item("window", p.window)?;
    params.set_item("max_bounces", p.max_bounces)?;
    params.set_item("max_cells", p.max_cells)?;
    params.set_item("closed_min_fraction", p.closed_min_fraction)?;
    d.set_item("params", params)?;
    d.set_item("closed", m.closed)?;
    d.set_item("points_hull_area", m.points_hull_area)?;
    let run = PyDict::new(py);
    match &m.run {
        TapeRun::Walk(s) => {
            run.set_item("method", "walk")?;
            run.set_item("bounces", s.bounces)?;
            run.set_item("point_hits", s.point_hits)?;
            run.set_item("converged", s.converged)?;
            run.set_item("change_rate", s.change_rate)?;
            run.set_item("distance", s.distance)?;
        }
        TapeRun::Limit(s) => {
            run.set_item("method", "limit")?;
            run.set_item("reachable_cells", s.reachable_cells)?;
        }
    }
    d.set_item("run", run)?;
    let regions = m
        .regions
        .into_iter()
        .map(|r| region(py, r))
        .collect::<PyResult<Vec<_>>>()?;
    d.set_item("regions", regions)?;
    match m.footprint {
        Some(f) => {
            d.set_item("origin", (f.origin[0], f.origin[1]))?;
            d.set_item("cell", f.cell)?;
            let field = Array2::from_shape_vec((f.ny, f.nx), f.field).expect("ny x nx raster");
            d.set_item("footprint_distance", field.into_pyarray(py))?;
        }
        None => d.set_item("footprint_distance", py.None())?,
    }
    Ok(d)
}
