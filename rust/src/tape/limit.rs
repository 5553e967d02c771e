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
use super::raster::Raster;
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
    let scan = reach + 1.5 * c;
    for (k, p) in slice.points.iter().enumerate() {
        let (ilo, ihi, jlo, jhi) = cell_window(raster, *p, scan);
        for j in jlo..=jhi {
            let dy = raster.origin[1] + (j as f64 + 0.5) * c - p[1];
            let row = &mut near[j * nx + ilo..=j * nx + ihi];
            let rown = &mut nearest[j * nx + ilo..=j * nx + ihi];
            for (n, (d2, idx)) in row.iter_mut().zip(rown.iter_mut()).enumerate() {
                let dx = raster.origin[0] + ((ilo + n) as f64 + 0.5) * c - p[0];
                let d = dx * dx + dy * dy;
                if d < *d2 {
                    *d2 = d;
                    *idx = k as u32;
                }
            }
        }
    }
    let reach2 = reach * reach;

    // 2. Flood fill of the free cells from the release cell.
    let walls = raster.bounds();
    let inner = [walls[0] + big_r, walls[1] + big_r, walls[2] - big_r, walls[3] - big_r];
    let free = |i: usize, j: usize| -> bool {
        let p = raster.centre(i, j);
        near[j * nx + i] > reach2 && p[0] > inner[0] && p[1] > inner[1] && p[0] < inner[2] && p[1] < inner[3]
    };
    let start = raster
        .cell_of(release_point(slice, params))
        .filter(|&(i, j)| free(i, j))
        .ok_or_else(|| VdtError::Internal("release cell is not free".into()))?;
    let mut reachable = vec![false; nx * ny];
    let mut stack = vec![start];
    reachable[start.1 * nx + start.0] = true;
    let mut count = 0u64;
    while let Some((i, j)) = stack.pop() {
        count += 1;
        let mut visit = |i: usize, j: usize| {
            let k = j * nx + i;
            if !reachable[k] && free(i, j) {
                reachable[k] = true;
                stack.push((i, j));
            }
        };
        if i > 0 {
            visit(i - 1, j);
        }
        if i + 1 < nx {
            visit(i + 1, j);
        }
        if j > 0 {
            visit(i, j - 1);
        }
        if j + 1 < ny {
            visit(i, j + 1);
        }
    }

    // 3. Dilation.
    for (k, &r) in reachable.iter().enumerate() {
        if r {
            raster.field[k] = -(reach as f32);
        }
    }
    for j in 0..ny {
        for i in 0..nx {
            let k = j * nx + i;
            let p = raster.centre(i, j);
            if !reachable[k] {
                // Between the detector's reachable box and a wall: the nearest
                // centre position is the cell's projection onto that box.
                let q = [p[0].clamp(inner[0], inner[2]), p[1].clamp(inner[1], inner[3])];
                if q != p && near[k] > reach2 {
                    let d = (p[0] - q[0]).hypot(p[1] - q[1]) - reach;
                    raster.field[k] = raster.field[k].min(d as f32);
                }
                continue;
            }
            let borders_blocked = (j.saturating_sub(1)..=(j + 1).min(ny - 1))
                .any(|jj| (i.saturating_sub(1)..=(i + 1).min(nx - 1)).any(|ii| !reachable[jj * nx + ii]));
            if !borders_blocked || nearest[k] == u32::MAX {
                continue;
            }
            let o = slice.points[nearest[k] as usize];
            let d = (o[0] - p[0]).hypot(o[1] - p[1]);
            let wall_clearance = (p[0] - inner[0]).min(inner[2] - p[0]).min(p[1] - inner[1]).min(inner[3] - p[1]);
            let t = (d - reach).min(wall_clearance).max(0.0);
            let touch = [p[0] + (o[0] - p[0]) * t / d, p[1] + (o[1] - p[1]) * t / d];
            raster.stamp(touch, touch, reach, |_| {});
        }
    }
    Ok(LimitStats { reachable_cells: count })
}

/// Index window of the cells whose centres may lie within `radius` of `p`.
fn cell_window(raster: &Raster, p: [f64; 2], radius: f64) -> (usize, usize, usize, usize) {
    let c = raster.cell;
    let lo = |v: f64, o: f64| ((v - radius - o) / c - 0.5).ceil().max(0.0) as usize;
    let hi = |v: f64, o: f64, n: usize| (((v + radius - o) / c - 0.5).floor().max(0.0) as usize).min(n - 1);
    (
        lo(p[0], raster.origin[0]),
        hi(p[0], raster.origin[0], raster.nx),
        lo(p[1], raster.origin[1]),
        hi(p[1], raster.origin[1], raster.ny),
    )
}
