//! One grid of a file: its descriptor, metadata, transform and (for the scalar types read) its tree,
//! and how a grid is chosen among several.
//!
//! ```text
//! at the grid position: u32 compression flags, metadata map, transform, topology (topology.rs);
//! at the block position: the leaf buffers
//! ```

use super::header::Descriptor;
use super::input::Input;
use super::metadata;
use super::topology::{Region, Tree};
use super::transform::{self, Placement};
use super::values::{Codec, ValueKind};
use crate::error::Result;

/// What a grid holds, as far as gigavox is concerned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Scalar(ValueKind),
    /// `Tree_vec3{s,d,i}_5_4_3`: recognised, refused where a scalar is needed.
    Vector,
    /// Any other tree type (bool, int, points, other node sizes).
    Other,
}

impl Kind {
    pub fn of(grid_type: &str) -> Kind {
        match grid_type {
            "Tree_float_5_4_3" => Kind::Scalar(ValueKind::Float),
            "Tree_double_5_4_3" => Kind::Scalar(ValueKind::Double),
            t if t.starts_with("Tree_vec3") => Kind::Vector,
            _ => Kind::Other,
        }
    }
}

/// `class` metadata: how the values are meant.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Class {
    FogVolume,
    LevelSet,
    /// "unknown", "staggered" or none given.
    Other(String),
}

impl std::fmt::Display for Class {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Class::FogVolume => f.write_str("fog volume"),
            Class::LevelSet => f.write_str("level set"),
            Class::Other(s) => f.write_str(s),
        }
    }
}

/// What `gigavox info` lists of a grid.
#[derive(Debug, Clone, PartialEq)]
pub struct GridSummary {
    pub name: String,
    /// The tree type, e.g. `Tree_float_5_4_3`.
    pub grid_type: String,
    /// Saved as 16-bit floats.
    pub half: bool,
    pub kind: Kind,
    pub class: Class,
    /// The transform, or why gigavox cannot place the grid.
    pub placement: std::result::Result<Placement, String>,
    /// Active voxels (active tiles count by the voxels they cover), from the tree for scalar grids,
    /// else from the file's `file_voxel_count` metadata when present.
    pub active_voxels: Option<u64>,
    /// The active bounding box in index space, inclusive `[min, max]`.
    pub bbox: Option<[[i64; 3]; 2]>,
}

/// A scalar grid read up to its leaf values.
#[derive(Debug)]
pub struct Grid {
    pub summary: GridSummary,
    pub codec: Codec,
    pub tree: Tree,
    pub placement: Placement,
    /// The active region; every scalar grid read has one (an empty grid is refused).
    pub region: Region,
}

/// Reads `d`'s metadata and transform, and its tree when it is a scalar grid. `Err` only for a
/// malformed file; a grid gigavox cannot render (vector, rotated) is described, not refused.
pub fn read(input: &mut Input, d: &Descriptor) -> Result<(GridSummary, Option<(Codec, Tree)>)> {
    if !d.instance_parent.is_empty() {
        return Err(input.unsupported(format!(
            "grid {:?} is an instance of grid {:?} (instanced grids are not read)",
            d.name, d.instance_parent
        )));
    }
    input.seek(d.grid_pos, "grid")?;
    let compression = input.u32("grid compression")?;
    let meta = metadata::read(input, "grid metadata")?;
    let class = match meta.string("class") {
        Some("fog volume") => Class::FogVolume,
        Some("level set") => Class::LevelSet,
        Some(other) => Class::Other(other.to_owned()),
        None => Class::Other("unknown".into()),
    };
    let placement = transform::read(input, &d.name)?;
    let kind = Kind::of(&d.grid_type);
    let mut summary = GridSummary {
        name: d.name.clone(),
        grid_type: d.grid_type.clone(),
        half: d.half,
        kind,
        class,
        placement,
        active_voxels: None,
        bbox: None,
    };
    let Kind::Scalar(value) = kind else {
        summary.active_voxels = match meta.get("file_voxel_count") {
            Some(metadata::MetaValue::I64(n)) => u64::try_from(*n).ok(),
            _ => None,
        };
        if let (Some(metadata::MetaValue::Vec3i(lo)), Some(metadata::MetaValue::Vec3i(hi))) =
            (meta.get("file_bbox_min"), meta.get("file_bbox_max"))
        {
            summary.bbox = Some([lo.map(i64::from), hi.map(i64::from)]);
        }
        return Ok((summary, None));
    };
    let mut codec = Codec::new(input, compression, value, d.half)?;
    let tree = Tree::read(input, &mut codec, d.block_pos, d.end_pos)?;
    summary.active_voxels = Some(tree.active_voxels());
    summary.bbox = tree.active_region().map(|r| [r.lo, r.hi.map(|h| h - 1)]);
    Ok((summary, Some((codec, tree))))
}

/// The grid `wanted` names, or by default `density` if it is a scalar grid, else the first scalar
/// grid. Errors list the file's grids.
pub fn choose<'a>(
    input: &Input,
    grids: &'a [Descriptor],
    wanted: Option<&str>,
) -> Result<&'a Descriptor> {
    let names = || {
        grids
            .iter()
            .map(|g| format!("{} ({})", g.name, g.grid_type))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let scalar = |g: &&Descriptor| matches!(Kind::of(&g.grid_type), Kind::Scalar(_));
    let chosen = match wanted {
        Some(name) => grids.iter().find(|g| g.name == name).ok_or_else(|| {
            input.bad(format!(
                "no grid named {name:?}; the file holds {}",
                if grids.is_empty() {
                    "no grids".to_owned()
                } else {
                    names()
                }
            ))
        })?,
        None => grids
            .iter()
            .filter(scalar)
            .find(|g| g.name == "density")
            .or_else(|| grids.iter().find(scalar))
            .ok_or_else(|| {
                input.unsupported(format!(
                    "no scalar (float or double) grid; the file holds {}",
                    if grids.is_empty() {
                        "no grids".to_owned()
                    } else {
                        names()
                    }
                ))
            })?,
    };
    match Kind::of(&chosen.grid_type) {
        Kind::Scalar(_) => Ok(chosen),
        Kind::Vector => Err(input.unsupported(format!(
            "grid {:?} is a vector grid ({}); gigavox renders scalar grids (float or double). \
             Grids: {}",
            chosen.name,
            chosen.grid_type,
            names()
        ))),
        Kind::Other => Err(input.unsupported(format!(
            "grid {:?} has tree type {} (gigavox reads Tree_float_5_4_3 and Tree_double_5_4_3). \
             Grids: {}",
            chosen.name,
            chosen.grid_type,
            names()
        ))),
    }
}

/// Reads the scalar grid `d` whole but for its leaf values.
pub fn load(input: &mut Input, d: &Descriptor) -> Result<Grid> {
    let (summary, tree) = read(input, d)?;
    let placement = summary
        .placement
        .clone()
        .map_err(|reason| input.unsupported(reason))?;
    let (codec, tree) =
        tree.ok_or_else(|| input.unsupported(format!("grid {:?} is not scalar", d.name)))?;
    let region = tree.active_region().ok_or_else(|| {
        input.bad(format!(
            "grid {:?} has no active voxels, so no bounding box to read",
            d.name
        ))
    })?;
    Ok(Grid {
        summary,
        codec,
        tree,
        placement,
        region,
    })
}
