// What rays report (the CPU's render/caster/feedback.rs): every tile and brick slot a ray uses is stamped
// with the frame number, every node it missed gets request bits (REQUEST_SUBDIVIDE, REQUEST_BRICK) — the
// inputs of the compaction stages — and in a still pass each stopping ray records itself as the first
// pixel to need what it needs, so that the host lists the feedback in ray order.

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
    let needs_coarse = d.level > 0u && lod_fine_weight(lod_coarsest_on(lod_line(t, exit), t, exit), d.level) < 1.0;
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
