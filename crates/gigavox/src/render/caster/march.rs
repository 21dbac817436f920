//! One ray's march: clip to the volume, then node by node — locate the node at the level of detail the
//! cone wants ([`super::descend`]), in a still pass stop where its data is not all resident
//! ([`super::feedback`]), and integrate it: a uniform region in one segment ([`super::segment`]), a data
//! node sample by sample through its bricks ([`super::sample`]).

use std::ops::ControlFlow;

use glam::Vec3;

use super::composite::{Marching, RayState, RayStatus};
use super::descend::{Descent, Located};
use super::feedback::Scratch;
use super::sample::{DataNode, Stop};
use super::segment::{UniformRegion, exit_distance};
use super::shadow::{ShadowDescents, Shadows};
use super::{FrameConstants, Mode};
use crate::render::camera::intersect_box;
use crate::render::recent_descents::RecentDescents;

/// A tile's recent descents ([`RecentDescents`]): its primary rays', and their shadow cones'.
#[derive(Default)]
pub(super) struct TileDescents<'d> {
    pub(super) primary: RecentDescents<Descent<'d>>,
    pub(super) shadow: ShadowDescents<'d>,
}

/// A ray in tree space (the tree cube `[0,1]³`), clipped to the volume: `p(t) = origin + dir·t` for
/// `t` in `[t_near, t_far]`, `t` the world distance along the camera ray.
#[derive(Clone, Copy)]
pub(super) struct TreeRay {
    pub(super) origin: Vec3,
    pub(super) dir: Vec3,
    /// `1 / dir`, per axis (±∞ where the ray is parallel to an axis).
    pub(super) inv_dir: Vec3,
    /// The world direction, for shading.
    pub(super) view_dir: Vec3,
    /// The scattering model's relative phase towards the eye, the same for every sample of the ray
    /// (`LightConstants::phase_towards`).
    pub(super) phase: f32,
    pub(super) t_near: f32,
    pub(super) t_far: f32,
}

impl TreeRay {
    #[inline]
    pub(super) fn at(&self, t: f32) -> Vec3 {
        self.origin + self.dir * t
    }
}

impl<'d> FrameConstants<'d> {
    /// Marches one ray from where `state` stands until it leaves the volume or becomes opaque — or, in a
    /// still pass, until it reaches data that is not resident (see the module docs).
    pub(super) fn march(
        &'d self,
        px: u32,
        py: u32,
        state: &mut RayState,
        mode: Mode,
        recent: &mut TileDescents<'d>,
        scratch: &mut Scratch,
    ) {
        let TileDescents {
            primary: recent,
            shadow: shadow_recent,
        } = recent;
        if mode != Mode::LookAhead {
            scratch.stats.rays += 1;
        }
        let Some(ray) = self.tree_ray(px, py) else {
            state.status = RayStatus::Done;
            return;
        };
        let done_opacity = self.settings.termination_opacity;
        let mut m = Marching::resume(state, ray.t_near);
        let shadows = &mut Shadows {
            mode,
            recent: shadow_recent,
        };
        while m.t <= ray.t_far && m.accum.opacity() < done_opacity {
            let level_wanted = self.lod.level(m.t);
            let p = ray.at(m.t);
            let (descent, new) = self.locate(p, level_wanted, mode, recent, scratch);
            let exit =
                exit_distance(ray.origin, ray.inv_dir, descent.lo, descent.size).min(ray.t_far);
            let is_data = matches!(descent.located, Located::Data { .. });
            // With a lens the level is not monotone along the ray: a data node is marched in pieces on
            // which it is (`Lod::piece_end`; the node's exit without a lens).
            let exit = if is_data {
                self.lod.piece_end(m.t, exit, descent.level)
            } else {
                exit
            };
            // The level along the ray inside a data node: its chord, exact at entry and exit.
            let line = is_data.then(|| self.lod.line_from(level_wanted, m.t, exit));
            match mode {
                // A reused descent was stamped when it was new, this frame.
                Mode::Frame if new => self.stamp_descent(descent, mode, scratch),
                Mode::Frame => {}
                Mode::Still if !self.all_resident(descent, line.as_ref(), m.t, exit, scratch) => {
                    // Stop before sampling anything here; what the ray needs to go on stays protected.
                    self.stamp_descent(descent, mode, scratch);
                    *state = m.stopped(self, p);
                    scratch.stats.rays_stopped += 1;
                    return;
                }
                Mode::Still | Mode::LookAhead => {}
            }
            // Where a shadow cone of a still pass meets missing data, the ray stops where it entered
            // this node, as if the node's own data had been missing: resumed there, it repeats the
            // same operations.
            let entry = m;
            let flow = match descent.located {
                Located::Nothing => {
                    m.cross_nothing(self.next_sample_after(exit, m.t, ray.t_near));
                    ControlFlow::Continue(())
                }
                Located::Uniform { lo, hi, exact } => {
                    let region = UniformRegion { lo, hi, exact };
                    match self.integrate_uniform(&mut m, &ray, p, region, exit, shadows, scratch) {
                        Ok(()) => ControlFlow::Continue(()),
                        Err(_) => ControlFlow::Break(Stop::ShadowMiss),
                    }
                }
                Located::Data { fine, coarse } => {
                    let line = line.unwrap_or_else(|| self.lod.line_from(level_wanted, m.t, exit));
                    let node = DataNode {
                        fine,
                        coarse,
                        line,
                        exit,
                    };
                    self.march_data(&mut m, &ray, node, shadows, scratch)
                }
            };
            match flow {
                ControlFlow::Continue(()) => {}
                ControlFlow::Break(Stop::Opaque) => break,
                ControlFlow::Break(Stop::ShadowMiss) => {
                    self.stamp_descent(descent, mode, scratch);
                    self.list_shadow_trail(scratch);
                    *state = entry.stopped(self, p);
                    scratch.stats.rays_stopped += 1;
                    return;
                }
            }
        }
        *state = m.finished();
    }

    /// The camera ray of pixel `(px, py)` in tree space, clipped to the volume's world box; `None` if it
    /// misses the box.
    #[inline]
    fn tree_ray(&self, px: u32, py: u32) -> Option<TreeRay> {
        let ray = self.rays.ray_through_lens(
            px,
            py,
            self.settings.subpixel,
            self.settings.lens,
            self.lod.focus,
        );
        let (t_near, t_far) = intersect_box(&ray, Vec3::ZERO, self.world_hi)?;
        let dir = ray.direction * self.tree_from_world;
        Some(TreeRay {
            origin: ray.origin * self.tree_from_world,
            dir,
            inv_dir: dir.recip(),
            view_dir: ray.direction,
            phase: self.light.phase_towards(ray.direction),
            t_near,
            t_far,
        })
    }
}
