//! [`StoreProducer`]: a `gigavox::producer::Producer` that streams bricks out of an OME-Zarr store, local
//! or over HTTP.
//!
//! Levels: the tree covering the volume has D levels; tree level `l` is store level `D−1−l` (store level
//! 0 is the finest). A store with fewer levels than the tree (written by other tools) gets the missing
//! coarse levels by box-filtering its coarsest level in memory at open time, when that level is small
//! enough ([`StoreOptions::max_in_memory_voxels`]); otherwise opening fails and says why.
//!
//! Normalisation is the dense producer's, [`gigavox::mip::Normaliser`]: `quantize((v − lo)/(hi − lo))`
//! with `[lo, hi]` from [`gigavox::mip::DType::value_range`] (the dtype's natural range for integers, the
//! data's min/max for f32), so a volume gives bit-identical bricks from memory and from its store.
//!
//! Classification reads only the statistics `convert` stored beside the levels (see [`crate::layout`]),
//! never brick data. Since rays skip a node — or take it as constant — together with everything below
//! it, a node's class comes from its *subtree* range, the union of its own border-inclusive range and
//! those of every finer brick it covers (computed from the statistics at open time): a node outside the
//! volume is `Empty`; a subtree range that quantizes to one value is `Constant` (`Empty` for 0); any other
//! node is `Data` with that range. A store without gigavox statistics (written by other tools) has every
//! node classified as `Data` over the whole range: it renders correctly, without empty-space skipping;
//! `gigavox convert` of it adds the statistics.

pub mod location;

use std::collections::HashSet;
use std::sync::{Arc, Mutex};

use gigavox::brick::Voxel;
use gigavox::mip::{self, DType};
use gigavox::producer::{self as gp, NodeClass, ProduceError, Producer};
use gigavox::tree::NodeKey;
use gigavox::volume::VolumeInfo;
use zarrs::array::{
    Array, ArrayShardedExt, ArrayShardedReadableExt, ArrayShardedReadableExtCache, CodecOptions,
};
use zarrs::storage::{ReadableStorage, ReadableStorageTraits};

use crate::chunk_cache::ChunkCache;
use crate::error::{Error, Result};
use crate::geometry::{self, LevelGeometry, Range16, StoreGeometry, level_dims, normaliser};
use crate::layout;
use crate::metadata;
use crate::samples::{self, StoreSample};

/// How to open a store.
#[derive(Debug, Clone, PartialEq)]
pub struct StoreOptions {
    /// Decoded chunks kept in memory (each M³ unorm16 voxels, 64 KiB for M=32).
    pub cache_chunks: usize,
    /// Brick size for stores without gigavox attributes; by default their chunk edge (if cubic and within
    /// 4..=128) or 32.
    pub brick_size: Option<u32>,
    /// Largest coarsest level that may be loaded to synthesise missing coarser levels.
    pub max_in_memory_voxels: usize,
}

impl Default for StoreOptions {
    fn default() -> Self {
        Self {
            cache_chunks: 2048,
            brick_size: None,
            max_in_memory_voxels: 64 << 20,
        }
    }
}

/// Brick-granular facts about one store level, from its statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct LevelSummary {
    pub store_level: usize,
    /// (x, y, z) voxels.
    pub dims: [usize; 3],
    pub bricks: usize,
    /// Bricks whose range (border included) is the single value 0; `None` without statistics.
    pub empty: Option<usize>,
    /// Bricks holding one non-zero value.
    pub constant: Option<usize>,
    /// `true` when the level is read from the store, `false` when synthesised in memory.
    pub stored: bool,
}

enum LevelData {
    Zarr {
        array: Box<Array<dyn ReadableStorageTraits>>,
        shards: ArrayShardedReadableExtCache,
        /// Inner chunks per shard `[z, y, x]`, for sharded arrays.
        shard_chunks: Option<[u64; 3]>,
        /// Shards already seen to exist (only tracked when missing shards mean damage).
        present: Mutex<HashSet<[u64; 3]>>,
    },
    Memory(Arc<Vec<Voxel>>),
}

/// A level while the store opens: its geometry and where its voxels are.
struct Level {
    geometry: LevelGeometry,
    data: LevelData,
}

/// See the module documentation.
pub struct StoreProducer {
    location: String,
    dtype: DType,
    /// The levels' shapes and statistics, indexed by tree level.
    geometry: StoreGeometry,
    /// Where each level's voxels are, same order.
    data: Vec<LevelData>,
    cache: ChunkCache,
    /// A missing shard is damage (gigavox stores write every shard), not fill.
    missing_is_damage: bool,
    /// The data's own min and max, when the store records them.
    data_range: Option<[f64; 2]>,
    /// What the store's metadata says about showing it: its axes' unit and `omero` window.
    unit: Option<String>,
    window: Option<[f64; 2]>,
    storage: ReadableStorage,
    /// [`voxel_table`] of the store's sample type (`None` for `float32`).
    voxel_table: Option<Vec<Voxel>>,
}

impl std::fmt::Debug for StoreProducer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StoreProducer")
            .field("location", &self.location)
            .field("info", &self.geometry.info)
            .field("dtype", &self.dtype)
            .field("cached_chunks", &self.cache.len())
            .finish_non_exhaustive()
    }
}

impl StoreProducer {
    /// Opens the store at `location` (a folder or an `http(s)://` URL) with default options.
    pub fn open(location: &str) -> Result<Self> {
        Self::open_with(location, &StoreOptions::default())
    }

    pub fn open_with(location: &str, options: &StoreOptions) -> Result<Self> {
        let location = location.trim_end_matches('/').to_owned();
        let (storage, root) = location::open(&location)?;
        let meta = metadata::parse(&location, &root)?;
        let bad = |reason: String| Error::bad_store(location.as_str(), reason);

        let mut arrays = Vec::new();
        for d in &meta.datasets {
            let path = format!("/{}", d.path.trim_matches('/'));
            let array = Array::open(storage.clone(), &path)
                .map_err(|e| bad(format!("level {path}: {e}")))?;
            if array.dimensionality() != 3 {
                return Err(Error::unsupported(
                    location.as_str(),
                    format!(
                        "level {path} has shape {:?}; gigavox reads 3-D arrays",
                        array.shape()
                    ),
                ));
            }
            arrays.push(array);
        }
        let dtype_name = location::read_json(
            &storage,
            &location,
            &format!("{}/zarr.json", meta.datasets[0].path.trim_matches('/')),
        )?
        .and_then(|j| j["data_type"].as_str().map(str::to_owned))
        .unwrap_or_default();
        let dtype = samples::dtype_of_zarr(&dtype_name).ok_or_else(|| {
            Error::unsupported(
                location.as_str(),
                format!("data type {dtype_name:?}; gigavox reads uint8, uint16, int16 and float32"),
            )
        })?;
        let shape0 = arrays[0].shape();
        let dims0 = [shape0[2] as usize, shape0[1] as usize, shape0[0] as usize];

        let (n, m, spacing, value_range) = match &meta.gigavox {
            Some(g) => {
                if g.dims.map(|d| d as usize) != dims0 || g.dtype != dtype {
                    return Err(bad(format!(
                        "gigavox attributes say {:?} {}, level 0 is {dims0:?} {dtype}",
                        g.dims, g.dtype
                    )));
                }
                (g.n, g.brick_size, g.spacing, g.value_range)
            }
            None => {
                let spacing = meta.datasets[0].scale.unwrap_or([1.0; 3]);
                let n = infer_n(&arrays);
                let m = options
                    .brick_size
                    .unwrap_or_else(|| default_brick(&arrays[0]));
                let range = match dtype.natural_range() {
                    Some(r) => r,
                    None => dtype.value_range(scan_range(&arrays[0], &location)?),
                };
                (n, m, spacing, range)
            }
        };
        let info = geometry::volume_info(
            &meta.name,
            &location,
            (n, m),
            dims0.map(|d| d as u64),
            spacing,
            value_range,
        )
        .map_err(bad)?;
        let tree = info.tree;

        let depth = tree.depth as usize;
        let stored = arrays.len().min(depth);
        let mut by_store_level: Vec<Level> = Vec::with_capacity(depth);
        for (s, array) in arrays.into_iter().take(stored).enumerate() {
            let dims = level_dims(dims0, n as usize, s);
            let shape = array.shape();
            if [shape[2] as usize, shape[1] as usize, shape[0] as usize] != dims {
                return Err(bad(format!(
                    "level {s} has shape {shape:?} (z, y, x) but a pyramid reduced by N={n} needs {:?}",
                    [dims[2], dims[1], dims[0]]
                )));
            }
            let chunk_zyx: Vec<u64> = match array.effective_subchunk_shape() {
                Some(c) => c.iter().map(|v| v.get()).collect(),
                None => array
                    .chunk_shape(&[0, 0, 0])
                    .map_err(|e| bad(format!("level {s}: {e}")))?
                    .iter()
                    .map(|v| v.get())
                    .collect(),
            };
            let chunk = [
                chunk_zyx[2] as usize,
                chunk_zyx[1] as usize,
                chunk_zyx[0] as usize,
            ];
            let shard_chunks = match (array.is_sharded(), array.chunk_shape(&[0, 0, 0])) {
                (true, Ok(outer)) => Some([
                    outer[0].get() / chunk_zyx[0],
                    outer[1].get() / chunk_zyx[1],
                    outer[2].get() / chunk_zyx[2],
                ]),
                _ => None,
            };
            let stats = match &meta.gigavox {
                Some(_) => crate::with_dtype!(dtype, T => load_stats::<T>(
                    &storage, &location, s, dims, m as usize, &info
                ))?,
                None => None,
            };
            let shards = ArrayShardedReadableExtCache::new(&array);
            by_store_level.push(Level {
                geometry: LevelGeometry::new(s, dims, chunk, stats),
                data: LevelData::Zarr {
                    array: Box::new(array),
                    shards,
                    shard_chunks,
                    present: Mutex::new(HashSet::new()),
                },
            });
        }
        if stored < depth {
            let coarsest = &by_store_level[stored - 1];
            let voxels: usize = coarsest.geometry.dims.iter().product();
            if voxels > options.max_in_memory_voxels {
                return Err(bad(format!(
                    "has {stored} levels but the tree (N={n}, M={m}) needs {depth}; its coarsest level \
                     ({:?} voxels) is too large to reduce in memory",
                    coarsest.geometry.dims
                )));
            }
            let synthesised = crate::with_dtype!(dtype, T => synthesise::<T>(
                coarsest, n as usize, depth, &info, &location
            ))?;
            by_store_level.extend(synthesised);
        }
        by_store_level.reverse();
        let (levels, data) = by_store_level
            .into_iter()
            .map(|l| (l.geometry, l.data))
            .unzip();
        let voxel_table = crate::with_dtype!(dtype, T => voxel_table::<T>(&info));
        Ok(Self {
            location,
            dtype,
            geometry: StoreGeometry::new(info, levels),
            data,
            cache: ChunkCache::new(options.cache_chunks),
            missing_is_damage: meta.gigavox.as_ref().is_some_and(|g| g.all_chunks_written),
            data_range: meta.gigavox.as_ref().map(|g| g.data_range),
            unit: meta.unit,
            window: meta.window,
            storage,
            voxel_table,
        })
    }

    /// The data's own min and max in its units (gigavox stores record them), for a default window.
    pub fn data_range(&self) -> Option<[f64; 2]> {
        self.data_range
    }

    /// The unit of the store's space axes ("millimeter", …), when its metadata names one.
    pub fn unit(&self) -> Option<&str> {
        self.unit.as_deref()
    }

    /// The display window (start, end) of the store's first `omero` channel, when it has one.
    pub fn window(&self) -> Option<[f64; 2]> {
        self.window
    }

    pub fn location(&self) -> &str {
        &self.location
    }

    pub fn dtype(&self) -> DType {
        self.dtype
    }

    /// Store levels, finest first, with their brick statistics.
    pub fn level_summaries(&self) -> Vec<LevelSummary> {
        let m = self.geometry.info.tree.brick_size as usize;
        self.geometry
            .levels
            .iter()
            .zip(&self.data)
            .rev()
            .map(|(l, data)| {
                let [bx, by, bz] = l.bricks(m);
                let count = |f: &dyn Fn(&Range16) -> bool| {
                    l.stats.as_ref().map(|s| s.iter().filter(|r| f(r)).count())
                };
                LevelSummary {
                    store_level: l.store_level,
                    dims: l.dims,
                    bricks: bx * by * bz,
                    empty: count(&|r| r.0 == r.1 && r.1 == 0),
                    constant: count(&|r| r.0 == r.1 && r.1 != 0),
                    stored: matches!(data, LevelData::Zarr { .. }),
                }
            })
            .collect()
    }

    /// Fills `out` with the node's brick from the chunks it overlaps.
    fn gather(&self, key: NodeKey, out: &mut [Voxel]) -> Result<(), ProduceError> {
        let plan = self.geometry.brick_chunks(key);
        let chunks = plan
            .chunks()
            .map(|idx| self.chunk(key, idx))
            .collect::<Result<Vec<_>, _>>()?;
        self.geometry.gather(key, &plan, &chunks, out);
        Ok(())
    }

    /// Chunk `[z, y, x]` of `level`, normalised, through the cache.
    fn chunk(&self, key: NodeKey, idx: [u64; 3]) -> Result<Arc<Vec<Voxel>>, ProduceError> {
        let level = &self.geometry.levels[key.level as usize];
        match &self.data[key.level as usize] {
            LevelData::Memory(v) => Ok(v.clone()),
            LevelData::Zarr {
                array,
                shards,
                shard_chunks,
                present,
            } => self.cache.get_or_load((key.level, idx), || {
                if self.missing_is_damage
                    && let Some(per) = shard_chunks
                {
                    let shard = [idx[0] / per[0], idx[1] / per[1], idx[2] / per[2]];
                    if !lock(present).contains(&shard) {
                        let store_key = array.chunk_key(&shard);
                        match self.storage.size_key(&store_key) {
                            Ok(Some(_)) => {
                                lock(present).insert(shard);
                            }
                            Ok(None) => {
                                return Err(ProduceError::Corrupt {
                                    key,
                                    reason: format!(
                                        "{}: chunk {store_key} is missing",
                                        self.location
                                    ),
                                });
                            }
                            Err(e) => {
                                return Err(ProduceError::Io {
                                    key,
                                    source: std::io::Error::other(format!("{store_key}: {e}")),
                                });
                            }
                        }
                    }
                }
                let expected: usize = level.chunk.iter().product();
                let voxels = crate::with_dtype!(self.dtype, T => {
                    read_chunk::<T>(
                        array,
                        shards,
                        idx,
                        &self.geometry.info,
                        self.voxel_table.as_deref(),
                    )
                })
                .map_err(|e| match e {
                    zarrs::array::ArrayError::StorageError(s) => ProduceError::Io {
                        key,
                        source: std::io::Error::other(format!(
                            "{}: chunk {:?}: {s}",
                            self.location, idx
                        )),
                    },
                    other => ProduceError::Corrupt {
                        key,
                        reason: format!(
                            "{}: chunk {:?} of level {}: {other}",
                            self.location, idx, level.store_level
                        ),
                    },
                })?;
                if voxels.len() != expected {
                    return Err(ProduceError::Corrupt {
                        key,
                        reason: format!(
                            "chunk {idx:?} decoded to {} voxels, expected {expected}",
                            voxels.len()
                        ),
                    });
                }
                Ok(voxels)
            }),
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// Chunk `idx` of `array` as stored voxels: through `table` ([`voxel_table`]) where the sample type has
/// one, else normalised one by one.
fn read_chunk<T: StoreSample>(
    array: &Array<dyn ReadableStorageTraits>,
    shards: &ArrayShardedReadableExtCache,
    idx: [u64; 3],
    info: &VolumeInfo,
    table: Option<&[Voxel]>,
) -> Result<Vec<Voxel>, zarrs::array::ArrayError> {
    let values: Vec<T> = array.retrieve_subchunk_opt(shards, &idx, &CodecOptions::default())?;
    Ok(match table {
        Some(table) => values.iter().map(|v| table[sample_bits(v)]).collect(),
        None => {
            let norm = normaliser(info);
            values.iter().map(|v| norm.voxel(v.to_f64())).collect()
        }
    })
}

/// The stored voxel of every value of a sample type of at most 16 bits, indexed by the value's bits
/// ([`sample_bits`]); `None` for wider types. Normalising a chunk is then one look-up per voxel instead
/// of an f64 division and a rounding each (a tenth of a cold still's work on a CT): the same voxels,
/// since each entry is [`mip::Normaliser::voxel`] of its value.
fn voxel_table<T: StoreSample>(info: &VolumeInfo) -> Option<Vec<Voxel>> {
    let width = std::mem::size_of::<T>();
    if width > 2 {
        return None;
    }
    let norm = normaliser(info);
    let value = |bits: usize| -> T {
        if width == 1 {
            bytemuck::pod_read_unaligned(&[bits as u8])
        } else {
            bytemuck::pod_read_unaligned(&(bits as u16).to_ne_bytes())
        }
    };
    Some(
        (0..1usize << (8 * width))
            .map(|bits| norm.voxel(value(bits).to_f64()))
            .collect(),
    )
}

/// The bits of a sample of at most 16 bits, as an index into its [`voxel_table`].
#[inline]
fn sample_bits<T: StoreSample>(v: &T) -> usize {
    match bytemuck::bytes_of(v) {
        [b] => *b as usize,
        [lo, hi, ..] => u16::from_ne_bytes([*lo, *hi]) as usize,
        [] => 0,
    }
}

/// Reads level `s`'s statistics (raw `[bz, by, bx, 2]`, at [`layout::stats_paths`]) and normalises
/// them; `None` when the store has none.
fn load_stats<T: StoreSample>(
    storage: &ReadableStorage,
    location: &str,
    s: usize,
    dims: [usize; 3],
    m: usize,
    info: &VolumeInfo,
) -> Result<Option<Vec<Range16>>> {
    let Some((path, array)) = layout::stats_paths(s)
        .into_iter()
        .find_map(|path| Array::open(storage.clone(), &path).ok().map(|a| (path, a)))
    else {
        return Ok(None);
    };
    let [bx, by, bz] = dims.map(|d| d.div_ceil(m));
    if array.shape() != [bz as u64, by as u64, bx as u64, 2] {
        return Err(Error::bad_store(
            location,
            format!(
                "{path} has shape {:?}, expected {:?}",
                array.shape(),
                [bz, by, bx, 2]
            ),
        ));
    }
    let raw: Vec<T> = array
        .retrieve_array_subset(&array.subset_all())
        .map_err(|e| Error::bad_store(location, format!("{path}: {e}")))?;
    Ok(Some(geometry::normalise_stats(&raw, info)))
}

/// Builds store levels `coarsest.store_level + 1 .. depth` in memory by box-filtering the coarsest one.
fn synthesise<T: StoreSample>(
    coarsest: &Level,
    n: usize,
    depth: usize,
    info: &VolumeInfo,
    location: &str,
) -> Result<Vec<Level>> {
    let LevelData::Zarr { array, .. } = &coarsest.data else {
        return Ok(Vec::new());
    };
    let mut values: Vec<T> = array
        .retrieve_array_subset(&array.subset_all())
        .map_err(|e| {
            Error::bad_store(
                location,
                format!("level {}: {e}", coarsest.geometry.store_level),
            )
        })?;
    let mut dims = coarsest.geometry.dims;
    let norm = normaliser(info);
    let mut out = Vec::new();
    for s in coarsest.geometry.store_level + 1..depth {
        values = mip::reduce(&values, dims, n);
        dims = mip::reduced_dims(dims, n);
        out.push(Level {
            geometry: LevelGeometry::new(s, dims, dims, None),
            data: LevelData::Memory(Arc::new(
                values.iter().map(|v| norm.voxel(v.to_f64())).collect(),
            )),
        });
    }
    Ok(out)
}

/// N of a store written by others: the ratio of level 0's extent to level 1's, if 2, 3 or 4; else 2.
fn infer_n(arrays: &[Array<dyn ReadableStorageTraits>]) -> u32 {
    let Some(a1) = arrays.get(1) else { return 2 };
    let s0 = arrays[0].shape();
    let s1 = a1.shape();
    (2..=4u64)
        .find(|&n| (0..3).all(|a| s0[a].div_ceil(n) == s1[a]))
        .map_or(2, |n| n as u32)
}

/// Brick size of a store written by others: its cubic read-chunk edge when valid, else 32.
fn default_brick(array: &Array<dyn ReadableStorageTraits>) -> u32 {
    let chunk: Vec<u64> = match array.effective_subchunk_shape() {
        Some(c) => c.iter().map(|v| v.get()).collect(),
        None => array
            .chunk_shape(&[0, 0, 0])
            .map(|c| c.iter().map(|v| v.get()).collect())
            .unwrap_or_default(),
    };
    match chunk.as_slice() {
        [a, b, c] if a == b && b == c && (4..=128).contains(a) => *a as u32,
        _ => 32,
    }
}

/// Min and max of a float32 level 0 without statistics: a full read, chunk by chunk.
fn scan_range(array: &Array<dyn ReadableStorageTraits>, location: &str) -> Result<[f64; 2]> {
    let grid = array.chunk_grid_shape().to_vec();
    let mut range = [f64::INFINITY, f64::NEG_INFINITY];
    for z in 0..grid[0] {
        for y in 0..grid[1] {
            for x in 0..grid[2] {
                let subset = array
                    .chunk_subset_bounded(&[z, y, x])
                    .map_err(|e| Error::bad_store(location, e))?;
                let v: Vec<f32> = array
                    .retrieve_array_subset(&subset)
                    .map_err(|e| Error::bad_store(location, e))?;
                for &x in &v {
                    range = [range[0].min(x as f64), range[1].max(x as f64)];
                }
            }
        }
    }
    if range[0] > range[1] {
        range = [0.0, 0.0];
    }
    Ok(range)
}

impl Producer for StoreProducer {
    fn info(&self) -> &VolumeInfo {
        &self.geometry.info
    }

    fn sample_type(&self) -> Option<DType> {
        Some(self.dtype)
    }

    fn classify(&self, key: NodeKey) -> Result<NodeClass, ProduceError> {
        self.geometry.classify(key)
    }

    fn produce_brick(&self, key: NodeKey, brick: &mut [Voxel]) -> Result<(), ProduceError> {
        gp::check_request(&self.geometry.info, key, Some(brick.len()))?;
        if self.geometry.outside(key) {
            brick.fill(0);
            return Ok(());
        }
        self.gather(key, brick)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gigavox::tree::TreeShape;

    /// Each value of every sample type with a table finds, through its bits, the voxel the normaliser
    /// gives it: over the type's natural range and over a narrower one (values outside saturate).
    #[test]
    fn the_voxel_table_holds_the_normalised_voxel_of_every_value() {
        fn check<T: StoreSample>(values: impl Iterator<Item = T>, range: [f64; 2]) {
            let mut info = VolumeInfo::unit_cube("table", TreeShape::new(2, 8, 2).unwrap());
            info.value_range = range;
            let table = voxel_table::<T>(&info).expect("a table for a type of at most 16 bits");
            let norm = normaliser(&info);
            for v in values {
                assert_eq!(table[sample_bits(&v)], norm.voxel(v.to_f64()), "{v:?}");
            }
        }
        for range in [[0.0, 255.0], [10.0, 100.0]] {
            check(0..=u8::MAX, range);
        }
        for range in [[0.0, 65535.0], [1000.0, 4095.0]] {
            check(0..=u16::MAX, range);
        }
        for range in [[-32768.0, 32767.0], [-1024.0, 3071.0]] {
            check(i16::MIN..=i16::MAX, range);
        }
        let info = VolumeInfo::unit_cube("table", TreeShape::new(2, 8, 2).unwrap());
        assert!(voxel_table::<f32>(&info).is_none());
    }
}
