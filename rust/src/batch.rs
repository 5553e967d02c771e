//! Many slices at once, in parallel.
//!
//! Each slice is measured on its own with the same seed, so a slice's result
//! does not depend on the batch it came in, on its position there, or on the
//! number of threads. A panic inside one slice is caught and reported as
//! that slice's error; the others are measured as usual.

use std::panic::{catch_unwind, AssertUnwindSafe};

use rayon::prelude::*;

use crate::error::{invalid, Result, VdtError};
use crate::measurement::{measure_slice, SliceMeasurement};
use crate::tape::TapeParams;

/// Measures the slices `points[offsets[k]..offsets[k + 1]]`, `k = 0..n`, on
/// `threads` threads (`0` = all cores). Results come back in input order.
///
/// ```
/// use vdt::{measure_slices, Method, TapeParams};
/// let mut points = Vec::new();
/// let mut offsets = vec![0];
/// for r in [0.05, 0.10, 0.20] {
///     points.extend((0..500).map(|i| {
///         let t = i as f64 / 500.0 * std::f64::consts::TAU;
///         [r * t.cos(), r * t.sin()]
///     }));
///     offsets.push(points.len());
/// }
/// let params = TapeParams { method: Method::Limit, keep_footprint: false, ..Default::default() };
/// let out = measure_slices(&points, &offsets, &params, 2).unwrap();
/// assert_eq!(out.len(), 3);
/// assert!((out[2].as_ref().unwrap().main().unwrap().girth_diameter() - 0.40).abs() < 0.002);
/// ```
pub fn measure_slices(
    points: &[[f64; 2]],
    offsets: &[usize],
    params: &TapeParams,
    threads: usize,
) -> Result<Vec<Result<SliceMeasurement>>> {
    measure_slices_each(points, offsets, std::slice::from_ref(params), threads)
}

/// As [`measure_slices`], with settings per slice: `params` holds one
/// [`TapeParams`] for all slices or one per slice (for example to measure
/// several versions of a slice with the same detector and raster).
pub fn measure_slices_each(
    points: &[[f64; 2]],
    offsets: &[usize],
    params: &[TapeParams],
    threads: usize,
) -> Result<Vec<Result<SliceMeasurement>>> {
    if offsets.is_empty() || offsets[0] != 0 || *offsets.last().unwrap() != points.len() {
        return Err(invalid(format!(
            "offsets must start at 0 and end at the number of points ({}); got {} offsets",
            points.len(),
            offsets.len()
        )));
    }
    if let Some(k) = offsets.windows(2).position(|w| w[1] < w[0]) {
        return Err(invalid(format!(
            "offsets must not decrease (offset {} > offset {})",
            k,
            k + 1
        )));
    }
    let n = offsets.len() - 1;
    if params.len() != 1 && params.len() != n {
        return Err(invalid(format!(
            "{} parameter sets for {n} slices; give one, or one per slice",
            params.len()
        )));
    }
    let one = |k: usize| -> Result<SliceMeasurement> {
        let xy = &points[offsets[k]..offsets[k + 1]];
        let p = &params[if params.len() == 1 { 0 } else { k }];
        catch_unwind(AssertUnwindSafe(|| measure_slice(xy, p))).unwrap_or_else(|e| {
            let msg = e
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| e.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "panic".into());
            Err(VdtError::Internal(format!("slice {k}: {msg}")))
        })
    };
    if threads == 1 || n <= 1 {
        return Ok((0..n).map(one).collect());
    }
    // A pool per call: nothing global survives into a forked child process.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| VdtError::Internal(format!("cannot start {threads} threads: {e}")))?;
    Ok(pool.install(|| (0..n).into_par_iter().map(one).collect()))
}
