//! Errors of the tape, each naming what is wrong with the input and how to fix it.

use std::fmt;

/// Everything that can go wrong while measuring a slice.
///
/// The variants split into bad input ([`VdtError::InvalidInput`], the user can
/// fix it) and [`VdtError::Internal`] (a bug in vdt, caught so that one slice
/// never takes a whole batch down).
#[derive(Debug, Clone, PartialEq)]
pub enum VdtError {
    /// The points or the parameters cannot be measured; the message says why
    /// and what to change.
    InvalidInput(String),
    /// The raster the slice needs is larger than the configured cap.
    RasterTooLarge {
        /// Cells the slice would need.
        cells: u64,
        /// The cap in force.
        cap: u64,
        /// Cell size in metres.
        cell: f64,
        /// Extent of the virtual space in metres (width, height).
        extent: (f64, f64),
    },
    /// A failure inside vdt itself (for example a caught panic).
    Internal(String),
}

impl fmt::Display for VdtError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            VdtError::InvalidInput(msg) => f.write_str(msg),
            VdtError::RasterTooLarge {
                cells,
                cap,
                cell,
                extent,
            } => write!(
                f,
                "the slice needs a raster of {cells} cells ({:.3} m x {:.3} m at {:.5} m per cell), \
                 over the cap of {cap} cells; pass a larger `cell`, raise `max_cells`, or split the \
                 slice into components first",
                extent.0, extent.1, cell
            ),
            VdtError::Internal(msg) => write!(f, "internal error in vdt (please report it): {msg}"),
        }
    }
}

impl std::error::Error for VdtError {}

/// Shorthand used across the crate.
pub type Result<T> = std::result::Result<T, VdtError>;

pub(crate) fn invalid(msg: impl Into<String>) -> VdtError {
    VdtError::InvalidInput(msg.into())
}
