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

// lod::Lod::march_step: the step inside a data node of node_level entered at continuous level `level`.
fn lod_march_step(node_level: u32, level: f32) -> f32 {
    if node_level == frame.finest && level > f32(frame.finest) {
        return level_step(min(lod_target_of(level), frame.level_cap));
    }
    return level_step(node_level);
}
