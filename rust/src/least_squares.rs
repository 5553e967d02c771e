//! Small nonlinear least squares: the Levenberg-Marquardt solver behind the
//! geometric fits of circles ([`crate::circle`]) and ellipses
//! ([`crate::ellipse`]), with the robust losses of
//! `scipy.optimize.least_squares`.
//!
//! A fit has a handful of parameters and tens to thousands of residuals, and
//! runs thousands of times per plot, so the normal equations are formed and
//! solved directly (Cholesky) rather than by a QR of the Jacobian.
//!
//! ```
//! use vdt::least_squares::{levenberg_marquardt, Loss};
//! // The line y = a x + b through three points: residuals a x + b - y.
//! let pts = [[0.0, 1.0], [1.0, 3.0], [2.0, 5.0]];
//! let fit = levenberg_marquardt(
//!     pts.len(),
//!     [0.0, 0.0],
//!     Loss::Linear,
//!     None,
//!     0.0,
//!     100,
//!     |p: &[f64; 2], r: &mut [f64], jac: &mut [[f64; 2]]| {
//!         for (k, q) in pts.iter().enumerate() {
//!             r[k] = p[0] * q[0] + p[1] - q[1];
//!             jac[k] = [q[0], 1.0];
//!         }
//!     },
//!     |_: &mut [f64; 2]| {},
//! );
//! assert!(fit.converged);
//! assert!((fit.params[0] - 2.0).abs() < 1e-9 && (fit.params[1] - 1.0).abs() < 1e-9);
//! ```

use crate::error::{invalid, Result};
use crate::noise::median;

/// Relative tolerance on the parameters and on the cost: the fits are
/// cheap, so they are taken to float64 rounding.
const TOL: f64 = 1e-12;

/// The loss of a geometric fit: how a point's residual `r` counts, through
/// `rho(z)` with `z = (r / f_scale)²` (the definitions of
/// `scipy.optimize.least_squares`). `Linear` is least squares; the others
/// weigh points far off the curve less, so stray points pull less.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Loss {
    /// `rho(z) = z`.
    Linear,
    /// `rho(z) = 2 (sqrt(1 + z) - 1)`.
    SoftL1,
    /// `rho(z) = z` up to 1, then `2 sqrt(z) - 1`.
    Huber,
    /// `rho(z) = ln(1 + z)`.
    Cauchy,
    /// `rho(z) = arctan(z)`.
    Arctan,
}

impl Loss {
    /// The loss named as in `scipy.optimize.least_squares`, if it is one of these.
    pub fn from_name(name: &str) -> Option<Loss> {
        Some(match name {
            "linear" => Loss::Linear,
            "soft_l1" => Loss::SoftL1,
            "huber" => Loss::Huber,
            "cauchy" => Loss::Cauchy,
            "arctan" => Loss::Arctan,
            _ => return None,
        })
    }

    fn rho(self, z: f64) -> f64 {
        match self {
            Loss::Linear => z,
            Loss::SoftL1 => 2.0 * ((1.0 + z).sqrt() - 1.0),
            Loss::Huber => {
                if z <= 1.0 {
                    z
                } else {
                    2.0 * z.sqrt() - 1.0
                }
            }
            Loss::Cauchy => z.ln_1p(),
            Loss::Arctan => z.atan(),
        }
    }

    /// `rho'(z)`: the weight of a point in the reweighted normal equations.
    fn weight(self, z: f64) -> f64 {
        match self {
            Loss::Linear => 1.0,
            Loss::SoftL1 => 1.0 / (1.0 + z).sqrt(),
            Loss::Huber => {
                if z <= 1.0 {
                    1.0
                } else {
                    1.0 / z.sqrt()
                }
            }
            Loss::Cauchy => 1.0 / (1.0 + z),
            Loss::Arctan => 1.0 / (1.0 + z * z),
        }
    }
}

/// The checks of a geometric fit's points: at least `min` of them (a
/// `shape` fit needs as many), all finite.
pub(crate) fn check_points(points: &[[f64; 2]], min: usize, shape: &str) -> Result<()> {
    if points.len() < min {
        return Err(invalid(format!(
            "{shape} fit needs at least {min} points, got {}",
            points.len()
        )));
    }
    if points.iter().any(|p| !(p[0].is_finite() && p[1].is_finite())) {
        return Err(invalid(
            "the points hold NaN or inf coordinates; drop them before fitting",
        ));
    }
    Ok(())
}

/// What [`levenberg_marquardt`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solution<const P: usize> {
    /// The parameters at the minimum found.
    pub params: [f64; P],
    /// Residual evaluations used.
    pub evaluations: usize,
    /// Whether a tolerance was met before the cap on evaluations.
    pub converged: bool,
    /// The soft threshold of the loss used; 1 for `Loss::Linear`.
    pub f_scale: f64,
}

fn cost(loss: Loss, f: f64, r: &[f64]) -> f64 {
    r.iter().map(|&x| f * f * loss.rho((x / f) * (x / f))).sum::<f64>()
}

/// Solves the `P x P` symmetric positive definite system `m x = rhs` by
/// Cholesky; `None` if `m` is not positive definite.
fn solve<const P: usize>(m: &[[f64; P]; P], rhs: &[f64; P]) -> Option<[f64; P]> {
    let mut l = [[0.0f64; P]; P];
    for i in 0..P {
        for j in 0..=i {
            let s = m[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>();
            if i == j {
                if s.is_nan() || s <= 0.0 {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    let mut y = [0.0f64; P];
    for i in 0..P {
        let s = rhs[i] - (0..i).map(|k| l[i][k] * y[k]).sum::<f64>();
        y[i] = s / l[i][i];
    }
    let mut x = [0.0f64; P];
    for i in (0..P).rev() {
        let s = y[i] - (i + 1..P).map(|k| l[k][i] * x[k]).sum::<f64>();
        x[i] = s / l[i][i];
    }
    Some(x)
}

/// The parameters that minimise the sum over `n` residuals of `loss`
/// applied to them, from `start`.
///
/// Levenberg-Marquardt with the normal equations scaled by their own
/// diagonal; a robust loss enters through its weights `rho'` (iteratively
/// reweighted), which leaves the minimum the same. `residuals(p, r, jac)`
/// fills the `n` residuals at `p` and their Jacobian rows; `project` puts a
/// trial step back into the feasible set (e.g. semi-axes kept positive).
/// `f_scale` is the loss's soft threshold; `None` takes 1.4826 times the
/// median absolute deviation of the starting residuals, at least `f_floor`.
/// Stops when a step or the cost's gain is below `1e-12` relative, when no
/// step lowers the cost (both converged), or after `max_evaluations`
/// evaluations of the residuals (not converged).
#[allow(clippy::too_many_arguments)]
pub fn levenberg_marquardt<const P: usize>(
    n: usize,
    start: [f64; P],
    loss: Loss,
    f_scale: Option<f64>,
    f_floor: f64,
    max_evaluations: usize,
    mut residuals: impl FnMut(&[f64; P], &mut [f64], &mut [[f64; P]]),
    project: impl Fn(&mut [f64; P]),
) -> Solution<P> {
    let mut p = start;
    let mut r = vec![0.0; n];
    let mut jac = vec![[0.0; P]; n];
    residuals(&p, &mut r, &mut jac);
    let mut evaluations = 1;
    let f = match (loss, f_scale) {
        (Loss::Linear, _) => 1.0,
        (_, Some(f)) => f,
        (_, None) => {
            let mut s = r.clone();
            let med = median(&mut s);
            let mut dev: Vec<f64> = r.iter().map(|x| (x - med).abs()).collect();
            (1.4826 * median(&mut dev)).max(f_floor)
        }
    };
    let mut c = cost(loss, f, &r);
    let mut lambda = 1e-3;
    let mut converged = false;
    let mut trial = vec![0.0; n];
    let mut trial_jac = vec![[0.0; P]; n];
    'outer: while evaluations < max_evaluations {
        // reweighted normal equations
        let mut m = [[0.0f64; P]; P];
        let mut g = [0.0f64; P];
        for (row, &res) in jac.iter().zip(&r) {
            let w = loss.weight((res / f) * (res / f));
            for i in 0..P {
                g[i] += w * row[i] * res;
                for j in 0..P {
                    m[i][j] += w * row[i] * row[j];
                }
            }
        }
        if c == 0.0 || g.iter().all(|&x| x == 0.0) {
            converged = true; // every residual zero: nothing to improve
            break;
        }
        loop {
            let mut damped = m;
            for (i, row) in damped.iter_mut().enumerate() {
                row[i] += lambda * m[i][i].max(1e-300);
            }
            let Some(step) = solve(&damped, &g.map(|x| -x)) else {
                lambda *= 10.0;
                if lambda > 1e16 {
                    break 'outer;
                }
                continue;
            };
            let mut q = p;
            for i in 0..P {
                q[i] += step[i];
            }
            project(&mut q);
            residuals(&q, &mut trial, &mut trial_jac);
            evaluations += 1;
            let cq = cost(loss, f, &trial);
            if cq.is_finite() && cq < c {
                let moved = (0..P).map(|i| (q[i] - p[i]) * (q[i] - p[i])).sum::<f64>().sqrt();
                let size = p.iter().map(|x| x * x).sum::<f64>().sqrt();
                let small_step = moved <= TOL * (TOL + size);
                let small_gain = c - cq <= TOL * c;
                p = q;
                c = cq;
                std::mem::swap(&mut r, &mut trial);
                std::mem::swap(&mut jac, &mut trial_jac);
                lambda = (lambda * 0.1).max(1e-15);
                if small_step || small_gain {
                    converged = true;
                    break 'outer;
                }
                break;
            }
            lambda *= 10.0;
            if lambda > 1e16 {
                converged = true; // no step lowers the cost: a minimum to rounding
                break 'outer;
            }
            if evaluations >= max_evaluations {
                break 'outer;
            }
        }
    }
    Solution {
        params: p,
        evaluations,
        converged,
        f_scale: f,
    }
}
