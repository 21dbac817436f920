// One ray (the CPU's render/caster/march.rs): take up its state, clip it to the volume, then node by node
// — locate the node at the level of detail the cone wants (descend.wgsl), in a still pass stop where its
// data is not all resident (feedback.wgsl), and integrate it: a uniform region in one segment
// (segment.wgsl), a data node sample by sample through its bricks (sample.wgsl).

// A ray in tree space (the tree cube [0,1]³), clipped to the volume: p(t) = origin + dir·t for t in
// [t_near, t_far], t the world distance along the camera ray; view_dir the world direction, for shading.
struct TreeRay {
    origin: vec3<f32>,
    dir: vec3<f32>,
    inv_dir: vec3<f32>,
    view_dir: vec3<f32>,
    // The scattering model's relative phase towards the eye: the same for every sample of the ray.
    phase: f32,
    t_near: f32,
    t_far: f32,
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
            write_pixel(pixel, accum_of(state));
            return;
        }
        resumed = state.status == RAY_STOPPED;
    }
    tally(STAT_RAYS, 1u);
    let camera = camera_ray(px, py);
    // Clip to the real volume [0, world_hi].
    let inv_world = safe_recip(camera.direction);
    let a = (vec3<f32>(0.0) - camera.origin) * inv_world;
    let b = (frame.world_hi.xyz - camera.origin) * inv_world;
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
    let dir = camera.direction * frame.tree_from_world.xyz;
    let ray = TreeRay(camera.origin * frame.tree_from_world.xyz, dir, safe_recip(dir), camera.direction, phase_towards(camera.direction), t_near, t_far);
    var m = march_start(t_near);
    if resumed {
        m = march_resumed(state);
    }
    let stopped = march(&m, ray);
    tally(STAT_SAMPLES, m.samples);
    // The image of a pass is what every ray has accumulated so far.
    write_pixel(pixel, m.acc);
    if still {
        save_ray(pixel, m, stopped);
    }
}

// A still pass's ray stops at t, the entry of `descent`'s node: what it needs to go on is stamped as used,
// and the value it last sampled is kept as the border the resumed march starts from (the CPU's
// Marching::stopped).
fn stop_at(m: ptr<function, March>, ray: TreeRay, descent: Descent, t: f32) {
    let p = ray.origin + ray.dir * t;
    stamp_stop(p, descent);
    if (*m).last_fine.valid || (*m).has_border {
        (*m).border_x = last_data_value((*m).last_fine, (*m).last_coarse, (*m).border_x, p, t);
        (*m).has_border = true;
    }
}

// Marches from m.t until the ray leaves the volume, becomes opaque or, in a still pass, reaches data that
// is not resident (returns true: the ray stopped there).
fn march(m: ptr<function, March>, ray: TreeRay) -> bool {
    // A bound on the work of one ray (m.budget): t grows by at least one step per iteration, so it never
    // binds on sane input, but a ray that cannot advance (f32 step below t's resolution) must not hang the
    // device.
    var stopped = false;
    loop {
        if (*m).finished || !((*m).t <= ray.t_far && 1.0 - (*m).acc.transmittance < frame.termination_opacity) || (*m).budget == 0u {
            break;
        }
        (*m).budget = (*m).budget - 1u;
        let t = (*m).t;
        let descent = descend(ray.origin + ray.dir * t, lod_level(t), (*m).x_prev, (*m).has_prev);
        var exit = min(exit_distance(ray.origin, ray.inv_dir, descent.lo, descent.size), ray.t_far);
        // With a lens a data node is marched in pieces on which the level is monotone (lod_piece_end).
        if descent.kind == LOCATED_DATA {
            exit = lod_piece_end(t, exit, descent.level);
        }
        if frame.still != 0u && !all_resident(descent, t, exit) {
            // Stop before sampling anything here; what the ray needs to go on is stamped as used.
            stop_at(m, ray, descent, t);
            stopped = true;
            break;
        }
        // Where a shadow cone of a still pass meets missing data, the ray stops where it entered this
        // node, as if the node's own data had been missing: resumed there, it repeats the same operations.
        let entry = *m;
        shadow_missed = false;
        if descent.kind == LOCATED_NOTHING {
            cross_nothing(m, next_sample_after(exit, t, ray.t_near));
        } else if descent.kind == LOCATED_UNIFORM {
            integrate_uniform(m, ray, descent, exit);
        } else {
            march_data(m, ray, descent, exit);
        }
        if shadow_missed {
            let samples = (*m).samples;
            let budget = (*m).budget;
            *m = entry;
            (*m).samples = samples;
            (*m).budget = budget;
            stop_at(m, ray, descent, t);
            stopped = true;
            break;
        }
    }
    return stopped;
}
