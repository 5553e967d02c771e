//! A terrestrial laser scanner in a virtual scene: rays on an angular grid,
//! first hits on a triangle mesh, with the errors of a real instrument.
//!
//! [`scene`] holds the mesh and its ray-casting structure (parry3d's BVH);
//! [`scanner`] casts one scan position's pulses against it.

pub mod scanner;
pub mod scene;

pub use scanner::{scan, Returns, ScanSettings};
pub use scene::Scene;
