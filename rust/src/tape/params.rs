//! The tape's settings, their defaults and the rules that derive them from a slice.

use crate::error::{invalid, Result};
use crate::slice::Slice;

/// How the untouched cross-section is found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// The paper's procedure: a detector disc bounces around the points at
    /// random until the untouched area stops shrinking.
    Walk,
    /// The walk's exact limit after infinitely many bounces, computed directly
    /// on the raster (distance field, flood fill, dilation). Milliseconds per slice.
    Limit,
}

impl Method {
    /// Parses `"walk"` or `"limit"`.
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "walk" => Ok(Method::Walk),
            "limit" => Ok(Method::Limit),
            other => Err(invalid(format!(
                "unknown method {other:?}; use \"walk\" (the random tape of the paper) or \
                 \"limit\" (its exact converged footprint)"
            ))),
        }
    }

    /// The name used in results.
    pub fn name(self) -> &'static str {
        match self {
            Method::Walk => "walk",
            Method::Limit => "limit",
        }
    }
}

/// Settings of one measurement. `None` means "derive from the slice" by the
/// rules documented on each field; [`TapeParams::resolve`] applies them.
///
/// All lengths are in metres.
#[derive(Debug, Clone)]
pub struct TapeParams {
    /// Walk or exact limit.
    pub method: Method,
    /// Radius `R` of the detector disc. Default: `max(1.5 s, D / 100)` where `s`
    /// is the slice's spacing ([`Slice::spacing`]) and `D` the larger side of
    /// its bounding box. The detector then needs a gap of `2 (R + r) >= 3 s` to
    /// slip between points, three times the spacing of the arc, while staying
    /// small enough to follow the bark at one percent of the stem's size.
    pub detector_radius: Option<f64>,
    /// Radius `r` of the solid disc each point becomes (default 0.5 mm).
    pub point_radius: f64,
    /// Raster cell size. Default: `R / 3` (1 mm for a 30 cm stem).
    pub cell: Option<f64>,
    /// Gap between the points' bounding box and the walls of the virtual
    /// space. Default: `6 R`, room for the detector to circle the slice.
    pub margin: Option<f64>,
    /// Seed of the walk's random headings.
    pub seed: u64,
    /// The walk stops when the untouched area shrank by less than this
    /// fraction over the last `window` bounces.
    pub tol: f64,
    /// Number of bounces over which the change of the untouched area is judged.
    pub window: u32,
    /// Hard stop of the walk.
    pub max_bounces: u64,
    /// Largest raster allowed, in cells (default 64 M: 256 MB of distances).
    pub max_cells: u64,
    /// A region counts as a closed cross-section only if its area is at least
    /// this fraction of the area of the points' convex hull. Below it the
    /// detector has got inside the slice and no diameter is given.
    pub closed_min_fraction: f64,
    /// Keep the footprint raster in the result.
    pub keep_footprint: bool,
}

impl Default for TapeParams {
    fn default() -> Self {
        TapeParams {
            method: Method::Walk,
            detector_radius: None,
            point_radius: 0.0005,
            cell: None,
            margin: None,
            seed: 0,
            tol: 1e-4,
            window: 1000,
            max_bounces: 200_000,
            max_cells: 64 * 1024 * 1024,
            closed_min_fraction: 0.5,
            keep_footprint: true,
        }
    }
}

/// The settings actually used for one slice, every default filled in.
#[derive(Debug, Clone, PartialEq)]
pub struct Resolved {
    /// Walk or limit.
    pub method: Method,
    /// Detector radius `R` (m).
    pub detector_radius: f64,
    /// Point disc radius `r` (m).
    pub point_radius: f64,
    /// Raster cell (m).
    pub cell: f64,
    /// Wall margin (m).
    pub margin: f64,
    /// The slice's spacing the defaults were derived from (m).
    pub spacing: f64,
    /// Seed of the walk.
    pub seed: u64,
    /// Convergence tolerance of the walk.
    pub tol: f64,
    /// Convergence window (bounces).
    pub window: u32,
    /// Hard stop (bounces).
    pub max_bounces: u64,
    /// Raster cap (cells).
    pub max_cells: u64,
    /// Closed-region threshold (fraction of the hull area).
    pub closed_min_fraction: f64,
    /// Whether the footprint raster is returned.
    pub keep_footprint: bool,
}

fn positive(name: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(format!("{name} must be a positive number of metres, got {v}")))
    }
}

impl TapeParams {
    /// Checks the settings and fills in the defaults for `slice`.
    pub fn resolve(&self, slice: &Slice) -> Result<Resolved> {
        let r = positive("point_radius", self.point_radius)?;
        let extent = slice.width().max(slice.height());
        let spacing = slice.spacing();
        let big_r = match self.detector_radius {
            Some(v) => positive("detector_radius", v)?,
            None => (1.5 * spacing).max(extent / 100.0),
        };
        let cell = match self.cell {
            Some(v) => positive("cell", v)?,
            None => big_r / 3.0,
        };
        if cell > big_r / 2.0 {
            return Err(invalid(format!(
                "cell ({cell} m) must be at most half the detector radius ({big_r} m) so the \
                 footprint is resolved; pass a smaller cell or a larger detector_radius"
            )));
        }
        let min_margin = 2.0 * (big_r + r) + 2.0 * cell;
        let margin = match self.margin {
            Some(v) => {
                let v = positive("margin", v)?;
                if v < min_margin {
                    return Err(invalid(format!(
                        "margin ({v} m) leaves the detector no room to circle the slice; it must \
                         be at least 2 (detector_radius + point_radius) + 2 cells = {min_margin} m"
                    )));
                }
                v
            }
            None => 6.0 * big_r,
        }
        .max(min_margin);
        if !(self.tol.is_finite() && self.tol > 0.0) {
            return Err(invalid(format!("tol must be a positive fraction, got {}", self.tol)));
        }
        if self.window == 0 || self.max_bounces == 0 {
            return Err(invalid("window and max_bounces must be at least 1"));
        }
        if !(self.closed_min_fraction > 0.0 && self.closed_min_fraction <= 1.0) {
            return Err(invalid(format!(
                "closed_min_fraction must lie in (0, 1], got {}",
                self.closed_min_fraction
            )));
        }
        if self.max_cells == 0 {
            return Err(invalid("max_cells must be at least 1"));
        }
        Ok(Resolved {
            method: self.method,
            detector_radius: big_r,
            point_radius: r,
            cell,
            margin,
            spacing,
            seed: self.seed,
            tol: self.tol,
            window: self.window,
            max_bounces: self.max_bounces,
            max_cells: self.max_cells,
            closed_min_fraction: self.closed_min_fraction,
            keep_footprint: self.keep_footprint,
        })
    }
}

impl Resolved {
    /// `R + r`: how close the detector's centre comes to a point's centre. The
    /// footprint is drawn with this radius, so its edge runs through the
    /// centres of the points the detector touched, i.e. through the recorded
    /// bark surface, rather than `r` outside it around the artificial discs.
    pub fn reach(&self) -> f64 {
        self.detector_radius + self.point_radius
    }
}
