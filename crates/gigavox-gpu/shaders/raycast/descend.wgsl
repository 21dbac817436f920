// kd-restart (the CPU's render/caster/descend.rs): from the root down to the node containing a point at
// the level of detail the pixel's cone wants, or as far as the resident tree allows, stopping early at
// terminal, constant and transparent nodes. Unlike the CPU's, it stamps what an interactive frame uses
// and files its requests on the way (feedback.wgsl), and keeps no path (stamp_stop walks it again).

const LOCATED_NOTHING: u32 = 0u;
const LOCATED_UNIFORM: u32 = 1u;
const LOCATED_DATA: u32 = 2u;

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

// The two finest bricks a descent has found on its way down: only they are ever sampled.
struct Found {
    best: BrickRef,
    // best's parent's brick, when best's parent has one.
    parent_of_best: BrickRef,
    // The current node has a brick.
    here: bool,
}

// kd-restart: from the root down to the node containing p at the wanted level, or as far as the resident
// tree allows. x_prev is the previous sample's coordinate (for transparent skips) when has_prev.
fn descend(p: vec3<f32>, level_wanted: f32, x_prev: f32, has_prev: bool) -> Descent {
    let target_lvl = lod_target_of(level_wanted);
    let n = frame.n;
    var node_index = 0u;
    var lo = vec3<f32>(0.0);
    var size = 1.0;
    var found = Found(no_brick(), no_brick(), false);
    tally(STAT_DESCENTS, 1u);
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
    d.level = 0u;
    d.has_parent = false;
    d.parent_index = 0u;
    d.parent_has_brick = false;
    loop {
        // level ≤ finest < MAX_LEVELS (the host checks the tree depth).
        tally(STAT_LEVELS + d.level, 1u);
        let node = nodes[node_index];
        d.lo = lo;
        d.size = size;
        if located_uniform(&d, node, ranges[node_index], noisy, x_prev, has_prev) {
            return d;
        }
        note_brick(&found, node, lo, size, d.level, coords);
        if d.level >= target_lvl || (node.x & NODE_TERMINAL_BIT) != 0u {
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
        d.has_parent = true;
        d.parent_index = node_index;
        d.parent_has_brick = found.here;
        node_index = tile * frame.tile_nodes + c.x + n * (c.y + n * c.z);
        d.level = d.level + 1u;
    }
    located_data(&d, found, node_index, level_wanted, stamp);
    return d;
}

// Whether `node` (its packed range `packed`) is one transfer-function coordinate throughout — a constant
// node, or a data node whose windowed range (widened by the noise where noisy) is transparent — and if so
// records that in d.
fn located_uniform(d: ptr<function, Descent>, node: vec2<u32>, packed: u32, noisy: bool, x_prev: f32, has_prev: bool) -> bool {
    let x_range = windowed_range(packed);
    if (node.x & NODE_CONSTANT_BIT) != 0u {
        (*d).kind = LOCATED_UNIFORM;
        (*d).x = apply_window(bitcast<f32>(node.y));
        (*d).exact = true;
        return true;
    }
    let w_range = noise_widened(x_range, noisy);
    if is_transparent(w_range.x, w_range.y) {
        var x = x_range.x;
        if has_prev {
            x = clamp(x_prev, x_range.x, x_range.y);
        }
        (*d).kind = LOCATED_UNIFORM;
        (*d).x = x;
        (*d).exact = false;
        return true;
    }
    return false;
}

// Notes the brick of `node` (at tree-space box lo, size, on `level`, integer coordinates `coords`), if it
// has one, as the finest found.
fn note_brick(found: ptr<function, Found>, node: vec2<u32>, lo: vec3<f32>, size: f32, level: u32, coords: vec3<u32>) {
    (*found).here = node.y != NODE_NO_BRICK;
    if (*found).here {
        let slot = vec3<u32>(node.y, node.y >> SLOT_COORD_BITS, node.y >> (2u * SLOT_COORD_BITS)) & vec3<u32>(SLOT_COORD_MASK);
        let slot_index = slot.x + frame.slot_grid_x * (slot.y + frame.slot_grid_y * slot.z);
        if (*found).best.valid && (*found).best.level + 1u == level {
            (*found).parent_of_best = (*found).best;
        } else {
            (*found).parent_of_best = no_brick();
        }
        (*found).best = BrickRef(vec3<f32>(slot) * f32(frame.edge), slot_index, lo, 1.0 / size, level, true, coords);
    }
}

// The end of a descent below any uniform node, at pool index node_index: the bricks it samples (stamped
// in an interactive frame) and the requests for what it misses there.
fn located_data(d: ptr<function, Descent>, found: Found, node_index: u32, level_wanted: f32, stamp: bool) {
    let level = (*d).level;
    // Bricks are requested only where they would be sampled: the deepest node's, and its parent's for the
    // blend between the two levels (as on the CPU: asking for ancestors would churn the pool).
    if !found.here {
        request(node_index, REQUEST_BRICK);
    } else if (*d).has_parent && !(*d).parent_has_brick && level_wanted < f32(level) {
        request((*d).parent_index, REQUEST_BRICK);
    }
    // lo, size, level and the parent were recorded for the deepest node at the top of its iteration.
    (*d).complete = (*d).complete && found.here;
    (*d).fine = found.best;
    if !found.best.valid {
        (*d).kind = LOCATED_NOTHING;
        return;
    }
    (*d).kind = LOCATED_DATA;
    // Blend only when the sampled brick is the deepest node's own (not a fallback ancestor's). Only the
    // bricks sampled count as used.
    if found.best.level == level {
        (*d).coarse = found.parent_of_best;
    }
    if stamp {
        stamp_slot(found.best.slot);
        if (*d).coarse.valid {
            stamp_slot((*d).coarse.slot);
        }
    }
}
