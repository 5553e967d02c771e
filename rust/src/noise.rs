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

/// Most cells of a [`Grid`]: a few tens of megabytes of bin offsets at most;
/// a wider cloud gets coarser bins.
const MAX_CELLS: f64 = (1u64 << 22) as f64;

/// A uniform grid of points in `D` dimensions for k-nearest-neighbour
/// queries (the one neighbour search of the crate: 2D slices here, 3D
/// clouds in [`crate::woodleaf`]). The points are kept sorted by bin, with
/// the first axis fastest, so a row of bins along it is one run of memory.
pub(crate) struct Grid<const D: usize> {
    /// The points sorted by bin.
    sorted: Vec<[f64; D]>,
    /// Index into the input of each sorted point.
    order: Vec<usize>,
    lo: [f64; D],
    bin: f64,
    /// Rounding allowance (m) when a bin is skipped for being too far.
    slack: f64,
    dims: [usize; D],
    stride: [usize; D],
    /// Bin `b` holds `sorted[start[b]..start[b + 1]]`.
    start: Vec<usize>,
}

/// How far a search still looks: points nearer than `sqrt(r2)` (the radius)
/// and not farther than `sqrt(kth2)` (the k-th nearest found so far).
#[derive(Clone, Copy)]
struct Reach {
    r2: f64,
    kth2: f64,
}

impl Reach {
    fn admits(self, d2: f64) -> bool {
        d2 < self.r2 && d2 <= self.kth2
    }
}

impl<const D: usize> Grid<D> {
    /// A grid of bins about `bin` wide (wider if the cloud would need more
    /// than [`MAX_CELLS`] of them).
    pub(crate) fn new(pts: &[[f64; D]], bin: f64) -> Self {
        let (mut lo, mut hi) = ([0.0; D], [0.0; D]);
        if !pts.is_empty() {
            lo = [f64::INFINITY; D];
            hi = [f64::NEG_INFINITY; D];
            for p in pts {
                for a in 0..D {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
            }
        }
        let widest = (0..D).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
        let mut bin = bin.max(widest / 2048.0).max(1e-12);
        let mut dims = [1usize; D];
        loop {
            for a in 0..D {
                dims[a] = ((hi[a] - lo[a]) / bin) as usize + 1;
            }
            if dims.iter().map(|&d| d as f64).product::<f64>() <= MAX_CELLS {
                break;
            }
            bin *= 1.25;
        }
        let mut stride = [1usize; D];
        for a in 1..D {
            stride[a] = stride[a - 1] * dims[a - 1];
        }
        // A point may sit a few rounding errors outside its bin's bounds.
        let largest = (0..D).map(|a| lo[a].abs().max(hi[a].abs())).fold(0.0, f64::max);
        let slack = 1e-6 * bin + 1e-14 * largest;
        let cells: usize = dims.iter().product();
        let mut g = Grid {
            sorted: Vec::new(),
            order: vec![0; pts.len()],
            lo,
            bin,
            slack,
            dims,
            stride,
            start: vec![0; cells + 1],
        };
        let keys: Vec<usize> = pts.iter().map(|p| g.key(&g.cell(p))).collect();
        for &k in &keys {
            g.start[k + 1] += 1;
        }
        for k in 0..cells {
            g.start[k + 1] += g.start[k];
        }
        let mut fill = g.start.clone();
        for (i, &k) in keys.iter().enumerate() {
            g.order[fill[k]] = i;
            fill[k] += 1;
        }
        g.sorted = g.order.iter().map(|&i| pts[i]).collect();
        g
    }

    /// The mean number of points in the bin of a point.
    pub(crate) fn crowding(&self) -> f64 {
        let sum: f64 = self.start.windows(2).map(|w| ((w[1] - w[0]) as f64).powi(2)).sum();
        sum / self.sorted.len().max(1) as f64
    }

    /// The bin of `p` (clamped to the grid).
    fn cell(&self, p: &[f64; D]) -> [usize; D] {
        let mut c = [0usize; D];
        for a in 0..D {
            c[a] = (((p[a] - self.lo[a]) / self.bin) as usize).min(self.dims[a] - 1);
        }
        c
    }

    fn key(&self, c: &[usize; D]) -> usize {
        (0..D).map(|a| c[a] * self.stride[a]).sum()
    }

    /// Squared distance from `x` to the bins of index `i` along `axis` (at
    /// most the true one).
    fn gap2(&self, axis: usize, i: usize, x: f64) -> f64 {
        let below = self.lo[axis] + i as f64 * self.bin;
        let g = ((below - x).max(x - below - self.bin) - self.slack).max(0.0);
        g * g
    }

    /// Pushes the points of bins `first..=last` (one run along the first
    /// axis) that `reach` admits, as (squared distance, index).
    fn scan(&self, first: usize, last: usize, q: &[f64; D], reach: Reach, out: &mut Vec<(f64, usize)>) {
        let (a, b) = (self.start[first], self.start[last + 1]);
        for (p, &n) in self.sorted[a..b].iter().zip(&self.order[a..b]) {
            let mut d2 = 0.0;
            for ax in 0..D {
                d2 += (p[ax] - q[ax]).powi(2);
            }
            if reach.admits(d2) {
                out.push((d2, n));
            }
        }
    }

    /// Visits the bins at exactly `ring` bins (in the maximum norm) from bin
    /// `c`, skipping those wholly out of `reach`.
    fn visit_ring(&self, c: &[usize; D], ring: usize, q: &[f64; D], reach: Reach, out: &mut Vec<(f64, usize)>) {
        let mut lo = [0usize; D];
        let mut hi = [0usize; D];
        for a in 0..D {
            lo[a] = c[a].saturating_sub(ring);
            hi[a] = (c[a] + ring).min(self.dims[a] - 1);
        }
        // An odometer over the other axes; along the first, a row of the
        // ring is either whole (on a face of the ring) or its two ends.
        let mut at = lo;
        loop {
            let gap2: f64 = (1..D).map(|a| self.gap2(a, at[a], q[a])).sum();
            if reach.admits(gap2) {
                let base: usize = (1..D).map(|a| at[a] * self.stride[a]).sum();
                let near = |i: usize| reach.admits(gap2 + self.gap2(0, i, q[0]));
                let face = ring == 0 || (1..D).any(|a| at[a] + ring == c[a] || at[a] == c[a] + ring);
                if face {
                    let (mut first, mut last) = (lo[0], hi[0]);
                    while first < last && !near(first) {
                        first += 1;
                    }
                    while last > first && !near(last) {
                        last -= 1;
                    }
                    if near(first) {
                        self.scan(base + first, base + last, q, reach, out);
                    }
                } else {
                    for i in [c[0].checked_sub(ring), Some(c[0] + ring).filter(|&i| i < self.dims[0])]
                        .into_iter()
                        .flatten()
                    {
                        if near(i) {
                            self.scan(base + i, base + i, q, reach, out);
                        }
                    }
                }
            }
            let mut a = 1;
            while a < D {
                if at[a] < hi[a] {
                    at[a] += 1;
                    break;
                }
                at[a] = lo[a];
                a += 1;
            }
            if a >= D {
                return;
            }
        }
    }

    /// The `k` nearest points to `q` (as (squared distance, index), nearest
    /// first, ties by index; `q` itself first if it is a point).
    pub(crate) fn nearest(&self, q: &[f64; D], k: usize, out: &mut Vec<(f64, usize)>) {
        self.nearest_within(q, k, f64::INFINITY, out)
    }

    /// As [`Grid::nearest`], among the points nearer than `radius` to `q`
    /// only (fewer than `k` if there are not as many).
    pub(crate) fn nearest_within(&self, q: &[f64; D], k: usize, radius: f64, out: &mut Vec<(f64, usize)>) {
        self.neighbours_within(q, k, radius, out);
        out.sort_unstable_by(by_distance);
    }

    /// As [`Grid::nearest_within`], in no particular order (but always the
    /// same for the same points and query).
    pub(crate) fn neighbours_within(&self, q: &[f64; D], k: usize, radius: f64, out: &mut Vec<(f64, usize)>) {
        out.clear();
        if k == 0 || self.sorted.is_empty() {
            return;
        }
        let mut reach = Reach {
            r2: radius * radius,
            kth2: f64::INFINITY,
        };
        let c = self.cell(q);
        let mut ring = 0usize;
        loop {
            self.visit_ring(&c, ring, q, reach, out);
            // Every point within `seen` of q has been seen.
            let seen = ring as f64 * self.bin;
            let covered = (0..D).all(|a| c[a] <= ring && c[a] + ring >= self.dims[a] - 1);
            if out.len() >= k {
                // The k nearest so far; a later ring can only displace them.
                if out.len() > k {
                    out.select_nth_unstable_by(k - 1, by_distance);
                    out.truncate(k);
                }
                reach.kth2 = out.iter().fold(0.0, |m, &(d2, _)| f64::max(m, d2));
                if covered || seen >= radius || reach.kth2.sqrt() <= seen {
                    return;
                }
            } else if covered || seen >= radius {
                return;
            }
            ring += 1;
        }
    }
}

/// Nearer first; at equal distances, the lower index first.
fn by_distance(a: &(f64, usize), b: &(f64, usize)) -> std::cmp::Ordering {
    a.0.total_cmp(&b.0).then(a.1.cmp(&b.1))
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

    #[test]
    fn grid_neighbours_are_the_nearest() {
        // An uneven cloud: a dense arc and a few far points.
        let mut pts: Vec<[f64; 2]> = (0..40)
            .map(|i| {
                let t = i as f64 * 0.11;
                [0.2 * t.cos(), 0.2 * t.sin()]
            })
            .collect();
        pts.extend([[0.5, 0.5], [-0.3, 0.1], [0.0, -0.4]]);
        for bin in [0.01, 0.05, 0.2, 1.0] {
            let grid = Grid::new(&pts, bin);
            let mut nb = Vec::new();
            for (i, q) in pts.iter().enumerate() {
                grid.nearest(q, 12, &mut nb);
                let mut brute: Vec<(f64, usize)> = pts
                    .iter()
                    .enumerate()
                    .map(|(n, p)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2), n))
                    .collect();
                brute.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                brute.truncate(12);
                assert_eq!(nb, brute, "point {i}, bin {bin}");
            }
        }
    }
}
