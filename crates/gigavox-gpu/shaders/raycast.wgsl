// The ray caster: one invocation per pixel, a port of gigavox's CPU caster (render/caster.rs), which is
// the oracle it is tested against. Per ray: clip to the volume's box; march sample positions; at each new
// node, kd-restart from the root down to the level the pixel's cone wants (or as far as the resident tree
// goes, requesting what is missing); integrate uniform regions in one segment; march data nodes with
// pre-integrated segments, blending with the parent brick, jumping over runs of transparent macro cells
// (skip_transparent_cells, the CPU's FrameConstants::skip_transparent_cells); stop at the termination
// opacity.
//
// Feedback: every tile and brick slot a ray uses is stamped with the frame number, and every node it missed
// gets request bits (REQUEST_SUBDIVIDE, REQUEST_BRICK) — the inputs of the compaction stages.
//
// Two kinds of pass, as on the CPU (caster.rs, `Mode`): an interactive frame (frame.still == 0) casts every
// ray from the eye and samples the finest resident ancestor where data is missing. A still pass
// (frame.still == 1) continues each ray from its RayState: a ray stops before sampling anything at the
// first descent whose data is not all resident (all_resident, the CPU's FrameConstants::all_resident),
// saves its state and resumes there in the next pass; it never samples coarser stand-ins, so a converged
// still performs exactly the operations of one uninterrupted ray over resident data. Only a stopping ray
// stamps (its path tiles and located bricks, stamp_stop); finished rays are skipped and stamp nothing.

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
// CELL_BASE + s · cells_per_brick + k of `ranges` (after the node ranges: one binding, for WebGPU's
// storage-buffer limit). Every sample a ray takes inside cell k lies in its range.
override CELL_BASE: u32;

// The pixel of this invocation's ray, for the first-pixel records.
var<private> ray_pixel: u32;

// Counters are summed per workgroup first, so the global atomics see one add per workgroup.
var<workgroup> wg_stats: array<atomic<u32>, STATS_LEN>;

const LOCATED_NOTHING: u32 = 0u;
const LOCATED_UNIFORM: u32 = 1u;
const LOCATED_DATA: u32 = 2u;

struct Ray {
    origin: vec3<f32>,
    direction: vec3<f32>,
}

struct BrickRef {
    // Texel coordinates of the slot's first voxel in the brick-pool texture.
    origin: vec3<f32>,
    // Slot index, for the usage stamp.
    slot: u32,
    // Tree-space box of the brick's node.
    lo: vec3<f32>,
    inv_size: f32,
    level: u32,
    valid: bool,
    // Integer coordinates of the node within its level (the noise lattice's address).
    node: vec3<u32>,
}

struct Descent {
    kind: u32,
    // LOCATED_UNIFORM: the region's transfer-function coordinate, and whether the field is x throughout
    // (a constant node) or x stands in for a transparent data node's values (exact = false).
    x: f32,
    exact: bool,
    fine: BrickRef,
    coarse: BrickRef,
    // Tree-space box of the deepest node reached.
    lo: vec3<f32>,
    size: f32,
    // Level of the deepest node reached (the length of its path below the root).
    level: u32,
    // The descent reached the node the level of detail wants (or a terminal, constant or transparent node
    // above it) and that node's own brick: nothing coarser stands in.
    complete: bool,
    // The deepest node's parent, and whether that has a brick.
    has_parent: bool,
    parent_index: u32,
    parent_has_brick: bool,
}

struct Segment {
    rgb: vec3<f32>,
    alpha: f32,
}

struct Accum {
    colour: vec3<f32>,
    transmittance: f32,
    depth: f32,
    has_depth: bool,
}

fn no_brick() -> BrickRef {
    return BrickRef(vec3<f32>(0.0), 0u, vec3<f32>(0.0), 0.0, 0u, false, vec3<u32>(0u));
}

fn level_step(level: u32) -> f32 {
    return frame.level_step[level / 4u][level % 4u];
}

// 1/d with zero components replaced by a huge finite value: WGSL does not guarantee IEEE infinities, and
// a huge value never bounds an entry or exit distance, as ±∞ does on the CPU.
fn safe_recip(d: vec3<f32>) -> vec3<f32> {
    let big = vec3<f32>(HUGE_RECIPROCAL);
    return select(vec3<f32>(1.0) / d, big, d == vec3<f32>(0.0));
}

fn camera_ray(px: u32, py: u32) -> Ray {
    let sx = (2.0 * (f32(px) + frame.subpixel_x) / f32(frame.width) - 1.0) * frame.half_width;
    let sy = (1.0 - 2.0 * (f32(py) + frame.subpixel_y) / f32(frame.height)) * frame.half_height;
    if frame.orthographic != 0u {
        return Ray(frame.eye.xyz + frame.right.xyz * sx + frame.up.xyz * sy, frame.forward.xyz);
    }
    return Ray(frame.eye.xyz, normalize(frame.forward.xyz + frame.right.xyz * sx + frame.up.xyz * sy));
}

fn cone(t: f32) -> f32 {
    return frame.cone_base + frame.cone_slope * t;
}

// The level-of-detail rule of gigavox::render::lod, function for function.

// lod::Lod::level: the continuous level at distance t.
fn lod_level(t: f32) -> f32 {
    let c = cone(t);
    if c <= 0.0 {
        return f32(frame.level_cap);
    }
    return min(frame.level_offset - log(c) * frame.inv_ln_n, f32(frame.level_cap));
}

// lod::target_of.
fn lod_target_of(level: f32) -> u32 {
    return u32(ceil(max(level, 0.0)));
}

// lod::Lod::target_level.
fn lod_target_level(t: f32) -> u32 {
    return lod_target_of(lod_level(t));
}

// lod::LodLine: the level along a ray inside one node, a + b·t.
struct LodLine {
    a: f32,
    b: f32,
}

// lod::Lod::line: the chord of lod_level over [t_entry, t_exit].
fn lod_line(t_entry: f32, t_exit: f32) -> LodLine {
    let l0 = lod_level(t_entry);
    let l1 = lod_level(t_exit);
    let span = t_exit - t_entry;
    if span > 0.0 && span < HUGE_RECIPROCAL {
        let b = (l1 - l0) / span;
        return LodLine(l0 - b * t_entry, b);
    }
    return LodLine(l0, 0.0);
}

fn lod_line_level(line: LodLine, t: f32) -> f32 {
    return line.a + line.b * t;
}

// lod::fine_weight.
fn lod_fine_weight(level: f32, fine_level: u32) -> f32 {
    return clamp(level - (f32(fine_level) - 1.0), 0.0, 1.0);
}

// lod::Lod::march_step: the step inside a data node of node_level entered at continuous level `level`.
fn lod_march_step(node_level: u32, level: f32) -> f32 {
    if node_level == frame.finest && level > f32(frame.finest) {
        return level_step(min(lod_target_of(level), frame.level_cap));
    }
    return level_step(node_level);
}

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

// The first sample after a region ending at `exit` entered at `t`, on the step grid (from the volume entry
// t_near) of the level wanted at `exit`; see the CPU caster for why the grids nest.
fn next_sample_after(exit: f32, t: f32, t_near: f32) -> f32 {
    let step = level_step(lod_target_level(exit));
    let k = floor((exit - t_near) / step + 1e-4) + 1.0;
    return max(t_near + k * step, t + step);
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

fn phong(rgb: vec3<f32>, gradient: vec3<f32>, view_dir: vec3<f32>) -> vec3<f32> {
    let len2 = dot(gradient, gradient);
    if len2 < MIN_GRADIENT_SQUARED {
        return rgb;
    }
    let cos_angle = abs(dot(gradient, view_dir) / sqrt(len2));
    let diffuse = AMBIENT + DIFFUSE * cos_angle;
    let specular = SPECULAR * pow(cos_angle, f32(SHININESS));
    return min(rgb * diffuse + vec3<f32>(specular), vec3<f32>(1.0));
}

// Hardware trilinear filtering at brick coordinates c. The clamp to [½, edge − ½] keeps the 2×2×2
// footprint inside the slot (as sample_trilinear's clamp does on the CPU): neighbouring slots are other
// nodes' bricks.
//
// Still passes filter in software instead (exact_trilinear): the hardware filter works on the normalised
// pool coordinate, whose rounding depends on where the slot lies in the pool, so the same brick would give
// different low bits in another slot — and a still must give the same image bit for bit whatever the pool
// (rays of a small pool meet their bricks in other slots than an unlimited pool's).
fn sample_brick(b: BrickRef, c: vec3<f32>) -> f32 {
    let e = f32(frame.edge);
    let cc = clamp(c, vec3<f32>(0.5), vec3<f32>(e - 0.5));
    if frame.still != 0u {
        return exact_trilinear(bricks, b.origin, cc).r;
    }
    return textureSampleLevel(bricks, brick_sampler, (b.origin + cc) * frame.inv_texture_extent.xyz, 0.0).r;
}

// Trilinear filtering at slot-local texel coordinates cc ∈ [½, edge − ½]³ (texel i's centre at i + ½) of
// the slot whose first texel is `origin`: the weights depend on cc only, never on the slot's position, so
// a brick filters to the same bits in every slot.
fn exact_trilinear(tex: texture_3d<f32>, origin: vec3<f32>, cc: vec3<f32>) -> vec4<f32> {
    let g = cc - vec3<f32>(0.5);
    let i0 = floor(g);
    let f = g - i0;
    let last = vec3<i32>(i32(frame.edge) - 1);
    let o = vec3<i32>(origin);
    let a = clamp(vec3<i32>(i0), vec3<i32>(0), last);
    // At the upper clamp f is 0 and the second texel has no weight: keep it inside the slot.
    let b = min(a + vec3<i32>(1), last);
    let c000 = textureLoad(tex, o + vec3<i32>(a.x, a.y, a.z), 0);
    let c100 = textureLoad(tex, o + vec3<i32>(b.x, a.y, a.z), 0);
    let c010 = textureLoad(tex, o + vec3<i32>(a.x, b.y, a.z), 0);
    let c110 = textureLoad(tex, o + vec3<i32>(b.x, b.y, a.z), 0);
    let c001 = textureLoad(tex, o + vec3<i32>(a.x, a.y, b.z), 0);
    let c101 = textureLoad(tex, o + vec3<i32>(b.x, a.y, b.z), 0);
    let c011 = textureLoad(tex, o + vec3<i32>(a.x, b.y, b.z), 0);
    let c111 = textureLoad(tex, o + vec3<i32>(b.x, b.y, b.z), 0);
    let x00 = mix(c000, c100, f.x);
    let x10 = mix(c010, c110, f.x);
    let x01 = mix(c001, c101, f.x);
    let x11 = mix(c011, c111, f.x);
    return mix(mix(x00, x10, f.y), mix(x01, x11, f.y), f.z);
}

fn brick_coords(b: BrickRef, p: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(1.0) + (p - b.lo) * (b.inv_size * frame.brick_size);
}

// brick::sample_normal: the normal grid at brick coordinates c, clamped to the node's region [1, M+1]
// (normal i at coordinate i + 1, so texel i's centre i + ½ is at c − ½).
fn sample_normal(b: BrickRef, c: vec3<f32>) -> vec3<f32> {
    let cc = clamp(c, vec3<f32>(1.0), vec3<f32>(frame.brick_size + 1.0)) - vec3<f32>(0.5);
    if frame.still != 0u {
        return exact_trilinear(normals, b.origin, cc).xyz;
    }
    return textureSampleLevel(normals, brick_sampler, (b.origin + cc) * frame.inv_texture_extent.xyz, 0.0).xyz;
}

// Brick coordinates along a ray inside one node: c(t) = c0 + dc·t; inv_dc = 1/dc per axis (huge where the
// ray is parallel to the axis, which the cell walk never divides by).
struct BrickLine {
    c0: vec3<f32>,
    dc: vec3<f32>,
    inv_dc: vec3<f32>,
}

fn brick_line(b: BrickRef, origin: vec3<f32>, dir: vec3<f32>) -> BrickLine {
    let scale = b.inv_size * frame.brick_size;
    let dc = dir * scale;
    return BrickLine(vec3<f32>(1.0) + (origin - b.lo) * scale, dc, safe_recip(dc));
}

fn brick_line_at(l: BrickLine, t: f32) -> vec3<f32> {
    return l.c0 + l.dc * t;
}

// The field at p at continuous level `level`: the fine brick blended with its parent. For the odd sample
// outside a node's march (the ends of skipped regions).
fn value_at(fine: BrickRef, coarse: BrickRef, p: vec3<f32>, level: f32) -> f32 {
    let v = sample_brick(fine, brick_coords(fine, p));
    if coarse.valid {
        let w = lod_fine_weight(level, fine.level);
        if w < 1.0 {
            let vc = sample_brick(coarse, brick_coords(coarse, p));
            return vc + (v - vc) * w;
        }
    }
    return v;
}

// The CPU's field_at: the windowed field at p at continuous level `level`, with the noise detail where it
// applies.
fn field_at(fine: BrickRef, coarse: BrickRef, p: vec3<f32>, level: f32) -> f32 {
    let x = apply_window(value_at(fine, coarse, p, level));
    if amplify_active(fine.level, level) {
        return amplify_apply(x, brick_coords(fine, p), fine.node, level);
    }
    return x;
}

// The CPU's Window::range (gigavox render/transfer.rs): a packed value range (min | max << 16, unorm16 each;
// of a node or a macro cell) in transfer-function coordinates. The CPU caster tests macro cells as table
// entries converted once per slot and render instead (render/cell_entries.rs), which decides the same.
fn windowed_range(packed: u32) -> vec2<f32> {
    return vec2<f32>(apply_window(f32(packed & 0xFFFFu) / 65535.0), apply_window(f32(packed >> 16u) / 65535.0));
}

// The CPU's noise_widened: `range` widened by the most the noise can add where it applies (noisy), for
// skipping.
fn noise_widened(range: vec2<f32>, noisy: bool) -> vec2<f32> {
    if noisy {
        return amplify_widen(range.x, range.y);
    }
    return range;
}

// The CPU's cell_range: the windowed value range of macro cell k of `fine`, widened by the noise when
// noisy, and, where the march blends it with `coarse` (its parent's brick; valid only then), joined with
// the cell's footprint there: a blended value lies between the two levels' values.
//
// The footprint is gigavox::brick::footprint_ranges for one cell: the fine node is child o of the coarse
// brick's node, so fine brick coordinate c is coarse coordinate 1 + (o·M + c − 1)/N, fine cell k,
// [1 + 4k, 1 + min(4k + 4, M)], is the coarse [a0, a1], and trilinear filtering there reads coarse texels
// ⌊a0 − ½⌋ ..= ⌊a1 − ½⌋ + 1 per axis, widened by FOOTPRINT_MARGIN (four per axis for N = 2). The CPU
// derives these once per pair of bricks; here they are read where a cell is tested.
fn cell_range(fine: BrickRef, coarse: BrickRef, k: vec3<u32>, noisy: bool) -> vec2<f32> {
    let per = frame.cells_per_axis;
    let cells = frame.cells_per_brick;
    var r = noise_widened(windowed_range(ranges[CELL_BASE + fine.slot * cells + k.x + per * (k.y + per * k.z)]), noisy);
    if coarse.valid {
        let m = u32(frame.brick_size);
        let n = f32(frame.n);
        let off = vec3<f32>((fine.node % vec3<u32>(frame.n)) * m);
        let a0 = vec3<f32>(1.0) + (off + vec3<f32>(CELL_VOXELS * k)) / n;
        let a1 = vec3<f32>(1.0) + (off + vec3<f32>(min(CELL_VOXELS * (k + vec3<u32>(1u)), vec3<u32>(m)))) / n;
        let first = max(vec3<i32>(floor(a0 - vec3<f32>(0.5 + FOOTPRINT_MARGIN))), vec3<i32>(0));
        let last = min(
            vec3<i32>(floor(a1 - vec3<f32>(0.5 - FOOTPRINT_MARGIN))) + vec3<i32>(1),
            vec3<i32>(i32(frame.edge) - 1),
        );
        let o = vec3<i32>(coarse.origin);
        var lo = 1.0;
        var hi = 0.0;
        for (var z = first.z; z <= last.z; z = z + 1) {
            for (var y = first.y; y <= last.y; y = y + 1) {
                for (var x = first.x; x <= last.x; x = x + 1) {
                    let v = textureLoad(bricks, o + vec3<i32>(x, y, z), 0).r;
                    lo = min(lo, v);
                    hi = max(hi, v);
                }
            }
        }
        let c = noise_widened(vec2<f32>(apply_window(lo), apply_window(hi)), noisy);
        r = vec2<f32>(min(r.x, c.x), max(r.y, c.y));
    }
    return r;
}

// Empty-space skipping inside a brick (the CPU's FrameConstants::skip_transparent_cells, step for step):
// when the macro cells the ray crosses from t on hold only values the transfer function makes transparent,
// and the previous sample is transparent too (the caller checks prev_transparent), every segment until the
// last grid point inside the last of them contributes nothing — returns that point, so the march resumes
// there without sampling in between; returns t itself where nothing can be skipped. The image is the same
// as without skipping.
//
// The ray walks cell to cell (a 3D DDA in brick coordinates) while the *union* of the ranges seen so far,
// the previous sample's value included, stays transparent: every sample skipped, and the one the march
// takes at the returned point, lies in that union, so every segment between two of them (pre-integrated
// over the values in between) has σ = 0. Checking each cell alone would not do: two transparent ranges
// may have a visible band between them. Where the march blends in the parent's brick (coarse.valid), each
// fine cell's range is widened by the parent's cells that cover it (cell_range).
//
// visible_cell: the cell last found to hold visible values in this node's march (NO_CELL at its start),
// not checked again.
fn skip_transparent_cells(
    fine: BrickRef,
    fine_line: BrickLine,
    coarse: BrickRef,
    has_prev: bool,
    x_prev: f32,
    t: f32,
    exit: f32,
    step: f32,
    noisy: bool,
    visible_cell: ptr<function, u32>,
) -> f32 {
    let c = brick_line_at(fine_line, t);
    let per = frame.cells_per_axis;
    var k = min(vec3<u32>(max((c - vec3<f32>(1.0)) * (1.0 / f32(CELL_VOXELS)), vec3<f32>(0.0))), vec3<u32>(per - 1u));
    let first = k.x + per * (k.y + per * k.z);
    if first == *visible_cell {
        return t;
    }
    let r = cell_range(fine, coarse, k, noisy);
    if !is_transparent(r.x, r.y) {
        *visible_cell = first;
        return t;
    }
    var u = r;
    if has_prev {
        u = vec2<f32>(min(r.x, x_prev), max(r.y, x_prev));
    }
    if !is_transparent(u.x, u.y) {
        return t;
    }
    // Walk on while the next cell keeps the union transparent; t_end is where the run leaves the last cell
    // taken. Every iteration moves one cell along one axis, always the same way per axis, so the walk ends
    // within 3 · cells_per_axis iterations.
    let region_hi = frame.brick_size + 1.0;
    var t_end = exit;
    loop {
        var t_cell = exit;
        var axis = 3u;
        for (var a = 0u; a < 3u; a = a + 1u) {
            let d = fine_line.dc[a];
            let cell_lo = 1.0 + f32(k[a] * CELL_VOXELS);
            var bound = cell_lo;
            if d > 0.0 {
                bound = min(cell_lo + f32(CELL_VOXELS), region_hi);
            } else if !(d < 0.0) {
                continue;
            }
            let t_a = (bound - fine_line.c0[a]) * fine_line.inv_dc[a];
            if t_a < t_cell {
                t_cell = t_a;
                axis = a;
            }
        }
        t_end = t_cell;
        if axis == 3u {
            break;
        }
        // Below cell 0 wraps to past the last cell: the run leaves the brick either way.
        var next = k[axis] - 1u;
        if fine_line.dc[axis] > 0.0 {
            next = k[axis] + 1u;
        }
        if next >= per {
            break;
        }
        k[axis] = next;
        let x = cell_range(fine, coarse, k, noisy);
        let n_u = vec2<f32>(min(u.x, x.x), max(u.y, x.y));
        if !is_transparent(n_u.x, n_u.y) {
            break;
        }
        u = n_u;
    }
    let steps = floor((t_end - t) / step);
    if steps >= 1.0 {
        return t + steps * step;
    }
    return t;
}

// Stamps are written only when they change: most rays of a frame hit tiles already stamped, and a load is
// cheaper than a store to a contended line. Concurrent writers all store the same value.
fn stamp_tile(tile: u32) {
    if atomicLoad(&tile_used[tile]) != frame.frame {
        atomicStore(&tile_used[tile], frame.frame);
    }
}

fn stamp_slot(slot: u32) {
    if atomicLoad(&slot_used[slot]) != frame.frame {
        atomicStore(&slot_used[slot], frame.frame);
    }
}

fn request(node: u32, bit: u32) {
    if (atomicLoad(&request_flags[node]) & bit) == 0u {
        atomicOr(&request_flags[node], bit);
    }
    // A still's requests come only from rays that stop (see all_resident): record the first of them.
    if frame.still != 0u {
        atomicMin(&first_pixel[frame.first_node_base + node], ray_pixel);
    }
}

// kd-restart: from the root down to the node containing p at the wanted level, or as far as the resident
// tree allows. x_prev is the previous sample's coordinate (for transparent skips) when has_prev.
fn descend(p: vec3<f32>, level_wanted: f32, x_prev: f32, has_prev: bool) -> Descent {
    let target_lvl = lod_target_of(level_wanted);
    let n = frame.n;
    var node_index = 0u;
    var level = 0u;
    var lo = vec3<f32>(0.0);
    var size = 1.0;
    var best = no_brick();
    var parent_of_best = no_brick();
    var deepest_has_brick = false;
    // The node above the current one, and whether it has a brick.
    var has_parent = false;
    var parent_index = 0u;
    var parent_has_brick = false;
    atomicAdd(&wg_stats[STAT_DESCENTS], 1u);
    // A still pass stamps only where a ray stops (stamp_stop), after the descent.
    let stamp = frame.still == 0u;
    if stamp {
        stamp_tile(0u);
    }
    var coords = vec3<u32>(0u);
    // Noise may apply below this point: value ranges widen by what it can add (amplify_widen).
    let noisy = frame.amplify_octaves > 0u && level_wanted > f32(frame.finest);
    var d: Descent;
    d.fine = no_brick();
    d.coarse = no_brick();
    d.complete = true;
    loop {
        // level ≤ finest < MAX_LEVELS (the host checks the tree depth).
        atomicAdd(&wg_stats[STAT_LEVELS + level], 1u);
        let node = nodes[node_index];
        let x_range = windowed_range(ranges[node_index]);
        let x_lo = x_range.x;
        let x_hi = x_range.y;
        d.lo = lo;
        d.size = size;
        d.level = level;
        d.has_parent = has_parent;
        d.parent_index = parent_index;
        d.parent_has_brick = parent_has_brick;
        if (node.x & NODE_CONSTANT_BIT) != 0u {
            d.kind = LOCATED_UNIFORM;
            d.x = apply_window(bitcast<f32>(node.y));
            d.exact = true;
            return d;
        }
        let w_range = noise_widened(x_range, noisy);
        if is_transparent(w_range.x, w_range.y) {
            var x = x_lo;
            if has_prev {
                x = clamp(x_prev, x_lo, x_hi);
            }
            d.kind = LOCATED_UNIFORM;
            d.x = x;
            d.exact = false;
            return d;
        }
        deepest_has_brick = node.y != NODE_NO_BRICK;
        if deepest_has_brick {
            let slot = vec3<u32>(node.y, node.y >> SLOT_COORD_BITS, node.y >> (2u * SLOT_COORD_BITS)) & vec3<u32>(SLOT_COORD_MASK);
            let slot_index = slot.x + frame.slot_grid_x * (slot.y + frame.slot_grid_y * slot.z);
            if best.valid && best.level + 1u == level {
                parent_of_best = best;
            } else {
                parent_of_best = no_brick();
            }
            best = BrickRef(vec3<f32>(slot) * f32(frame.edge), slot_index, lo, 1.0 / size, level, true, coords);
        }
        if level >= target_lvl || (node.x & NODE_TERMINAL_BIT) != 0u {
            break;
        }
        let tile = node.x & NODE_CHILD_MASK;
        if tile == 0u {
            request(node_index, REQUEST_SUBDIVIDE);
            d.complete = false;
            break;
        }
        if stamp {
            stamp_tile(tile);
        }
        let rel = (p - lo) * (f32(n) / size);
        let c = min(vec3<u32>(max(rel, vec3<f32>(0.0))), vec3<u32>(n - 1u));
        size = size / f32(n);
        lo = lo + vec3<f32>(c) * size;
        coords = coords * n + c;
        has_parent = true;
        parent_index = node_index;
        parent_has_brick = deepest_has_brick;
        node_index = tile * frame.tile_nodes + c.x + n * (c.y + n * c.z);
        level = level + 1u;
    }
    // Bricks are requested only where they would be sampled: the deepest node's, and its parent's for the
    // blend between the two levels (as on the CPU: asking for ancestors would churn the pool).
    if !deepest_has_brick {
        request(node_index, REQUEST_BRICK);
    } else if has_parent && !parent_has_brick && level_wanted < f32(level) {
        request(parent_index, REQUEST_BRICK);
    }
    // lo, size, level and the parent were recorded for the deepest node at the top of its iteration.
    d.complete = d.complete && deepest_has_brick;
    d.fine = best;
    if !best.valid {
        d.kind = LOCATED_NOTHING;
    } else {
        d.kind = LOCATED_DATA;
        // Blend only when the sampled brick is the deepest node's own (not a fallback ancestor's). Only
        // the bricks sampled count as used.
        if best.level == level {
            d.coarse = parent_of_best;
        }
        if stamp {
            stamp_slot(best.slot);
            if d.coarse.valid {
                stamp_slot(d.coarse.slot);
            }
        }
    }
    return d;
}

// In a still pass: whether everything the ray wants at this descent is resident — the node the level of
// detail asks for, its own brick, and its parent's brick if the blend inside the node uses it (the CPU's
// FrameConstants::all_resident, rule for rule). A missing parent brick is requested here, so that it
// arrives with the rest.
fn all_resident(d: Descent, t: f32, exit: f32) -> bool {
    if d.kind == LOCATED_NOTHING {
        return false;
    }
    if d.kind == LOCATED_UNIFORM {
        return true;
    }
    let needs_coarse = d.level > 0u && lod_fine_weight(lod_line_level(lod_line(t, exit), exit), d.level) < 1.0;
    let coarse_missing = needs_coarse && !d.coarse.valid;
    if coarse_missing && d.has_parent && !d.parent_has_brick {
        request(d.parent_index, REQUEST_BRICK);
    }
    return d.complete && !coarse_missing;
}

// What a stopping ray of a still needs resident to go on (the CPU's stamp_descent in Still mode): the tiles
// on the descent's path, root tile first, and the bricks it located. The path is walked again from the
// root by the same child pointers and the same arithmetic as descend, to the level it reached, so that
// descend itself carries no path for the interactive frames.
fn stamp_stop(p: vec3<f32>, d: Descent) {
    let n = frame.n;
    var node_index = 0u;
    var lo = vec3<f32>(0.0);
    var size = 1.0;
    stamp_tile(0u);
    atomicMin(&first_pixel[0u], ray_pixel);
    for (var level = 0u; level < d.level; level = level + 1u) {
        let tile = nodes[node_index].x & NODE_CHILD_MASK;
        stamp_tile(tile);
        atomicMin(&first_pixel[tile], ray_pixel);
        let rel = (p - lo) * (f32(n) / size);
        let c = min(vec3<u32>(max(rel, vec3<f32>(0.0))), vec3<u32>(n - 1u));
        size = size / f32(n);
        lo = lo + vec3<f32>(c) * size;
        node_index = tile * frame.tile_nodes + c.x + n * (c.y + n * c.z);
    }
    if d.kind == LOCATED_DATA {
        stamp_slot(d.fine.slot);
        atomicMin(&first_pixel[frame.first_slot_base + d.fine.slot], ray_pixel);
        if d.coarse.valid {
            stamp_slot(d.coarse.slot);
            atomicMin(&first_pixel[frame.first_slot_base + d.coarse.slot], ray_pixel);
        }
    }
}

// The CPU's LastData::value: the windowed field at p(t) of the data region the ray left last — its bricks
// when it still holds them, or border_x, the value they gave where the ray stopped (a resumed ray holds no
// bricks). One function for both uses, so the stop and an uninterrupted ray compute it alike.
fn last_data_value(fine: BrickRef, coarse: BrickRef, border_x: f32, p: vec3<f32>, t: f32) -> f32 {
    if fine.valid {
        return field_at(fine, coarse, p, lod_level(t));
    }
    return border_x;
}

// Distance at which the ray leaves the box [lo, lo + size] (inv_dir from safe_recip).
fn exit_distance(origin: vec3<f32>, inv_dir: vec3<f32>, lo: vec3<f32>, size: f32) -> f32 {
    let t0 = (lo - origin) * inv_dir;
    let t1 = (lo + vec3<f32>(size) - origin) * inv_dir;
    let m = max(t0, t1);
    return min(min(m.x, m.y), m.z);
}

fn composite(acc: ptr<function, Accum>, seg: Segment, t: f32) {
    if seg.alpha > 0.0 {
        (*acc).colour = (*acc).colour + seg.rgb * ((*acc).transmittance * seg.alpha);
        (*acc).transmittance = (*acc).transmittance * (1.0 - seg.alpha);
        if !(*acc).has_depth && 1.0 - (*acc).transmittance >= frame.depth_opacity {
            (*acc).depth = t;
            (*acc).has_depth = true;
        }
    }
}

fn write_pixel(pixel: u32, acc: Accum) {
    let tr = acc.transmittance;
    let bg = frame.background;
    // Premultiplied "over" the background.
    out_rgba[pixel] = vec4<f32>(acc.colour + tr * bg.xyz, (1.0 - tr) + tr * bg.w);
    out_depth[pixel] = acc.depth;
}

fn cast_ray(px: u32, py: u32) {
    let pixel = py * frame.width + px;
    ray_pixel = pixel;
    let still = frame.still != 0u;
    // A still's ray continues from its state; a fresh one (and every ray of a frame) starts at the eye.
    var state: RayState;
    var resumed = false;
    if still {
        state = rays[pixel];
        if state.status == RAY_DONE {
            // Locked: its pixel is final, and it reports nothing.
            write_pixel(pixel, Accum(state.colour, state.transmittance, state.depth, (state.flags & RAY_HAS_DEPTH) != 0u));
            return;
        }
        resumed = state.status == RAY_STOPPED;
    }
    atomicAdd(&wg_stats[STAT_RAYS], 1u);
    let ray = camera_ray(px, py);
    // Clip to the real volume [0, world_hi].
    let inv_world = safe_recip(ray.direction);
    let a = (vec3<f32>(0.0) - ray.origin) * inv_world;
    let b = (frame.world_hi.xyz - ray.origin) * inv_world;
    let near = min(a, b);
    let far = max(a, b);
    let t_near = max(max(max(near.x, near.y), near.z), 0.0);
    let t_far = min(min(far.x, far.y), far.z);
    if !(t_far > t_near) {
        let acc = Accum(vec3<f32>(0.0), 1.0, NO_DEPTH, false);
        write_pixel(pixel, acc);
        if still {
            rays[pixel] = RayState(acc.colour, acc.transmittance, vec4<f32>(0.0), RAY_DONE, 0.0, NO_DEPTH, 0u, 0.0, 0.0, 0.0, 0u);
        }
        return;
    }
    let origin = ray.origin * frame.tree_from_world.xyz;
    let dir = ray.direction * frame.tree_from_world.xyz;
    let inv_dir = safe_recip(dir);
    let view_dir = ray.direction;
    let shaded = frame.shaded != 0u;
    let done_opacity = frame.termination_opacity;

    var acc = Accum(vec3<f32>(0.0), 1.0, NO_DEPTH, false);
    var has_prev = false;
    var t_prev = 0.0;
    var x_prev = 0.0;
    var i_prev = vec4<f32>(0.0);
    // x_prev stands in for an unknown value (the end of a skipped transparent node).
    var prev_estimated = false;
    // The previous sample may be transparent (σ = 0): only then can a transparent macro cell be skipped.
    var prev_transparent = true;
    // The data region the ray just left, whose brick border still covers the next half voxel: its bricks,
    // or (has_border) the value they gave where the ray stopped in an earlier pass.
    var last_fine = no_brick();
    var last_coarse = no_brick();
    var has_border = false;
    var border_x = 0.0;
    var t = t_near;
    if resumed {
        acc = Accum(state.colour, state.transmittance, state.depth, (state.flags & RAY_HAS_DEPTH) != 0u);
        has_prev = (state.flags & RAY_HAS_PREV) != 0u;
        t_prev = state.t_prev;
        x_prev = state.x_prev;
        i_prev = state.i_prev;
        prev_estimated = (state.flags & RAY_PREV_ESTIMATED) != 0u;
        prev_transparent = (state.flags & RAY_PREV_TRANSPARENT) != 0u;
        has_border = (state.flags & RAY_HAS_BORDER) != 0u;
        border_x = state.border_x;
        t = state.t;
    }
    var finished = false;
    var stopped = false;
    var samples = 0u;
    // A bound on the work of one ray: t grows by at least one step per iteration, so this never binds on
    // sane input, but a ray that cannot advance (f32 step below t's resolution) must not hang the device.
    var budget = MAX_RAY_ITERATIONS;
    loop {
        if finished || !(t <= t_far && 1.0 - acc.transmittance < done_opacity) || budget == 0u {
            break;
        }
        budget = budget - 1u;
        let descent = descend(origin + dir * t, lod_level(t), x_prev, has_prev);
        let exit = min(exit_distance(origin, inv_dir, descent.lo, descent.size), t_far);
        if still && !all_resident(descent, t, exit) {
            // Stop before sampling anything here; what the ray needs to go on is stamped as used.
            let p = origin + dir * t;
            stamp_stop(p, descent);
            if last_fine.valid || has_border {
                border_x = last_data_value(last_fine, last_coarse, border_x, p, t);
                has_border = true;
            }
            stopped = true;
            break;
        }
        if descent.kind == LOCATED_NOTHING {
            has_prev = false;
            prev_transparent = true;
            last_fine = no_brick();
            has_border = false;
            t = next_sample_after(exit, t, t_near);
        } else if descent.kind == LOCATED_UNIFORM {
            let x = descent.x;
            // Entering a transparent data node: its first sample lies within a step of the region just
            // left, whose brick border holds the true value there.
            var x_here = x;
            if !descent.exact && (last_fine.valid || has_border) {
                x_here = last_data_value(last_fine, last_coarse, border_x, origin + dir * t, t);
            }
            let i_here = integral_at(x_here);
            if has_prev {
                composite(&acc, segment(x_prev, i_prev, x_here, i_here, t - t_prev), t);
            }
            let i_x = integral_at(x);
            // The field is x up to the region's exit: one segment to the last grid point inside it, then
            // resume on the grid of the level wanted at the exit.
            let t_next = next_sample_after(exit, t, t_near);
            let t_last = max(t_next - level_step(lod_target_level(exit)), t);
            if t_last > t {
                composite(&acc, segment(x, i_x, x, i_x, t_last - t), t_last);
            }
            has_prev = true;
            t_prev = t_last;
            x_prev = x;
            i_prev = i_x;
            prev_estimated = !descent.exact;
            prev_transparent = point_at(x).w <= 0.0;
            last_fine = no_brick();
            has_border = false;
            t = t_next;
        } else {
            let fine = descent.fine;
            // The level along the ray inside this node: its chord, exact at entry and exit.
            let line = lod_line(t, exit);
            let step = lod_march_step(fine.level, lod_line_level(line, t));
            // Noise may apply somewhere inside (the level only coarsens along the ray).
            let noisy = amplify_active(fine.level, lod_line_level(line, t));
            // No blend at the exit means none inside (the level only coarsens along a ray).
            var coarse = descent.coarse;
            if lod_fine_weight(lod_line_level(line, exit), fine.level) >= 1.0 {
                coarse = no_brick();
            }
            let fine_line = brick_line(fine, origin, dir);
            let coarse_line = brick_line(coarse, origin, dir);
            // The previous sample ended a skipped node: read its true value from this brick's border.
            if has_prev && prev_estimated {
                x_prev = field_at(fine, coarse, origin + dir * t_prev, lod_level(t_prev));
                i_prev = integral_at(x_prev);
                prev_estimated = false;
                prev_transparent = point_at(x_prev).w <= 0.0;
            }
            // The macro cell last found to hold visible values: no need to check it again.
            var visible_cell = NO_CELL;
            loop {
                if prev_transparent {
                    t = skip_transparent_cells(fine, fine_line, coarse, has_prev, x_prev, t, exit, step, noisy, &visible_cell);
                }
                let c_fine = brick_line_at(fine_line, t);
                var value = sample_brick(fine, c_fine);
                var w = 1.0;
                var c_coarse = vec3<f32>(0.0);
                if coarse.valid {
                    w = lod_fine_weight(lod_line_level(line, t), fine.level);
                    if w < 1.0 {
                        c_coarse = brick_line_at(coarse_line, t);
                        let vc = sample_brick(coarse, c_coarse);
                        value = vc + (value - vc) * w;
                    }
                }
                samples = samples + 1u;
                var x = apply_window(value);
                if noisy {
                    x = amplify_apply(x, c_fine, fine.node, lod_line_level(line, t));
                }
                let i_x = integral_at(x);
                if has_prev {
                    var seg = segment(x_prev, i_prev, x, i_x, t - t_prev);
                    if shaded && seg.alpha > 1e-4 {
                        var nrm = sample_normal(fine, c_fine);
                        if w < 1.0 {
                            let nc = sample_normal(coarse, c_coarse);
                            nrm = nc + (nrm - nc) * w;
                        }
                        seg.rgb = phong(seg.rgb, nrm * frame.gradient_scale.xyz, view_dir);
                    }
                    // A segment that absorbs nothing has σ = 0 at its back end (σ ≥ 0): the cheap test that
                    // lets the next sample try to skip a transparent cell.
                    prev_transparent = seg.alpha <= 0.0;
                    composite(&acc, seg, t);
                }
                has_prev = true;
                t_prev = t;
                x_prev = x;
                i_prev = i_x;
                t = t + step;
                if 1.0 - acc.transmittance >= done_opacity {
                    finished = true;
                    break;
                }
                if t > exit || budget == 0u {
                    break;
                }
                budget = budget - 1u;
            }
            last_fine = fine;
            last_coarse = coarse;
            has_border = false;
        }
    }
    atomicAdd(&wg_stats[STAT_SAMPLES], samples);
    // The image of a pass is what every ray has accumulated so far.
    write_pixel(pixel, acc);
    if still {
        var flags = 0u;
        flags |= select(0u, RAY_HAS_DEPTH, acc.has_depth);
        flags |= select(0u, RAY_HAS_PREV, has_prev);
        flags |= select(0u, RAY_PREV_ESTIMATED, prev_estimated);
        flags |= select(0u, RAY_PREV_TRANSPARENT, prev_transparent);
        var status = RAY_DONE;
        if stopped {
            status = RAY_STOPPED;
            flags |= select(0u, RAY_HAS_BORDER, has_border);
            atomicAdd(&wg_stats[STAT_STOPPED], 1u);
        }
        rays[pixel] = RayState(acc.colour, acc.transmittance, i_prev, status, t, acc.depth, flags, t_prev, x_prev, border_x, 0u);
    }
}

@compute @workgroup_size(RAYCAST_WORKGROUP_X, RAYCAST_WORKGROUP_Y)
fn main(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    for (var i = lid; i < STATS_LEN; i = i + RAYCAST_INVOCATIONS) {
        atomicStore(&wg_stats[i], 0u);
    }
    workgroupBarrier();
    // Invocations past the image edge skip the ray but not the barriers below: every invocation of the
    // workgroup must reach them.
    if gid.x < frame.width && gid.y < frame.height {
        cast_ray(gid.x, gid.y);
    }
    workgroupBarrier();
    for (var i = lid; i < STATS_LEN; i = i + RAYCAST_INVOCATIONS) {
        let v = atomicLoad(&wg_stats[i]);
        if v != 0u {
            atomicAdd(&first_pixel[arrayLength(&first_pixel) - STATS_LEN + i], v);
        }
    }
}
