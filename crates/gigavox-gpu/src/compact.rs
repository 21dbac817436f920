//! GPU stream compaction: the indices of the elements of a `u32` array that satisfy a predicate, in
//! ascending order, as a compact list plus its count.
//!
//! A multi-level exclusive scan (blocks of [`SCAN_WORKGROUP_SIZE`]): level 0 scans, per chunk of
//! [`SCAN_CHUNK`] source elements, how many satisfy the predicate; each further level scans the block
//! totals of the one below, until a level fits one block, whose total is the count. The block prefixes
//! are then added back down the levels and every chunk writes its selected elements, in order, from its
//! prefix on in the list. Every size, including 0 and sizes that are not a
//! multiple of the block, is handled by bounds checks in the shaders.
//!
//! The sizes of the arrays a backend compacts are fixed by its pool layout, so a [`CompactionPlan`] builds
//! all of its dispatches (parameters and bind groups) once; per frame only the shared [`CompactKey`]
//! changes.

use wgpu::util::DeviceExt;

use crate::device::{GpuDevice, GpuError, catch_device_errors};
use crate::readback::read_buffers;
use crate::shaders::{
    PREDICATE_EQUALS_KEY, PREDICATE_TAKE_NONZERO, SCAN_CHUNK, SCAN_WORKGROUP_SIZE, Stage,
};
use crate::uniforms::{CompactKey, ScanParams};

/// What the compaction selects.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Predicate {
    /// `value == key` (timestamps equal to the frame); list entries are indices.
    EqualsKey,
    /// `value != 0` (request flags); list entries are `index << REQUEST_FLAG_BITS | value` and the source
    /// element is cleared to 0.
    TakeNonZero,
}

impl Predicate {
    fn code(self) -> u32 {
        match self {
            Predicate::EqualsKey => PREDICATE_EQUALS_KEY,
            Predicate::TakeNonZero => PREDICATE_TAKE_NONZERO,
        }
    }
}

/// The compaction pipelines of one device; shared by all plans.
#[derive(Debug)]
pub struct Compactor {
    layout: wgpu::BindGroupLayout,
    scan: wgpu::ComputePipeline,
    add: wgpu::ComputePipeline,
    scatter: wgpu::ComputePipeline,
    max_workgroups: u32,
}

fn storage_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: false },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn uniform_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

impl Compactor {
    pub fn new(device: &wgpu::Device) -> Self {
        // One layout for the three stages (bindings: params, key, source, scratch, list); a stage that
        // does not use a binding simply does not declare it.
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("compact"),
            entries: &[
                uniform_entry(0),
                uniform_entry(1),
                storage_entry(2),
                storage_entry(3),
                storage_entry(4),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("compact"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = |stage: Stage| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(stage.name()),
                layout: Some(&pipeline_layout),
                module: &stage.module(device),
                entry_point: Some("main"),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        Self {
            scan: pipeline(Stage::Scan),
            add: pipeline(Stage::ScanAdd),
            scatter: pipeline(Stage::Scatter),
            layout,
            max_workgroups: device.limits().max_compute_workgroups_per_dimension,
        }
    }

    /// A 2D grid of at least `blocks` workgroups (at least one).
    pub(crate) fn grid(&self, blocks: u32) -> [u32; 2] {
        let blocks = blocks.max(1);
        let x = blocks.min(self.max_workgroups);
        [x, blocks.div_ceil(x)]
    }
}

#[derive(Debug, Clone, Copy)]
enum Pass {
    Scan,
    Add,
    Scatter,
}

#[derive(Debug)]
struct Dispatch {
    pass: Pass,
    bind_group: wgpu::BindGroup,
    grid: [u32; 2],
}

/// The dispatches that compact one array of fixed length.
#[derive(Debug)]
pub struct CompactionPlan {
    len: u32,
    list: wgpu::Buffer,
    scratch: wgpu::Buffer,
    /// Byte offset of the count in `scratch`.
    count_offset: u64,
    dispatches: Vec<Dispatch>,
}

impl CompactionPlan {
    /// Plans the compaction of the first `len` elements of `source` (`STORAGE`, read and written in
    /// place by [`Predicate::TakeNonZero`]). `key` is the [`CompactKey`] uniform the caller updates.
    pub fn new(
        device: &wgpu::Device,
        compactor: &Compactor,
        source: &wgpu::Buffer,
        len: u32,
        predicate: Predicate,
        key: &wgpu::Buffer,
    ) -> Self {
        let block = SCAN_WORKGROUP_SIZE;
        // Element counts per level: level 0 holds one count per chunk of the source, level k + 1 the
        // block totals of level k.
        let mut levels = vec![len.div_ceil(SCAN_CHUNK)];
        while *levels.last().unwrap_or(&0) > block {
            let last = levels[levels.len() - 1];
            levels.push(last.div_ceil(block));
        }
        // Scratch layout: prefix_0, then for every level k ≥ 1 its values (level k − 1's block totals) and
        // its prefixes, then the count (the top level's single block total).
        let mut prefix = Vec::with_capacity(levels.len());
        let mut values = vec![0u32; levels.len()];
        let mut next = 0u32;
        for (k, &n) in levels.iter().enumerate() {
            if k > 0 {
                values[k] = next;
                next += n;
            }
            prefix.push(next);
            next += n;
        }
        let count_index = next;
        let scratch = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("compact scratch"),
            size: (count_index as u64 + 1) * 4,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let list = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("compact list"),
            size: len.max(1) as u64 * 4,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let mut dispatches = Vec::new();
        let mut add = |pass: Pass, params: ScanParams, blocks: u32| {
            let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("compact params"),
                contents: bytemuck::bytes_of(&params),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("compact"),
                layout: &compactor.layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: params.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: key.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: source.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: scratch.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 4,
                        resource: list.as_entire_binding(),
                    },
                ],
            });
            dispatches.push(Dispatch {
                pass,
                bind_group,
                grid: compactor.grid(blocks),
            });
        };
        let top = levels.len() - 1;
        // Up: scan every level.
        for (k, &n) in levels.iter().enumerate() {
            let sums = if k == top { count_index } else { values[k + 1] };
            add(
                Pass::Scan,
                ScanParams {
                    count: n,
                    from_source: u32::from(k == 0),
                    predicate: predicate.code(),
                    in_offset: values[k],
                    out_offset: prefix[k],
                    sums_offset: sums,
                    source_len: len,
                    pad1: 0,
                },
                n.div_ceil(block),
            );
        }
        // Down: the top level is one block, already global; add each level's block prefix below it.
        for k in (0..top).rev() {
            add(
                Pass::Add,
                ScanParams {
                    count: levels[k],
                    from_source: 0,
                    predicate: predicate.code(),
                    in_offset: prefix[k + 1],
                    out_offset: prefix[k],
                    sums_offset: 0,
                    source_len: len,
                    pad1: 0,
                },
                levels[k].div_ceil(block),
            );
        }
        add(
            Pass::Scatter,
            ScanParams {
                count: levels[0],
                from_source: 1,
                predicate: predicate.code(),
                in_offset: 0,
                out_offset: prefix[0],
                sums_offset: count_index,
                source_len: len,
                pad1: 0,
            },
            levels[0].div_ceil(block),
        );
        Self {
            len,
            list,
            scratch,
            count_offset: count_index as u64 * 4,
            dispatches,
        }
    }

    /// Records the compaction. Dispatches in one compute pass run in order, each seeing the previous
    /// one's writes (wgpu inserts the storage barriers between dispatches).
    pub fn encode(&self, compactor: &Compactor, pass: &mut wgpu::ComputePass<'_>) {
        for d in &self.dispatches {
            pass.set_pipeline(match d.pass {
                Pass::Scan => &compactor.scan,
                Pass::Add => &compactor.add,
                Pass::Scatter => &compactor.scatter,
            });
            pass.set_bind_group(0, &d.bind_group, &[]);
            pass.dispatch_workgroups(d.grid[0], d.grid[1], 1);
        }
    }

    /// Elements compacted: the list holds at most this many entries.
    pub fn len(&self) -> u32 {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn list(&self) -> &wgpu::Buffer {
        &self.list
    }

    /// The buffer and byte offset of the `u32` count.
    pub fn count(&self) -> (&wgpu::Buffer, u64) {
        (&self.scratch, self.count_offset)
    }
}

/// Compacts `values` on the GPU (for tests and tools): returns the list and the source array as the
/// compaction left it (cleared where [`Predicate::TakeNonZero`] took an element).
pub fn compact_values(
    gpu: &GpuDevice,
    values: &[u32],
    predicate: Predicate,
    key: u32,
) -> Result<(Vec<u32>, Vec<u32>), GpuError> {
    catch_device_errors(gpu.device(), "compaction", || {
        compact_in_scope(gpu, values, predicate, key)
    })
}

fn compact_in_scope(
    gpu: &GpuDevice,
    values: &[u32],
    predicate: Predicate,
    key: u32,
) -> Result<(Vec<u32>, Vec<u32>), GpuError> {
    let device = gpu.device();
    let queue = gpu.queue();
    let len = u32::try_from(values.len()).map_err(|_| GpuError::BufferTooLarge {
        what: "compaction input",
        bytes: values.len() as u64 * 4,
        limit_name: "u32 element count",
        limit: u32::MAX as u64 * 4,
    })?;
    let padded: Vec<u32> = if values.is_empty() {
        vec![0]
    } else {
        values.to_vec()
    };
    let source = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("compact source"),
        contents: bytemuck::cast_slice(&padded),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
    });
    let key_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("compact key"),
        contents: bytemuck::bytes_of(&CompactKey {
            key,
            pad0: 0,
            pad1: 0,
            pad2: 0,
        }),
        usage: wgpu::BufferUsages::UNIFORM,
    });
    let compactor = Compactor::new(device);
    let plan = CompactionPlan::new(device, &compactor, &source, len, predicate, &key_buffer);
    let staging = |size: u64| {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("compact staging"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    };
    let source_bytes = padded.len() as u64 * 4;
    let list_bytes = plan.list().size();
    let (count_staging, source_staging, list_staging) =
        (staging(4), staging(source_bytes), staging(list_bytes));
    let mut encoder = device.create_command_encoder(&Default::default());
    {
        let mut pass = encoder.begin_compute_pass(&Default::default());
        plan.encode(&compactor, &mut pass);
    }
    let (count_buffer, count_offset) = plan.count();
    encoder.copy_buffer_to_buffer(count_buffer, count_offset, &count_staging, 0, 4);
    encoder.copy_buffer_to_buffer(&source, 0, &source_staging, 0, source_bytes);
    encoder.copy_buffer_to_buffer(plan.list(), 0, &list_staging, 0, list_bytes);
    queue.submit([encoder.finish()]);
    let data = read_buffers(
        device,
        &[
            (&count_staging, 4),
            (&source_staging, source_bytes),
            (&list_staging, list_bytes),
        ],
    )?;
    let count = bytemuck::pod_read_unaligned::<u32>(&data[0]) as usize;
    let words = |bytes: &[u8]| -> Vec<u32> { bytemuck::pod_collect_to_vec(bytes) };
    let mut source_after = words(&data[1]);
    source_after.truncate(values.len());
    let list = words(&data[2]);
    if count > values.len() {
        return Err(GpuError::Readback(format!(
            "compaction counted {count} of {} elements",
            values.len()
        )));
    }
    Ok((list[..count].to_vec(), source_after))
}
