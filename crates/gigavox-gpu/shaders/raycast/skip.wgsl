// Empty-space skipping inside a brick: runs of macro cells the transfer function makes transparent are
// jumped over in one step (the CPU's render/caster/skip.rs).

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
    var r = noise_widened(windowed_range(ranges[frame.cell_base + fine.slot * cells + k.x + per * (k.y + per * k.z)]), noisy);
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
