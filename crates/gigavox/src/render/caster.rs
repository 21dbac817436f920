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
use super::shading::phong;
use super::transfer::{Segment, TfTables, Window};
use super::{Image, RenderSettings, RenderStats, Shading, View};
use crate::brick::{BrickLayout, sample_trilinear};
use crate::node::unpack_range;
use crate::pool::{CpuPools, Feedback, Request, RequestKind};
use crate::tree::child_index;
use crate::volume::VolumeInfo;

/// Rows per parallel work item: small enough to balance load across threads, large enough to amortise.
const BAND_ROWS: usize = 4;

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
    voxels: &'a [u16],
    lo: Vec3,
    inv_size: f32,
    level: u32,
}

/// Where a descent ended.
enum Located<'a> {
    /// A region of one transfer-function coordinate: constant nodes, and data nodes whose whole range is
    /// transparent (represented by the range value nearest the previous sample).
    Uniform { x: f32 },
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
        .par_chunks_mut(width * BAND_ROWS)
        .zip(depth.par_chunks_mut(width * BAND_ROWS))
        .enumerate()
        .fold(
            Scratch::default,
            |mut scratch, (band, (colour_rows, depth_rows))| {
                for (i, (colour, d)) in colour_rows
                    .iter_mut()
                    .zip(depth_rows.iter_mut())
                    .enumerate()
                {
                    let px = (i % width) as u32;
                    let py = (band * BAND_ROWS + i / width) as u32;
                    let (c, t) = constants.cast(px, py, &mut scratch);
                    *colour = c;
                    *d = t;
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
        // The previous sample: position, transfer-function coordinate and its integral entry.
        let mut prev: Option<(f32, f32, Vec4)> = None;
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
            let descent = self.descend(p, level_wanted, prev.map(|(_, x, _)| x), scratch);
            let exit = exit_distance(origin, inv_dir, descent.lo, descent.size).min(t_far);
            match descent.located {
                Located::Nothing => {
                    prev = None;
                    t = self.next_sample_after(exit, t, t_near);
                }
                Located::Uniform { x, .. } => {
                    let i_x = self.tf.integral_at(x);
                    if let Some((t_prev, x_prev, i_prev)) = prev {
                        composite(
                            self.tf.segment(x_prev, i_prev, x, i_x, t - t_prev),
                            t,
                            &mut colour,
                            &mut transmittance,
                        );
                    }
                    // The field is x up to the region's exit: integrate in one segment to the last grid
                    // point inside it, and resume on the grid of the level wanted at the exit.
                    let t_next = self.next_sample_after(exit, t, t_near);
                    let t_last =
                        (t_next - self.level_step[self.target_level(exit) as usize]).max(t);
                    if t_last > t {
                        composite(
                            self.tf.segment(x, i_x, x, i_x, t_last - t),
                            t_last,
                            &mut colour,
                            &mut transmittance,
                        );
                    }
                    prev = Some((t_last, x, i_x));
                    t = t_next;
                }
                Located::Data { fine, coarse } => {
                    let step = self.level_step[fine.level as usize];
                    loop {
                        let p = origin + dir * t;
                        let c_fine = self.brick_coords(&fine, p);
                        let mut v = sample_trilinear(fine.voxels, self.edge, c_fine.to_array());
                        if let Some(coarse) = &coarse {
                            let w =
                                (self.desired_level(t) - (fine.level as f32 - 1.0)).clamp(0.0, 1.0);
                            if w < 1.0 {
                                let vc = sample_trilinear(
                                    coarse.voxels,
                                    self.edge,
                                    self.brick_coords(coarse, p).to_array(),
                                );
                                v = vc + (v - vc) * w;
                            }
                        }
                        scratch.stats.samples += 1;
                        let x = self.window.apply(v);
                        let i_x = self.tf.integral_at(x);
                        if let Some((t_prev, x_prev, i_prev)) = prev {
                            let mut seg = self.tf.segment(x_prev, i_prev, x, i_x, t - t_prev);
                            if shaded && seg.alpha > 1e-4 {
                                let g = self.gradient(fine.voxels, c_fine) * self.gradient_scale;
                                seg.rgb = phong(seg.rgb, g, view_dir);
                            }
                            composite(seg, t, &mut colour, &mut transmittance);
                        }
                        prev = Some((t, x, i_x));
                        t += step;
                        if 1.0 - transmittance >= done_opacity {
                            break 'ray;
                        }
                        if t > exit {
                            break;
                        }
                    }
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
                    located: Located::Uniform { x },
                    lo,
                    size,
                };
            }
            if self.tf.is_transparent(x_lo, x_hi) {
                let x = x_prev.map_or(x_lo, |x| x.clamp(x_lo, x_hi));
                return Descent {
                    located: Located::Uniform { x },
                    lo,
                    size,
                };
            }
            let here = node.brick().map(|slot| {
                let slot_index = pools.layout.slot_index(slot);
                self.stamp_slot(slot_index, scratch);
                BrickRef {
                    voxels: pools.brick(slot),
                    lo,
                    inv_size: 1.0 / size,
                    level,
                }
            });
            match here {
                Some(b) => {
                    parent_of_best = if best.is_some_and(|pb| pb.level + 1 == level) {
                        best
                    } else {
                        None
                    };
                    best = Some(b);
                }
                None => self.request(node_index, RequestKind::Brick, scratch),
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
            node_index = tile * pools.layout.tile_nodes + child_index(n, c);
            level += 1;
        }
        let located = match best {
            // Blend only when the sampled brick is the deepest node's own (not a fallback ancestor's).
            Some(fine) if fine.level == level => Located::Data {
                fine,
                coarse: parent_of_best,
            },
            Some(fine) => Located::Data { fine, coarse: None },
            None => Located::Nothing,
        };
        Descent { located, lo, size }
    }

    /// Brick coordinates of tree-space point `p` in `brick`: the node's region maps to `[1, M+1]`.
    #[inline]
    fn brick_coords(&self, brick: &BrickRef, p: Vec3) -> Vec3 {
        Vec3::ONE + (p - brick.lo) * (brick.inv_size * self.brick_size)
    }

    /// Central differences one voxel apart, in brick coordinates.
    #[inline]
    fn gradient(&self, voxels: &[u16], c: Vec3) -> Vec3 {
        let s = |d: Vec3| sample_trilinear(voxels, self.edge, (c + d).to_array());
        Vec3::new(
            s(Vec3::X) - s(-Vec3::X),
            s(Vec3::Y) - s(-Vec3::Y),
            s(Vec3::Z) - s(-Vec3::Z),
        ) * 0.5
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
