// Noise detail past the finest level: gigavox::render::amplify, function for function.

// amplify::pcg3d (Jarzynski & Olano 2020), the x word only.
fn pcg3d(v_in: vec3<u32>) -> u32 {
    var v = v_in * 1664525u + vec3<u32>(1013904223u);
    v.x = v.x + v.y * v.z;
    v.y = v.y + v.z * v.x;
    v.z = v.z + v.x * v.y;
    v = v ^ (v >> vec3<u32>(16u));
    return v.x + v.y * v.z;
}

fn amplify_lerp(a: f32, b: f32, t: f32) -> f32 {
    return a + (b - a) * t;
}

fn amplify_fade(t: f32) -> f32 {
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
}

// amplify::gradient: Perlin's improved-noise gradient set.
fn amplify_gradient(hash: u32, d: vec3<f32>) -> f32 {
    let h = hash & 15u;
    var u = d.y;
    if h < 8u {
        u = d.x;
    }
    var v = d.z;
    if h < 4u {
        v = d.y;
    } else if h == 12u || h == 14u {
        v = d.x;
    }
    if (h & 1u) != 0u {
        u = -u;
    }
    if (h & 2u) != 0u {
        v = -v;
    }
    return u + v;
}

fn perlin_corner(corner: vec3<u32>, f: vec3<f32>, d: vec3<u32>) -> f32 {
    return amplify_gradient(pcg3d(corner + d), f - vec3<f32>(d));
}

// amplify::perlin.
fn perlin(corner_in: vec3<u32>, f: vec3<f32>, seed: u32) -> f32 {
    let u = vec3<f32>(amplify_fade(f.x), amplify_fade(f.y), amplify_fade(f.z));
    let corner = vec3<u32>(corner_in.x, corner_in.y, corner_in.z + seed);
    let x00 = amplify_lerp(perlin_corner(corner, f, vec3<u32>(0u, 0u, 0u)), perlin_corner(corner, f, vec3<u32>(1u, 0u, 0u)), u.x);
    let x10 = amplify_lerp(perlin_corner(corner, f, vec3<u32>(0u, 1u, 0u)), perlin_corner(corner, f, vec3<u32>(1u, 1u, 0u)), u.x);
    let x01 = amplify_lerp(perlin_corner(corner, f, vec3<u32>(0u, 0u, 1u)), perlin_corner(corner, f, vec3<u32>(1u, 0u, 1u)), u.x);
    let x11 = amplify_lerp(perlin_corner(corner, f, vec3<u32>(0u, 1u, 1u)), perlin_corner(corner, f, vec3<u32>(1u, 1u, 1u)), u.x);
    let y0 = amplify_lerp(x00, x10, u.y);
    let y1 = amplify_lerp(x01, x11, u.y);
    return clamp(amplify_lerp(y0, y1, u.z), -1.0, 1.0);
}

// AmplifyConstants::active.
fn amplify_active(node_level: u32, level: f32) -> bool {
    return frame.amplify_octaves > 0u && node_level == frame.finest && level > f32(frame.finest);
}

// AmplifyConstants::apply: x plus the noise octaves the level asks for, at brick coordinates c of the
// finest-level node at integer coordinates `node`.
fn amplify_apply(x: f32, c: vec3<f32>, node: vec3<u32>, level: f32) -> f32 {
    let over = level - f32(frame.finest);
    let m = 4.0 * x * (1.0 - x);
    if frame.amplify_octaves == 0u || over <= 0.0 || m <= 0.0 {
        return x;
    }
    let local = c - vec3<f32>(1.0);
    var sum = 0.0;
    var amplitude = frame.amplify_amplitude;
    var cells = frame.amplify_cells;
    for (var k = 0u; k < frame.amplify_octaves; k = k + 1u) {
        let w = clamp(over - f32(k), 0.0, 1.0);
        if w <= 0.0 {
            break;
        }
        let g = local * (f32(cells) / frame.brick_size);
        let i = floor(g);
        let f = g - i;
        let corner = node * cells + bitcast<vec3<u32>>(vec3<i32>(i));
        sum = sum + w * amplitude * perlin(corner, f, k * AMPLIFY_OCTAVE_SEED);
        amplitude = amplitude * AMPLIFY_GAIN;
        cells = cells * frame.n;
    }
    return clamp(x + m * sum, 0.0, 1.0);
}

// AmplifyConstants::widen: a range of windowed values widened by the most the noise can change them.
fn amplify_widen(x_lo: f32, x_hi: f32) -> vec2<f32> {
    var m = max(4.0 * x_lo * (1.0 - x_lo), 4.0 * x_hi * (1.0 - x_hi));
    if x_lo <= 0.5 && 0.5 <= x_hi {
        m = 1.0;
    }
    let d = frame.amplify_bound * m;
    return vec2<f32>(x_lo - d, x_hi + d);
}
