//! Isolated points: the statistic of the ground stage's statistical outlier
//! filter (`vdt.ground.remove_noise` in Python), each point's mean distance
//! to its nearest neighbours in a 3D cloud.
//!
//! A scan's stray returns (a mixed pixel at a stem's edge, dust, a bird)
//! lie far from the surfaces the other points sample, so their mean
//! distance to their neighbours stands out of the cloud's distribution.
//! The neighbours come from the crate's one neighbour search
//! ([`crate::neighbours`]); the work is spread over threads and the
//! results do not depend on their number. All lengths are metres.

use crate::error::Result;
use crate::neighbours::{check_cloud, cloud_grid, per_point};

/// Each point's mean distance (m) to its `k` nearest other points, in
/// input order, on `threads` threads (`0` = all cores). A point that
/// repeats another counts it as a neighbour at distance 0, as a k-d tree
/// asked for `k + 1` neighbours would; with fewer than `k` other points,
/// the mean is over those there are.
///
/// Errors: a NaN or infinite coordinate, `k == 0`, or threads that cannot
/// be started.
///
/// ```
/// // A row of points 1 cm apart, and one 1 m off its end.
/// let mut pts: Vec<[f64; 3]> = (0..100).map(|i| [i as f64 * 0.01, 0.0, 0.0]).collect();
/// pts.push([1.99, 0.0, 0.0]);
/// let d = vdt::outliers::mean_neighbour_distances(&pts, 2, 0).unwrap();
/// // Inside the row the two nearest are 1 cm away; the stray's are a metre.
/// assert!((d[50] - 0.01).abs() < 1e-12 && d[100] > 1.0);
/// ```
pub fn mean_neighbour_distances(points: &[[f64; 3]], k: usize, threads: usize) -> Result<Vec<f64>> {
    check_cloud(points, f64::INFINITY, k)?;
    if points.is_empty() {
        return Ok(Vec::new());
    }
    let grid = cloud_grid(points, f64::INFINITY, k + 1);
    per_point(points.len(), threads, |nb, i| {
        grid.nearest(&points[i], k + 1, nb);
        // the point itself is one of the nearest, at distance 0: leave out
        // its own entry, not a duplicate's
        let own = nb.iter().position(|&(_, j)| j == i);
        let others = nb
            .iter()
            .enumerate()
            .filter(|&(m, _)| Some(m) != own)
            .map(|(_, &(d2, _))| d2.sqrt());
        let (sum, n) = others.take(k).fold((0.0, 0usize), |(s, n), d| (s + d, n + 1));
        if n == 0 {
            0.0
        } else {
            sum / n as f64
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_on_any_number_of_threads_and_bad_input_is_named() {
        let pts: Vec<[f64; 3]> = (0..5000)
            .map(|i| {
                let t = i as f64 * 0.618_033_988_75;
                [t.fract(), (t * 7.0).fract(), (t * 13.0).fract()]
            })
            .collect();
        let one = mean_neighbour_distances(&pts, 8, 1).unwrap();
        assert_eq!(one, mean_neighbour_distances(&pts, 8, 2).unwrap());
        assert!(one.iter().all(|d| d.is_finite() && *d > 0.0));
        assert!(mean_neighbour_distances(&pts, 0, 1).is_err());
        assert!(mean_neighbour_distances(&[[0.0, f64::NAN, 0.0]], 1, 1).is_err());
        assert_eq!(
            mean_neighbour_distances(&[[0.0; 3], [0.0; 3]], 4, 1).unwrap(),
            vec![0.0, 0.0]
        );
    }
}
