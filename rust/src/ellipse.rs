//! Ellipses of the amelioration stage: the exact closest point of an ellipse
//! to a point, and the geometric fit of an ellipse to a slice's points.
//!
//! Occluded slices get their gaps filled along a fitted ellipse. The fit that
//! holds up on a short arc minimises the true (orthogonal) distances of the
//! points to the curve, which needs each point's closest point on the
//! ellipse: the root of a one-dimensional equation, found here exactly.
//! Both run thousands of times per plot, which is why they live in the core.
//! All lengths are metres.
//!
//! ```
//! use vdt::ellipse::{fit_geometric, foot_point, Loss};
//! // A point 0.1 m outside the end of the major axis of a 0.2 x 0.1 m ellipse.
//! let [d, fu, fv] = foot_point(0.3, 0.0, 0.2, 0.1);
//! assert!((d - 0.1).abs() < 1e-15 && (fu - 0.2).abs() < 1e-15 && fv == 0.0);
//! // A quarter of an ellipse centred at (1, 2), turned by 0.4 rad.
//! let pts: Vec<[f64; 2]> = (0..200)
//!     .map(|i| {
//!         let t = i as f64 / 200.0 * std::f64::consts::FRAC_PI_2;
//!         let (u, v) = (0.2 * t.cos(), 0.1 * t.sin());
//!         [1.0 + 0.4f64.cos() * u - 0.4f64.sin() * v, 2.0 + 0.4f64.sin() * u + 0.4f64.cos() * v]
//!     })
//!     .collect();
//! let fit = fit_geometric(&pts, [1.01, 1.99, 0.18, 0.11, 0.3], Loss::Linear, None).unwrap();
//! let [cx, cy, a, b, angle] = fit.params;
//! assert!((cx - 1.0).abs() < 1e-9 && (cy - 2.0).abs() < 1e-9);
//! assert!((a - 0.2).abs() < 1e-9 && (b - 0.1).abs() < 1e-9 && (angle - 0.4).abs() < 1e-9);
//! ```

use crate::error::{invalid, Result};
pub use crate::least_squares::Loss;
use crate::least_squares::{check_points, levenberg_marquardt};

/// Cap on the root finder's steps. The safeguarded Halley iteration stops at
/// float64 rounding in 3 to 5 steps for most points and about 40 for the
/// worst (a root decades from the start, near the major axis); the cap is
/// only a bound.
const MAX_ROOT_STEPS: usize = 200;

/// Cap on residual evaluations of one fit.
pub const MAX_EVALUATIONS: usize = 1000;

/// Exact closest point of the axis-aligned ellipse `x²/a² + y²/b² = 1`
/// (`a >= b > 0`) to the point `(u, v)`: `[distance, foot_u, foot_v]`, the
/// distance unsigned.
///
/// By symmetry the work is done in the first quadrant. There the closest
/// point is `(r0 y0 / (s + r0), y1 / (s + 1))` with `r0 = (a/b)²` and `s`
/// the unique root, in `s > -1`, of the Lagrange condition
/// `G(s) = (r0 z0 / (s + r0))² + (z1 / (s + 1))² - 1` (`z = y / axes`).
/// `G` is convex and decreasing there and `[z1 - 1, max(0, |(r0 z0, z1)| - 1)]`
/// brackets the root, so Halley's iteration, falling back to geometric
/// bisection of the bracket whenever a step would leave it, always
/// converges; `t = s + 1` is the variable iterated. (The formulation in `s`
/// is D. Eberly's, *Distance from a Point to an Ellipse, an Ellipsoid, or a
/// Hyperellipsoid*, Geometric Tools, 2013; the iteration is our own.) On the
/// major axis the condition degenerates: the closest point is off the axis
/// for points inside the evolute's cusp, else the vertex.
///
/// ```
/// // On the minor axis, inside: the closest point is the co-vertex.
/// let [d, fu, fv] = vdt::ellipse::foot_point(0.0, -0.04, 0.2, 0.1);
/// assert!((d - 0.06).abs() < 1e-15 && fu == 0.0 && (fv + 0.1).abs() < 1e-15);
/// ```
pub fn foot_point(u: f64, v: f64, a: f64, b: f64) -> [f64; 3] {
    // Offsets below 1e-100 b change no distance a float64 can hold, but their
    // squares would underflow in the iteration: they are taken as zero.
    let clean = |y: f64| if y.abs() < 1e-100 * b { 0.0 } else { y.abs() };
    let (y0, y1) = (clean(u), clean(v));
    let r0 = (a / b) * (a / b);
    let rm1 = r0 - 1.0;
    let (x0, x1) = if y1 > 0.0 {
        let (z0, z1) = (y0 / a, y1 / b);
        let n0 = r0 * z0;
        let g = z0 * z0 + z1 * z1 - 1.0;
        let mut lo = z1;
        let mut hi = if g >= 0.0 { n0.hypot(z1) } else { 1.0 };
        let mut t = 1.0f64.max(lo).min(hi); // s = 0: exact on the curve, close to it nearby
        for _ in 0..MAX_ROOT_STEPS {
            let d0 = t + rm1;
            let q0 = (n0 / d0) * (n0 / d0);
            let q1 = (z1 / t) * (z1 / t);
            let gv = q0 + q1 - 1.0;
            let dg = -2.0 * (q0 / d0 + q1 / t);
            let d2g = 6.0 * (q0 / (d0 * d0) + q1 / (t * t));
            if gv > 0.0 {
                lo = t;
            } else if gv < 0.0 {
                hi = t;
            }
            // Halley's step (cubic convergence); outside the bracket, geometric
            // bisection, which crosses the decades to a root hugging t = 0.
            let mut tn = t - 2.0 * gv * dg / (2.0 * dg * dg - gv * d2g);
            if tn.is_nan() || tn < lo || tn > hi {
                tn = (lo * hi).sqrt();
            }
            if gv == 0.0 {
                tn = t;
            }
            // A step below 1e-10 t leaves an error near 1e-30 t after a
            // cubically converging step; a bisection step that small means
            // the bracket itself is that small.
            let done = gv == 0.0 || (tn - t).abs() <= 1e-10 * t;
            t = tn;
            if done {
                break;
            }
        }
        (r0 * y0 / (t + rm1), y1 / t)
    } else {
        let denom = a * a - b * b;
        let xde = if denom > 0.0 { a * y0 / denom } else { 2.0 };
        if xde < 1.0 {
            (a * xde, b * (1.0 - xde * xde).max(0.0).sqrt())
        } else {
            (a, 0.0)
        }
    };
    [(x0 - y0).hypot(x1 - y1), x0.copysign(u), x1.copysign(v)]
}

/// What [`fit_geometric`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EllipseFit {
    /// `[cx, cy, a, b, angle]` in the frame of the points given: centre,
    /// semi-axes (either may be the larger) and the angle of the `a` axis
    /// from +x (radians, not normalised).
    pub params: [f64; 5],
    /// Residual evaluations used.
    pub evaluations: usize,
    /// Whether a tolerance was met before the cap on evaluations.
    pub converged: bool,
    /// The soft threshold of the loss used (m); 1 for `Loss::Linear`.
    pub f_scale: f64,
}

/// Signed orthogonal distances (negative inside) of `pts` to the ellipse `p`
/// and their Jacobian rows with respect to `p`.
fn residuals(pts: &[[f64; 2]], p: &[f64; 5], r: &mut [f64], jac: &mut [[f64; 5]]) {
    let [cx, cy, a, b, th] = *p;
    let (s, c) = th.sin_cos();
    for (k, q) in pts.iter().enumerate() {
        let (dx, dy) = (q[0] - cx, q[1] - cy);
        let (u, v) = (c * dx + s * dy, -s * dx + c * dy);
        // foot_point wants a >= b: swap the frame when the solver crosses over
        let [d, fu, fv] = if a >= b {
            foot_point(u, v, a, b)
        } else {
            let [d, fv, fu] = foot_point(v, u, b, a);
            [d, fu, fv]
        };
        let inside = (u / a) * (u / a) + (v / b) * (v / b) < 1.0;
        r[k] = if inside { -d } else { d };
        // The derivative of the signed distance to a curve with respect to
        // the curve's parameters is minus the outward normal at the foot
        // point dotted with the foot point's own derivative (the foot's
        // motion along the curve does not change the distance to first order).
        let (mut nu, mut nv) = (fu / (a * a), fv / (b * b));
        let nn = nu.hypot(nv);
        let nn = if nn > 0.0 { nn } else { 1.0 };
        nu /= nn;
        nv /= nn;
        let (nx, ny) = (c * nu - s * nv, s * nu + c * nv);
        jac[k] = [-nx, -ny, -nu * fu / a, -nv * fv / b, -(nu * -fv + nv * fu)];
    }
}

/// The ellipse `[cx, cy, a, b, angle]` that minimises the sum over `points`
/// of `loss` applied to their exact orthogonal distances to it, from `start`.
///
/// Levenberg-Marquardt on the signed distances with their analytic Jacobian,
/// the normal equations scaled by their own diagonal; a robust loss enters
/// through its weights `rho'` (iteratively reweighted), which leaves the
/// minimum the same. The semi-axes are kept at or above `1e-9` of the
/// start's `a`. `f_scale` (m) is the loss's soft threshold; `None` takes
/// 1.4826 times the median absolute deviation of the starting residuals
/// (at least `1e-5` of the start's `a`). The work is done about the points'
/// mean, so georeferenced coordinates keep their precision; the answer is in
/// the frame of the points given.
///
/// # Errors
/// Fewer than 5 points, a non-finite coordinate, start or `f_scale`, a
/// non-positive semi-axis in `start` or `f_scale`, or a fit that diverged.
pub fn fit_geometric(points: &[[f64; 2]], start: [f64; 5], loss: Loss, f_scale: Option<f64>) -> Result<EllipseFit> {
    check_points(points, 5, "an ellipse")?;
    if start.iter().any(|x| !x.is_finite()) || !(start[2] > 0.0 && start[3] > 0.0) {
        return Err(invalid(format!(
            "the start must be finite with positive semi-axes, got {start:?}"
        )));
    }
    if let Some(f) = f_scale {
        if !(f.is_finite() && f > 0.0) {
            return Err(invalid(format!("f_scale must be a positive length in metres, got {f}")));
        }
    }
    let n = points.len();
    let (sx, sy) = points.iter().fold((0.0, 0.0), |s, p| (s.0 + p[0], s.1 + p[1]));
    let mean = [sx / n as f64, sy / n as f64];
    let local: Vec<[f64; 2]> = points.iter().map(|p| [p[0] - mean[0], p[1] - mean[1]]).collect();
    let tiny = 1e-9 * start[2].max(1e-9);
    let mut p = start;
    p[0] -= mean[0];
    p[1] -= mean[1];
    p[2] = p[2].max(2.0 * tiny);
    p[3] = p[3].max(2.0 * tiny);

    let fit = levenberg_marquardt(
        n,
        p,
        loss,
        f_scale,
        1e-5 * p[2],
        MAX_EVALUATIONS,
        |q: &[f64; 5], r: &mut [f64], jac: &mut [[f64; 5]]| residuals(&local, q, r, jac),
        |q: &mut [f64; 5]| {
            q[2] = q[2].max(tiny);
            q[3] = q[3].max(tiny);
        },
    );
    let mut p = fit.params;
    if p.iter().any(|x| !x.is_finite()) {
        return Err(invalid("the geometric ellipse fit diverged; try the paper's fit"));
    }
    p[0] += mean[0];
    p[1] += mean[1];
    Ok(EllipseFit {
        params: p,
        evaluations: fit.evaluations,
        converged: fit.converged,
        f_scale: fit.f_scale,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world(p: [f64; 5], u: f64, v: f64) -> [f64; 2] {
        let (s, c) = p[4].sin_cos();
        [p[0] + c * u - s * v, p[1] + s * u + c * v]
    }

    /// Brute force: the nearest of a million samples of the curve.
    fn brute(u: f64, v: f64, a: f64, b: f64) -> f64 {
        (0..1_000_000)
            .map(|i| {
                let t = i as f64 / 1e6 * std::f64::consts::TAU;
                (a * t.cos() - u).hypot(b * t.sin() - v)
            })
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn foot_point_matches_brute_force_and_lies_on_the_curve() {
        let (a, b) = (0.2, 0.07);
        let pts = [
            (0.0, 0.0),
            (0.1, 0.0),
            (0.19, 1e-9),
            (0.5, 0.3),
            (-0.05, 0.02),
            (0.0, -0.2),
            (0.15, -0.04),
        ];
        for &(u, v) in &pts {
            let [d, fu, fv] = foot_point(u, v, a, b);
            assert!((d - brute(u, v, a, b)).abs() < 1e-6, "({u}, {v}): {d}");
            assert!(((fu / a).powi(2) + (fv / b).powi(2) - 1.0).abs() < 1e-12);
            assert!(((fu - u).hypot(fv - v) - d).abs() < 1e-15);
        }
    }

    #[test]
    fn circle_and_degenerate_offsets() {
        let [d, ..] = foot_point(0.3, 0.4, 0.1, 0.1);
        assert!((d - 0.4).abs() < 1e-15);
        let [d, fu, fv] = foot_point(1e-300, 1e-300, 0.2, 0.1);
        assert!((d - 0.1).abs() < 1e-15 && fu == 0.0 && (fv - 0.1).abs() < 1e-15);
    }

    #[test]
    fn fit_recovers_an_ellipse_from_a_third_of_its_outline() {
        let truth = [3.0, -1.0, 0.15, 0.09, -0.7];
        let pts: Vec<[f64; 2]> = (0..60)
            .map(|i| {
                let t = 0.3 + i as f64 / 60.0 * 2.1;
                world(truth, truth[2] * t.cos(), truth[3] * t.sin())
            })
            .collect();
        let fit = fit_geometric(&pts, [3.02, -0.98, 0.13, 0.1, -0.6], Loss::Linear, None).unwrap();
        assert!(fit.converged);
        for (x, t) in fit.params.iter().zip(truth) {
            assert!((x - t).abs() < 1e-8, "{:?}", fit.params);
        }
    }

    #[test]
    fn robust_loss_resists_stray_points() {
        let truth = [0.0, 0.0, 0.2, 0.1, 0.3];
        let mut pts: Vec<[f64; 2]> = (0..100)
            .map(|i| {
                let t = i as f64 / 100.0 * std::f64::consts::TAU;
                world(truth, truth[2] * t.cos(), truth[3] * t.sin())
            })
            .collect();
        pts.extend([[0.35, 0.3], [0.4, 0.28], [0.38, 0.35]]);
        let start = [0.01, 0.0, 0.21, 0.1, 0.3];
        let plain = fit_geometric(&pts, start, Loss::Linear, None).unwrap();
        let robust = fit_geometric(&pts, start, Loss::SoftL1, Some(0.002)).unwrap();
        let err = |f: &EllipseFit| (f.params[2] - 0.2).abs() + (f.params[3] - 0.1).abs();
        assert!(
            err(&robust) < 0.2 * err(&plain),
            "{:?} {:?}",
            robust.params,
            plain.params
        );
    }

    #[test]
    fn bad_input_is_refused() {
        let pts = [[0.0, 0.0]; 4];
        assert!(fit_geometric(&pts, [0.0, 0.0, 1.0, 1.0, 0.0], Loss::Linear, None).is_err());
        let pts = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [f64::NAN, 0.0], [1.0, 1.0]];
        assert!(fit_geometric(&pts, [0.0, 0.0, 1.0, 1.0, 0.0], Loss::Linear, None).is_err());
        let pts = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [2.0, 0.0], [1.0, 1.0]];
        assert!(fit_geometric(&pts, [0.0, 0.0, -1.0, 1.0, 0.0], Loss::Linear, None).is_err());
        assert!(fit_geometric(&pts, [0.0, 0.0, 1.0, 1.0, 0.0], Loss::Cauchy, Some(0.0)).is_err());
    }
}
