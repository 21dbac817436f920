//! The tree of a `Tree_{float,double}_5_4_3` grid: a root of tiles and children, 32³ internal nodes
//! (each child or tile covers 128³ voxels), 16³ internal nodes (each covering 8³) and 8³ leaves.
//!
//! ```text
//! topology: i32 buffer count (1); root: background, u32 tile count, u32 child count,
//!           tiles (i32×3 origin, value, u8 active), children (i32×3 origin, then the node)
//! internal node: child mask, value mask, tile values (values.rs), then its children in mask order
//! leaf: value mask
//! buffers (at the descriptor's block position), leaves in the same order: value mask again, values
//! ```
//!
//! Offsets within a node are `(x << 2L) | (y << L) | z` for a node of `2^L` entries per axis. The
//! tree is read whole except the leaf values, whose file positions are recorded (by stepping over
//! them once) so that a slab decodes only the leaves it touches. Invariants after [`Tree::read`]:
//! every node lies inside the i32 index space, children are aligned to their size, and every leaf's
//! buffer lies before the grid's end position.

use super::input::Input;
use super::values::Codec;
use crate::error::Result;

/// A bit mask of `len` bits stored as little-endian u64 words.
#[derive(Debug, Clone, PartialEq)]
pub struct Mask {
    words: Vec<u64>,
}

impl Mask {
    /// Reads a mask of `len` bits (`len` a multiple of 64).
    pub fn read(input: &mut Input, len: usize, what: &str) -> Result<Self> {
        let n = len / 64;
        input.need(n as u64 * 8, what)?;
        let mut words = Vec::with_capacity(n);
        for _ in 0..n {
            words.push(u64::from_le_bytes(input.array(what)?));
        }
        Ok(Self { words })
    }

    pub fn is_on(&self, i: usize) -> bool {
        self.words[i / 64] >> (i % 64) & 1 == 1
    }

    pub fn count_on(&self) -> usize {
        self.words.iter().map(|w| w.count_ones() as usize).sum()
    }

    pub fn iter_on(&self) -> impl Iterator<Item = usize> + '_ {
        self.words.iter().enumerate().flat_map(|(k, &w)| {
            (0..64)
                .filter(move |b| w >> b & 1 == 1)
                .map(move |b| k * 64 + b)
        })
    }
}

/// An axis-aligned box of voxels `[lo, hi)` in index space (i64 so that a node at the edge of the i32
/// space has an exclusive end).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Region {
    pub lo: [i64; 3],
    pub hi: [i64; 3],
}

impl Region {
    pub fn cube(origin: [i64; 3], size: i64) -> Self {
        Self {
            lo: origin,
            hi: origin.map(|o| o + size),
        }
    }

    pub fn intersect(&self, other: &Region) -> Option<Region> {
        let lo = [0, 1, 2].map(|a| self.lo[a].max(other.lo[a]));
        let hi = [0, 1, 2].map(|a| self.hi[a].min(other.hi[a]));
        (0..3).all(|a| lo[a] < hi[a]).then_some(Region { lo, hi })
    }

    pub fn union(&self, other: &Region) -> Region {
        Region {
            lo: [0, 1, 2].map(|a| self.lo[a].min(other.lo[a])),
            hi: [0, 1, 2].map(|a| self.hi[a].max(other.hi[a])),
        }
    }

    pub fn voxels(&self) -> u64 {
        (0..3).map(|a| (self.hi[a] - self.lo[a]) as u64).product()
    }
}

/// An internal node: `2^log2` entries per axis, each a child or a tile.
#[derive(Debug, Clone)]
pub struct Internal {
    pub origin: [i64; 3],
    pub log2: u32,
    /// Voxels per axis one entry covers.
    pub child_size: i64,
    pub child_mask: Mask,
    pub value_mask: Mask,
    /// Tile values, one per entry (meaningless where the child mask is on).
    pub values: Vec<f32>,
}

impl Internal {
    pub fn entries(&self) -> usize {
        1 << (3 * self.log2)
    }

    pub fn entry_origin(&self, n: usize) -> [i64; 3] {
        let l = self.log2;
        let dim = (1usize << l) - 1;
        let local = [n >> (2 * l), (n >> l) & dim, n & dim];
        [0, 1, 2].map(|a| self.origin[a] + local[a] as i64 * self.child_size)
    }

    /// The entry index of local coordinates (entries per axis from the node's origin).
    pub fn entry(&self, local: [usize; 3]) -> usize {
        let l = self.log2;
        (local[0] << (2 * l)) | (local[1] << l) | local[2]
    }

    pub fn region(&self) -> Region {
        Region::cube(self.origin, self.child_size << self.log2)
    }
}

#[derive(Debug, Clone)]
pub struct Leaf {
    pub origin: [i64; 3],
    pub value_mask: Mask,
    /// Where this leaf's values (after its repeated value mask) start in the file.
    pub values_pos: u64,
}

#[derive(Debug, Clone, Copy)]
pub struct RootTile {
    pub origin: [i64; 3],
    pub value: f32,
    pub active: bool,
}

pub const ROOT_CHILD: i64 = 4096;
const LEAF_LOG2: u32 = 3;
pub const LEAF_VALUES: usize = 512;

#[derive(Debug, Clone)]
pub struct Tree {
    pub background: f32,
    pub root_tiles: Vec<RootTile>,
    /// Internal nodes, the 32³ ones first-level and the 16³ ones, in file order.
    pub nodes: Vec<Internal>,
    /// Leaves in file (and buffer) order.
    pub leaves: Vec<Leaf>,
}

impl Tree {
    /// Reads the topology at the input's position and indexes the leaf buffers at `block_pos`, which
    /// must end by `end_pos`. Sets `codec.background`.
    pub fn read(
        input: &mut Input,
        codec: &mut Codec,
        block_pos: u64,
        end_pos: u64,
    ) -> Result<Self> {
        let buffers = input.i32("tree buffer count")?;
        if buffers != 1 {
            return Err(input.unsupported(format!(
                "a tree with {buffers} buffers per leaf (OpenVDB writes 1)"
            )));
        }
        codec.background = codec.value(input, "background")?;
        let tiles = input.u32("root tile count")? as u64;
        let children = input.u32("root child count")? as u64;
        let entry = 12 + codec.kind.size();
        if (tiles + children).saturating_mul(entry) > input.remaining() {
            return Err(input.bad(format!(
                "truncated or corrupt OpenVDB file: the root claims {tiles} tiles and {children} \
                 children, more than the file holds"
            )));
        }
        let mut tree = Tree {
            background: codec.background,
            root_tiles: Vec::with_capacity(tiles as usize),
            nodes: Vec::new(),
            leaves: Vec::new(),
        };
        for _ in 0..tiles {
            let origin = root_origin(input)?;
            let value = codec.value(input, "root tile")?;
            let active = input.u8("root tile")? != 0;
            tree.root_tiles.push(RootTile {
                origin,
                value,
                active,
            });
        }
        for _ in 0..children {
            let origin = root_origin(input)?;
            tree.read_internal(input, codec, origin, 5)?;
        }
        if input.pos() != block_pos {
            return Err(input.bad(format!(
                "corrupt OpenVDB file: the topology ends at byte {} but the buffers start at {block_pos}",
                input.pos()
            )));
        }
        for i in 0..tree.leaves.len() {
            let mask = Mask::read(input, LEAF_VALUES, "leaf buffer")?;
            if mask != tree.leaves[i].value_mask {
                return Err(input.bad(format!(
                    "corrupt OpenVDB file: leaf {i}'s buffer mask differs from its topology"
                )));
            }
            tree.leaves[i].values_pos = input.pos();
            codec.read(input, LEAF_VALUES, &mask, None, "leaf values")?;
            if input.pos() > end_pos {
                return Err(input.bad("corrupt OpenVDB file: leaf buffers run past the grid's end"));
            }
        }
        Ok(tree)
    }

    fn read_internal(
        &mut self,
        input: &mut Input,
        codec: &Codec,
        origin: [i64; 3],
        log2: u32,
    ) -> Result<()> {
        let entries = 1usize << (3 * log2);
        let child_mask = Mask::read(input, entries, "internal node child mask")?;
        let value_mask = Mask::read(input, entries, "internal node value mask")?;
        let mut values = vec![0.0; entries];
        codec.read(
            input,
            entries,
            &value_mask,
            Some(&mut values),
            "tile values",
        )?;
        let child_log2 = if log2 == 5 { 4 + LEAF_LOG2 } else { LEAF_LOG2 };
        let node = Internal {
            origin,
            log2,
            child_size: 1 << child_log2,
            child_mask,
            value_mask,
            values,
        };
        let child_origins: Vec<[i64; 3]> = node
            .child_mask
            .iter_on()
            .map(|n| node.entry_origin(n))
            .collect();
        self.nodes.push(node);
        for o in child_origins {
            if log2 == 5 {
                self.read_internal(input, codec, o, 4)?;
            } else {
                let value_mask = Mask::read(input, LEAF_VALUES, "leaf value mask")?;
                self.leaves.push(Leaf {
                    origin: o,
                    value_mask,
                    values_pos: 0,
                });
            }
        }
        Ok(())
    }

    /// The bounding box of the active voxels and tiles, `None` when nothing is active.
    pub fn active_region(&self) -> Option<Region> {
        let mut bbox: Option<Region> = None;
        let mut add = |r: Region| bbox = Some(bbox.map_or(r, |b| b.union(&r)));
        for t in self.root_tiles.iter().filter(|t| t.active) {
            add(Region::cube(t.origin, ROOT_CHILD));
        }
        for node in &self.nodes {
            for n in node.value_mask.iter_on() {
                if !node.child_mask.is_on(n) {
                    add(Region::cube(node.entry_origin(n), node.child_size));
                }
            }
        }
        for leaf in &self.leaves {
            for n in leaf.value_mask.iter_on() {
                let v = [n >> 6, (n >> 3) & 7, n & 7];
                let o = [0, 1, 2].map(|a| leaf.origin[a] + v[a] as i64);
                add(Region::cube(o, 1));
            }
        }
        bbox
    }

    /// Active voxels, counting active tiles by the voxels they cover.
    pub fn active_voxels(&self) -> u64 {
        let roots = self.root_tiles.iter().filter(|t| t.active).count() as u64;
        let tiles: u64 = self
            .nodes
            .iter()
            .map(|n| {
                let active_tiles = n
                    .value_mask
                    .iter_on()
                    .filter(|&e| !n.child_mask.is_on(e))
                    .count() as u64;
                active_tiles * (n.child_size as u64).pow(3)
            })
            .sum();
        let voxels: u64 = self
            .leaves
            .iter()
            .map(|l| l.value_mask.count_on() as u64)
            .sum();
        roots * (ROOT_CHILD as u64).pow(3) + tiles + voxels
    }
}

fn root_origin(input: &mut Input) -> Result<[i64; 3]> {
    let o = input.vec3i("root entry origin")?;
    if o.iter().any(|c| c.rem_euclid(ROOT_CHILD as i32) != 0) {
        return Err(input.bad(format!(
            "corrupt OpenVDB file: root entry at {o:?} is not aligned to {ROOT_CHILD}"
        )));
    }
    Ok(o.map(i64::from))
}
