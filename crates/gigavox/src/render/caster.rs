//! The CPU ray caster: GigaVoxels' rendering on rayon, and the reference the GPU backend must match.
//!
//! Per ray (all in one pass over the image, bands of rows in parallel):
//! 1. Clip to the volume's real bounds (world box); outside it there is nothing.
//! 2. March sample positions `t_k` along the ray. At each new node, *kd-restart*: descend from the root to
//!    the node containing `p(t)` at the fine level of the level-of-detail rule ([`super::lod`]) for the
//!    pixel's cone at `t`. No stack: the next node is found again from the root.
//! 3. Stop descending early where the tree ends (terminal), where the children are not resident (a
//!    *subdivision request*), at a constant node (integrated in closed form), or at a node whose value
//!    range the transfer function makes transparent (skipped without touching a brick).
//! 4. In a data node, sample its brick (or, if it is absent — a *brick request* — the finest resident
//!    ancestor's) every `step_voxels` voxels of that level until the ray leaves the node, blending with the
//!    parent level's brick by the fractional level of detail (quadrilinear filtering: no popping). What
//!    the march needs is set up once per node: brick coordinates linear in `t`, the level's chord
//!    (no logarithm per sample), whether the parent is needed at all. Shading reads the bricks'
//!    precomputed normals, blended like the values.
//! 5. Composite front to back with pre-integrated segments; stop at `termination_opacity`.
//!
//! Every tile and brick slot a ray uses is stamped with the frame number; each stamp or request that is new
//! this frame goes to the thread's feedback lists, which are merged after the frame.

use std::sync::atomic::Ordering;

use glam::{Vec3, Vec4};
use rayon::prelude::*;

use super::camera::{RayGenerator, intersect_box};
use super::lod::{Lod, LodLine, fine_weight, target_of};
use super::shading::phong;
use super::transfer::{Segment, TfTables, Window};
use super::{Image, RenderSettings, RenderStats, Shading, View};
use crate::brick::{BrickLayout, CELL_VOXELS, Normal, sample_normal, sample_trilinear};
use crate::node::unpack_range;
use crate::pool::{CpuPools, Feedback, Request, RequestKind};
use crate::tree::child_index;
use crate::volume::VolumeInfo;

/// Edge of the square pixel tiles rays are cast in, and the height of the bands of rows that are the
/// parallel work items: small enough to balance load across threads, large enough for cache reuse.
const TILE: usize = 16;

/// What every ray of one frame shares.
struct FrameConstants<'a> {
    pools: &'a CpuPools,
    rays: RayGenerator,
    tf: &'a TfTables,
    window: Window,
    settings: RenderSettings,
    frame: u32,
    world_hi: Vec3,
    /// World → tree space (the tree cube `[0,1]³`), per axis.
    tree_from_world: Vec3,
    /// The level-of-detail rule: levels, blend weights, steps, the gradient scale.
    lod: Lod,
    n: u32,
    brick_size: f32,
    edge: usize,
    /// Macro cells per brick axis.
    cells_per_axis: usize,
}

/// Per-thread feedback and counters.
#[derive(Default)]
struct Scratch {
    used_tiles: Vec<u32>,
    used_slots: Vec<u32>,
    requests: Vec<Request>,
    stats: RenderStats,
}

impl Scratch {
    fn merge(mut self, mut other: Scratch) -> Scratch {
        self.used_tiles.append(&mut other.used_tiles);
        self.used_slots.append(&mut other.used_slots);
        self.requests.append(&mut other.requests);
        self.stats.merge(&other.stats);
        self
    }
}

/// A brick to sample: its voxels and the tree-space box of its node.
#[derive(Clone, Copy)]
struct BrickRef<'a> {
    /// Slot index, for the usage stamp.
    slot: u32,
    voxels: &'a [u16],
    normals: &'a [Normal],
    /// Macro-cell ranges of the brick, for skipping transparent cells inside it.
    cells: &'a [u32],
    lo: Vec3,
    inv_size: f32,
    level: u32,
}

/// Where a descent ended.
enum Located<'a> {
    /// A region of one transfer-function coordinate: constant nodes (`exact`: the field is `x` throughout),
    /// and data nodes whose whole range is transparent (`x` is the range value nearest the previous
    /// sample, standing in for values that only matter at the region's two ends).
    Uniform { x: f32, exact: bool },
    /// A data region sampled from `fine`, blended with `coarse` (its parent) when present.
    Data {
        fine: BrickRef<'a>,
        coarse: Option<BrickRef<'a>>,
    },
    /// Nothing resident at all (only before the root brick exists): treated as transparent.
    Nothing,
}

struct Descent<'a> {
    located: Located<'a>,
    /// Tree-space box of the deepest node reached: the ray samples this result until it leaves it.
    lo: Vec3,
    size: f32,
}

/// The previous sample of a ray: position, transfer-function coordinate and its integral entry.
#[derive(Clone, Copy)]
struct Prev {
    t: f32,
    x: f32,
    integral: Vec4,
    /// `x` stands in for an unknown value (the end of a skipped transparent node).
    estimated: bool,
}

/// Brick coordinates along a ray inside one node: `c(t) = c0 + dc·t`, with no per-sample transform.
#[derive(Clone, Copy)]
struct BrickLine {
    c0: Vec3,
    dc: Vec3,
}

impl BrickLine {
    #[inline]
    fn at(&self, t: f32) -> Vec3 {
        self.c0 + self.dc * t
    }
}

/// Renders `view` from `pools`, stamping usage with `frame`. Returns the image, the deduplicated
/// feedback, and the frame's counters. Clears the request flags it reports.
pub fn render(
    pools: &CpuPools,
    info: &VolumeInfo,
    view: &View,
    frame: u32,
) -> (Image, Feedback, RenderStats) {
    let start = std::time::Instant::now();
    let rays = view
        .camera
        .rays(view.width, view.height)
        .expect("View cameras are validated when built");
    let tree = info.tree;
    let constants = FrameConstants {
        pools,
        rays,
        tf: &view.tf,
        window: view.window,
        settings: view.settings,
        frame,
        world_hi: info.world_extent(),
        tree_from_world: info.tree_extent().recip(),
        lod: Lod::new(info, &view.settings, &rays),
        n: tree.n,
        brick_size: tree.brick_size as f32,
        edge: BrickLayout::new(tree.brick_size).edge(),
        cells_per_axis: crate::brick::cells_per_axis(tree.brick_size),
    };
    let width = view.width as usize;
    let pixels = width * view.height as usize;
    let mut rgba = vec![[0.0f32; 4]; pixels];
    let mut depth = vec![f32::INFINITY; pixels];
    let scratch = rgba
        .par_chunks_mut(width * TILE)
        .zip(depth.par_chunks_mut(width * TILE))
        .enumerate()
        .fold(
            Scratch::default,
            |mut scratch, (band, (colour_rows, depth_rows))| {
                // Pixels in square tiles: neighbouring rays walk the same nodes and bricks, so a tile's rays
                // find them in cache.
                let rows = colour_rows.len() / width;
                for x0 in (0..width).step_by(TILE) {
                    for y in 0..rows {
                        for x in x0..(x0 + TILE).min(width) {
                            let i = y * width + x;
                            let (c, t) =
                                constants.cast(x as u32, (band * TILE + y) as u32, &mut scratch);
                            colour_rows[i] = c;
                            depth_rows[i] = t;
                        }
                    }
                }
                scratch
            },
        )
        .reduce(Scratch::default, Scratch::merge);
    let Scratch {
        mut used_tiles,
        mut used_slots,
        mut requests,
        mut stats,
    } = scratch;
    // Two threads may both see a stamp change in the same frame: deduplicate.
    used_tiles.sort_unstable();
    used_tiles.dedup();
    used_slots.sort_unstable();
    used_slots.dedup();
    requests.dedup();
    pools.clear_requests(&requests);
    stats.seconds = start.elapsed().as_secs_f64();
    let feedback = Feedback {
        frame,
        used_tiles,
        used_slots,
        requests,
        bytes_read_back: 0,
    };
    (
        Image {
            width: view.width,
            height: view.height,
            rgba,
            depth,
        },
        feedback,
        stats,
    )
}

impl FrameConstants<'_> {
    /// One ray: premultiplied RGBA over the background, and its depth.
    fn cast(&self, px: u32, py: u32, scratch: &mut Scratch) -> ([f32; 4], f32) {
        scratch.stats.rays += 1;
        let ray = self.rays.ray_at(px, py, self.settings.subpixel);
        let bg = self.settings.background;
        let Some((t_near, t_far)) = intersect_box(&ray, Vec3::ZERO, self.world_hi) else {
            return (bg, f32::INFINITY);
        };
        let origin = ray.origin * self.tree_from_world;
        let dir = ray.direction * self.tree_from_world;
        let inv_dir = dir.recip();
        let view_dir = ray.direction;
        let shaded = self.settings.shading == Shading::Phong;

        let mut colour = Vec3::ZERO;
        let mut transmittance = 1.0f32;
        let mut depth = f32::INFINITY;
        let done_opacity = self.settings.termination_opacity;
        let mut prev: Option<Prev> = None;
        // The previous sample may be transparent (σ = 0): only then can a transparent cell be skipped.
        let mut prev_transparent = true;
        // The data region the ray just left, whose brick border still covers the next half voxel.
        let mut last_data: Option<(BrickRef, Option<BrickRef>)> = None;
        let mut t = t_near;

        let mut composite = |seg: Segment, t: f32, colour: &mut Vec3, transmittance: &mut f32| {
            if seg.alpha > 0.0 {
                *colour += Vec3::from(seg.rgb) * (*transmittance * seg.alpha);
                *transmittance *= 1.0 - seg.alpha;
                if depth.is_infinite() && 1.0 - *transmittance >= self.settings.depth_opacity {
                    depth = t;
                }
            }
        };

        'ray: while t <= t_far && 1.0 - transmittance < done_opacity {
            let level_wanted = self.lod.level(t);
            let p = origin + dir * t;
            let descent = self.descend(p, level_wanted, prev.map(|q| q.x), scratch);
            let exit = exit_distance(origin, inv_dir, descent.lo, descent.size).min(t_far);
            match descent.located {
                Located::Nothing => {
                    prev = None;
                    prev_transparent = true;
                    last_data = None;
                    t = self.next_sample_after(exit, t, t_near);
                }
                Located::Uniform { x, exact } => {
                    // Entering a transparent data node: its first sample lies within a step of the region
                    // just left, whose brick border holds the true value there.
                    let x_here = match (exact, last_data) {
                        (false, Some((fine, coarse))) => self.window.apply(self.value_at(
                            &fine,
                            coarse.as_ref(),
                            p,
                            self.lod.level(t),
                        )),
                        _ => x,
                    };
                    let i_here = self.tf.integral_at(x_here);
                    if let Some(q) = prev {
                        composite(
                            self.tf.segment(q.x, q.integral, x_here, i_here, t - q.t),
                            t,
                            &mut colour,
                            &mut transmittance,
                        );
                    }
                    // Every sample inside is x (a constant node) or transparent (a skipped data node):
                    // integrate to the last grid point inside in one segment, and resume on the grid of
                    // the level wanted at the exit.
                    let t_next = self.next_sample_after(exit, t, t_near);
                    let t_last = (t_next - self.lod.step(self.lod.target_level(exit))).max(t);
                    let i_x = self.tf.integral_at(x);
                    if t_last > t {
                        composite(
                            self.tf.segment(x, i_x, x, i_x, t_last - t),
                            t_last,
                            &mut colour,
                            &mut transmittance,
                        );
                    }
                    // A skipped node's value at its last sample is not known; the next data region
                    // reads it from its own border (see below).
                    prev = Some(Prev {
                        t: t_last,
                        x,
                        integral: i_x,
                        estimated: !exact,
                    });
                    prev_transparent = self.tf.point_at(x).w <= 0.0;
                    last_data = None;
                    t = t_next;
                }
                Located::Data { fine, coarse } => {
                    let step = self.lod.step(fine.level);
                    // The level along the ray inside this node: its chord, exact at entry and exit.
                    let line = self.lod.line(t, exit);
                    // The level of detail only coarsens along a ray: if the fine level's weight is still 1
                    // where the ray leaves the node, no sample here blends, and the coarse brick is idle.
                    let coarse = coarse.filter(|_| fine_weight(line.level(exit), fine.level) < 1.0);
                    let fine_line = self.brick_line(&fine, origin, dir);
                    let coarse_line = coarse.as_ref().map(|c| self.brick_line(c, origin, dir));
                    // The macro cell last found to hold visible values: no need to check it again.
                    let mut visible_cell = usize::MAX;
                    if let Some(q) = prev.as_mut().filter(|q| q.estimated) {
                        let at = origin + dir * q.t;
                        q.x = self.window.apply(self.value_at(
                            &fine,
                            coarse.as_ref(),
                            at,
                            self.lod.level(q.t),
                        ));
                        q.integral = self.tf.integral_at(q.x);
                        q.estimated = false;
                        prev_transparent = self.tf.point_at(q.x).w <= 0.0;
                    }
                    loop {
                        if prev_transparent
                            && let Some(t_skip) = self.skip_transparent_cell(
                                &fine,
                                &fine_line,
                                coarse.is_some().then_some(&line),
                                prev.as_ref(),
                                (t, exit, step),
                                &mut visible_cell,
                            )
                        {
                            t = t_skip;
                        }
                        let c_fine = fine_line.at(t);
                        let mut value = sample_trilinear(fine.voxels, self.edge, c_fine.to_array());
                        // The coarse level's brick coordinates and the fine level's weight, if blending.
                        let mut blend = None;
                        if let (Some(cb), Some(cl)) = (&coarse, &coarse_line) {
                            let w = fine_weight(line.level(t), fine.level);
                            if w < 1.0 {
                                let c_coarse = cl.at(t);
                                let vc =
                                    sample_trilinear(cb.voxels, self.edge, c_coarse.to_array());
                                value = vc + (value - vc) * w;
                                blend = Some((cb, c_coarse, w));
                            }
                        }
                        scratch.stats.samples += 1;
                        let x = self.window.apply(value);
                        let i_x = self.tf.integral_at(x);
                        if let Some(q) = prev {
                            let mut seg = self.tf.segment(q.x, q.integral, x, i_x, t - q.t);
                            if shaded && seg.alpha > 1e-4 {
                                let n = Vec3::from(sample_normal(
                                    fine.normals,
                                    self.edge,
                                    c_fine.to_array(),
                                ));
                                let n = match blend {
                                    Some((cb, c_coarse, w)) => {
                                        let nc = Vec3::from(sample_normal(
                                            cb.normals,
                                            self.edge,
                                            c_coarse.to_array(),
                                        ));
                                        nc + (n - nc) * w
                                    }
                                    None => n,
                                };
                                seg.rgb = phong(seg.rgb, n * self.lod.gradient_scale, view_dir);
                            }
                            // A segment that absorbs nothing has σ = 0 at its back end (σ ≥ 0): the cheap
                            // test that lets the next sample try to skip a transparent cell.
                            prev_transparent = seg.alpha <= 0.0;
                            composite(seg, t, &mut colour, &mut transmittance);
                        }
                        prev = Some(Prev {
                            t,
                            x,
                            integral: i_x,
                            estimated: false,
                        });
                        t += step;
                        if 1.0 - transmittance >= done_opacity {
                            break 'ray;
                        }
                        if t > exit {
                            break;
                        }
                    }
                    last_data = Some((fine, coarse));
                }
            }
        }
        // Premultiplied "over" the background.
        let rgba = [
            colour.x + transmittance * bg[0],
            colour.y + transmittance * bg[1],
            colour.z + transmittance * bg[2],
            (1.0 - transmittance) + transmittance * bg[3],
        ];
        (rgba, depth)
    }

    /// The first sample position after a region ending at `exit` that was entered at `t`: on the step grid
    /// (measured from the volume entry `t_near`) of the level wanted at `exit`. Step lengths of successive
    /// levels divide each other, so the grids are nested and the positions agree with the samples a
    /// finer-level march would take (the dense reference's, when the finest level is forced).
    #[inline]
    fn next_sample_after(&self, exit: f32, t: f32, t_near: f32) -> f32 {
        let step = self.lod.step(self.lod.target_level(exit));
        // A hair of tolerance keeps a grid point that lies on the exit from being taken twice.
        let k = ((exit - t_near) / step + 1e-4).floor() + 1.0;
        (t_near + k * step).max(t + step)
    }

    /// kd-restart: from the root down to the node containing `p` at the wanted level, or as far as the
    /// resident tree allows. `x_prev` is the previous sample's coordinate (for transparent skips).
    fn descend(
        &self,
        p: Vec3,
        level_wanted: f32,
        x_prev: Option<f32>,
        scratch: &mut Scratch,
    ) -> Descent<'_> {
        let pools = self.pools;
        let target = target_of(level_wanted);
        let n = self.n;
        let mut node_index = 0u32;
        let mut level = 0u32;
        let mut lo = Vec3::ZERO;
        let mut size = 1.0f32;
        let mut best: Option<BrickRef> = None;
        let mut parent_of_best: Option<BrickRef> = None;
        let mut deepest_has_brick;
        // The node above the current one, and whether it has a brick.
        let mut parent_index: Option<(u32, bool)> = None;
        scratch.stats.descents += 1;
        self.stamp_tile(0, scratch);
        loop {
            if scratch.stats.nodes_visited.len() <= level as usize {
                scratch.stats.nodes_visited.resize(level as usize + 1, 0);
            }
            scratch.stats.nodes_visited[level as usize] += 1;
            let node = pools.nodes[node_index as usize];
            let (r_lo, r_hi) = unpack_range(pools.ranges[node_index as usize]);
            let x_lo = self.window.apply(r_lo as f32 / 65535.0);
            let x_hi = self.window.apply(r_hi as f32 / 65535.0);
            if node.is_constant() {
                let x = self.window.apply(node.constant_value());
                return Descent {
                    located: Located::Uniform { x, exact: true },
                    lo,
                    size,
                };
            }
            if self.tf.is_transparent(x_lo, x_hi) {
                let x = x_prev.map_or(x_lo, |x| x.clamp(x_lo, x_hi));
                return Descent {
                    located: Located::Uniform { x, exact: false },
                    lo,
                    size,
                };
            }
            let here = node.brick().map(|slot| BrickRef {
                slot: pools.layout.slot_index(slot),
                voxels: pools.brick(slot),
                normals: pools.normals(pools.layout.slot_index(slot)),
                cells: pools.cells(pools.layout.slot_index(slot)),
                lo,
                inv_size: 1.0 / size,
                level,
            });
            deepest_has_brick = here.is_some();
            if let Some(b) = here {
                parent_of_best = if best.is_some_and(|pb| pb.level + 1 == level) {
                    best
                } else {
                    None
                };
                best = Some(b);
            }
            if level >= target || node.is_terminal() {
                break;
            }
            let tile = node.child_tile();
            if tile == 0 {
                self.request(node_index, RequestKind::Subdivide, scratch);
                break;
            }
            self.stamp_tile(tile, scratch);
            let rel = (p - lo) * (n as f32 / size);
            let c = rel.as_uvec3().min(glam::UVec3::splat(n - 1));
            let c = [
                if rel.x < 0.0 { 0 } else { c.x },
                if rel.y < 0.0 { 0 } else { c.y },
                if rel.z < 0.0 { 0 } else { c.z },
            ];
            size /= n as f32;
            lo += Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32) * size;
            parent_index = Some((node_index, deepest_has_brick));
            node_index = tile * pools.layout.tile_nodes + child_index(n, c);
            level += 1;
        }
        // Bricks are requested only where they would be sampled: the deepest node's, and its parent's
        // for the blend between the two levels. Ancestors higher up are never needed again once a finer
        // brick is resident, so asking for them would only churn the pool.
        if !deepest_has_brick {
            self.request(node_index, RequestKind::Brick, scratch);
        } else if let Some((parent, false)) = parent_index
            && level_wanted < level as f32
        {
            self.request(parent, RequestKind::Brick, scratch);
        }
        // Only the bricks a ray samples count as used: ancestors passed on the way down may be evicted
        // (the root's brick, pinned, is the last fallback).
        let located = match best {
            // Blend only when the sampled brick is the deepest node's own (not a fallback ancestor's).
            Some(fine) => {
                let coarse = if fine.level == level {
                    parent_of_best
                } else {
                    None
                };
                self.stamp_slot(fine.slot, scratch);
                if let Some(c) = &coarse {
                    self.stamp_slot(c.slot, scratch);
                }
                Located::Data { fine, coarse }
            }
            None => Located::Nothing,
        };
        Descent { located, lo, size }
    }

    /// Empty-space skipping inside a brick: when the macro cell at `t` holds only values the transfer
    /// function makes transparent, and the previous sample is transparent too, every segment until the
    /// last grid point inside the cell contributes nothing — returns that point, so the march resumes there
    /// without sampling in between. The image is the same as without skipping. Only where the level of
    /// detail does not blend (a blend would mix in the coarser brick, whose cells are not checked):
    /// `blend_line` is the node's level line when a coarse brick is present.
    #[inline]
    fn skip_transparent_cell(
        &self,
        fine: &BrickRef,
        fine_line: &BrickLine,
        blend_line: Option<&LodLine>,
        prev: Option<&Prev>,
        (t, exit, step): (f32, f32, f32),
        visible_cell: &mut usize,
    ) -> Option<f32> {
        let c = fine_line.at(t);
        let per = self.cells_per_axis;
        let cell_of =
            |v: f32| ((((v - 1.0) * (1.0 / CELL_VOXELS as f32)).max(0.0)) as usize).min(per - 1);
        let k = [cell_of(c.x), cell_of(c.y), cell_of(c.z)];
        let cell = k[0] + per * (k[1] + per * k[2]);
        if cell == *visible_cell {
            return None;
        }
        let (lo, hi) = unpack_range(fine.cells[cell]);
        let (mut x_lo, mut x_hi) = (
            self.window.apply(lo as f32 / 65535.0),
            self.window.apply(hi as f32 / 65535.0),
        );
        if !self.tf.is_transparent(x_lo, x_hi) {
            *visible_cell = cell;
            return None;
        }
        if let Some(q) = prev {
            x_lo = x_lo.min(q.x);
            x_hi = x_hi.max(q.x);
            if !self.tf.is_transparent(x_lo, x_hi) {
                return None;
            }
        }
        // Where the ray leaves the cell, in brick coordinates (`c` moves by `dc` per unit of t).
        let dc = fine_line.dc;
        let region_hi = self.brick_size + 1.0;
        let mut t_cell = exit;
        for a in 0..3 {
            let cell_lo = 1.0 + (k[a] * CELL_VOXELS) as f32;
            let cell_hi = (cell_lo + CELL_VOXELS as f32).min(region_hi);
            let d = dc[a];
            if d > 0.0 {
                t_cell = t_cell.min(t + (cell_hi - c[a]) / d);
            } else if d < 0.0 {
                t_cell = t_cell.min(t + (cell_lo - c[a]) / d);
            }
        }
        let steps = ((t_cell - t) / step).floor();
        if steps < 1.0 {
            return None;
        }
        let t_last = t + steps * step;
        // The level of detail coarsens along the ray: no blend at the far end means none in between.
        if blend_line.is_some_and(|l| fine_weight(l.level(t_last), fine.level) < 1.0) {
            return None;
        }
        Some(t_last)
    }

    /// The field at `p` at continuous level `level`: the fine brick, blended with its parent (quadrilinear
    /// filtering). For the odd sample outside a node's march (the ends of skipped regions).
    #[inline]
    fn value_at(&self, fine: &BrickRef, coarse: Option<&BrickRef>, p: Vec3, level: f32) -> f32 {
        let v = sample_trilinear(
            fine.voxels,
            self.edge,
            self.brick_coords(fine, p).to_array(),
        );
        match coarse {
            Some(c) => {
                let w = fine_weight(level, fine.level);
                if w < 1.0 {
                    let vc =
                        sample_trilinear(c.voxels, self.edge, self.brick_coords(c, p).to_array());
                    vc + (v - vc) * w
                } else {
                    v
                }
            }
            None => v,
        }
    }

    /// Brick coordinates of tree-space point `p` in `brick`: the node's region maps to `[1, M+1]`.
    #[inline]
    fn brick_coords(&self, brick: &BrickRef, p: Vec3) -> Vec3 {
        Vec3::ONE + (p - brick.lo) * (brick.inv_size * self.brick_size)
    }

    /// [`Self::brick_coords`] of `origin + dir·t` as a function of `t`.
    #[inline]
    fn brick_line(&self, brick: &BrickRef, origin: Vec3, dir: Vec3) -> BrickLine {
        let scale = brick.inv_size * self.brick_size;
        BrickLine {
            c0: Vec3::ONE + (origin - brick.lo) * scale,
            dc: dir * scale,
        }
    }

    #[inline]
    fn stamp_tile(&self, tile: u32, scratch: &mut Scratch) {
        let stamp = &self.pools.tile_used[tile as usize];
        if stamp.load(Ordering::Relaxed) != self.frame {
            stamp.store(self.frame, Ordering::Relaxed);
            scratch.used_tiles.push(tile);
        }
    }

    #[inline]
    fn stamp_slot(&self, slot: u32, scratch: &mut Scratch) {
        let stamp = &self.pools.slot_used[slot as usize];
        if stamp.load(Ordering::Relaxed) != self.frame {
            stamp.store(self.frame, Ordering::Relaxed);
            scratch.used_slots.push(slot);
        }
    }

    #[inline]
    fn request(&self, node: u32, kind: RequestKind, scratch: &mut Scratch) {
        let flags = &self.pools.request_flags[node as usize];
        let bit = kind.flag();
        if flags.load(Ordering::Relaxed) & bit == 0
            && flags.fetch_or(bit, Ordering::Relaxed) & bit == 0
        {
            scratch.requests.push(Request { node, kind });
        }
    }
}

/// Distance at which the ray `origin + t·dir` (tree space, `inv_dir = 1/dir`) leaves the box
/// `[lo, lo+size]`. Zero direction components give ±∞ and never bound the exit.
#[inline]
fn exit_distance(origin: Vec3, inv_dir: Vec3, lo: Vec3, size: f32) -> f32 {
    let hi = lo + Vec3::splat(size);
    let t0 = (lo - origin) * inv_dir;
    let t1 = (hi - origin) * inv_dir;
    t0.max(t1).min_element()
}
