//! Range noise on a slice: local surface fits that estimate the noise and
//! denoise the points along their normals (see `vdt.noise` in Python for
//! how the tape uses them).
//!
//! Around each point, its `k` nearest neighbours are fitted by a weighted
//! quadratic in the frame of their principal axes; the point moves onto the
//! fit along the local normal. The residual of a fit that includes its own
//! point is smaller than the noise by a factor known from the fit's hat
//! matrix, so residuals are scaled back by it and their clipped standard
//! deviation is an unbiased noise estimate. A first pass with a wide window
//! on a subset of points gives a rough sigma; the second uses
//! [`WINDOW_SIGMAS`] sigmas. Points farther than [`OUTLIER_SIGMAS`] sigmas
//! from their fit are strays (twigs, mixed pixels) whose fit extrapolates:
//! they go to the denoised place of their nearest regular point.

use crate::geometry::bounding_box;
use crate::neighbours::Grid;

/// Fewest and most neighbours in a local fit.
pub const MIN_NEIGHBOURS: usize = 12;
/// Most neighbours in a local fit.
pub const MAX_NEIGHBOURS: usize = 160;
/// Smallest fit window (m); at least four mean point spacings along the outline, too.
pub const MIN_WINDOW: f64 = 0.008;
/// Largest fit window, as a fraction of the slice's extent.
pub const MAX_WINDOW_FRACTION: f64 = 0.25;
/// Fit window in noise sigmas: wide enough to average the noise across the
/// surface, narrow enough to follow its shape.
pub const WINDOW_SIGMAS: f64 = 6.0;
/// A point farther than this many sigmas (and a quarter window) from its fit is a stray.
pub const OUTLIER_SIGMAS: f64 = 4.0;
/// Points at which the first, rough noise estimate is taken.
pub const SIGMA_PROBES: usize = 300;

/// The local surface fit of a slice (metres).
#[derive(Debug, Clone, PartialEq)]
pub struct SurfaceFit {
    /// Each point moved onto its local fit.
    pub points: Vec<[f64; 2]>,
    /// Unit normal of the local fit at each point.
    pub normals: Vec<[f64; 2]>,
    /// Residual of each point from its fit, scaled to the noise's variance.
    pub residuals: Vec<f64>,
    /// The noise: robust standard deviation of the residuals.
    pub sigma: f64,
    /// Width of the fits' Gaussian weights.
    pub window: f64,
}

/// One local fit at `xy[i]`: (projected point, unit normal, scaled residual).
fn local_fit(xy: &[[f64; 2]], nb: &[(f64, usize)], i: usize, window: f64) -> ([f64; 2], [f64; 2], f64) {
    let k = nb.len() as f64;
    let (mut cx, mut cy) = (0.0, 0.0);
    for &(_, n) in nb {
        cx += xy[n][0];
        cy += xy[n][1];
    }
    cx /= k;
    cy /= k;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for &(_, n) in nb {
        let (dx, dy) = (xy[n][0] - cx, xy[n][1] - cy);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    // Principal axis of the neighbourhood: the tangent; across it, the normal.
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let t = [angle.cos(), angle.sin()];
    let nrm = [-t[1], t[0]];
    // The design matrix in units of the weights' width keeps it well
    // conditioned (x^2 in metres is tiny beside 1); the hat matrix does not
    // depend on the units.
    let h = window / 2.0;
    let mut m = [[0.0f64; 3]; 3];
    let mut rhs = [0.0f64; 3];
    let mut rows: Vec<([f64; 3], f64)> = Vec::with_capacity(nb.len());
    for &(_, n) in nb {
        let (dx, dy) = (xy[n][0] - cx, xy[n][1] - cy);
        let u = (dx * t[0] + dy * t[1]) / h;
        let y = dx * nrm[0] + dy * nrm[1];
        let w = (-0.5 * u * u).exp();
        let a = [1.0, u, u * u];
        for r in 0..3 {
            for c in 0..3 {
                m[r][c] += w * a[r] * a[c];
            }
            rhs[r] += w * a[r] * y;
        }
        rows.push((a, w));
    }
    for (r, row) in m.iter_mut().enumerate() {
        row[r] += 1e-18;
    }
    let inv = invert3(&m);
    let coef = mul3(&inv, &rhs);
    let (dx, dy) = (xy[i][0] - cx, xy[i][1] - cy);
    let xi = dx * t[0] + dy * t[1];
    let ui = xi / h;
    let yi = dx * nrm[0] + dy * nrm[1];
    let yf = coef[0] + coef[1] * ui + coef[2] * ui * ui;
    // Hat-matrix row of the point itself (its own neighbour 0):
    // var(residual) = sigma^2 * sum_j (delta_0j - H_0j)^2.
    let a0 = [1.0, ui, ui * ui];
    let g = mul3(&inv, &a0);
    let mut shrink2 = 0.0;
    for (j, (a, w)) in rows.iter().enumerate() {
        let h = (g[0] * a[0] + g[1] * a[1] + g[2] * a[2]) * w - if j == 0 { 1.0 } else { 0.0 };
        shrink2 += h * h;
    }
    let slope = (coef[1] + 2.0 * coef[2] * ui) / h;
    // The normal of the fitted curve at the point, not of the chord.
    let mut normal = [nrm[0] - slope * t[0], nrm[1] - slope * t[1]];
    let len = normal[0].hypot(normal[1]);
    normal = [normal[0] / len, normal[1] / len];
    let proj = [cx + t[0] * xi + nrm[0] * yf, cy + t[1] * xi + nrm[1] * yf];
    (proj, normal, (yi - yf) / shrink2.max(1e-12).sqrt())
}

fn invert3(m: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    let d = 1.0 / det;
    [
        [
            (m[1][1] * m[2][2] - m[1][2] * m[2][1]) * d,
            (m[0][2] * m[2][1] - m[0][1] * m[2][2]) * d,
            (m[0][1] * m[1][2] - m[0][2] * m[1][1]) * d,
        ],
        [
            (m[1][2] * m[2][0] - m[1][0] * m[2][2]) * d,
            (m[0][0] * m[2][2] - m[0][2] * m[2][0]) * d,
            (m[0][2] * m[1][0] - m[0][0] * m[1][2]) * d,
        ],
        [
            (m[1][0] * m[2][1] - m[1][1] * m[2][0]) * d,
            (m[0][1] * m[2][0] - m[0][0] * m[2][1]) * d,
            (m[0][0] * m[1][1] - m[0][1] * m[1][0]) * d,
        ],
    ]
}

fn mul3(m: &[[f64; 3]; 3], v: &[f64; 3]) -> [f64; 3] {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

/// The median of `v` (sorted in place); the mean of the middle two for an
/// even count.
pub(crate) fn median(v: &mut [f64]) -> f64 {
    let n = v.len();
    v.sort_by(f64::total_cmp);
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Standard deviation of the values within 3 robust sigmas (MAD) of their
/// median, rescaled for the clipping: as robust as the MAD, nearly as
/// efficient as the plain standard deviation.
pub fn robust_sigma(r: &[f64]) -> f64 {
    if r.is_empty() {
        return 0.0;
    }
    let med = median(&mut r.to_vec());
    let mad = 1.4826 * median(&mut r.iter().map(|x| (x - med).abs()).collect::<Vec<_>>());
    if mad == 0.0 {
        return 0.0;
    }
    let kept: Vec<f64> = r.iter().copied().filter(|x| (x - med).abs() < 3.0 * mad).collect();
    let mean = kept.iter().sum::<f64>() / kept.len() as f64;
    let var = kept.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / kept.len() as f64;
    // A Gaussian cut at +-3 sigma keeps 97.3 % of its variance.
    (var / 0.97334).sqrt()
}

fn neighbours_for(window: f64, n: usize, extent: f64) -> usize {
    // Points within +-window/2 of the surface along an outline of about pi * extent.
    let k = (n as f64 * 1.5 * window / (std::f64::consts::PI * extent)).ceil() as usize;
    k.clamp(MIN_NEIGHBOURS, MAX_NEIGHBOURS.min(n))
}

/// Fits the slice's surface locally and estimates its noise (points in metres, finite).
///
/// ```
/// let xy: Vec<[f64; 2]> = (0..1000).map(|i| {
///     let t = i as f64 / 1000.0 * std::f64::consts::TAU;
///     let r = 0.15 + if i % 2 == 0 { 0.002 } else { -0.002 };
///     [r * t.cos(), r * t.sin()]
/// }).collect();
/// let fit = vdt::noise::fit_surface(&xy);
/// assert!((fit.sigma - 0.002).abs() < 0.0005);
/// assert!(fit.points.iter().all(|p| (p[0].hypot(p[1]) - 0.15).abs() < 0.001));
/// ```
pub fn fit_surface(xy: &[[f64; 2]]) -> SurfaceFit {
    let n = xy.len();
    if n < MIN_NEIGHBOURS {
        return SurfaceFit {
            points: xy.to_vec(),
            normals: vec![[0.0; 2]; n],
            residuals: vec![0.0; n],
            sigma: 0.0,
            window: 0.0,
        };
    }
    let b = bounding_box(xy);
    let extent = (b[2] - b[0]).max(b[3] - b[1]);
    // Bins about half a neighbourhood wide along an outline of ~pi * extent:
    // a query then looks at a few bins only.
    let spacing = std::f64::consts::PI * extent / n as f64;
    let mut nb = Vec::new();
    // On a sparse slice a window of a few millimetres would hold the point
    // alone: the fit needs several of its neighbours under its weights.
    let min_window = MIN_WINDOW.max(4.0 * spacing);
    // First pass, wide window, for a rough sigma only: a spread-out subset is enough.
    let mut window = (extent / 8.0).max(min_window);
    let k = neighbours_for(window, n, extent);
    let grid = Grid::new(xy, 0.25 * k as f64 * spacing);
    let step = (n / SIGMA_PROBES).max(1);
    let res: Vec<f64> = (0..n)
        .step_by(step)
        .map(|i| {
            grid.nearest(&xy[i], k, &mut nb);
            local_fit(xy, &nb, i, window).2
        })
        .collect();
    window = (WINDOW_SIGMAS * robust_sigma(&res)).clamp(min_window, (MAX_WINDOW_FRACTION * extent).max(min_window));
    let k = neighbours_for(window, n, extent);
    let grid = Grid::new(xy, 0.25 * k as f64 * spacing);
    let mut points = Vec::with_capacity(n);
    let mut normals = Vec::with_capacity(n);
    let mut residuals = Vec::with_capacity(n);
    for i in 0..n {
        grid.nearest(&xy[i], k, &mut nb);
        let (p, nrm, r) = local_fit(xy, &nb, i, window);
        points.push(p);
        normals.push(nrm);
        residuals.push(r);
    }
    let sigma = robust_sigma(&residuals);
    let limit = (OUTLIER_SIGMAS * sigma).max(0.25 * window);
    let stray: Vec<bool> = (0..n)
        .map(|i| {
            // a NaN moves nowhere sensible: stray too
            let moved = (points[i][0] - xy[i][0]).hypot(points[i][1] - xy[i][1]);
            moved.is_nan() || moved > limit
        })
        .collect();
    let regular: Vec<usize> = (0..n).filter(|&i| !stray[i]).collect();
    if !regular.is_empty() && regular.len() < n {
        for i in (0..n).filter(|&i| stray[i]) {
            let j = *regular
                .iter()
                .min_by(|&&a, &&b| {
                    let da = (xy[a][0] - xy[i][0]).powi(2) + (xy[a][1] - xy[i][1]).powi(2);
                    let db = (xy[b][0] - xy[i][0]).powi(2) + (xy[b][1] - xy[i][1]).powi(2);
                    da.total_cmp(&db)
                })
                .expect("a regular point");
            points[i] = points[j];
            normals[i] = normals[j];
        }
    }
    SurfaceFit {
        points,
        normals,
        residuals,
        sigma,
        window,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_local_fit_reproduces_a_tilted_parabola() {
        let (c, sn) = (0.6f64.cos(), 0.6f64.sin());
        let pts: Vec<[f64; 2]> = (0..25)
            .map(|i| {
                let x = (i as f64 - 12.0) * 0.004;
                let y = 3.0 * x * x;
                [1.0 + c * x - sn * y, 2.0 + sn * x + c * y]
            })
            .collect();
        let grid = Grid::new(&pts, 0.01);
        let mut nb = Vec::new();
        // (A quadratic in the neighbours' principal frame follows a tilted
        // parabola closely but not exactly: micrometres at the ends.)
        for i in [0usize, 5, 12, 20] {
            grid.nearest(&pts[i], 15, &mut nb);
            let (p, _, _) = local_fit(&pts, &nb, i, 0.05);
            let off = (p[0] - pts[i][0]).hypot(p[1] - pts[i][1]);
            assert!(off < if i == 12 { 1e-7 } else { 5e-5 }, "{i}: moved {off}");
        }
    }
}
