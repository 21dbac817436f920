//! Brick geometry shared by every producer: which level voxel each brick voxel holds, the real extent of a
//! level, and the ball that bounds a brick for Lipschitz classification.
//!
//! One mapping serves all producers (and the conformance suite that checks them): brick voxel
//! `b ∈ [0, M+2)` of node `key` holds level voxel `key·M + b − 1`, clamped to `[0, level_dims − 1]` per
//! axis. The clamp is *clamp-to-edge*: at the volume boundary (and, for a volume smaller than its tree,
//! at the level's own dims) the border and any interior voxel beyond the real extent replicate the
//! nearest voxel inside. Neighbouring bricks therefore agree on every shared voxel, and trilinear filtering
//! never reads anything a neighbour would not.

use crate::brick::{BrickLayout, Voxel, dequantize, quantize};
use crate::producer::NodeClass;
use crate::tree::{NodeKey, TreeShape};
use crate::volume::VolumeInfo;

/// The level voxel that index `index` (possibly outside the level) reads: clamp-to-edge into `[0, dim)`.
#[inline]
pub fn clamp_to_edge(index: i64, dim: u64) -> u64 {
    debug_assert!(dim > 0, "a level has at least one voxel per axis");
    index.clamp(0, dim as i64 - 1) as u64
}

/// Real extent of `level` in its own voxels: `ceil(dims / N^(D−1−level))` per axis, the dims that
/// repeated box reduction by N ([`crate::mip::reduced_dims`]) gives. Beyond it a level holds no data.
pub fn level_dims(info: &VolumeInfo, level: u32) -> [u64; 3] {
    let span = info.tree.voxel_span(level);
    info.dims.map(|d| d.div_ceil(span))
}

/// Whether `key`'s region (border excluded) lies entirely outside `level_dims`: such a node is outside
/// the real volume, so it is `Empty` by definition.
pub fn beyond_dims(key: NodeKey, brick_size: u32, level_dims: [u64; 3]) -> bool {
    key.first_voxel(brick_size)
        .iter()
        .zip(level_dims)
        .any(|(&first, dim)| first as u64 >= dim)
}

/// The level voxel indices a brick reads along each axis ([`clamp_to_edge`] of `key·M + b − 1`),
/// computed once per brick so fill loops only index.
#[derive(Debug, Clone)]
pub struct BrickAxes {
    axes: [Vec<u64>; 3],
}

impl BrickAxes {
    pub fn new(key: NodeKey, brick_size: u32, level_dims: [u64; 3]) -> Self {
        let edge = BrickLayout::new(brick_size).edge() as i64;
        let first = key.first_voxel(brick_size);
        let axes = std::array::from_fn(|a| {
            (0..edge)
                .map(|b| clamp_to_edge(first[a] + b - 1, level_dims[a]))
                .collect()
        });
        Self { axes }
    }

    /// Level voxel index of each brick voxel along `axis` (0 = x), `M+2` entries.
    #[inline]
    pub fn axis(&self, axis: usize) -> &[u64] {
        &self.axes[axis]
    }

    /// Tree-space centre of each brick voxel along `axis` at a level of `resolution` voxels per axis:
    /// `(index + ½) / resolution`. For the procedural producers, whose volume is the unit cube.
    pub fn centres(&self, axis: usize, resolution: u64) -> Vec<f64> {
        let inv = 1.0 / resolution as f64;
        self.axes[axis]
            .iter()
            .map(|&i| (i as f64 + 0.5) * inv)
            .collect()
    }
}

/// Calls `fill(y, z, row)` for every x-row of a brick of edge `edge`, so producers can hoist per-row work
/// out of the innermost loop.
#[inline]
pub fn fill_rows(
    brick: &mut [Voxel],
    edge: usize,
    mut fill: impl FnMut(usize, usize, &mut [Voxel]),
) {
    debug_assert_eq!(brick.len(), edge * edge * edge);
    for (r, row) in brick.chunks_exact_mut(edge).enumerate() {
        fill(r % edge, r / edge, row);
    }
}

/// A ball in tree space that contains every voxel centre of a node's brick, border included, and every
/// voxel centre of its descendants' bricks: the node's cube grown by one voxel of its level on every side
/// fits inside it. Producers whose density is Lipschitz in position classify a node from one evaluation
/// at `centre` and this `radius`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeBall {
    pub centre: [f64; 3],
    pub radius: f64,
}

impl NodeBall {
    /// Radius `√3·(M/2 + 1)` voxels of the node's level: the node's half-diagonal plus one voxel of border
    /// margin on every axis (the brick's outermost centres are only `½` voxel beyond the node, so half a
    /// voxel is left for rounding).
    pub fn new(tree: &TreeShape, key: NodeKey) -> Self {
        let voxel = 1.0 / tree.level_resolution(key.level) as f64;
        let node = tree.brick_size as f64 * voxel;
        let centre = key.coords().map(|c| (c as f64 + 0.5) * node);
        let radius = 3f64.sqrt() * (0.5 * node + voxel);
        Self { centre, radius }
    }

    /// Distance from the ball's centre to `p`.
    pub fn distance_to(&self, p: [f64; 3]) -> f64 {
        let d = [0, 1, 2].map(|a| p[a] - self.centre[a]);
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
    }
}

/// The class of a procedural node whose normalised values are known to lie in `[lo, hi]`: `Empty` when
/// every value stores as voxel 0, `Constant` when every value stores as the same voxel, else `Data` with
/// the bounds of the stored voxels. Bounds are taken after quantization, which is monotone, so they bound
/// the brick exactly as stored.
pub fn procedural_class(lo: f64, hi: f64, terminal: bool) -> NodeClass {
    debug_assert!(lo <= hi, "range [{lo}, {hi}] is inverted");
    let (qlo, qhi) = (quantize(lo as f32), quantize(hi as f32));
    if qhi == 0 {
        NodeClass::EMPTY
    } else if qlo == qhi {
        NodeClass::constant(dequantize(qlo))
    } else {
        stored_data(lo, hi, terminal)
    }
}

/// `Data` bounding the stored voxels of values in `[lo, hi]`: the bounds after quantization.
pub fn stored_data(lo: f64, hi: f64, terminal: bool) -> NodeClass {
    let stored = |v: f64| dequantize(quantize(v as f32));
    NodeClass::data(stored(lo), stored(hi), terminal)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::producer::Content;

    #[test]
    fn axes_clamp_to_the_edge_at_both_ends() {
        // M=4, level dims 6: node 0 reads −1..4 → [0,0,1,2,3,4]; node 1 reads 3..8 → [3,4,5,5,5,5].
        let axes = BrickAxes::new(NodeKey::new(1, 0, 1, 0), 4, [6, 6, 6]);
        assert_eq!(axes.axis(0), &[0, 0, 1, 2, 3, 4]);
        assert_eq!(axes.axis(1), &[3, 4, 5, 5, 5, 5]);
        let c = axes.centres(1, 8);
        assert!((c[0] - 3.5 / 8.0).abs() < 1e-12);
        assert!(beyond_dims(NodeKey::new(1, 2, 0, 0), 4, [8, 6, 6]));
        assert!(!beyond_dims(NodeKey::new(1, 1, 0, 0), 4, [5, 6, 6]));
    }

    #[test]
    fn level_dims_are_the_repeated_ceiling() {
        let tree = TreeShape::covering(2, 4, 20).expect("valid shape");
        let mut info = VolumeInfo::unit_cube("t", tree);
        info.dims = [20, 7, 13];
        assert_eq!(level_dims(&info, 3), [20, 7, 13]);
        assert_eq!(level_dims(&info, 2), [10, 4, 7]);
        assert_eq!(level_dims(&info, 1), [5, 2, 4]);
        assert_eq!(level_dims(&info, 0), [3, 1, 2]);
    }

    #[test]
    fn the_node_ball_contains_the_grown_cube() {
        let tree = TreeShape::new(3, 5, 3).expect("valid shape");
        let key = NodeKey::new(2, 4, 0, 8);
        let ball = NodeBall::new(&tree, key);
        let voxel = 1.0 / tree.level_resolution(2) as f64;
        let lo = key.first_voxel(5).map(|f| (f - 1) as f64 * voxel);
        let hi = key.first_voxel(5).map(|f| (f + 6) as f64 * voxel);
        for corner in 0..8 {
            let p = [0, 1, 2].map(|a| if corner >> a & 1 == 0 { lo[a] } else { hi[a] });
            assert!(ball.distance_to(p) <= ball.radius + 1e-12);
        }
    }

    #[test]
    fn procedural_classes_follow_the_stored_voxels() {
        assert_eq!(procedural_class(0.0, 1e-6, false), NodeClass::EMPTY);
        assert_eq!(
            procedural_class(0.999_999_9, 1.0, false),
            NodeClass::constant(1.0)
        );
        let c = procedural_class(0.25, 0.5, false);
        assert!(matches!(c.content, Content::Data { min, max }
            if (min - 0.25).abs() < 1e-5 && (max - 0.5).abs() < 1e-5));
        assert!(!c.terminal);
    }
}
