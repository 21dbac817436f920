//! Uniform regions and the sample grid. A constant node, or a data node whose windowed value range the
//! transfer function makes transparent, is one transfer-function coordinate throughout (or contributes
//! nothing): the march integrates it to its last grid point in one pre-integrated segment and resumes on
//! the grid of the level wanted where it leaves, without touching a brick.

use glam::Vec3;

use super::FrameConstants;
use super::composite::{Marching, Prev};
use super::feedback::Scratch;
use super::march::TreeRay;
use super::shadow::{ShadowMiss, Shadows};
use crate::render::Shading;
use crate::render::transfer::Segment;

/// A region of one transfer-function coordinate: a constant node (`exact`: the field is `lo = hi`
/// throughout), or a data node whose whole windowed range `[lo, hi]` is transparent.
#[derive(Clone, Copy)]
pub(super) struct UniformRegion {
    pub(super) lo: f32,
    pub(super) hi: f32,
    pub(super) exact: bool,
}

/// The value a uniform region stands for: a constant node's, or for a transparent data node the range
/// value nearest the previous sample `x_prev` (values inside only matter at the region's two ends).
#[inline]
fn stand_in(lo: f32, hi: f32, x_prev: Option<f32>) -> f32 {
    x_prev.map_or(lo, |x| x.clamp(lo, hi))
}

impl<'d> FrameConstants<'d> {
    /// Integrates the uniform region the ray entered at `p = p(m.t)` and leaves at `exit`: the segment
    /// from the previous sample to its entry, then one segment to its last grid point inside; the march
    /// resumes at the next grid point. Lit by a light ([`Shading::Scatter`]), a region that absorbs is
    /// integrated in steps of the level wanted at its exit instead, each lit where it ends. Fails,
    /// having composited only what it shaded, where a still pass cannot trace a shadow (the caller
    /// rewinds to the region's entry).
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub(super) fn integrate_uniform(
        &'d self,
        m: &mut Marching<'d>,
        ray: &TreeRay,
        p: Vec3,
        UniformRegion { lo, hi, exact }: UniformRegion,
        exit: f32,
        shadows: &mut Shadows<'_, 'd>,
        scratch: &mut Scratch,
    ) -> Result<(), ShadowMiss> {
        let scatter = self.settings.shading == Shading::Scatter;
        let depth_opacity = self.settings.depth_opacity;
        let t = m.t;
        let x = stand_in(lo, hi, m.prev.map(|q| q.x));
        // Entering a transparent data node: its first sample lies within a step of the region just left,
        // whose brick border holds the true value there.
        let x_here = match (exact, m.last_data) {
            (false, Some(last)) => last.value(self, p, t),
            _ => x,
        };
        let i_here = self.tf.integral_at(x_here);
        if let Some(q) = m.prev {
            let mut seg = self.tf.segment(q.x, q.integral, x_here, i_here, t - q.t);
            if scatter {
                seg = self.scatter(seg, ray, t, None, shadows, scratch)?;
            }
            m.accum.add(seg, t, depth_opacity);
        }
        // Every sample inside is x (a constant node) or transparent (a skipped data node): integrate to
        // the last grid point inside in one segment, and resume on the grid of the level wanted at the
        // exit.
        let exit_step = self.lod.step(self.lod.target_level(exit));
        let t_next = next_sample_on_grid(exit, t, ray.t_near, exit_step);
        let t_last = (t_next - exit_step).max(t);
        let i_x = self.tf.integral_at(x);
        if t_last > t && scatter && self.tf.point_at(x).w > 0.0 {
            // Equal pieces no longer than the exit's step: each is lit where it ends.
            let pieces = ((t_last - t) / exit_step).ceil().max(1.0);
            let length = (t_last - t) / pieces;
            let piece = self.tf.segment(x, i_x, x, i_x, length);
            for k in 1..=pieces as u32 {
                let t_k = if k == pieces as u32 {
                    t_last
                } else {
                    t + length * k as f32
                };
                let seg: Segment = self.scatter(piece, ray, t_k, None, shadows, scratch)?;
                m.accum.add(seg, t_k, depth_opacity);
            }
        } else if t_last > t {
            let seg = self.tf.segment(x, i_x, x, i_x, t_last - t);
            m.accum.add(seg, t_last, depth_opacity);
        }
        // A skipped node's value at its last sample is not known; the next data region reads it from
        // its own border ([`super::sample`]).
        m.prev = Some(Prev {
            t: t_last,
            x,
            integral: i_x,
            estimated: !exact,
        });
        m.prev_transparent = self.tf.point_at(x).w <= 0.0;
        m.last_data = None;
        m.t = t_next;
        Ok(())
    }

    /// The first sample position after a region ending at `exit` that was entered at `t`: on the step grid
    /// (measured from the volume entry `t_near`) of the level wanted at `exit`. Step lengths of successive
    /// levels divide each other, so the grids are nested and the positions agree with the samples a
    /// finer-level march would take (the dense reference's, when the finest level is forced).
    #[inline]
    pub(super) fn next_sample_after(&self, exit: f32, t: f32, t_near: f32) -> f32 {
        next_sample_on_grid(exit, t, t_near, self.lod.step(self.lod.target_level(exit)))
    }
}

/// [`FrameConstants::next_sample_after`] given the step of the level wanted at `exit`.
#[inline]
fn next_sample_on_grid(exit: f32, t: f32, t_near: f32, step: f32) -> f32 {
    // A hair of tolerance keeps a grid point that lies on the exit from being taken twice.
    let k = ((exit - t_near) / step + 1e-4).floor() + 1.0;
    (t_near + k * step).max(t + step)
}

/// Distance at which the ray `origin + t·dir` (tree space, `inv_dir = 1/dir`) leaves the box
/// `[lo, lo+size]`. Zero direction components give ±∞ and never bound the exit.
#[inline]
pub(super) fn exit_distance(origin: Vec3, inv_dir: Vec3, lo: Vec3, size: f32) -> f32 {
    let hi = lo + Vec3::splat(size);
    let t0 = (lo - origin) * inv_dir;
    let t1 = (hi - origin) * inv_dir;
    t0.max(t1).min_element()
}
