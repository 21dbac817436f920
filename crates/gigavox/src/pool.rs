//! The node pool and brick pool: fixed-size caches whose capacity is set in bytes and never grows with
//! the volume.
//!
//! [`PoolLayout`] turns byte budgets into a number of node tiles and a 3D grid of brick slots (the same
//! numbers on both backends, so a node word means the same thing everywhere). [`PoolUpdates`] is the list
//! of writes the cache manager asks a backend to apply between frames, and [`Feedback`] is what a frame's
//! rays report back: the tiles and slots they used and the nodes they missed. [`CpuPools`] is the CPU
//! backend's storage.

use std::sync::Arc;
use std::sync::atomic::{AtomicU8, AtomicU32, Ordering};

use thiserror::Error;

use crate::brick::{BrickLayout, Normal, Voxel};
use crate::node::{MAX_SLOT_COORD, MAX_TILE_INDEX, Node, SlotCoord};
use crate::tree::TreeShape;

/// Bytes one node costs in the node pool: its two words plus its range word.
pub const NODE_BYTES: u64 = 12;

/// The 3D-texture edge limit the CPU backend lays its brick pool out for: that of a typical GPU, so that a
/// layout (and so every node word) is the same on both backends.
pub const CPU_MAX_TEXTURE_EDGE: u32 = 4096;

/// Default node pool budget.
pub const DEFAULT_NODE_POOL_BYTES: u64 = 16 << 20;
/// Default brick pool budget.
pub const DEFAULT_BRICK_POOL_BYTES: u64 = 256 << 20;

#[derive(Debug, Error, PartialEq)]
pub enum PoolError {
    #[error(
        "node pool of {bytes} bytes holds {tiles} tiles of {tile_bytes} bytes; at least 2 are needed (the root tile and one more)"
    )]
    NodePoolTooSmall {
        bytes: u64,
        tiles: u64,
        tile_bytes: u64,
    },
    #[error(
        "brick pool of {bytes} bytes holds {slots} bricks of {brick_bytes} bytes; at least 2 are needed"
    )]
    BrickPoolTooSmall {
        bytes: u64,
        slots: u64,
        brick_bytes: u64,
    },
    #[error(
        "a still image needs pools that hold what one ray needs where it stops: at least {min_slots} bricks and {min_tiles} node tiles (this tree's depth); these hold {slots} bricks and {tiles} tiles"
    )]
    BelowStillMinimum {
        slots: u32,
        tiles: u32,
        min_slots: u32,
        min_tiles: u32,
    },
    #[error(
        "brick pool of {slots} slots does not fit a {limit}-voxel 3D texture edge with bricks of {edge} voxels"
    )]
    BrickPoolTooLarge { slots: u64, limit: u32, edge: u32 },
}

/// Byte budgets for the two pools.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct PoolBudget {
    pub node_pool_bytes: u64,
    pub brick_pool_bytes: u64,
}

impl Default for PoolBudget {
    fn default() -> Self {
        Self {
            node_pool_bytes: DEFAULT_NODE_POOL_BYTES,
            brick_pool_bytes: DEFAULT_BRICK_POOL_BYTES,
        }
    }
}

/// Capacities derived from a [`PoolBudget`] for a given tree.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct PoolLayout {
    /// Nodes per tile, N³.
    pub tile_nodes: u32,
    /// Number of node tiles (tile 0 is the root tile).
    pub tiles: u32,
    /// Brick edge in voxels including the border, M + 2.
    pub brick_edge: u32,
    /// Slots per axis of the brick pool; slot `(x,y,z)` starts at voxel `(x,y,z)·brick_edge` of the 3D pool.
    pub slot_grid: [u32; 3],
}

/// Bricks a still needs resident at once: the root's (pinned, every ray's last fallback), and where a ray
/// stopped, its node's brick and the parent brick its level-of-detail blend reads.
pub const STILL_MIN_SLOTS: u32 = 3;

impl PoolLayout {
    /// Checks that the pools can hold what one stopped ray needs to go on ([`STILL_MIN_SLOTS`] bricks, and
    /// one node tile per level for the path from the root to the finest level): then every still
    /// converges, however many passes it takes. Smaller pools could leave a ray that never advances.
    pub fn check_still_minimum(&self, tree: &TreeShape) -> Result<(), PoolError> {
        let min_tiles = tree.depth.max(2);
        if self.slots() < STILL_MIN_SLOTS || self.tiles < min_tiles {
            return Err(PoolError::BelowStillMinimum {
                slots: self.slots(),
                tiles: self.tiles,
                min_slots: STILL_MIN_SLOTS,
                min_tiles,
            });
        }
        Ok(())
    }

    /// `max_texture_edge` is the largest 3D-texture edge in voxels the backend supports (the CPU backend
    /// passes the same limit as a typical GPU so layouts agree).
    pub fn new(
        tree: &TreeShape,
        budget: PoolBudget,
        max_texture_edge: u32,
    ) -> Result<Self, PoolError> {
        let tile_nodes = tree.tile_nodes();
        let tile_bytes = tile_nodes as u64 * NODE_BYTES;
        let tiles = (budget.node_pool_bytes / tile_bytes).min(MAX_TILE_INDEX as u64 + 1);
        if tiles < 2 {
            return Err(PoolError::NodePoolTooSmall {
                bytes: budget.node_pool_bytes,
                tiles,
                tile_bytes,
            });
        }
        let brick = BrickLayout::new(tree.brick_size);
        let brick_bytes = brick.bytes() as u64;
        let slots = budget.brick_pool_bytes / brick_bytes;
        if slots < 2 {
            return Err(PoolError::BrickPoolTooSmall {
                bytes: budget.brick_pool_bytes,
                slots,
                brick_bytes,
            });
        }
        let edge = brick.edge() as u32;
        let per_axis = (max_texture_edge / edge).min(MAX_SLOT_COORD + 1) as u64;
        if slots > per_axis.pow(3) {
            return Err(PoolError::BrickPoolTooLarge {
                slots,
                limit: max_texture_edge,
                edge,
            });
        }
        // A budget of a few bricks gets every one of them as a row (a nearly cubic grid's floors would
        // turn 3 bricks into 2 slots, below a still's minimum); larger ones a nearly cubic grid with
        // gx·gy·gz ≤ slots (the budget is never exceeded; the floors lose a few percent at most).
        let (gx, gy, gz) = if slots <= per_axis {
            (slots, 1, 1)
        } else {
            let gx = ((slots as f64).cbrt().ceil() as u64).clamp(1, per_axis);
            let gy = (((slots / gx) as f64).sqrt().floor() as u64).clamp(1, per_axis);
            (gx, gy, (slots / (gx * gy)).clamp(1, per_axis))
        };
        Ok(Self {
            tile_nodes,
            tiles: tiles as u32,
            brick_edge: edge,
            slot_grid: [gx as u32, gy as u32, gz as u32],
        })
    }

    pub fn slots(&self) -> u32 {
        self.slot_grid.iter().product()
    }

    pub fn nodes(&self) -> usize {
        self.tiles as usize * self.tile_nodes as usize
    }

    /// Macro cells per brick ([`crate::brick::cells_per_axis`] cubed).
    pub fn cells_per_brick(&self) -> usize {
        crate::brick::cells_per_axis(self.brick_edge - 2).pow(3)
    }

    pub fn brick_voxels(&self) -> usize {
        (self.brick_edge as usize).pow(3)
    }

    pub fn slot_coord(&self, slot: u32) -> SlotCoord {
        let [gx, gy, _] = self.slot_grid;
        SlotCoord {
            x: slot % gx,
            y: (slot / gx) % gy,
            z: slot / (gx * gy),
        }
    }

    pub fn slot_index(&self, c: SlotCoord) -> u32 {
        let [gx, gy, _] = self.slot_grid;
        c.x + gx * (c.y + gy * c.z)
    }

    /// Voxels per axis of the whole brick pool as a 3D texture.
    pub fn texture_extent(&self) -> [u32; 3] {
        self.slot_grid.map(|g| g * self.brick_edge)
    }

    pub fn node_pool_bytes(&self) -> u64 {
        self.nodes() as u64 * NODE_BYTES
    }

    /// Bytes of the brick pool: values, normals and macro-cell ranges ([`BrickLayout::bytes`]).
    pub fn brick_pool_bytes(&self) -> u64 {
        self.slots() as u64 * BrickLayout::new(self.brick_edge - 2).bytes() as u64
    }
}

/// A request a ray makes for data it wanted but did not find.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum RequestKind {
    /// The node's children are not resident (and the node is not terminal).
    Subdivide,
    /// The node's brick is not resident.
    Brick,
}

impl RequestKind {
    /// The bit of this request in a node's request-flag byte (the layout the GPU shares).
    pub const fn flag(self) -> u8 {
        match self {
            RequestKind::Subdivide => 1,
            RequestKind::Brick => 2,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Request {
    /// Node pool index of the node that wants more.
    pub node: u32,
    pub kind: RequestKind,
}

/// What one frame's rays report: usage and misses. An interactive frame reports each entry and request
/// once, in any order. A still pass lists what its stopped rays need in ray order (first ray first;
/// repeats allowed): the cache manager serves the first rays first and keeps their bricks longest, which
/// is what guarantees that some ray advances in every pass however small the pools.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Feedback {
    pub frame: u32,
    pub used_tiles: Vec<u32>,
    pub used_slots: Vec<u32>,
    pub requests: Vec<Request>,
    /// Requests of still rays looking ahead past where they stopped: wanted later, served after
    /// `requests` and only where the pools have room.
    pub prefetch: Vec<Request>,
    /// Bytes the backend moved from its pools to the host to report this (0 for the CPU backend).
    pub bytes_read_back: u64,
}

/// A whole node tile to write.
#[derive(Debug, Clone, PartialEq)]
pub struct TileWrite {
    pub tile: u32,
    pub nodes: Vec<Node>,
    pub ranges: Vec<u32>,
}

/// A brick to write into a slot: its values and their normals ([`crate::brick::normals`]).
#[derive(Debug, Clone, PartialEq)]
pub struct BrickWrite {
    pub slot: SlotCoord,
    pub voxels: Arc<[Voxel]>,
    pub normals: Arc<[Normal]>,
}

/// One node word to overwrite (a pointer attached or detached, a brick attached or detached).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NodePatch {
    pub node: u32,
    pub value: Node,
}

/// The pool writes of one frame. A backend applies tiles, then bricks, then patches, so a pointer never
/// becomes visible before what it points to.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PoolUpdates {
    pub tiles: Vec<TileWrite>,
    pub bricks: Vec<BrickWrite>,
    pub patches: Vec<NodePatch>,
}

impl PoolUpdates {
    pub fn is_empty(&self) -> bool {
        self.tiles.is_empty() && self.bricks.is_empty() && self.patches.is_empty()
    }

    /// Bytes these updates move into the pools.
    pub fn bytes(&self) -> u64 {
        let tiles: usize = self
            .tiles
            .iter()
            .map(|t| t.nodes.len() * NODE_BYTES as usize)
            .sum();
        let bricks: usize = self
            .bricks
            .iter()
            .map(|b| {
                b.voxels.len() * std::mem::size_of::<Voxel>()
                    + b.normals.len() * std::mem::size_of::<Normal>()
            })
            .sum();
        (tiles + bricks + self.patches.len() * std::mem::size_of::<Node>()) as u64
    }
}

/// The CPU backend's pools. Bricks are stored slot-major (each brick contiguous) for cache locality; the
/// slot coordinates in node words still address the same 3D grid as the GPU's texture.
#[derive(Debug)]
pub struct CpuPools {
    pub layout: PoolLayout,
    pub nodes: Vec<Node>,
    pub ranges: Vec<u32>,
    pub bricks: Vec<Voxel>,
    /// Each slot's normals, laid out like `bricks`.
    pub normals: Vec<Normal>,
    /// Macro-cell ranges of each slot's brick ([`crate::brick::cell_ranges`]), computed when the brick
    /// is written: rays skip transparent cells inside a brick without sampling them.
    pub cell_ranges: Vec<u32>,
    /// Each slot's write number: the count of bricks written to the pools when its brick was (0: never
    /// written). Unique per write, so a table derived from bricks can tell whether they are still the
    /// ones it was derived from (the CPU caster's cell-entry tables).
    pub slot_writes: Vec<u64>,
    /// Bricks written so far.
    writes: u64,
    /// Frame number of each tile's and slot's last use, written by rays.
    pub tile_used: Vec<AtomicU32>,
    pub slot_used: Vec<AtomicU32>,
    /// Per-node request bits ([`RequestKind::flag`]), set by rays, cleared after each frame.
    pub request_flags: Vec<AtomicU8>,
}

impl CpuPools {
    pub fn new(layout: PoolLayout) -> Self {
        let nodes = layout.nodes();
        let slots = layout.slots() as usize;
        Self {
            layout,
            nodes: vec![Node::data(true); nodes],
            ranges: vec![0; nodes],
            bricks: vec![0; slots * layout.brick_voxels()],
            normals: vec![[0; 4]; slots * layout.brick_voxels()],
            cell_ranges: vec![0; slots * layout.cells_per_brick()],
            slot_writes: vec![0; slots],
            writes: 0,
            tile_used: (0..layout.tiles)
                .map(|_| AtomicU32::new(u32::MAX))
                .collect(),
            slot_used: (0..slots).map(|_| AtomicU32::new(u32::MAX)).collect(),
            request_flags: (0..nodes).map(|_| AtomicU8::new(0)).collect(),
        }
    }

    pub fn apply(&mut self, updates: &PoolUpdates) {
        let tile_nodes = self.layout.tile_nodes as usize;
        for t in &updates.tiles {
            let base = t.tile as usize * tile_nodes;
            self.nodes[base..base + tile_nodes].copy_from_slice(&t.nodes);
            self.ranges[base..base + tile_nodes].copy_from_slice(&t.ranges);
        }
        self.write_bricks(&updates.bricks);
        for p in &updates.patches {
            self.nodes[p.node as usize] = p.value;
        }
    }

    /// Copies bricks into their slots and derives their macro-cell ranges, slots in parallel: a still's
    /// first passes write hundreds of bricks, and on one thread these copies (and the first touch of the
    /// pool's pages) were a serial stretch between parallel passes. Where one update names a slot twice,
    /// the later brick is the one kept, as if they were written in order.
    fn write_bricks(&mut self, bricks: &[BrickWrite]) {
        use rayon::prelude::*;
        let voxels = self.layout.brick_voxels();
        let cells = self.layout.cells_per_brick();
        let brick_layout = BrickLayout::new(self.layout.brick_edge - 2);
        // (slot index, update index): ascending slots, and for a repeated slot its latest write first.
        let mut order: Vec<(usize, usize)> = bricks
            .iter()
            .enumerate()
            .map(|(i, b)| (self.layout.slot_index(b.slot) as usize, i))
            .collect();
        order.sort_unstable_by_key(|&(slot, i)| (slot, std::cmp::Reverse(i)));
        order.dedup_by_key(|&mut (slot, _)| slot);
        for &(slot, _) in &order {
            self.writes += 1;
            self.slot_writes[slot] = self.writes;
        }
        let slots = || order.iter().map(|&(slot, _)| slot);
        let targets: Vec<_> = slot_chunks(&mut self.bricks, voxels, slots())
            .into_iter()
            .zip(slot_chunks(&mut self.normals, voxels, slots()))
            .zip(slot_chunks(&mut self.cell_ranges, cells, slots()))
            .zip(order.iter().map(|&(_, i)| &bricks[i]))
            .collect();
        targets
            .into_par_iter()
            .for_each_init(Vec::new, |ranges, (((v, n), c), b)| {
                v.copy_from_slice(&b.voxels);
                n.copy_from_slice(&b.normals);
                crate::brick::cell_ranges(&b.voxels, brick_layout, ranges);
                c.copy_from_slice(ranges);
            });
    }

    /// The macro-cell ranges of the brick in slot index `slot`.
    #[inline]
    pub fn cells(&self, slot: u32) -> &[u32] {
        let cells = self.layout.cells_per_brick();
        &self.cell_ranges[slot as usize * cells..(slot as usize + 1) * cells]
    }

    /// The voxels of the brick in slot `slot`.
    #[inline]
    pub fn brick(&self, slot: SlotCoord) -> &[Voxel] {
        let voxels = self.layout.brick_voxels();
        let base = self.layout.slot_index(slot) as usize * voxels;
        &self.bricks[base..base + voxels]
    }

    /// The normals of the brick in slot index `slot`.
    #[inline]
    pub fn normals(&self, slot: u32) -> &[Normal] {
        let voxels = self.layout.brick_voxels();
        let base = slot as usize * voxels;
        &self.normals[base..base + voxels]
    }

    /// Clears the request bits of the nodes a frame reported.
    pub fn clear_requests(&self, requests: &[Request]) {
        for r in requests {
            self.request_flags[r.node as usize].store(0, Ordering::Relaxed);
        }
    }
}

/// The chunks `slot * per_slot .. (slot + 1) * per_slot` of `data` for `slots` in strictly ascending
/// order, as disjoint mutable slices (so they can be written in parallel).
fn slot_chunks<T>(
    data: &mut [T],
    per_slot: usize,
    slots: impl Iterator<Item = usize>,
) -> Vec<&mut [T]> {
    let mut rest = data;
    let mut start = 0;
    let mut chunks = Vec::new();
    for slot in slots {
        let (_, tail) = std::mem::take(&mut rest).split_at_mut(slot * per_slot - start);
        let (chunk, tail) = tail.split_at_mut(per_slot);
        chunks.push(chunk);
        rest = tail;
        start = (slot + 1) * per_slot;
    }
    chunks
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_respect_budgets_and_limits() {
        for (n, m) in [(2, 8), (3, 27), (2, 16), (3, 9)] {
            let tree = TreeShape::new(n, m, 4).unwrap();
            for brick_bytes in [1u64 << 20, 32 << 20, 256 << 20] {
                let budget = PoolBudget {
                    node_pool_bytes: 1 << 20,
                    brick_pool_bytes: brick_bytes,
                };
                let l = PoolLayout::new(&tree, budget, 2048).unwrap();
                assert!(l.brick_pool_bytes() <= brick_bytes, "{l:?}");
                assert!(l.node_pool_bytes() <= 1 << 20);
                let affordable = brick_bytes / BrickLayout::new(m).bytes() as u64;
                assert!(
                    l.slots() as u64 * 10 >= affordable * 7,
                    "uses most of the budget: {l:?} vs {affordable}"
                );
                assert!(l.texture_extent().iter().all(|&e| e <= 2048));
                for s in [0, 1, l.slots() - 1] {
                    assert_eq!(l.slot_index(l.slot_coord(s)), s);
                }
            }
        }
        let tree = TreeShape::new(2, 8, 4).unwrap();
        assert!(
            PoolLayout::new(
                &tree,
                PoolBudget {
                    node_pool_bytes: 10,
                    brick_pool_bytes: 1 << 20
                },
                2048
            )
            .is_err()
        );
        assert!(
            PoolLayout::new(
                &tree,
                PoolBudget {
                    node_pool_bytes: 1 << 20,
                    brick_pool_bytes: 10
                },
                2048
            )
            .is_err()
        );
        assert!(
            PoolLayout::new(
                &tree,
                PoolBudget {
                    node_pool_bytes: 1 << 20,
                    brick_pool_bytes: 1 << 34
                },
                64
            )
            .is_err()
        );
    }

    /// A budget of k bricks, for every k up to a row of the texture, holds all k: a budget of
    /// [`STILL_MIN_SLOTS`] bricks is enough for a still.
    #[test]
    fn small_budgets_lose_no_brick() {
        let tree = TreeShape::new(2, 16, 5).unwrap();
        let brick_bytes = BrickLayout::new(16).bytes() as u64;
        let per_axis = 2048 / BrickLayout::new(16).edge() as u64;
        for k in 2..=per_axis {
            let budget = PoolBudget {
                node_pool_bytes: 1 << 20,
                brick_pool_bytes: k * brick_bytes,
            };
            let l = PoolLayout::new(&tree, budget, 2048).unwrap();
            assert_eq!(l.slots() as u64, k, "{l:?}");
            if k >= STILL_MIN_SLOTS as u64 {
                assert!(l.check_still_minimum(&tree).is_ok());
            }
        }
    }

    /// Bricks written in parallel land in their own slots, with their own normals and cell ranges, and
    /// a slot an update names twice keeps the later brick — what writing them one by one in order gives.
    #[test]
    fn bricks_written_in_parallel_are_those_written_in_order() {
        let tree = TreeShape::new(2, 8, 4).unwrap();
        let budget = PoolBudget {
            node_pool_bytes: 1 << 20,
            brick_pool_bytes: 1 << 20,
        };
        let layout = PoolLayout::new(&tree, budget, 2048).unwrap();
        let brick_layout = BrickLayout::new(8);
        let voxels = layout.brick_voxels();
        // A distinct brick per write: voxel values depend on the write's number and the voxel's index.
        let brick = |k: usize| -> BrickWrite {
            let v: Vec<Voxel> = (0..voxels)
                .map(|i| ((i * 7 + k * 1009) % 65536) as Voxel)
                .collect();
            let mut n = Vec::new();
            crate::brick::normals(&v, brick_layout, &mut n);
            BrickWrite {
                slot: layout.slot_coord(0),
                voxels: v.into(),
                normals: n.into(),
            }
        };
        let slots = [5, 0, layout.slots() - 1, 5, 3, 0];
        let writes: Vec<BrickWrite> = slots
            .iter()
            .enumerate()
            .map(|(k, &s)| BrickWrite {
                slot: layout.slot_coord(s),
                ..brick(k)
            })
            .collect();
        let mut pools = CpuPools::new(layout);
        pools.apply(&PoolUpdates {
            bricks: writes.clone(),
            ..PoolUpdates::default()
        });
        let mut expected_cells = Vec::new();
        for (k, &s) in slots.iter().enumerate() {
            let latest = slots.iter().rposition(|&t| t == s).unwrap();
            if k != latest {
                continue;
            }
            let w = &writes[k];
            assert_eq!(pools.brick(w.slot), &w.voxels[..], "slot {s}");
            assert_eq!(pools.normals(s), &w.normals[..], "slot {s}");
            crate::brick::cell_ranges(&w.voxels, brick_layout, &mut expected_cells);
            assert_eq!(pools.cells(s), &expected_cells[..], "slot {s}");
        }
        // Slots no write named stay as they were.
        assert!(pools.brick(layout.slot_coord(1)).iter().all(|&v| v == 0));
        assert!(pools.cells(1).iter().all(|&c| c == 0));
    }
}
