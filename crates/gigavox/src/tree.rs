//! Geometry of the N³-tree: branching factor N, brick edge M, depth D, node keys and child indices. The
//! level-of-detail rule (which level a ray samples) is not here: it is [`crate::render::lod`].
//!
//! The tree covers the unit cube of *tree space* `[0,1]³`. Level 0 is the root; a node at level `l` covers a
//! cube of edge `N^-l` and owns a brick of `M³` voxels, so level `l` has `M·N^l` voxels per axis and the
//! finest level `D−1` has the *virtual resolution* `M·N^(D−1)`. A volume's voxel `(i,j,k)` is voxel
//! `(i,j,k)` of the finest level: tree space is index space scaled by `1 / virtual_resolution`, and world
//! space is index space scaled per axis by the voxel spacing (see [`crate::volume::VolumeInfo`]).

use std::fmt;

use thiserror::Error;

/// Largest virtual resolution accepted: tree-space coordinates are `f32` on both backends, whose 24-bit
/// mantissa still resolves a finest voxel (with sub-voxel precision to spare) below this size.
pub const MAX_VIRTUAL_RESOLUTION: u64 = 1 << 22;

/// Largest brick edge: a brick with its border must fit one 10-bit slot coordinate range of the brick pool
/// texture many times over, and 128 already means 2 MiB bricks.
pub const MAX_BRICK_SIZE: u32 = 128;

#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum TreeError {
    #[error("branching factor N must be 2, 3 or 4 (got {0})")]
    BadBranching(u32),
    #[error("brick size M must be between 4 and {MAX_BRICK_SIZE} voxels (got {0})")]
    BadBrickSize(u32),
    #[error("tree depth must be at least 1 (got {0})")]
    BadDepth(u32),
    #[error(
        "virtual resolution {resolution} (M={m}, N={n}, depth {depth}) exceeds the supported {MAX_VIRTUAL_RESOLUTION}"
    )]
    TooDeep {
        m: u32,
        n: u32,
        depth: u32,
        resolution: u64,
    },
}

/// The shape of an N³-tree. Invariant (checked by [`TreeShape::new`]): `n ∈ {2,3,4}`, `4 ≤ m ≤ 128`,
/// `depth ≥ 1`, `m·n^(depth−1) ≤ MAX_VIRTUAL_RESOLUTION`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct TreeShape {
    /// Branching factor per axis (N): every node has N³ children.
    pub n: u32,
    /// Brick edge in voxels (M), without the border.
    pub brick_size: u32,
    /// Number of levels (D); level `depth − 1` is the finest.
    pub depth: u32,
}

impl TreeShape {
    pub fn new(n: u32, brick_size: u32, depth: u32) -> Result<Self, TreeError> {
        if !(2..=4).contains(&n) {
            return Err(TreeError::BadBranching(n));
        }
        if !(4..=MAX_BRICK_SIZE).contains(&brick_size) {
            return Err(TreeError::BadBrickSize(brick_size));
        }
        if depth == 0 {
            return Err(TreeError::BadDepth(depth));
        }
        let resolution = (n as u64)
            .checked_pow(depth - 1)
            .and_then(|p| p.checked_mul(brick_size as u64))
            .unwrap_or(u64::MAX);
        if resolution > MAX_VIRTUAL_RESOLUTION {
            return Err(TreeError::TooDeep {
                m: brick_size,
                n,
                depth,
                resolution,
            });
        }
        Ok(Self {
            n,
            brick_size,
            depth,
        })
    }

    /// A tree deeper than [`MAX_VIRTUAL_RESOLUTION`] allows, for self-similar scenes (the recursive
    /// fractal): only node coordinates must fit their `u32` (`N^(depth−1) < 2³²`). Tree-space
    /// coordinates are still `f32`, so away from the origin a view resolves about `2^-22` of the cube;
    /// views zooming towards the corner `(0,0,0)` keep full relative precision at every level (the
    /// casters descend with `lo + c·size`, exact there).
    pub fn deep(n: u32, brick_size: u32, depth: u32) -> Result<Self, TreeError> {
        Self::new(n, brick_size, 1)?;
        if depth == 0 {
            return Err(TreeError::BadDepth(depth));
        }
        let nodes = (n as u64).checked_pow(depth - 1).unwrap_or(u64::MAX);
        if nodes > u32::MAX as u64 {
            return Err(TreeError::TooDeep {
                m: brick_size,
                n,
                depth,
                resolution: nodes.saturating_mul(brick_size as u64),
            });
        }
        Ok(Self {
            n,
            brick_size,
            depth,
        })
    }

    /// The shallowest tree with branching `n` and bricks of `brick_size` whose finest level has at least
    /// `max_dim` voxels per axis.
    pub fn covering(n: u32, brick_size: u32, max_dim: u64) -> Result<Self, TreeError> {
        // Validates N and M first: with N ≤ 1 the loop below would never grow.
        Self::new(n, brick_size, 1)?;
        let mut depth = 1;
        let mut resolution = brick_size as u64;
        while resolution < max_dim {
            depth += 1;
            resolution = resolution.saturating_mul(n as u64);
            if resolution > MAX_VIRTUAL_RESOLUTION {
                return Err(TreeError::TooDeep {
                    m: brick_size,
                    n,
                    depth,
                    resolution,
                });
            }
        }
        Self::new(n, brick_size, depth)
    }

    /// Children per node, N³; also the number of nodes in a node tile.
    pub fn tile_nodes(&self) -> u32 {
        self.n * self.n * self.n
    }

    /// Nodes per axis at `level`: N^level.
    pub fn nodes_per_axis(&self, level: u32) -> u64 {
        (self.n as u64).pow(level)
    }

    /// Voxels per axis at `level`: M·N^level.
    pub fn level_resolution(&self, level: u32) -> u64 {
        self.brick_size as u64 * self.nodes_per_axis(level)
    }

    /// Voxels per axis at the finest level: M·N^(D−1).
    pub fn virtual_resolution(&self) -> u64 {
        self.level_resolution(self.depth - 1)
    }

    pub fn finest_level(&self) -> u32 {
        self.depth - 1
    }

    /// How many finest-level voxels one voxel of `level` spans per axis: N^(D−1−level).
    pub fn voxel_span(&self, level: u32) -> u64 {
        self.nodes_per_axis(self.depth - 1 - level)
    }
}

impl fmt::Display for TreeShape {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "N={} M={} depth={} ({}³ virtual)",
            self.n,
            self.brick_size,
            self.depth,
            self.virtual_resolution()
        )
    }
}

/// A node of the full (virtual) tree: its level and its integer coordinates among the `N^level` nodes per
/// axis of that level.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
pub struct NodeKey {
    pub level: u32,
    pub x: u32,
    pub y: u32,
    pub z: u32,
}

impl NodeKey {
    pub const ROOT: NodeKey = NodeKey {
        level: 0,
        x: 0,
        y: 0,
        z: 0,
    };

    pub fn new(level: u32, x: u32, y: u32, z: u32) -> Self {
        Self { level, x, y, z }
    }

    pub fn coords(&self) -> [u32; 3] {
        [self.x, self.y, self.z]
    }

    /// The child of this node with in-tile index `child` (x fastest: `child = cx + N·(cy + N·cz)`).
    pub fn child(&self, n: u32, child: u32) -> NodeKey {
        let [cx, cy, cz] = child_offset(n, child);
        NodeKey {
            level: self.level + 1,
            x: self.x * n + cx,
            y: self.y * n + cy,
            z: self.z * n + cz,
        }
    }

    pub fn parent(&self, n: u32) -> Option<NodeKey> {
        (self.level > 0).then(|| NodeKey {
            level: self.level - 1,
            x: self.x / n,
            y: self.y / n,
            z: self.z / n,
        })
    }

    /// This node's index within its parent's tile.
    pub fn index_in_parent(&self, n: u32) -> u32 {
        child_index(n, [self.x % n, self.y % n, self.z % n])
    }

    /// The first voxel (per axis) of this node's brick in the level's voxel grid, border excluded.
    pub fn first_voxel(&self, brick_size: u32) -> [i64; 3] {
        self.coords().map(|c| c as i64 * brick_size as i64)
    }
}

impl fmt::Display for NodeKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "L{}({},{},{})", self.level, self.x, self.y, self.z)
    }
}

/// In-tile index of the child at offset `(cx, cy, cz)`, each `< n`; x fastest.
pub fn child_index(n: u32, [cx, cy, cz]: [u32; 3]) -> u32 {
    debug_assert!(cx < n && cy < n && cz < n);
    cx + n * (cy + n * cz)
}

/// Inverse of [`child_index`].
pub fn child_offset(n: u32, child: u32) -> [u32; 3] {
    debug_assert!(child < n * n * n);
    [child % n, (child / n) % n, child / (n * n)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn child_index_round_trips_for_n2_and_n3() {
        for n in [2, 3, 4] {
            let mut seen = vec![false; (n * n * n) as usize];
            for i in 0..n * n * n {
                let off = child_offset(n, i);
                assert_eq!(child_index(n, off), i);
                seen[i as usize] = true;
            }
            assert!(seen.iter().all(|&s| s));
            // x fastest
            assert_eq!(child_offset(n, 1), [1, 0, 0]);
            assert_eq!(child_offset(n, n), [0, 1, 0]);
            assert_eq!(child_offset(n, n * n), [0, 0, 1]);
        }
    }

    #[test]
    fn keys_parent_child_round_trip() {
        for n in [2u32, 3] {
            let key = NodeKey::new(3, 5, 1, 7 % n.pow(3));
            for c in 0..n * n * n {
                let child = key.child(n, c);
                assert_eq!(child.parent(n), Some(key));
                assert_eq!(child.index_in_parent(n), c);
            }
        }
        assert_eq!(NodeKey::ROOT.parent(2), None);
    }

    #[test]
    fn shapes_and_resolutions() {
        let t = TreeShape::new(3, 27, 7).unwrap();
        assert_eq!(t.virtual_resolution(), 27 * 729);
        assert_eq!(t.tile_nodes(), 27);
        assert_eq!(t.voxel_span(0), 729);
        let c = TreeShape::covering(2, 8, 100).unwrap();
        assert_eq!(c.depth, 5); // 8·2^4 = 128 ≥ 100 > 64
        assert_eq!(TreeShape::covering(2, 8, 8).unwrap().depth, 1);
        assert!(TreeShape::new(5, 8, 2).is_err());
        assert_eq!(
            TreeShape::covering(1, 8, 100),
            Err(TreeError::BadBranching(1))
        );
        assert!(TreeShape::new(2, 3, 2).is_err());
        assert!(TreeShape::new(2, 8, 0).is_err());
        assert!(TreeShape::new(2, 8, 40).is_err());
    }
}
