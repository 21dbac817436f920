//! The recursive fractal (GigaVoxels §7): one 81³ brick `B` used at every level of a 27-tree (N = 3).
//!
//! **Recursion rule.** The root is `B` over the unit cube. A data node's child `c = (cx,cy,cz)` (each
//! 0..3) is `Empty` exactly when `B`'s 27³ sub-block at `27·c` is all zero, and a data node again
//! otherwise; a data node's brick is `B` at the node's own scale. Nodes of level `levels − 1` are
//! terminal. So a node at level `l` with base-3 coordinate digits `(x_j, y_j, z_j)` is data iff every
//! digit triple names a non-zero sub-block of `B`, and the subtree of any data node is the whole tree one
//! level down: the scene is exactly self-similar (a corner sub-cube scaled by 3^k is the cube).
//!
//! **Borders: one brick (the paper's).** Every data node's brick is `B` with the border a data neighbour
//! would give it: `B`'s opposite layer (edge line, corner voxel) in each of the 26 directions, whether
//! that neighbour is data or empty; at the edge of the cube, the nearest voxel inside (clamp-to-edge).
//! So every data node away from the cube's faces shares one brick, and [`Producer::brick_content`] names
//! at most 64 contents (which of a node's sides lie on the cube's faces) — for the Menger brick, whose opposite faces are
//! equal to its own, exactly one: a dive produces the root's brick and nothing else. This is what §7 of
//! the paper builds ("one 81³ brick used recursively"). The cost is in the outermost half voxel of a
//! node next to an *empty* neighbour (a hole): trilinear filtering there reads `B`'s layer instead of 0,
//! so the solid keeps its density up to the node's face instead of falling to half of it there; the
//! surface stays at the face. Exact borders (the producer contract that [`crate::producer::conformance`]
//! checks: 0 next to an empty neighbour) are [`FractalProducer::with_exact_borders`]; they make the
//! brick depend on the node's 26-neighbourhood, and the Menger sponge has 312 distinct ones (4 levels
//! and deeper), each produced when a view first sees it, so an exact dive keeps producing now and then.
//!
//! **Shared subtrees.** Below a data node, the recursion rule makes every child's class depend on its
//! index and level only, and the border rule makes every data child's brick depend on which of the
//! cube's faces it touches (a child touches the faces its parent touches on the axes where it is the
//! first or last child), so the whole subtree of a data node is determined by its level and its face
//! mask. [`Producer::subtree_content`] names it by the level and a canonical id of the mask: masks
//! whose subtrees cannot be told apart (equal brick contents and equal ids child by child, level by
//! level, computed once from the brick) get one id. For the Menger brick, whose bricks are all one,
//! every data node of a level has the same subtree: a dive holds one node tile per level. With exact
//! borders a brick depends on which of its 26 neighbours are data too; a child's neighbours are its
//! siblings or children of its parent's neighbours, so the subtree is determined by the level, the face
//! mask and the data-ness of the 26 neighbours, which the key packs instead (no canonical merging).
//!
//! **Not a mip pyramid.** A child's `B`, box-filtered, is not its parent's sub-block (for the Menger
//! brick the mean drops by 20/27 per level; the finite sponge of [`crate::producer::menger`] models
//! that exactly instead). This is the paper's construction: detail is added at every level without end.
//! The conformance suite runs with the prefilter check at the tolerance [`menger_mean_gap`] states.
//!
//! **Brick files** (`--brick-file`): raw 81³ voxels, x fastest, either u8 (531 441 bytes) or u16
//! little-endian (1 062 882 bytes), told apart by the file's size and normalised by the type's range.

use thiserror::Error;

use crate::brick::{BrickLayout, Voxel, quantize};
use crate::producer::{ContentKey, NodeClass, ProduceError, Producer, check_request};
use crate::tree::{NodeKey, TreeError, TreeShape};
use crate::volume::VolumeInfo;

/// The fractal's brick edge: 81 = 3⁴ voxels, four Menger iterations.
pub const FRACTAL_BRICK: u32 = 81;
const M: usize = FRACTAL_BRICK as usize;
/// Edge of one child's sub-block of `B`.
const SUB: usize = M / 3;

#[derive(Debug, Error)]
pub enum FractalError {
    #[error(
        "a fractal brick file holds 81³ voxels, x fastest: {u8} bytes (u8) or {u16} bytes (u16 little-endian); this one has {got}",
        u8 = M * M * M,
        u16 = 2 * M * M * M
    )]
    BadBrickFile { got: usize },
    #[error("fractal levels must be 1 to 21 (3^20 nodes per axis fit the node keys), got {0}")]
    BadLevels(u32),
    #[error("no fractal tree of {levels} levels: {source}")]
    Tree {
        levels: u32,
        #[source]
        source: TreeError,
    },
}

#[derive(Debug, Clone)]
pub struct FractalProducer {
    info: VolumeInfo,
    /// `B`'s 81³ voxels, x fastest.
    brick: Vec<Voxel>,
    /// Which of the 27 children of a data node are data (x fastest).
    child_is_data: [bool; 27],
    /// Per direction (index as in `border_sources`) and source (`source_index`): a small id, equal for
    /// two sources exactly when they give that border region the same voxels (the Menger brick's
    /// opposite faces are equal, so "data neighbour" and "clamped" read alike there).
    region_ids: [[u8; 28]; 27],
    min: f32,
    max: f32,
    /// Borders next to empty neighbours are 0 (the producer contract) instead of `B`'s (module docs).
    exact_borders: bool,
    /// Per level and face mask ([`FractalProducer::faces`]): the canonical id of a data node's subtree
    /// with `B`'s borders (module docs). Zero at the finest level, which has no subtree.
    subtree_ids: Vec<[u8; 64]>,
}

/// Whether voxel `(i,j,k)` of the level-4 Menger sponge at 81³ is solid: no base-3 digit position has
/// two or more coordinates equal to 1.
fn menger_solid(mut i: usize, mut j: usize, mut k: usize) -> bool {
    for _ in 0..4 {
        let ones = (i % 3 == 1) as u32 + (j % 3 == 1) as u32 + (k % 3 == 1) as u32;
        if ones >= 2 {
            return false;
        }
        i /= 3;
        j /= 3;
        k /= 3;
    }
    true
}

/// The mean gap between a Menger brick and its children's mean: `(20/27)^4·(1 − 20/27)` ≈ 0.078. The
/// conformance suite's prefilter check must allow it (see the module docs).
pub fn menger_mean_gap() -> f32 {
    let d = 20.0f64 / 27.0;
    (d.powi(4) * (1.0 - d)) as f32
}

impl FractalProducer {
    /// The Menger brick (level-4 sponge, solid 1, holes 0) used recursively for `levels` levels.
    pub fn menger(levels: u32) -> Result<Self, FractalError> {
        let mut brick = vec![0; M * M * M];
        for k in 0..M {
            for j in 0..M {
                for i in 0..M {
                    if menger_solid(i, j, k) {
                        brick[i + M * (j + M * k)] = u16::MAX;
                    }
                }
            }
        }
        Self::from_brick(brick, levels, "fractal")
    }

    /// Reads a brick file's bytes (see the module docs for the format).
    pub fn brick_from_bytes(bytes: &[u8]) -> Result<Vec<Voxel>, FractalError> {
        let n = M * M * M;
        if bytes.len() == n {
            Ok(bytes.iter().map(|&b| quantize(b as f32 / 255.0)).collect())
        } else if bytes.len() == 2 * n {
            Ok(bytes
                .chunks_exact(2)
                .map(|c| u16::from_le_bytes([c[0], c[1]]))
                .collect())
        } else {
            Err(FractalError::BadBrickFile { got: bytes.len() })
        }
    }

    /// `brick` (81³ normalised unorm16 voxels, x fastest) used recursively for `levels` levels.
    pub fn from_brick(brick: Vec<Voxel>, levels: u32, name: &str) -> Result<Self, FractalError> {
        if brick.len() != M * M * M {
            return Err(FractalError::BadBrickFile {
                got: brick.len() * 2,
            });
        }
        if !(1..=21).contains(&levels) {
            return Err(FractalError::BadLevels(levels));
        }
        let tree = TreeShape::deep(3, FRACTAL_BRICK, levels)
            .map_err(|source| FractalError::Tree { levels, source })?;
        let mut child_is_data = [false; 27];
        for (c, data) in child_is_data.iter_mut().enumerate() {
            let (cx, cy, cz) = (c % 3, (c / 3) % 3, c / 9);
            *data = (0..SUB).any(|k| {
                (0..SUB).any(|j| {
                    (0..SUB)
                        .any(|i| brick[cx * SUB + i + M * (cy * SUB + j + M * (cz * SUB + k))] != 0)
                })
            });
        }
        let lo = brick.iter().copied().min().unwrap_or(0);
        let hi = brick.iter().copied().max().unwrap_or(0);
        // Borders next to empty neighbours are 0 (with exact borders).
        let min = if child_is_data.iter().all(|&d| d) {
            lo
        } else {
            0
        };
        let mut producer = Self {
            info: VolumeInfo::unit_cube(name, tree),
            brick,
            child_is_data,
            region_ids: [[0; 28]; 27],
            min: min as f32 / 65535.0,
            max: hi as f32 / 65535.0,
            exact_borders: false,
            subtree_ids: Vec::new(),
        };
        producer.region_ids = producer.canonical_region_ids();
        producer.subtree_ids = producer.canonical_subtree_ids(levels);
        Ok(producer)
    }

    /// Which faces of the cube the node touches: bit `2a` the low face of axis `a`, bit `2a+1` the high
    /// one (the root touches all six).
    fn faces(&self, key: NodeKey) -> u8 {
        let last = self.info.tree.nodes_per_axis(key.level) - 1;
        let coords = key.coords();
        (0..3).fold(0, |mask, a| {
            mask | u8::from(coords[a] == 0) << (2 * a)
                | u8::from(coords[a] as u64 == last) << (2 * a + 1)
        })
    }

    /// The border sources (as [`Self::border_sources`]) of a data node with `B`'s borders touching the
    /// faces `mask`: each direction with the axes that leave the cube clamped to 0.
    fn sources_of_faces(mask: u8) -> [Option<[i32; 3]>; 27] {
        std::array::from_fn(|index| {
            let d = direction(index);
            Some(std::array::from_fn(|a| {
                let leaves = (d[a] == -1 && mask & 1 << (2 * a) != 0)
                    || (d[a] == 1 && mask & 2 << (2 * a) != 0);
                if leaves { 0 } else { d[a] }
            }))
        })
    }

    /// The canonical subtree ids of [`Self::subtree_ids`], finest level first: two masks of a level get
    /// one id when child by child their data children have equal brick contents and equal ids at the
    /// next level (the children's classes depend on the index and level only).
    fn canonical_subtree_ids(&self, levels: u32) -> Vec<[u8; 64]> {
        let codes: Vec<u128> = (0..64u8)
            .map(|mask| self.border_code(&Self::sources_of_faces(mask)))
            .collect();
        let mut ids = vec![[0u8; 64]; levels as usize];
        for level in (0..levels as usize - 1).rev() {
            let mut distinct: Vec<Vec<(u128, u8)>> = Vec::new();
            for mask in 0..64u8 {
                let signature: Vec<(u128, u8)> = (0..27)
                    .filter(|&c| self.child_is_data[c])
                    .map(|c| {
                        let child = child_faces(mask, [c % 3, (c / 3) % 3, c / 9]);
                        (codes[child as usize], ids[level + 1][child as usize])
                    })
                    .collect();
                let id = match distinct.iter().position(|s| *s == signature) {
                    Some(i) => i,
                    None => {
                        distinct.push(signature);
                        distinct.len() - 1
                    }
                };
                ids[level][mask as usize] = id as u8;
            }
        }
        ids
    }

    /// The brick content code of border sources: per direction (26 of them) the region's canonical id
    /// (< 28: at most 9 sources per region) in base 28 (28^26 < 2^125).
    fn border_code(&self, sources: &[Option<[i32; 3]>; 27]) -> u128 {
        sources
            .iter()
            .enumerate()
            .filter(|&(i, _)| i != 13)
            .fold(0u128, |acc, (i, s)| {
                acc * 28 + u128::from(self.region_ids[i][source_index(*s)])
            })
    }

    /// The voxels border region `d` gets from `source` (see `border_sources`).
    fn region_voxels(&self, d: [i32; 3], source: Option<[i32; 3]>) -> Vec<Voxel> {
        let range = |da: i32| match da {
            -1 => 0..1,
            0 => 1..M + 1,
            _ => M + 1..M + 2,
        };
        let mut out = Vec::new();
        for z in range(d[2]) {
            for y in range(d[1]) {
                for x in range(d[0]) {
                    out.push(match source {
                        Some([cx, cy, cz]) => {
                            let (i, j, k) =
                                (axis_source(x, cx), axis_source(y, cy), axis_source(z, cz));
                            self.brick[i + M * (j + M * k)]
                        }
                        None => 0,
                    });
                }
            }
        }
        out
    }

    fn canonical_region_ids(&self) -> [[u8; 28]; 27] {
        let mut ids = [[0u8; 28]; 27];
        for (index, row) in ids.iter_mut().enumerate() {
            let d = direction(index);
            let mut distinct: Vec<Vec<Voxel>> = Vec::new();
            for (s, id) in row.iter_mut().enumerate() {
                let source = (s < 27).then(|| direction(s));
                // Only sources `d'` that clamp some axes of `d` to 0 occur; others keep id 0.
                if source.is_some_and(|c| (0..3).any(|a| c[a] != d[a] && c[a] != 0)) {
                    continue;
                }
                let voxels = self.region_voxels(d, source);
                let found = distinct.iter().position(|v| *v == voxels);
                *id = match found {
                    Some(i) => i as u8,
                    None => {
                        distinct.push(voxels);
                        (distinct.len() - 1) as u8
                    }
                };
            }
        }
        ids
    }

    /// The same fractal with exact borders: 0 next to an empty neighbour, as the producer contract says,
    /// at the price of one brick per distinct 26-neighbourhood (see the module docs).
    pub fn with_exact_borders(mut self) -> Self {
        self.exact_borders = true;
        self
    }

    /// Whether the node at `level`, `coords` (inside the level's grid) is data under the recursion rule.
    fn is_data(&self, level: u32, coords: [u32; 3]) -> bool {
        if self.max == 0.0 {
            return false;
        }
        (0..level).all(|j| {
            let shift = 3u32.pow(level - 1 - j);
            let [x, y, z] = coords.map(|c| ((c / shift) % 3) as usize);
            self.child_is_data[x + 3 * (y + 3 * z)]
        })
    }

    /// For each of the 27 directions `d ∈ {-1,0,1}³` (index `(dx+1) + 3(dy+1) + 9(dz+1)`), what a border
    /// voxel in that direction reads: `Some(d')` — `B` seen from the data node at `d'` (the direction with
    /// the axes that leave the cube clamped to 0) — or `None`, an empty neighbour (0; only with exact
    /// borders, and for the node itself, direction 0, when it is empty).
    fn border_sources(&self, key: NodeKey) -> [Option<[i32; 3]>; 27] {
        let per_axis = self.info.tree.nodes_per_axis(key.level) as i64;
        let mut sources = [None; 27];
        for (index, source) in sources.iter_mut().enumerate() {
            let d = direction(index);
            let coords = key.coords();
            let clamped: [i32; 3] = std::array::from_fn(|a| {
                let c = coords[a] as i64 + d[a] as i64;
                if (0..per_axis).contains(&c) { d[a] } else { 0 }
            });
            let neighbour = std::array::from_fn(|a| (coords[a] as i64 + clamped[a] as i64) as u32);
            let data = if self.exact_borders || index == 13 {
                self.is_data(key.level, neighbour)
            } else {
                true
            };
            *source = data.then_some(clamped);
        }
        sources
    }
}

/// The direction `d ∈ {-1,0,1}³` of index `(dx+1) + 3(dy+1) + 9(dz+1)`.
fn direction(index: usize) -> [i32; 3] {
    let i = index as i32;
    [i % 3 - 1, (i / 3) % 3 - 1, i / 9 - 1]
}

fn source_index(source: Option<[i32; 3]>) -> usize {
    match source {
        Some([x, y, z]) => ((x + 1) + 3 * (y + 1) + 9 * (z + 1)) as usize,
        None => 27,
    }
}

/// Per axis, the direction a brick coordinate `-1..=M` lies in, and `B`'s coordinate it reads when the
/// neighbour in that direction is data (`clamped` says that the axis leaves the cube: own edge voxel).
#[inline]
fn axis_source(i: usize, clamped_direction: i32) -> usize {
    // `i` is the brick coordinate with the border: 0 and M+1 are the border layers.
    match (i, clamped_direction) {
        (0, -1) => M - 1,
        (0, _) => 0,
        (i, 1) if i == M + 1 => 0,
        (i, _) if i == M + 1 => M - 1,
        (i, _) => i - 1,
    }
}

#[inline]
fn axis_direction(i: usize) -> i32 {
    if i == 0 {
        -1
    } else if i == M + 1 {
        1
    } else {
        0
    }
}

impl Producer for FractalProducer {
    fn info(&self) -> &VolumeInfo {
        &self.info
    }

    fn classify(&self, key: NodeKey) -> Result<NodeClass, ProduceError> {
        check_request(&self.info, key, None)?;
        if !self.is_data(key.level, key.coords()) {
            return Ok(NodeClass::EMPTY);
        }
        let terminal = key.level + 1 == self.info.tree.depth;
        Ok(NodeClass::data(self.min, self.max, terminal))
    }

    fn produce_brick(&self, key: NodeKey, brick: &mut [Voxel]) -> Result<(), ProduceError> {
        check_request(&self.info, key, Some(brick.len()))?;
        // Empty nodes too: interior 0 (their own source is empty), borders by the same rule.
        let sources = self.border_sources(key);
        let layout = BrickLayout::new(FRACTAL_BRICK);
        let e = layout.edge();
        for z in 0..e {
            let dz = axis_direction(z);
            for y in 0..e {
                let dy = axis_direction(y);
                for x in 0..e {
                    let dx = axis_direction(x);
                    let index = ((dx + 1) + 3 * (dy + 1) + 9 * (dz + 1)) as usize;
                    brick[layout.index(x, y, z)] = match sources[index] {
                        Some([cx, cy, cz]) => {
                            let (i, j, k) =
                                (axis_source(x, cx), axis_source(y, cy), axis_source(z, cz));
                            self.brick[i + M * (j + M * k)]
                        }
                        None => 0,
                    };
                }
            }
        }
        Ok(())
    }

    /// The border pattern, packed exactly (`FractalProducer::border_code`).
    fn brick_content(&self, key: NodeKey) -> Option<ContentKey> {
        if key.level >= self.info.tree.depth || !self.is_data(key.level, key.coords()) {
            return None;
        }
        Some(ContentKey(self.border_code(&self.border_sources(key))))
    }

    /// Packed exactly (module docs): the level (5 bits), then with `B`'s borders the canonical subtree
    /// id of the node's face mask (6 bits); with exact borders the face mask (6 bits) and, per
    /// direction other than the node's own, whether the neighbour there is data (26 bits, 0 beyond the
    /// cube). `None` for empty and terminal nodes, which have no subtree.
    fn subtree_content(&self, key: NodeKey) -> Option<ContentKey> {
        if key.level + 1 >= self.info.tree.depth || !self.is_data(key.level, key.coords()) {
            return None;
        }
        let faces = self.faces(key);
        let level = u128::from(key.level);
        if !self.exact_borders {
            let id = self.subtree_ids[key.level as usize][faces as usize];
            return Some(ContentKey(level | u128::from(id) << 5));
        }
        let per_axis = self.info.tree.nodes_per_axis(key.level) as i64;
        let coords = key.coords();
        let neighbours = (0..27).filter(|&i| i != 13).fold(0u128, |bits, index| {
            let d = direction(index);
            let p: [i64; 3] = std::array::from_fn(|a| coords[a] as i64 + d[a] as i64);
            let data = p.iter().all(|c| (0..per_axis).contains(c))
                && self.is_data(key.level, p.map(|c| c as u32));
            bits << 1 | u128::from(data)
        });
        Some(ContentKey(
            level | u128::from(faces) << 5 | neighbours << 11,
        ))
    }
}

/// The face mask of child `c` (per axis 0..3) of a node touching the faces `mask`: it keeps the low face
/// of an axis where it is the first child and the high face where it is the last.
fn child_faces(mask: u8, c: [usize; 3]) -> u8 {
    (0..3).fold(0, |m, a| {
        let keep = u8::from(c[a] == 0) | u8::from(c[a] == 2) << 1;
        m | (mask >> (2 * a) & 3 & keep) << (2 * a)
    })
}

#[cfg(test)]
mod tests {
    use std::collections::HashSet;

    use super::*;
    use crate::producer::conformance::{self, ConformanceOptions};

    #[test]
    fn the_menger_fractal_passes_conformance_with_its_stated_mean_gap() {
        // Exact borders: the contract's face check holds next to empty neighbours too.
        let fractal = FractalProducer::menger(4).unwrap().with_exact_borders();
        let options = ConformanceOptions {
            constant_border_exact: false,
            mip_tolerance: None,
            prefilter_tolerance: menger_mean_gap() + 0.002,
            full_levels: 2,
            descents: 4,
            // 81³ bricks are slow to compare: the subtree tests below compare more.
            subtree_pairs: 2,
            ..ConformanceOptions::default()
        };
        let report = conformance::check(&fractal, &options);
        assert!(
            report.data_nodes >= 20 && report.mip_nodes > 0,
            "{report:?}"
        );
    }

    #[test]
    fn the_rule_follows_the_brick_and_goes_as_deep_as_asked() {
        let f = FractalProducer::menger(21).unwrap();
        assert_eq!(f.info().tree.virtual_resolution(), 81 * 3u64.pow(20));
        // Children with two or more middle coordinates are the sponge's holes.
        let empty = f.child_is_data.iter().filter(|d| !**d).count();
        assert_eq!(empty, 7);
        // The corner path is data at every level; a centre is empty.
        assert!(f.is_data(20, [0, 0, 0]));
        assert!(!f.is_data(20, [1, 1, 0]));
        assert!(f.classify(NodeKey::new(20, 0, 0, 0)).unwrap().terminal);
        assert!(FractalProducer::menger(22).is_err());
        assert!(FractalProducer::brick_from_bytes(&[0; 10]).is_err());
    }

    #[test]
    fn equal_content_keys_mean_equal_bricks_and_there_are_few() {
        let f = FractalProducer::menger(5).unwrap().with_exact_borders();
        let layout = BrickLayout::new(FRACTAL_BRICK);
        let mut seen: std::collections::HashMap<ContentKey, Vec<Voxel>> = Default::default();
        let picks = [0u32, 1, 2, 3, 5, 8];
        for level in 0..3u32 {
            let per = 3u32.pow(level);
            for &z in picks.iter().filter(|&&c| c < per) {
                for &y in picks.iter().filter(|&&c| c < per) {
                    for &x in picks.iter().filter(|&&c| c < per) {
                        let key = NodeKey::new(level, x, y, z);
                        let Some(k) = f.brick_content(key) else {
                            continue;
                        };
                        let mut b = vec![0; layout.voxels()];
                        f.produce_brick(key, &mut b).unwrap();
                        if let Some(prev) = seen.get(&k) {
                            assert!(prev == &b, "content key {k:?} names two bricks");
                        } else {
                            seen.insert(k, b);
                        }
                    }
                }
            }
        }
        // Far fewer patterns than nodes (border patterns repeat); the count is bounded by 28^26 only in
        // principle: the sponge's 26-neighbourhoods are few.
        assert!(seen.len() < 100, "{} distinct bricks", seen.len());
    }

    /// The data nodes of levels 0..=3 of `f` (level 3: the first 9 per axis).
    fn data_nodes(f: &FractalProducer) -> Vec<NodeKey> {
        let mut keys = Vec::new();
        for level in 0..4u32 {
            let per = 3u32.pow(level).min(9);
            for z in 0..per {
                for y in 0..per {
                    for x in 0..per {
                        if f.is_data(level, [x, y, z]) {
                            keys.push(NodeKey::new(level, x, y, z));
                        }
                    }
                }
            }
        }
        keys
    }

    #[test]
    fn a_menger_level_has_one_subtree_and_equal_keys_mean_equal_subtrees() {
        let f = FractalProducer::menger(6).unwrap();
        let keys = data_nodes(&f);
        // The face code the subtree ids are built from is the brick content key.
        for &key in &keys {
            let code = f.border_code(&FractalProducer::sources_of_faces(f.faces(key)));
            assert_eq!(f.brick_content(key), Some(ContentKey(code)), "{key}");
        }
        let mut per_level: Vec<HashSet<ContentKey>> = vec![HashSet::new(); 6];
        for &key in &keys {
            per_level[key.level as usize].insert(f.subtree_content(key).expect("data node"));
        }
        assert!(per_level[..4].iter().all(|k| k.len() == 1), "{per_level:?}");
        assert_eq!(
            f.subtree_content(NodeKey::new(5, 0, 0, 0)),
            None,
            "terminal"
        );
        assert_eq!(f.subtree_content(NodeKey::new(1, 1, 1, 0)), None, "empty");
        let pairs = conformance::check_subtree_keys(&f, &keys, 6);
        assert_eq!(pairs, 6);
    }

    #[test]
    fn with_exact_borders_subtrees_follow_the_neighbourhood_and_equal_keys_mean_equal_subtrees() {
        let f = FractalProducer::menger(6).unwrap().with_exact_borders();
        let keys = data_nodes(&f);
        let distinct: HashSet<ContentKey> =
            keys.iter().filter_map(|&k| f.subtree_content(k)).collect();
        // More than one per level (neighbourhoods differ), fewer than nodes (measured: 476 for 821).
        assert!(
            distinct.len() > 4 && distinct.len() < keys.len(),
            "{} keys for {} nodes",
            distinct.len(),
            keys.len()
        );
        let pairs = conformance::check_subtree_keys(&f, &keys, 6);
        assert_eq!(pairs, 6);
    }

    #[test]
    fn a_key_that_ignored_the_faces_would_be_caught() {
        // Two level-1 data nodes with different faces: (0,0,0) touches the low faces of x, y and z,
        // (2,0,0) the high face of x and the low ones of y and z. With B's borders the Menger bricks
        // agree anyway (its faces equal their opposite ones); a brick whose faces differ from their
        // opposite ones makes their children's bricks differ, and a key naming the level only would
        // claim they are equal.
        let mut brick = FractalProducer::menger(4).unwrap().brick;
        brick[0] = 1; // the low corner only: opposite faces differ now
        let f = FractalProducer::from_brick(brick, 4, "asymmetric").unwrap();
        let (a, b) = (NodeKey::new(1, 0, 0, 0), NodeKey::new(1, 2, 0, 0));
        assert_ne!(f.subtree_content(a), f.subtree_content(b));
        let result = std::panic::catch_unwind(|| {
            #[derive(Debug)]
            struct SameKeys(FractalProducer);
            impl Producer for SameKeys {
                fn info(&self) -> &VolumeInfo {
                    self.0.info()
                }
                fn classify(&self, key: NodeKey) -> Result<NodeClass, ProduceError> {
                    self.0.classify(key)
                }
                fn produce_brick(&self, key: NodeKey, b: &mut [Voxel]) -> Result<(), ProduceError> {
                    self.0.produce_brick(key, b)
                }
                // No brick contents: the check compares the bricks themselves.
                fn subtree_content(&self, key: NodeKey) -> Option<ContentKey> {
                    self.0
                        .subtree_content(key)
                        .map(|_| ContentKey(key.level.into()))
                }
            }
            conformance::check_subtree_keys(&SameKeys(f.clone()), &[a, b], 1)
        });
        let message = result.expect_err("a level-only key is caught");
        let message = message.downcast_ref::<String>().expect("a formatted panic");
        assert!(message.contains("bricks differ"), "{message}");
        assert_eq!(conformance::check_subtree_keys(&f, &[a, b], 1), 0);
    }

    #[test]
    fn the_menger_fractal_is_one_brick_that_differs_from_the_exact_ones_only_next_to_holes() {
        let (one, exact) = (
            FractalProducer::menger(5).unwrap(),
            FractalProducer::menger(5).unwrap().with_exact_borders(),
        );
        let layout = BrickLayout::new(FRACTAL_BRICK);
        let (mut keys, mut differ, mut nodes) = (HashSet::new(), 0, 0);
        let mut first: Option<Vec<Voxel>> = None;
        for level in 0..3u32 {
            let per = 3u32.pow(level);
            for z in 0..per {
                for y in 0..per {
                    for x in 0..per.min(5) {
                        let key = NodeKey::new(level, x, y, z);
                        let Some(k) = one.brick_content(key) else {
                            assert!(!one.is_data(level, key.coords()));
                            continue;
                        };
                        keys.insert(k);
                        let (mut a, mut b) = (vec![0; layout.voxels()], vec![0; layout.voxels()]);
                        one.produce_brick(key, &mut a).unwrap();
                        exact.produce_brick(key, &mut b).unwrap();
                        // One brick everywhere (the Menger brick's faces are its opposite faces).
                        match &first {
                            Some(f) => assert!(f == &a, "{key} differs from the root's brick"),
                            None => first = Some(a.clone()),
                        }
                        // The exact brick differs only in the border, where a neighbour is empty (0).
                        let e = layout.edge();
                        for (i, (p, q)) in a.iter().zip(&b).enumerate() {
                            let c = [i % e, (i / e) % e, i / (e * e)];
                            if c.iter().all(|&c| c > 0 && c < e - 1) {
                                assert_eq!(p, q, "{key}: interior voxel {c:?}");
                            } else {
                                assert!(p == q || *q == 0, "{key}: border voxel {c:?}");
                            }
                        }
                        differ += usize::from(a != b);
                        nodes += 1;
                    }
                }
            }
        }
        // Every data node below the root has an empty neighbour (a hole among its siblings); the root has
        // no neighbours at all.
        assert_eq!(differ, nodes - 1);
        assert_eq!(keys.len(), 1, "{keys:?}");
        assert!(nodes > 100, "{nodes}");
    }
}
