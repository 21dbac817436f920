// The level-of-detail rule of gigavox::render::lod, function for function.

fn level_step(level: u32) -> f32 {
    return frame.level_step[level / 4u][level % 4u];
}

// lod::Lod::level: the continuous level at distance t.
fn lod_level(t: f32) -> f32 {
    return lod_level_of_footprint(cone(t));
}

// lod::Lod::level_of_footprint: the continuous level for a cone of diameter c (a pixel's or a shadow's).
fn lod_level_of_footprint(c: f32) -> f32 {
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
    return lod_chord(lod_level(t_entry), lod_level(t_exit), t_entry, t_exit);
}

// lod::LodLine::chord: through (t_entry, l0) and (t_exit, l1).
fn lod_chord(l0: f32, l1: f32, t_entry: f32, t_exit: f32) -> LodLine {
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

// lod::Lod::has_lens: λ is unimodal along a ray (rises to the focus, then falls) instead of non-increasing.
fn lod_has_lens() -> bool {
    return frame.coc_scale > 0.0;
}

// lod::Lod::level_footprint: the footprint at which λ = level, N^(level_offset − level).
fn lod_level_footprint(level: u32) -> f32 {
    return exp(min((frame.level_offset - f32(level)) / frame.inv_ln_n, MAX_FOOTPRINT_EXPONENT));
}

// lod::Lod::piece_end: where the piece of a data node of node_level entered at t ends: its exit without a
// lens; else at the focus, or sooner where λ crosses node_level rising, node_level − 1 falling, or the
// cap, so that λ is monotone and spans at most one level inside.
fn lod_piece_end(t: f32, exit: f32, node_level: u32) -> f32 {
    if !lod_has_lens() {
        return exit;
    }
    var end = exit;
    if t < frame.focus {
        end = lod_cut(t, end, frame.focus);
        let s = frame.cone_slope - frame.coc_scale;
        if s < 0.0 {
            let c0 = frame.cone_base + frame.coc_scale * frame.focus;
            end = lod_cut(t, end, (lod_level_footprint(node_level) - c0) / s);
            end = lod_cut(t, end, (lod_level_footprint(frame.level_cap) - c0) / s);
        }
    } else {
        let s = frame.cone_slope + frame.coc_scale;
        let c0 = frame.cone_base - frame.coc_scale * frame.focus;
        end = lod_cut(t, end, (lod_level_footprint(frame.level_cap) - c0) / s);
        if node_level > 0u {
            end = lod_cut(t, end, (lod_level_footprint(node_level - 1u) - c0) / s);
        }
    }
    return end;
}

// The piece end `end` cut at t_cross if that lies strictly inside (t, end).
fn lod_cut(t: f32, end: f32, t_cross: f32) -> f32 {
    if t_cross > t && t_cross < end {
        return t_cross;
    }
    return end;
}

// lod::Lod::coarsest_on: the lowest value of `line` over a piece [t0, t1].
fn lod_coarsest_on(line: LodLine, t0: f32, t1: f32) -> f32 {
    if lod_has_lens() {
        return min(lod_line_level(line, t0), lod_line_level(line, t1));
    }
    return lod_line_level(line, t1);
}

// lod::Lod::finest_on: the highest value of `line` over a piece [t0, t1].
fn lod_finest_on(line: LodLine, t0: f32, t1: f32) -> f32 {
    if lod_has_lens() {
        return max(lod_line_level(line, t0), lod_line_level(line, t1));
    }
    return lod_line_level(line, t0);
}

// lod::Lod::march_step: the step inside a data node of node_level whose finest continuous level on the
// piece marched is `level`.
fn lod_march_step(node_level: u32, level: f32) -> f32 {
    if node_level == frame.finest && level > f32(frame.finest) {
        return level_step(min(lod_target_of(level), frame.level_cap));
    }
    return level_step(node_level);
}
