//! The virtual diameter tape: a detector disc among solid point discs,
//! leaving a footprint whose untouched centre is the cross-section.
//!
//! One file per concept: [`params`] (settings and their defaults),
//! [`world`] (the rapier2d scene and its collisions), [`raster`] (the
//! footprint), [`walk`] (the paper's random bouncing) and [`limit`] (where
//! the bouncing converges, computed directly).

pub mod limit;
pub mod params;
pub mod raster;
pub mod walk;
pub mod world;

pub use params::{Method, Resolved, TapeParams};

use crate::error::Result;
use crate::slice::Slice;
use limit::LimitStats;
use raster::Raster;
use walk::WalkStats;

/// What the tape did on one slice.
#[derive(Debug, Clone, PartialEq)]
pub enum TapeRun {
    /// The random walk ran.
    Walk(WalkStats),
    /// The exact limit was computed.
    Limit(LimitStats),
}

/// Runs the tape on a checked slice: returns the footprint raster (in the
/// slice's centred coordinates) and what the tape did.
pub fn run(slice: &Slice, params: &Resolved) -> Result<(Raster, TapeRun)> {
    let mut raster = Raster::new(slice.bbox, params.margin, params.cell, params.max_cells)?;
    let run = match params.method {
        Method::Walk => TapeRun::Walk(walk::run(slice, params, &mut raster)?),
        Method::Limit => TapeRun::Limit(limit::run(slice, params, &mut raster)?),
    };
    Ok((raster, run))
}
