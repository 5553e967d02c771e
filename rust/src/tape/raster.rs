//! The footprint raster: where the detector has been, as a distance field.
//!
//! Each cell stores the signed distance from its centre to the edge of the
//! footprint (negative inside, positive outside, `+inf` far away), exact within
//! a band of [`BAND_CELLS`] cells outside the edge and over a cell inside it;
//! deeper inside, the walk's stamps only keep it negative (see
//! [`Raster::stamp`]), as the contour never reads it there. A plain touched/untouched
//! bitmap would only give the outline to a cell; with the distance the
//! contour of the untouched region is found to a small fraction of a cell by
//! interpolating where the field crosses zero.

use crate::error::{Result, VdtError};

/// Width, in cells, of the band outside the footprint where the distance is exact.
pub const BAND_CELLS: f64 = 2.0;

/// Depth, in cells, inside a stamped capsule beyond which the field is not
/// exact (see [`Raster::stamp`]). Over one cell, so that a cell next to an
/// untouched one is never that deep, with half a cell to spare for rounding.
const DEEP_CELLS: f64 = 1.5;

/// A square-celled raster over the virtual space, in the slice's centred
/// coordinates (metres). Cell `(i, j)` covers
/// `[x0 + i c, x0 + (i + 1) c] x [y0 + j c, y0 + (j + 1) c]` and is stored at
/// `j * nx + i` (rows of constant `y`).
#[derive(Debug, Clone)]
pub struct Raster {
    /// Cells along x.
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
    /// Lower-left corner `(x0, y0)`.
    pub origin: [f64; 2],
    /// Cell size.
    pub cell: f64,
    /// Signed distance to the footprint's edge, per cell.
    pub field: Vec<f32>,
}

impl Raster {
    /// A raster covering `bbox` grown by `margin` on every side, all untouched.
    pub fn new(bbox: [f64; 4], margin: f64, cell: f64, max_cells: u64) -> Result<Self> {
        let w = bbox[2] - bbox[0] + 2.0 * margin;
        let h = bbox[3] - bbox[1] + 2.0 * margin;
        let nx = (w / cell).ceil().max(1.0);
        let ny = (h / cell).ceil().max(1.0);
        let cells = nx * ny;
        if cells > max_cells as f64 {
            return Err(VdtError::RasterTooLarge {
                cells: cells as u64,
                cap: max_cells,
                cell,
                extent: (w, h),
            });
        }
        let (nx, ny) = (nx as usize, ny as usize);
        // Centre the grid on the bounding box so the rounding up is shared by both sides.
        let origin = [
            (bbox[0] + bbox[2]) * 0.5 - nx as f64 * cell * 0.5,
            (bbox[1] + bbox[3]) * 0.5 - ny as f64 * cell * 0.5,
        ];
        Ok(Raster {
            nx,
            ny,
            origin,
            cell,
            field: vec![f32::INFINITY; nx * ny],
        })
    }

    /// The walls of the virtual space: `[xmin, ymin, xmax, ymax]`, the raster's edges.
    pub fn bounds(&self) -> [f64; 4] {
        [
            self.origin[0],
            self.origin[1],
            self.origin[0] + self.nx as f64 * self.cell,
            self.origin[1] + self.ny as f64 * self.cell,
        ]
    }

    /// Centre of cell `(i, j)`.
    #[inline]
    pub fn centre(&self, i: usize, j: usize) -> [f64; 2] {
        [
            self.origin[0] + (i as f64 + 0.5) * self.cell,
            self.origin[1] + (j as f64 + 0.5) * self.cell,
        ]
    }

    /// The cell containing `p`, if it lies on the raster.
    pub fn cell_of(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        let fi = ((p[0] - self.origin[0]) / self.cell).floor();
        let fj = ((p[1] - self.origin[1]) / self.cell).floor();
        if fi < 0.0 || fj < 0.0 || fi >= self.nx as f64 || fj >= self.ny as f64 {
            None
        } else {
            Some((fi as usize, fj as usize))
        }
    }

    /// Marks the capsule swept by a disc of radius `radius` moving from `a` to
    /// `b` (a disc when `a == b`). `on_touch(k)` is called for every cell `k`
    /// that this stamp turns from untouched to touched.
    ///
    /// Cells more than 1.5 cells inside the capsule get no exact distance,
    /// only a value no lower than that distance and still below `-cell`: the
    /// contour interpolates between a touched cell and an untouched
    /// 4-neighbour, and a cell that deep has none.
    pub fn stamp(&mut self, a: [f64; 2], b: [f64; 2], radius: f64, mut on_touch: impl FnMut(usize)) {
        let c = self.cell;
        let outer = radius + BAND_CELLS * c;
        let inner = radius - DEEP_CELLS * c;
        let deep_value = -(DEEP_CELLS * c) as f32;
        let d = [b[0] - a[0], b[1] - a[1]];
        let len2 = d[0] * d[0] + d[1] * d[1];
        let inv_len2 = if len2 > 0.0 { 1.0 / len2 } else { 0.0 };
        let segment = Segment::new(a, b);
        let inv_c = 1.0 / c;
        let jlo = ceil((a[1].min(b[1]) - outer - self.origin[1]) / c - 0.5).max(0.0) as usize;
        let jhi = floor((a[1].max(b[1]) + outer - self.origin[1]) / c - 0.5);
        if jhi < 0.0 {
            return;
        }
        let jhi = (jhi as usize).min(self.ny.saturating_sub(1));
        let (x0, nx) = (self.origin[0], self.nx);
        // The cells of row `j`, half-open: exact `ilo..dlo`, deep `dlo..dhi`,
        // exact `dhi..iend`.
        let spans = |j: usize| -> [usize; 4] {
            let y = self.origin[1] + (j as f64 + 0.5) * c;
            let ([lo, hi], deep) = segment.chords(outer, inner.max(0.0), y);
            if lo > hi {
                return [0; 4];
            }
            let ilo = ceil((lo - x0) / c - 0.5).max(0.0) as usize;
            let ihi = floor((hi - x0) / c - 0.5);
            if ihi < 0.0 {
                return [0; 4];
            }
            let iend = (ihi as usize).min(nx - 1) + 1;
            if inner > 0.0 && deep[0] <= deep[1] {
                let l = (ceil((deep[0] - x0) * inv_c - 0.5).max(0.0) as usize).max(ilo);
                let h = ((floor((deep[1] - x0) * inv_c - 0.5) + 1.0).max(0.0) as usize).min(iend);
                if l < h {
                    return [ilo, l, h, iend];
                }
            }
            [ilo, iend, iend, iend]
        };
        // Rows a block at a time: first their spans, then their cells. The
        // spans come out of long chains of square roots and divisions, one
        // chain per row; apart from the cell loops, the chains of a block run
        // side by side in the pipeline instead of stalling one row each.
        const BLOCK: usize = 16;
        let mut block = [[0usize; 4]; BLOCK];
        for j0 in (jlo..=jhi).step_by(BLOCK) {
            let rows = j0..(j0 + BLOCK).min(jhi + 1);
            for (s, j) in block.iter_mut().zip(rows.clone()) {
                *s = spans(j);
            }
            for (&[ilo, dlo, dhi, iend], j) in block.iter().zip(rows) {
                let py = self.origin[1] + (j as f64 + 0.5) * c - a[1];
                let row = j * nx;
                let field = &mut self.field[row..row + nx];
                // Lowers cell `i` of the row to its exact distance; whether that touched it.
                let exact = |f: &mut f32, i: usize| -> bool {
                    let old = *f;
                    // Through i64: one instruction, where usize -> f64 takes several.
                    let px = x0 + (i as i64 as f64 + 0.5) * c - a[0];
                    let t = ((px * d[0] + py * d[1]) * inv_len2).clamp(0.0, 1.0);
                    let (qx, qy) = (px - t * d[0], py - t * d[1]);
                    let v = ((qx * qx + qy * qy).sqrt() - radius) as f32;
                    let new = if v < old { v } else { old };
                    *f = new;
                    old > 0.0 && new <= 0.0
                };
                for (i, f) in (ilo..dlo).zip(&mut field[ilo..dlo]) {
                    if exact(f, i) {
                        on_touch(row + i);
                    }
                }
                // Deep cells are never an end of the contour's interpolation
                // (their 4-neighbours are all touched), so they are only marked
                // touched, with a value no deeper than their true distance.
                for (i, f) in (dlo..dhi).zip(&mut field[dlo..dhi]) {
                    if *f > 0.0 {
                        on_touch(row + i);
                    }
                    if deep_value < *f {
                        *f = deep_value;
                    }
                }
                for (i, f) in (dhi..iend).zip(&mut field[dhi..iend]) {
                    if exact(f, i) {
                        on_touch(row + i);
                    }
                }
            }
        }
    }

    /// Touched (inside the footprint) cells as a boolean mask, row-major.
    pub fn touched(&self) -> Vec<bool> {
        self.field.iter().map(|&v| v <= 0.0).collect()
    }
}

/// `x.floor()`, inlined: on baseline x86-64 (no SSE4.1 `roundsd`) the std
/// method is a libm call, a large part of the per-row cost of small stamps.
/// Exact wherever an `i64` holds the value (`-0.0` comes back as `0.0`).
#[inline]
pub(crate) fn floor(x: f64) -> f64 {
    if x.abs() < 4.0e15 {
        let t = x as i64 as f64;
        if t > x {
            t - 1.0
        } else {
            t
        }
    } else {
        x.floor()
    }
}

/// `x.ceil()`, inlined for the same reason as [`floor`].
#[inline]
pub(crate) fn ceil(x: f64) -> f64 {
    if x.abs() < 4.0e15 {
        let t = x as i64 as f64;
        if t < x {
            t + 1.0
        } else {
            t
        }
    } else {
        x.ceil()
    }
}

/// A segment `a`-`b` with what its row chords need: `d = b - a`, `len = |d|`,
/// `u = d / len`.
struct Segment {
    a: [f64; 2],
    b: [f64; 2],
    len: f64,
    u: [f64; 2],
}

impl Segment {
    fn new(a: [f64; 2], b: [f64; 2]) -> Self {
        let d = [b[0] - a[0], b[1] - a[1]];
        let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
        let u = if len > 0.0 {
            [d[0] / len, d[1] / len]
        } else {
            [0.0, 0.0]
        };
        Segment { a, b, len, u }
    }

    /// The x-intervals `[lo, hi]` where the horizontal line at `y` meets the
    /// capsules of radius `outer` and `inner <= outer` around the segment
    /// (`lo > hi` if it misses). The outer one is exact to rounding; the inner
    /// one, which only needs to be right to well under a cell, reuses the
    /// outer one's divisions.
    fn chords(&self, outer: f64, inner: f64, y: f64) -> ([f64; 2], [f64; 2]) {
        let (a, b) = (self.a, self.b);
        let mut o = [f64::INFINITY, f64::NEG_INFINITY];
        let mut n = [f64::INFINITY, f64::NEG_INFINITY];
        for e in [a, b] {
            let dy2 = (y - e[1]) * (y - e[1]);
            let s = outer * outer - dy2;
            if s >= 0.0 {
                let h = s.sqrt();
                o = [o[0].min(e[0] - h), o[1].max(e[0] + h)];
                let s = inner * inner - dy2;
                if s >= 0.0 {
                    let h = s.sqrt();
                    n = [n[0].min(e[0] - h), n[1].max(e[0] + h)];
                }
            }
        }
        if self.len > 0.0 {
            // The band between the end circles: 0 <= t <= len and |n| <= outer, both
            // linear in x along the row (t along the segment, n across it).
            let [ux, uy] = self.u;
            let py = y - a[1];
            // min <= slope * px + offset <= max (px = x - a.x), as an interval of px.
            let clip = |slope: f64, offset: f64, min: f64, max: f64| {
                if slope.abs() < 1e-300 {
                    if offset < min || offset > max {
                        [f64::INFINITY, f64::NEG_INFINITY]
                    } else {
                        [f64::NEG_INFINITY, f64::INFINITY]
                    }
                } else {
                    let (p, q) = ((min - offset) / slope, (max - offset) / slope);
                    [p.min(q), p.max(q)]
                }
            };
            let along = clip(ux, py * uy, 0.0, self.len);
            let across = clip(-uy, py * ux, -outer, outer);
            let (blo, bhi) = (along[0].max(across[0]), along[1].min(across[1]));
            if blo <= bhi {
                o = [o[0].min(blo + a[0]), o[1].max(bhi + a[0])];
            }
            // The inner band across: the outer one narrowed about its middle
            // (unless the row runs along the segment and the band is all or nothing).
            let across = if across[0].is_finite() {
                let (mid, half) = (
                    (across[0] + across[1]) * 0.5,
                    (across[1] - across[0]) * 0.5 * (inner / outer),
                );
                [mid - half, mid + half]
            } else {
                clip(-uy, py * ux, -inner, inner)
            };
            let (blo, bhi) = (along[0].max(across[0]), along[1].min(across[1]));
            if blo <= bhi {
                n = [n[0].min(blo + a[0]), n[1].max(bhi + a[0])];
            }
        }
        (o, n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamp_covers_exactly_the_capsule() {
        // Slanted, along a row, along a column, a disc.
        let cases = [
            ([-0.0503, -0.0311], [0.0437, 0.0612]),
            ([-0.0503, 0.0107], [0.0437, 0.0107]),
            ([0.0107, -0.0503], [0.0107, 0.0437]),
            ([0.01213, -0.00771], [0.01213, -0.00771]),
        ];
        for (a, b) in cases {
            stamp_case(a, b);
        }
    }

    fn stamp_case(a: [f64; 2], b: [f64; 2]) {
        let mut r = Raster::new([-0.1, -0.1, 0.1, 0.1], 0.02, 0.001, 1 << 20).unwrap();
        let rad = 0.01;
        let mut n = 0;
        r.stamp(a, b, rad, |_| n += 1);
        let mut expected = 0;
        for j in 0..r.ny {
            for i in 0..r.nx {
                let p = r.centre(i, j);
                let d = [b[0] - a[0], b[1] - a[1]];
                let len2 = d[0] * d[0] + d[1] * d[1];
                let t = if len2 > 0.0 {
                    ((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / len2
                } else {
                    0.0
                };
                let t = t.clamp(0.0, 1.0);
                let dist = ((p[0] - a[0] - t * d[0]).powi(2) + (p[1] - a[1] - t * d[1]).powi(2)).sqrt();
                let v = r.field[j * r.nx + i];
                if dist <= rad {
                    expected += 1;
                    assert!(v <= 0.0);
                }
                if dist <= rad + BAND_CELLS * r.cell {
                    // Exact, except deep inside, where only the depth is bounded.
                    let want = (dist - rad).max(-DEEP_CELLS * r.cell);
                    assert!((v as f64 - want).abs() < 1e-6, "{v} vs {want}");
                } else {
                    assert!(v.is_infinite(), "{a:?} {b:?} {i} {j} {dist} {v}");
                }
            }
        }
        assert_eq!(n, expected);
        // Capsule area = 2 rad L + pi rad^2, in cells.
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let area = 2.0 * rad * len + std::f64::consts::PI * rad * rad;
        assert!(((n as f64) * 1e-6 - area).abs() < 0.01 * area, "{n} cells vs {area}");
    }
}
