// What a ray accumulates, front to back (the CPU's render/caster/composite.rs): premultiplied colour,
// transmittance and depth (Accum), everything it carries from sample to sample while marching (March),
// and its RayState between the passes of a still.

struct Accum {
    colour: vec3<f32>,
    transmittance: f32,
    depth: f32,
    has_depth: bool,
}

// `acc` with a segment ending at t composited behind it. (By value: naga's SPIR-V writer does not take a
// pointer to a member of a pointer parameter, which `&(*m).acc` would be.)
fn composite(acc_in: Accum, seg: Segment, t: f32) -> Accum {
    var acc = acc_in;
    if seg.alpha > 0.0 {
        acc.colour = acc.colour + seg.rgb * (acc.transmittance * seg.alpha);
        acc.transmittance = acc.transmittance * (1.0 - seg.alpha);
        if !acc.has_depth && 1.0 - acc.transmittance >= frame.depth_opacity {
            acc.depth = t;
            acc.has_depth = true;
        }
    }
    return acc;
}

fn write_pixel(pixel: u32, acc: Accum) {
    let tr = acc.transmittance;
    let bg = frame.background;
    // Premultiplied "over" the background.
    out_rgba[pixel] = vec4<f32>(acc.colour + tr * bg.xyz, (1.0 - tr) + tr * bg.w);
    out_depth[pixel] = acc.depth;
}

// A ray while it marches (the CPU's Marching).
struct March {
    acc: Accum,
    t: f32,
    // The previous sample: whether there is one, where, its coordinate and integral entry, and whether
    // x_prev stands in for an unknown value (the end of a skipped transparent node).
    has_prev: bool,
    t_prev: f32,
    x_prev: f32,
    i_prev: vec4<f32>,
    prev_estimated: bool,
    // The previous sample may be transparent (σ = 0): only then can a transparent macro cell be skipped.
    prev_transparent: bool,
    // The data region the ray just left, whose brick border still covers the next half voxel: its bricks,
    // or (has_border) the value they gave where the ray stopped in an earlier pass.
    last_fine: BrickRef,
    last_coarse: BrickRef,
    has_border: bool,
    border_x: f32,
    // Samples taken, loop iterations left (see MAX_RAY_ITERATIONS), and whether the ray became opaque.
    samples: u32,
    budget: u32,
    finished: bool,
}

// A ray starting at the volume entry t_near.
fn march_start(t_near: f32) -> March {
    return March(
        Accum(vec3<f32>(0.0), 1.0, NO_DEPTH, false),
        t_near,
        false, 0.0, 0.0, vec4<f32>(0.0), false, true,
        no_brick(), no_brick(), false, 0.0,
        0u, MAX_RAY_ITERATIONS, false,
    );
}

fn accum_of(state: RayState) -> Accum {
    return Accum(state.colour, state.transmittance, state.depth, (state.flags & RAY_HAS_DEPTH) != 0u);
}

// A stopped ray of a still taken up where it stopped.
fn march_resumed(state: RayState) -> March {
    var m = march_start(state.t);
    m.acc = accum_of(state);
    m.has_prev = (state.flags & RAY_HAS_PREV) != 0u;
    m.t_prev = state.t_prev;
    m.x_prev = state.x_prev;
    m.i_prev = state.i_prev;
    m.prev_estimated = (state.flags & RAY_PREV_ESTIMATED) != 0u;
    m.prev_transparent = (state.flags & RAY_PREV_TRANSPARENT) != 0u;
    m.has_border = (state.flags & RAY_HAS_BORDER) != 0u;
    m.border_x = state.border_x;
    return m;
}

// Keeps a still's ray for the next pass: stopped, or done.
fn save_ray(pixel: u32, m: March, stopped: bool) {
    var flags = 0u;
    flags |= select(0u, RAY_HAS_DEPTH, m.acc.has_depth);
    flags |= select(0u, RAY_HAS_PREV, m.has_prev);
    flags |= select(0u, RAY_PREV_ESTIMATED, m.prev_estimated);
    flags |= select(0u, RAY_PREV_TRANSPARENT, m.prev_transparent);
    var status = RAY_DONE;
    if stopped {
        status = RAY_STOPPED;
        flags |= select(0u, RAY_HAS_BORDER, m.has_border);
        tally(STAT_STOPPED, 1u);
    }
    rays[pixel] = RayState(m.acc.colour, m.acc.transmittance, m.i_prev, status, m.t, m.acc.depth, flags, m.t_prev, m.x_prev, m.border_x, 0u);
}
