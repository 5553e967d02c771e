//! # vdt: the virtual diameter tape
//!
//! Measures cross-sections of stems and branches from laser-scan points the
//! way a diameter tape does, by physics rather than by fitting a shape
//! (the virtual diameter tape of the paper this crate implements, on partial
//! computational virtual measurement of trees). Every point of a slice
//! becomes a small solid disc in a 2D rapier2d world; a detector disc,
//! released outside, flies straight and bounces off at random; the region it
//! never touches is the cross-section, whatever its shape.
//!
//! The stages, one module each: [`slice`] (checked, centred input), [`tape`]
//! (the physics and the footprint raster), [`measurement`] (regions, contours
//! and diameters of the raw outcome), [`batch`] (thousands of slices in
//! parallel). Beside them, [`components`] (a slice split into its pieces by
//! DBSCAN, for the slicing stage), [`noise`] (local surface fits of a slice),
//! [`outliers`] (each point's mean distance to its neighbours, for the ground
//! stage's noise filter), [`woodleaf`] (neighbourhood shape features of a
//! 3D cloud, to tell wood from leaves) and [`twigs`] (how evenly points
//! fill the tube round a line leaving a branch, for the twig search), all
//! on the one neighbour search of [`neighbours`]. All lengths are metres.
//!
//! ```
//! use vdt::{measure_slice, TapeParams};
//! // An ellipse of semi-axes 0.2 m and 0.1 m, sampled every ~0.6 mm.
//! let xy: Vec<[f64; 2]> = (0..1500)
//!     .map(|i| {
//!         let t = i as f64 / 1500.0 * std::f64::consts::TAU;
//!         [0.2 * t.cos(), 0.1 * t.sin()]
//!     })
//!     .collect();
//! let m = measure_slice(&xy, &TapeParams::default()).unwrap();
//! let area = m.main().unwrap().area;
//! assert!((area - std::f64::consts::PI * 0.2 * 0.1).abs() < 0.005 * area);
//! ```

pub mod batch;
pub mod circle;
pub mod components;
pub mod ellipse;
pub mod error;
pub mod geometry;
pub mod least_squares;
pub mod measurement;
pub mod neighbours;
pub mod noise;
pub mod outliers;
pub mod scanning;
pub mod slice;
pub mod tape;
pub mod twigs;
pub mod woodleaf;

pub use batch::{measure_slices, measure_slices_each};
pub use error::{Result, VdtError};
pub use measurement::{measure_slice, Region, SliceMeasurement};
pub use slice::Slice;
pub use tape::{Method, Resolved, TapeParams, TapeRun};
