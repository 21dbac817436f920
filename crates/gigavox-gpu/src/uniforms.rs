//! Host mirrors of the structs in `shaders/common.wgsl`. Each is `#[repr(C)]` and `Pod`; the
//! `gpu_struct!` macro also records every field's name and byte offset, which `tests/layout.rs` compares
//! with the offsets naga computes for the WGSL struct of the same name.

use bytemuck::{Pod, Zeroable};

use crate::shaders::LEVEL_STEP_VEC4S;

/// Defines a `#[repr(C)]` Pod struct and its `FIELD_OFFSETS` table from one list of fields.
macro_rules! gpu_struct {
    ($(#[$meta:meta])* pub struct $name:ident { $($(#[$fmeta:meta])* pub $field:ident : $ty:ty),* $(,)? }) => {
        $(#[$meta])*
        #[repr(C)]
        #[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
        pub struct $name {
            $($(#[$fmeta])* pub $field: $ty),*
        }

        impl $name {
            /// `(name, byte offset)` of every field, in declaration order.
            pub const FIELD_OFFSETS: &'static [(&'static str, usize)] =
                &[$((stringify!($field), std::mem::offset_of!($name, $field))),*];
        }
    };
}

gpu_struct! {
    /// Per-frame constants of the ray caster (WGSL `FrameUniforms`); the level-of-detail ones are
    /// `gigavox::render::lod::Lod`'s, the rest as in the CPU caster's `FrameConstants`.
    pub struct FrameUniforms {
        pub eye: [f32; 4],
        pub forward: [f32; 4],
        pub right: [f32; 4],
        pub up: [f32; 4],
        pub world_hi: [f32; 4],
        pub tree_from_world: [f32; 4],
        pub gradient_scale: [f32; 4],
        pub background: [f32; 4],
        pub inv_texture_extent: [f32; 4],
        pub light_direction: [f32; 4],
        pub light_radiance: [f32; 4],
        pub light_params: [f32; 4],
        pub half_width: f32,
        pub half_height: f32,
        pub cone_slope: f32,
        pub cone_base: f32,
        pub level_offset: f32,
        pub inv_ln_n: f32,
        pub brick_size: f32,
        pub subpixel_x: f32,
        pub subpixel_y: f32,
        pub window_scale: f32,
        pub window_offset: f32,
        pub termination_opacity: f32,
        pub depth_opacity: f32,
        pub width: u32,
        pub height: u32,
        pub frame: u32,
        pub orthographic: u32,
        pub n: u32,
        pub finest: u32,
        pub edge: u32,
        pub tile_nodes: u32,
        pub slot_grid_x: u32,
        pub slot_grid_y: u32,
        pub shading: u32,
        /// 1 in a still pass: rays resume from and save to their `RayState` and stop at data not resident.
        pub still: u32,
        /// Where the slots' and the nodes' first-pixel records start in the still's first-pixel buffer
        /// (the tiles' start at 0).
        pub first_slot_base: u32,
        pub first_node_base: u32,
        /// `Lod::cap`: the level `λ` never exceeds (past `finest` with amplification).
        pub level_cap: u32,
        /// `gigavox::render::amplify::AmplifyConstants`, field for field (no octaves when off).
        pub amplify_amplitude: f32,
        pub amplify_bound: f32,
        pub amplify_octaves: u32,
        pub amplify_cells: u32,
        /// Macro cells per brick axis and per brick (`gigavox::brick::cells_per_axis`,
        /// `PoolLayout::cells_per_brick`): slot `s`'s cell ranges start at word `s · cells_per_brick`.
        pub cells_per_axis: u32,
        pub cells_per_brick: u32,
        /// The word of the range buffer where the macro-cell ranges begin (after the node ranges).
        pub cell_base: u32,
        /// Keeps `level_step` at a multiple of 16 bytes, where WGSL puts an array of vec4.
        pub pad1: u32,
        /// Depth of field: `RenderSettings::lens` (world units along `right` and `up`), the focus distance
        /// and `Lod::coc_scale` (0: the pinhole camera).
        pub lens_x: f32,
        pub lens_y: f32,
        pub focus: f32,
        pub coc_scale: f32,
        pub level_step: [[f32; 4]; LEVEL_STEP_VEC4S],
    }
}

gpu_struct! {
    /// Parameters of one compaction dispatch (WGSL `ScanParams`).
    pub struct ScanParams {
        pub count: u32,
        pub from_source: u32,
        pub predicate: u32,
        pub in_offset: u32,
        pub out_offset: u32,
        pub sums_offset: u32,
        pub source_len: u32,
        pub pad1: u32,
    }
}

gpu_struct! {
    /// The key of `PREDICATE_EQUALS_KEY` (WGSL `CompactKey`).
    pub struct CompactKey {
        pub key: u32,
        pub pad0: u32,
        pub pad1: u32,
        pub pad2: u32,
    }
}

gpu_struct! {
    /// One ray of a still between passes (WGSL `RayState`), the CPU caster's `RayState`: everything the
    /// march carries from one sample to the next. Only the device reads and writes it; the host allocates
    /// it zeroed (all rays `RAY_FRESH`) and clears it to restart a still.
    pub struct RayState {
        pub colour: [f32; 3],
        pub transmittance: f32,
        /// The previous sample's transfer-function integral entry.
        pub i_prev: [f32; 4],
        pub status: u32,
        pub t: f32,
        pub depth: f32,
        pub flags: u32,
        pub t_prev: f32,
        pub x_prev: f32,
        pub border_x: f32,
        pub pad0: u32,
    }
}

gpu_struct! {
    /// One gather of a still's feedback order (WGSL `GatherParams`, shaders/gather.wgsl).
    pub struct GatherParams {
        /// Word index of the list's count in the compaction's scratch buffer.
        pub count_index: u32,
        /// List entries hold the element index above this many bits (requests: REQUEST_FLAG_BITS).
        pub shift: u32,
        /// Where this list's records start in the first-pixel buffer, and its keys in the key buffer.
        pub first_offset: u32,
        pub key_offset: u32,
    }
}
