//! [`ArrayProducer`]: a producer over Python array-likes (zarr-python arrays, dask arrays, h5py
//! datasets, numpy memmaps), read brick by brick through their slicing interface as the rays ask.
//!
//! The caller gives one or more pyramid levels, finest first, each reduced by N per axis from the one
//! before (an OME-Zarr multiscale's arrays, napari's multiscale list), through one Python callable
//! `read(level, z0, z1, y0, y1, x0, x1)` that slices the level and returns a C-contiguous numpy array.
//! Tree level `l` is pyramid level `D−1−l`. A brick of a given level reads exactly its box (the brick's
//! voxels with their 1-voxel border, clamped to the level: the clamp-to-edge mapping of
//! `gigavox::producer::grid`). A brick of a level coarser than the coarsest given one reads its box's
//! footprint in the coarsest given level, z-slab by z-slab, and box-filters it with
//! `gigavox::mip::reduce` — the dense producer's filter on aligned regions, so a single array gives the
//! same voxels as `Volume.from_numpy` of its contents (but the root brick then reads the whole array,
//! one slab at a time: give coarser levels to avoid that).
//!
//! Classification reads nothing: a node whose footprint's blocks are all cached gets their range
//! (constant nodes and empty-space skipping, as with statistics); any other node inside the volume is
//! `Data` over the whole range, and nodes beyond the real dims are `Empty`.
//!
//! Reads run on the cache manager's threads, which take the GIL for the call; the renderer releases it
//! while rendering. The first Python exception a read raises is kept and re-raised by `render`.

use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use gigavox::brick::{Voxel, dequantize};
use gigavox::mip::{self, DType, Normaliser, Sample};
use gigavox::producer::block_cache::BlockCache;
use gigavox::producer::grid::{BrickAxes, beyond_dims, fill_rows, level_dims};
use gigavox::producer::{NodeClass, ProduceError, Producer, check_request};
use gigavox::tree::{NodeKey, TreeShape};
use gigavox::volume::VolumeInfo;
use numpy::{PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::errors::{Failure, argument};

/// One given pyramid level: its dims (x, y, z) and the edge (x, y, z) of the aligned blocks it is read
/// in (its chunks, grown to hold a few bricks: [`BlockCache`]).
#[derive(Debug, Clone, Copy)]
pub struct LevelSpec {
    pub dims: [u64; 3],
    pub block: [u64; 3],
}

#[derive(Debug)]
pub struct ArrayProducer {
    info: VolumeInfo,
    read: Py<PyAny>,
    /// Given levels, finest first (pyramid level 0 = tree level D−1).
    given: Vec<[u64; 3]>,
    dtype: DType,
    norm: Normaliser,
    /// The given levels' blocks, read whole, once, while they stay cached.
    blocks: BlockCache,
    /// The first exception a read raised.
    error: Mutex<Option<PyErr>>,
    calls: AtomicU64,
}

impl ArrayProducer {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        read: Py<PyAny>,
        levels: Vec<LevelSpec>,
        dtype: DType,
        spacing: [f64; 3],
        n: u32,
        brick: u32,
        value_range: Option<[f64; 2]>,
        name: String,
        cache_bytes: u64,
    ) -> PyResult<Self> {
        let bad = |m: String| PyErr::from(Failure::argument(m));
        let Some(first) = levels.first() else {
            return Err(bad("from_array needs at least one array".into()));
        };
        let dims = first.dims;
        if dims.contains(&0) {
            return Err(bad(format!(
                "array shape (z, y, x) = ({}, {}, {}) has an empty axis",
                dims[2], dims[1], dims[0]
            )));
        }
        if !spacing.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(bad(format!(
                "spacing must be finite and positive on every axis (got {:?})",
                [spacing[2], spacing[1], spacing[0]]
            )));
        }
        TreeShape::new(n, brick, 1).map_err(|e| bad(e.to_string()))?;
        let max_dim = dims.iter().copied().max().unwrap_or(1);
        let tree = TreeShape::covering(n, brick, max_dim).map_err(|e| bad(e.to_string()))?;
        let mut given = Vec::new();
        for (s, level) in levels.iter().enumerate().take(tree.depth as usize) {
            let span = (n as u64).pow(s as u32);
            let expected = dims.map(|d| d.div_ceil(span));
            if level.dims != expected {
                return Err(bad(format!(
                    "level {s} has shape (z, y, x) = ({}, {}, {}) but level 0 reduced by N={n} {s} times is ({}, {}, {})",
                    level.dims[2],
                    level.dims[1],
                    level.dims[0],
                    expected[2],
                    expected[1],
                    expected[0]
                )));
            }
            given.push(level.dims);
        }
        let value_range = match (dtype.natural_range(), value_range) {
            (_, Some([lo, hi])) if !(lo.is_finite() && hi.is_finite() && hi > lo) => {
                return Err(bad(format!(
                    "value_range must be two finite numbers lo < hi (got ({lo}, {hi}))"
                )));
            }
            (_, Some(r)) => dtype.value_range(r),
            (Some(r), None) => r,
            (None, None) => {
                return Err(bad(format!(
                    "a {dtype} array needs value_range=(lo, hi) (the data's min and max)"
                )));
            }
        };
        let info = VolumeInfo {
            name,
            tree,
            dims,
            spacing,
            value_range,
        };
        let blocks = BlockCache::new(
            levels.iter().take(given.len()).map(|l| l.block).collect(),
            given.clone(),
            cache_bytes,
        );
        Ok(Self {
            info,
            read,
            blocks,
            given,
            dtype,
            norm: Normaliser::new(value_range),
            error: Mutex::new(None),
            calls: AtomicU64::new(0),
        })
    }

    /// The first exception a read raised since the last call, if any.
    pub fn take_error(&self) -> Option<PyErr> {
        self.error.lock().ok().and_then(|mut e| e.take())
    }

    /// Calls of the Python `read` so far.
    pub fn calls(&self) -> u64 {
        self.calls.load(Ordering::Relaxed)
    }

    /// A range holding every voxel of `key`'s subtree (its brick with border, and every finer level
    /// under it), from the cached blocks' ranges alone, or `None` when a block it needs is not cached
    /// (nothing is read to classify: a node is then `Data` over the whole range, as without statistics).
    ///
    /// The subtree's voxels come from the given levels at or finer than the node's (read as they are),
    /// and levels coarser than the coarsest given one are box filters of it, whose values lie within the
    /// range of what they filter: so the union of the node's footprints in given levels `0..=min(s, k)`
    /// covers them all. Once a single-level source has been read for the root brick (every block, slab
    /// by slab), every node is classified this way, and empty space is skipped as for a numpy volume.
    fn subtree_range(&self, key: NodeKey) -> Option<[f64; 2]> {
        let tree = self.info.tree;
        let m = tree.brick_size as i64;
        let s_node = (tree.depth - 1 - key.level) as usize;
        let first = key.first_voxel(tree.brick_size);
        let lo_node = first.map(|v| (v - 1).max(0) as u64);
        let hi_node = first.map(|v| (v + m + 1).max(0) as u64);
        let n = tree.n as u64;
        let mut range = [f64::INFINITY, f64::NEG_INFINITY];
        for s in 0..=s_node.min(self.given.len() - 1) {
            let f = n.pow((s_node - s) as u32);
            let r = self.blocks.cached_range(
                s,
                lo_node.map(|v| v * f),
                hi_node.map(|v| v.saturating_mul(f)),
            )?;
            range = [range[0].min(r[0]), range[1].max(r[1])];
        }
        Some(range)
    }

    /// Box `[lo, hi)` (x, y, z) of given pyramid level `s`, x fastest, from its cached blocks.
    fn read_box<T: Sample + numpy::Element + Default>(
        &self,
        key: NodeKey,
        s: usize,
        lo: [u64; 3],
        hi: [u64; 3],
    ) -> Result<Vec<T>, ProduceError> {
        self.blocks
            .read_box(s, lo, hi, |lo, hi| self.slice::<T>(s, lo, hi))
            .map_err(|message| ProduceError::Io {
                key,
                source: std::io::Error::other(message),
            })
    }

    /// One slice `[lo, hi)` (x, y, z) of given pyramid level `s` through the Python `read`, x fastest;
    /// the first exception is kept for `render` to raise.
    fn slice<T: Sample + numpy::Element>(
        &self,
        s: usize,
        lo: [u64; 3],
        hi: [u64; 3],
    ) -> Result<Vec<T>, String> {
        self.calls.fetch_add(1, Ordering::Relaxed);
        Python::attach(|py| {
            let result = self
                .read
                .call1(py, (s, lo[2], hi[2], lo[1], hi[1], lo[0], hi[0]))
                .and_then(|out| {
                    let array = out.extract::<PyReadonlyArray3<'_, T>>(py).map_err(|_| {
                        PyErr::from(Failure::argument(format!(
                            "reading level {s} returned something that is not a 3-D {} array",
                            self.dtype
                        )))
                    })?;
                    let shape = array.shape();
                    let want = [hi[2] - lo[2], hi[1] - lo[1], hi[0] - lo[0]];
                    if shape.iter().zip(want).any(|(&a, b)| a as u64 != b) {
                        return Err(Failure::argument(format!(
                            "slicing level {s} [{}:{}, {}:{}, {}:{}] gave shape {shape:?}, expected {want:?}",
                            lo[2], hi[2], lo[1], hi[1], lo[0], hi[0]
                        ))
                        .into());
                    }
                    let voxels = array
                        .as_slice()
                        .map(<[T]>::to_vec)
                        .map_err(|_| PyErr::from(Failure::argument("read returned a non-contiguous array")))?;
                    check_finite(&voxels, s, lo, hi)?;
                    Ok(voxels)
                });
            result.map_err(|e| {
                let message = e.to_string();
                if let Ok(mut slot) = self.error.lock() {
                    slot.get_or_insert(e);
                }
                message
            })
        })
    }

    /// The box `[lo, hi)` of pyramid level `s ≥ given.len()`, box-filtered from the coarsest given level
    /// one z-slab (of N^j planes, one output plane) at a time.
    fn reduced_box<T: Sample + numpy::Element + Default>(
        &self,
        key: NodeKey,
        s: usize,
        lo: [u64; 3],
        hi: [u64; 3],
    ) -> Result<Vec<T>, ProduceError> {
        let k = self.given.len() - 1;
        let j = (s - k) as u32;
        let n = self.info.tree.n as u64;
        let f = n.pow(j);
        let dims_k = self.given[k];
        let src_lo = lo.map(|v| v * f);
        let src_hi = [0, 1, 2].map(|a| (hi[a] * f).min(dims_k[a]));
        let mut out = Vec::new();
        let mut z = src_lo[2];
        while z < src_hi[2] {
            let z_end = (z + f).min(src_hi[2]);
            let mut slab = self.read_box::<T>(
                key,
                k,
                [src_lo[0], src_lo[1], z],
                [src_hi[0], src_hi[1], z_end],
            )?;
            let mut d = [
                (src_hi[0] - src_lo[0]) as usize,
                (src_hi[1] - src_lo[1]) as usize,
                (z_end - z) as usize,
            ];
            for _ in 0..j {
                slab = mip::reduce(&slab, d, n as usize);
                d = mip::reduced_dims(d, n as usize);
            }
            out.extend_from_slice(&slab);
            z = z_end;
        }
        Ok(out)
    }

    fn fill<T: Sample + numpy::Element + Default>(
        &self,
        key: NodeKey,
        axes: &BrickAxes,
        brick: &mut [Voxel],
    ) -> Result<(), ProduceError> {
        let lo = [0, 1, 2].map(|a| axes.axis(a)[0]);
        let hi = [0, 1, 2].map(|a| axes.axis(a).iter().copied().max().unwrap_or(0) + 1);
        let s = (self.info.tree.depth - 1 - key.level) as usize;
        let data = if s < self.given.len() {
            self.read_box::<T>(key, s, lo, hi)?
        } else {
            self.reduced_box::<T>(key, s, lo, hi)?
        };
        let (bx, by) = ((hi[0] - lo[0]) as usize, (hi[1] - lo[1]) as usize);
        let xs: Vec<usize> = axes.axis(0).iter().map(|&x| (x - lo[0]) as usize).collect();
        let (ys, zs) = (axes.axis(1), axes.axis(2));
        let norm = self.norm;
        fill_rows(brick, xs.len(), |y, z, row| {
            let base = ((zs[z] - lo[2]) as usize * by + (ys[y] - lo[1]) as usize) * bx;
            for (out, &x) in row.iter_mut().zip(&xs) {
                *out = norm.voxel(data[base + x].to_f64());
            }
        });
        Ok(())
    }
}

/// The rule of `Volume.from_numpy` (and of dense volumes): voxels are finite. A lazy source is checked as
/// it is read, so the render that reads a NaN raises it, naming the voxel.
fn check_finite<T: Sample>(voxels: &[T], s: usize, lo: [u64; 3], hi: [u64; 3]) -> PyResult<()> {
    if T::DTYPE != DType::F32 {
        return Ok(());
    }
    let Some(i) = voxels.iter().position(|v| !v.to_f64().is_finite()) else {
        return Ok(());
    };
    let (bx, by) = ((hi[0] - lo[0]) as usize, (hi[1] - lo[1]) as usize);
    let (x, y, z) = (i % bx, i / bx % by, i / (bx * by));
    argument(format!(
        "voxel (z, y, x) = ({}, {}, {}) of level {s} is {}: volumes hold finite values only (replace NaN and inf first, e.g. with numpy.nan_to_num)",
        lo[2] + z as u64,
        lo[1] + y as u64,
        lo[0] + x as u64,
        voxels[i].to_f64()
    ))
}

impl Producer for ArrayProducer {
    fn info(&self) -> &VolumeInfo {
        &self.info
    }

    fn sample_type(&self) -> Option<DType> {
        Some(self.dtype)
    }

    fn classify(&self, key: NodeKey) -> Result<NodeClass, ProduceError> {
        check_request(&self.info, key, None)?;
        let m = self.info.tree.brick_size;
        if beyond_dims(key, m, level_dims(&self.info, key.level)) {
            return Ok(NodeClass::EMPTY);
        }
        let terminal = key.level == self.info.tree.finest_level();
        Ok(match self.subtree_range(key) {
            Some([lo, hi]) => {
                let (lo, hi) = (self.norm.voxel(lo), self.norm.voxel(hi));
                if lo == hi {
                    NodeClass::constant(dequantize(lo))
                } else {
                    NodeClass::data(dequantize(lo), dequantize(hi), terminal)
                }
            }
            None => NodeClass::data(0.0, 1.0, terminal),
        })
    }

    fn produce_brick(&self, key: NodeKey, brick: &mut [Voxel]) -> Result<(), ProduceError> {
        check_request(&self.info, key, Some(brick.len()))?;
        let m = self.info.tree.brick_size;
        let dims = level_dims(&self.info, key.level);
        if beyond_dims(key, m, dims) {
            brick.fill(0);
            return Ok(());
        }
        let axes = BrickAxes::new(key, m, dims);
        match self.dtype {
            DType::U8 => self.fill::<u8>(key, &axes, brick),
            DType::U16 => self.fill::<u16>(key, &axes, brick),
            DType::I16 => self.fill::<i16>(key, &axes, brick),
            DType::F32 => self.fill::<f32>(key, &axes, brick),
        }
    }
}
