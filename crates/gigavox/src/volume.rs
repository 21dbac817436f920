//! What a volume is to the renderer: its tree, its real extent, its voxel spacing and its value range.
//!
//! World space (docs/ARCHITECTURE.md, "Spaces and conventions"): a volume of `dims` voxels with
//! `spacing` occupies `[0, dims·spacing]`; voxel `(i,j,k)` has its centre at
//! `((i+½)·sx, (j+½)·sy, (k+½)·sz)`. The tree's finest level is the volume's voxel grid, so the tree cube `[0,1]³` spans `virtual_resolution·spacing` in world space and everything
//! beyond `dims` is outside the volume: rays are clipped to the real bounds and never see it.

use glam::Vec3;

use crate::tree::TreeShape;

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VolumeInfo {
    /// Human-readable name (scene or file).
    pub name: String,
    pub tree: TreeShape,
    /// Real extent in finest-level voxels, each `≤ tree.virtual_resolution()`.
    pub dims: [u64; 3],
    /// World size of one finest-level voxel per axis (mm for medical data; `1/virtual_resolution` for the
    /// procedural scenes in the unit cube).
    pub spacing: [f64; 3],
    /// The data values that normalised 0 and 1 stand for (the dtype's range, or the data's min/max).
    pub value_range: [f64; 2],
}

impl VolumeInfo {
    /// A procedural scene filling the unit cube with the whole tree.
    pub fn unit_cube(name: impl Into<String>, tree: TreeShape) -> Self {
        let res = tree.virtual_resolution();
        Self {
            name: name.into(),
            tree,
            dims: [res; 3],
            spacing: [1.0 / res as f64; 3],
            value_range: [0.0, 1.0],
        }
    }

    /// World-space size of the real volume: `dims · spacing`.
    pub fn world_extent(&self) -> Vec3 {
        Vec3::new(
            (self.dims[0] as f64 * self.spacing[0]) as f32,
            (self.dims[1] as f64 * self.spacing[1]) as f32,
            (self.dims[2] as f64 * self.spacing[2]) as f32,
        )
    }

    /// World-space size of the tree cube (`[0,1]³` in tree space).
    pub fn tree_extent(&self) -> Vec3 {
        let r = self.tree.virtual_resolution() as f64;
        Vec3::new(
            (r * self.spacing[0]) as f32,
            (r * self.spacing[1]) as f32,
            (r * self.spacing[2]) as f32,
        )
    }

    /// World width of a voxel at `level`, taking the widest axis (a conservative footprint for LOD).
    pub fn voxel_world_size(&self, level: u32) -> f32 {
        let widest = self.spacing.iter().cloned().fold(0.0, f64::max);
        (widest * self.tree.voxel_span(level) as f64) as f32
    }

    /// Maps a data value to its normalised value.
    pub fn normalise(&self, value: f64) -> f64 {
        let [lo, hi] = self.value_range;
        if hi > lo {
            (value - lo) / (hi - lo)
        } else {
            0.0
        }
    }

    /// Maps a normalised value back to data units.
    pub fn denormalise(&self, normalised: f64) -> f64 {
        let [lo, hi] = self.value_range;
        lo + normalised * (hi - lo)
    }
}
