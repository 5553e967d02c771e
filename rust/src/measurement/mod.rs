//! From the tape's raw outcome (the footprint) to cross-sections with areas,
//! perimeters and diameters: the paper's Section 2.6.

pub mod contour;
pub mod regions;

use std::f64::consts::PI;

use crate::error::Result;
use crate::geometry;
use crate::slice::Slice;
use crate::tape::{self, params::Resolved, raster::Raster, TapeParams, TapeRun};

/// One untouched region enclosed by the footprint. Lengths in metres, areas
/// in square metres, coordinates those of the input.
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    /// Area inside the sub-cell contour, holes removed.
    pub area: f64,
    /// Length of the outer contour.
    pub perimeter: f64,
    /// Perimeter of the outer contour's convex hull: the length a physical
    /// tape would wrap around the cross-section.
    pub hull_perimeter: f64,
    /// Area centroid of the outer contour.
    pub centre: [f64; 2],
    /// The outer contour, counter-clockwise.
    pub contour: Vec<[f64; 2]>,
    /// Raster cells in the region.
    pub cells: usize,
}

impl Region {
    /// `hull_perimeter / pi`: the diameter a girth tape reads.
    pub fn girth_diameter(&self) -> f64 {
        self.hull_perimeter / PI
    }
    /// `perimeter / pi`: longer than the girth diameter on fluted or rough bark.
    pub fn perimeter_diameter(&self) -> f64 {
        self.perimeter / PI
    }
    /// `2 sqrt(area / pi)`: the diameter of the circle with the same area.
    pub fn area_diameter(&self) -> f64 {
        2.0 * (self.area / PI).sqrt()
    }
}

/// The regions of a footprint, largest first, in the raster's coordinates.
pub fn regions(raster: &Raster) -> Vec<Region> {
    let (label, info) = regions::enclosed(raster);
    let mut out: Vec<Region> = info
        .iter()
        .enumerate()
        .filter_map(|(n, &(cells, bbox))| {
            let loops = contour::loops(raster, &label, n as u32 + 1, bbox);
            let area: f64 = loops.iter().map(|l| geometry::signed_area(l)).sum();
            let outer = loops
                .into_iter()
                .max_by(|a, b| geometry::signed_area(a).total_cmp(&geometry::signed_area(b)))?;
            let hull = geometry::convex_hull(&outer);
            Some(Region {
                area,
                perimeter: geometry::perimeter(&outer),
                hull_perimeter: geometry::perimeter(&hull),
                centre: geometry::centroid(&outer),
                contour: outer,
                cells,
            })
        })
        .collect();
    out.sort_by(|a, b| b.area.total_cmp(&a.area).then(a.centre[0].total_cmp(&b.centre[0])));
    out
}

/// Everything known about one measured slice.
#[derive(Debug, Clone)]
pub struct SliceMeasurement {
    /// The settings used, defaults filled in.
    pub params: Resolved,
    /// Enclosed untouched regions, largest first, in input coordinates.
    pub regions: Vec<Region>,
    /// Whether the largest region is a closed cross-section (its area at
    /// least `closed_min_fraction` of the points' hull area). When `false`
    /// the detector got inside the slice and no diameter should be read.
    pub closed: bool,
    /// Area of the convex hull of the points (m²).
    pub points_hull_area: f64,
    /// What the tape did.
    pub run: TapeRun,
    /// The footprint, if kept, with its origin moved to input coordinates.
    pub footprint: Option<Raster>,
}

impl SliceMeasurement {
    /// The cross-section, if the slice is closed.
    pub fn main(&self) -> Option<&Region> {
        if self.closed {
            self.regions.first()
        } else {
            None
        }
    }
}

/// Measures one slice with the virtual diameter tape.
///
/// # Example
/// ```
/// use vdt::{measure_slice, Method, TapeParams};
/// let xy: Vec<[f64; 2]> = (0..2000)
///     .map(|i| {
///         let t = i as f64 / 2000.0 * std::f64::consts::TAU;
///         [0.15 * t.cos(), 0.15 * t.sin()]
///     })
///     .collect();
/// let params = TapeParams { method: Method::Limit, ..Default::default() };
/// let m = measure_slice(&xy, &params).unwrap();
/// let section = m.main().unwrap();
/// assert!((section.girth_diameter() - 0.30).abs() < 0.001);
/// ```
pub fn measure_slice(xy: &[[f64; 2]], params: &TapeParams) -> Result<SliceMeasurement> {
    let slice = Slice::new(xy)?;
    let resolved = params.resolve(&slice)?;
    let (mut raster, run) = tape::run(&slice, &resolved)?;
    let mut found = regions(&raster);
    let shift = |p: &mut [f64; 2]| {
        p[0] += slice.offset[0];
        p[1] += slice.offset[1];
    };
    for r in found.iter_mut() {
        shift(&mut r.centre);
        r.contour.iter_mut().for_each(shift);
    }
    let points_hull_area = geometry::signed_area(&geometry::convex_hull(&slice.points));
    let closed = found
        .first()
        .is_some_and(|r| r.area >= resolved.closed_min_fraction * points_hull_area);
    let footprint = resolved.keep_footprint.then(|| {
        shift(&mut raster.origin);
        raster
    });
    Ok(SliceMeasurement {
        params: resolved,
        regions: found,
        closed,
        points_hull_area,
        run,
        footprint,
    })
}
