//! A slab: value 1 between two z planes, 0 elsewhere, in a box of any spacing — the analytic volume of the
//! physics tests (a homogeneous slab of thickness L must give opacity 1 − exp(−σL)).
//!
//! Every level is the exact box filter of the finest: a voxel holds the fraction of its z extent inside
//! the slab, so every level carries the same optical depth under a transfer function linear in the value.

use std::sync::Arc;

use glam::Vec3;

use crate::brick::{BrickLayout, Voxel, quantize};
use crate::producer::{NodeClass, ProduceError, Producer, check_request};
use crate::render::camera::{Camera, Projection};
use crate::render::transfer::{ControlPoint, TfTables, TransferFunction, Window};
use crate::render::{RenderSettings, View};
use crate::tree::{NodeKey, TreeShape};
use crate::volume::VolumeInfo;

#[derive(Debug, Clone)]
pub struct SlabProducer {
    info: VolumeInfo,
    /// Finest-level voxel planes `z0 ≤ z < z1` hold 1.
    z0: u64,
    z1: u64,
}

impl SlabProducer {
    /// A slab over finest voxel planes `z0..z1` in a cube of the tree's virtual resolution with `spacing`.
    pub fn new(tree: TreeShape, spacing: [f64; 3], z0: u64, z1: u64) -> Self {
        let res = tree.virtual_resolution();
        let info = VolumeInfo {
            name: "slab".into(),
            tree,
            dims: [res; 3],
            spacing,
            value_range: [0.0, 1.0],
        };
        Self {
            info,
            z0: z0.min(res),
            z1: z1.min(res),
        }
    }

    /// The physics tests' slab: faces on root-voxel boundaries, so every level holds the same step
    /// function at its own resolution (box-filter values exactly 0 or 1), whose trilinear reconstruction
    /// has its kinks half a voxel from the faces — on the sample grid for steps dividing the voxel, so
    /// what remains is the renderer's own error, not the trapezoid rule's. Empty margins of ≥ 2 root
    /// voxels keep clamp-to-edge out of it.
    pub fn aligned(tree: TreeShape, spacing: [f64; 3]) -> Self {
        let span = tree.voxel_span(0);
        let root_voxels = tree.brick_size as u64;
        Self::new(
            tree,
            spacing,
            span * (root_voxels * 3 / 8),
            span * (root_voxels * 5 / 8 + 1),
        )
    }

    /// An 8×8 orthographic view looking along +z through the slab's middle, with a white transfer
    /// function `σ(x) = x·σ₁` scaled so the slab's optical depth is `optical_depth`: every pixel should
    /// then have opacity `1 − exp(−optical_depth)`. `settings` are used as given.
    pub fn head_on_view(&self, optical_depth: f32, settings: RenderSettings) -> View {
        let extent = self.info.world_extent();
        let sigma = optical_depth / self.thickness() as f32;
        let point = |value: f32, extinction: f32| ControlPoint {
            value,
            rgb: [1.0; 3],
            extinction,
        };
        let tf = TransferFunction::new(vec![point(0.0, 0.0), point(1.0, sigma)])
            .expect("two valid control points");
        View {
            camera: Camera {
                eye: Vec3::new(extent.x * 0.5, extent.y * 0.5, -1.0),
                target: Vec3::new(extent.x * 0.5, extent.y * 0.5, 0.0),
                up: Vec3::Y,
                projection: Projection::Orthographic {
                    width: extent.x * 0.8,
                },
            },
            width: 8,
            height: 8,
            tf: Arc::new(TfTables::new(&tf)),
            window: Window::IDENTITY,
            settings,
        }
    }

    /// World thickness of the slab.
    pub fn thickness(&self) -> f64 {
        (self.z1 - self.z0) as f64 * self.info.spacing[2]
    }

    /// The value of voxel plane `z` of `level` (clamped to the volume: clamp-to-edge borders).
    pub fn value(&self, level: u32, z: i64) -> f32 {
        let span = self.info.tree.voxel_span(level) as i64;
        let dims_z = self.info.dims[2] as i64;
        let z = z.clamp(0, (dims_z + span - 1) / span - 1);
        let (a, b) = (z * span, ((z + 1) * span).min(dims_z));
        let covered = (b.min(self.z1 as i64) - a.max(self.z0 as i64)).max(0);
        covered as f32 / (b - a) as f32
    }
}

impl Producer for SlabProducer {
    fn info(&self) -> &VolumeInfo {
        &self.info
    }

    fn classify(&self, key: NodeKey) -> Result<NodeClass, ProduceError> {
        check_request(&self.info, key, None)?;
        // The subtree's range: the finest planes under the node's brick, border included, are each 0 or 1.
        let m = self.info.tree.brick_size as i64;
        let span = self.info.tree.voxel_span(key.level) as i64;
        let res = self.info.dims[2] as i64;
        let first = ((key.z as i64 * m - 1) * span).max(0);
        let last = (((key.z as i64 + 1) * m + 1) * span).min(res);
        let inside = first < self.z1 as i64 && last > self.z0 as i64;
        let outside = first < self.z0 as i64 || last > self.z1 as i64;
        let terminal = key.level == self.info.tree.finest_level();
        Ok(match (inside, outside) {
            (true, false) => NodeClass::constant(1.0),
            (false, _) => NodeClass::constant(0.0),
            (true, true) => NodeClass::data(0.0, 1.0, terminal),
        })
    }

    fn produce_brick(&self, key: NodeKey, brick: &mut [Voxel]) -> Result<(), ProduceError> {
        check_request(&self.info, key, Some(brick.len()))?;
        let e = BrickLayout::new(self.info.tree.brick_size).edge();
        for bz in 0..e {
            let z = key.z as i64 * self.info.tree.brick_size as i64 + bz as i64 - 1;
            brick[bz * e * e..(bz + 1) * e * e].fill(quantize(self.value(key.level, z)));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::producer::conformance::{self, ConformanceOptions};

    #[test]
    fn passes_conformance() {
        for (n, m, depth) in [(2, 4, 4), (3, 5, 3)] {
            let tree = TreeShape::new(n, m, depth).expect("tree");
            let res = tree.virtual_resolution();
            let slab = SlabProducer::new(tree, [1.0, 1.0, 0.5], res / 3, res / 2);
            conformance::check(
                &slab,
                &ConformanceOptions {
                    mip_tolerance: Some(1.5 / 65535.0),
                    ..Default::default()
                },
            );
        }
    }
}
