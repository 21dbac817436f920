//! Whole-chunk reads for sources sliced box by box (the Python package's lazy array-likes): bricks are
//! assembled from aligned blocks of the source, each read once through one slice, kept in a
//! byte-bounded cache and shared by every brick that overlaps it.
//!
//! Why: a brick's box carries a 1-voxel border, so it overlaps up to 27 of the source's chunks when the
//! chunks are brick-sized. Slicing each brick's box straight from a zarr or dask array decompresses (or
//! computes) every one of those chunks for every brick — a chunk was read up to 27 times, one Python
//! call per brick. With blocks aligned to the source's own chunk grid (the caller picks the block shape:
//! the array's chunks, or shards, grown to at least a few bricks' worth), a chunk is read once while it
//! stays cached, and two threads that want the same block wait for one read of it.
//!
//! Invariant: a cached block of level `s` and index `b` holds the source's voxels
//! `[b·edge, min((b+1)·edge, dims))` per axis, x fastest — exactly what a slice of that box returns.

use std::any::Any;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use crate::mip::Sample;

/// A block of one level: its index per axis (x, y, z).
type BlockKey = (usize, [u64; 3]);

/// A block as read: its voxels (a `Vec<T>` of the level's sample type) and their range.
#[derive(Debug, Clone)]
struct Block {
    voxels: Arc<dyn Any + Send + Sync>,
    /// The smallest and largest voxel, in source units.
    range: [f64; 2],
}

/// A block, or the read's error message.
type BlockData = Result<Block, String>;

#[derive(Debug)]
struct Entry {
    /// Filled once by the first thread that wants the block; others wait on it.
    cell: Arc<OnceLock<BlockData>>,
    bytes: u64,
    last_used: u64,
}

#[derive(Debug, Default)]
struct Blocks {
    entries: HashMap<BlockKey, Entry>,
    bytes: u64,
    clock: u64,
}

/// See the module docs.
#[derive(Debug)]
pub struct BlockCache {
    /// Block edge per given level, (x, y, z), every entry ≥ 1.
    edges: Vec<[u64; 3]>,
    /// Level dims (x, y, z), to clamp the last block of each axis.
    dims: Vec<[u64; 3]>,
    budget_bytes: u64,
    blocks: Mutex<Blocks>,
}

impl BlockCache {
    /// `edges` and `dims` per given level, finest first; `budget_bytes` bounds the blocks kept (the
    /// blocks one brick needs are kept while it is assembled, whatever the budget).
    pub fn new(edges: Vec<[u64; 3]>, dims: Vec<[u64; 3]>, budget_bytes: u64) -> Self {
        Self {
            edges: edges.into_iter().map(|e| e.map(|v| v.max(1))).collect(),
            dims,
            budget_bytes,
            blocks: Mutex::new(Blocks::default()),
        }
    }

    /// The box `[lo, hi)` of level `s` (x fastest), assembled from its blocks; `read(lo, hi)` slices the
    /// source (one block at a time) and returns its voxels, x fastest.
    pub fn read_box<T: Sample + Default>(
        &self,
        s: usize,
        lo: [u64; 3],
        hi: [u64; 3],
        read: impl Fn([u64; 3], [u64; 3]) -> Result<Vec<T>, String>,
    ) -> Result<Vec<T>, String> {
        let edge = self.edges[s];
        let dims = self.dims[s];
        let size = [0, 1, 2].map(|a| (hi[a] - lo[a]) as usize);
        let mut out = vec![T::default(); size[0] * size[1] * size[2]];
        let first = [0, 1, 2].map(|a| lo[a] / edge[a]);
        let last = [0, 1, 2].map(|a| (hi[a] - 1) / edge[a]);
        for bz in first[2]..=last[2] {
            for by in first[1]..=last[1] {
                for bx in first[0]..=last[0] {
                    let b = [bx, by, bz];
                    let b_lo = [0, 1, 2].map(|a| b[a] * edge[a]);
                    let b_hi = [0, 1, 2].map(|a| ((b[a] + 1) * edge[a]).min(dims[a]));
                    let block = self.block::<T>((s, b), b_lo, b_hi, &read)?;
                    copy_overlap(&block, b_lo, b_hi, &mut out, lo, hi);
                }
            }
        }
        Ok(out)
    }

    fn block<T: Sample>(
        &self,
        key: BlockKey,
        lo: [u64; 3],
        hi: [u64; 3],
        read: &impl Fn([u64; 3], [u64; 3]) -> Result<Vec<T>, String>,
    ) -> Result<Arc<Vec<T>>, String> {
        let voxels: u64 = (0..3).map(|a| hi[a] - lo[a]).product();
        let bytes = voxels * std::mem::size_of::<T>() as u64;
        let cell = {
            let mut blocks = self.blocks.lock().unwrap_or_else(|p| p.into_inner());
            blocks.clock += 1;
            let now = blocks.clock;
            if !blocks.entries.contains_key(&key) {
                blocks.evict_for(bytes, self.budget_bytes);
                blocks.bytes += bytes;
            }
            let entry = blocks.entries.entry(key).or_insert_with(|| Entry {
                cell: Arc::new(OnceLock::new()),
                bytes,
                last_used: now,
            });
            entry.last_used = now;
            entry.cell.clone()
        };
        let data = cell.get_or_init(|| {
            read(lo, hi).map(|v| {
                let range = v
                    .iter()
                    .fold([f64::INFINITY, f64::NEG_INFINITY], |[lo, hi], x| {
                        let x = x.to_f64();
                        [lo.min(x), hi.max(x)]
                    });
                Block {
                    voxels: Arc::new(v),
                    range,
                }
            })
        });
        match data {
            Ok(block) => block
                .voxels
                .clone()
                .downcast::<Vec<T>>()
                .map_err(|_| "a cached block has another sample type".to_string()),
            Err(message) => {
                // Not kept: a later render tries again (the error is raised by this one).
                let mut blocks = self.blocks.lock().unwrap_or_else(|p| p.into_inner());
                if let Some(entry) = blocks.entries.remove(&key) {
                    blocks.bytes -= entry.bytes;
                }
                Err(message.clone())
            }
        }
    }

    /// The range of the voxels of box `[lo, hi)` of level `s` — a superset: the range of every block
    /// it overlaps — when all those blocks are cached; `None` otherwise (nothing is read).
    pub fn cached_range(&self, s: usize, lo: [u64; 3], hi: [u64; 3]) -> Option<[f64; 2]> {
        let edge = self.edges[s];
        let dims = self.dims[s];
        let hi = [0, 1, 2].map(|a| hi[a].min(dims[a]));
        if (0..3).any(|a| lo[a] >= hi[a]) {
            return None;
        }
        let first = [0, 1, 2].map(|a| lo[a] / edge[a]);
        let last = [0, 1, 2].map(|a| (hi[a] - 1) / edge[a]);
        let blocks = self.blocks.lock().unwrap_or_else(|p| p.into_inner());
        let mut range = [f64::INFINITY, f64::NEG_INFINITY];
        for bz in first[2]..=last[2] {
            for by in first[1]..=last[1] {
                for bx in first[0]..=last[0] {
                    let entry = blocks.entries.get(&(s, [bx, by, bz]))?;
                    let Some(Ok(block)) = entry.cell.get() else {
                        return None;
                    };
                    range = [range[0].min(block.range[0]), range[1].max(block.range[1])];
                }
            }
        }
        Some(range)
    }

    /// Blocks cached now and their bytes (for tests).
    #[cfg(test)]
    fn usage(&self) -> (usize, u64) {
        let blocks = self.blocks.lock().unwrap_or_else(|p| p.into_inner());
        (blocks.entries.len(), blocks.bytes)
    }
}

impl Blocks {
    /// Drops least recently used blocks until `incoming` more bytes fit `budget` (or none is left).
    fn evict_for(&mut self, incoming: u64, budget: u64) {
        while self.bytes + incoming > budget {
            let Some((&key, _)) = self.entries.iter().min_by_key(|(_, e)| e.last_used) else {
                return;
            };
            if let Some(entry) = self.entries.remove(&key) {
                self.bytes -= entry.bytes;
            }
        }
    }
}

/// Copies the part of block `[b_lo, b_hi)` that lies in the box `[lo, hi)` into `out` (the box's voxels).
fn copy_overlap<T: Copy>(
    block: &[T],
    b_lo: [u64; 3],
    b_hi: [u64; 3],
    out: &mut [T],
    lo: [u64; 3],
    hi: [u64; 3],
) {
    let from = [0, 1, 2].map(|a| lo[a].max(b_lo[a]));
    let to = [0, 1, 2].map(|a| hi[a].min(b_hi[a]));
    if (0..3).any(|a| from[a] >= to[a]) {
        return;
    }
    let bsize = [0, 1, 2].map(|a| (b_hi[a] - b_lo[a]) as usize);
    let osize = [0, 1, 2].map(|a| (hi[a] - lo[a]) as usize);
    let run = (to[0] - from[0]) as usize;
    for z in from[2]..to[2] {
        for y in from[1]..to[1] {
            let src = (((z - b_lo[2]) as usize * bsize[1] + (y - b_lo[1]) as usize) * bsize[0])
                + (from[0] - b_lo[0]) as usize;
            let dst = (((z - lo[2]) as usize * osize[1] + (y - lo[1]) as usize) * osize[0])
                + (from[0] - lo[0]) as usize;
            out[dst..dst + run].copy_from_slice(&block[src..src + run]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// A level whose voxel at (x, y, z) is x + 100·y + 10000·z (exact in f32 here).
    fn source(lo: [u64; 3], hi: [u64; 3]) -> Vec<f32> {
        let mut v = Vec::new();
        for z in lo[2]..hi[2] {
            for y in lo[1]..hi[1] {
                for x in lo[0]..hi[0] {
                    v.push((x + 100 * y + 10000 * z) as f32);
                }
            }
        }
        v
    }

    #[test]
    fn boxes_equal_direct_slices_and_blocks_are_read_once() {
        let dims = [37, 29, 23];
        let cache = BlockCache::new(vec![[16, 8, 5]], vec![dims], u64::MAX);
        let calls = AtomicUsize::new(0);
        let read = |lo: [u64; 3], hi: [u64; 3]| {
            calls.fetch_add(1, Ordering::Relaxed);
            Ok(source(lo, hi))
        };
        let boxes = [
            ([0, 0, 0], [37, 29, 23]),
            ([3, 7, 4], [21, 9, 11]),
            ([15, 7, 4], [17, 9, 6]),
            ([36, 28, 22], [37, 29, 23]),
        ];
        for (lo, hi) in boxes {
            assert_eq!(cache.read_box(0, lo, hi, read).unwrap(), source(lo, hi));
        }
        // The first box covers every block: 3 × 4 × 5 of them, each read once.
        assert_eq!(calls.load(Ordering::Relaxed), 3 * 4 * 5);
    }

    #[test]
    fn cached_ranges_cover_the_box_and_need_every_block() {
        let dims = [32, 16, 16];
        let cache = BlockCache::new(vec![[16, 16, 16]], vec![dims], u64::MAX);
        let read = |lo: [u64; 3], hi: [u64; 3]| Ok(source(lo, hi));
        assert_eq!(cache.cached_range(0, [0, 0, 0], [8, 8, 8]), None);
        cache.read_box(0, [0, 0, 0], [4, 4, 4], read).unwrap();
        // The first block is cached: its range covers the box (x + 100·y + 10000·z over 16³).
        let r = cache.cached_range(0, [2, 2, 2], [8, 8, 8]).unwrap();
        assert_eq!(r, [0.0, 15.0 + 1500.0 + 150000.0]);
        let exact = source([2, 2, 2], [8, 8, 8]);
        assert!(exact.iter().all(|&v| r[0] <= v as f64 && v as f64 <= r[1]));
        // A box reaching into the second block needs it too.
        assert_eq!(cache.cached_range(0, [10, 0, 0], [20, 4, 4]), None);
        cache.read_box(0, [16, 0, 0], [17, 1, 1], read).unwrap();
        assert_eq!(
            cache.cached_range(0, [10, 0, 0], [40, 4, 4]),
            Some([0.0, 31.0 + 1500.0 + 150000.0])
        );
    }

    #[test]
    fn the_budget_bounds_what_is_kept_and_errors_are_not_cached() {
        let dims = [64, 8, 8];
        // Blocks of 8³ f32 voxels = 2 KiB; room for two.
        let cache = BlockCache::new(vec![[8, 8, 8]], vec![dims], 4096);
        let read = |lo: [u64; 3], hi: [u64; 3]| Ok(source(lo, hi));
        assert_eq!(
            cache.read_box(0, [0, 0, 0], [64, 8, 8], read).unwrap(),
            source([0, 0, 0], [64, 8, 8])
        );
        assert!(cache.usage().1 <= 4096 && cache.usage().0 <= 2);
        let failing = |_: [u64; 3], _: [u64; 3]| -> Result<Vec<f32>, String> { Err("no".into()) };
        let fresh = BlockCache::new(vec![[8, 8, 8]], vec![dims], 1 << 20);
        assert_eq!(
            fresh.read_box(0, [0, 0, 0], [4, 4, 4], failing),
            Err("no".into())
        );
        assert_eq!(fresh.usage(), (0, 0));
        assert!(fresh.read_box(0, [0, 0, 0], [4, 4, 4], read).is_ok());
    }
}
