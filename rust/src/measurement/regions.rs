//! The untouched regions enclosed by the footprint.

use crate::tape::raster::Raster;

/// Labels of the untouched cells: 4-connected components that do not touch
/// the raster's edge (those are the unreachable corners of the virtual space
/// or, before the walk has closed around the slice, the open outside).
/// Returns one label per cell (`0` = touched or not enclosed) and, per label
/// `1..`, the number of cells and the bounding box `[imin, jmin, imax, jmax]`.
pub fn enclosed(raster: &Raster) -> (Vec<u32>, Vec<(usize, [usize; 4])>) {
    let (nx, ny) = (raster.nx, raster.ny);
    let untouched = |k: usize| raster.field[k] > 0.0;
    let mut label = vec![0u32; nx * ny];
    let mut info = Vec::new();
    let mut stack = Vec::new();
    let mut members = Vec::new();
    for start in 0..nx * ny {
        if label[start] != 0 || !untouched(start) {
            continue;
        }
        let id = info.len() as u32 + 1;
        members.clear();
        label[start] = id;
        stack.push(start);
        let mut bbox = [usize::MAX, usize::MAX, 0, 0];
        let mut on_edge = false;
        while let Some(k) = stack.pop() {
            members.push(k);
            let (i, j) = (k % nx, k / nx);
            bbox = [bbox[0].min(i), bbox[1].min(j), bbox[2].max(i), bbox[3].max(j)];
            on_edge |= i == 0 || j == 0 || i + 1 == nx || j + 1 == ny;
            let mut go = |n: usize| {
                if label[n] == 0 && untouched(n) {
                    label[n] = id;
                    stack.push(n);
                }
            };
            if i > 0 {
                go(k - 1);
            }
            if i + 1 < nx {
                go(k + 1);
            }
            if j > 0 {
                go(k - nx);
            }
            if j + 1 < ny {
                go(k + nx);
            }
        }
        if on_edge {
            // Keep the cells labelled (so they are not revisited) under a
            // label that is then cleared.
            info.push((0, bbox));
        } else {
            info.push((members.len(), bbox));
        }
    }
    // Renumber: drop the edge-touching components.
    let mut map = vec![0u32; info.len() + 1];
    let mut kept = Vec::new();
    for (n, (count, bbox)) in info.into_iter().enumerate() {
        if count > 0 {
            kept.push((count, bbox));
            map[n + 1] = kept.len() as u32;
        }
    }
    for l in label.iter_mut() {
        *l = map[*l as usize];
    }
    (label, kept)
}
