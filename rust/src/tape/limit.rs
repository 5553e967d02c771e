//! The walk's exact limit, computed directly on the raster.
//!
//! After infinitely many bounces the detector's centre has visited, densely,
//! the connected part `F` of the free space `{ x : |x - p| > R + r for every
//! point p }` that holds the release point, and the footprint is `F` dilated
//! by the footprint radius `R + r` (see `DESIGN-NOTES.md`). On the raster:
//!
//! 1. the distance from every cell near a point to its nearest point,
//! 2. a flood fill of free cells from the release cell (4-connected, so a
//!    gap narrower than the detector is never crossed),
//! 3. the dilation. Reachable cells are inside the footprint; around every
//!    reachable cell that borders a blocked one, a disc is stamped at the
//!    cell and at the exact spot where the detector, sliding from that cell
//!    straight at the nearest point, touches it. Those contact discs put the
//!    footprint's edge where the walk's own contacts would, to a small
//!    fraction of a cell. Along the walls the distance is known in closed form.

use super::params::Resolved;
use super::raster::{ceil, floor, Raster, BAND_CELLS};
use super::walk::release_point;
use crate::error::{Result, VdtError};
use crate::slice::Slice;

/// What the limit computation found.
#[derive(Debug, Clone, PartialEq)]
pub struct LimitStats {
    /// Cells the detector's centre can reach.
    pub reachable_cells: u64,
}

/// Computes the converged footprint on `raster`, which must have been made for this slice.
pub fn run(slice: &Slice, params: &Resolved, raster: &mut Raster) -> Result<LimitStats> {
    let (nx, ny, c) = (raster.nx, raster.ny, raster.cell);
    let reach = params.reach();
    let big_r = params.detector_radius;

    // 1. Nearest point within reach + 1.5 cells of each cell (squared distances).
    let mut near = vec![f64::INFINITY; nx * ny];
    let mut nearest = vec![u32::MAX; nx * ny];
    let xs: Vec<f64> = (0..nx).map(|i| raster.centre(i, 0)[0]).collect();
    let ys: Vec<f64> = (0..ny).map(|j| raster.centre(0, j)[1]).collect();
    let scan = reach + 1.5 * c;
    for (k, p) in slice.points.iter().enumerate() {
        let (ilo, ihi, jlo, jhi) = cell_window(raster, *p, scan);
        let k = k as u32;
        // j picks the row of `near` as well as `ys`; the index loop measured faster than a zip here
        #[allow(clippy::needless_range_loop)]
        for j in jlo..=jhi {
            let dy2 = (ys[j] - p[1]) * (ys[j] - p[1]);
            let cells = j * nx + ilo..=j * nx + ihi;
            let row = near[cells.clone()].iter_mut().zip(&mut nearest[cells]);
            // Branch-free, so the compiler can keep the row in vector registers.
            for ((d2, idx), &x) in row.zip(&xs[ilo..=ihi]) {
                let d = (x - p[0]) * (x - p[0]) + dy2;
                let closer = d < *d2;
                *d2 = if closer { d } else { *d2 };
                *idx = if closer { k } else { *idx };
            }
        }
    }
    let reach2 = reach * reach;

    // 2. Flood fill of the free cells from the release cell. A cell centre's
    // x (y) depends on its column (row) alone, so the wall test is split.
    let walls = raster.bounds();
    let inner = [walls[0] + big_r, walls[1] + big_r, walls[2] - big_r, walls[3] - big_r];
    let mut free = vec![false; nx * ny];
    for (j, &y) in ys.iter().enumerate() {
        if !(y > inner[1] && y < inner[3]) {
            continue;
        }
        let row = j * nx..(j + 1) * nx;
        for ((f, &d2), &x) in free[row.clone()].iter_mut().zip(&near[row]).zip(&xs) {
            *f = d2 > reach2 && x > inner[0] && x < inner[2];
        }
    }
    let start = raster
        .cell_of(release_point(slice, params))
        .filter(|&(i, j)| free[j * nx + i])
        .ok_or_else(|| VdtError::Internal("release cell is not free".into()))?;
    let (reachable, count) = fill_spans(&free, nx, start.1 * nx + start.0);

    // 3. Dilation. Reachable cells get the deepest value a contact disc can
    // give (`-reach`), so the discs below never change them.
    for (f, &r) in raster.field.iter_mut().zip(&reachable) {
        if r {
            *f = -(reach as f32);
        }
    }
    // Columns `left..right` lie within the box's x-range (cell centres increase with i).
    let left = xs.partition_point(|&x| x < inner[0]);
    let right = xs.partition_point(|&x| x <= inner[2]).max(left);
    for (j, &y) in ys.iter().enumerate() {
        // A row through the box leaves it only at its two ends.
        let cols = if y >= inner[1] && y <= inner[3] {
            (0..left).chain(right..nx)
        } else {
            (0..nx).chain(nx..nx)
        };
        for i in cols {
            let x = xs[i];
            // Between the detector's reachable box and a wall: the nearest
            // centre position is the cell's projection onto that box. (Such
            // cells are never reachable: free cells lie strictly inside it.)
            let k = j * nx + i;
            let q = [x.clamp(inner[0], inner[2]), y.clamp(inner[1], inner[3])];
            if near[k] > reach2 {
                let d = (x - q[0]).hypot(y - q[1]) - reach;
                raster.field[k] = raster.field[k].min(d as f32);
            }
        }
    }
    for j in 0..ny {
        let row = j * nx..(j + 1) * nx;
        for (i, (&r, &n)) in reachable[row.clone()].iter().zip(&nearest[row]).enumerate() {
            if !r || n == u32::MAX {
                continue;
            }
            let borders_blocked = (j.saturating_sub(1)..=(j + 1).min(ny - 1))
                .any(|jj| (i.saturating_sub(1)..=(i + 1).min(nx - 1)).any(|ii| !reachable[jj * nx + ii]));
            if !borders_blocked {
                continue;
            }
            let p = [xs[i], ys[j]];
            let o = slice.points[n as usize];
            let d = (o[0] - p[0]).hypot(o[1] - p[1]);
            let wall_clearance = (p[0] - inner[0])
                .min(inner[2] - p[0])
                .min(p[1] - inner[1])
                .min(inner[3] - p[1]);
            let t = (d - reach).min(wall_clearance).max(0.0);
            let touch = [p[0] + (o[0] - p[0]) * t / d, p[1] + (o[1] - p[1]) * t / d];
            stamp_disc(raster, &xs, &ys, touch, reach);
        }
    }
    Ok(LimitStats { reachable_cells: count })
}

/// The 4-connected component of `free` (rows of `nx` cells) holding cell
/// `start`, filled a row span at a time, and its size in cells.
fn fill_spans(free: &[bool], nx: usize, start: usize) -> (Vec<bool>, u64) {
    let mut filled = vec![false; free.len()];
    let mut count = 0u64;
    let mut seeds = vec![start];
    while let Some(k) = seeds.pop() {
        // Spans are whole runs of free cells, so a run is filled all at once or not at all.
        if filled[k] {
            continue;
        }
        let row = k - k % nx;
        let (mut lo, mut hi) = (k, k);
        while lo > row && free[lo - 1] {
            lo -= 1;
        }
        while hi + 1 < row + nx && free[hi + 1] {
            hi += 1;
        }
        filled[lo..=hi].iter_mut().for_each(|f| *f = true);
        count += (hi - lo + 1) as u64;
        // One seed per run of unfilled free cells in the rows above and below.
        let neighbours = [
            (row > 0).then(|| (lo - nx, hi - nx)),
            (row + nx < free.len()).then(|| (lo + nx, hi + nx)),
        ];
        for (a, b) in neighbours.into_iter().flatten() {
            let mut in_run = false;
            for n in a..=b {
                let open = free[n] && !filled[n];
                if open && !in_run {
                    seeds.push(n);
                }
                in_run = open;
            }
        }
    }
    (filled, count)
}

/// `raster.stamp(a, a, radius, |_| {})`, with the same cells and the same
/// values to the last bit, for the many small discs of the dilation: a disc
/// has one span per row and its inner loop needs no branch. `xs` and `ys` are
/// the cell centres' coordinates.
fn stamp_disc(raster: &mut Raster, xs: &[f64], ys: &[f64], a: [f64; 2], radius: f64) {
    let (c, o) = (raster.cell, raster.origin);
    let outer = radius + BAND_CELLS * c;
    let jlo = ceil((a[1] - outer - o[1]) / c - 0.5).max(0.0) as usize;
    let jhi = floor((a[1] + outer - o[1]) / c - 0.5);
    if jhi < 0.0 {
        return;
    }
    let jhi = (jhi as usize).min(raster.ny.saturating_sub(1));
    let nx = raster.nx;
    // Rows a block at a time, their spans first, as in `Raster::stamp`: the
    // spans' square roots and divisions then overlap instead of stalling each row.
    const BLOCK: usize = 16;
    let mut spans = [(0usize, 0usize); BLOCK];
    for j0 in (jlo..=jhi).step_by(BLOCK) {
        let rows = j0..(j0 + BLOCK).min(jhi + 1);
        for (span, j) in spans.iter_mut().zip(rows.clone()) {
            *span = (0, 0);
            let py = ys[j] - a[1];
            let s = outer * outer - py * py;
            if s < 0.0 {
                continue;
            }
            let h = s.sqrt();
            let ilo = ceil((a[0] - h - o[0]) / c - 0.5).max(0.0) as usize;
            let ihi = floor((a[0] + h - o[0]) / c - 0.5);
            if ihi < 0.0 {
                continue;
            }
            let iend = (ihi as usize).min(nx - 1) + 1;
            *span = (ilo.min(iend), iend);
        }
        for (&(ilo, iend), j) in spans.iter().zip(rows) {
            let py = ys[j] - a[1];
            let py2 = py * py;
            let row = j * nx;
            for (f, &x) in raster.field[row + ilo..row + iend].iter_mut().zip(&xs[ilo..iend]) {
                let px = x - a[0];
                let v = ((px * px + py2).sqrt() - radius) as f32;
                *f = if v < *f { v } else { *f };
            }
        }
    }
}

/// Index window of the cells whose centres may lie within `radius` of `p`.
fn cell_window(raster: &Raster, p: [f64; 2], radius: f64) -> (usize, usize, usize, usize) {
    let c = raster.cell;
    let lo = |v: f64, o: f64| ceil((v - radius - o) / c - 0.5).max(0.0) as usize;
    let hi = |v: f64, o: f64, n: usize| (floor((v + radius - o) / c - 0.5).max(0.0) as usize).min(n - 1);
    (
        lo(p[0], raster.origin[0]),
        hi(p[0], raster.origin[0], raster.nx),
        lo(p[1], raster.origin[1]),
        hi(p[1], raster.origin[1], raster.ny),
    )
}
