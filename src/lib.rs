//! `vdt._core`: the Python face of the `vdt` crate. Each file here mirrors a
//! module of the core (`tape`, `measurement`, `components`, `circle`, `noise`, `ellipse`, `geometry`,
//! `neighbours`, `outliers`, `scanning`, `twigs`, `woodleaf`,
//! `errors`) and
//! only converts.

mod arrays;
mod circle;
mod components;
mod ellipse;
mod errors;
mod geometry;
mod measurement;
mod neighbours;
mod noise;
mod outliers;
mod scanning;
mod tape;
mod twigs;
mod woodleaf;

use pyo3::prelude::*;

// Each slice allocates a few megabytes of rasters; the system allocator hands
// those out as fresh mmaps, whose page faults serialise the threads of a
// batch. mimalloc keeps and reuses the memory.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Runs `work` with the GIL released, then gives the memory it freed on
/// this thread back to the system.
///
/// mimalloc returns freed pages to the system only later, from its own
/// allocations on the same thread, and the Python thread that called a
/// whole-cloud function makes few: without this, the noise filter's grid
/// of a 5.75 M-point plot stayed resident for the rest of the run (250 MB,
/// the pipeline's peak 1,000 MB instead of 770). Once per call, not per
/// slice, so it costs nothing measurable.
pub(crate) fn detach_and_release<T: Send>(py: Python<'_>, work: impl FnOnce() -> T + Send) -> T {
    py.detach(|| {
        let out = work();
        // SAFETY: mi_collect only walks this thread's own mimalloc heap.
        unsafe { libmimalloc_sys::mi_collect(true) };
        out
    })
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(tape::measure_slices, m)?)?;
    m.add_function(wrap_pyfunction!(tape::default_params, m)?)?;
    m.add_function(wrap_pyfunction!(components::components, m)?)?;
    m.add_function(wrap_pyfunction!(circle::fit_circle_geometric, m)?)?;
    m.add_function(wrap_pyfunction!(geometry::convex_hull, m)?)?;
    m.add_function(wrap_pyfunction!(ellipse::ellipse_foot, m)?)?;
    m.add_function(wrap_pyfunction!(ellipse::fit_ellipse_geometric, m)?)?;
    m.add_function(wrap_pyfunction!(noise::fit_surfaces, m)?)?;
    m.add_function(wrap_pyfunction!(neighbours::points_within, m)?)?;
    m.add_function(wrap_pyfunction!(outliers::mean_neighbour_distances, m)?)?;
    m.add_function(wrap_pyfunction!(scanning::scan, m)?)?;
    m.add_function(wrap_pyfunction!(twigs::tube_cover, m)?)?;
    m.add_function(wrap_pyfunction!(woodleaf::eigen_features, m)?)?;
    m.add_function(wrap_pyfunction!(woodleaf::majority_vote, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("MAX_EXTENT_M", vdt::slice::MAX_EXTENT_M)?;
    Ok(())
}
