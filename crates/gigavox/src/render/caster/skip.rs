//! Empty-space skipping inside a brick: runs of macro cells (4³ voxels, their value ranges stored
//! beside the brick) that the transfer function makes transparent are jumped over in one step, also
//! inside the level-of-detail blend, tested as transfer-function table entries converted once per slot
//! and render ([`crate::render::cell_entries`]). Skipping never changes a pixel: it only leaves out
//! segments that contribute nothing.

use std::sync::atomic::Ordering;

use super::FrameConstants;
use super::composite::Prev;
use super::sample::{BrickLine, BrickRef};
use crate::brick::CELL_VOXELS;
use crate::float_index::cell_index3;
use crate::render::cell_entries::{self, BlendCells};
use crate::render::transfer::{EntryRange, TfTables};

/// What the skip walk needs of a brick line's direction, per axis and fixed for the node, so that a step
/// from macro cell to macro cell selects by the direction's sign instead of branching on it: the axis a
/// step crosses follows the ray's path, a pattern a branch predictor guesses badly.
#[derive(Clone, Copy)]
pub(super) struct CellWalk {
    /// `1 / dc` (infinite where the ray is parallel to the axis).
    inv_dc: [f32; 3],
    /// Added to a cell's low face to give the face the ray leaves it through: one cell where the
    /// coordinate rises, nothing where it falls.
    far: [f32; 3],
    /// The last face the ray can leave through: the node's far face (brick coordinate M + 1) where the
    /// coordinate rises, none (+∞) where it falls.
    cap: [f32; 3],
    /// The index step to the next cell: +1, or −1 as a wrapping `usize`.
    step: [usize; 3],
    /// The ray runs parallel to the axis and never leaves a cell through it.
    parallel: [bool; 3],
}

impl CellWalk {
    pub(super) fn new(line: &BrickLine, brick_size: f32) -> Self {
        let [x, y, z, _] = line.dc.to_array();
        let dc = [x, y, z];
        let rising = dc.map(|d| d > 0.0);
        Self {
            inv_dc: dc.map(|d| 1.0 / d),
            far: rising.map(|r| if r { CELL_VOXELS as f32 } else { 0.0 }),
            cap: rising.map(|r| if r { brick_size + 1.0 } else { f32::INFINITY }),
            step: rising.map(|r| if r { 1 } else { usize::MAX }),
            parallel: dc.map(|d| d == 0.0),
        }
    }
}

/// Where a data node's march stands, for empty-space skipping inside its brick.
#[derive(Clone, Copy)]
pub(super) struct Span {
    /// The current sample, the node's exit and the step.
    pub(super) t: f32,
    pub(super) exit: f32,
    pub(super) step: f32,
    /// Noise detail may apply in this node: cell ranges are widened by what it can add.
    pub(super) noisy: bool,
}

impl FrameConstants<'_> {
    /// Empty-space skipping inside a brick: when the macro cells the ray crosses from `t` on hold only
    /// values the transfer function makes transparent, and the previous sample is transparent too, every
    /// segment until the last grid point inside the last of them contributes nothing — returns that
    /// point, so the march resumes there without sampling in between. The image is the same as without
    /// skipping.
    ///
    /// The ray walks cell to cell (a 3D DDA in brick coordinates) while the *union* of the ranges seen so
    /// far, the previous sample's value included, stays transparent: every sample skipped, and the one
    /// the march takes at the returned point, lies in that union, so every segment between two of them
    /// (pre-integrated over the values in between) has σ = 0. Checking each cell alone would not do:
    /// two transparent ranges may have a visible band between them.
    ///
    /// Where the level of detail blends in the parent's brick, a blended value lies between the two
    /// levels' values, so each fine cell's range is joined with every parent voxel its samples read there
    /// (`blend`, [`cell_entries::BlendCells`]).
    #[inline]
    pub(super) fn skip_transparent_cells(
        &self,
        fine: &BrickRef,
        (fine_line, walk): (&BrickLine, &CellWalk),
        blend: Option<BlendCells>,
        prev: Option<&Prev>,
        Span {
            t,
            exit,
            step,
            noisy,
        }: Span,
        visible_until: &mut f32,
    ) -> Option<f32> {
        // Still inside the cell last found visible: nothing to skip (an early answer only ever means
        // a sample taken instead of skipped, which changes no pixel).
        if t < *visible_until {
            return None;
        }
        let c = fine_line.at(t);
        let per = self.cells_per_axis;
        let cell_coord = |v: f32| (v - 1.0) * (1.0 / CELL_VOXELS as f32);
        let mut k = cell_index3(
            cell_coord(c.x),
            cell_coord(c.y),
            cell_coord(c.z),
            per as u32 - 1,
        )
        .map(|k| k as usize);
        // In transfer-function entries: the same decisions as in windowed values, and unions are
        // integer min/max ([`cell_entries`]).
        let range_of = |k: [usize; 3]| self.cell_range(fine, blend, k, noisy);
        let cell = range_of(k);
        // Where the ray leaves the current cell's column along each axis: only the axis stepped
        // along changes from one cell to the next.
        let mut faces = [0, 1, 2].map(|a| cell_face(fine_line, walk, a, k[a]));
        if !self.tf.is_transparent_entries(cell) {
            *visible_until = earliest_face(faces, exit).0;
            return None;
        }
        let mut union = prev.map_or(cell, |q| cell.union(TfTables::entry_range(q.x, q.x)));
        if !self.tf.is_transparent_entries(union) {
            return None;
        }
        // Walk on while the next cell keeps the union transparent; `t_end` is where the run leaves the
        // last cell taken.
        let t_end = loop {
            let (t_cell, axis) = earliest_face(faces, exit);
            let Some(a) = axis else { break t_cell };
            let next = k[a].wrapping_add(walk.step[a]);
            if next >= per {
                break t_cell;
            }
            k[a] = next;
            faces[a] = cell_face(fine_line, walk, a, next);
            let widened = union.union(range_of(k));
            if !self.tf.is_transparent_entries(widened) {
                break t_cell;
            }
            union = widened;
        };
        let steps = ((t_end - t) / step).floor();
        (steps >= 1.0).then_some(t + steps * step)
    }

    /// The windowed value range of macro cell `k` of `fine` — joined with its footprint in the parent's
    /// brick (`blend`, [`cell_entries::BlendCells`]) when the march blends the two — as transfer-function
    /// entries: this render's table, or converted here where the noise widens the range (`noisy`).
    #[inline(always)]
    fn cell_range(
        &self,
        fine: &BrickRef,
        blend: Option<BlendCells>,
        k: [usize; 3],
        noisy: bool,
    ) -> EntryRange {
        let per = self.cells_per_axis;
        let i = k[0] + per * (k[1] + per * k[2]);
        let widened = |packed: u32| {
            let (lo, hi) = self.noise_widened(self.window.range(packed), true);
            TfTables::entry_range(lo, hi)
        };
        match (blend, noisy) {
            (None, false) => cell_entries::cell(fine.entries, i),
            (None, true) => widened(self.pools.cells(fine.slot)[i]),
            (Some(b), false) => cell_entries::cell(b.entries, i),
            (Some(b), true) => widened(b.packed[i].load(Ordering::Relaxed)),
        }
    }

    /// The blend cells of `fine`, whose parent's brick is `coarse`, for this render.
    pub(super) fn blend_cells<'s>(&'s self, fine: &BrickRef, coarse: &BrickRef) -> BlendCells<'s> {
        self.cell_entries.blend_slot(
            fine.slot,
            self.pools.cells(fine.slot),
            coarse.voxels,
            [fine.slot, coarse.slot].map(|slot| self.pools.slot_writes[slot as usize]),
            (self.brick_layout, self.n, fine.child),
            &self.window,
        )
    }

    /// `range` widened by the most the noise can add where it applies (`noisy`), for skipping.
    #[inline(always)]
    pub(super) fn noise_widened(&self, (lo, hi): (f32, f32), noisy: bool) -> (f32, f32) {
        if noisy {
            self.amplify.widen(lo, hi)
        } else {
            (lo, hi)
        }
    }
}

/// Where the ray leaves a macro cell whose far faces it crosses at `faces` (per axis, from
/// [`cell_face`]) — or the node, at `exit`, if sooner — and through which axis's face
/// (`None`: the node's exit; the lowest axis on a tie).
///
/// Selects, not branches: which face a walk step crosses follows the ray's path from cell to cell, a
/// pattern a branch predictor guesses badly (callgrind's branch simulation put an eighth of the warm
/// bunny frame's mispredictions on this comparison).
#[inline(always)]
pub(super) fn earliest_face(faces: [f32; 3], exit: f32) -> (f32, Option<usize>) {
    const EXIT: usize = 3;
    let (mut t_cell, mut axis) = (exit, EXIT);
    for (a, &t_a) in faces.iter().enumerate() {
        let sooner = t_a < t_cell;
        t_cell = if sooner { t_a } else { t_cell };
        axis = if sooner { a } else { axis };
    }
    (t_cell, (axis != EXIT).then_some(axis))
}

/// Where the ray crosses the far face, along axis `a`, of the macro cells in column `k_a` of that axis
/// (`walk` the line's per-axis constants); `+∞` where the ray runs parallel to the axis.
#[inline(always)]
pub(super) fn cell_face(line: &BrickLine, walk: &CellWalk, a: usize, k_a: usize) -> f32 {
    let cell_lo = 1.0 + (k_a * CELL_VOXELS) as f32;
    // Where the coordinate falls, `cell_lo + 0` is `cell_lo` and the infinite cap leaves it.
    let bound = (cell_lo + walk.far[a]).min(walk.cap[a]);
    let t = (bound - line.c0.as_array_ref()[a]) * walk.inv_dc[a];
    if walk.parallel[a] { f32::INFINITY } else { t }
}
