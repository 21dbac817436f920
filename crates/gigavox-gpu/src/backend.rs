//! [`GpuBackend`]: gigavox's [`Backend`] with the pools in GPU memory and the rays in WGSL.

use std::sync::Arc;
use web_time::Instant;

use gigavox::backend::{Backend, BackendError, Frame};
use gigavox::node::Node;
use gigavox::pool::{Feedback, PoolLayout, PoolUpdates, Request, RequestKind};
use gigavox::render::amplify::AmplifyConstants;
use gigavox::render::lod::Lod;
use gigavox::render::transfer::{TABLE_SIZE, TfTables};
use gigavox::render::{Image, RenderStats, Shading, View};
use gigavox::volume::VolumeInfo;
use glam::Vec3;
use wgpu::util::DeviceExt;

use crate::compact::{CompactionPlan, Compactor, Predicate};
use crate::device::{BrickFormat, GpuDevice, GpuError, catch_device_errors};
use crate::readback::{self, PendingRead, read_buffers};
use crate::shaders::{
    LEVEL_STEP_VEC4S, MAX_LEVELS, NO_DEPTH, NO_PIXEL, RAYCAST_WORKGROUP, REQUEST_FLAG_BITS,
    SCAN_WORKGROUP_SIZE, STAT_DESCENTS, STAT_LEVELS, STAT_RAYS, STAT_SAMPLES, STAT_STOPPED,
    STATS_LEN, Stage,
};
use crate::uniforms::{CompactKey, FrameUniforms, GatherParams, RayState};

impl From<GpuError> for BackendError {
    fn from(e: GpuError) -> Self {
        BackendError(e.to_string())
    }
}

/// Bytes of one ray's state between the passes of a still.
const RAY_STATE_BYTES: u64 = std::mem::size_of::<RayState>() as u64;

/// Buffers sized by the image: recreated when the view's size changes.
#[derive(Debug)]
struct ImageTargets {
    width: u32,
    height: u32,
    rgba: wgpu::Buffer,
    depth: wgpu::Buffer,
    staging: wgpu::Buffer,
    /// Interactive frames: the ray-state binding is the backend's one-element dummy.
    bind_group: wgpu::BindGroup,
    /// Still passes: the per-pixel ray states, created by the first still pass at this size (interactive
    /// use never pays for them) and kept across passes; a new size starts a new still.
    still: Option<StillTargets>,
}

/// What a frame in flight was submitted for.
#[derive(Debug, Clone, Copy)]
struct Job {
    frame: u32,
    width: u32,
    height: u32,
    still: bool,
    /// Bytes of the image's colours in the image staging buffer (its depths follow).
    rgba_bytes: u64,
    start: Instant,
}

/// A frame submitted and not yet read back: the two mappings of a frame, in order.
#[derive(Debug)]
enum InFlight {
    /// The rays and the compaction are submitted; the image, the list counts and the stats are being
    /// mapped.
    Rays { job: Job, read: PendingRead },
    /// The lists' first `count` entries (and a still pass's keys) are being mapped.
    Lists {
        job: Job,
        image: Vec<u8>,
        meta: Vec<u32>,
        /// Per list: byte offset and length in the list staging buffer.
        spans: [(u64, u64); 3],
        read: PendingRead,
    },
}

/// The ray states of a still (one [`RayState`] per pixel, row-major) and the bind group that binds them.
#[derive(Debug)]
struct StillTargets {
    rays: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
}

/// The three compactions of a frame, in the order of their counts in the meta staging buffer.
#[derive(Debug)]
struct FeedbackLists {
    tiles: CompactionPlan,
    slots: CompactionPlan,
    requests: CompactionPlan,
}

impl FeedbackLists {
    fn plans(&self) -> [&CompactionPlan; 3] {
        [&self.tiles, &self.slots, &self.requests]
    }
}

/// The ray order of a still's feedback. The compacted lists come out in index order; a still must report
/// its stopped rays' needs in ray order (first ray first, as the CPU does: [`Feedback`]), or the cache
/// manager's yield branch serves one ray's requests while evicting that ray's other needs, and a tiny pool
/// livelocks. The rays record, per tile, slot and node, the smallest pixel index that needed it
/// (`first`); after the compaction one gather per list writes each listed entry's record to `keys` (and
/// resets it), and the host sorts each list by it, stably.
#[derive(Debug)]
struct StillOrder {
    /// Sections: tiles at 0, slots at `layout.tiles`, nodes at `layout.tiles + layout.slots()`.
    first: wgpu::Buffer,
    /// The keys of the lists' entries, in the same sections.
    keys: wgpu::Buffer,
    key_staging: wgpu::Buffer,
    gather: wgpu::ComputePipeline,
    /// Per list (tiles, slots, requests): its bind group, dispatch grid and section offset in words.
    gathers: Vec<(wgpu::BindGroup, [u32; 2], u32)>,
}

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

/// The largest buffer binding the device allows, and which limit sets it.
#[derive(Debug, Clone, Copy)]
struct BindingLimit {
    bytes: u64,
    name: &'static str,
}

impl BindingLimit {
    fn of(limits: &wgpu::Limits) -> Self {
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

    fn check(self, what: &'static str, bytes: u64) -> Result<u64, GpuError> {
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

/// The GPU backend. See the crate documentation for the stages of a frame.
#[derive(Debug)]
pub struct GpuBackend {
    device: wgpu::Device,
    queue: wgpu::Queue,
    description: String,
    info: VolumeInfo,
    layout: PoolLayout,
    brick_format: BrickFormat,
    nodes: wgpu::Buffer,
    /// The node ranges (one word per node), then each slot's macro-cell ranges
    /// ([`gigavox::brick::cell_ranges`]) from word [`Self::cell_base`], `cells_per_brick` words per slot,
    /// written with the slot's brick: the ray caster skips runs of transparent cells with them. One buffer
    /// because WebGPU adapters allow as few as 10 storage buffers per shader stage.
    ranges: wgpu::Buffer,
    bricks: wgpu::Texture,
    brick_view: wgpu::TextureView,
    /// The bricks' normals ([`gigavox::brick::normals`]), `Rgba8Snorm`, at the same texel addresses.
    normals: wgpu::Texture,
    normal_view: wgpu::TextureView,
    /// The word of `ranges` where the macro-cell ranges begin (the node pool's length).
    cell_base: u64,
    sampler: wgpu::Sampler,
    tf: wgpu::Buffer,
    /// The tables now in `tf`; a frame with the same `Arc` skips the upload.
    tf_uploaded: Option<Arc<TfTables>>,
    tile_used: wgpu::Buffer,
    slot_used: wgpu::Buffer,
    request_flags: wgpu::Buffer,
    /// Byte offset of the frame's counters (`STATS_LEN` words) in `order.first`, after its sections.
    stats_offset: u64,
    /// Bound as the ray states in interactive frames, which never touch them.
    dummy_rays: wgpu::Buffer,
    frame_uniforms: wgpu::Buffer,
    compact_key: wgpu::Buffer,
    raycast_layout: wgpu::BindGroupLayout,
    raycast: wgpu::ComputePipeline,
    compactor: Compactor,
    lists: FeedbackLists,
    order: StillOrder,
    /// Counts (3 words) then the stats counters.
    meta_staging: wgpu::Buffer,
    /// The three lists, back to back, at their full capacity.
    list_staging: wgpu::Buffer,
    targets: Option<ImageTargets>,
    /// The frame submitted and not yet read back (at most one).
    in_flight: Option<InFlight>,
    max_binding: BindingLimit,
    max_workgroups: u32,
    uploads: UploadCounters,
}

fn entry(binding: u32, ty: wgpu::BindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty,
        count: None,
    }
}

fn whole(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buffer.as_entire_binding(),
    }
}

fn storage(read_only: bool) -> wgpu::BindingType {
    wgpu::BindingType::Buffer {
        ty: wgpu::BufferBindingType::Storage { read_only },
        has_dynamic_offset: false,
        min_binding_size: None,
    }
}

/// Converts unorm16 voxels to the texel bytes of `format`.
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

/// The sizes of a layout's buffers, checked against a device's limits.
struct PoolSizes {
    max_binding: BindingLimit,
    node_bytes: u64,
    cell_bytes: u64,
    list_staging_bytes: u64,
}

impl PoolSizes {
    fn checked(layout: &PoolLayout, limits: &wgpu::Limits) -> Result<Self, GpuError> {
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
/// sizes); the error names the limit. [`GpuBackend::new`] checks the same.
pub fn check_limits(layout: &PoolLayout, limits: &wgpu::Limits) -> Result<(), GpuError> {
    PoolSizes::checked(layout, limits).map(|_| ())
}

impl GpuBackend {
    /// Creates the pools for `layout` on `gpu`. Fails with a typed error when the layout does not fit
    /// the device (build it with [`GpuDevice::max_texture_edge`]) or the tree is deeper than
    /// [`MAX_LEVELS`].
    pub fn new(info: VolumeInfo, layout: PoolLayout, gpu: &GpuDevice) -> Result<Self, GpuError> {
        let device = gpu.device().clone();
        let limits = device.limits();
        if info.tree.depth > MAX_LEVELS {
            return Err(GpuError::TreeTooDeep {
                depth: info.tree.depth,
                max: MAX_LEVELS,
            });
        }
        let sizes = PoolSizes::checked(&layout, &limits)?;
        // Every limit is checked: what fails from here on (out of memory, a driver refusing a
        // pipeline) is the device's to report, through the error scopes.
        catch_device_errors(&device, "creating the GPU pools", || {
            Self::create(
                info,
                layout,
                gpu,
                sizes.max_binding,
                sizes.node_bytes,
                sizes.cell_bytes,
                sizes.list_staging_bytes,
            )
        })
    }

    /// Allocates the pools and pipelines of a layout [`GpuBackend::new`] has checked against the limits.
    fn create(
        info: VolumeInfo,
        layout: PoolLayout,
        gpu: &GpuDevice,
        max_binding: BindingLimit,
        node_bytes: u64,
        cell_bytes: u64,
        list_staging_bytes: u64,
    ) -> Result<Self, GpuError> {
        let device = gpu.device().clone();
        let queue = gpu.queue().clone();
        let extent = layout.texture_extent();
        let nodes_len = layout.nodes() as u64;
        let word_bytes = nodes_len * 4;
        let tiles = layout.tiles as u64;
        let slots = layout.slots() as u64;

        let usage_rw = wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_DST
            | wgpu::BufferUsages::COPY_SRC;
        let buffer = |label: &str, size: u64| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: usage_rw,
                mapped_at_creation: false,
            })
        };
        let nodes = buffer("nodes", node_bytes);
        // Node ranges, then the macro-cell ranges, zeroed: a slot no brick was written to is never
        // sampled (no node points to it).
        let ranges = buffer("node and macro-cell ranges", word_bytes + cell_bytes);
        let request_flags = buffer("request flags", word_bytes);
        // Stamps start at u32::MAX ("never used"), as on the CPU; frames are numbered from 1.
        let stamps = |label: &str, len: u64| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytemuck::cast_slice(&vec![u32::MAX; len as usize]),
                usage: usage_rw,
            })
        };
        let tile_used = stamps("tile stamps", tiles);
        let slot_used = stamps("slot stamps", slots);
        let dummy_rays = buffer("ray states (interactive dummy)", RAY_STATE_BYTES);
        let tf = buffer("tf tables", 2 * TABLE_SIZE as u64 * 16);
        let frame_uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("frame uniforms"),
            size: std::mem::size_of::<FrameUniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let compact_key = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("compact key"),
            size: std::mem::size_of::<CompactKey>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });

        let format = gpu.brick_format();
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

        let raycast_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("raycast"),
            entries: &[
                entry(
                    0,
                    wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                ),
                entry(1, storage(true)),
                entry(2, storage(true)),
                entry(
                    3,
                    wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D3,
                        multisampled: false,
                    },
                ),
                entry(
                    4,
                    wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                ),
                entry(5, storage(true)),
                entry(6, storage(false)),
                entry(7, storage(false)),
                entry(8, storage(false)),
                entry(9, storage(false)),
                entry(10, storage(false)),
                entry(
                    12,
                    wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D3,
                        multisampled: false,
                    },
                ),
                entry(13, storage(false)),
                entry(14, storage(false)),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("raycast"),
            bind_group_layouts: &[Some(&raycast_layout)],
            immediate_size: 0,
        });
        let raycast = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("raycast"),
            layout: Some(&pipeline_layout),
            module: &Stage::Raycast.module(&device),
            entry_point: Some("main"),
            compilation_options: wgpu::PipelineCompilationOptions {
                // f64 holds every u32 exactly; `new` checked the node count against the 32-bit index.
                constants: &[("CELL_BASE", nodes_len as f64)],
                ..Default::default()
            },
            cache: None,
        });

        let compactor = Compactor::new(&device);
        let lists = FeedbackLists {
            tiles: CompactionPlan::new(
                &device,
                &compactor,
                &tile_used,
                layout.tiles,
                Predicate::EqualsKey,
                &compact_key,
            ),
            slots: CompactionPlan::new(
                &device,
                &compactor,
                &slot_used,
                layout.slots(),
                Predicate::EqualsKey,
                &compact_key,
            ),
            requests: CompactionPlan::new(
                &device,
                &compactor,
                &request_flags,
                nodes_len as u32,
                Predicate::TakeNonZero,
                &compact_key,
            ),
        };
        let staging = |label: &str, size: u64| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let meta_staging = staging("meta staging", (3 + STATS_LEN as u64) * 4);
        let list_staging = staging("list staging", list_staging_bytes);
        let order = {
            let words = (tiles + slots + nodes_len) as usize;
            // The sections, then the frame's counters (cleared before every frame).
            let mut contents = vec![NO_PIXEL; words];
            contents.resize(words + STATS_LEN as usize, 0);
            let first = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("still first pixels and frame counters"),
                contents: bytemuck::cast_slice(&contents),
                usage: usage_rw,
            });
            let keys = buffer("still feedback keys", list_staging_bytes);
            let gather = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some("gather"),
                layout: None,
                module: &Stage::Gather.module(&device),
                entry_point: Some("main"),
                compilation_options: Default::default(),
                cache: None,
            });
            let gather_layout = gather.get_bind_group_layout(0);
            let sections = [0, tiles as u32, (tiles + slots) as u32];
            let shifts = [0, 0, REQUEST_FLAG_BITS];
            let gathers = lists
                .plans()
                .into_iter()
                .zip(sections.into_iter().zip(shifts))
                .map(|(plan, (section, shift))| {
                    let (scratch, count_offset) = plan.count();
                    let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some("gather params"),
                        contents: bytemuck::bytes_of(&GatherParams {
                            count_index: (count_offset / 4) as u32,
                            shift,
                            first_offset: section,
                            key_offset: section,
                        }),
                        usage: wgpu::BufferUsages::UNIFORM,
                    });
                    let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                        label: Some("gather"),
                        layout: &gather_layout,
                        entries: &[
                            whole(0, &params),
                            whole(1, scratch),
                            whole(2, plan.list()),
                            whole(3, &first),
                            whole(4, &keys),
                        ],
                    });
                    let grid = compactor.grid(plan.len().div_ceil(SCAN_WORKGROUP_SIZE));
                    (bind_group, grid, section)
                })
                .collect();
            StillOrder {
                first,
                keys,
                key_staging: staging("still key staging", list_staging_bytes),
                gather,
                gathers,
            }
        };
        Ok(Self {
            description: format!("gpu: {}", gpu.description()),
            info,
            layout,
            brick_format: format,
            nodes,
            ranges,
            bricks,
            brick_view,
            normals,
            normal_view,
            cell_base: nodes_len,
            sampler,
            tf,
            tf_uploaded: None,
            tile_used,
            slot_used,
            request_flags,
            stats_offset: (tiles + slots + nodes_len) * 4,
            dummy_rays,
            frame_uniforms,
            compact_key,
            raycast_layout,
            raycast,
            compactor,
            lists,
            order,
            meta_staging,
            list_staging,
            targets: None,
            in_flight: None,
            max_binding,
            max_workgroups: device.limits().max_compute_workgroups_per_dimension,
            uploads: UploadCounters::default(),
            device,
            queue,
        })
    }

    /// The image buffers and the ray caster's bind group for a `width × height` image.
    fn targets(&mut self, width: u32, height: u32) -> Result<&ImageTargets, GpuError> {
        if self
            .targets
            .as_ref()
            .is_some_and(|t| t.width == width && t.height == height)
        {
            return Ok(self.targets.as_ref().expect("checked above"));
        }
        let workgroups = width
            .div_ceil(RAYCAST_WORKGROUP[0])
            .max(height.div_ceil(RAYCAST_WORKGROUP[1]));
        if workgroups > self.max_workgroups {
            return Err(GpuError::ImageTooLarge {
                width,
                height,
                workgroups,
                limit: self.max_workgroups,
            });
        }
        let pixels = width as u64 * height as u64;
        let rgba_bytes = self.max_binding.check("image", pixels * 16)?;
        let depth_bytes = pixels * 4;
        let max_buffer = self.device.limits().max_buffer_size;
        if rgba_bytes + depth_bytes > max_buffer {
            return Err(GpuError::BufferTooLarge {
                what: "image staging",
                bytes: rgba_bytes + depth_bytes,
                limit_name: "max_buffer_size",
                limit: max_buffer,
            });
        }
        let buffer = |label: &str, size: u64| {
            self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            })
        };
        let rgba = buffer("image rgba", rgba_bytes);
        let depth = buffer("image depth", depth_bytes);
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("image staging"),
            size: rgba_bytes + depth_bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = self.raycast_bind_group(&rgba, &depth, &self.dummy_rays);
        Ok(self.targets.insert(ImageTargets {
            width,
            height,
            rgba,
            depth,
            staging,
            bind_group,
            still: None,
        }))
    }

    /// The ray states of a still at the current targets' size, created zeroed (every ray
    /// `RAY_FRESH`) on first use.
    fn still_targets(&mut self) -> Result<(), GpuError> {
        let targets = self.targets.as_ref().expect("targets() ran first");
        if targets.still.is_some() {
            return Ok(());
        }
        let pixels = targets.width as u64 * targets.height as u64;
        let bytes = self
            .max_binding
            .check("ray states", pixels * RAY_STATE_BYTES)?;
        // wgpu zero-initialises new buffers: a still that has not started.
        let rays = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("ray states"),
            size: bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = self.raycast_bind_group(&targets.rgba, &targets.depth, &rays);
        let targets = self.targets.as_mut().expect("checked above");
        targets.still = Some(StillTargets { rays, bind_group });
        Ok(())
    }

    fn raycast_bind_group(
        &self,
        rgba: &wgpu::Buffer,
        depth: &wgpu::Buffer,
        rays: &wgpu::Buffer,
    ) -> wgpu::BindGroup {
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("raycast"),
            layout: &self.raycast_layout,
            entries: &[
                whole(0, &self.frame_uniforms),
                whole(1, &self.nodes),
                whole(2, &self.ranges),
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: wgpu::BindingResource::TextureView(&self.brick_view),
                },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: wgpu::BindingResource::Sampler(&self.sampler),
                },
                whole(5, &self.tf),
                whole(6, &self.tile_used),
                whole(7, &self.slot_used),
                whole(8, &self.request_flags),
                whole(9, rgba),
                whole(10, depth),
                wgpu::BindGroupEntry {
                    binding: 12,
                    resource: wgpu::BindingResource::TextureView(&self.normal_view),
                },
                whole(13, rays),
                whole(14, &self.order.first),
            ],
        })
    }

    fn frame_uniforms(&self, view: &View, frame: u32) -> Result<FrameUniforms, GpuError> {
        let rays = view.camera.rays(view.width, view.height)?;
        let info = &self.info;
        let tree = info.tree;
        // The one level-of-detail rule, as the CPU caster uses it.
        let lod = Lod::new(info, &view.settings, &rays);
        let amplify = AmplifyConstants::new(&view.settings.amplify, &tree);
        let v4 = |v: Vec3| [v.x, v.y, v.z, 0.0];
        let extent = self.layout.texture_extent();
        let mut level_step = [[0.0f32; 4]; LEVEL_STEP_VEC4S];
        for (level, step) in lod.level_step.iter().enumerate() {
            level_step[level / 4][level % 4] = *step;
        }
        Ok(FrameUniforms {
            eye: v4(rays.eye),
            forward: v4(rays.forward),
            right: v4(rays.right),
            up: v4(rays.up),
            world_hi: v4(info.world_extent()),
            tree_from_world: v4(info.tree_extent().recip()),
            gradient_scale: v4(lod.gradient_scale),
            background: view.settings.background,
            inv_texture_extent: [
                1.0 / extent[0] as f32,
                1.0 / extent[1] as f32,
                1.0 / extent[2] as f32,
                0.0,
            ],
            half_width: rays.half_width,
            half_height: rays.half_height,
            cone_slope: lod.cone_slope,
            cone_base: lod.cone_base,
            level_offset: lod.level_offset,
            inv_ln_n: lod.inv_ln_n,
            brick_size: tree.brick_size as f32,
            subpixel_x: view.settings.subpixel[0],
            subpixel_y: view.settings.subpixel[1],
            window_scale: view.window.scale,
            window_offset: view.window.offset,
            termination_opacity: view.settings.termination_opacity,
            depth_opacity: view.settings.depth_opacity,
            width: view.width,
            height: view.height,
            frame,
            orthographic: u32::from(rays.orthographic),
            n: tree.n,
            finest: lod.finest,
            edge: self.layout.brick_edge,
            tile_nodes: self.layout.tile_nodes,
            slot_grid_x: self.layout.slot_grid[0],
            slot_grid_y: self.layout.slot_grid[1],
            shaded: u32::from(view.settings.shading == Shading::Phong),
            still: 0,
            first_slot_base: self.layout.tiles,
            first_node_base: self.layout.tiles + self.layout.slots(),
            level_cap: lod.cap,
            amplify_amplitude: amplify.amplitude,
            amplify_bound: amplify.bound,
            amplify_octaves: amplify.octaves,
            amplify_cells: amplify.cells,
            cells_per_axis: gigavox::brick::cells_per_axis(tree.brick_size) as u32,
            cells_per_brick: self.layout.cells_per_brick() as u32,
            pad0: 0,
            pad1: 0,
            level_step,
        })
    }

    fn upload_tf(&mut self, tf: &Arc<TfTables>) {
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
            .write_buffer(&self.tf, 0, bytemuck::cast_slice(&table));
        self.tf_uploaded = Some(tf.clone());
    }

    fn check_updates(&self, updates: &PoolUpdates) -> Result<(), GpuError> {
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

    /// An interactive frame (`still: None`), or a pass of a still (`Some(restart)`: `true` starts it
    /// again, every ray fresh), waiting for its results: [`Self::submit`], then [`Self::advance`] after
    /// each wait for the device.
    fn render_frame(
        &mut self,
        view: &View,
        frame: u32,
        still: Option<bool>,
    ) -> Result<Frame, GpuError> {
        self.submit(view, frame, still)?;
        loop {
            readback::wait(&self.device)?;
            if let Some(frame) = self.advance()? {
                return Ok(frame);
            }
        }
    }

    /// Records and submits the rays and the compaction of a frame and asks for the mapping of its image,
    /// counts and stats; nothing waits. At most one frame is in flight.
    fn submit(&mut self, view: &View, frame: u32, still: Option<bool>) -> Result<(), GpuError> {
        if self.in_flight.is_some() {
            return Err(GpuError::Readback(
                "a frame was submitted while the previous one was still in flight".into(),
            ));
        }
        let start = Instant::now();
        let mut uniforms = self.frame_uniforms(view, frame)?;
        uniforms.still = u32::from(still.is_some());
        self.upload_tf(&view.tf);
        self.queue
            .write_buffer(&self.frame_uniforms, 0, bytemuck::bytes_of(&uniforms));
        self.queue.write_buffer(
            &self.compact_key,
            0,
            bytemuck::bytes_of(&CompactKey {
                key: frame,
                pad0: 0,
                pad1: 0,
                pad2: 0,
            }),
        );
        let (width, height) = (view.width, view.height);
        self.targets(width, height)?;
        if still.is_some() {
            self.still_targets()?;
        }
        let targets = self.targets.as_ref().expect("created by targets()");
        let rgba_bytes = targets.rgba.size();
        let depth_bytes = targets.depth.size();

        // Submission 1: rays, compaction, and the copies of everything of known size.
        let mut encoder = self.device.create_command_encoder(&Default::default());
        encoder.clear_buffer(
            &self.order.first,
            self.stats_offset,
            Some(STATS_LEN as u64 * 4),
        );
        let bind_group = match (still, &targets.still) {
            (Some(restart), Some(still_targets)) => {
                if restart {
                    // All RAY_FRESH: the still starts again from the eye.
                    encoder.clear_buffer(&still_targets.rays, 0, None);
                }
                &still_targets.bind_group
            }
            _ => &targets.bind_group,
        };
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("raycast + compaction"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.raycast);
            pass.set_bind_group(0, bind_group, &[]);
            pass.dispatch_workgroups(
                width.div_ceil(RAYCAST_WORKGROUP[0]),
                height.div_ceil(RAYCAST_WORKGROUP[1]),
                1,
            );
            for plan in self.lists.plans() {
                plan.encode(&self.compactor, &mut pass);
            }
            if still.is_some() {
                pass.set_pipeline(&self.order.gather);
                for (bind_group, grid, _) in &self.order.gathers {
                    pass.set_bind_group(0, bind_group, &[]);
                    pass.dispatch_workgroups(grid[0], grid[1], 1);
                }
            }
        }
        encoder.copy_buffer_to_buffer(&targets.rgba, 0, &targets.staging, 0, rgba_bytes);
        encoder.copy_buffer_to_buffer(&targets.depth, 0, &targets.staging, rgba_bytes, depth_bytes);
        for (i, plan) in self.lists.plans().into_iter().enumerate() {
            let (buffer, offset) = plan.count();
            encoder.copy_buffer_to_buffer(buffer, offset, &self.meta_staging, i as u64 * 4, 4);
        }
        encoder.copy_buffer_to_buffer(
            &self.order.first,
            self.stats_offset,
            &self.meta_staging,
            12,
            STATS_LEN as u64 * 4,
        );
        self.queue.submit([encoder.finish()]);
        let read = PendingRead::start(&[
            (&targets.staging, rgba_bytes + depth_bytes),
            (&self.meta_staging, self.meta_staging.size()),
        ]);
        self.in_flight = Some(InFlight::Rays {
            job: Job {
                frame,
                width,
                height,
                still: still.is_some(),
                rgba_bytes,
                start,
            },
            read,
        });
        Ok(())
    }

    /// Moves the frame in flight on as far as its mappings allow, never waiting: once the image and
    /// counts are mapped, submits the copies of the lists' first `count` entries (and, in a still pass,
    /// their keys) and maps those; once they are mapped, returns the frame. `None`: not yet (or nothing
    /// in flight).
    fn advance(&mut self) -> Result<Option<Frame>, GpuError> {
        match self.in_flight.take() {
            None => Ok(None),
            Some(InFlight::Rays { job, read }) if read.ready() => {
                let data = read.take()?;
                self.submit_lists(job, data).map(|()| None)
            }
            Some(InFlight::Lists {
                job,
                image,
                meta,
                spans,
                read,
            }) if read.ready() => {
                let lists = read.take()?;
                Ok(Some(self.frame_of(job, &image, &meta, spans, &lists)))
            }
            waiting => {
                self.in_flight = waiting;
                Ok(None)
            }
        }
    }

    /// Submission 2: only the first `count` entries of each list travel back.
    fn submit_lists(&mut self, job: Job, mut data: Vec<Vec<u8>>) -> Result<(), GpuError> {
        let meta: Vec<u32> = bytemuck::pod_collect_to_vec(&data[1]);
        let counts = [meta[0], meta[1], meta[2]];
        for (plan, &count) in self.lists.plans().into_iter().zip(&counts) {
            if count > plan.len() {
                return Err(GpuError::Readback(format!(
                    "a compaction counted {count} of {} elements",
                    plan.len()
                )));
            }
        }
        let mut encoder = self.device.create_command_encoder(&Default::default());
        let mut offset = 0u64;
        let mut spans = [(0u64, 0u64); 3];
        for (i, (plan, &count)) in self.lists.plans().into_iter().zip(&counts).enumerate() {
            let bytes = count as u64 * 4;
            if bytes > 0 {
                encoder.copy_buffer_to_buffer(plan.list(), 0, &self.list_staging, offset, bytes);
                if job.still {
                    let section = self.order.gathers[i].2 as u64 * 4;
                    encoder.copy_buffer_to_buffer(
                        &self.order.keys,
                        section,
                        &self.order.key_staging,
                        offset,
                        bytes,
                    );
                }
            }
            spans[i] = (offset, bytes);
            offset += bytes;
        }
        self.queue.submit([encoder.finish()]);
        let mut staged = vec![(&self.list_staging, offset)];
        if job.still {
            staged.push((&self.order.key_staging, offset));
        }
        let read = PendingRead::start(&staged);
        self.in_flight = Some(InFlight::Lists {
            job,
            image: std::mem::take(&mut data[0]),
            meta,
            spans,
            read,
        });
        Ok(())
    }

    /// The frame from its mapped image, counts and stats (`meta`) and lists.
    fn frame_of(
        &self,
        job: Job,
        image: &[u8],
        meta: &[u32],
        spans: [(u64, u64); 3],
        lists: &[Vec<u8>],
    ) -> Frame {
        let Job {
            frame,
            width,
            height,
            rgba_bytes,
            start,
            ..
        } = job;
        let still = job.still.then_some(());
        let offset = spans[2].0 + spans[2].1;
        let counts = [meta[0], meta[1], meta[2]];
        let list = |i: usize| -> Vec<u32> {
            let (start, bytes) = spans[i];
            let words = |k: usize| -> Vec<u32> {
                bytemuck::pod_collect_to_vec(&lists[k][start as usize..(start + bytes) as usize])
            };
            let entries = words(0);
            if still.is_none() {
                return entries;
            }
            // Ray order: by the first pixel that needed the entry; ties (one ray's needs) in index
            // order, as compacted (the sort is stable).
            let mut keyed: Vec<(u32, u32)> = words(1).into_iter().zip(entries).collect();
            keyed.sort_by_key(|&(key, _)| key);
            keyed.into_iter().map(|(_, entry)| entry).collect()
        };
        let used_tiles = list(0);
        let used_slots = list(1);
        let mask = (1u32 << REQUEST_FLAG_BITS) - 1;
        let mut requests = Vec::with_capacity(counts[2] as usize);
        for entry in list(2) {
            let node = entry >> REQUEST_FLAG_BITS;
            for kind in [RequestKind::Subdivide, RequestKind::Brick] {
                if entry & mask & kind.flag() as u32 != 0 {
                    requests.push(Request { node, kind });
                }
            }
        }

        let pixels = (width * height) as usize;
        let rgba: Vec<[f32; 4]> = bytemuck::pod_collect_to_vec(&image[..rgba_bytes as usize]);
        let depth: Vec<f32> =
            bytemuck::pod_collect_to_vec::<u8, f32>(&image[rgba_bytes as usize..])
                .into_iter()
                .map(|d| if d == NO_DEPTH { f32::INFINITY } else { d })
                .collect();
        debug_assert_eq!(rgba.len(), pixels);
        let stats_words = &meta[3..];
        let levels = self.info.tree.depth as usize;
        let stats = RenderStats {
            rays: stats_words[STAT_RAYS as usize] as u64,
            samples: stats_words[STAT_SAMPLES as usize] as u64,
            descents: stats_words[STAT_DESCENTS as usize] as u64,
            // Every GPU ray descends from the root.
            descents_reused: 0,
            nodes_visited: stats_words[STAT_LEVELS as usize..STAT_LEVELS as usize + levels]
                .iter()
                .map(|&v| v as u64)
                .collect(),
            // Zero in interactive frames: only still passes stop rays.
            rays_stopped: stats_words[STAT_STOPPED as usize] as u64,
            seconds: start.elapsed().as_secs_f64(),
        };
        Frame {
            image: Image {
                width,
                height,
                rgba,
                depth,
            },
            feedback: Feedback {
                frame,
                used_tiles,
                used_slots,
                requests,
                prefetch: Vec::new(),
                // The feedback proper: three counts and the compacted lists, in a still pass with
                // one key per entry for their ray order.
                bytes_read_back: 12 + offset * (1 + u64::from(still.is_some())),
            },
            stats,
        }
    }

    /// The queue writes of checked updates, counted in [`UploadCounters`], then one submission.
    fn write_updates(&mut self, updates: &PoolUpdates) {
        let tile_nodes = self.layout.tile_nodes as u64;
        for t in &updates.tiles {
            let first = t.tile as u64 * tile_nodes;
            let nodes: &[u8] = bytemuck::cast_slice(&t.nodes);
            let ranges: &[u8] = bytemuck::cast_slice(&t.ranges);
            self.queue.write_buffer(&self.nodes, first * 8, nodes);
            self.queue.write_buffer(&self.ranges, first * 4, ranges);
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
            self.write_slot(&self.bricks, b.slot, &texels, bytes_per_voxel);
            self.write_slot(&self.normals, b.slot, normals, 4);
            // The cell ranges by the one definition the CPU caster uses (CpuPools::apply), from the
            // unorm16 voxels as the node ranges are: R16Unorm and R32Float texels hold these values
            // exactly (so every filtered sample lies in its cell's range), R16Float to half an ulp.
            gigavox::brick::cell_ranges(&b.voxels, brick_layout, &mut cells);
            let cell_words: &[u8] = bytemuck::cast_slice(&cells);
            let slot = self.layout.slot_index(b.slot) as u64;
            let cell_word = self.cell_base + slot * cells_per_brick;
            self.queue
                .write_buffer(&self.ranges, cell_word * 4, cell_words);
            self.uploads.bricks += 1;
            self.uploads.bytes += (texels.len() + normals.len() + cell_words.len()) as u64;
        }
        for p in &updates.patches {
            let word = bytemuck::bytes_of(&p.value);
            self.queue
                .write_buffer(&self.nodes, p.node as u64 * 8, word);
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

    pub fn brick_format(&self) -> BrickFormat {
        self.brick_format
    }

    /// Everything `apply` has written so far.
    pub fn uploads(&self) -> UploadCounters {
        self.uploads
    }

    /// Starts an interactive frame (`still: None`) or a still pass (`Some(restart)`) without waiting for
    /// it: the non-blocking form of [`Backend::render`] and [`Backend::render_still_pass`] for a caller
    /// that must not block (a browser's event loop). Call [`Self::collect`] on later turns until it
    /// returns the frame; until then nothing else may be submitted. [`Backend::apply`] between the two
    /// is allowed (its writes land after the frame's rays).
    pub fn submit_frame(
        &mut self,
        view: &View,
        frame: u32,
        still: Option<bool>,
    ) -> Result<(), BackendError> {
        let device = self.device.clone();
        Ok(catch_device_errors(&device, "render", || {
            self.submit(view, frame, still)
        })?)
    }

    /// The frame [`Self::submit_frame`] started, once its results are mapped; `None` while they are not
    /// (the mappings' callbacks fire during `Device::poll` natively, which this calls without waiting,
    /// and from the event loop in a browser). Never waits.
    pub fn collect(&mut self) -> Result<Option<Frame>, BackendError> {
        if self.in_flight.is_none() {
            return Ok(None);
        }
        let device = self.device.clone();
        Ok(catch_device_errors(&device, "render", || {
            self.device
                .poll(wgpu::PollType::Poll)
                .map_err(|e| GpuError::Readback(e.to_string()))?;
            self.advance()
        })?)
    }

    /// A frame is submitted and not yet collected.
    pub fn in_flight(&self) -> bool {
        self.in_flight.is_some()
    }

    /// The node pool as the device holds it (a copy and a wait: for tests and diagnostics, not frames).
    pub fn read_nodes(&self) -> Result<Vec<Node>, GpuError> {
        catch_device_errors(&self.device, "reading the node pool", || {
            let bytes = self.nodes.size();
            let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("node pool staging"),
                size: bytes,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let mut encoder = self.device.create_command_encoder(&Default::default());
            encoder.copy_buffer_to_buffer(&self.nodes, 0, &staging, 0, bytes);
            self.queue.submit([encoder.finish()]);
            let data = read_buffers(&self.device, &[(&staging, bytes)])?;
            Ok(bytemuck::pod_collect_to_vec(&data[0]))
        })
    }
}

impl Backend for GpuBackend {
    fn description(&self) -> String {
        self.description.clone()
    }

    fn layout(&self) -> &PoolLayout {
        &self.layout
    }

    /// Writes only what the updates name — whole tiles, single bricks (partial texture writes into their
    /// slot), single node words — in the order tiles, bricks, patches, and submits them together: queue
    /// writes execute in call order before any later submission, so no ray sees a pointer before its
    /// target.
    fn apply(&mut self, updates: &PoolUpdates) -> Result<(), BackendError> {
        self.check_updates(updates)?;
        if updates.is_empty() {
            return Ok(());
        }
        let device = self.device.clone();
        catch_device_errors(&device, "apply", || {
            self.write_updates(updates);
            Ok(())
        })?;
        Ok(())
    }

    fn render(&mut self, view: &View, frame: u32) -> Result<Frame, BackendError> {
        let device = self.device.clone();
        Ok(catch_device_errors(&device, "render", || {
            self.render_frame(view, frame, None)
        })?)
    }

    /// A pass of a still with resumable rays (see shaders/raycast/march.wgsl and the CPU's `caster::render_pass`).
    /// `look_ahead` is ignored: the GPU files no prefetch requests, so its stills take more passes
    /// where the pools have room to spare, and converge all the same.
    fn render_still_pass(
        &mut self,
        view: &View,
        frame: u32,
        restart: bool,
        look_ahead: bool,
    ) -> Result<Frame, BackendError> {
        let _ = look_ahead;
        let device = self.device.clone();
        Ok(catch_device_errors(&device, "render still pass", || {
            self.render_frame(view, frame, Some(restart))
        })?)
    }

    fn resumes_rays(&self) -> bool {
        true
    }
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
