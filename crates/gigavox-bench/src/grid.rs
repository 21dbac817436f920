//! The dense baseline's input: a producer's finest level assembled into one full-resolution grid.
//!
//! Values are kept as the producer's own unorm16 voxels (2 bytes each, the precision the pools hold), so
//! the dense marcher sees exactly the numbers gigavox's bricks hold and a 729³ grid fits in 0.8 GB. The
//! same bytes are what the peers render (written once as a raw file).

use std::io::Write;
use std::path::Path;

use anyhow::Context;
use gigavox::brick::{BrickLayout, Voxel, dequantize, quantize};
use gigavox::producer::Producer;
use gigavox::render::dense::VoxelGrid;
use gigavox::tree::NodeKey;
use rayon::prelude::*;

#[derive(Debug)]
pub struct DenseGrid {
    pub dims: [u64; 3],
    pub spacing: [f64; 3],
    /// x fastest.
    pub voxels: Vec<Voxel>,
}

impl DenseGrid {
    /// Reads every finest-level brick of `producer` (constant nodes filled with their value), in parallel
    /// over rows of bricks.
    pub fn of(producer: &dyn Producer) -> anyhow::Result<Self> {
        let info = producer.info();
        let tree = info.tree;
        let m = tree.brick_size as usize;
        let layout = BrickLayout::new(tree.brick_size);
        let dims = info.dims;
        let [dx, dy, dz] = dims.map(|d| d as usize);
        let level = tree.finest_level();
        let nodes = [dx.div_ceil(m), dy.div_ceil(m), dz.div_ceil(m)];
        let voxel_count = dx
            .checked_mul(dy)
            .and_then(|v| v.checked_mul(dz))
            .context("grid too large")?;
        let mut voxels = vec![0 as Voxel; voxel_count];
        // One z-row of bricks per work item: each writes a disjoint slab of `m` planes.
        let slab = dx * dy * m;
        voxels.par_chunks_mut(slab).enumerate().try_for_each(
            |(nz, out)| -> anyhow::Result<()> {
                let mut brick = vec![0 as Voxel; layout.voxels()];
                for ny in 0..nodes[1] {
                    for nx in 0..nodes[0] {
                        let key = NodeKey::new(level, nx as u32, ny as u32, nz as u32);
                        let class = producer
                            .classify(key)
                            .with_context(|| format!("classify {key:?}"))?;
                        match class.constant_value() {
                            Some(v) => brick.fill(quantize(v)),
                            None => producer
                                .produce_brick(key, &mut brick)
                                .with_context(|| format!("brick {key:?}"))?,
                        }
                        for z in 0..m.min(dz.saturating_sub(nz * m)) {
                            for y in 0..m.min(dy - ny * m) {
                                let gy = ny * m + y;
                                let row = (z * dy + gy) * dx + nx * m;
                                let n = m.min(dx - nx * m);
                                let src = layout.index(1, y + 1, z + 1);
                                out[row..row + n].copy_from_slice(&brick[src..src + n]);
                            }
                        }
                    }
                }
                Ok(())
            },
        )?;
        Ok(Self {
            dims,
            spacing: info.spacing,
            voxels,
        })
    }

    /// Writes the voxels as little-endian u16, x fastest (the peers' input).
    pub fn write_raw(&self, path: &Path) -> anyhow::Result<()> {
        let mut f = std::io::BufWriter::new(
            std::fs::File::create(path)
                .with_context(|| format!("cannot write {}", path.display()))?,
        );
        for chunk in self.voxels.chunks(1 << 16) {
            let bytes: Vec<u8> = chunk.iter().flat_map(|v| v.to_le_bytes()).collect();
            f.write_all(&bytes)
                .with_context(|| format!("cannot write {}", path.display()))?;
        }
        f.flush()
            .with_context(|| format!("cannot write {}", path.display()))
    }
}

impl VoxelGrid for DenseGrid {
    fn dims(&self) -> [u64; 3] {
        self.dims
    }
    fn spacing(&self) -> [f64; 3] {
        self.spacing
    }
    #[inline]
    fn voxel(&self, x: u64, y: u64, z: u64) -> f32 {
        dequantize(self.voxels[(x + self.dims[0] * (y + self.dims[1] * z)) as usize])
    }
}
