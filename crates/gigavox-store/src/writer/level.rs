//! One level of the pyramid being written: a sliding buffer of z planes that feeds two consumers, the
//! shard writer (whole shard-thick slabs plus a one-plane halo above and below for the brick statistics'
//! border) and the reduction into the next level (groups of N planes starting at multiples of N). Planes
//! both consumers are done with are dropped, so a level holds at most `M·S + 2 + N` planes.

use std::sync::Arc;

use gigavox::mip::{self};
use rayon::prelude::*;
use zarrs::array::{Array, ArrayBuilder, CodecOptions, codec};
use zarrs::filesystem::FilesystemStore;

use crate::error::{Error, Result};
use crate::layout;
use crate::samples::StoreSample;

/// The chunking and compression every level shares.
#[derive(Debug, Clone, Copy)]
pub struct Chunking {
    /// Brick (chunk) edge M.
    pub brick: usize,
    /// Chunks per shard edge S.
    pub shard: usize,
    pub zstd_level: i32,
}

impl Chunking {
    fn shard_edge(&self) -> usize {
        self.brick * self.shard
    }
}

pub struct LevelWriter<T> {
    level: usize,
    /// (x, y, z) voxels of this level.
    dims: [usize; 3],
    n: usize,
    chunking: Chunking,
    feeds_next: bool,
    array: Array<FilesystemStore>,
    /// Planes `buf_z0 ..` of this level.
    buf: Vec<T>,
    buf_z0: usize,
    received: usize,
    written: usize,
    reduced: usize,
    /// Brick statistics, `[bz][by][bx][min, max]`.
    stats: Vec<T>,
    options: CodecOptions,
}

impl<T> std::fmt::Debug for LevelWriter<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LevelWriter")
            .field("level", &self.level)
            .field("dims", &self.dims)
            .field("received", &self.received)
            .finish_non_exhaustive()
    }
}

fn bricks(dims: [usize; 3], m: usize) -> [usize; 3] {
    dims.map(|d| d.div_ceil(m))
}

impl<T: StoreSample> LevelWriter<T> {
    /// Creates level `level`'s array (metadata written) in `store`.
    pub fn create(
        store: &Arc<FilesystemStore>,
        level: usize,
        dims: [usize; 3],
        n: usize,
        chunking: Chunking,
        feeds_next: bool,
    ) -> Result<Self> {
        let path = layout::level_path(level);
        let shape = vec![dims[2] as u64, dims[1] as u64, dims[0] as u64];
        let edge = chunking.shard_edge() as u64;
        let m = chunking.brick as u64;
        let zstd = codec::ZstdCodec::new(chunking.zstd_level, false);
        let array = ArrayBuilder::new(shape, vec![edge; 3], T::zarr_type(), T::zarr_fill())
            .subchunk_shape(vec![m; 3])
            .bytes_to_bytes_codecs(vec![Arc::new(zstd)])
            .dimension_names(["z", "y", "x"].into())
            .build(store.clone(), &path)
            .map_err(|e| Error::write(&path, e))?;
        array.store_metadata().map_err(|e| Error::write(&path, e))?;
        let [bx, by, bz] = bricks(dims, chunking.brick);
        Ok(Self {
            level,
            dims,
            n,
            chunking,
            feeds_next,
            array,
            buf: Vec::new(),
            buf_z0: 0,
            received: 0,
            written: 0,
            reduced: 0,
            stats: vec![T::from_f64(0.0); bx * by * bz * 2],
            options: CodecOptions::default().with_store_empty_chunks(true),
        })
    }

    fn plane_len(&self) -> usize {
        self.dims[0] * self.dims[1]
    }

    fn planes(&self, z0: usize, z1: usize) -> &[T] {
        let p = self.plane_len();
        &self.buf[(z0 - self.buf_z0) * p..(z1 - self.buf_z0) * p]
    }

    /// Takes the next planes of this level (whole planes, in z order) and returns the planes of the next
    /// level that became complete.
    pub fn push(&mut self, planes: Vec<T>) -> Result<Vec<T>> {
        let p = self.plane_len();
        debug_assert_eq!(planes.len() % p, 0);
        self.received += planes.len() / p;
        debug_assert!(self.received <= self.dims[2]);
        if self.buf.is_empty() {
            self.buf = planes;
        } else {
            self.buf.extend_from_slice(&planes);
        }
        let mut out = Vec::new();
        while self.feeds_next && self.reduced + self.n <= self.received {
            out.extend(self.reduce(self.reduced, self.reduced + self.n));
            self.reduced += self.n;
        }
        let dz = self.dims[2];
        while self.written < dz {
            let end = (self.written + self.chunking.shard_edge()).min(dz);
            if self.received < (end + 1).min(dz) {
                break;
            }
            self.write_slab(self.written, end)?;
            self.written = end;
        }
        let mut keep = self.written.saturating_sub(1).min(self.received);
        if self.feeds_next {
            keep = keep.min(self.reduced);
        }
        if keep > self.buf_z0 {
            self.buf.drain(..(keep - self.buf_z0) * p);
            self.buf_z0 = keep;
        }
        Ok(out)
    }

    /// Pushes the last planes, reduces the remainder (fewer than N planes) and stores the statistics.
    /// Returns the last planes of the next level.
    pub fn finish(&mut self, planes: Vec<T>) -> Result<Vec<T>> {
        let mut out = self.push(planes)?;
        let dz = self.dims[2];
        if self.received != dz || self.written != dz {
            return Err(Error::write(
                layout::level_path(self.level),
                format!(
                    "level received {} of {dz} planes and wrote {}",
                    self.received, self.written
                ),
            ));
        }
        if self.feeds_next && self.reduced < dz {
            out.extend(self.reduce(self.reduced, dz));
            self.reduced = dz;
        }
        Ok(out)
    }

    /// Brick statistics, `[bz][by][bx][min, max]`; complete after [`Self::finish`].
    pub fn stats(&self) -> &[T] {
        &self.stats
    }

    fn reduce(&self, z0: usize, z1: usize) -> Vec<T> {
        let [dx, dy, _] = self.dims;
        mip::reduce(self.planes(z0, z1), [dx, dy, z1 - z0], self.n)
    }

    /// Writes the shards of z slab `[z0, z1)` (shard-aligned) in parallel and computes the statistics of
    /// its bricks; planes `z0−1` and `z1` (where they exist) are in the buffer for the border.
    fn write_slab(&mut self, z0: usize, z1: usize) -> Result<()> {
        let [dx, dy, dz] = self.dims;
        let edge = self.chunking.shard_edge();
        let shard_z = (z0 / edge) as u64;
        let shards: Vec<(usize, usize)> = (0..dy.div_ceil(edge))
            .flat_map(|sy| (0..dx.div_ceil(edge)).map(move |sx| (sy, sx)))
            .collect();
        let this = &*self;
        shards.par_iter().try_for_each(|&(sy, sx)| {
            let mut shard = vec![T::from_f64(0.0); edge * edge * edge];
            let (y0, x0) = (sy * edge, sx * edge);
            let (ny, nx) = ((dy - y0).min(edge), (dx - x0).min(edge));
            for z in z0..z1 {
                let plane = this.planes(z, z + 1);
                for y in 0..ny {
                    let src = &plane[(y0 + y) * dx + x0..][..nx];
                    let dst = ((z - z0) * edge + y) * edge;
                    shard[dst..dst + nx].copy_from_slice(src);
                }
            }
            let indices = [shard_z, sy as u64, sx as u64];
            this.array
                .store_chunk_opt(&indices, &shard[..], &this.options)
                .map_err(|e| {
                    Error::write(
                        format!(
                            "{}/{}",
                            layout::level_path(this.level),
                            this.array.chunk_key(&indices)
                        ),
                        e,
                    )
                })
        })?;

        let m = self.chunking.brick;
        let [bx, by, _] = bricks(self.dims, m);
        let (bz0, bz1) = (z0 / m, z1.div_ceil(m));
        let ranges: Vec<(T, T)> = (bz0 * by * bx..bz1 * by * bx)
            .into_par_iter()
            .map(|i| {
                let b = [i % bx, (i / bx) % by, i / (bx * by)];
                let lo = b.map(|c| (c * m).saturating_sub(1));
                let hi = [
                    ((b[0] + 1) * m + 1).min(dx),
                    ((b[1] + 1) * m + 1).min(dy),
                    ((b[2] + 1) * m + 1).min(dz),
                ];
                let mut range = None;
                for z in lo[2]..hi[2] {
                    let plane = this.planes(z, z + 1);
                    for y in lo[1]..hi[1] {
                        for &v in &plane[y * dx + lo[0]..y * dx + hi[0]] {
                            range = Some(match range {
                                None => (v, v),
                                Some((a, b)) => {
                                    (if v < a { v } else { a }, if v > b { v } else { b })
                                }
                            });
                        }
                    }
                }
                range.unwrap_or((T::from_f64(0.0), T::from_f64(0.0)))
            })
            .collect();
        let base = bz0 * by * bx;
        for (i, (lo, hi)) in ranges.into_iter().enumerate() {
            self.stats[2 * (base + i)] = lo;
            self.stats[2 * (base + i) + 1] = hi;
        }
        Ok(())
    }

    /// Writes the statistics array of this level into `store`.
    pub fn store_stats(&self, store: &Arc<FilesystemStore>) -> Result<()> {
        let path = layout::stats_path(self.level);
        let [bx, by, bz] = bricks(self.dims, self.chunking.brick);
        let shape = vec![bz as u64, by as u64, bx as u64, 2];
        let chunk = vec![bz.min(64) as u64, by.min(64) as u64, bx.min(64) as u64, 2];
        let zstd = codec::ZstdCodec::new(self.chunking.zstd_level, false);
        let array = ArrayBuilder::new(shape, chunk, T::zarr_type(), T::zarr_fill())
            .bytes_to_bytes_codecs(vec![Arc::new(zstd)])
            .dimension_names(["bz", "by", "bx", "minmax"].into())
            .build(store.clone(), &path)
            .map_err(|e| Error::write(&path, e))?;
        array.store_metadata().map_err(|e| Error::write(&path, e))?;
        array
            .store_array_subset_opt(&array.subset_all(), &self.stats[..], &self.options)
            .map_err(|e| Error::write(&path, e))
    }
}
