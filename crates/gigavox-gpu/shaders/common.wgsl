// Structs shared by the host and the shaders. Their byte layout is checked against the Rust `#[repr(C)]`
// structs of the same names (src/uniforms.rs) by tests/layout.rs, member by member, with naga.
// Every stage is compiled as: generated prelude (constants) + this file + the stage's own file.

// Per-frame constants of the ray caster (`FrameUniforms`). Vectors are vec4 so that the WGSL uniform
// layout (16-byte aligned vec3/vec4) and the Rust layout agree without hidden padding.
struct FrameUniforms {
    eye: vec4<f32>,
    forward: vec4<f32>,
    right: vec4<f32>,
    up: vec4<f32>,
    // World-space upper corner of the real volume (dims · spacing).
    world_hi: vec4<f32>,
    // World → tree space scale per axis.
    tree_from_world: vec4<f32>,
    // Brick-space gradient → world-space gradient direction.
    gradient_scale: vec4<f32>,
    // Premultiplied RGBA behind the volume.
    background: vec4<f32>,
    // 1 / brick-pool texture extent in texels, per axis.
    inv_texture_extent: vec4<f32>,
    // The scattering model's light (light::LightConstants): xyz the unit direction towards it, w the
    // shadow cone's spread (its diameter grows by w per unit of distance).
    light_direction: vec4<f32>,
    // rgb the light's radiance; w unused.
    light_radiance: vec4<f32>,
    // ambient, phase g, emission, and 1 if shadows are traced (0 if not).
    light_params: vec4<f32>,
    half_width: f32,
    half_height: f32,
    cone_slope: f32,
    cone_base: f32,
    // Lod::level_offset and 1/ln N: lod_level(t) = level_offset − ln(cone(t))·inv_ln_n.
    level_offset: f32,
    inv_ln_n: f32,
    brick_size: f32,
    // Where in its pixel each ray starts (RenderSettings::subpixel).
    subpixel_x: f32,
    subpixel_y: f32,
    window_scale: f32,
    window_offset: f32,
    termination_opacity: f32,
    depth_opacity: f32,
    width: u32,
    height: u32,
    frame: u32,
    orthographic: u32,
    n: u32,
    finest: u32,
    edge: u32,
    tile_nodes: u32,
    slot_grid_x: u32,
    slot_grid_y: u32,
    // SHADING_NONE, SHADING_PHONG or SHADING_SCATTER.
    shading: u32,
    // 1 in a still pass (resumable rays), 0 in an interactive frame.
    still: u32,
    // Where the slots' and nodes' records start in a still's first-pixel buffer (tiles' at 0).
    first_slot_base: u32,
    first_node_base: u32,
    // Lod::cap: lod_level never exceeds it (past `finest` with amplification).
    level_cap: u32,
    // amplify::AmplifyConstants (amplify_octaves = 0: off); finest, n and brick_size are above.
    amplify_amplitude: f32,
    amplify_bound: f32,
    amplify_octaves: u32,
    amplify_cells: u32,
    // Macro cells per brick axis and per brick (brick::cells_per_axis, PoolLayout::cells_per_brick):
    // slot s's cell ranges are cell_ranges[s · cells_per_brick ..][..cells_per_brick], x fastest.
    cells_per_axis: u32,
    cells_per_brick: u32,
    // The word of `ranges` where the macro-cell ranges begin (after the node ranges).
    cell_base: u32,
    pad1: u32,
    // Depth of field (gigavox::render::lens): where on the lens the rays start (RenderSettings::lens,
    // world units along right and up), the focus distance and Lod::coc_scale (0: the pinhole).
    lens_x: f32,
    lens_y: f32,
    focus: f32,
    coc_scale: f32,
    // World step length per level, four levels per vec4.
    level_step: array<vec4<f32>, LEVEL_STEP_VEC4S>,
}

// One ray of a still between passes (`RayState`; the CPU caster's RayState). status: RAY_FRESH (not cast
// yet; a zeroed buffer), RAY_STOPPED (at t, for data not resident), RAY_DONE (its pixel is final). flags:
// RAY_HAS_DEPTH, RAY_HAS_PREV, RAY_PREV_ESTIMATED, RAY_HAS_BORDER (border_x is valid), RAY_PREV_TRANSPARENT
// (the previous sample absorbs nothing: the next may skip transparent macro cells).
struct RayState {
    colour: vec3<f32>,
    transmittance: f32,
    i_prev: vec4<f32>,
    status: u32,
    t: f32,
    depth: f32,
    flags: u32,
    t_prev: f32,
    x_prev: f32,
    border_x: f32,
    pad0: u32,
}

// One gather of a still's feedback order (`GatherParams`, gather.wgsl).
struct GatherParams {
    count_index: u32,
    shift: u32,
    first_offset: u32,
    key_offset: u32,
}

// Parameters of one dispatch of the compaction stages (`ScanParams`).
struct ScanParams {
    // Elements this dispatch covers (at the first level and in the scatter: chunks of SCAN_CHUNK source
    // elements).
    count: u32,
    // 1: the elements are the numbers of source elements in each chunk that satisfy the predicate; 0: they
    // are scratch[in_offset + i].
    from_source: u32,
    predicate: u32,
    in_offset: u32,
    out_offset: u32,
    // Scan: where the block totals go. Scatter: the index of the total count.
    sums_offset: u32,
    // Length of the source array.
    source_len: u32,
    pad1: u32,
}

// The key of PREDICATE_EQUALS_KEY (the frame number), written once per frame (`CompactKey`).
struct CompactKey {
    key: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

// Linear index of a workgroup in a 2D dispatch grid: large arrays need more than the 65535 workgroups one
// dimension allows, so the host spreads them over x and y.
fn workgroup_linear(wid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return wid.y * nwg.x + wid.x;
}

fn predicate_holds(predicate: u32, value: u32, key: u32) -> bool {
    if predicate == PREDICATE_EQUALS_KEY {
        return value == key;
    }
    return value != 0u;
}
