//! Circles: the geometric circle fit, the reference method the paper
//! compares the tape with, and the centre and radius of every piece the
//! slicing stage tracks along a stem or branch.
//!
//! The fit minimises the orthogonal distances of the points to the circle,
//! `|p - c| - r`, which an algebraic fit only approximates (it favours
//! small circles on short arcs). A plot tracks thousands of pieces one at a
//! time, so each fit must cost microseconds, not the millisecond of a
//! general-purpose solver's setup. All lengths are metres.
//!
//! ```
//! use vdt::circle::fit_geometric;
//! // A third of a 15 cm circle centred at (2, -1), from a rough start.
//! let pts: Vec<[f64; 2]> = (0..50)
//!     .map(|i| {
//!         let t = i as f64 / 50.0 * 2.1;
//!         [2.0 + 0.15 * t.cos(), -1.0 + 0.15 * t.sin()]
//!     })
//!     .collect();
//! let fit = fit_geometric(&pts, [2.05, -0.97, 0.1], 100).unwrap();
//! assert!(fit.converged);
//! assert!((fit.centre[0] - 2.0).abs() < 1e-9 && (fit.centre[1] + 1.0).abs() < 1e-9);
//! assert!((fit.radius - 0.15).abs() < 1e-9);
//! ```

use crate::error::{invalid, Result};
use crate::least_squares::{check_points, levenberg_marquardt, Loss};

/// What [`fit_geometric`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CircleFit {
    /// Centre, in the frame of the points given (m).
    pub centre: [f64; 2],
    /// Radius (m), not negative.
    pub radius: f64,
    /// Residual evaluations used.
    pub evaluations: usize,
    /// Whether a tolerance was met before the cap on evaluations.
    pub converged: bool,
}

/// The circle that minimises the squared orthogonal distances of `points`
/// to it, from `start = [cx, cy, r]`, in at most `max_evaluations`
/// evaluations of the residuals (Levenberg-Marquardt,
/// [`levenberg_marquardt`]). The work is done about the points' mean, so
/// georeferenced coordinates keep their precision.
///
/// # Errors
/// Fewer than 3 points, a non-finite coordinate or start, no evaluation
/// allowed, or a fit that diverged.
pub fn fit_geometric(points: &[[f64; 2]], start: [f64; 3], max_evaluations: usize) -> Result<CircleFit> {
    check_points(points, 3, "a circle")?;
    if start.iter().any(|x| !x.is_finite()) {
        return Err(invalid(format!("the start must be finite, got {start:?}")));
    }
    if max_evaluations == 0 {
        return Err(invalid("max_evaluations must be at least 1"));
    }
    let n = points.len();
    let (sx, sy) = points.iter().fold((0.0, 0.0), |s, p| (s.0 + p[0], s.1 + p[1]));
    let mean = [sx / n as f64, sy / n as f64];
    let local: Vec<[f64; 2]> = points.iter().map(|p| [p[0] - mean[0], p[1] - mean[1]]).collect();
    let residuals = |p: &[f64; 3], r: &mut [f64], jac: &mut [[f64; 3]]| {
        for (k, q) in local.iter().enumerate() {
            let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
            let d = dx.hypot(dy);
            r[k] = d - p[2];
            // a point on the centre: any direction is a subgradient
            let d = if d == 0.0 { 1.0 } else { d };
            jac[k] = [-dx / d, -dy / d, -1.0];
        }
    };
    let fit = levenberg_marquardt(
        n,
        [start[0] - mean[0], start[1] - mean[1], start[2]],
        Loss::Linear,
        None,
        0.0,
        max_evaluations,
        residuals,
        |_: &mut [f64; 3]| {},
    );
    let [cx, cy, r] = fit.params;
    if !(cx.is_finite() && cy.is_finite() && r.is_finite()) {
        return Err(invalid("the geometric circle fit diverged (points on a line?)"));
    }
    Ok(CircleFit {
        centre: [cx + mean[0], cy + mean[1]],
        radius: r.abs(),
        evaluations: fit.evaluations,
        converged: fit.converged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noisy_arc_gives_the_least_squares_circle() {
        // at the minimum the mean residual is zero and the residuals are
        // orthogonal to the Jacobian's columns
        let pts: Vec<[f64; 2]> = (0..80)
            .map(|i| {
                let t = i as f64 / 80.0 * 3.0;
                let e = 0.003 * ((i * 7919 % 13) as f64 / 13.0 - 0.5);
                [1e5 + (0.2 + e) * t.cos(), 4e6 + (0.2 + e) * t.sin()]
            })
            .collect();
        let fit = fit_geometric(&pts, [1e5 + 0.03, 4e6 - 0.02, 0.15], 100).unwrap();
        assert!(fit.converged);
        assert!((fit.radius - 0.2).abs() < 2e-3, "{fit:?}");
        let (mut g0, mut g1, mut g2) = (0.0, 0.0, 0.0);
        for p in &pts {
            let (dx, dy) = (p[0] - fit.centre[0], p[1] - fit.centre[1]);
            let d = dx.hypot(dy);
            let r = d - fit.radius;
            g0 += r * dx / d;
            g1 += r * dy / d;
            g2 += r;
        }
        // to the rounding of a centre 4e6 m out (about 5e-10 m a point)
        assert!(g0.abs() < 1e-7 && g1.abs() < 1e-7 && g2.abs() < 1e-7, "{g0} {g1} {g2}");
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        assert!(fit_geometric(&[[0.0, 0.0], [1.0, 0.0]], [0.0, 0.0, 1.0], 100).is_err());
        assert!(fit_geometric(&[[0.0, 0.0], [1.0, 0.0], [f64::NAN, 1.0]], [0.0, 0.0, 1.0], 100).is_err());
        assert!(fit_geometric(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], [f64::INFINITY, 0.0, 1.0], 100).is_err());
        assert!(fit_geometric(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], [0.0, 0.0, 1.0], 0).is_err());
        // points on a line: no circle, but no panic either
        let line: Vec<[f64; 2]> = (0..10).map(|i| [i as f64, 0.0]).collect();
        let _ = fit_geometric(&line, [5.0, 1.0, 1.0], 100);
    }
}
