// A data node's march through its bricks (the CPU's render/caster/sample.rs): brick coordinates linear in
// t, samples of the node's brick blended with its parent's by the fractional level of detail, noise detail
// past the finest level, Phong from the blended normals, and pre-integrated segments between samples.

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

fn no_brick() -> BrickRef {
    return BrickRef(vec3<f32>(0.0), 0u, vec3<f32>(0.0), 0.0, 0u, false, vec3<u32>(0u));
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

// The CPU's LastData::value: the windowed field at p(t) of the data region the ray left last — its bricks
// when it still holds them, or border_x, the value they gave where the ray stopped (a resumed ray holds no
// bricks). One function for both uses, so the stop and an uninterrupted ray compute it alike.
fn last_data_value(fine: BrickRef, coarse: BrickRef, border_x: f32, p: vec3<f32>, t: f32) -> f32 {
    if fine.valid {
        return field_at(fine, coarse, p, lod_level(t));
    }
    return border_x;
}

// One sample of a data node: the windowed (and noise-amplified) value, where it was read in the fine
// brick and in the coarse one, and the fine level's weight (1 where it did not blend).
struct DataSample {
    x: f32,
    c_fine: vec3<f32>,
    c_coarse: vec3<f32>,
    w: f32,
}

// The sample at t: the fine brick's value, blended with the parent's (coarse, valid only if the node
// blends at all) by the fine level's weight where that is below 1, windowed, plus noise where noisy.
fn data_sample(fine: BrickRef, fine_line: BrickLine, coarse: BrickRef, coarse_line: BrickLine, line: LodLine, t: f32, noisy: bool) -> DataSample {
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
    var x = apply_window(value);
    if noisy {
        x = amplify_apply(x, c_fine, fine.node, lod_line_level(line, t));
    }
    return DataSample(x, c_fine, c_coarse, w);
}

// The normal at a sample, blended between the levels like the value.
fn sample_normal_blended(fine: BrickRef, coarse: BrickRef, s: DataSample) -> vec3<f32> {
    var nrm = sample_normal(fine, s.c_fine);
    if s.w < 1.0 {
        let nc = sample_normal(coarse, s.c_coarse);
        nrm = nc + (nrm - nc) * s.w;
    }
    return nrm;
}

// Marches the data node of `descent` from m.t until the ray leaves it at exit or becomes opaque
// (m.finished), or a still pass cannot trace a sample's shadow (shadow_missed).
fn march_data(m: ptr<function, March>, ray: TreeRay, descent: Descent, exit: f32) {
    let fine = descent.fine;
    // The level along the ray inside this node: its chord, exact at entry and exit.
    let line = lod_line((*m).t, exit);
    // On the piece [m.t, exit] the level is monotone (lod_piece_end; without a lens it only coarsens): its
    // finest end sets the step and the noise, and no blend at its coarsest end means none inside.
    let finest = lod_finest_on(line, (*m).t, exit);
    let step = lod_march_step(fine.level, finest);
    let noisy = amplify_active(fine.level, finest);
    var coarse = descent.coarse;
    if lod_fine_weight(lod_coarsest_on(line, (*m).t, exit), fine.level) >= 1.0 {
        coarse = no_brick();
    }
    let fine_line = brick_line(fine, ray.origin, ray.dir);
    let coarse_line = brick_line(coarse, ray.origin, ray.dir);
    // The previous sample ended a skipped node: read its true value from this brick's border.
    if (*m).has_prev && (*m).prev_estimated {
        (*m).x_prev = field_at(fine, coarse, ray.origin + ray.dir * (*m).t_prev, lod_level((*m).t_prev));
        (*m).i_prev = integral_at((*m).x_prev);
        (*m).prev_estimated = false;
        (*m).prev_transparent = point_at((*m).x_prev).w <= 0.0;
    }
    // The macro cell last found to hold visible values: no need to check it again.
    var visible_cell = NO_CELL;
    loop {
        if (*m).prev_transparent {
            (*m).t = skip_transparent_cells(fine, fine_line, coarse, (*m).has_prev, (*m).x_prev, (*m).t, exit, step, noisy, &visible_cell);
        }
        let t = (*m).t;
        let s = data_sample(fine, fine_line, coarse, coarse_line, line, t, noisy);
        (*m).samples = (*m).samples + 1u;
        let i_x = integral_at(s.x);
        if (*m).has_prev {
            var seg = segment((*m).x_prev, (*m).i_prev, s.x, i_x, t - (*m).t_prev);
            if frame.shading == SHADING_PHONG && seg.alpha > 1e-4 {
                let nrm = sample_normal_blended(fine, coarse, s);
                seg.rgb = phong(seg.rgb, nrm, frame.gradient_scale.xyz, ray.view_dir);
            } else if frame.shading == SHADING_SCATTER {
                seg = scatter(seg, ray, t);
                if shadow_missed {
                    // march() rewinds the ray to the node's entry.
                    return;
                }
            }
            // A segment that absorbs nothing has σ = 0 at its back end (σ ≥ 0): the cheap test that lets
            // the next sample try to skip a transparent cell.
            (*m).prev_transparent = seg.alpha <= 0.0;
            (*m).acc = composite((*m).acc, seg, t);
        }
        (*m).has_prev = true;
        (*m).t_prev = t;
        (*m).x_prev = s.x;
        (*m).i_prev = i_x;
        (*m).t = t + step;
        if 1.0 - (*m).acc.transmittance >= frame.termination_opacity {
            (*m).finished = true;
            break;
        }
        if (*m).t > exit || (*m).budget == 0u {
            break;
        }
        (*m).budget = (*m).budget - 1u;
    }
    (*m).last_fine = fine;
    (*m).last_coarse = coarse;
    (*m).has_border = false;
}
