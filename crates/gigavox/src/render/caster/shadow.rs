//! The light's transmittance at a sample, cone-traced through the tree towards the light
//! ([`crate::render::light`] defines the cone and the sum). The cone walks node by node like a primary
//! ray: a descent at the level its diameter wants ([`super::descend`]), a constant node in closed form, a
//! transparent one skipped, a data node sampled through its bricks (blended with the parent's like the
//! primary samples). Its descents count like the primary rays': stamped in a frame (the shadow's bricks
//! are part of the working set and stay resident), requested where missing, prefetched while looking
//! ahead. In a still pass a cone that reaches data not all resident reports it ([`ShadowMiss`]) and the
//! ray stops before the node whose sample wanted the shadow, so a converged still's shadows are the same
//! whatever the pools' sizes.

use glam::Vec3;

use super::descend::{Descent, Located};
use super::feedback::Scratch;
use super::march::TreeRay;
use super::sample::BrickRef;
use super::segment::exit_distance;
use super::skip::{CellWalk, Span};
use super::{FrameConstants, Mode};
use crate::render::camera::{Ray, intersect_box};
use crate::render::light::SHADOW_CUTOFF;
use crate::render::light_cache::{LightCache, LightEntry, interpolate};
use crate::render::lod::{LodLine, fine_weight, target_of};
use crate::render::recent_descents::RecentDescents;
use crate::render::transfer::Segment;

/// A still pass's shadow cone reached data that is not resident (it filed the requests).
#[derive(Clone, Copy, Debug)]
pub(super) struct ShadowMiss;

/// The shadow cones' own recent descents: consecutive samples of a ray cast nearly the same cone, so
/// each cone follows the previous one's trail ([`RecentDescents`]).
pub(super) type ShadowDescents<'d> = RecentDescents<Descent<'d>>;

impl<'d> FrameConstants<'d> {
    /// The light's transmittance at tree-space point `p`, for a sample whose footprint (the primary
    /// cone's diameter there) is `footprint` world units.
    /// In a frame, also whether every node the cone crossed was what its level of detail wanted
    /// (`complete`); in a still pass, a cone that would not be fails instead ([`ShadowMiss`]).
    pub(super) fn light_transmittance(
        &'d self,
        p: Vec3,
        footprint: f32,
        mode: Mode,
        recent: &mut ShadowDescents<'d>,
        scratch: &mut Scratch,
    ) -> Result<Cone, ShadowMiss> {
        scratch.stats.shadow_cones += 1;
        let light = &self.light;
        let world = Ray {
            origin: p / self.tree_from_world,
            direction: light.direction,
        };
        let Some((_, s_far)) = intersect_box(&world, Vec3::ZERO, self.world_hi) else {
            return Ok(Cone {
                transmittance: 1.0,
                complete: true,
            });
        };
        let dir = light.direction * self.tree_from_world;
        let inv_dir = dir.recip();
        let tau_max = -SHADOW_CUTOFF.ln();
        // A point on a node's far face locates that node and exits it at once: the least step forward
        // (a millionth of the way out) keeps the walk moving.
        let least_advance = s_far * 1.0e-6;
        recent.begin_ray();
        scratch.shadow_trail.clear();
        let (mut s, mut tau) = (0.0f32, 0.0f32);
        let mut complete = true;
        while s < s_far && tau < tau_max {
            let level_wanted = self.lod.level_of_footprint(light.cone_width(footprint, s));
            let q = p + dir * s;
            let (descent, new) = self.locate(q, level_wanted, mode, recent, scratch);
            let exit = exit_distance(p, inv_dir, descent.lo, descent.size)
                .min(s_far)
                .max(s + least_advance);
            let exit_level = self
                .lod
                .level_of_footprint(light.cone_width(footprint, exit));
            match mode {
                Mode::Frame => {
                    if new {
                        self.stamp_descent(descent, mode, scratch);
                    }
                    complete &= self.shadow_complete(descent, exit_level);
                }
                Mode::Still => {
                    scratch.note_shadow_descent(descent);
                    if !self.shadow_resident(descent, exit_level, scratch) {
                        return Err(ShadowMiss);
                    }
                }
                Mode::LookAhead => {}
            }
            tau += match descent.located {
                Located::Nothing | Located::Uniform { exact: false, .. } => 0.0,
                Located::Uniform { lo, .. } => self.tf.point_at(lo).w * (exit.min(s_far) - s),
                Located::Data { fine, coarse } => {
                    let cone = ShadowSpan {
                        p,
                        dir,
                        footprint,
                        from: s,
                        to: exit.min(s_far),
                    };
                    self.optical_depth_in(&fine, coarse.as_ref(), cone, scratch)
                }
            };
            s = exit;
        }
        Ok(Cone {
            transmittance: (-tau).exp(),
            complete,
        })
    }

    /// The optical depth through one data node along the span of a shadow cone: midpoint samples at
    /// the step of the level the cone wants where it enters, the last step cut at the span's end, and runs of macro
    /// cells the transfer function makes transparent passed over ([`Self::skip_transparent_cells`]).
    /// The level along the span is its chord between the span's ends (no logarithm per sample), as a
    /// primary ray's inside a node.
    fn optical_depth_in(
        &self,
        fine: &BrickRef,
        coarse: Option<&BrickRef>,
        ShadowSpan {
            p,
            dir,
            footprint,
            from,
            to,
        }: ShadowSpan,
        scratch: &mut Scratch,
    ) -> f32 {
        let level_at = |s: f32| {
            self.lod
                .level_of_footprint(self.light.cone_width(footprint, s))
        };
        let line = LodLine::chord(level_at(from), level_at(to), from, to);
        let noisy = self.amplify.active(fine.level, line.level(from));
        let fine_line = self.brick_line(fine, p, dir);
        let walk = CellWalk::new(&fine_line, self.brick_size);
        let blend = coarse.map(|cb| self.blend_cells(fine, cb));
        // One step for the node, its finest level's (the cone only widens): skipping then keeps the
        // samples on their grid, so it never changes the sum.
        let step = self.lod.step(target_of(line.level(from)).min(fine.level));
        let mut visible_until = f32::NEG_INFINITY;
        let mut tau = 0.0;
        let mut s = from;
        while s < to {
            let h = step.min(to - s);
            let span = Span {
                t: s,
                exit: to,
                step,
                noisy,
            };
            if let Some(s_skip) = self.skip_transparent_cells(
                fine,
                (&fine_line, &walk),
                blend,
                None,
                span,
                &mut visible_until,
            ) {
                s = s_skip;
                continue;
            }
            let mid = s + 0.5 * h;
            let x = self.field_at(fine, coarse, p + dir * mid, line.level(mid));
            tau += self.tf.point_at(x).w * h;
            scratch.stats.samples += 1;
            s += h;
        }
        tau
    }

    /// Whether a shadow cone has what it wants at `descent`: the node its level of detail asks for, its
    /// brick, and the parent's brick where the blend uses it down to `exit_level` (the level wanted
    /// where the cone leaves the node, its coarsest).
    fn shadow_complete(&self, descent: &Descent, exit_level: f32) -> bool {
        match &descent.located {
            Located::Nothing => false,
            Located::Uniform { .. } => true,
            Located::Data { coarse, .. } => {
                descent.complete() && (coarse.is_some() || !self.blends_at(descent, exit_level))
            }
        }
    }

    /// The parent's brick is sampled inside `descent`'s node down to level `exit_level`.
    fn blends_at(&self, descent: &Descent, exit_level: f32) -> bool {
        descent.level > 0 && fine_weight(exit_level, descent.level) < 1.0
    }

    /// [`Self::shadow_complete`] for a still pass, which also requests the parent's brick when the blend
    /// needs it and it is missing.
    fn shadow_resident(&self, descent: &Descent, exit_level: f32, scratch: &mut Scratch) -> bool {
        if let Located::Data { coarse: None, .. } = descent.located
            && self.blends_at(descent, exit_level)
            && let Some((parent, false)) = descent.parent
        {
            self.request_still_brick(parent, scratch);
        }
        self.shadow_complete(descent, exit_level)
    }
}

/// A traced shadow cone: the light's transmittance, and whether every node it crossed was the one its
/// level of detail wanted (not a coarser stand-in).
#[derive(Clone, Copy, Debug)]
pub(super) struct Cone {
    pub(super) transmittance: f32,
    pub(super) complete: bool,
}

/// The part of a shadow cone inside one node: `p + dir·s` for `s` in `[from, to]`, world distances.
#[derive(Clone, Copy)]
struct ShadowSpan {
    p: Vec3,
    dir: Vec3,
    footprint: f32,
    from: f32,
    to: f32,
}

/// What a ray's samples need to trace their shadows: the pass's mode and the cones' recent descents.
pub(super) struct Shadows<'r, 'd> {
    pub(super) mode: Mode,
    pub(super) recent: &'r mut ShadowDescents<'d>,
}

impl<'d> FrameConstants<'d> {
    /// A segment ending at `t` on `ray`, lit by the light of [`crate::render::Shading::Scatter`]: its
    /// colour is the albedo, scattered with the light's transmittance there — read from the light cache
    /// of `brick` (the data node's brick the sample came from) in an interactive frame, traced as the
    /// sample's own cone otherwise.
    #[inline]
    pub(super) fn scatter(
        &'d self,
        mut seg: Segment,
        ray: &TreeRay,
        t: f32,
        brick: Option<&BrickRef>,
        shadows: &mut Shadows<'_, 'd>,
        scratch: &mut Scratch,
    ) -> Result<Segment, ShadowMiss> {
        if seg.alpha <= 0.0 {
            return Ok(seg);
        }
        let p = ray.at(t);
        let transmittance = match (self.light.shadows, self.light_cache, brick, shadows.mode) {
            (false, ..) => 1.0,
            (true, Some(cache), Some(brick), Mode::Frame) => {
                self.cached_transmittance(cache, brick, p, shadows, scratch)
            }
            (true, ..) => {
                // The sample's own footprint, the circle of confusion included (WGSL `cone`).
                let footprint = self.lod.footprint(t);
                self.light_transmittance(p, footprint, shadows.mode, shadows.recent, scratch)?
                    .transmittance
            }
        };
        seg.rgb = self.light.scatter(seg.rgb, ray.phase, transmittance);
        Ok(seg)
    }

    /// The light's transmittance at `p` inside `brick`'s node, interpolated in the brick's light-cache
    /// entry (traced first if the brick has none). The entry holds optical depths: linear across a
    /// homogeneous region, where the transmittance is exponential, so the interpolation is exact there.
    fn cached_transmittance(
        &'d self,
        cache: &LightCache,
        brick: &BrickRef,
        p: Vec3,
        shadows: &mut Shadows<'_, 'd>,
        scratch: &mut Scratch,
    ) -> f32 {
        let points = cache.points();
        let entry = cache.entry(brick.slot as usize, || {
            self.trace_light_entry(brick, points, shadows, scratch)
        });
        let u = (p - brick.lo) * (brick.inv_size * (points - 1) as f32);
        (-interpolate(&entry.values, points, u.to_array())).exp()
    }

    /// A brick's light-cache entry: a cone from each grid point over its node, with the grid's spacing
    /// as footprint ([`crate::render::light_cache`]).
    fn trace_light_entry(
        &'d self,
        brick: &BrickRef,
        points: usize,
        shadows: &mut Shadows<'_, 'd>,
        scratch: &mut Scratch,
    ) -> LightEntry {
        let spacing = 1.0 / (brick.inv_size * (points - 1) as f32);
        // A voxel of the brick's level, about the footprint of the pixels that sample it (tree space →
        // world distance along the widest axis, the voxel-size convention of the levels).
        let footprint =
            (self.brick_size.recip() / brick.inv_size) / self.tree_from_world.min_element();
        let mut values = Vec::with_capacity(points * points * points);
        let mut provisional = false;
        for z in 0..points {
            for y in 0..points {
                for x in 0..points {
                    let q = brick.lo + Vec3::new(x as f32, y as f32, z as f32) * spacing;
                    let cone = self
                        .light_transmittance(q, footprint, Mode::Frame, shadows.recent, scratch)
                        .unwrap_or(Cone {
                            transmittance: 1.0,
                            complete: false,
                        });
                    provisional |= !cone.complete;
                    values.push(-cone.transmittance.ln());
                }
            }
        }
        LightEntry {
            values: values.into_boxed_slice(),
            provisional,
        }
    }
}
