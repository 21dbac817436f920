//! The on-disk layout of a gigavox store: an OME-Zarr 0.5 (Zarr v3) multiscale image plus gigavox's own
//! attributes and per-brick statistics.
//!
//! ```text
//! OUTPUT.zarr/
//!   zarr.json        group; attributes "ome" (OME-Zarr 0.5 multiscales) and "gigavox" (GigavoxAttrs)
//!   0/ … L−1/        level k: array [z, y, x] in the source dtype, reduced by N^k per axis (box filter,
//!                    gigavox::mip::reduce); chunk (brick) M³, shards of S³ chunks, zstd per chunk
//!   k/gigavox_stats/ array [bz, by, bx, 2] in the source dtype: (min, max) of brick (bx, by, bz) of level
//!                    k over its region WITH its 1-voxel border, clamped to the level (clamp-to-edge) —
//!                    exactly the voxels the renderer's brick holds, so it classifies nodes from it alone
//! ```
//!
//! **Where the statistics live.** Generic readers list a group's children and take them for the image:
//! napari's builtin zarr reader opens the first child *group* it finds, and every child *array* would
//! join the multiscale list. So the statistics are no child of the root group: each level's array sits
//! under that level's folder (`0/gigavox_stats`), where zarr-python, ome-zarr-py and napari never look
//! (an array has no children in Zarr v3; its folder holds only `zarr.json` and `c/`). Stores of format
//! version 1 kept them in a `stats` group (`stats/k`); readers still find them there
//! ([`stats_paths`]).
//!
//! Statistics stay in the source dtype (not normalised) because normalisation of f32 data depends on the
//! data range, which is only known once the whole volume has been read.
//!
//! **Coordinates.** OME-Zarr maps array index `i` of level k to `i·scale + translation` and places the
//! voxel's centre there. With `scale = spacing·N^k` and `translation = ½·spacing·N^k`, voxel `j` of level k
//! has its centre at `(j+½)·spacing·N^k`: the centre of the N^k level-0 voxels it covers, and for level 0
//! exactly docs/ARCHITECTURE.md's world convention `(i+½)·spacing`. A volume placed elsewhere (an
//! OpenVDB grid's transform) adds its `origin` (the world position of its low corner) to every
//! translation and records it in [`GigavoxAttrs::origin`]; the renderer draws every volume from 0, so
//! the origin is metadata that a converted store keeps and `info` shows. Axes are `z, y, x` (OME order); gigavox's dims
//! and spacing are `x, y, z`, so the two are reversed between them.

use gigavox::mip::DType;
use serde::{Deserialize, Serialize};

/// Version of this layout, stored in [`GigavoxAttrs::format_version`].
pub const FORMAT_VERSION: u32 = 2;

/// Path of level `k`'s array.
pub fn level_path(k: usize) -> String {
    format!("/{k}")
}

/// Path of level `k`'s statistics array, where `convert` writes it.
pub fn stats_path(k: usize) -> String {
    format!("/{k}/gigavox_stats")
}

/// Where readers look for level `k`'s statistics, in order: today's path, then format version 1's
/// `stats` group.
pub fn stats_paths(k: usize) -> [String; 2] {
    [stats_path(k), format!("/stats/{k}")]
}

/// OME-Zarr's units of length (UDUNITS-2 names, as the specification lists them for space axes).
pub const SPACE_UNITS: [&str; 26] = [
    "angstrom",
    "attometer",
    "centimeter",
    "decimeter",
    "exameter",
    "femtometer",
    "foot",
    "gigameter",
    "hectometer",
    "inch",
    "kilometer",
    "megameter",
    "meter",
    "micrometer",
    "mile",
    "millimeter",
    "nanometer",
    "parsec",
    "petameter",
    "picometer",
    "terameter",
    "yard",
    "yoctometer",
    "yottameter",
    "zeptometer",
    "zettameter",
];

/// The OME-Zarr unit name of `s`: one of [`SPACE_UNITS`] (any case) or a usual symbol (`mm`, `um`,
/// `µm`, `nm`, `cm`, `m`, `pm`, `Å`); `None` for anything else.
pub fn space_unit(s: &str) -> Option<&'static str> {
    let lower = s.trim().to_lowercase();
    let symbol = match lower.as_str() {
        "m" => Some("meter"),
        "cm" => Some("centimeter"),
        "mm" => Some("millimeter"),
        "um" | "µm" | "μm" | "micron" | "microns" => Some("micrometer"),
        "nm" => Some("nanometer"),
        "pm" => Some("picometer"),
        "å" | "a" => Some("angstrom"),
        _ => None,
    };
    symbol.or_else(|| {
        let name = lower.strip_suffix('s').unwrap_or(&lower);
        SPACE_UNITS.iter().copied().find(|u| *u == name)
    })
}

/// The `gigavox` attribute of the root group.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GigavoxAttrs {
    pub format_version: u32,
    /// Tree branching factor N: level k is reduced by N^k.
    pub n: u32,
    /// Brick edge M, also the chunk edge of every level.
    pub brick_size: u32,
    /// Chunks per shard edge.
    pub shard: u32,
    pub dtype: DType,
    /// Level-0 dims, (x, y, z).
    pub dims: [u64; 3],
    /// Level-0 spacing, (x, y, z).
    pub spacing: [f64; 3],
    /// World position of the volume's low corner, (x, y, z); absent (zero) in stores of unplaced
    /// volumes and in stores written before it was recorded.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub origin: [f64; 3],
    pub levels: u32,
    /// The values normalised 0 and 1 stand for: the dtype's natural range for integers, the data's
    /// min/max for f32 (gigavox::volume::VolumeInfo::value_range).
    pub value_range: [f64; 2],
    /// The data's own min and max.
    pub data_range: [f64; 2],
    /// Every chunk of every level was written (also those equal to the fill value), so a missing chunk
    /// means a damaged store rather than fill.
    pub all_chunks_written: bool,
}

fn is_zero(v: &[f64; 3]) -> bool {
    v.iter().all(|&x| x == 0.0)
}

/// The value range normalisation uses for `dtype` given the data's own range: the dense producer's rule.
pub fn value_range(dtype: DType, data_range: [f64; 2]) -> [f64; 2] {
    dtype.value_range(data_range)
}

/// The OME-Zarr 0.5 `ome` attribute for `levels` levels of a volume with `spacing` (x, y, z) whose low
/// corner is at `origin`.
pub fn ome_attrs(
    name: &str,
    spacing: [f64; 3],
    origin: [f64; 3],
    n: u32,
    levels: usize,
    unit: Option<&str>,
) -> serde_json::Value {
    let axis = |a: &str| {
        let mut v = serde_json::json!({"name": a, "type": "space"});
        if let Some(u) = unit {
            v["unit"] = serde_json::Value::String(u.to_owned());
        }
        v
    };
    let datasets: Vec<_> = (0..levels)
        .map(|k| {
            let f = (n as f64).powi(k as i32);
            let scale = [spacing[2] * f, spacing[1] * f, spacing[0] * f];
            let corner = [origin[2], origin[1], origin[0]];
            let translation = [0, 1, 2].map(|a| corner[a] + 0.5 * scale[a]);
            serde_json::json!({
                "path": k.to_string(),
                "coordinateTransformations": [
                    {"type": "scale", "scale": scale},
                    {"type": "translation", "translation": translation},
                ],
            })
        })
        .collect();
    serde_json::json!({
        "version": "0.5",
        "multiscales": [{
            "name": name,
            "axes": [axis("z"), axis("y"), axis("x")],
            "datasets": datasets,
            "type": "mean",
            "metadata": {"method": "gigavox::mip::reduce", "description": "box filter of N^3 voxels"},
        }],
    })
}
