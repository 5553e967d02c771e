//! Plane geometry shared by the stages: convex hulls and polygon measures.

/// Bounding box of `points` as `[xmin, ymin, xmax, ymax]` (infinite bounds if empty).
pub fn bounding_box(points: &[[f64; 2]]) -> [f64; 4] {
    points.iter().fold(
        [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY],
        |b, p| [b[0].min(p[0]), b[1].min(p[1]), b[2].max(p[0]), b[3].max(p[1])],
    )
}

/// Convex hull of `points`, counter-clockwise, without repeating the first
/// vertex (Andrew's monotone chain). Collinear points are dropped.
///
/// ```
/// let hull = vdt::geometry::convex_hull(&[[0.0, 0.0], [1.0, 0.0], [0.5, 0.2], [1.0, 1.0], [0.0, 1.0]]);
/// assert_eq!(hull.len(), 4);
/// assert!((vdt::geometry::perimeter(&hull) - 4.0).abs() < 1e-12);
/// ```
pub fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// Signed area of a closed polygon (positive when counter-clockwise).
pub fn signed_area(poly: &[[f64; 2]]) -> f64 {
    let n = poly.len();
    (0..n)
        .map(|k| {
            let (a, b) = (poly[k], poly[(k + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        * 0.5
}

/// Length of a closed polygon's boundary.
pub fn perimeter(poly: &[[f64; 2]]) -> f64 {
    let n = poly.len();
    (0..n)
        .map(|k| {
            let (a, b) = (poly[k], poly[(k + 1) % n]);
            (b[0] - a[0]).hypot(b[1] - a[1])
        })
        .sum()
}

/// Area centroid of a closed simple polygon.
pub fn centroid(poly: &[[f64; 2]]) -> [f64; 2] {
    let n = poly.len();
    let (mut cx, mut cy, mut a2) = (0.0, 0.0, 0.0);
    for k in 0..n {
        let (a, b) = (poly[k], poly[(k + 1) % n]);
        let w = a[0] * b[1] - b[0] * a[1];
        cx += (a[0] + b[0]) * w;
        cy += (a[1] + b[1]) * w;
        a2 += w;
    }
    if a2.abs() < 1e-300 {
        let m = poly.iter().fold([0.0, 0.0], |s, p| [s[0] + p[0], s[1] + p[1]]);
        return [m[0] / n.max(1) as f64, m[1] / n.max(1) as f64];
    }
    [cx / (3.0 * a2), cy / (3.0 * a2)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_polygon_measures() {
        let n = 10_000;
        let poly: Vec<[f64; 2]> = (0..n)
            .map(|i| {
                let t = i as f64 / n as f64 * std::f64::consts::TAU;
                [2.0 + t.cos(), -1.0 + t.sin()]
            })
            .collect();
        assert!((signed_area(&poly) - std::f64::consts::PI).abs() < 1e-6);
        assert!((perimeter(&poly) - std::f64::consts::TAU).abs() < 1e-6);
        let c = centroid(&poly);
        assert!((c[0] - 2.0).abs() < 1e-9 && (c[1] + 1.0).abs() < 1e-9);
        assert!(convex_hull(&poly).len() > n * 99 / 100);
    }
}
