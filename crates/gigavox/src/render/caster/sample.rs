//! A data node's march through its bricks: brick coordinates linear in `t` ([`BrickLine`]), trilinear
//! samples of the node's brick blended with its parent's by the fractional level of detail (quadrilinear
//! filtering: no popping), noise detail past the finest level, Phong from the bricks' precomputed
//! normals blended like the values, and pre-integrated segments between samples. What the march needs
//! is set up once per node (the lines, the level's chord, whether the parent is needed at all).

use std::ops::ControlFlow;
use std::sync::atomic::AtomicU32;

use glam::{UVec3, Vec3};
use wide::f32x4;

use super::FrameConstants;
use super::composite::{Marching, Prev};
use super::descend::BrickAt;
use super::feedback::Scratch;
use super::march::TreeRay;
use super::shadow::{ShadowMiss, Shadows};
use super::skip::{CellWalk, Span};
use crate::brick::{Normal, normal_at, sample_trilinear, trilinear_at};
use crate::render::Shading;
use crate::render::lod::{LodLine, fine_weight};
use crate::render::shading::phong;

/// A brick to sample: its voxels and the tree-space box of its node.
#[derive(Clone, Copy)]
pub(super) struct BrickRef<'a> {
    /// Slot index, for the usage stamp.
    pub(super) slot: u32,
    pub(super) voxels: &'a [u16],
    pub(super) normals: &'a [Normal],
    /// Macro-cell ranges of the brick as this render's transfer-function entries
    /// ([`crate::render::cell_entries`]), for skipping transparent cells inside it (the packed unorm16
    /// ones are `CpuPools::cells`).
    pub(super) entries: &'a [AtomicU32],
    pub(super) lo: Vec3,
    pub(super) inv_size: f32,
    pub(super) level: u32,
    /// Integer coordinates of the node within its level (the noise lattice's address).
    pub(super) node: UVec3,
    /// Which child of its parent the node is, per axis (`node mod N`): where its cells lie in the parent's
    /// brick ([`crate::brick::footprint_ranges`]).
    pub(super) child: [u8; 3],
}

/// Brick coordinates along a ray inside one node: `c(t) = c0 + dc·t`, with no per-sample transform.
/// In lanes x, y, z (lane 3 zero), as the fetches take them ([`trilinear_at`]); the skip walk reads one
/// axis at a time through `as_array_ref` (indexing a `Vec3` by a variable is a three-way match).
#[derive(Clone, Copy)]
pub(super) struct BrickLine {
    pub(super) c0: f32x4,
    pub(super) dc: f32x4,
}

impl BrickLine {
    pub(super) fn new(c0: Vec3, dc: Vec3) -> Self {
        let lanes = |v: Vec3| f32x4::new([v.x, v.y, v.z, 0.0]);
        Self {
            c0: lanes(c0),
            dc: lanes(dc),
        }
    }

    /// `c(t)` in lanes: per lane the product and sum `Vec3` arithmetic does (no fused multiply-add), so
    /// the same coordinates bit for bit.
    #[inline]
    pub(super) fn lanes_at(&self, t: f32) -> f32x4 {
        self.c0 + self.dc * f32x4::splat(t)
    }

    #[inline]
    pub(super) fn at(&self, t: f32) -> Vec3 {
        xyz(self.lanes_at(t))
    }
}

/// Lanes x, y, z as a `Vec3`.
#[inline(always)]
fn xyz(lanes: f32x4) -> Vec3 {
    let [x, y, z, _] = lanes.to_array();
    Vec3::new(x, y, z)
}

/// The data region a ray left last, for the first value of a transparent node entered next.
#[derive(Clone, Copy)]
pub(super) enum LastData<'a> {
    Bricks(BrickRef<'a>, Option<BrickRef<'a>>),
    /// The value those bricks gave at the point where the ray stopped (a resumed ray holds no bricks).
    Value(f32),
}

impl LastData<'_> {
    /// The windowed field at `p = p(t)`.
    #[inline]
    pub(super) fn value(&self, frame: &FrameConstants, p: Vec3, t: f32) -> f32 {
        match self {
            LastData::Bricks(fine, coarse) => {
                frame.field_at(fine, coarse.as_ref(), p, frame.lod.level(t))
            }
            LastData::Value(x) => *x,
        }
    }
}

/// A data node as a ray enters it: the brick to sample (`fine`), its parent's for the blend, the level
/// of detail along the ray inside, and where the ray leaves it (or the piece of it marched now, with a
/// lens: `Lod::piece_end`).
pub(super) struct DataNode<'d> {
    pub(super) fine: BrickRef<'d>,
    pub(super) coarse: Option<BrickRef<'d>>,
    pub(super) line: LodLine,
    pub(super) exit: f32,
}

/// Why a data node's march ended before the ray left the node.
#[derive(Clone, Copy, Debug)]
pub(super) enum Stop {
    /// The ray reached the termination opacity.
    Opaque,
    /// A still pass's shadow cone met data that is not resident ([`super::shadow`]).
    ShadowMiss,
}

/// The parent level's brick and its line, for blending.
type Coarse<'r, 'd> = (&'r BrickRef<'d>, &'r BrickLine);

/// One sample of a data node: the windowed (and noise-amplified) field value, where it was read in the
/// fine brick, and the parent's brick coordinates and the fine level's weight if it blended.
struct Sample<'r, 'd> {
    x: f32,
    c_fine: f32x4,
    blend: Option<(&'r BrickRef<'d>, f32x4, f32)>,
}

impl<'d> FrameConstants<'d> {
    /// Marches a data node from `m.t` until the ray leaves it (`Continue`), becomes opaque, or (in a
    /// still pass) a sample's shadow cannot be traced (`Break`).
    #[inline]
    pub(super) fn march_data(
        &'d self,
        m: &mut Marching<'d>,
        ray: &TreeRay,
        DataNode {
            fine,
            coarse,
            line,
            exit,
        }: DataNode<'d>,
        shadows: &mut Shadows<'_, 'd>,
        scratch: &mut Scratch,
    ) -> ControlFlow<Stop> {
        let done_opacity = self.settings.termination_opacity;
        // On the piece `[m.t, exit]` the level is monotone (`Lod::piece_end`; without a lens it only
        // coarsens along the ray): its finest end sets the step and whether noise applies anywhere, and
        // if the fine level's weight is still 1 at its coarsest end, no sample here blends, and the coarse
        // brick is idle.
        let finest = self.lod.finest_on(&line, m.t, exit);
        let step = self.lod.march_step(fine.level, finest);
        let noisy = self.amplify.active(fine.level, finest);
        let coarsest = self.lod.coarsest_on(&line, m.t, exit);
        let coarse = coarse.filter(|_| fine_weight(coarsest, fine.level) < 1.0);
        let blend = coarse.as_ref().map(|cb| self.blend_cells(&fine, cb));
        let fine_line = self.brick_line(&fine, ray.origin, ray.dir);
        let walk = CellWalk::new(&fine_line, self.brick_size);
        let coarse_line = coarse
            .as_ref()
            .map(|c| self.brick_line(c, ray.origin, ray.dir));
        // Where the ray leaves the macro cell last found to hold visible values: no need to check it
        // again before.
        let mut visible_until = f32::NEG_INFINITY;
        self.settle_estimated_prev(m, ray, &fine, coarse.as_ref());
        loop {
            if m.prev_transparent
                && let Some(t_skip) = self.skip_transparent_cells(
                    &fine,
                    (&fine_line, &walk),
                    blend,
                    m.prev.as_ref(),
                    Span {
                        t: m.t,
                        exit,
                        step,
                        noisy,
                    },
                    &mut visible_until,
                )
            {
                m.t = t_skip;
            }
            let coarse_pair = coarse.as_ref().zip(coarse_line.as_ref());
            let sample = self.sample(&fine, &fine_line, coarse_pair, &line, m.t, noisy);
            scratch.stats.samples += 1;
            if self
                .composite_sample(m, ray, &fine, &sample, shadows, scratch)
                .is_err()
            {
                return ControlFlow::Break(Stop::ShadowMiss);
            }
            m.t += step;
            if m.accum.opacity() >= done_opacity {
                return ControlFlow::Break(Stop::Opaque);
            }
            if m.t > exit {
                break;
            }
        }
        m.last_data = Some(LastData::Bricks(fine, coarse));
        ControlFlow::Continue(())
    }

    /// Composites the segment from the previous sample to `sample` (at `m.t`), shaded where it absorbs
    /// enough to be seen, and makes `sample` the previous one. Fails, compositing nothing, where a still
    /// pass cannot trace the segment's shadow.
    #[inline(always)]
    fn composite_sample(
        &'d self,
        m: &mut Marching<'d>,
        ray: &TreeRay,
        fine: &BrickRef,
        sample: &Sample,
        shadows: &mut Shadows<'_, 'd>,
        scratch: &mut Scratch,
    ) -> Result<(), ShadowMiss> {
        let t = m.t;
        let i_x = self.tf.integral_at(sample.x);
        if let Some(q) = m.prev {
            let mut seg = self.tf.segment(q.x, q.integral, sample.x, i_x, t - q.t);
            match self.settings.shading {
                Shading::Phong if seg.alpha > 1e-4 => {
                    let n = self.normal(fine, sample);
                    seg.rgb = phong(seg.rgb, n, self.lod.gradient_scale, ray.view_dir);
                }
                Shading::Scatter => {
                    seg = self.scatter(seg, ray, t, Some(fine), shadows, scratch)?
                }
                Shading::None | Shading::Phong => {}
            }
            // A segment that absorbs nothing has σ = 0 at its back end (σ ≥ 0): the cheap test that lets
            // the next sample try to skip a transparent cell.
            m.prev_transparent = seg.alpha <= 0.0;
            m.accum.add(seg, t, self.settings.depth_opacity);
        }
        m.prev = Some(Prev {
            t,
            x: sample.x,
            integral: i_x,
            estimated: false,
        });
        Ok(())
    }

    /// Where the previous sample ended a skipped transparent node, its value was estimated: it is this
    /// node's border value there, read from this node's bricks.
    #[inline]
    fn settle_estimated_prev(
        &self,
        m: &mut Marching<'d>,
        ray: &TreeRay,
        fine: &BrickRef,
        coarse: Option<&BrickRef>,
    ) {
        if let Some(q) = m.prev.as_mut().filter(|q| q.estimated) {
            let at = ray.at(q.t);
            q.x = self.field_at(fine, coarse, at, self.lod.level(q.t));
            q.integral = self.tf.integral_at(q.x);
            q.estimated = false;
            m.prev_transparent = self.tf.point_at(q.x).w <= 0.0;
        }
    }

    /// The sample at `t` of a data node: the fine brick's trilinear value, blended with the parent's
    /// (`coarse`) by the fine level's weight where that is below 1, windowed, plus the noise detail where
    /// it applies (`noisy`).
    #[inline(always)]
    fn sample<'r>(
        &self,
        fine: &BrickRef,
        fine_line: &BrickLine,
        coarse: Option<Coarse<'r, 'd>>,
        line: &LodLine,
        t: f32,
        noisy: bool,
    ) -> Sample<'r, 'd> {
        let c_fine = fine_line.lanes_at(t);
        let mut value = trilinear_at(fine.voxels, self.edge, c_fine);
        let mut blend = None;
        if let Some((cb, cl)) = coarse {
            let w = fine_weight(line.level(t), fine.level);
            if w < 1.0 {
                let c_coarse = cl.lanes_at(t);
                let vc = trilinear_at(cb.voxels, self.edge, c_coarse);
                value = vc + (value - vc) * w;
                blend = Some((cb, c_coarse, w));
            }
        }
        let mut x = self.window.apply(value);
        if noisy {
            x = self.amplify.apply(x, xyz(c_fine), fine.node, line.level(t));
        }
        Sample { x, c_fine, blend }
    }

    /// The normal at a sample, blended between the levels like the value.
    #[inline(always)]
    fn normal(&self, fine: &BrickRef, sample: &Sample) -> Vec3 {
        let n = Vec3::from(normal_at(fine.normals, self.edge, sample.c_fine));
        match sample.blend {
            Some((cb, c_coarse, w)) => {
                let nc = Vec3::from(normal_at(cb.normals, self.edge, c_coarse));
                nc + (n - nc) * w
            }
            None => n,
        }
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

    /// The windowed field at `p` at continuous level `level`, with the noise detail where it applies:
    /// what a sample at `p` would composite, for the ends of skipped regions.
    #[inline]
    pub(super) fn field_at(
        &self,
        fine: &BrickRef,
        coarse: Option<&BrickRef>,
        p: Vec3,
        level: f32,
    ) -> f32 {
        let x = self.window.apply(self.value_at(fine, coarse, p, level));
        if self.amplify.active(fine.level, level) {
            self.amplify
                .apply(x, self.brick_coords(fine, p), fine.node, level)
        } else {
            x
        }
    }

    /// Brick coordinates of tree-space point `p` in `brick`: the node's region maps to `[1, M+1]`.
    #[inline]
    fn brick_coords(&self, brick: &BrickRef, p: Vec3) -> Vec3 {
        Vec3::ONE + (p - brick.lo) * (brick.inv_size * self.brick_size)
    }

    /// [`Self::brick_coords`] of `origin + dir·t` as a function of `t`.
    #[inline]
    pub(super) fn brick_line(&self, brick: &BrickRef, origin: Vec3, dir: Vec3) -> BrickLine {
        let scale = brick.inv_size * self.brick_size;
        BrickLine::new(Vec3::ONE + (origin - brick.lo) * scale, dir * scale)
    }

    /// The slices of the brick a descent chose.
    #[inline]
    pub(super) fn brick_ref(&self, at: BrickAt) -> BrickRef<'_> {
        let pools = self.pools;
        let index = pools.layout.slot_index(at.slot);
        BrickRef {
            slot: index,
            voxels: pools.brick(at.slot),
            normals: pools.normals(index),
            entries: self
                .cell_entries
                .slot(index, pools.cells(index), &self.window),
            lo: at.lo,
            inv_size: 1.0 / at.size,
            level: at.level,
            node: at.node,
            child: at.child,
        }
    }
}
