//! What a store's metadata and statistics say about its bricks, whoever reads the chunks: the levels'
//! shapes, the classes of nodes (from the statistics alone), and the gather of a node's brick from the
//! chunks it overlaps. Both readers stand on it — [`crate::StoreProducer`] (zarrs: folders and URLs,
//! natively) and [`crate::remote::RemoteStore`] (asynchronous fetches: the web viewer) — so a store gives
//! the same classes and bit-identical bricks whichever reads it.
//!
//! Classes come from the *subtree* range of a node: the union of its own border-inclusive range and
//! those of every finer brick it covers, since rays skip a node — or take it as constant — together
//! with everything below it. A node outside the volume is `Empty`; a subtree range that quantizes to
//! one value is `Constant` (`Empty` for 0); any other node is `Data` with that range. Without
//! statistics for the whole subtree a node is `Data` over the whole range: it renders correctly,
//! without empty-space skipping.

use std::sync::Arc;

use gigavox::brick::{self, Voxel};
use gigavox::mip;
use gigavox::producer::{self as gp, NodeClass, ProduceError};
use gigavox::tree::NodeKey;
use gigavox::volume::VolumeInfo;

/// A normalised (min, max).
pub type Range16 = (Voxel, Voxel);

/// One level of a store, as far as bricks are concerned.
#[derive(Debug, Clone, PartialEq)]
pub struct LevelGeometry {
    /// Its index in the store (0: the finest).
    pub store_level: usize,
    /// (x, y, z) voxels.
    pub dims: [usize; 3],
    /// Read granularity (x, y, z): the (inner) chunk shape, or the whole level when held in memory.
    /// Every chunk is this shape, also at the level's far edges (zarr pads them).
    pub chunk: [usize; 3],
    /// Normalised per-brick ranges `[bz][by][bx]`, border included, when the store has statistics.
    pub stats: Option<Vec<Range16>>,
    /// Per-brick ranges of the whole subtree below each brick, same order; `None` unless this level
    /// and every finer one have statistics. Filled by [`StoreGeometry::new`].
    pub subtree: Option<Vec<Range16>>,
}

impl LevelGeometry {
    /// A level of `dims` voxels read in chunks of `chunk`, with its statistics if any.
    pub fn new(
        store_level: usize,
        dims: [usize; 3],
        chunk: [usize; 3],
        stats: Option<Vec<Range16>>,
    ) -> Self {
        Self {
            store_level,
            dims,
            chunk,
            stats,
            subtree: None,
        }
    }

    /// Bricks per axis (x, y, z) of edge `m`.
    pub fn bricks(&self, m: usize) -> [usize; 3] {
        self.dims.map(|d| d.div_ceil(m))
    }
}

/// The chunks a node's brick overlaps and where each brick voxel lies in them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BrickChunks {
    /// Per axis (x, y, z): the chunk indices the brick's voxels fall in, ascending.
    axis_chunks: [Vec<u64>; 3],
    /// Per axis and brick voxel: (position in `axis_chunks`, offset within that chunk).
    axis_map: [Vec<(usize, usize)>; 3],
}

impl BrickChunks {
    /// The chunks, as `[z, y, x]` chunk indices, in the order [`StoreGeometry::gather`] takes them.
    pub fn chunks(&self) -> impl Iterator<Item = [u64; 3]> + '_ {
        let [xs, ys, zs] = &self.axis_chunks;
        zs.iter().flat_map(move |&z| {
            ys.iter()
                .flat_map(move |&y| xs.iter().map(move |&x| [z, y, x]))
        })
    }

    pub fn len(&self) -> usize {
        self.axis_chunks.iter().map(Vec::len).product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A store's volume and levels. See the module documentation.
#[derive(Debug, Clone, PartialEq)]
pub struct StoreGeometry {
    pub info: VolumeInfo,
    /// Indexed by tree level: tree level `l` is store level `D−1−l`.
    pub levels: Vec<LevelGeometry>,
}

impl StoreGeometry {
    /// The geometry of `info`'s tree over `levels` (indexed by tree level); computes the subtree ranges.
    pub fn new(info: VolumeInfo, mut levels: Vec<LevelGeometry>) -> Self {
        let tree = info.tree;
        subtree_ranges(&mut levels, tree.n as usize, tree.brick_size as usize);
        Self { info, levels }
    }

    /// The node lies beyond the volume's voxels at its level.
    pub fn outside(&self, key: NodeKey) -> bool {
        let level = &self.levels[key.level as usize];
        let first = key.first_voxel(self.info.tree.brick_size);
        (0..3).any(|a| first[a] as usize >= level.dims[a])
    }

    /// The node's class, from the statistics only (see the module documentation).
    pub fn classify(&self, key: NodeKey) -> Result<NodeClass, ProduceError> {
        gp::check_request(&self.info, key, None)?;
        if self.outside(key) {
            return Ok(NodeClass::EMPTY);
        }
        let level = &self.levels[key.level as usize];
        let terminal = key.level == self.info.tree.finest_level();
        let Some(subtree) = &level.subtree else {
            // Without statistics for the whole subtree nothing below is known: data, never skipped.
            // (`gigavox convert` of such a store adds the statistics.)
            return Ok(NodeClass::data(0.0, 1.0, terminal));
        };
        let [bx, by, _] = level.bricks(self.info.tree.brick_size as usize);
        let (lo, hi) = subtree[(key.z as usize * by + key.y as usize) * bx + key.x as usize];
        Ok(if lo == hi {
            if lo == 0 {
                NodeClass::EMPTY
            } else {
                NodeClass::constant(brick::dequantize(lo))
            }
        } else {
            NodeClass::data(brick::dequantize(lo), brick::dequantize(hi), terminal)
        })
    }

    /// The chunks of `key`'s level that its brick — level voxels `first − 1 .. first + M + 1`, clamped
    /// to the level — overlaps.
    pub fn brick_chunks(&self, key: NodeKey) -> BrickChunks {
        let level = &self.levels[key.level as usize];
        let edge = self.info.tree.brick_size as usize + 2;
        let first = key.first_voxel(self.info.tree.brick_size);
        let mut axis_chunks: [Vec<u64>; 3] = Default::default();
        let mut axis_map: [Vec<(usize, usize)>; 3] = Default::default();
        for a in 0..3 {
            let cs = level.chunk[a];
            for b in 0..edge {
                let c = (first[a] + b as i64 - 1).clamp(0, level.dims[a] as i64 - 1) as usize;
                let ci = (c / cs) as u64;
                if axis_chunks[a].last() != Some(&ci) {
                    axis_chunks[a].push(ci);
                }
                axis_map[a].push((axis_chunks[a].len() - 1, c % cs));
            }
        }
        BrickChunks {
            axis_chunks,
            axis_map,
        }
    }

    /// Fills `out` with `key`'s brick from `chunks`, the normalised chunks of `plan` in its order.
    pub fn gather(
        &self,
        key: NodeKey,
        plan: &BrickChunks,
        chunks: &[Arc<Vec<Voxel>>],
        out: &mut [Voxel],
    ) {
        let level = &self.levels[key.level as usize];
        let [nx, ny] = [plan.axis_chunks[0].len(), plan.axis_chunks[1].len()];
        let [csx, csy, _] = level.chunk;
        // A brick row crosses few chunks (its border voxels are a neighbour's, or clamped repeats):
        // copy it as runs of consecutive voxels of one chunk row instead of voxel by voxel.
        let runs = x_runs(&plan.axis_map[0]);
        let mut rows = out.chunks_exact_mut(plan.axis_map[0].len());
        for &(sz, wz) in &plan.axis_map[2] {
            for &(sy, wy) in &plan.axis_map[1] {
                let Some(out_row) = rows.next() else { return };
                let row = (sz * ny + sy) * nx;
                let within_row = (wz * csy + wy) * csx;
                for &XRun {
                    at,
                    len,
                    chunk,
                    from,
                } in &runs
                {
                    let source = &chunks[row + chunk][within_row + from..][..len];
                    out_row[at..at + len].copy_from_slice(source);
                }
            }
        }
    }
}

/// Brick voxels `at..at + len` of a row: voxels `from..from + len` of the row of chunk `chunk` (position
/// along x in the plan).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct XRun {
    at: usize,
    len: usize,
    chunk: usize,
    from: usize,
}

/// The x axis map of a plan (chunk position and offset per brick voxel) as runs of one chunk and
/// consecutive offsets.
fn x_runs(map: &[(usize, usize)]) -> Vec<XRun> {
    let mut runs: Vec<XRun> = Vec::new();
    for (at, &(chunk, from)) in map.iter().enumerate() {
        match runs.last_mut() {
            Some(r) if r.chunk == chunk && r.from + r.len == from => r.len += 1,
            _ => runs.push(XRun {
                at,
                len: 1,
                chunk,
                from,
            }),
        }
    }
    runs
}

/// Fills [`LevelGeometry::subtree`] from the finest level up (`levels` indexed by tree level): a brick's
/// subtree range is the union of its own range and its N³ children's subtree ranges. Statistics are one
/// entry per brick, so this costs a pass over them at open time, a small fraction of the store.
fn subtree_ranges(levels: &mut [LevelGeometry], n: usize, m: usize) {
    let union = |a: Range16, b: Range16| (a.0.min(b.0), a.1.max(b.1));
    for l in (0..levels.len()).rev() {
        let (coarser, finer) = levels.split_at_mut(l + 1);
        let level = &mut coarser[l];
        let Some(own) = &level.stats else { continue };
        let subtree = match finer.first() {
            None => own.clone(),
            Some(child_level) => {
                let Some(child) = &child_level.subtree else {
                    continue;
                };
                let [bx, by, bz] = level.bricks(m);
                let [cx, cy, cz] = child_level.bricks(m);
                let mut out = own.clone();
                for z in 0..bz {
                    for y in 0..by {
                        for x in 0..bx {
                            let r = &mut out[(z * by + y) * bx + x];
                            for kz in (z * n..(z + 1) * n).filter(|&k| k < cz) {
                                for ky in (y * n..(y + 1) * n).filter(|&k| k < cy) {
                                    for kx in (x * n..(x + 1) * n).filter(|&k| k < cx) {
                                        *r = union(*r, child[(kz * cy + ky) * cx + kx]);
                                    }
                                }
                            }
                        }
                    }
                }
                out
            }
        };
        level.subtree = Some(subtree);
    }
}

/// The volume a store describes: named `name`, or `location` when it has none; the tree covering
/// `dims` with factor `n` and bricks of `m`.
pub fn volume_info(
    name: &str,
    location: &str,
    (n, m): (u32, u32),
    dims: [u64; 3],
    spacing: [f64; 3],
    value_range: [f64; 2],
) -> Result<VolumeInfo, String> {
    let max_dim = *dims.iter().max().unwrap_or(&1);
    let tree = gigavox::tree::TreeShape::covering(n, m, max_dim).map_err(|e| e.to_string())?;
    Ok(VolumeInfo {
        name: if name.is_empty() { location } else { name }.to_owned(),
        tree,
        dims,
        spacing,
        value_range,
    })
}

/// Dims of store level `level` of a pyramid over `dims0` reduced by `n` per level.
pub fn level_dims(dims0: [usize; 3], n: usize, level: usize) -> [usize; 3] {
    (0..level).fold(dims0, |d, _| mip::reduced_dims(d, n))
}

/// The stored voxel of a source value: the dense producer's rule ([`mip::Normaliser`]), so a volume gives
/// bit-identical bricks from memory and from its store.
pub fn normaliser(info: &VolumeInfo) -> mip::Normaliser {
    mip::Normaliser::new(info.value_range)
}

/// Normalises raw `[bz, by, bx, 2]` statistics (min, max pairs) of a level.
pub fn normalise_stats<T: mip::Sample>(raw: &[T], info: &VolumeInfo) -> Vec<Range16> {
    let norm = normaliser(info);
    raw.chunks_exact(2)
        .map(|p| (norm.voxel(p[0].to_f64()), norm.voxel(p[1].to_f64())))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs expand back to the map they came from, and split it only where the chunk changes or the
    /// offsets stop being consecutive (a clamped border repeats a voxel).
    #[test]
    fn x_runs_expand_to_the_axis_map() {
        let map = [
            (0, 31),
            (1, 0),
            (1, 1),
            (1, 2),
            (2, 0),
            (2, 0),
            (2, 1),
            (2, 5),
        ];
        let runs = x_runs(&map);
        let expanded: Vec<(usize, usize)> = runs
            .iter()
            .flat_map(|r| (0..r.len).map(move |k| (r.chunk, r.from + k)))
            .collect();
        assert_eq!(expanded, map);
        assert_eq!(runs.len(), 5, "{runs:?}");
        assert!(runs.windows(2).all(|w| w[0].at + w[0].len == w[1].at));
    }
}
