//! Components of a slice: its points split into connected pieces by DBSCAN.
//!
//! A slice through a tree holds the stem's ring and, beside it, branches,
//! twigs and leaves cut by the same slab. Density-based clustering (DBSCAN)
//! splits them: a point with at least `min_samples` points (itself included)
//! within `eps` is a core point, core points within `eps` of each other are
//! one component, and a point within `eps` of a core point joins its
//! component (the first one found, scanning core points in input order);
//! the rest are noise.
//!
//! The pipeline cuts thousands of slices and tracks stems and branches one
//! slice at a time, so each call is small (tens to a few thousand points)
//! and must be cheap: the neighbours are found on the crate's grid
//! ([`crate::neighbours`]), and nothing allocates per point. The
//! partition is the one `sklearn.cluster.DBSCAN` gives for the same `eps`
//! and `min_samples` (its labels may be numbered differently).
//!
//! ```
//! use vdt::components::{dbscan, k_distance_eps};
//! // Two rings 1 m apart, each 100 points on a 10 cm circle, and one stray point.
//! let mut xy: Vec<[f64; 2]> = Vec::new();
//! for cx in [0.0, 1.0] {
//!     for i in 0..100 {
//!         let t = i as f64 / 100.0 * std::f64::consts::TAU;
//!         xy.push([cx + 0.1 * t.cos(), 0.1 * t.sin()]);
//!     }
//! }
//! xy.push([0.5, 0.5]);
//! let eps = k_distance_eps(&xy, 5).unwrap();
//! let labels = dbscan(&xy, eps, 5).unwrap();
//! assert_eq!(labels[0], 0);
//! assert_eq!(labels[100], 1);
//! assert_eq!(labels[200], -1);
//! ```

use crate::error::{invalid, Result};
use crate::neighbours::Grid;
use crate::noise::median;

/// The smallest `eps` [`k_distance_eps`] gives (m): below it a dense,
/// noise-free scan would split a ring at every small gap.
pub const MIN_EPS: f64 = 0.015;

/// Mean points in the bin of a point above which a k-nearest grid is made finer.
const CROWDED_BIN: f64 = 16.0;

fn check(xy: &[[f64; 2]]) -> Result<()> {
    if let Some(i) = xy.iter().position(|p| !(p[0].is_finite() && p[1].is_finite())) {
        return Err(invalid(format!(
            "point {i} of the slice is not finite ({:?}); remove NaN/inf coordinates first",
            xy[i]
        )));
    }
    Ok(())
}

/// The default `eps` of a slice (m): three times the median distance from a
/// point to its `min_samples - 1`-th nearest other point (DBSCAN's
/// k-distance), at least [`MIN_EPS`]. Not the nearest-neighbour distance:
/// along a scan line points are far closer than between lines, and that
/// would break a sparsely scanned stem into pieces; the k-distance spans
/// the lines. With fewer than two points, or `min_samples < 2`, it is
/// [`MIN_EPS`].
pub fn k_distance_eps(xy: &[[f64; 2]], min_samples: usize) -> Result<f64> {
    check(xy)?;
    let k = min_samples.min(xy.len());
    if k < 2 {
        return Ok(MIN_EPS);
    }
    // bins holding a few times k points: first as if the points filled
    // their bounding box, then finer while crowded (a ring's points lie
    // along a curve, where a bin's count grows with its side, not its area)
    let b = crate::geometry::bounding_box(xy);
    let (w, h, n) = (b[2] - b[0], b[3] - b[1], xy.len() as f64);
    let bin = (2.0 * (w * h * k as f64 / n).sqrt()).max(2.0 * w.max(h) * k as f64 / n);
    let grid = Grid::uncrowded(xy, bin, CROWDED_BIN, 6);
    let mut nb = Vec::new();
    let mut kth: Vec<f64> = xy
        .iter()
        .map(|p| {
            grid.nearest(p, k, &mut nb);
            nb[k - 1].0.sqrt()
        })
        .collect();
    Ok((3.0 * median(&mut kth)).max(MIN_EPS))
}

/// DBSCAN labels of the points `xy` (m): `0, 1, ...` per component in the
/// order found (by their first core point), `-1` for noise.
///
/// # Errors
/// A non-finite point, `eps` not positive and finite, or `min_samples` of 0.
pub fn dbscan(xy: &[[f64; 2]], eps: f64, min_samples: usize) -> Result<Vec<i64>> {
    check(xy)?;
    if !(eps.is_finite() && eps > 0.0) {
        return Err(invalid(format!("eps must be a positive length in metres, got {eps}")));
    }
    if min_samples == 0 {
        return Err(invalid("min_samples must be at least 1"));
    }
    let n = xy.len();
    // squared distances, as scikit-learn's trees compare them; the grid
    // admits distances below its radius, so it reaches a hair over eps and
    // those within eps exactly are kept
    let eps2 = eps * eps;
    let reach = eps * (1.0 + 1e-9);
    let grid = Grid::new(xy, reach);
    // every point's neighbours within eps (itself included), flat
    let mut start = Vec::with_capacity(n + 1);
    let mut neighbours: Vec<usize> = Vec::new();
    let mut nb = Vec::new();
    start.push(0);
    for p in xy {
        grid.neighbours_within(p, usize::MAX, reach, &mut nb);
        neighbours.extend(nb.iter().filter(|&&(d2, _)| d2 <= eps2).map(|&(_, j)| j));
        start.push(neighbours.len());
    }
    let core: Vec<bool> = (0..n).map(|i| start[i + 1] - start[i] >= min_samples).collect();
    let mut labels = vec![-1i64; n];
    let mut stack = Vec::new();
    let mut next = 0i64;
    for i in 0..n {
        if labels[i] != -1 || !core[i] {
            continue;
        }
        labels[i] = next;
        stack.push(i);
        while let Some(j) = stack.pop() {
            for &q in &neighbours[start[j]..start[j + 1]] {
                if labels[q] == -1 {
                    labels[q] = next;
                    if core[q] {
                        stack.push(q);
                    }
                }
            }
        }
        next += 1;
    }
    Ok(labels)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn distance(a: &[f64; 2], b: &[f64; 2]) -> f64 {
        (a[0] - b[0]).hypot(a[1] - b[1])
    }

    fn ring(cx: f64, cy: f64, r: f64, n: usize) -> Vec<[f64; 2]> {
        (0..n)
            .map(|i| {
                let t = i as f64 / n as f64 * std::f64::consts::TAU;
                [cx + r * t.cos(), cy + r * t.sin()]
            })
            .collect()
    }

    #[test]
    fn k_distance_of_an_even_ring_is_its_arc_steps() {
        // 200 points on a 10 cm ring: the 4th nearest other point is 2 steps away
        let xy = ring(0.0, 0.0, 0.1, 200);
        let chord2 = 2.0 * 0.1 * (2.0 * std::f64::consts::PI / 200.0).sin();
        let eps = k_distance_eps(&xy, 5).unwrap();
        assert!((eps - 3.0 * chord2).abs() < 1e-9, "{eps}");
        assert_eq!(k_distance_eps(&xy[..1], 5).unwrap(), MIN_EPS);
    }

    #[test]
    fn a_brute_force_count_agrees() {
        // scattered points: the grid search must find the same k-th distances as all pairs
        let xy: Vec<[f64; 2]> = (0..500)
            .map(|i| {
                let a = (i as f64 * 0.618_033_988_75).fract();
                let b = (i as f64 * 0.414_213_562_37).fract();
                [a * a * 0.8, b * 0.3]
            })
            .collect();
        let mut kth: Vec<f64> = xy
            .iter()
            .map(|p| {
                let mut d: Vec<f64> = xy.iter().map(|q| distance(p, q)).collect();
                d.sort_by(f64::total_cmp);
                d[4]
            })
            .collect();
        kth.sort_by(f64::total_cmp);
        let median = (kth[249] + kth[250]) / 2.0;
        assert_eq!(k_distance_eps(&xy, 5).unwrap(), (3.0 * median).max(MIN_EPS));
        // and the same neighbourhoods: cores and components against all pairs
        let eps = 0.02;
        let labels = dbscan(&xy, eps, 5).unwrap();
        for (i, p) in xy.iter().enumerate() {
            let n = xy.iter().filter(|q| distance(p, q) <= eps).count();
            if n >= 5 {
                assert!(labels[i] >= 0);
                for (j, q) in xy.iter().enumerate() {
                    if distance(p, q) <= eps {
                        // a core point's neighbours are in its component
                        assert_eq!(labels[j], labels[i], "{i} {j}");
                    }
                }
            }
        }
    }

    #[test]
    fn rings_apart_are_components_and_a_stray_point_is_noise() {
        let mut xy = ring(0.0, 0.0, 0.15, 300);
        xy.extend(ring(0.5, 0.0, 0.03, 60));
        xy.push([0.3, 0.4]);
        let labels = dbscan(&xy, 0.02, 5).unwrap();
        assert!(labels[..300].iter().all(|&l| l == 0));
        assert!(labels[300..360].iter().all(|&l| l == 1));
        assert_eq!(labels[360], -1);
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        assert!(dbscan(&[[0.0, f64::NAN]], 0.1, 5).is_err());
        assert!(dbscan(&[[0.0, 0.0]], 0.0, 5).is_err());
        assert!(dbscan(&[[0.0, 0.0]], 0.1, 0).is_err());
        assert!(k_distance_eps(&[[f64::INFINITY, 0.0]], 5).is_err());
        assert_eq!(dbscan(&[], 0.1, 5).unwrap(), Vec::<i64>::new());
    }
}
