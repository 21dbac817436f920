//! OpenVDB (`.vdb`) input, read by gigavox's own decoder (no OpenVDB library, no panics on bad
//! input).
//!
//! Read: file versions 222 and later (OpenVDB 2 to 11; OpenVDB 10 writes 224), grids of type
//! `Tree_float_5_4_3` and `Tree_double_5_4_3` (doubles narrowed to f32), saved as half or not, with
//! compression none, zip or blosc (lz4) and the active-mask compression; tiles at every level; linear
//! transforms without rotation (spacing and origin). Vector grids are recognised and refused; so are
//! other tree types, rotated or sheared transforms, and instanced grids.
//!
//! Invariants: every size and offset read from the file is checked against the file's length before
//! it is used or allocated (`input.rs`); a grid handed to [`slabs::VdbReader`] has a non-empty active
//! bounding box and a placement with finite, positive spacing.
//!
//! Modules follow the file: [`header`] (magic, version, grid descriptors), [`metadata`],
//! [`transform`], [`topology`] (root, internal nodes, leaf masks), [`values`] (compressed value
//! arrays, [`blosc`] frames), [`grid`] (one grid and choosing among several) and [`slabs`] (a grid as
//! z-slabs).

pub mod blosc;
pub mod grid;
pub mod header;
pub mod input;
pub mod metadata;
pub mod slabs;
pub mod topology;
pub mod transform;
pub mod values;

use std::path::Path;

pub use grid::{Class, GridSummary, Kind};
pub use slabs::{Values, VdbReader};

use crate::error::Result;
use input::Input;

/// Every grid of the file at `path`, in file order.
pub fn list(path: &Path) -> Result<Vec<GridSummary>> {
    let mut input = Input::open(path)?;
    header::read_header(&mut input)?;
    let descriptors = header::read_descriptors(&mut input)?;
    descriptors
        .iter()
        .map(|d| grid::read(&mut input, d).map(|(s, _)| s))
        .collect()
}

/// The grid `grid` names (default: `density`, else the first scalar grid) as z-slabs.
pub fn open(path: &Path, grid: Option<&str>, values: Values) -> Result<VdbReader> {
    let mut input = Input::open(path)?;
    header::read_header(&mut input)?;
    let descriptors = header::read_descriptors(&mut input)?;
    let chosen = grid::choose(&input, &descriptors, grid)?.clone();
    let grid = grid::load(&mut input, &chosen)?;
    VdbReader::new(input, grid, values)
}
