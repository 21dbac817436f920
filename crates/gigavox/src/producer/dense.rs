//! An in-memory dense volume as a producer: the whole mip pyramid built up front, bricks cut on demand.
//!
//! [`DenseProducer::new`] picks the shallowest tree whose finest level covers the volume
//! ([`TreeShape::covering`]), keeps the data as the finest level `D−1` and builds every coarser level with
//! [`crate::mip::reduce`] in the source type (level `l` has `ceil(dims_(l+1) / N)` voxels per axis), so a
//! volume served from memory and the same volume written to a store see identical voxels. Normalisation
//! is [`crate::mip::Normaliser`] over [`crate::mip::DType::value_range`] (the data type's natural range
//! for integers, the data's own min/max for `f32`), the rule the store reader uses too. A volume has the
//! same tree from memory and from its store when both use the same `N` and `M`; sampled volumes default
//! to [`DEFAULT_BRICK_SIZE`] everywhere.
//!
//! Classification is O(1): at build time every node that overlaps its level's real dims gets two range
//! words ([`crate::node::pack_range`]): the range of its own brick (border included), and the range of its
//! whole subtree, which is its `Data` bounds and so its node range word. A node is `Constant` only when
//! its subtree is, so a coarse brick that happens to average to one value (a checkerboard one level
//! down) is still refined. Only nodes beyond the real dims are `Empty`; a uniform region inside the volume
//! is `Constant(v)` even when `v == 0`. Memory for ranges is 8 bytes per node.

use std::fmt;
use std::sync::Arc;

use rayon::prelude::*;
use thiserror::Error;

use crate::brick::{QUANTUM, Voxel, dequantize};
use crate::mip::{self, DType, Normaliser, Sample};
use crate::node::{pack_range, unpack_range};
use crate::producer::grid::{BrickAxes, beyond_dims, clamp_to_edge, fill_rows};
use crate::producer::{NodeClass, ProduceError, Producer, check_request};
use crate::tree::{NodeKey, TreeError, TreeShape};
use crate::volume::VolumeInfo;

/// The brick edge `M` of sampled volumes unless the user says otherwise: `gigavox convert`'s default and
/// the renderer's for raw volumes held in memory. One value, because a different `M` is a different tree
/// (other depth, other node boundaries) and so a slightly different image of the same volume.
pub const DEFAULT_BRICK_SIZE: u32 = 32;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum DenseError {
    #[error("volume dims {dims:?} must be at least 1 voxel on every axis")]
    EmptyDims { dims: [u64; 3] },
    #[error("volume dims {dims:?} hold more voxels than this machine can address")]
    TooLarge { dims: [u64; 3] },
    #[error("volume dims {dims:?} hold {expected} voxels but the {dtype} data has {got}")]
    LengthMismatch {
        dims: [u64; 3],
        dtype: DType,
        expected: usize,
        got: usize,
    },
    #[error("voxel spacing {spacing:?} must be finite and positive on every axis")]
    BadSpacing { spacing: [f64; 3] },
    #[error("f32 voxel {index} is {value}: dense volumes hold finite values only")]
    NonFinite { index: usize, value: f32 },
    #[error("no tree of bricks covers dims {dims:?}: {source}")]
    Tree {
        dims: [u64; 3],
        #[source]
        source: TreeError,
    },
}

/// Voxels of a dense volume in their source type, x fastest.
#[derive(Clone, PartialEq)]
pub enum DenseData {
    U8(Vec<u8>),
    U16(Vec<u16>),
    I16(Vec<i16>),
    F32(Vec<f32>),
}

impl DenseData {
    pub fn len(&self) -> usize {
        match self {
            DenseData::U8(v) => v.len(),
            DenseData::U16(v) => v.len(),
            DenseData::I16(v) => v.len(),
            DenseData::F32(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn dtype(&self) -> DType {
        match self {
            DenseData::U8(_) => DType::U8,
            DenseData::U16(_) => DType::U16,
            DenseData::I16(_) => DType::I16,
            DenseData::F32(_) => DType::F32,
        }
    }
}

/// Shows type and length only: the voxels themselves run to hundreds of megabytes.
/// Voxels owned elsewhere that a producer reads in place (x fastest), such as a read-only numpy array:
/// the finest level is then never copied.
pub type SharedSlice<T> = Arc<dyn AsRef<[T]> + Send + Sync>;

/// A volume's voxels by type, borrowed ([`DenseProducer::from_shared`]).
#[derive(Clone)]
pub enum SharedData {
    U8(SharedSlice<u8>),
    U16(SharedSlice<u16>),
    I16(SharedSlice<i16>),
    F32(SharedSlice<f32>),
}

impl SharedData {
    fn len(&self) -> usize {
        match self {
            SharedData::U8(v) => (**v).as_ref().len(),
            SharedData::U16(v) => (**v).as_ref().len(),
            SharedData::I16(v) => (**v).as_ref().len(),
            SharedData::F32(v) => (**v).as_ref().len(),
        }
    }

    fn dtype(&self) -> DType {
        match self {
            SharedData::U8(_) => DType::U8,
            SharedData::U16(_) => DType::U16,
            SharedData::I16(_) => DType::I16,
            SharedData::F32(_) => DType::F32,
        }
    }
}

impl fmt::Debug for SharedData {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "SharedData::{}({} voxels)", self.dtype(), self.len())
    }
}

/// One pyramid level's voxels: the coarse levels the producer made, or the source's own.
enum LevelBuf<T> {
    Owned(Vec<T>),
    Shared(SharedSlice<T>),
}

impl<T> std::ops::Deref for LevelBuf<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        match self {
            LevelBuf::Owned(v) => v,
            LevelBuf::Shared(s) => (**s).as_ref(),
        }
    }
}

impl fmt::Debug for DenseData {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "DenseData::{}({} voxels)", self.dtype(), self.len())
    }
}

/// A dense volume: `dims` voxels (x fastest) of `spacing` world units each. Invariant (checked by
/// [`DenseVolume::new`]): every dim ≥ 1, `data.len() = dims.x·dims.y·dims.z`, spacing finite and
/// positive, `f32` values finite.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseVolume {
    data: DenseData,
    dims: [u64; 3],
    spacing: [f64; 3],
}

impl DenseVolume {
    pub fn new(data: DenseData, dims: [u64; 3], spacing: [f64; 3]) -> Result<Self, DenseError> {
        let f32_values = match &data {
            DenseData::F32(values) => Some(values.as_slice()),
            _ => None,
        };
        check_volume(data.len(), data.dtype(), f32_values, dims, spacing)?;
        Ok(Self {
            data,
            dims,
            spacing,
        })
    }

    /// An `f32` volume whose voxel `(x, y, z)` is `f(x, y, z)`: procedural fills and test volumes.
    pub fn from_fn(
        dims: [u64; 3],
        spacing: [f64; 3],
        f: impl Fn(u64, u64, u64) -> f32,
    ) -> Result<Self, DenseError> {
        let mut values = Vec::with_capacity(voxel_count(dims)?);
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    values.push(f(x, y, z));
                }
            }
        }
        Self::new(DenseData::F32(values), dims, spacing)
    }

    pub fn data(&self) -> &DenseData {
        &self.data
    }

    pub fn dims(&self) -> [u64; 3] {
        self.dims
    }

    pub fn spacing(&self) -> [f64; 3] {
        self.spacing
    }

    pub fn dtype(&self) -> DType {
        self.data.dtype()
    }
}

/// The invariants of [`DenseVolume`], for owned and borrowed voxels alike.
fn check_volume(
    len: usize,
    dtype: DType,
    f32_values: Option<&[f32]>,
    dims: [u64; 3],
    spacing: [f64; 3],
) -> Result<(), DenseError> {
    let expected = voxel_count(dims)?;
    if len != expected {
        return Err(DenseError::LengthMismatch {
            dims,
            dtype,
            expected,
            got: len,
        });
    }
    if spacing.iter().any(|&s| !(s.is_finite() && s > 0.0)) {
        return Err(DenseError::BadSpacing { spacing });
    }
    if let Some(values) = f32_values
        && let Some(index) = values.iter().position(|v| !v.is_finite())
    {
        return Err(DenseError::NonFinite {
            index,
            value: values[index],
        });
    }
    Ok(())
}

fn voxel_count(dims: [u64; 3]) -> Result<usize, DenseError> {
    if dims.contains(&0) {
        return Err(DenseError::EmptyDims { dims });
    }
    dims.iter()
        .try_fold(1u64, |acc, &d| acc.checked_mul(d))
        .and_then(|n| usize::try_from(n).ok())
        .ok_or(DenseError::TooLarge { dims })
}

/// Serves a [`DenseVolume`] as an N³-tree of bricks. See the module docs.
pub struct DenseProducer {
    info: VolumeInfo,
    pyramid: Box<dyn Pyramid>,
    /// Per level, coarsest first.
    ranges: Vec<LevelRanges>,
}

impl fmt::Debug for DenseProducer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("DenseProducer")
            .field("info", &self.info)
            .field("dtype", &self.pyramid.dtype())
            .finish_non_exhaustive()
    }
}

impl DenseProducer {
    /// Builds the pyramid and the node ranges for a tree of branching `n` and bricks of `brick_size`.
    pub fn new(volume: DenseVolume, n: u32, brick_size: u32) -> Result<Self, DenseError> {
        let (dims, spacing, dtype) = (volume.dims, volume.spacing, volume.dtype());
        Self::build(
            dims,
            spacing,
            dtype,
            n,
            brick_size,
            |udims, tree| match volume.data {
                DenseData::U8(v) => typed(LevelBuf::Owned(v), udims, tree),
                DenseData::U16(v) => typed(LevelBuf::Owned(v), udims, tree),
                DenseData::I16(v) => typed(LevelBuf::Owned(v), udims, tree),
                DenseData::F32(v) => typed(LevelBuf::Owned(v), udims, tree),
            },
        )
    }

    /// Like [`DenseProducer::new`] over voxels owned elsewhere, read in place: the finest level is
    /// never copied (the coarser levels, `1/(N³−1)` of it together, are made as always). The same
    /// checks as [`DenseVolume::new`] apply.
    pub fn from_shared(
        data: SharedData,
        dims: [u64; 3],
        spacing: [f64; 3],
        n: u32,
        brick_size: u32,
    ) -> Result<Self, DenseError> {
        let f32_values = match &data {
            SharedData::F32(values) => Some((**values).as_ref()),
            _ => None,
        };
        check_volume(data.len(), data.dtype(), f32_values, dims, spacing)?;
        let dtype = data.dtype();
        Self::build(
            dims,
            spacing,
            dtype,
            n,
            brick_size,
            |udims, tree| match data {
                SharedData::U8(v) => typed(LevelBuf::Shared(v), udims, tree),
                SharedData::U16(v) => typed(LevelBuf::Shared(v), udims, tree),
                SharedData::I16(v) => typed(LevelBuf::Shared(v), udims, tree),
                SharedData::F32(v) => typed(LevelBuf::Shared(v), udims, tree),
            },
        )
    }

    fn build(
        dims: [u64; 3],
        spacing: [f64; 3],
        dtype: DType,
        n: u32,
        brick_size: u32,
        pyramid: impl FnOnce([usize; 3], TreeShape) -> (Box<dyn Pyramid>, [f64; 2]),
    ) -> Result<Self, DenseError> {
        let tree_error = |source| DenseError::Tree { dims, source };
        // Validates N and M before `covering` iterates on them.
        TreeShape::new(n, brick_size, 1).map_err(tree_error)?;
        let max_dim = dims.iter().copied().max().unwrap_or(1);
        let tree = TreeShape::covering(n, brick_size, max_dim).map_err(tree_error)?;
        let name = format!("dense {}x{}x{} {dtype}", dims[0], dims[1], dims[2]);
        let (pyramid, value_range) = pyramid(dims.map(|d| d as usize), tree);
        let info = VolumeInfo {
            name,
            tree,
            dims,
            spacing,
            value_range,
        };
        let ranges = build_ranges(pyramid.as_ref(), &tree);
        Ok(Self {
            info,
            pyramid,
            ranges,
        })
    }

    /// Renames the volume (the name shown by tools and in conformance failures).
    pub fn named(mut self, name: impl Into<String>) -> Self {
        self.info.name = name.into();
        self
    }

    /// Real extent of `level` in its own voxels; `[0,0,0]` for a level the tree does not have.
    pub fn level_dims(&self, level: u32) -> [u64; 3] {
        self.ranges
            .get(level as usize)
            .map_or([0; 3], |r| r.dims.map(|d| d as u64))
    }

    /// Normalised value of voxel `p` of `level` before quantization (bricks hold `quantize` of it); a
    /// `p` beyond the level's dims reads the nearest voxel inside (clamp-to-edge). For tests and the
    /// oracle renderer that marches the finest level directly.
    ///
    /// # Panics
    /// If `level ≥ depth`, like an out-of-bounds slice index.
    pub fn voxel(&self, level: u32, p: [u64; 3]) -> f32 {
        assert!(
            level < self.info.tree.depth,
            "level {level} is not in a tree of depth {}",
            self.info.tree.depth
        );
        let dims = self.level_dims(level);
        let p = [0, 1, 2].map(|a| clamp_to_edge(p[a] as i64, dims[a]) as usize);
        self.pyramid.voxel(level as usize, p)
    }

    /// The range of `key`'s own brick (its min and max, border included, packed as
    /// [`crate::node::pack_range`]); `None` for nodes beyond the real volume or outside the tree. The node
    /// range word rays read is the subtree's, which contains it.
    pub fn node_range(&self, key: NodeKey) -> Option<u32> {
        let ranges = self.ranges.get(key.level as usize)?;
        ranges.index(key).map(|i| ranges.own[i])
    }

    /// The largest difference between a stored voxel and the box filter of its children's stored voxels:
    /// one quantum for the two quantizations, plus half a source step for integer types, whose reduction
    /// rounds the mean to an integer. The `mip_tolerance` to run [`conformance::check`] with.
    ///
    /// [`conformance::check`]: crate::producer::conformance::check
    pub fn mip_tolerance(&self) -> f32 {
        let rounding = match self.pyramid.dtype() {
            DType::F32 => 0.0,
            _ => 0.5 / (self.info.value_range[1] - self.info.value_range[0]),
        };
        rounding as f32 + 1.01 * QUANTUM
    }
}

impl Producer for DenseProducer {
    fn info(&self) -> &VolumeInfo {
        &self.info
    }

    fn sample_type(&self) -> Option<DType> {
        Some(self.pyramid.dtype())
    }

    fn classify(&self, key: NodeKey) -> Result<NodeClass, ProduceError> {
        check_request(&self.info, key, None)?;
        let ranges = &self.ranges[key.level as usize];
        let Some(i) = ranges.index(key) else {
            return Ok(NodeClass::EMPTY);
        };
        let (lo, hi) = unpack_range(ranges.subtree[i]);
        if lo == hi {
            return Ok(NodeClass::constant(dequantize(lo)));
        }
        // Data bounds cover the whole subtree: rays skip every level below a transparent range.
        let terminal = key.level == self.info.tree.finest_level();
        Ok(NodeClass::data(dequantize(lo), dequantize(hi), terminal))
    }

    fn produce_brick(&self, key: NodeKey, brick: &mut [Voxel]) -> Result<(), ProduceError> {
        check_request(&self.info, key, Some(brick.len()))?;
        let m = self.info.tree.brick_size;
        let dims = self.level_dims(key.level);
        if beyond_dims(key, m, dims) {
            brick.fill(0);
        } else {
            let axes = BrickAxes::new(key, m, dims);
            self.pyramid.fill(key.level as usize, &axes, brick);
        }
        Ok(())
    }
}

/// The pyramid of one source type, behind a trait object so the producer is not generic.
trait Pyramid: Send + Sync {
    fn dtype(&self) -> DType;
    fn dims(&self, level: usize) -> [usize; 3];
    fn fill(&self, level: usize, axes: &BrickAxes, brick: &mut [Voxel]);
    fn voxel(&self, level: usize, p: [usize; 3]) -> f32;
    /// Own-brick range word of every node overlapping `level`'s dims, in node-grid order (x fastest).
    fn node_ranges(&self, level: usize, brick_size: usize) -> Vec<u32>;
}

/// Levels coarsest first; level `D−1` is the source data itself.
struct Levels<T> {
    levels: Vec<LevelBuf<T>>,
    dims: Vec<[usize; 3]>,
    norm: Normaliser,
}

fn typed<T: Sample>(
    data: LevelBuf<T>,
    dims: [usize; 3],
    tree: TreeShape,
) -> (Box<dyn Pyramid>, [f64; 2]) {
    let value_range = T::DTYPE
        .natural_range()
        .unwrap_or_else(|| T::DTYPE.value_range(data_range(&data)));
    let norm = Normaliser::new(value_range);
    let n = tree.n as usize;
    let mut levels = vec![data];
    let mut all_dims = vec![dims];
    for _ in 1..tree.depth {
        let (finer, finer_dims) = (&levels[levels.len() - 1], all_dims[all_dims.len() - 1]);
        let coarser = reduce_parallel(finer, finer_dims, n);
        all_dims.push(mip::reduced_dims(finer_dims, n));
        levels.push(LevelBuf::Owned(coarser));
    }
    levels.reverse();
    all_dims.reverse();
    let pyramid = Levels {
        levels,
        dims: all_dims,
        norm,
    };
    (Box::new(pyramid), value_range)
}

/// The data's own `[min, max]` (for `f32`, which has no natural range; [`DType::value_range`] widens it
/// when all values are equal).
fn data_range<T: Sample>(data: &[T]) -> [f64; 2] {
    let (lo, hi) = data
        .par_iter()
        .fold(
            || (f64::INFINITY, f64::NEG_INFINITY),
            |(lo, hi), v| (lo.min(v.to_f64()), hi.max(v.to_f64())),
        )
        .reduce(
            || (f64::INFINITY, f64::NEG_INFINITY),
            |a, b| (a.0.min(b.0), a.1.max(b.1)),
        );
    [lo, hi]
}

/// [`mip::reduce`] over z-slabs in parallel; each slab starts at a multiple of `n` planes, so the result
/// is exactly that of reducing the whole level at once.
fn reduce_parallel<T: Sample>(src: &[T], dims: [usize; 3], n: usize) -> Vec<T> {
    let plane = dims[0] * dims[1];
    let out_planes = dims[2].div_ceil(n);
    let slab_out = out_planes.div_ceil(4 * rayon::current_num_threads()).max(1);
    let slab_planes = slab_out * n;
    let slabs: Vec<Vec<T>> = src
        .par_chunks(slab_planes * plane)
        .map(|slab| mip::reduce(slab, [dims[0], dims[1], slab.len() / plane], n))
        .collect();
    slabs.concat()
}

impl<T: Sample> Pyramid for Levels<T> {
    fn dtype(&self) -> DType {
        T::DTYPE
    }

    fn dims(&self, level: usize) -> [usize; 3] {
        self.dims[level]
    }

    fn fill(&self, level: usize, axes: &BrickAxes, brick: &mut [Voxel]) {
        let [dx, dy, _] = self.dims[level];
        let data = &self.levels[level];
        let norm = self.norm;
        let xs: Vec<usize> = axes.axis(0).iter().map(|&x| x as usize).collect();
        let (ys, zs) = (axes.axis(1), axes.axis(2));
        fill_rows(brick, xs.len(), |y, z, row| {
            let base = (zs[z] as usize * dy + ys[y] as usize) * dx;
            let line = &data[base..base + dx];
            for (out, &x) in row.iter_mut().zip(&xs) {
                *out = norm.voxel(line[x].to_f64());
            }
        });
    }

    fn voxel(&self, level: usize, [x, y, z]: [usize; 3]) -> f32 {
        let [dx, dy, _] = self.dims[level];
        self.norm
            .normalise(self.levels[level][(z * dy + y) * dx + x].to_f64())
    }

    fn node_ranges(&self, level: usize, brick_size: usize) -> Vec<u32> {
        let dims = self.dims[level];
        let grid = dims.map(|d| d.div_ceil(brick_size));
        let data = &self.levels[level];
        let norm = self.norm;
        (0..grid.iter().product::<usize>())
            .into_par_iter()
            .map(|i| {
                let node = [
                    i % grid[0],
                    (i / grid[0]) % grid[1],
                    i / (grid[0] * grid[1]),
                ];
                // The clamped brick region reads exactly the level voxels in [first−1, first+M] ∩ dims.
                let span = |a: usize| {
                    let first = node[a] * brick_size;
                    first.saturating_sub(1)..=(first + brick_size).min(dims[a] - 1)
                };
                let (xs, ys, zs) = (span(0), span(1), span(2));
                let start = (zs.start() * dims[1] + ys.start()) * dims[0] + xs.start();
                let (mut lo, mut hi) = (data[start], data[start]);
                for z in zs {
                    for y in ys.clone() {
                        let row = (z * dims[1] + y) * dims[0];
                        for &v in &data[row + xs.start()..=row + xs.end()] {
                            if v < lo {
                                lo = v;
                            }
                            if v > hi {
                                hi = v;
                            }
                        }
                    }
                }
                let q = |v: T| norm.voxel(v.to_f64());
                pack_range(q(lo), q(hi))
            })
            .collect()
    }
}

/// Range words of the nodes of one level that overlap its real dims.
struct LevelRanges {
    dims: [usize; 3],
    /// Nodes per axis overlapping `dims`: `ceil(dims / M)`.
    grid: [usize; 3],
    /// Range of each node's own brick, border included.
    own: Vec<u32>,
    /// Range over the node's brick and every descendant's.
    subtree: Vec<u32>,
}

impl LevelRanges {
    /// Index of `key` in the node grid; `None` beyond the real dims.
    fn index(&self, key: NodeKey) -> Option<usize> {
        let [x, y, z] = key.coords().map(|c| c as usize);
        let [gx, gy, gz] = self.grid;
        (x < gx && y < gy && z < gz).then(|| x + gx * (y + gy * z))
    }
}

/// Per-level node ranges, finest first, each subtree range the union of the node's own range and its
/// children's subtree ranges.
fn build_ranges(pyramid: &dyn Pyramid, tree: &TreeShape) -> Vec<LevelRanges> {
    let m = tree.brick_size as usize;
    let n = tree.n;
    let mut ranges: Vec<LevelRanges> = Vec::with_capacity(tree.depth as usize);
    for level in (0..tree.depth as usize).rev() {
        let dims = pyramid.dims(level);
        let grid = dims.map(|d| d.div_ceil(m));
        let own = pyramid.node_ranges(level, m);
        let subtree = match ranges.last() {
            None => own.clone(),
            Some(finer) => (0..own.len())
                .into_par_iter()
                .map(|i| {
                    let key = NodeKey::new(
                        level as u32,
                        (i % grid[0]) as u32,
                        ((i / grid[0]) % grid[1]) as u32,
                        (i / (grid[0] * grid[1])) as u32,
                    );
                    (0..tree.tile_nodes())
                        .filter_map(|c| finer.index(key.child(n, c)))
                        .fold(own[i], |acc, j| union(acc, finer.subtree[j]))
                })
                .collect(),
        };
        ranges.push(LevelRanges {
            dims,
            grid,
            own,
            subtree,
        });
    }
    ranges.reverse();
    ranges
}

fn union(a: u32, b: u32) -> u32 {
    let ((alo, ahi), (blo, bhi)) = (unpack_range(a), unpack_range(b));
    pack_range(alo.min(blo), ahi.max(bhi))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::brick::{BrickLayout, quantize};
    use crate::producer::Content;
    use crate::producer::conformance::{self, ConformanceOptions};

    const DIMS: [u64; 3] = [20, 7, 13];
    const SPACING: [f64; 3] = [0.5, 1.0, 2.5];

    #[test]
    fn borrowed_voxels_make_the_same_producer_as_owned_ones() {
        let n = (DIMS[0] * DIMS[1] * DIMS[2]) as usize;
        let values: Vec<u16> = (0..n).map(|i| ((i * 7919) % 65536) as u16).collect();
        let owned = DenseProducer::new(
            DenseVolume::new(DenseData::U16(values.clone()), DIMS, SPACING).unwrap(),
            2,
            4,
        )
        .unwrap();
        let shared: SharedSlice<u16> = Arc::new(values);
        let borrowed =
            DenseProducer::from_shared(SharedData::U16(shared.clone()), DIMS, SPACING, 2, 4)
                .unwrap();
        assert_eq!(owned.info(), borrowed.info());
        let layout = BrickLayout::new(4);
        let tree = owned.info().tree;
        for level in 0..tree.depth {
            let side = tree.n.pow(level);
            for z in 0..side.min(3) {
                for x in 0..side.min(3) {
                    let key = NodeKey::new(level, x, 0, z);
                    assert_eq!(
                        owned.classify(key).unwrap(),
                        borrowed.classify(key).unwrap()
                    );
                    let (mut a, mut b) = (vec![0; layout.voxels()], vec![0; layout.voxels()]);
                    owned.produce_brick(key, &mut a).unwrap();
                    borrowed.produce_brick(key, &mut b).unwrap();
                    assert_eq!(a, b, "{key}");
                }
            }
        }
        // Read in place: the producer holds the caller's buffer, no copy of it.
        assert_eq!(Arc::strong_count(&shared), 2);
        let short: SharedSlice<u16> = Arc::new(vec![0u16; 5]);
        assert!(matches!(
            DenseProducer::from_shared(SharedData::U16(short), DIMS, SPACING, 2, 4),
            Err(DenseError::LengthMismatch { .. })
        ));
    }

    /// A field in `[0,1]` with structure at every scale and a uniform slab (`x < 9`, value ¼), so the
    /// suite meets constant nodes inside the volume as well as data nodes.
    fn field(x: u64, y: u64, z: u64) -> f64 {
        if x < 9 {
            return 0.25;
        }
        let (x, y, z) = (x as f64, y as f64, z as f64);
        (0.5 + 0.3 * (0.7 * x).sin() * (0.45 * y).cos() + 0.2 * (0.9 * z + 0.3 * x).sin())
            .clamp(0.0, 1.0)
    }

    fn raw(dtype: DType) -> (DenseData, Vec<f64>) {
        let mut values = Vec::new();
        for z in 0..DIMS[2] {
            for y in 0..DIMS[1] {
                for x in 0..DIMS[0] {
                    values.push(field(x, y, z));
                }
            }
        }
        let data = match dtype {
            DType::U8 => DenseData::U8(values.iter().map(|&v| u8::from_f64(v * 255.0)).collect()),
            DType::U16 => {
                DenseData::U16(values.iter().map(|&v| u16::from_f64(v * 65535.0)).collect())
            }
            DType::I16 => DenseData::I16(
                values
                    .iter()
                    .map(|&v| i16::from_f64(v * 65535.0 - 32768.0))
                    .collect(),
            ),
            DType::F32 => DenseData::F32(values.iter().map(|&v| (v * 7.0 - 3.0) as f32).collect()),
        };
        let as_f64 = match &data {
            DenseData::U8(v) => v.iter().map(|&x| x as f64).collect(),
            DenseData::U16(v) => v.iter().map(|&x| x as f64).collect(),
            DenseData::I16(v) => v.iter().map(|&x| x as f64).collect(),
            DenseData::F32(v) => v.iter().map(|&x| x as f64).collect(),
        };
        (data, as_f64)
    }

    fn producer(dtype: DType, n: u32, m: u32) -> (DenseProducer, Vec<f64>) {
        let (data, values) = raw(dtype);
        let volume = DenseVolume::new(data, DIMS, SPACING).expect("valid volume");
        let p = DenseProducer::new(volume, n, m).expect("valid tree");
        (p, values)
    }

    const DTYPES: [DType; 4] = [DType::U8, DType::U16, DType::I16, DType::F32];

    #[test]
    fn every_dtype_passes_conformance_for_n2_and_n3() {
        for dtype in DTYPES {
            for (n, m) in [(2, 4), (3, 5), (2, 6)] {
                let (p, _) = producer(dtype, n, m);
                let options = ConformanceOptions {
                    mip_tolerance: Some(p.mip_tolerance()),
                    ..ConformanceOptions::default()
                };
                let report = conformance::check(&p, &options);
                assert!(report.data_nodes > 5 && report.mip_nodes > 2, "{report:?}");
                assert!(report.constant_nodes > 0 && report.faces > 10, "{report:?}");
            }
        }
    }

    #[test]
    fn the_tree_covers_the_volume_and_keeps_its_geometry() {
        let (p, _) = producer(DType::I16, 2, 4);
        let info = p.info();
        assert_eq!(info.tree, TreeShape::new(2, 4, 4).expect("valid")); // 4·2³ = 32 ≥ 20
        assert_eq!((info.dims, info.spacing), (DIMS, SPACING));
        assert_eq!(info.value_range, [-32768.0, 32767.0]);
        assert_eq!(p.level_dims(3), DIMS);
        assert_eq!(p.level_dims(0), [3, 1, 2]);
        let (f, values) = producer(DType::F32, 3, 5);
        let lo = values.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = values.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(f.info().value_range, [lo, hi]);
    }

    /// Box filter of the source written out here, level by level, independently of `mip::reduce`: each
    /// coarser voxel is the mean of the finer voxels inside the finer dims, rounded as the dtype rounds.
    fn reference_pyramid(
        values: &[f64],
        n: usize,
        depth: usize,
        round: impl Fn(f64) -> f64,
    ) -> Vec<(Vec<f64>, [usize; 3])> {
        let mut levels = vec![(values.to_vec(), DIMS.map(|d| d as usize))];
        while levels.len() < depth {
            let (finer, fd) = &levels[0];
            let cd = fd.map(|d| d.div_ceil(n));
            let mut coarser = vec![0.0; cd.iter().product()];
            for (i, out) in coarser.iter_mut().enumerate() {
                let c = [i % cd[0], (i / cd[0]) % cd[1], i / (cd[0] * cd[1])];
                let (mut sum, mut count) = (0.0, 0.0);
                for dz in 0..n {
                    for dy in 0..n {
                        for dx in 0..n {
                            let f = [c[0] * n + dx, c[1] * n + dy, c[2] * n + dz];
                            if f[0] < fd[0] && f[1] < fd[1] && f[2] < fd[2] {
                                sum += finer[f[0] + fd[0] * (f[1] + fd[1] * f[2])];
                                count += 1.0;
                            }
                        }
                    }
                }
                *out = round(sum / count);
            }
            levels.insert(0, (coarser, cd));
        }
        levels
    }

    #[test]
    fn every_brick_border_included_is_the_box_filtered_source() {
        for dtype in DTYPES {
            for (n, m) in [(2, 4), (3, 5)] {
                let (p, values) = producer(dtype, n, m);
                let tree = p.info().tree;
                let round = |v: f64| match dtype {
                    DType::F32 => v as f32 as f64,
                    _ => v.round(),
                };
                let reference = reference_pyramid(&values, n as usize, tree.depth as usize, round);
                let [lo, hi] = p.info().value_range;
                let layout = BrickLayout::new(m);
                let e = layout.edge();
                let mut brick = vec![0; layout.voxels()];
                for (level, (ref_values, rd)) in reference.iter().enumerate() {
                    let grid = rd.map(|d| d.div_ceil(m as usize) as u32);
                    for k in 0..grid[0] * grid[1] * grid[2] {
                        let node = [
                            k % grid[0],
                            (k / grid[0]) % grid[1],
                            k / (grid[0] * grid[1]),
                        ];
                        let key = NodeKey::new(level as u32, node[0], node[1], node[2]);
                        p.produce_brick(key, &mut brick).expect("in tree");
                        for (i, &got) in brick.iter().enumerate() {
                            let b = [i % e, (i / e) % e, i / (e * e)];
                            let g = [0, 1, 2].map(|a| {
                                let v = (node[a] * m) as i64 + b[a] as i64 - 1;
                                v.clamp(0, rd[a] as i64 - 1) as usize
                            });
                            let v = ref_values[g[0] + rd[0] * (g[1] + rd[1] * g[2])];
                            let want = quantize(((v - lo) / (hi - lo)) as f32);
                            assert!(
                                got.abs_diff(want) <= 1,
                                "{dtype} N={n} {key} voxel {b:?} (level voxel {g:?}): {got} vs {want}"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn finest_voxels_round_trip_to_the_normalised_source() {
        for dtype in DTYPES {
            let (p, values) = producer(dtype, 2, 4);
            let [lo, hi] = p.info().value_range;
            let finest = p.info().tree.finest_level();
            for z in 0..DIMS[2] {
                for y in 0..DIMS[1] {
                    for x in 0..DIMS[0] {
                        let i = (x + DIMS[0] * (y + DIMS[1] * z)) as usize;
                        let want = ((values[i] - lo) / (hi - lo)) as f32;
                        assert_eq!(p.voxel(finest, [x, y, z]), want, "{dtype} ({x},{y},{z})");
                    }
                }
            }
            // Beyond the dims, `voxel` reads the nearest voxel inside.
            assert_eq!(
                p.voxel(finest, [100, 3, 0]),
                p.voxel(finest, [DIMS[0] - 1, 3, 0])
            );
        }
    }

    #[test]
    fn nodes_beyond_the_volume_are_empty_with_zero_bricks() {
        let (p, _) = producer(DType::U8, 2, 4);
        let layout = BrickLayout::new(4);
        let mut brick = vec![1; layout.voxels()];
        // Finest level: 5×2×4 nodes overlap the 20×7×13 voxels of an 8×8×8 node grid.
        for key in [
            NodeKey::new(3, 5, 0, 0),
            NodeKey::new(3, 0, 2, 0),
            NodeKey::new(3, 4, 1, 7),
            NodeKey::new(1, 0, 1, 0),
        ] {
            assert_eq!(p.classify(key).expect("in tree"), NodeClass::EMPTY, "{key}");
            assert_eq!(p.node_range(key), None);
            p.produce_brick(key, &mut brick).expect("in tree");
            assert!(brick.iter().all(|&v| v == 0), "{key}");
        }
        let inside = NodeKey::new(3, 4, 1, 3);
        assert!(p.classify(inside).expect("in tree") != NodeClass::EMPTY);
        assert!(p.node_range(inside).is_some());
    }

    #[test]
    fn a_uniform_region_is_constant_even_when_zero() {
        let volume = DenseVolume::new(DenseData::U8(vec![0; 16 * 16 * 16]), [16; 3], [1.0; 3])
            .expect("valid volume");
        let p = DenseProducer::new(volume, 2, 4).expect("valid tree");
        assert_eq!(
            p.classify(NodeKey::ROOT).expect("in tree"),
            NodeClass::constant(0.0)
        );
        let flat = DenseVolume::from_fn([5, 5, 5], [1.0; 3], |_, _, _| 3.5).expect("valid");
        let p = DenseProducer::new(flat, 3, 4).expect("valid tree");
        assert_eq!(p.info().value_range, [3.5, 4.5]);
        assert_eq!(
            p.classify(NodeKey::new(1, 1, 1, 1)).expect("in tree"),
            NodeClass::constant(0.0)
        );
        // A uniform non-zero volume smaller than its tree: the root is constant although some of its
        // children lie beyond the dims (Empty, never seen by rays).
        let grey = DenseVolume::new(
            DenseData::U8(vec![77; 9 * 3 * 3]),
            [9, 3, 3],
            [1.0, 2.0, 0.5],
        )
        .expect("valid volume");
        let p = DenseProducer::new(grey, 2, 4).expect("valid tree");
        let grey = dequantize(quantize(77.0 / 255.0));
        assert_eq!(
            p.classify(NodeKey::ROOT).expect("root"),
            NodeClass::constant(grey)
        );
        assert_eq!(
            p.classify(NodeKey::new(1, 0, 1, 0)).expect("in tree"),
            NodeClass::EMPTY
        );
        conformance::check(&p, &ConformanceOptions::default());
    }

    #[test]
    fn a_brick_that_averages_to_one_value_is_still_refined() {
        // A voxel checkerboard of 0 and 255: every level above the finest is uniformly 128.
        let dims = [16u64; 3];
        let data = (0..16 * 16 * 16u64)
            .map(|i| {
                if (i % 16 + i / 16 % 16 + i / 256) % 2 == 0 {
                    0
                } else {
                    255
                }
            })
            .collect();
        let volume = DenseVolume::new(DenseData::U8(data), dims, [1.0; 3]).expect("valid");
        let p = DenseProducer::new(volume, 2, 4).expect("valid tree");
        let coarse = NodeKey::new(1, 1, 0, 1);
        let Content::Data { min, max } = p.classify(coarse).expect("in tree").content else {
            panic!("{coarse} must be Data: its children vary");
        };
        // The bounds cover the subtree: the finest level's 0 and 255, though this node's own brick is 128.
        assert_eq!((min, max), (0.0, 1.0));
        assert!(!p.classify(coarse).expect("in tree").terminal);
        let report = conformance::check(
            &p,
            &ConformanceOptions {
                mip_tolerance: Some(p.mip_tolerance()),
                ..ConformanceOptions::default()
            },
        );
        assert!(report.mip_nodes > 0);
    }

    #[test]
    fn invalid_volumes_are_typed_errors_naming_the_values() {
        let short = DenseVolume::new(DenseData::U16(vec![0; 10]), [2, 3, 2], [1.0; 3]);
        let err = short.expect_err("length mismatch");
        assert_eq!(
            err,
            DenseError::LengthMismatch {
                dims: [2, 3, 2],
                dtype: DType::U16,
                expected: 12,
                got: 10
            }
        );
        assert!(err.to_string().contains("12") && err.to_string().contains("10"));
        assert!(matches!(
            DenseVolume::new(DenseData::U8(vec![]), [0, 4, 4], [1.0; 3]),
            Err(DenseError::EmptyDims { dims: [0, 4, 4] })
        ));
        assert!(matches!(
            DenseVolume::new(DenseData::U8(vec![0; 8]), [2; 3], [1.0, -1.0, 1.0]),
            Err(DenseError::BadSpacing { .. })
        ));
        assert!(matches!(
            DenseVolume::from_fn([2; 3], [1.0; 3], |x, _, _| if x == 1 {
                f32::NAN
            } else {
                0.0
            }),
            Err(DenseError::NonFinite { index: 1, .. })
        ));
        assert!(matches!(
            DenseVolume::new(DenseData::U8(vec![]), [u64::MAX, 2, 2], [1.0; 3]),
            Err(DenseError::TooLarge { .. })
        ));
        let v = DenseVolume::new(DenseData::U8(vec![0; 8]), [2; 3], [1.0; 3]).expect("valid");
        assert!(matches!(
            DenseProducer::new(v.clone(), 1, 8),
            Err(DenseError::Tree { .. })
        ));
        assert!(matches!(
            DenseProducer::new(v, 2, 3),
            Err(DenseError::Tree { .. })
        ));
    }
}
