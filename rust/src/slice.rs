//! A slice: the 2D points of one cross-section, checked and centred.
//!
//! Laser-scan coordinates are often georeferenced (1e5 to 1e6 m), where an
//! `f32` can only resolve centimetres. Every slice is therefore centred on its
//! bounding-box centre in `f64` before anything is handed to the `f32` physics.

use crate::error::{invalid, Result};

/// Largest plausible width of one cross-section, in metres. Anything wider is
/// almost surely in millimetres or centimetres, or is a whole plot.
pub const MAX_EXTENT_M: f64 = 15.0;

/// The points of one slice, validated and centred.
///
/// # Example
/// ```
/// use vdt::Slice;
/// let xy: Vec<[f64; 2]> = (0..100)
///     .map(|i| {
///         let t = i as f64 / 100.0 * std::f64::consts::TAU;
///         [500_000.0 + 0.15 * t.cos(), 4_000_000.0 + 0.15 * t.sin()]
///     })
///     .collect();
/// let slice = Slice::new(&xy).unwrap();
/// assert!((slice.offset[0] - 500_000.0).abs() < 1e-9);
/// assert!((slice.width() - 0.30).abs() < 1e-3);
/// ```
#[derive(Debug, Clone)]
pub struct Slice {
    /// Points relative to `offset`, in metres.
    pub points: Vec<[f64; 2]>,
    /// What was subtracted from the input coordinates (the bounding-box centre).
    pub offset: [f64; 2],
    /// Bounding box of the centred points: `[xmin, ymin, xmax, ymax]`.
    pub bbox: [f64; 4],
}

impl Slice {
    /// Checks the points (at least 3, all finite, not all on one spot, not wider
    /// than [`MAX_EXTENT_M`]) and centres them.
    pub fn new(xy: &[[f64; 2]]) -> Result<Self> {
        if xy.is_empty() {
            return Err(invalid(
                "the slice is empty: it has no points; drop empty slices before measuring \
                 (or use on_error=\"record\" in a batch)",
            ));
        }
        if xy.len() < 3 {
            return Err(invalid(format!(
                "the slice has only {} point(s); the tape needs at least 3 points around a \
                 cross-section",
                xy.len()
            )));
        }
        if let Some(i) = xy.iter().position(|p| !(p[0].is_finite() && p[1].is_finite())) {
            return Err(invalid(format!(
                "point {i} of the slice is not finite ({:?}); remove NaN/inf coordinates first, \
                 e.g. xy = xy[np.isfinite(xy).all(axis=1)]",
                xy[i]
            )));
        }
        let b = crate::geometry::bounding_box(xy);
        let (w, h) = (b[2] - b[0], b[3] - b[1]);
        if w.max(h) > MAX_EXTENT_M {
            return Err(invalid(format!(
                "the slice spans {:.1} x {:.1} units; vdt works in metres and no stem is wider \
                 than {MAX_EXTENT_M} m. If the coordinates are in millimetres or centimetres, divide \
                 them by 1000 or 100; if this is a whole plot, cut it into slices and components \
                 first",
                w, h
            )));
        }
        if w.max(h) <= 0.0 {
            return Err(invalid(
                "all points of the slice lie on one spot; a cross-section needs points around it",
            ));
        }
        let offset = [(b[0] + b[2]) * 0.5, (b[1] + b[3]) * 0.5];
        let points = xy.iter().map(|p| [p[0] - offset[0], p[1] - offset[1]]).collect();
        let bbox = [b[0] - offset[0], b[1] - offset[1], b[2] - offset[0], b[3] - offset[1]];
        Ok(Slice { points, offset, bbox })
    }

    /// Width of the bounding box in metres.
    pub fn width(&self) -> f64 {
        self.bbox[2] - self.bbox[0]
    }

    /// Height of the bounding box in metres.
    pub fn height(&self) -> f64 {
        self.bbox[3] - self.bbox[1]
    }

    /// The 95th percentile of the distance from each point to its second
    /// nearest neighbour, in metres.
    ///
    /// Along a sampled arc a point's two nearest neighbours are usually its
    /// neighbours on either side, so this is the spacing of the arc, and the
    /// high quantile sees the wider gaps a detector could slip through.
    /// Duplicated points are ignored.
    pub fn spacing(&self) -> f64 {
        let n = self.points.len();
        let extent = self.width().max(self.height());
        // The points lie along a curve of length ~pi * extent, not over the
        // box, so bins of a few arc steps keep neighbour searches to a handful
        // of points; the grid is capped at 8 bins per point (and 4096 a side,
        // which the search's stopping rule needs to see every bin in full).
        let bin = (std::f64::consts::TAU * extent / n as f64)
            .max(extent / (8.0 * n as f64).sqrt())
            .max(extent / 4096.0)
            .max(extent * 1e-6);
        let nx = ((self.width() / bin) as usize + 1).min(4096);
        let ny = ((self.height() / bin) as usize + 1).min(4096);
        let key = |p: &[f64; 2]| {
            let i = (((p[0] - self.bbox[0]) / bin) as usize).min(nx - 1);
            let j = (((p[1] - self.bbox[1]) / bin) as usize).min(ny - 1);
            (i, j)
        };
        // Points sorted by bin (a counting sort), bin k holding
        // `binned[start[k]..start[k + 1]]`.
        let mut start = vec![0u32; nx * ny + 1];
        for p in &self.points {
            let (i, j) = key(p);
            start[j * nx + i + 1] += 1;
        }
        for k in 0..nx * ny {
            start[k + 1] += start[k];
        }
        let mut fill = start.clone();
        let mut binned = vec![[0.0; 2]; n];
        for p in &self.points {
            let (i, j) = key(p);
            binned[fill[j * nx + i] as usize] = *p;
            fill[j * nx + i] += 1;
        }
        let mut second: Vec<f64> = Vec::with_capacity(n);
        for p in &self.points {
            let (ci, cj) = key(p);
            // Squared distances: the square root is monotonic, so it is taken
            // only of the result.
            let (mut d1, mut d2) = (f64::INFINITY, f64::INFINITY);
            let mut ring = 0usize;
            loop {
                let i0 = ci.saturating_sub(ring);
                let j0 = cj.saturating_sub(ring);
                let i1 = (ci + ring).min(nx - 1);
                let j1 = (cj + ring).min(ny - 1);
                for j in j0..=j1 {
                    for i in i0..=i1 {
                        // Only the new outer ring of bins. (Testing against the
                        // clamped window instead would revisit the bins along
                        // the grid's edge and count their points twice.)
                        if i.abs_diff(ci).max(j.abs_diff(cj)) < ring {
                            continue;
                        }
                        for o in &binned[start[j * nx + i] as usize..start[j * nx + i + 1] as usize] {
                            let d = (o[0] - p[0]).powi(2) + (o[1] - p[1]).powi(2);
                            if d <= 0.0 {
                                continue;
                            }
                            if d < d1 {
                                d2 = d1;
                                d1 = d;
                            } else if d < d2 {
                                d2 = d;
                            }
                        }
                    }
                }
                let covered = i0 == 0 && j0 == 0 && i1 == nx - 1 && j1 == ny - 1;
                if covered || d2.sqrt() <= ring as f64 * bin {
                    break;
                }
                ring += 1;
            }
            if d2.is_finite() {
                second.push(d2.sqrt());
            }
        }
        if second.is_empty() {
            return extent;
        }
        let k = ((second.len() - 1) as f64 * 0.95).round() as usize;
        let (_, v, _) = second.select_nth_unstable_by(k, |a, b| a.total_cmp(b));
        *v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn circle(n: usize, r: f64) -> Vec<[f64; 2]> {
        (0..n)
            .map(|i| {
                let t = i as f64 / n as f64 * std::f64::consts::TAU;
                [r * t.cos(), r * t.sin()]
            })
            .collect()
    }

    #[test]
    fn spacing_of_a_dense_circle_is_its_arc_step() {
        let s = Slice::new(&circle(1000, 0.15)).unwrap();
        let step = std::f64::consts::TAU * 0.15 / 1000.0;
        assert!((s.spacing() - step).abs() < 0.01 * step, "{} vs {}", s.spacing(), step);
    }

    #[test]
    fn rejects_bad_points() {
        assert!(Slice::new(&[]).is_err());
        assert!(Slice::new(&[[0.0, 0.0], [1.0, 0.0]]).is_err());
        assert!(Slice::new(&[[0.0, 0.0], [f64::NAN, 0.0], [1.0, 1.0]]).is_err());
        assert!(Slice::new(&[[0.0, 0.0], [300.0, 0.0], [0.0, 300.0]]).is_err());
        assert!(Slice::new(&[[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]]).is_err());
    }
}
