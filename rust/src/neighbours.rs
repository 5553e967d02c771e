//! The neighbour search of the crate: a uniform grid of points in `D`
//! dimensions answering k-nearest and fixed-radius queries, for 2D slices
//! ([`crate::noise`], [`crate::components`]) and 3D clouds
//! ([`crate::woodleaf`], [`crate::outliers`]), and the per-point work over
//! threads those clouds share.

use rayon::prelude::*;

use crate::error::{invalid, Result, VdtError};

/// Most cells of a [`Grid`]: a few tens of megabytes of bin offsets at most;
/// a wider cloud gets coarser bins.
const MAX_CELLS: f64 = (1u64 << 22) as f64;

/// A uniform grid of points in `D` dimensions for k-nearest-neighbour and
/// fixed-radius queries. The points are kept sorted by bin, with the first
/// axis fastest, so a row of bins along it is one run of memory.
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

    /// As [`Grid::new`], then with bins halved (up to `rounds` times) while
    /// a point's bin holds more than `crowded` points on average: a cloud
    /// that fills its box thinly here and densely there (a ring's points
    /// lie along a curve, a crown's on surfaces) would otherwise crowd a
    /// few bins. Queries give the same answers whatever the bins.
    pub(crate) fn uncrowded(pts: &[[f64; D]], bin: f64, crowded: f64, rounds: usize) -> Self {
        let mut bin = bin;
        let mut grid = Grid::new(pts, bin);
        for _ in 0..rounds {
            if grid.crowding() <= crowded {
                break;
            }
            bin *= 0.5;
            // the old grid goes first: two of a plot's grids at once would
            // hold twice its points
            drop(grid);
            grid = Grid::new(pts, bin);
        }
        grid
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

/// Checks a 3D cloud and a neighbourhood for [`cloud_grid`]'s queries:
/// finite coordinates, a positive `radius` (or infinity), `k >= 1`.
pub(crate) fn check_cloud(points: &[[f64; 3]], radius: f64, k: usize) -> Result<()> {
    if let Some(i) = points.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        return Err(invalid(format!(
            "point {i} has a NaN or infinite coordinate ({:?}); drop such points first",
            points[i]
        )));
    }
    if radius.is_nan() || radius <= 0.0 {
        return Err(invalid(format!(
            "radius must be a positive length in metres (or infinity), got {radius}"
        )));
    }
    if k == 0 {
        return Err(invalid("k must be at least 1 neighbour"));
    }
    Ok(())
}

/// Points in a bin (weighted by point) above which [`cloud_grid`] halves
/// the bins: about this many balances the bins visited against the
/// distances computed.
const CROWDED_BIN: f64 = 24.0;

/// The neighbour grid: bins of about `radius`, so that a query looks at
/// 3 x 3 x 3 bins, or narrower if a bin of the cloud's box would hold many
/// more than `k` points (a wide radius, or none); then halved (up to three
/// times) while the bins are crowded.
pub(crate) fn cloud_grid(points: &[[f64; 3]], radius: f64, k: usize) -> Grid<3> {
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for p in points {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let widest = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
    // A flat or thin cloud counts as a slab a thousandth of its width thick.
    let volume: f64 = (0..3).map(|a| (hi[a] - lo[a]).max(1e-3 * widest)).product();
    let spread = 0.5 * (volume * k as f64 / points.len().max(1) as f64).cbrt();
    Grid::uncrowded(points, radius.min(spread), CROWDED_BIN, 3)
}

/// `f(buffer, i)` for `i = 0..n` in order, on `threads` threads (`0` = all
/// cores), each thread with its own neighbour buffer.
pub(crate) fn per_point<T: Send>(
    n: usize,
    threads: usize,
    f: impl Fn(&mut Vec<(f64, usize)>, usize) -> T + Sync,
) -> Result<Vec<T>> {
    if threads == 1 || n < 2 {
        let mut nb = Vec::new();
        return Ok((0..n).map(|i| f(&mut nb, i)).collect());
    }
    // A pool per call: nothing global survives into a forked child process.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| VdtError::Internal(format!("cannot start {threads} threads: {e}")))?;
    Ok(pool.install(|| {
        (0..n)
            .into_par_iter()
            .with_min_len(256)
            .map_init(Vec::new, |nb, i| f(nb, i))
            .collect()
    }))
}

/// The points within a radius of each query, as one array of rows and the
/// offsets into it: a compressed list of lists, with nothing allocated per
/// query on the Python side.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Within {
    /// Rows of the points, query by query, ascending within each query.
    pub rows: Vec<usize>,
    /// Query `i`'s rows are `rows[at[i]..at[i + 1]]`; `queries + 1` offsets.
    pub at: Vec<usize>,
}

/// The rows of `points` nearer than `radius` (m) to each of `queries`, on
/// `threads` threads (`0` = all cores); the answer does not depend on their
/// number.
///
/// Errors: a NaN or infinite coordinate (in either), a radius that is not
/// positive and finite, or threads that cannot be started.
///
/// ```
/// let pts = [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [1.0, 0.0, 0.0]];
/// let w = vdt::neighbours::points_within(&pts, &[[0.0, 0.0, 0.0], [0.9, 0.0, 0.0]], 0.15, 1).unwrap();
/// assert_eq!(w.at, vec![0, 2, 3]);
/// assert_eq!(w.rows, vec![0, 1, 2]);
/// ```
pub fn points_within(points: &[[f64; 3]], queries: &[[f64; 3]], radius: f64, threads: usize) -> Result<Within> {
    check_cloud(points, radius, 1)?;
    check_cloud(queries, radius, 1)?;
    if !radius.is_finite() {
        return Err(invalid(format!(
            "radius must be a finite length in metres, got {radius}"
        )));
    }
    let mut at = Vec::with_capacity(queries.len() + 1);
    at.push(0);
    if points.is_empty() {
        at.resize(queries.len() + 1, 0);
        return Ok(Within { rows: Vec::new(), at });
    }
    // bins a radius wide: a query looks at 3 x 3 x 3 of them, and all but
    // a few of the points there are its answer's
    let grid = Grid::new(points, radius);
    let each = per_point(queries.len(), threads, |nb, i| {
        grid.neighbours_within(&queries[i], usize::MAX, radius, nb);
        let mut rows: Vec<usize> = nb.iter().map(|&(_, j)| j).collect();
        rows.sort_unstable();
        rows
    })?;
    let mut rows = Vec::with_capacity(each.iter().map(Vec::len).sum());
    for r in each {
        rows.extend_from_slice(&r);
        at.push(rows.len());
    }
    Ok(Within { rows, at })
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn points_within_matches_brute_force_on_any_threads() {
        let pts: Vec<[f64; 3]> = (0..500)
            .map(|i| {
                let t = i as f64;
                [(t * 0.37).sin(), (t * 0.91).cos() * 0.5, (t * 0.13) % 1.0]
            })
            .collect();
        let queries: Vec<[f64; 3]> = pts.iter().step_by(7).map(|p| [p[0] + 0.01, p[1], p[2]]).collect();
        let one = points_within(&pts, &queries, 0.2, 1).unwrap();
        assert_eq!(one, points_within(&pts, &queries, 0.2, 2).unwrap());
        for (i, q) in queries.iter().enumerate() {
            let brute: Vec<usize> = (0..pts.len())
                .filter(|&j| (0..3).map(|a| (pts[j][a] - q[a]).powi(2)).sum::<f64>() < 0.04)
                .collect();
            assert_eq!(one.rows[one.at[i]..one.at[i + 1]], brute[..], "query {i}");
        }
        assert!(points_within(&pts, &queries, f64::INFINITY, 1).is_err());
        assert!(points_within(&pts, &[[f64::NAN, 0.0, 0.0]], 0.1, 1).is_err());
        assert_eq!(points_within(&[], &queries[..2], 0.1, 1).unwrap().at, vec![0, 0, 0]);
    }
}
