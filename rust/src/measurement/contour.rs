//! Sub-cell contours of a labelled region by marching squares.
//!
//! The squares are those between four neighbouring cell centres. Where a
//! square's edge joins a cell of the region to one outside it, the contour
//! crosses that edge where the footprint's distance field crosses zero,
//! found by linear interpolation; since the field is a true distance near
//! the edge, the crossing is exact to a small fraction of a cell. A square
//! whose two diagonal corners alone are in the region is read as two
//! separate corners, as the region is 4-connected.

use crate::tape::raster::Raster;

/// The closed loops bounding region `id` of `label`, each oriented with the
/// region on its left: outer boundaries counter-clockwise, holes clockwise.
pub fn loops(raster: &Raster, label: &[u32], id: u32, bbox: [usize; 4]) -> Vec<Vec<[f64; 2]>> {
    let nx = raster.nx;
    // Crossing on the grid edge between cell k and its right (h) or upper (v) neighbour.
    let crossing = |i: usize, j: usize, vertical: bool| -> [f64; 2] {
        let (i2, j2) = if vertical { (i, j + 1) } else { (i + 1, j) };
        let (fa, fb) = (raster.field[j * nx + i] as f64, raster.field[j2 * nx + i2] as f64);
        let (pa, pb) = (raster.centre(i, j), raster.centre(i2, j2));
        // One side is inside (positive distance), the other touched (<= 0).
        let t = if fa.is_finite() && fb.is_finite() && fa != fb {
            (fa / (fa - fb)).clamp(0.0, 1.0)
        } else {
            0.5
        };
        [pa[0] + t * (pb[0] - pa[0]), pa[1] + t * (pb[1] - pa[1])]
    };
    let key = |i: usize, j: usize, vertical: bool| ((j * nx + i) as u64) << 1 | vertical as u64;
    let crossing_at = |k: u64| {
        let cell = (k >> 1) as usize;
        crossing(cell % nx, cell / nx, k & 1 == 1)
    };

    // (edge the contour enters a square by, edge it leaves by). Each crossed
    // edge is entered from exactly one of its two squares, so the first
    // members are distinct and, sorted, a lookup table of the successor.
    let mut next: Vec<(u64, u64)> = Vec::new();
    // Every region cell lies strictly inside the raster, so squares from
    // (imin - 1, jmin - 1) to (imax, jmax) exist and enclose it.
    let (i0, squares) = (bbox[0] - 1, bbox[2] - bbox[0] + 2);
    // Region membership of the cells `i0..=bbox[2] + 1` of a row, 64 to a word:
    // the squares with corners on both sides then come out of a few word
    // operations per 64 squares, and only those are looked at.
    let words = (squares + 1).div_ceil(64);
    let fill = |w: &mut [u64], j: usize| {
        w.iter_mut().for_each(|x| *x = 0);
        for (n, &l) in label[j * nx + i0..=j * nx + bbox[2] + 1].iter().enumerate() {
            w[n / 64] |= ((l == id) as u64) << (n % 64);
        }
    };
    let (mut below_bits, mut above_bits) = (vec![0u64; words], vec![0u64; words]);
    fill(&mut above_bits, bbox[1] - 1);
    for j in bbox[1] - 1..=bbox[3] {
        std::mem::swap(&mut below_bits, &mut above_bits);
        fill(&mut above_bits, j + 1);
        let (below, above) = (&label[j * nx..(j + 1) * nx], &label[(j + 1) * nx..(j + 2) * nx]);
        for w in 0..words {
            // Bit n is cell i0 + 64 w + n; shifted down by one, its right neighbour.
            let right = |b: &[u64]| (b[w] >> 1) | b.get(w + 1).map_or(0, |&x| x << 63);
            let (wb, wa) = (below_bits[w], above_bits[w]);
            // Squares whose corners are not all alike. (The padding past the
            // last cell reads as outside, like that cell, so it adds none.)
            let mut mixed = (wb ^ right(&below_bits)) | (wa ^ right(&above_bits)) | (wb ^ wa);
            while mixed != 0 {
                let i = i0 + 64 * w + mixed.trailing_zeros() as usize;
                mixed &= mixed - 1;
                // Corners counter-clockwise: (i,j) (i+1,j) (i+1,j+1) (i,j+1).
                let corner = [below[i] == id, below[i + 1] == id, above[i + 1] == id, above[i] == id];
                // Edge e runs from corner e to corner e + 1.
                let edge = [(i, j, false), (i + 1, j, true), (i, j + 1, false), (i, j, true)];
                for s in 0..4 {
                    // A run of inside corners starting at s (its predecessor outside).
                    if !corner[s] || corner[(s + 3) % 4] {
                        continue;
                    }
                    let mut e = s;
                    while corner[(e + 1) % 4] {
                        e = (e + 1) % 4;
                    }
                    // With the region on the left, the contour enters through the
                    // edge after the run and leaves through the edge before it.
                    let (a, b) = (edge[e], edge[(s + 3) % 4]);
                    next.push((key(a.0, a.1, a.2), key(b.0, b.1, b.2)));
                }
            }
        }
    }
    next.sort_unstable();
    debug_assert!(next.windows(2).all(|w| w[0].0 != w[1].0));
    let mut used = vec![false; next.len()];
    let mut out = Vec::new();
    // Each loop starts at its smallest edge key: a deterministic loop order.
    for n0 in 0..next.len() {
        let mut poly = Vec::new();
        let mut n = n0;
        while !used[n] {
            used[n] = true;
            poly.push(crossing_at(next[n].0));
            let Ok(m) = next.binary_search_by_key(&next[n].1, |e| e.0) else {
                break;
            };
            n = m;
        }
        if poly.len() >= 3 {
            out.push(poly);
        }
    }
    out
}
