// The light's transmittance at a sample, cone-traced through the tree towards the light (the CPU's
// render/caster/shadow.rs, rule for rule; gigavox::render::light defines the cone and the sum). Node by
// node like a primary ray: a descent at the level the cone's diameter wants (descend.wgsl, which stamps
// and requests in an interactive frame, so the shadow's bricks are part of the working set), a constant
// node in closed form, a transparent one skipped, a data node sampled at its level's step. In a still pass
// a cone that reaches data not all resident stamps what it used on its way, sets shadow_missed, and the
// ray stops where it entered the node whose sample wanted the shadow (march.wgsl).

// Set when a still pass's shadow cone met data that is not resident; march() rewinds the ray then.
var<private> shadow_missed: bool;

// light::LightConstants::cone_width: the shadow cone's diameter at distance s from a sample of footprint
// `footprint`.
fn shadow_cone_width(footprint: f32, s: f32) -> f32 {
    return footprint + frame.light_direction.w * s;
}

// The light's transmittance at tree-space point p, for a sample whose footprint is `footprint` world
// units.
fn light_transmittance(p: vec3<f32>, footprint: f32) -> f32 {
    tally(STAT_SHADOW_CONES, 1u);
    let towards = frame.light_direction.xyz;
    let s_far = light_exit(p / frame.tree_from_world.xyz, towards);
    if !(s_far > 0.0) {
        return 1.0;
    }
    let dir = towards * frame.tree_from_world.xyz;
    let inv_dir = safe_recip(dir);
    let tau_max = -log(SHADOW_CUTOFF);
    // A point on a node's far face locates that node and exits it at once: the least step forward keeps
    // the walk moving.
    let least_advance = s_far * 1.0e-6;
    var s = 0.0;
    var tau = 0.0;
    var budget = MAX_RAY_ITERATIONS;
    loop {
        if !(s < s_far && tau < tau_max) || budget == 0u {
            break;
        }
        budget = budget - 1u;
        let level_wanted = lod_level_of_footprint(shadow_cone_width(footprint, s));
        let q = p + dir * s;
        let d = descend(q, level_wanted, 0.0, false);
        let exit = max(min(exit_distance(p, inv_dir, d.lo, d.size), s_far), s + least_advance);
        if frame.still != 0u && !shadow_resident(d, lod_level_of_footprint(shadow_cone_width(footprint, exit))) {
            stamp_shadow_trail(p, dir, inv_dir, footprint, s, s_far);
            stamp_stop(q, d);
            shadow_missed = true;
            return 0.0;
        }
        if d.kind == LOCATED_UNIFORM && d.exact {
            tau = tau + point_at(d.x).w * (min(exit, s_far) - s);
        } else if d.kind == LOCATED_DATA {
            tau = tau + optical_depth_in(d.fine, d.coarse, p, dir, footprint, s, min(exit, s_far));
        }
        s = exit;
    }
    return exp(-tau);
}

// How far the world-space ray from p (inside the volume) along `towards` runs before it leaves the
// volume's box.
fn light_exit(p: vec3<f32>, towards: vec3<f32>) -> f32 {
    let inv = safe_recip(towards);
    let a = (vec3<f32>(0.0) - p) * inv;
    let b = (frame.world_hi.xyz - p) * inv;
    let far = max(a, b);
    return min(min(far.x, far.y), far.z);
}

// The optical depth through one data node along the cone's span [s_from, s_to] (the CPU's
// optical_depth_in): midpoint samples at the step of the level the cone wants where it enters, the last
// step cut at the span's end, the level along the span its chord between the ends. The CPU also passes
// over runs of transparent macro cells, landing on the same sample grid, so the sums agree; calling
// skip_transparent_cells from here broke lavapipe's primary rays (pixels left empty even with its result
// unused), so the GPU samples them.
fn optical_depth_in(fine: BrickRef, coarse: BrickRef, p: vec3<f32>, dir: vec3<f32>, footprint: f32, s_from: f32, s_to: f32) -> f32 {
    let line = lod_chord(lod_level_of_footprint(shadow_cone_width(footprint, s_from)), lod_level_of_footprint(shadow_cone_width(footprint, s_to)), s_from, s_to);
    // One step for the node, its finest level's (the cone only widens), as on the CPU.
    let step = level_step(min(lod_target_of(lod_line_level(line, s_from)), fine.level));
    var tau = 0.0;
    var s = s_from;
    var budget = MAX_RAY_ITERATIONS;
    loop {
        if !(s < s_to) || budget == 0u {
            break;
        }
        budget = budget - 1u;
        let h = min(step, s_to - s);
        let mid = s + 0.5 * h;
        let x = field_at(fine, coarse, p + dir * mid, lod_line_level(line, mid));
        tau = tau + point_at(x).w * h;
        s = s + h;
    }
    return tau;
}

// The CPU's shadow_resident: whether a still pass's cone has what it wants at descent d — the node its
// level of detail asks for, its brick, and the parent's where the blend uses it down to exit_level.
fn shadow_resident(d: Descent, exit_level: f32) -> bool {
    if d.kind == LOCATED_NOTHING {
        return false;
    }
    if d.kind == LOCATED_UNIFORM {
        return true;
    }
    let needs_coarse = d.level > 0u && lod_fine_weight(exit_level, d.level) < 1.0;
    let coarse_missing = needs_coarse && !d.coarse.valid;
    if coarse_missing && d.has_parent && !d.parent_has_brick {
        request(d.parent_index, REQUEST_BRICK);
    }
    return d.complete && !coarse_missing;
}

// What a cone that stops a still ray used before `s_miss`, walked again: the ray needs it when it resumes
// (the CPU keeps the trail as it goes).
fn stamp_shadow_trail(p: vec3<f32>, dir: vec3<f32>, inv_dir: vec3<f32>, footprint: f32, s_miss: f32, s_far: f32) {
    let least_advance = s_far * 1.0e-6;
    var s = 0.0;
    var budget = MAX_RAY_ITERATIONS;
    loop {
        if !(s < s_miss) || budget == 0u {
            break;
        }
        budget = budget - 1u;
        let q = p + dir * s;
        let d = descend(q, lod_level_of_footprint(shadow_cone_width(footprint, s)), 0.0, false);
        stamp_stop(q, d);
        s = max(min(exit_distance(p, inv_dir, d.lo, d.size), s_far), s + least_advance);
    }
}

// The CPU's FrameConstants::scatter: a segment ending at t lit by the scattering model's light, its
// colour the albedo. Sets shadow_missed (and returns seg unlit) where a still cannot trace the shadow.
fn scatter(seg: Segment, ray: TreeRay, t: f32) -> Segment {
    if seg.alpha <= 0.0 {
        return seg;
    }
    var lit = 1.0;
    if frame.light_params.w != 0.0 {
        lit = light_transmittance(ray.origin + ray.dir * t, cone(t));
        if shadow_missed {
            return seg;
        }
    }
    var out = seg;
    out.rgb = scatter_light(seg.rgb, ray.phase, lit);
    return out;
}
