// The ray caster: one invocation per pixel, a port of gigavox's CPU caster (render/caster/), which is
// the oracle it is tested against. Per ray: clip to the volume's box; march sample positions; at each new
// node, kd-restart from the root down to the level the pixel's cone wants (or as far as the resident tree
// goes, requesting what is missing); integrate uniform regions in one segment; march data nodes with
// pre-integrated segments, blending with the parent brick, jumping over runs of transparent macro cells
// (skip_transparent_cells, the CPU's skip_transparent_cells); stop at the termination
// opacity.
//
// Feedback: every tile and brick slot a ray uses is stamped with the frame number, and every node it missed
// gets request bits (REQUEST_SUBDIVIDE, REQUEST_BRICK) — the inputs of the compaction stages.
//
// Two kinds of pass, as on the CPU (caster/mod.rs, `Mode`): an interactive frame (frame.still == 0) casts every
// ray from the eye and samples the finest resident ancestor where data is missing. A still pass
// (frame.still == 1) continues each ray from its RayState: a ray stops before sampling anything at the
// first descent whose data is not all resident (all_resident, the CPU's all_resident),
// saves its state and resumes there in the next pass; it never samples coarser stand-ins, so a converged
// still performs exactly the operations of one uninterrupted ray over resident data. Only a stopping ray
// stamps (its path tiles and located bricks, stamp_stop); finished rays are skipped and stamp nothing.
//
// The stage is this file (bindings and the entry point) followed by one file per step, with the names of
// the CPU caster's modules: march, descend, segment, sample, skip, composite, feedback; and the rules they
// share with the core, function for function: camera, lod, amplify, transfer, shading
// (gigavox-gpu/src/shaders.rs lists them).

@group(0) @binding(0) var<uniform> frame: FrameUniforms;
// Node words exactly as gigavox::node::Node: x = word 0 (child tile, terminal, constant), y = word 1.
@group(0) @binding(1) var<storage, read> nodes: array<vec2<u32>>;
// Node range words: min | max << 16, unorm16 each.
@group(0) @binding(2) var<storage, read> ranges: array<u32>;
@group(0) @binding(3) var bricks: texture_3d<f32>;
@group(0) @binding(4) var brick_sampler: sampler;
// Transfer-function tables: [0, TABLE_SIZE) point values (c, σ), [TABLE_SIZE, 2·TABLE_SIZE) integrals (K, S).
@group(0) @binding(5) var<storage, read> tf: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> tile_used: array<atomic<u32>>;
@group(0) @binding(7) var<storage, read_write> slot_used: array<atomic<u32>>;
@group(0) @binding(8) var<storage, read_write> request_flags: array<atomic<u32>>;
@group(0) @binding(9) var<storage, read_write> out_rgba: array<vec4<f32>>;
// World distance at which the ray reached depth_opacity, or NO_DEPTH.
@group(0) @binding(10) var<storage, read_write> out_depth: array<f32>;
// The bricks' normals (gigavox::brick::normals), Rgba8Snorm, at the same texel addresses as the values:
// normal i of a slot sits at brick coordinate i + 1 (the dual grid of voxel corners).
@group(0) @binding(12) var normals: texture_3d<f32>;
// One RayState per pixel, kept across the passes of a still (a dummy of one element in interactive frames,
// which never touch it).
@group(0) @binding(13) var<storage, read_write> rays: array<RayState>;
// A still's feedback order: per tile, slot and node (sections at 0, frame.first_slot_base and
// frame.first_node_base) the smallest pixel index whose stopped ray needed it this pass, NO_PIXEL where
// none (gather.wgsl reads and resets the entries it lists). The host sorts the compacted lists by it:
// they then come in ray order, as the CPU lists them, which the cache manager's progress under tiny pools
// relies on (gigavox::pool::Feedback). Interactive frames never touch these sections.
// Its last STATS_LEN words are the frame's counters (STAT_*), summed per workgroup, in every frame: they
// share the binding because WebGPU adapters allow as few as 10 storage buffers per stage.
@group(0) @binding(14) var<storage, read_write> first_pixel: array<atomic<u32>>;
// Macro-cell value ranges of each slot's brick (gigavox::brick::cell_ranges, packed like node ranges),
// frame.cells_per_brick words per slot, written with the brick: slot s's cell k (x fastest) is word
// frame.cell_base + s · cells_per_brick + k of `ranges` (after the node ranges: one binding, for WebGPU's
// storage-buffer limit). Every sample a ray takes inside cell k lies in its range. A uniform, not an
// override: one pipeline serves every pool layout, so a driver compiles the ray caster once (lavapipe
// takes ~15 s) and its shader cache serves every volume after that.

// The pixel of this invocation's ray, for the first-pixel records.
var<private> ray_pixel: u32;

// Where the frame's counters are summed (the last STATS_LEN words of first_pixel): true, per workgroup
// first, so that the global atomics see one add per workgroup (GPUs); false, straight into the global
// counters, for CPU implementations, which compile a shader with workgroup barriers into coroutines
// (lavapipe: 19% of a frame). See `RaycastVariant`.
override WORKGROUP_COUNTERS: bool;

var<workgroup> wg_stats: array<atomic<u32>, STATS_LEN>;

// Adds v to counter `stat`.
fn tally(stat: u32, v: u32) {
    if WORKGROUP_COUNTERS {
        atomicAdd(&wg_stats[stat], v);
    } else {
        atomicAdd(&first_pixel[arrayLength(&first_pixel) - STATS_LEN + stat], v);
    }
}

@compute @workgroup_size(RAYCAST_WORKGROUP_X, RAYCAST_WORKGROUP_Y)
fn main(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    if WORKGROUP_COUNTERS {
        for (var i = lid; i < STATS_LEN; i = i + RAYCAST_INVOCATIONS) {
            atomicStore(&wg_stats[i], 0u);
        }
        workgroupBarrier();
    }
    // Invocations past the image edge skip the ray but not the barriers below: every invocation of the
    // workgroup must reach them.
    if gid.x < frame.width && gid.y < frame.height {
        cast_ray(gid.x, gid.y);
    }
    if WORKGROUP_COUNTERS {
        workgroupBarrier();
        for (var i = lid; i < STATS_LEN; i = i + RAYCAST_INVOCATIONS) {
            let v = atomicLoad(&wg_stats[i]);
            if v != 0u {
                atomicAdd(&first_pixel[arrayLength(&first_pixel) - STATS_LEN + i], v);
            }
        }
    }
}

