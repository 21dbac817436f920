//! The pools in GPU memory: their sizes checked against a device's limits ([`check_limits`]), and the
//! buffers and textures that hold them ([`DevicePools`]), laid out as the CPU's `CpuPools`: node words
//! and range words per node, brick values and normals in two 3D textures addressed by the same slot
//! coordinates, each slot's macro-cell ranges, and the usage stamps and request flags the rays write.

use gigavox::pool::PoolLayout;
use gigavox::render::transfer::TABLE_SIZE;
use wgpu::util::DeviceExt;

use super::RAY_STATE_BYTES;
use crate::device::{BrickFormat, GpuError};
use crate::shaders::{REQUEST_FLAG_BITS, STATS_LEN};

#[derive(Debug, Clone, Copy)]
pub(super) struct BindingLimit {
    bytes: u64,
    name: &'static str,
}

impl BindingLimit {
    pub(super) fn of(limits: &wgpu::Limits) -> Self {
        if limits.max_storage_buffer_binding_size <= limits.max_buffer_size {
            Self {
                bytes: limits.max_storage_buffer_binding_size,
                name: "max_storage_buffer_binding_size",
            }
        } else {
            Self {
                bytes: limits.max_buffer_size,
                name: "max_buffer_size",
            }
        }
    }

    pub(super) fn check(self, what: &'static str, bytes: u64) -> Result<u64, GpuError> {
        if bytes > self.bytes {
            Err(GpuError::BufferTooLarge {
                what,
                bytes,
                limit_name: self.name,
                limit: self.bytes,
            })
        } else {
            Ok(bytes)
        }
    }
}

/// The sizes of a layout's buffers, checked against a device's limits.
pub(super) struct PoolSizes {
    pub(super) max_binding: BindingLimit,
    pub(super) node_bytes: u64,
    pub(super) cell_bytes: u64,
    /// The three feedback lists back to back at full capacity (and a still's keys, the same size).
    pub(super) list_staging_bytes: u64,
}

impl PoolSizes {
    pub(super) fn checked(layout: &PoolLayout, limits: &wgpu::Limits) -> Result<Self, GpuError> {
        let extent = layout.texture_extent();
        let max_edge = limits.max_texture_dimension_3d;
        if extent.iter().any(|&e| e > max_edge) {
            return Err(GpuError::BrickPoolTooLarge {
                extent,
                limit: max_edge,
            });
        }
        // WebGPU bounds a texture by its edge only; how much a device can allocate at once is its own
        // (a browser's adapter refuses a texture of gigabytes with an opaque validation error). The
        // largest resource it promises is a buffer of max_buffer_size, so no pool texture is larger.
        // The normals' (4 bytes a texel) is the larger of the two.
        let texels: u64 = extent.iter().map(|&e| e as u64).product();
        if texels * 4 > limits.max_buffer_size {
            return Err(GpuError::BufferTooLarge {
                what: "brick pool (its normals texture)",
                bytes: texels * 4,
                limit_name: "max_buffer_size",
                limit: limits.max_buffer_size,
            });
        }
        let max_binding = BindingLimit::of(limits);
        let nodes_len = layout.nodes() as u64;
        let node_bytes = max_binding.check("node pool", nodes_len * 8)?;
        // Request entries pack the node index above REQUEST_FLAG_BITS bits.
        let request_nodes = 1u64 << (32 - REQUEST_FLAG_BITS);
        if nodes_len >= request_nodes {
            return Err(GpuError::BufferTooLarge {
                what: "node pool",
                bytes: node_bytes,
                limit_name: "node index of a packed request entry",
                limit: (request_nodes - 1) * 8,
            });
        }
        let tiles = layout.tiles as u64;
        let slots = layout.slots() as u64;
        max_binding.check("brick slot stamps", slots * 4)?;
        let cell_bytes = max_binding.check(
            "macro-cell ranges",
            slots * layout.cells_per_brick() as u64 * 4,
        )?;
        // The node ranges and the cell ranges share one binding, and the first-pixel sections and the
        // frame's counters another.
        max_binding.check("node and macro-cell ranges", nodes_len * 4 + cell_bytes)?;
        max_binding.check(
            "still first pixels and frame counters",
            (tiles + slots + nodes_len + STATS_LEN as u64) * 4,
        )?;
        let list_staging_bytes = (tiles + slots + nodes_len) * 4;
        if list_staging_bytes > limits.max_buffer_size {
            return Err(GpuError::BufferTooLarge {
                what: "feedback list staging",
                bytes: list_staging_bytes,
                limit_name: "max_buffer_size",
                limit: limits.max_buffer_size,
            });
        }
        Ok(Self {
            max_binding,
            node_bytes,
            cell_bytes,
            list_staging_bytes,
        })
    }
}

/// Whether the pools of `layout` fit a device with `limits` (the 3D texture edge, buffer and binding
/// sizes); the error names the limit. [`super::GpuBackend::new`] checks the same.
pub fn check_limits(layout: &PoolLayout, limits: &wgpu::Limits) -> Result<(), GpuError> {
    PoolSizes::checked(layout, limits).map(|_| ())
}

/// Buffers the rays read and write, and the host copies to and from.
pub(super) const STORAGE_USAGE: wgpu::BufferUsages = wgpu::BufferUsages::STORAGE
    .union(wgpu::BufferUsages::COPY_DST)
    .union(wgpu::BufferUsages::COPY_SRC);

/// A zeroed storage buffer (wgpu zero-initialises new buffers).
pub(super) fn storage_buffer(device: &wgpu::Device, label: &str, size: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage: STORAGE_USAGE,
        mapped_at_creation: false,
    })
}

/// The pools' buffers and textures on a device.
/// The word of the range buffer where the macro-cell ranges begin: right after the node ranges, one
/// word per node. The uploads write there and the ray caster reads there (`frame.cell_base`).
pub(super) fn cell_base(layout: &PoolLayout) -> u64 {
    layout.nodes() as u64
}

#[derive(Debug)]
pub(super) struct DevicePools {
    pub(super) nodes: wgpu::Buffer,
    /// The node ranges (one word per node), then each slot's macro-cell ranges
    /// ([`gigavox::brick::cell_ranges`]) from word [`cell_base`], `cells_per_brick` words per slot,
    /// written with the slot's brick: the ray caster skips runs of transparent cells with them. One buffer
    /// because WebGPU adapters allow as few as 10 storage buffers per shader stage.
    pub(super) ranges: wgpu::Buffer,
    pub(super) bricks: wgpu::Texture,
    pub(super) brick_view: wgpu::TextureView,
    /// The bricks' normals ([`gigavox::brick::normals`]), `Rgba8Snorm`, at the same texel addresses.
    pub(super) normals: wgpu::Texture,
    pub(super) normal_view: wgpu::TextureView,
    pub(super) sampler: wgpu::Sampler,
    pub(super) tf: wgpu::Buffer,
    pub(super) tile_used: wgpu::Buffer,
    pub(super) slot_used: wgpu::Buffer,
    pub(super) request_flags: wgpu::Buffer,
    /// Bound as the ray states in interactive frames, which never touch them.
    pub(super) dummy_rays: wgpu::Buffer,
}

impl DevicePools {
    /// Allocates the pools of `layout`, whose sizes [`PoolSizes::checked`] has checked, with bricks in
    /// `format`.
    pub(super) fn new(
        device: &wgpu::Device,
        layout: &PoolLayout,
        format: BrickFormat,
        sizes: &PoolSizes,
    ) -> Self {
        let extent = layout.texture_extent();
        let nodes_len = layout.nodes() as u64;
        let word_bytes = nodes_len * 4;
        let buffer = |label: &str, size: u64| storage_buffer(device, label, size);
        let nodes = buffer("nodes", sizes.node_bytes);
        // Node ranges, then the macro-cell ranges, zeroed: a slot no brick was written to is never
        // sampled (no node points to it).
        let ranges = buffer("node and macro-cell ranges", word_bytes + sizes.cell_bytes);
        let request_flags = buffer("request flags", word_bytes);
        // Stamps start at u32::MAX ("never used"), as on the CPU; frames are numbered from 1.
        let stamps = |label: &str, len: u64| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytemuck::cast_slice(&vec![u32::MAX; len as usize]),
                usage: STORAGE_USAGE,
            })
        };
        let tile_used = stamps("tile stamps", layout.tiles as u64);
        let slot_used = stamps("slot stamps", layout.slots() as u64);
        let dummy_rays = buffer("ray states (interactive dummy)", RAY_STATE_BYTES);
        let tf = buffer("tf tables", 2 * TABLE_SIZE as u64 * 16);
        // Values and normals: two textures of the same extent, addressed by the same slot coordinates.
        let pool_texture = |label: &str, format: wgpu::TextureFormat| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d {
                    width: extent[0],
                    height: extent[1],
                    depth_or_array_layers: extent[2],
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D3,
                format,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            })
        };
        let bricks = pool_texture("brick pool", format.texture_format());
        let brick_view = bricks.create_view(&Default::default());
        let normals = pool_texture("brick normals", wgpu::TextureFormat::Rgba8Snorm);
        let normal_view = normals.create_view(&Default::default());
        // Hardware trilinear filtering; clamping never acts because rays clamp coordinates inside the
        // slot, but it keeps the pool's outer faces well defined.
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("brick sampler"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            address_mode_w: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Nearest,
            ..Default::default()
        });
        Self {
            nodes,
            ranges,
            bricks,
            brick_view,
            normals,
            normal_view,
            sampler,
            tf,
            tile_used,
            slot_used,
            request_flags,
            dummy_rays,
        }
    }
}
