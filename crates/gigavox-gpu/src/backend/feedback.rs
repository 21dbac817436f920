//! A frame's feedback on the device: the three stream compactions that turn the rays' stamps and
//! request flags into lists ([`FeedbackLists`]), the ray order of a still's lists ([`StillOrder`]), and
//! the staging buffers they travel back in.

use gigavox::pool::PoolLayout;
use wgpu::util::DeviceExt;

use super::pool_buffers::{DevicePools, STORAGE_USAGE, storage_buffer};
use super::raycast::whole;
use crate::compact::{CompactionPlan, Compactor, Predicate};
use crate::shaders::{NO_PIXEL, REQUEST_FLAG_BITS, SCAN_WORKGROUP_SIZE, STATS_LEN, Stage};
use crate::uniforms::GatherParams;

#[derive(Debug)]
pub(super) struct FeedbackLists {
    tiles: CompactionPlan,
    slots: CompactionPlan,
    requests: CompactionPlan,
}

impl FeedbackLists {
    pub(super) fn plans(&self) -> [&CompactionPlan; 3] {
        [&self.tiles, &self.slots, &self.requests]
    }
}

/// The ray order of a still's feedback. The compacted lists come out in index order; a still must report
/// its stopped rays' needs in ray order (first ray first, as the CPU does: [`gigavox::pool::Feedback`]),
/// or the cache manager's yield branch serves one ray's requests while evicting that ray's other needs,
/// and a tiny pool livelocks. The rays record, per tile, slot and node, the smallest pixel index that needed it
/// (`first`); after the compaction one gather per list writes each listed entry's record to `keys` (and
/// resets it), and the host sorts each list by it, stably.
#[derive(Debug)]
pub(super) struct StillOrder {
    /// Sections: tiles at 0, slots at `layout.tiles`, nodes at `layout.tiles + layout.slots()`.
    pub(super) first: wgpu::Buffer,
    /// The keys of the lists' entries, in the same sections.
    pub(super) keys: wgpu::Buffer,
    pub(super) key_staging: wgpu::Buffer,
    pub(super) gather: wgpu::ComputePipeline,
    /// Per list (tiles, slots, requests): its bind group, dispatch grid and section offset in words.
    pub(super) gathers: Vec<(wgpu::BindGroup, [u32; 2], u32)>,
}

/// Everything a frame's feedback needs on the device.
#[derive(Debug)]
pub(super) struct FrameFeedback {
    pub(super) compactor: Compactor,
    pub(super) lists: FeedbackLists,
    pub(super) order: StillOrder,
    /// Counts (3 words) then the stats counters.
    pub(super) meta_staging: wgpu::Buffer,
    /// The three lists, back to back, at their full capacity.
    pub(super) list_staging: wgpu::Buffer,
    /// Byte offset of the frame's counters (`STATS_LEN` words) in `order.first`, after its sections.
    pub(super) stats_offset: u64,
}

impl FrameFeedback {
    /// The compactions of `pools`' stamps and flags, keyed by `compact_key` (the frame number), with
    /// staging for lists of up to `list_staging_bytes`.
    pub(super) fn new(
        device: &wgpu::Device,
        layout: &PoolLayout,
        pools: &DevicePools,
        compact_key: &wgpu::Buffer,
        list_staging_bytes: u64,
    ) -> Self {
        let nodes_len = layout.nodes() as u64;
        let tiles = layout.tiles as u64;
        let slots = layout.slots() as u64;
        let compactor = Compactor::new(device);
        let lists = FeedbackLists {
            tiles: CompactionPlan::new(
                device,
                &compactor,
                &pools.tile_used,
                layout.tiles,
                Predicate::EqualsKey,
                compact_key,
            ),
            slots: CompactionPlan::new(
                device,
                &compactor,
                &pools.slot_used,
                layout.slots(),
                Predicate::EqualsKey,
                compact_key,
            ),
            requests: CompactionPlan::new(
                device,
                &compactor,
                &pools.request_flags,
                nodes_len as u32,
                Predicate::TakeNonZero,
                compact_key,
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
                usage: STORAGE_USAGE,
            });
            let keys = storage_buffer(device, "still feedback keys", list_staging_bytes);
            let gather = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some("gather"),
                layout: None,
                module: &Stage::Gather.module(device),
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
        Self {
            compactor,
            lists,
            order,
            meta_staging,
            list_staging,
            stats_offset: (tiles + slots + nodes_len) * 4,
        }
    }
}
