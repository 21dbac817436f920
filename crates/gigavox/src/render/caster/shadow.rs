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
use super::{FrameConstants, Mode};
use crate::render::camera::{Ray, intersect_box};
use crate::render::light::SHADOW_CUTOFF;
use crate::render::lod::{fine_weight, target_of};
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
    pub(super) fn light_transmittance(
        &'d self,
        p: Vec3,
        footprint: f32,
        mode: Mode,
        recent: &mut ShadowDescents<'d>,
        scratch: &mut Scratch,
    ) -> Result<f32, ShadowMiss> {
        let light = &self.light;
        let world = Ray {
            origin: p / self.tree_from_world,
            direction: light.direction,
        };
        let Some((_, s_far)) = intersect_box(&world, Vec3::ZERO, self.world_hi) else {
            return Ok(1.0);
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
        while s < s_far && tau < tau_max {
            let level_wanted = self.lod.level_of_footprint(light.cone_width(footprint, s));
            let q = p + dir * s;
            let (descent, new) = self.locate(q, level_wanted, mode, recent, scratch);
            let exit = exit_distance(p, inv_dir, descent.lo, descent.size)
                .min(s_far)
                .max(s + least_advance);
            match mode {
                Mode::Frame if new => self.stamp_descent(descent, mode, scratch),
                Mode::Still => {
                    scratch.note_shadow_descent(descent);
                    let exit_level = self
                        .lod
                        .level_of_footprint(light.cone_width(footprint, exit));
                    if !self.shadow_resident(descent, exit_level, scratch) {
                        return Err(ShadowMiss);
                    }
                }
                Mode::Frame | Mode::LookAhead => {}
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
        Ok((-tau).exp())
    }

    /// The optical depth through one data node along the span of a shadow cone: midpoint samples at
    /// the step of the level the cone wants, the last step cut at the span's end.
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
        let mut tau = 0.0;
        let mut s = from;
        while s < to {
            let level = self
                .lod
                .level_of_footprint(self.light.cone_width(footprint, s));
            let h = self.lod.step(target_of(level).min(fine.level)).min(to - s);
            let mid = s + 0.5 * h;
            let level_mid = self
                .lod
                .level_of_footprint(self.light.cone_width(footprint, mid));
            let x = self.field_at(fine, coarse, p + dir * mid, level_mid);
            tau += self.tf.point_at(x).w * h;
            scratch.stats.samples += 1;
            s += h;
        }
        tau
    }

    /// Whether a still pass's shadow cone has what it wants at `descent`: the node its level of detail
    /// asks for, its brick, and the parent's brick where the blend uses it down to `exit_level` (the
    /// level wanted where the cone leaves the node, its coarsest). Requests the parent's brick when it
    /// is missing.
    fn shadow_resident(&self, descent: &Descent, exit_level: f32, scratch: &mut Scratch) -> bool {
        match &descent.located {
            Located::Nothing => false,
            Located::Uniform { .. } => true,
            Located::Data { coarse, .. } => {
                let needs_coarse =
                    descent.level > 0 && fine_weight(exit_level, descent.level) < 1.0;
                let coarse_missing = needs_coarse && coarse.is_none();
                if coarse_missing && let Some((parent, false)) = descent.parent {
                    self.request_still_brick(parent, scratch);
                }
                descent.complete() && !coarse_missing
            }
        }
    }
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
    /// colour is the albedo, scattered with the light's transmittance there.
    #[inline]
    pub(super) fn scatter(
        &'d self,
        mut seg: Segment,
        ray: &TreeRay,
        t: f32,
        shadows: &mut Shadows<'_, 'd>,
        scratch: &mut Scratch,
    ) -> Result<Segment, ShadowMiss> {
        if seg.alpha <= 0.0 {
            return Ok(seg);
        }
        let transmittance = if self.light.shadows {
            let footprint = self.rays.cone(t);
            self.light_transmittance(ray.at(t), footprint, shadows.mode, shadows.recent, scratch)?
        } else {
            1.0
        };
        seg.rgb = self.light.scatter(seg.rgb, ray.view_dir, transmittance);
        Ok(seg)
    }
}
