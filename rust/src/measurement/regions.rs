//! The untouched regions enclosed by the footprint.

use crate::tape::raster::Raster;

/// Labels of the untouched cells: 4-connected components that do not touch
/// the raster's edge (those are the unreachable corners of the virtual space
/// or, before the walk has closed around the slice, the open outside).
/// Returns one label per cell (`0` = touched or not enclosed) and, per label
/// `1..`, the number of cells and the bounding box `[imin, jmin, imax, jmax]`.
/// Labels are numbered in the raster order of the regions' first cells.
pub fn enclosed(raster: &Raster) -> (Vec<u32>, Vec<(usize, [usize; 4])>) {
    let (nx, ny) = (raster.nx, raster.ny);
    // The components are found on runs of untouched cells along the rows, not
    // cell by cell: the interior of a stem is tens of thousands of cells but
    // only a few hundred runs.
    let mut runs: Vec<(usize, usize, usize)> = Vec::new(); // (j, first i, last i)
    let mut row_start = Vec::with_capacity(ny + 1);
    for (j, row) in raster.field.chunks_exact(nx).enumerate() {
        row_start.push(runs.len());
        let mut i = 0;
        while i < nx {
            if row[i] > 0.0 {
                let lo = i;
                while i < nx && row[i] > 0.0 {
                    i += 1;
                }
                runs.push((j, lo, i - 1));
            } else {
                i += 1;
            }
        }
    }
    row_start.push(runs.len());

    // Union-find over the runs; runs of neighbouring rows that share a column are joined.
    let mut parent: Vec<usize> = (0..runs.len()).collect();
    fn root(parent: &mut [usize], mut a: usize) -> usize {
        while parent[a] != a {
            parent[a] = parent[parent[a]];
            a = parent[a];
        }
        a
    }
    for j in 1..ny {
        let (mut a, a_end) = (row_start[j - 1], row_start[j]);
        let (mut b, b_end) = (row_start[j], row_start[j + 1]);
        while a < a_end && b < b_end {
            let ((_, alo, ahi), (_, blo, bhi)) = (runs[a], runs[b]);
            if ahi >= blo && bhi >= alo {
                let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
                parent[ra.max(rb)] = ra.min(rb);
            }
            if ahi < bhi {
                a += 1;
            } else {
                b += 1;
            }
        }
    }

    // Components in the order of their first run, i.e. of their first cell.
    let mut component = vec![usize::MAX; runs.len()];
    let mut stats: Vec<(usize, [usize; 4], bool)> = Vec::new(); // (cells, bbox, on edge)
    let mut run_component = Vec::with_capacity(runs.len());
    for (r, &(j, lo, hi)) in runs.iter().enumerate() {
        let top = root(&mut parent, r);
        if component[top] == usize::MAX {
            component[top] = stats.len();
            stats.push((0, [usize::MAX, usize::MAX, 0, 0], false));
        }
        let c = component[top];
        run_component.push(c);
        let (cells, bbox, on_edge) = &mut stats[c];
        *cells += hi - lo + 1;
        *bbox = [bbox[0].min(lo), bbox[1].min(j), bbox[2].max(hi), bbox[3].max(j)];
        *on_edge |= lo == 0 || j == 0 || hi + 1 == nx || j + 1 == ny;
    }
    let mut id = vec![0u32; stats.len()];
    let mut kept = Vec::new();
    for (c, &(cells, bbox, on_edge)) in stats.iter().enumerate() {
        if !on_edge {
            kept.push((cells, bbox));
            id[c] = kept.len() as u32;
        }
    }
    let mut label = vec![0u32; nx * ny];
    for (&(j, lo, hi), &c) in runs.iter().zip(&run_component) {
        if id[c] != 0 {
            label[j * nx + lo..=j * nx + hi].fill(id[c]);
        }
    }
    (label, kept)
}
