// Uniform regions and the sample grid (the CPU's render/caster/segment.rs): a constant node, or a data
// node the transfer function makes transparent, is integrated to its last grid point in one segment,
// and the march resumes on the grid of the level wanted where it leaves.

// The first sample after a region ending at `exit` entered at `t`, on the step grid (from the volume entry
// t_near) of the level wanted at `exit`; see the CPU caster for why the grids nest.
fn next_sample_after(exit: f32, t: f32, t_near: f32) -> f32 {
    let step = level_step(lod_target_level(exit));
    let k = floor((exit - t_near) / step + 1e-4) + 1.0;
    return max(t_near + k * step, t + step);
}

// Distance at which the ray leaves the box [lo, lo + size] (inv_dir from safe_recip).
fn exit_distance(origin: vec3<f32>, inv_dir: vec3<f32>, lo: vec3<f32>, size: f32) -> f32 {
    let t0 = (lo - origin) * inv_dir;
    let t1 = (lo + vec3<f32>(size) - origin) * inv_dir;
    let m = max(t0, t1);
    return min(min(m.x, m.y), m.z);
}

// Integrates the uniform region (descent.x, exact or standing in) the ray entered at m.t and leaves at
// exit: the segment from the previous sample to its entry, then one to its last grid point inside (in
// lit pieces under a light). Returns early with shadow_missed set where a still cannot trace a shadow.
fn integrate_uniform(m: ptr<function, March>, ray: TreeRay, descent: Descent, exit: f32) {
    let t = (*m).t;
    let x = descent.x;
    // Entering a transparent data node: its first sample lies within a step of the region just left, whose
    // brick border holds the true value there.
    var x_here = x;
    if !descent.exact && ((*m).last_fine.valid || (*m).has_border) {
        x_here = last_data_value((*m).last_fine, (*m).last_coarse, (*m).border_x, ray.origin + ray.dir * t, t);
    }
    let i_here = integral_at(x_here);
    let scattering = frame.shading == SHADING_SCATTER;
    if (*m).has_prev {
        var seg = segment((*m).x_prev, (*m).i_prev, x_here, i_here, t - (*m).t_prev);
        if scattering {
            seg = scatter(seg, ray, t);
            if shadow_missed {
                return;
            }
        }
        (*m).acc = composite((*m).acc, seg, t);
    }
    let i_x = integral_at(x);
    // The field is x up to the region's exit: one segment to the last grid point inside it, then resume on
    // the grid of the level wanted at the exit.
    let t_next = next_sample_after(exit, t, ray.t_near);
    let t_last = max(t_next - level_step(lod_target_level(exit)), t);
    if t_last > t && scattering && point_at(x).w > 0.0 {
        // Lit by a light, a region that absorbs is integrated in equal pieces no longer than the exit's
        // step, each lit where it ends (the CPU's integrate_uniform).
        let pieces = max(ceil((t_last - t) / level_step(lod_target_level(exit))), 1.0);
        let length = (t_last - t) / pieces;
        let piece = segment(x, i_x, x, i_x, length);
        let count = u32(pieces);
        for (var k = 1u; k <= count; k = k + 1u) {
            var t_k = t + length * f32(k);
            if k == count {
                t_k = t_last;
            }
            let seg = scatter(piece, ray, t_k);
            if shadow_missed {
                return;
            }
            (*m).acc = composite((*m).acc, seg, t_k);
        }
    } else if t_last > t {
        (*m).acc = composite((*m).acc, segment(x, i_x, x, i_x, t_last - t), t_last);
    }
    (*m).has_prev = true;
    (*m).t_prev = t_last;
    (*m).x_prev = x;
    (*m).i_prev = i_x;
    (*m).prev_estimated = !descent.exact;
    (*m).prev_transparent = point_at(x).w <= 0.0;
    (*m).last_fine = no_brick();
    (*m).has_border = false;
    (*m).t = t_next;
}

// Crosses a region with nothing resident (only before the root brick exists) to t_next: as transparent,
// with no previous sample to join.
fn cross_nothing(m: ptr<function, March>, t_next: f32) {
    (*m).has_prev = false;
    (*m).prev_transparent = true;
    (*m).last_fine = no_brick();
    (*m).has_border = false;
    (*m).t = t_next;
}
