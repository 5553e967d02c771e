//! Binding of the core's `ellipse` module: closest points on an ellipse and
//! the geometric ellipse fit of the amelioration stage.

use numpy::{IntoPyArray, PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use vdt::ellipse::{fit_geometric, foot_point, Loss};

use crate::arrays;
use crate::errors::{to_py, wrong_type, wrong_value};

type Feet<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
);

/// An ellipse `(cx, cy, a, b, angle)`: centre (m), semi-axes (m), rotation (rad).
type EllipseParams = (f64, f64, f64, f64, f64);

/// Exact closest points of the axis-aligned ellipse `x²/a² + y²/b² = 1`
/// (`a >= b > 0`, metres) to the points `(u[i], v[i])` (float64, 1-D,
/// C-contiguous, one length): `(distance, foot_u, foot_v)`, GIL released.
#[pyfunction]
pub fn ellipse_foot<'py>(
    py: Python<'py>,
    u: &Bound<'py, PyAny>,
    v: &Bound<'py, PyAny>,
    a: f64,
    b: f64,
) -> PyResult<Feet<'py>> {
    let cast = |x: &Bound<'py, PyAny>, name: &str| {
        x.cast::<PyArray1<f64>>()
            .map_err(|_| wrong_type(format!("{name} must be a C-contiguous 1-D float64 array")))
            .cloned()
    };
    let (u, v) = (cast(u, "u")?, cast(v, "v")?);
    if !(a.is_finite() && b.is_finite() && a >= b && b > 0.0) {
        return Err(wrong_value(format!(
            "an ellipse needs finite semi-axes a >= b > 0, got a={a}, b={b}"
        )));
    }
    if u.len() != v.len() || !u.is_c_contiguous() || !v.is_c_contiguous() {
        return Err(wrong_value("u and v must be C-contiguous arrays of one length"));
    }
    let (ur, vr) = (u.readonly(), v.readonly());
    let (us, vs) = (ur.as_slice()?, vr.as_slice()?);
    let (d, fu, fv) = py.detach(|| {
        let n = us.len();
        let (mut d, mut fu, mut fv) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
        for (&x, &y) in us.iter().zip(vs) {
            let [di, fi, gi] = foot_point(x, y, a, b);
            d.push(di);
            fu.push(fi);
            fv.push(gi);
        }
        (d, fu, fv)
    });
    Ok((d.into_pyarray(py), fu.into_pyarray(py), fv.into_pyarray(py)))
}

/// The geometric ellipse fit of `points` (float64 `(n, 2)` C-contiguous,
/// metres) from `start = (cx, cy, a, b, angle)`, with `loss` named as in
/// `scipy.optimize.least_squares` and its soft threshold `f_scale` (m, or
/// None for the default). Returns `((cx, cy, a, b, angle), evaluations,
/// converged, f_scale)`.
#[pyfunction]
#[pyo3(signature = (points, start, *, loss = "linear", f_scale = None))]
pub fn fit_ellipse_geometric<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    start: [f64; 5],
    loss: &str,
    f_scale: Option<f64>,
) -> PyResult<(EllipseParams, usize, bool, f64)> {
    let points = arrays::points::<2>(points)?;
    let loss = Loss::from_name(loss).ok_or_else(|| {
        wrong_value(format!(
            "unknown loss {loss:?}; use linear, soft_l1, huber, cauchy or arctan"
        ))
    })?;
    let ro = points.readonly();
    let (pairs, _) = ro.as_slice()?.as_chunks::<2>();
    let fit = py
        .detach(|| fit_geometric(pairs, start, loss, f_scale))
        .map_err(to_py)?;
    let [cx, cy, a, b, th] = fit.params;
    Ok(((cx, cy, a, b, th), fit.evaluations, fit.converged, fit.f_scale))
}
