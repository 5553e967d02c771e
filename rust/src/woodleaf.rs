//! Wood and leaf features: the shape of each point's neighbourhood in a 3D
//! cloud (see `vdt.woodleaf` in Python for how they separate stems and
//! branches from leaves).
//!
//! For every point, its `k` nearest neighbours nearer than `radius` (the
//! point itself included) give a 3x3 covariance matrix, whose eigenvalues
//! `l1 >= l2 >= l3` (`l3` clipped at 0) say how the neighbourhood is spread:
//!
//! - linearity `(l1 - l2) / l1`: near 1 along a line (a thin branch),
//! - planarity `(l2 - l3) / l1`: near 1 on a flat patch (a leaf, a stem's bark),
//! - scattering `l3 / l1`: high in a shapeless cluster (a crown),
//! - verticality `|e1_z|`: the vertical part of the unit eigenvector of `l1`,
//!   the main direction (near 1 along a standing stem).
//!
//! A neighbourhood of fewer than 3 points, or of points all in one place, has
//! no shape: linearity 0, planarity 0, scattering 1, verticality 0.
//!
//! Neighbours come from the crate's one neighbour search (the grid of
//! [`crate::neighbours`]); the work is spread over threads, and the results do not
//! depend on their number. All lengths are metres.

use nalgebra::{Matrix3, SymmetricEigen};

use crate::error::{invalid, Result, VdtError};
use crate::neighbours::{check_cloud, cloud_grid, per_point};

/// The features of a neighbourhood without shape: (linearity, planarity,
/// scattering, verticality).
pub const NO_SHAPE: [f64; 4] = [0.0, 0.0, 1.0, 0.0];

/// Iterations allowed to one eigen decomposition; a 3x3 matrix needs a handful.
const MAX_EIGEN_ITERATIONS: usize = 1000;

/// The eigenvalue features of every point, in input order, each in `[0, 1]`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Features {
    /// `(l1 - l2) / l1`.
    pub linearity: Vec<f64>,
    /// `(l2 - l3) / l1`.
    pub planarity: Vec<f64>,
    /// `l3 / l1`.
    pub scattering: Vec<f64>,
    /// `|z|` of the main direction (the eigenvector of `l1`).
    pub verticality: Vec<f64>,
}

/// Computes the features of every point from its `k` nearest neighbours
/// nearer than `radius` (`f64::INFINITY` for plain k nearest neighbours), on
/// `threads` threads (`0` = all cores).
///
/// Errors: a NaN or infinite coordinate, a `radius` that is not positive,
/// `k == 0`, or threads that cannot be started.
///
/// ```
/// // A vertical line of points 1 cm apart, and a horizontal square patch
/// // on a 1 cm lattice beside it; neighbourhoods of 5.25 cm (no lattice
/// // point exactly on their rim).
/// let mut pts: Vec<[f64; 3]> = (0..100).map(|i| [0.0, 0.0, i as f64 * 0.01]).collect();
/// pts.extend((0..400).map(|i| [5.0 + (i % 20) as f64 * 0.01, (i / 20) as f64 * 0.01, 0.0]));
/// let f = vdt::woodleaf::eigen_features(&pts, 0.0525, 96, 0).unwrap();
/// // The middle of the line: linear and vertical.
/// assert!(f.linearity[50] > 0.99 && f.verticality[50] > 0.99);
/// // The middle of the patch (x = y = 10 cm): flat, lying down.
/// assert!(f.planarity[310] > 0.99 && f.verticality[310] < 1e-6);
/// ```
pub fn eigen_features(points: &[[f64; 3]], radius: f64, k: usize, threads: usize) -> Result<Features> {
    check_cloud(points, radius, k)?;
    let grid = cloud_grid(points, radius, k);
    let shapes = per_point(points.len(), threads, |nb, i| {
        grid.neighbours_within(&points[i], k, radius, nb);
        shape(points, nb).ok_or_else(|| {
            VdtError::Internal(format!(
                "the covariance of the neighbours of point {i} has no eigen decomposition"
            ))
        })
    })?
    .into_iter()
    .collect::<Result<Vec<_>>>()?;
    let column = |c: usize| shapes.iter().map(|s| s[c]).collect();
    Ok(Features {
        linearity: column(0),
        planarity: column(1),
        scattering: column(2),
        verticality: column(3),
    })
}

/// Replaces each point's label, `rounds` times, by the majority of the labels
/// of its `k` nearest neighbours nearer than `radius` (itself included); a
/// tie keeps the point's label. Threads and errors as in [`eigen_features`],
/// and `labels` must hold one label per point.
///
/// ```
/// // A row of points 1 cm apart, all `true` but one.
/// let pts: Vec<[f64; 3]> = (0..50).map(|i| [i as f64 * 0.01, 0.0, 0.0]).collect();
/// let mut labels = vec![true; 50];
/// labels[20] = false;
/// let out = vdt::woodleaf::majority_vote(&pts, &labels, 0.035, 96, 1, 0).unwrap();
/// assert!(out.iter().all(|&l| l));
/// ```
pub fn majority_vote(
    points: &[[f64; 3]],
    labels: &[bool],
    radius: f64,
    k: usize,
    rounds: usize,
    threads: usize,
) -> Result<Vec<bool>> {
    check_cloud(points, radius, k)?;
    if labels.len() != points.len() {
        return Err(invalid(format!(
            "{} labels for {} points; give one label per point",
            labels.len(),
            points.len()
        )));
    }
    let mut lab = labels.to_vec();
    if rounds == 0 || points.is_empty() {
        return Ok(lab);
    }
    let grid = cloud_grid(points, radius, k);
    // Neighbours are searched again every round rather than kept: a million
    // points' lists of up to `k` neighbours would hold hundreds of megabytes,
    // and a round's search costs well under a second.
    for _ in 0..rounds {
        let prev = &lab;
        lab = per_point(points.len(), threads, |nb, i| {
            grid.neighbours_within(&points[i], k, radius, nb);
            let votes = nb.iter().filter(|&&(_, j)| prev[j]).count();
            match (2 * votes).cmp(&nb.len()) {
                std::cmp::Ordering::Greater => true,
                std::cmp::Ordering::Less => false,
                std::cmp::Ordering::Equal => prev[i],
            }
        })?;
    }
    Ok(lab)
}

/// The features of the neighbourhood `nb` (indices into `points`); `None` if
/// the eigen decomposition did not converge.
fn shape(points: &[[f64; 3]], nb: &[(f64, usize)]) -> Option<[f64; 4]> {
    if nb.len() < 3 {
        return Some(NO_SHAPE);
    }
    let m = nb.len() as f64;
    let mut c = [0.0; 3];
    for &(_, j) in nb {
        for a in 0..3 {
            c[a] += points[j][a];
        }
    }
    c = c.map(|x| x / m);
    // xx, xy, xz, yy, yz, zz
    let mut s = [0.0; 6];
    for &(_, j) in nb {
        let d = [points[j][0] - c[0], points[j][1] - c[1], points[j][2] - c[2]];
        s[0] += d[0] * d[0];
        s[1] += d[0] * d[1];
        s[2] += d[0] * d[2];
        s[3] += d[1] * d[1];
        s[4] += d[1] * d[2];
        s[5] += d[2] * d[2];
    }
    let s = s.map(|x| x / m);
    let cov = Matrix3::new(s[0], s[1], s[2], s[1], s[3], s[4], s[2], s[4], s[5]);
    let eig = SymmetricEigen::try_new(cov, f64::EPSILON, MAX_EIGEN_ITERATIONS)?;
    let w = eig.eigenvalues;
    let mut by_size = [0usize, 1, 2];
    by_size.sort_by(|&a, &b| w[b].total_cmp(&w[a]));
    let (l1, l2, l3) = (w[by_size[0]], w[by_size[1]], w[by_size[2]].max(0.0));
    if l1.is_nan() || l1 <= 0.0 {
        return Some(NO_SHAPE);
    }
    Some([
        (l1 - l2) / l1,
        (l2 - l3) / l1,
        l3 / l1,
        eig.eigenvectors[(2, by_size[0])].abs(),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbours::Grid;

    /// A small deterministic generator (no dependency for tests).
    struct Lcg(u64);
    impl Lcg {
        fn uniform(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    fn feats(f: &Features, i: usize) -> [f64; 4] {
        [f.linearity[i], f.planarity[i], f.scattering[i], f.verticality[i]]
    }

    #[test]
    fn a_line_is_linear_and_its_direction_sets_verticality() {
        let mut rng = Lcg(1);
        let jitter = |rng: &mut Lcg| 1e-4 * (rng.uniform() - 0.5);
        let upright: Vec<[f64; 3]> = (0..200)
            .map(|i| [jitter(&mut rng), jitter(&mut rng), i as f64 * 0.005])
            .collect();
        let lying: Vec<[f64; 3]> = (0..200)
            .map(|i| [i as f64 * 0.005, jitter(&mut rng), jitter(&mut rng)])
            .collect();
        for (pts, vertical) in [(upright, true), (lying, false)] {
            let f = eigen_features(&pts, 0.05, 96, 0).unwrap();
            for i in 20..180 {
                let [lin, pla, sca, ver] = feats(&f, i);
                assert!(lin > 0.999 && pla < 1e-3 && sca < 1e-3, "{i}: {lin} {pla} {sca}");
                assert!(
                    if vertical { ver > 0.999 } else { ver < 0.01 },
                    "{i}: verticality {ver}"
                );
            }
        }
    }

    #[test]
    fn a_plane_is_planar_and_a_horizontal_one_not_vertical() {
        // A square lattice 2 cm apart: the neighbourhood of an inner point is
        // a symmetric disc (radius 5.25 spacings, no lattice point on the
        // circle), so l1 = l2 and l3 = 0.
        let pts: Vec<[f64; 3]> = (0..2500)
            .map(|i| [(i % 50) as f64 * 0.02, (i / 50) as f64 * 0.02, 2.0])
            .collect();
        let f = eigen_features(&pts, 0.105, 96, 0).unwrap();
        for (i, p) in pts.iter().enumerate() {
            if p[0] > 0.11 && p[0] < 0.87 && p[1] > 0.11 && p[1] < 0.87 {
                let [lin, pla, sca, ver] = feats(&f, i);
                assert!(
                    pla > 1.0 - 1e-9 && lin < 1e-9 && sca < 1e-12 && ver < 1e-9,
                    "{i}: {:?}",
                    feats(&f, i)
                );
            }
        }
        // A long narrow strip (4 cm x 2 m), its length tilted 30 degrees
        // from the vertical: flat, and its main direction leans the same
        // way (to 1e-3: the 96 nearest of a lattice are not quite symmetric).
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let strip: Vec<[f64; 3]> = (0..1000)
            .map(|i| {
                let (u, v) = ((i % 5) as f64 * 0.01, (i / 5) as f64 * 0.01);
                [u, s * v, c * v]
            })
            .collect();
        let f = eigen_features(&strip, f64::INFINITY, 96, 0).unwrap();
        for i in 400..600 {
            assert!((f.verticality[i] - c).abs() < 1e-3, "{i}: {:?}", feats(&f, i));
            assert!(f.scattering[i] < 1e-12);
        }
    }

    #[test]
    fn a_blob_is_scattered() {
        let mut rng = Lcg(3);
        let pts: Vec<[f64; 3]> = (0..4000)
            .map(|_| [rng.uniform(), rng.uniform(), rng.uniform()])
            .collect();
        let f = eigen_features(&pts, 0.15, 96, 2).unwrap();
        let inner: Vec<usize> = (0..pts.len())
            .filter(|&i| pts[i].iter().all(|&c| c > 0.2 && c < 0.8))
            .collect();
        let mean = inner.iter().map(|&i| f.scattering[i]).sum::<f64>() / inner.len() as f64;
        assert!(mean > 0.5, "mean scattering {mean}");
        assert!(inner.iter().all(|&i| f.scattering[i] > 0.25));
    }

    #[test]
    fn sparse_and_collapsed_neighbourhoods_have_no_shape() {
        // Two lone points far apart, and five copies of one point.
        let mut pts = vec![[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.01, 0.0, 0.0]];
        pts.extend([[5.0, 5.0, 5.0]; 5]);
        let f = eigen_features(&pts, 0.1, 96, 0).unwrap();
        for i in 0..pts.len() {
            assert_eq!(feats(&f, i), NO_SHAPE, "point {i}");
        }
        assert_eq!(eigen_features(&[], 0.1, 96, 0).unwrap(), Features::default());
    }

    #[test]
    fn k_caps_the_neighbourhood_and_infinity_means_plain_knn() {
        // Points on a line, then one far off it: with k = 3 and no radius,
        // the far point's neighbourhood is itself and the two nearest line
        // points, a thin triangle.
        let mut pts: Vec<[f64; 3]> = (0..10).map(|i| [i as f64, 0.0, 0.0]).collect();
        pts.push([0.0, 100.0, 0.0]);
        let f = eigen_features(&pts, f64::INFINITY, 3, 0).unwrap();
        assert!(f.linearity[5] > 1.0 - 1e-12);
        assert!(
            f.linearity[10] > 0.99 && f.scattering[10] < 1e-12,
            "{:?}",
            feats(&f, 10)
        );
        // With a radius, the far point is alone.
        let f = eigen_features(&pts, 5.0, 3, 0).unwrap();
        assert_eq!(feats(&f, 10), NO_SHAPE);
    }

    #[test]
    fn results_do_not_depend_on_the_thread_count() {
        let mut rng = Lcg(4);
        let pts: Vec<[f64; 3]> = (0..5000)
            .map(|_| [rng.uniform(), rng.uniform(), 0.3 * rng.uniform()])
            .collect();
        let one = eigen_features(&pts, 0.08, 40, 1).unwrap();
        for threads in [0, 2, 3] {
            assert_eq!(eigen_features(&pts, 0.08, 40, threads).unwrap(), one);
        }
        let labels: Vec<bool> = (0..pts.len()).map(|_| rng.uniform() < 0.5).collect();
        let one = majority_vote(&pts, &labels, 0.08, 40, 2, 1).unwrap();
        assert_eq!(majority_vote(&pts, &labels, 0.08, 40, 2, 2).unwrap(), one);
    }

    #[test]
    fn grid_neighbours_within_a_radius_are_the_nearest() {
        let mut rng = Lcg(5);
        // Uneven: a dense cluster and a sparse spread.
        let mut pts: Vec<[f64; 3]> = (0..300)
            .map(|_| [0.1 * rng.uniform(), 0.1 * rng.uniform(), 0.1 * rng.uniform()])
            .collect();
        pts.extend((0..200).map(|_| [rng.uniform(), 2.0 * rng.uniform(), rng.uniform()]));
        for (bin, radius, k) in [
            (0.02, 0.05, 10),
            (0.3, 0.05, 30),
            (0.05, f64::INFINITY, 12),
            (1.0, 0.4, 500),
        ] {
            let grid = Grid::new(&pts, bin);
            let mut nb = Vec::new();
            for (i, q) in pts.iter().enumerate() {
                grid.nearest_within(q, k, radius, &mut nb);
                let mut brute: Vec<(f64, usize)> = pts
                    .iter()
                    .enumerate()
                    .map(|(n, p)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2), n))
                    .filter(|&(d2, _)| d2 < radius * radius)
                    .collect();
                brute.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                brute.truncate(k);
                assert_eq!(nb, brute, "point {i}, bin {bin}, radius {radius}");
                grid.neighbours_within(q, k, radius, &mut nb);
                nb.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                assert_eq!(nb, brute, "unordered: point {i}, bin {bin}, radius {radius}");
            }
        }
    }

    #[test]
    fn majority_flips_lone_labels_and_ties_keep_their_own() {
        let pts: Vec<[f64; 3]> = (0..40).map(|i| [i as f64 * 0.01, 0.0, 0.0]).collect();
        let mut labels = vec![false; 40];
        labels[10] = true;
        // 20..40 true: at the border, the last false point sees 2 true of 5
        labels[20..].iter_mut().for_each(|l| *l = true);
        let out = majority_vote(&pts, &labels, 0.025, 96, 1, 0).unwrap();
        assert!(!out[10]);
        assert_eq!(&out[11..], &labels[11..]);
        // two points, one vote each: a tie
        let two = [[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]];
        assert_eq!(
            majority_vote(&two, &[true, false], 1.0, 96, 3, 0).unwrap(),
            vec![true, false]
        );
        assert_eq!(
            majority_vote(&two, &[true, false], 1.0, 96, 0, 0).unwrap(),
            vec![true, false]
        );
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let good = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let bad = [[0.0, 0.0, 0.0], [f64::NAN, 0.0, 0.0]];
        let inf = [[0.0, f64::INFINITY, 0.0]];
        for e in [
            eigen_features(&bad, 0.1, 10, 0).unwrap_err(),
            eigen_features(&inf, 0.1, 10, 0).unwrap_err(),
            eigen_features(&good, 0.0, 10, 0).unwrap_err(),
            eigen_features(&good, -1.0, 10, 0).unwrap_err(),
            eigen_features(&good, f64::NAN, 10, 0).unwrap_err(),
            eigen_features(&good, 0.1, 0, 0).unwrap_err(),
            majority_vote(&good, &[true], 0.1, 10, 1, 0).unwrap_err(),
            majority_vote(&bad, &[true, false], 0.1, 10, 1, 0).unwrap_err(),
        ] {
            assert!(matches!(e, VdtError::InvalidInput(_)), "{e:?}");
        }
        assert!(eigen_features(&bad, 0.1, 10, 0)
            .unwrap_err()
            .to_string()
            .contains("point 1"));
    }
}
