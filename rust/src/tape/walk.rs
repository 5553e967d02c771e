//! The paper's random walk of the detector (its Algorithm 1).
//!
//! The detector is released near a corner of the virtual space, flies in a
//! straight line, and at every collision takes a new heading. Every flight
//! is stamped onto the footprint raster as the capsule the disc swept.
//!
//! The new heading is drawn from the cosine law around the contact normal
//! (Knudsen's law): the angle `a` from the normal has density `cos(a) / 2` on
//! `(-pi/2, pi/2)`, i.e. `a = asin(2u - 1)` for a uniform `u`. It is the one
//! random reflection law whose collisions spread uniformly over the length of
//! the boundary, so every stretch of bark is touched equally often and no
//! nook is starved, whatever the slice's shape.
//!
//! The walk ends when the untouched area shrank by less than `tol` (a
//! fraction of what is left) over the last `window` bounces, or after
//! `max_bounces`.

use rand_core::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

use super::params::Resolved;
use super::raster::Raster;
use super::world::{Obstacle, World};
use crate::error::{Result, VdtError};
use crate::slice::Slice;

/// What the walk did.
#[derive(Debug, Clone, PartialEq)]
pub struct WalkStats {
    /// Collisions (with points or walls).
    pub bounces: u64,
    /// Collisions with points.
    pub point_hits: u64,
    /// Whether the stopping rule fired before `max_bounces`.
    pub converged: bool,
    /// Relative shrinkage of the untouched area over the last window.
    pub change_rate: f64,
    /// Total distance flown (m).
    pub distance: f64,
}

/// Where the detector is released: a free spot near the lower-left corner of
/// the virtual space, halfway between the walls and the points' bounding box.
pub fn release_point(slice: &Slice, params: &Resolved) -> [f64; 2] {
    let m = params.margin * 0.5;
    [slice.bbox[0] - m, slice.bbox[1] - m]
}

/// Runs the walk on `raster`, which must have been made for this slice.
pub fn run(slice: &Slice, params: &Resolved, raster: &mut Raster) -> Result<WalkStats> {
    let world = World::new(
        &slice.points,
        params.point_radius,
        params.detector_radius,
        raster.bounds(),
    );
    let mut pos = release_point(slice, params);
    if !world.is_free(pos) {
        return Err(VdtError::Internal(format!("release point {pos:?} is not free")));
    }
    let reach = params.reach();
    let mut rng = Pcg64Mcg::seed_from_u64(params.seed);
    let mut uniform = move || (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
    let a = uniform() * std::f64::consts::TAU;
    let mut dir = [a.cos(), a.sin()];

    let window = params.window as usize;
    let mut untouched = raster.field.len() as u64;
    raster.stamp(pos, pos, reach, |_| untouched -= 1);
    // history[b % (window + 1)] = untouched cells after bounce b
    let mut history = vec![untouched; window + 1];
    let mut stats = WalkStats {
        bounces: 0,
        point_hits: 0,
        converged: false,
        change_rate: 1.0,
        distance: 0.0,
    };
    while stats.bounces < params.max_bounces {
        let hit = world.cast(pos, dir);
        let end = [pos[0] + dir[0] * hit.distance, pos[1] + dir[1] * hit.distance];
        raster.stamp(pos, end, reach, |_| untouched -= 1);
        stats.distance += hit.distance;
        pos = end;
        stats.bounces += 1;
        if let Obstacle::Point(_) = hit.obstacle {
            stats.point_hits += 1;
        }
        let turn = (2.0 * uniform() - 1.0).asin();
        let (s, c) = turn.sin_cos();
        dir = [
            c * hit.normal[0] - s * hit.normal[1],
            s * hit.normal[0] + c * hit.normal[1],
        ];

        let slot = (stats.bounces as usize) % (window + 1);
        if stats.bounces as usize >= window {
            let before = history[slot]; // the value of `window` bounces ago
            stats.change_rate = (before - untouched) as f64 / (untouched.max(1)) as f64;
            if stats.change_rate < params.tol {
                stats.converged = true;
                history[slot] = untouched;
                break;
            }
        }
        history[slot] = untouched;
    }
    Ok(stats)
}
