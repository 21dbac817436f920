//! The CPU ray caster: GigaVoxels' rendering on rayon, and the reference the GPU backend must match.
//!
//! Per ray (all in one pass over the image, bands of rows in parallel):
//! 1. Clip to the volume's real bounds (world box); outside it there is nothing.
//! 2. March sample positions `t_k` along the ray. At each new node, *kd-restart*: descend from the root to
//!    the node containing `p(t)` whose level is the first fine enough for the pixel's cone at `t`
//!    (`voxel ≤ lod_bias·cone`). No stack: the next node is found again from the root.
//! 3. Stop descending early where the tree ends (terminal), where the children are not resident (a
//!    *subdivision request*), at a constant node (integrated in closed form), or at a node whose value
//!    range the transfer function makes transparent (skipped without touching a brick).
//! 4. In a data node, sample its brick (or, if it is absent — a *brick request* — the finest resident
//!    ancestor's) every `step_voxels` voxels of that level until the ray leaves the node, blending with the
//!    parent level's brick by the fractional level of detail (quadrilinear filtering: no popping).
//! 5. Composite front to back with pre-integrated segments; stop at `termination_opacity`.
//!
//! Every tile and brick slot a ray uses is stamped with the frame number; each stamp or request that is new
//! this frame goes to the thread's feedback lists, which are merged after the frame.

use std::sync::atomic::Ordering;

use glam::{Vec3, Vec4};
use rayon::prelude::*;

use super::camera::{RayGenerator, intersect_box};
use super::shading::{GRADIENT_HALF_STEP, phong};
use super::transfer::{Segment, TfTables, Window};
use super::{Image, RenderSettings, RenderStats, Shading, View};
use crate::brick::{BrickLayout, CELL_VOXELS, sample_trilinear};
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
    /// World width of a root voxel and `1/ln N`, for the continuous level of detail.
    root_voxel: f32,
    inv_ln_n: f32,
    n: u32,
    finest: u32,
    brick_size: f32,
    edge: usize,
    /// World step length per level.
    level_step: Vec<f32>,
    /// Macro cells per brick axis.
    cells_per_axis: usize,
    /// Brick-space gradient → world-space gradient direction (1/spacing, up to a common factor).
    gradient_scale: Vec3,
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

/// One reconstructed value and what its gradient needs.
struct Sample {
    value: f32,
    c_fine: Vec3,
    /// Coarse brick coordinates and the fine level's weight, when the two levels are blended.
    blend: Option<(Vec3, f32)>,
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
    let tree_extent = info.tree_extent();
    let spacing = Vec3::new(
        info.spacing[0] as f32,
        info.spacing[1] as f32,
        info.spacing[2] as f32,
    );
    let constants = FrameConstants {
        pools,
        rays,
        tf: &view.tf,
        window: view.window,
        settings: view.settings,
        frame,
        world_hi: info.world_extent(),
        tree_from_world: tree_extent.recip(),
        root_voxel: info.voxel_world_size(0),
        inv_ln_n: 1.0 / (tree.n as f32).ln(),
        n: tree.n,
        finest: tree.finest_level(),
        brick_size: tree.brick_size as f32,
        edge: BrickLayout::new(tree.brick_size).edge(),
        cells_per_axis: crate::brick::cells_per_axis(tree.brick_size),
        level_step: (0..tree.depth)
            .map(|l| view.settings.step_voxels * info.voxel_world_size(l))
            .collect(),
        gradient_scale: spacing.recip() * spacing.max_element(),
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
        let ray = self.rays.ray(px, py);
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
            let level_wanted = self.desired_level(t);
            let p = origin + dir * t;
            let descent = self.descend(p, level_wanted, prev.map(|q| q.x), scratch);
            let exit = exit_distance(origin, inv_dir, descent.lo, descent.size).min(t_far);
            match descent.located {
                Located::Nothing => {
                    prev = None;
                    last_data = None;
                    t = self.next_sample_after(exit, t, t_near);
                }
                Located::Uniform { x, exact } => {
                    // Entering a transparent data node: its first sample lies within a step of the region
                    // just left, whose brick border holds the true value there.
                    let x_here = match (exact, last_data) {
                        (false, Some((fine, coarse))) => self
                            .window
                            .apply(self.sample(&fine, coarse.as_ref(), t, p).value),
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
                    let t_last =
                        (t_next - self.level_step[self.target_level(exit) as usize]).max(t);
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
                    last_data = None;
                    t = t_next;
                }
                Located::Data { fine, coarse } => {
                    let step = self.level_step[fine.level as usize];
                    // The level of detail only coarsens along a ray: if the fine level's weight is still 1
                    // where the ray leaves the node, no sample here blends, and the coarse brick is idle.
                    let coarse = coarse
                        .filter(|_| self.desired_level(exit) - (fine.level as f32 - 1.0) < 1.0);
                    // The macro cell last found to hold visible values: no need to check it again.
                    let mut visible_cell = usize::MAX;
                    if let Some(q) = prev.as_mut().filter(|q| q.estimated) {
                        let at = origin + dir * q.t;
                        q.x = self
                            .window
                            .apply(self.sample(&fine, coarse.as_ref(), q.t, at).value);
                        q.integral = self.tf.integral_at(q.x);
                        q.estimated = false;
                    }
                    loop {
                        if let Some(t_skip) = self.skip_transparent_cell(
                            &fine,
                            coarse.is_some(),
                            prev.as_ref(),
                            (origin, dir),
                            (t, exit, step),
                            &mut visible_cell,
                        ) {
                            t = t_skip;
                        }
                        let p = origin + dir * t;
                        let sample = self.sample(&fine, coarse.as_ref(), t, p);
                        scratch.stats.samples += 1;
                        let x = self.window.apply(sample.value);
                        let i_x = self.tf.integral_at(x);
                        if let Some(q) = prev {
                            let mut seg = self.tf.segment(q.x, q.integral, x, i_x, t - q.t);
                            if shaded && seg.alpha > 1e-4 {
                                let g = self.sample_gradient(&fine, coarse.as_ref(), &sample)
                                    * self.gradient_scale;
                                seg.rgb = phong(seg.rgb, g, view_dir);
                            }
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

    /// Continuous level of detail at distance `t`: where a voxel equals `lod_bias × cone(t)`.
    #[inline]
    fn desired_level(&self, t: f32) -> f32 {
        let footprint = self.settings.lod_bias * self.rays.cone(t);
        if footprint <= 0.0 {
            return self.finest as f32;
        }
        ((self.root_voxel / footprint).ln() * self.inv_ln_n).min(self.finest as f32)
    }

    /// The level a descent at distance `t` aims for.
    #[inline]
    fn target_level(&self, t: f32) -> u32 {
        self.desired_level(t).max(0.0).ceil() as u32
    }

    /// The first sample position after a region ending at `exit` that was entered at `t`: on the step grid
    /// (measured from the volume entry `t_near`) of the level wanted at `exit`. Step lengths of successive
    /// levels divide each other, so the grids are nested and the positions agree with the samples a
    /// finer-level march would take (the dense reference's, when the finest level is forced).
    #[inline]
    fn next_sample_after(&self, exit: f32, t: f32, t_near: f32) -> f32 {
        let step = self.level_step[self.target_level(exit) as usize];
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
        let target = level_wanted.max(0.0).ceil() as u32; // as target_level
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
    /// detail does not blend (a blend would mix in the coarser brick, whose cells are not checked).
    #[inline]
    fn skip_transparent_cell(
        &self,
        fine: &BrickRef,
        may_blend: bool,
        prev: Option<&Prev>,
        (origin, dir): (Vec3, Vec3),
        (t, exit, step): (f32, f32, f32),
        visible_cell: &mut usize,
    ) -> Option<f32> {
        if prev.is_some_and(|q| self.tf.point_at(q.x).w > 0.0) {
            return None;
        }
        let c = self.brick_coords(fine, origin + dir * t);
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
        let dc = dir * (fine.inv_size * self.brick_size);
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
        if may_blend && self.desired_level(t_last) - (fine.level as f32 - 1.0) < 1.0 {
            return None;
        }
        Some(t_last)
    }

    /// The field at `p` (distance `t`): the fine brick, blended with its parent by the fractional level of
    /// detail (quadrilinear filtering).
    #[inline]
    fn sample(&self, fine: &BrickRef, coarse: Option<&BrickRef>, t: f32, p: Vec3) -> Sample {
        let c_fine = self.brick_coords(fine, p);
        let mut value = sample_trilinear(fine.voxels, self.edge, c_fine.to_array());
        let mut blend = None;
        if let Some(coarse) = coarse {
            let w = (self.desired_level(t) - (fine.level as f32 - 1.0)).clamp(0.0, 1.0);
            if w < 1.0 {
                let c_coarse = self.brick_coords(coarse, p);
                let vc = sample_trilinear(coarse.voxels, self.edge, c_coarse.to_array());
                value = vc + (value - vc) * w;
                blend = Some((c_coarse, w));
            }
        }
        Sample {
            value,
            c_fine,
            blend,
        }
    }

    /// The gradient of the blended field: fine and coarse gradients mixed like the values (the coarse one
    /// per fine voxel: divided by N), so shading changes as smoothly as the level of detail does.
    #[inline]
    fn sample_gradient(&self, fine: &BrickRef, coarse: Option<&BrickRef>, sample: &Sample) -> Vec3 {
        let g = self.gradient(fine.voxels, sample.c_fine);
        match (coarse, sample.blend) {
            (Some(coarse), Some((c_coarse, w))) => {
                let gc = self.gradient(coarse.voxels, c_coarse) * (1.0 / self.n as f32);
                gc + (g - gc) * w
            }
            _ => g,
        }
    }

    /// Brick coordinates of tree-space point `p` in `brick`: the node's region maps to `[1, M+1]`.
    #[inline]
    fn brick_coords(&self, brick: &BrickRef, p: Vec3) -> Vec3 {
        Vec3::ONE + (p - brick.lo) * (brick.inv_size * self.brick_size)
    }

    /// Central differences half a voxel either side, in value per voxel. Half a voxel keeps every read
    /// inside the brick's border for any point of the node's region (`[1, M+1]` ± ½ ⊂ `[½, M+1½]`), so
    /// neighbouring bricks give the same gradient at their shared face.
    #[inline]
    fn gradient(&self, voxels: &[u16], c: Vec3) -> Vec3 {
        let s = |d: Vec3| sample_trilinear(voxels, self.edge, (c + d).to_array());
        let h = GRADIENT_HALF_STEP;
        Vec3::new(
            s(Vec3::X * h) - s(-Vec3::X * h),
            s(Vec3::Y * h) - s(-Vec3::Y * h),
            s(Vec3::Z * h) - s(-Vec3::Z * h),
        ) * (0.5 / h)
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
