//! What [`gigavox::backend::Backend::apply`] writes to the device: node tiles, bricks (their texels in
//! the device's format, normals and macro-cell ranges) and single node words, checked first and counted
//! ([`UploadCounters`]); and the transfer-function tables.

use std::sync::Arc;

use gigavox::pool::PoolUpdates;
use gigavox::render::transfer::{TABLE_SIZE, TfTables};

use super::GpuBackend;
use super::pool_buffers::cell_base;
use crate::device::{BrickFormat, GpuError};

/// What [`Backend::apply`] has written to the device since the backend was created, counted where the
/// queue writes are issued, so a caller can check that only the listed tiles, bricks and patches moved.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct UploadCounters {
    /// Whole node tiles written (node words and range words).
    pub tiles: u64,
    /// Bricks written into their slot of the brick texture.
    pub bricks: u64,
    /// Single node words written.
    pub patches: u64,
    /// Bytes handed to the queue: 12 per tile node (8 node, 4 range), the brick's texels in the texture's
    /// format plus 4 per voxel of normals and 4 per macro cell (its range), 8 per patch.
    pub bytes: u64,
    /// Queue submissions made by `apply` (one per non-empty update).
    pub submissions: u64,
}

impl GpuBackend {
    pub(super) fn upload_tf(&mut self, tf: &Arc<TfTables>) {
        if self
            .tf_uploaded
            .as_ref()
            .is_some_and(|t| Arc::ptr_eq(t, tf))
        {
            return;
        }
        let mut table: Vec<[f32; 4]> = Vec::with_capacity(2 * TABLE_SIZE);
        table.extend(tf.point.iter().map(|v| v.to_array()));
        table.extend(tf.integral.iter().map(|v| v.to_array()));
        self.queue
            .write_buffer(&self.pools.tf, 0, bytemuck::cast_slice(&table));
        self.tf_uploaded = Some(tf.clone());
    }

    pub(super) fn check_updates(&self, updates: &PoolUpdates) -> Result<(), GpuError> {
        let tile_nodes = self.layout.tile_nodes as usize;
        let [gx, gy, gz] = self.layout.slot_grid;
        let voxels = self.layout.brick_voxels();
        for t in &updates.tiles {
            if t.tile >= self.layout.tiles
                || t.nodes.len() != tile_nodes
                || t.ranges.len() != tile_nodes
            {
                return Err(GpuError::BadUpdate(format!(
                    "tile {} with {} nodes and {} ranges (pool: {} tiles of {tile_nodes})",
                    t.tile,
                    t.nodes.len(),
                    t.ranges.len(),
                    self.layout.tiles
                )));
            }
        }
        for b in &updates.bricks {
            if b.slot.x >= gx || b.slot.y >= gy || b.slot.z >= gz || b.voxels.len() != voxels {
                return Err(GpuError::BadUpdate(format!(
                    "brick of {} voxels at slot {:?} (pool: {:?} slots of {voxels})",
                    b.voxels.len(),
                    b.slot,
                    self.layout.slot_grid
                )));
            }
        }
        for p in &updates.patches {
            if p.node as usize >= self.layout.nodes() {
                return Err(GpuError::BadUpdate(format!(
                    "patch of node {} (pool: {} nodes)",
                    p.node,
                    self.layout.nodes()
                )));
            }
        }
        Ok(())
    }

    /// The queue writes of checked updates, counted in [`UploadCounters`], then one submission.
    pub(super) fn write_updates(&mut self, updates: &PoolUpdates) {
        let tile_nodes = self.layout.tile_nodes as u64;
        for t in &updates.tiles {
            let first = t.tile as u64 * tile_nodes;
            let nodes: &[u8] = bytemuck::cast_slice(&t.nodes);
            let ranges: &[u8] = bytemuck::cast_slice(&t.ranges);
            self.queue.write_buffer(&self.pools.nodes, first * 8, nodes);
            self.queue
                .write_buffer(&self.pools.ranges, first * 4, ranges);
            self.uploads.tiles += 1;
            self.uploads.bytes += (nodes.len() + ranges.len()) as u64;
        }
        let bytes_per_voxel = self.brick_format.bytes_per_voxel();
        let brick_layout = gigavox::brick::BrickLayout::new(self.info.tree.brick_size);
        let cells_per_brick = self.layout.cells_per_brick() as u64;
        let mut cells = Vec::with_capacity(cells_per_brick as usize);
        for b in &updates.bricks {
            let texels = brick_texels(self.brick_format, &b.voxels);
            let normals: &[u8] = bytemuck::cast_slice(&b.normals);
            self.write_slot(&self.pools.bricks, b.slot, &texels, bytes_per_voxel);
            self.write_slot(&self.pools.normals, b.slot, normals, 4);
            // The cell ranges by the one definition the CPU caster uses (CpuPools::apply), from the
            // unorm16 voxels as the node ranges are: R16Unorm and R32Float texels hold these values
            // exactly (so every filtered sample lies in its cell's range), R16Float to half an ulp.
            gigavox::brick::cell_ranges(&b.voxels, brick_layout, &mut cells);
            let cell_words: &[u8] = bytemuck::cast_slice(&cells);
            let slot = self.layout.slot_index(b.slot) as u64;
            let cell_word = cell_base(&self.layout) + slot * cells_per_brick;
            self.queue
                .write_buffer(&self.pools.ranges, cell_word * 4, cell_words);
            self.uploads.bricks += 1;
            self.uploads.bytes += (texels.len() + normals.len() + cell_words.len()) as u64;
        }
        for p in &updates.patches {
            let word = bytemuck::bytes_of(&p.value);
            self.queue
                .write_buffer(&self.pools.nodes, p.node as u64 * 8, word);
            self.uploads.patches += 1;
            self.uploads.bytes += word.len() as u64;
        }
        self.queue.submit([]);
        self.uploads.submissions += 1;
    }

    /// Writes one brick's texels (`edge³`, x fastest) into its slot of a brick-pool texture.
    fn write_slot(
        &self,
        texture: &wgpu::Texture,
        slot: gigavox::node::SlotCoord,
        texels: &[u8],
        bytes_per_texel: u32,
    ) {
        let edge = self.layout.brick_edge;
        self.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d {
                    x: slot.x * edge,
                    y: slot.y * edge,
                    z: slot.z * edge,
                },
                aspect: wgpu::TextureAspect::All,
            },
            texels,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(edge * bytes_per_texel),
                rows_per_image: Some(edge),
            },
            wgpu::Extent3d {
                width: edge,
                height: edge,
                depth_or_array_layers: edge,
            },
        );
    }
}

fn brick_texels(format: BrickFormat, voxels: &[u16]) -> Vec<u8> {
    match format {
        BrickFormat::R16Unorm => bytemuck::cast_slice(voxels).to_vec(),
        BrickFormat::R32Float => voxels
            .iter()
            .flat_map(|&v| gigavox::brick::dequantize(v).to_le_bytes())
            .collect(),
        BrickFormat::R16Float => voxels
            .iter()
            .flat_map(|&v| f16_bits(gigavox::brick::dequantize(v)).to_le_bytes())
            .collect(),
    }
}

/// IEEE half-precision bits of `x ∈ [0, 1]` (round to nearest even; no infinities or NaN can arise).
fn f16_bits(x: f32) -> u16 {
    let bits = x.to_bits();
    let exponent = ((bits >> 23) & 0xFF) as i32 - 127 + 15;
    let mantissa = bits & 0x7F_FFFF;
    if exponent <= 0 {
        // Subnormal half (or zero): shift the implicit 1 in.
        if exponent < -10 {
            return 0;
        }
        let m = mantissa | 0x80_0000;
        let shift = (14 - exponent) as u32;
        let half = m >> shift;
        let rest = m & ((1 << shift) - 1);
        let halfway = 1 << (shift - 1);
        let round = u32::from(rest > halfway || (rest == halfway && half & 1 == 1));
        return (half + round) as u16;
    }
    let half = ((exponent as u32) << 10) | (mantissa >> 13);
    let rest = mantissa & 0x1FFF;
    let round = u32::from(rest > 0x1000 || (rest == 0x1000 && half & 1 == 1));
    (half + round) as u16
}

#[cfg(test)]
mod tests {
    use super::f16_bits;

    #[test]
    fn half_conversion_matches_known_values() {
        assert_eq!(f16_bits(0.0), 0);
        assert_eq!(f16_bits(1.0), 0x3C00);
        assert_eq!(f16_bits(0.5), 0x3800);
        assert_eq!(f16_bits(0.333_333_34), 0x3555);
        // Smallest normal and a subnormal.
        assert_eq!(f16_bits(6.103_515_6e-5), 0x0400);
        assert_eq!(f16_bits(5.960_464_5e-8), 0x0001);
    }
}
