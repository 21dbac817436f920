//! The ray caster's pipeline: its bindings (as `shaders/raycast/main.wgsl` declares them), the compute
//! pipeline with the device's `WORKGROUP_COUNTERS`, and the per-frame uniforms.

use gigavox::pool::PoolLayout;
use gigavox::render::amplify::AmplifyConstants;
use gigavox::render::light::LightConstants;
use gigavox::render::lod::Lod;
use gigavox::render::{Shading, View};
use gigavox::volume::VolumeInfo;
use glam::Vec3;

use super::pool_buffers::cell_base;
use crate::device::GpuError;
use crate::shaders::{LEVEL_STEP_VEC4S, RaycastVariant, raycast_module};
use crate::uniforms::FrameUniforms;

/// The ray caster's bind group layout and pipeline.
#[derive(Debug)]
pub(super) struct Raycast {
    pub(super) layout: wgpu::BindGroupLayout,
    pub(super) pipeline: wgpu::ComputePipeline,
}

impl Raycast {
    /// The pipeline, built as `variant` says; the same for every pool layout.
    pub(super) fn new(device: &wgpu::Device, variant: RaycastVariant) -> Self {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("raycast"),
            entries: &[
                entry(
                    0,
                    wgpu::BindingType::Buffer {
                        ty: variant.frame.binding_type(),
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
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("raycast"),
            layout: Some(&pipeline_layout),
            module: &raycast_module(device, variant.frame),
            entry_point: Some("main"),
            compilation_options: wgpu::PipelineCompilationOptions {
                // The device's counter choice; nothing of the pool layout, so one compile serves all.
                constants: &[(
                    "WORKGROUP_COUNTERS",
                    f64::from(u8::from(variant.workgroup_counters)),
                )],
                ..Default::default()
            },
            cache: None,
        });

        Self { layout, pipeline }
    }
}

fn entry(binding: u32, ty: wgpu::BindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty,
        count: None,
    }
}

pub(super) fn whole(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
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

/// The ray caster's uniforms for `view` as frame `frame` (an interactive frame's: the caller sets `still`),
/// with the level-of-detail rule and the noise constants exactly as the CPU caster derives them.
/// `FrameUniforms::shading`: the shading model's code in the WGSL (`SHADING_*` in the prelude).
pub(crate) fn shading_code(shading: Shading) -> u32 {
    match shading {
        Shading::None => 0,
        Shading::Phong => 1,
        Shading::Scatter => 2,
    }
}

pub(super) fn frame_uniforms(
    view: &View,
    info: &VolumeInfo,
    layout: &PoolLayout,
    frame: u32,
) -> Result<FrameUniforms, GpuError> {
    let rays = view.camera.rays(view.width, view.height)?;
    let tree = info.tree;
    // The one level-of-detail rule, as the CPU caster uses it.
    let lod = Lod::new(info, &view.settings, &rays);
    let amplify = AmplifyConstants::new(&view.settings.amplify, &tree);
    let light = LightConstants::new(&view.settings.lighting);
    let v4 = |v: Vec3| [v.x, v.y, v.z, 0.0];
    let extent = layout.texture_extent();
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
        light_direction: {
            let [x, y, z, _] = v4(light.direction);
            [x, y, z, light.cone_spread]
        },
        light_radiance: v4(light.radiance),
        light_params: [
            light.ambient,
            light.phase_g,
            light.emission,
            if light.shadows { 1.0 } else { 0.0 },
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
        edge: layout.brick_edge,
        tile_nodes: layout.tile_nodes,
        slot_grid_x: layout.slot_grid[0],
        slot_grid_y: layout.slot_grid[1],
        shading: shading_code(view.settings.shading),
        still: 0,
        first_slot_base: layout.tiles,
        first_node_base: layout.tiles + layout.slots(),
        level_cap: lod.cap,
        amplify_amplitude: amplify.amplitude,
        amplify_bound: amplify.bound,
        amplify_octaves: amplify.octaves,
        amplify_cells: amplify.cells,
        cells_per_axis: gigavox::brick::cells_per_axis(tree.brick_size) as u32,
        cells_per_brick: layout.cells_per_brick() as u32,
        // GpuBackend::new checked the node count against the 32-bit index.
        cell_base: cell_base(layout) as u32,
        pad1: 0,
        lens_x: view.settings.lens[0],
        lens_y: view.settings.lens[1],
        focus: lod.focus,
        coc_scale: lod.coc_scale,
        level_step,
    })
}
