// The transfer function's pre-integrated tables (gigavox::render::transfer::TfTables) and the window that
// maps data values onto them.

struct Segment {
    rgb: vec3<f32>,
    alpha: f32,
}

fn apply_window(v: f32) -> f32 {
    return clamp(v * frame.window_scale + frame.window_offset, 0.0, 1.0);
}

fn lerp_table(base: u32, x: f32) -> vec4<f32> {
    let p = clamp(x, 0.0, 1.0) * f32(TABLE_SIZE - 1u);
    let i = min(u32(p), TABLE_SIZE - 2u);
    let f = p - f32(i);
    let a = tf[base + i];
    let b = tf[base + i + 1u];
    return a + (b - a) * f;
}

fn point_at(x: f32) -> vec4<f32> {
    return lerp_table(0u, x);
}

fn integral_at(x: f32) -> vec4<f32> {
    return lerp_table(TABLE_SIZE, x);
}

// TfTables::segment: the pre-integrated segment from x_f to x_b over `length`.
fn segment(x_f: f32, i_f: vec4<f32>, x_b: f32, i_b: vec4<f32>, length: f32) -> Segment {
    let dx = x_b - x_f;
    // Below half a table cell the difference quotient is noise: use the point value at the midpoint.
    if abs(dx) < 0.5 / f32(TABLE_SIZE - 1u) {
        let p = point_at(0.5 * (x_f + x_b));
        return Segment(p.xyz, 1.0 - exp(-p.w * length));
    }
    let d = i_b - i_f;
    let tau = max(length * d.w / dx, 0.0);
    let alpha = 1.0 - exp(-tau);
    if abs(d.w) <= F32_MIN_POSITIVE {
        return Segment(vec3<f32>(0.0), 0.0);
    }
    let inv = 1.0 / d.w;
    return Segment(clamp(d.xyz * inv, vec3<f32>(0.0), vec3<f32>(1.0)), alpha);
}

// TfTables::is_transparent: σ is zero over [x_lo, x_hi] to table resolution.
fn is_transparent(x_lo: f32, x_hi: f32) -> bool {
    let last = f32(TABLE_SIZE - 1u);
    let lo = min(u32(floor(clamp(x_lo, 0.0, 1.0) * last)), TABLE_SIZE - 1u);
    let hi = min(u32(ceil(clamp(x_hi, 0.0, 1.0) * last)), TABLE_SIZE - 1u);
    return tf[TABLE_SIZE + hi].w <= tf[TABLE_SIZE + lo].w && tf[lo].w <= 0.0 && tf[hi].w <= 0.0;
}

// The CPU's Window::range (gigavox render/transfer.rs): a packed value range (min | max << 16, unorm16 each;
// of a node or a macro cell) in transfer-function coordinates. The CPU caster tests macro cells as table
// entries converted once per slot and render instead (render/cell_entries.rs), which decides the same.
fn windowed_range(packed: u32) -> vec2<f32> {
    return vec2<f32>(apply_window(f32(packed & 0xFFFFu) / 65535.0), apply_window(f32(packed >> 16u) / 65535.0));
}
