//! The bricks' macro-cell value ranges as transfer-function table entries, converted once per slot and
//! render, for the CPU caster's empty-space skipping inside bricks.
//!
//! Skipping a run of macro cells (`caster::skip`'s `skip_transparent_cells`) tests the union of
//! the value ranges of the cells a ray crosses. From the stored unorm16 ranges each test costs two window
//! applications and a float-to-entry conversion per cell, and a ray makes such tests at most of its
//! samples in air (a third of the CT bunny's frame time went there). As [`EntryRange`]s the same test is a
//! load, an integer min/max per cell and one table look-up, and it decides exactly the same: the entry
//! range of a union is the union of the entry ranges ([`TfTables::entry_range`] is monotone in both ends).
//!
//! The entries depend on the render's window and transfer function, so a table's entries belong to one
//! render: the owner of the pools (the CPU backend) keeps one table and lends it to each render, which
//! begins it anew. A slot is converted the first time a ray of the render takes its brick — its
//! `cells_per_brick` conversions against the many tests rays make inside it — by whichever thread gets
//! there first; two threads converting one slot at once store the same words. Memory: one word per
//! macro cell beside the brick's own packed ranges, 1/64 of its voxels' values.
//!
//! Where the level of detail blends a brick with its parent's, a blended sample lies between the two
//! levels' values, so a cell's test must include every parent value its samples read. A slot's *blend*
//! cells ([`CellEntries::blend_slot`]) are its own ranges joined with their footprints in the parent's
//! brick ([`crate::brick::footprint_ranges`]): four parent voxels per axis for N = 2, where the parent's
//! own macro cells holding the child's cell reach six. On the CT bunny at 512², where every sample
//! blends, that lets a quarter fewer samples be taken (4.27 M → 3.28 M a frame). The joined ranges depend
//! only on the two bricks, so they are derived the first time a ray blends in the slot and kept while
//! both slots hold the bricks they were derived from (their write numbers, `CpuPools::slot_writes`, are
//! unique per write); their entries are converted once per render, like the slot's own. Memory: two
//! words per cell beside the entries (the joined range packed, for the noise's widening, and as
//! entries), and two write numbers per slot.

use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};

use super::transfer::{EntryRange, TfTables, Window};
use crate::brick::{BrickLayout, Voxel};
use crate::node::{pack_range, unpack_range};

/// Per slot, its cells' entry ranges for the current render ([`CellEntries::begin`]), and those of its
/// cells joined with their parent's footprints where rays blend it with its parent.
#[derive(Debug)]
pub struct CellEntries {
    /// The current render; 0 is never one, so a slot filled for no render reads as stale.
    render: u32,
    /// Per slot: the render its entries were converted for.
    filled: Vec<AtomicU32>,
    /// Per slot and cell (x fastest, as the brick's ranges): [`EntryRange::pack`].
    entries: Vec<AtomicU32>,
    /// Per slot: the render its blend cells' entries were converted for.
    blend_filled: Vec<AtomicU32>,
    /// Per slot: the write numbers of its brick and its parent's when its joined ranges were derived.
    blend_from: Vec<[AtomicU64; 2]>,
    /// Per slot, `2 · cells` words: the cells' joined ranges packed, then as entries.
    blend: Vec<AtomicU32>,
    cells: usize,
}

/// A slot's cells joined with their footprints in its parent's brick ([`CellEntries::blend_slot`]).
#[derive(Debug, Clone, Copy)]
pub struct BlendCells<'a> {
    /// Packed unorm16 ranges ([`crate::node::pack_range`]).
    pub packed: &'a [AtomicU32],
    /// As this render's entries ([`cell`]).
    pub entries: &'a [AtomicU32],
}

/// The packed entry range of a packed unorm16 range under `window`.
#[inline]
fn entries_of(packed: u32, window: &Window) -> u32 {
    let (lo, hi) = window.range(packed);
    TfTables::entry_range(lo, hi).pack()
}

fn zeroed(words: usize) -> Vec<AtomicU32> {
    (0..words).map(|_| AtomicU32::new(0)).collect()
}

/// An empty table, sized by the first render that takes it (`caster::render` fits it to its pools).
impl Default for CellEntries {
    fn default() -> Self {
        Self::new(0, 0)
    }
}

impl CellEntries {
    pub fn new(slots: usize, cells_per_brick: usize) -> Self {
        Self {
            render: 0,
            filled: zeroed(slots),
            entries: zeroed(slots * cells_per_brick),
            blend_filled: zeroed(slots),
            // No brick's write number: no slot's joined ranges are derived yet.
            blend_from: (0..slots)
                .map(|_| [AtomicU64::new(u64::MAX), AtomicU64::new(u64::MAX)])
                .collect(),
            blend: zeroed(2 * slots * cells_per_brick),
            cells: cells_per_brick,
        }
    }

    /// Whether this table serves pools of `slots` slots of `cells_per_brick` cells.
    pub fn fits(&self, slots: usize, cells_per_brick: usize) -> bool {
        self.filled.len() == slots && self.cells == cells_per_brick
    }

    /// Starts a render: every slot's entries become stale.
    pub fn begin(&mut self) {
        self.render = self.render.wrapping_add(1);
        if self.render == 0 {
            // After 2³² renders: forget every stamp rather than mistake an old one for this render's.
            for f in self.filled.iter().chain(&self.blend_filled) {
                f.store(0, Ordering::Relaxed);
            }
            self.render = 1;
        }
    }

    /// The entry ranges of the cells of `slot`, whose packed unorm16 ranges are `ranges`, under this
    /// render's `window` (and the transfer function's table size): converted now if this render has not
    /// yet. Entries are read with `Ordering::Relaxed`: this call's acquire orders them.
    #[inline]
    pub fn slot(&self, slot: u32, ranges: &[u32], window: &Window) -> &[AtomicU32] {
        let s = slot as usize;
        let out = &self.entries[s * self.cells..(s + 1) * self.cells];
        if self.filled[s].load(Ordering::Acquire) != self.render {
            for (entry, &packed) in out.iter().zip(ranges) {
                entry.store(entries_of(packed, window), Ordering::Relaxed);
            }
            self.filled[s].store(self.render, Ordering::Release);
        }
        out
    }

    /// The blend cells of `slot`: its cells' packed `ranges` joined with their footprints in `parent`,
    /// the brick of its node's parent, of which the node is child `child` (per axis) in a tree of
    /// branching `n`. `writes` are the write numbers of the slot's brick and of the parent's: the joined
    /// ranges are derived again only where either differs from those they were derived from, and
    /// converted to entries once per render.
    pub fn blend_slot(
        &self,
        slot: u32,
        ranges: &[u32],
        parent: &[Voxel],
        writes: [u64; 2],
        (layout, n, child): (BrickLayout, u32, [u8; 3]),
        window: &Window,
    ) -> BlendCells<'_> {
        let s = slot as usize;
        let (packed, entries) =
            self.blend[2 * s * self.cells..2 * (s + 1) * self.cells].split_at(self.cells);
        if self.blend_filled[s].load(Ordering::Acquire) != self.render {
            let from = &self.blend_from[s];
            // Acquire pairs with the release below: write numbers seen means their ranges seen. Two
            // threads deriving one slot at once store the same words.
            if from
                .iter()
                .zip(writes)
                .any(|(f, w)| f.load(Ordering::Acquire) != w)
            {
                let mut footprints = Vec::with_capacity(self.cells);
                crate::brick::footprint_ranges(parent, layout, n, child, &mut footprints);
                for ((p, &own), &footprint) in packed.iter().zip(ranges).zip(&footprints) {
                    let ((lo, hi), (f_lo, f_hi)) = (unpack_range(own), unpack_range(footprint));
                    p.store(pack_range(lo.min(f_lo), hi.max(f_hi)), Ordering::Relaxed);
                }
                for (f, w) in from.iter().zip(writes) {
                    f.store(w, Ordering::Release);
                }
            }
            for (p, e) in packed.iter().zip(entries) {
                e.store(
                    entries_of(p.load(Ordering::Relaxed), window),
                    Ordering::Relaxed,
                );
            }
            self.blend_filled[s].store(self.render, Ordering::Release);
        }
        BlendCells { packed, entries }
    }
}

/// The entry range of cell `i` of a slot's entries ([`CellEntries::slot`]).
#[inline(always)]
pub fn cell(entries: &[AtomicU32], i: usize) -> EntryRange {
    EntryRange::unpack(entries[i].load(Ordering::Relaxed))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::transfer::TransferFunction;

    /// Every cell's entry range, and every union of two, decides transparency as the windowed float
    /// ranges do, for windows that clip either end; a new render re-converts with its own window.
    /// A slot's blend cells join each cell's own range with its footprint in the parent's brick, as
    /// entries under each render's window; the joined ranges are derived again when either brick's write
    /// number changes, and only then.
    #[test]
    fn blend_cells_join_each_cell_with_its_parent_footprint() {
        let layout = BrickLayout::new(8);
        let cells = crate::brick::cells_per_axis(8).pow(3);
        let mut next = crate::test_random::xorshift(0x0b1e_7d00);
        let mut brick =
            || -> Vec<Voxel> { (0..layout.voxels()).map(|_| next() as Voxel).collect() };
        let (own, parent, other_parent) = (brick(), brick(), brick());
        let mut ranges = Vec::new();
        crate::brick::cell_ranges(&own, layout, &mut ranges);
        let joined_with = |parent: &[Voxel]| -> Vec<u32> {
            let mut footprints = Vec::new();
            crate::brick::footprint_ranges(parent, layout, 2, [1, 0, 1], &mut footprints);
            ranges
                .iter()
                .zip(&footprints)
                .map(|(&a, &b)| {
                    let ((lo, hi), (l, h)) = (unpack_range(a), unpack_range(b));
                    pack_range(lo.min(l), hi.max(h))
                })
                .collect()
        };
        let load = |words: &[AtomicU32]| -> Vec<u32> {
            words.iter().map(|w| w.load(Ordering::Relaxed)).collect()
        };
        let shape = (layout, 2, [1, 0, 1]);
        let mut table = CellEntries::new(3, cells);
        for (window, parent, writes, derived_from) in [
            ((0.0, 1.0), &parent, [5, 6], &parent),
            // A new window: the same joined ranges, new entries.
            ((0.3, 0.5), &parent, [5, 6], &parent),
            // A brick written again into the parent's slot: derived from it.
            ((0.3, 0.5), &other_parent, [5, 7], &other_parent),
            // The same write numbers: kept, whatever brick is named.
            ((0.0, 1.0), &parent, [5, 7], &other_parent),
        ] {
            let window = Window::new([0.0, 1.0], window.0, window.1).expect("window");
            table.begin();
            let blend = table.blend_slot(1, &ranges, parent, writes, shape, &window);
            let expected = joined_with(derived_from);
            assert_eq!(load(blend.packed), expected);
            let entries: Vec<u32> = expected
                .iter()
                .map(|&joined| {
                    let (lo, hi) = window.range(joined);
                    TfTables::entry_range(lo, hi).pack()
                })
                .collect();
            assert_eq!(load(blend.entries), entries);
        }
    }

    #[test]
    fn entries_decide_transparency_as_the_windowed_ranges_do() {
        let tf = TfTables::new(&TransferFunction::preset("bone", 1.0).expect("preset"));
        let mut next = crate::test_random::xorshift(0x2545_f491);
        // Narrow and wide ranges anywhere in the values: some transparent under each window, some not.
        let ranges: Vec<u32> = (0..64)
            .map(|_| {
                let lo = next() as u16;
                pack_range(lo, lo.saturating_add((next() % 8192) as u16))
            })
            .collect();
        let mut decided = [0; 2];
        let mut table = CellEntries::new(4, 64);
        for (lo, hi) in [(0.0, 1.0), (0.2, 0.6), (-0.5, 0.3), (0.7, 2.0)] {
            let window = Window::new([0.0, 1.0], lo, hi).expect("window");
            table.begin();
            let entries = table.slot(2, &ranges, &window);
            for i in 0..64 {
                let (x_lo, x_hi) = window.range(ranges[i]);
                let transparent = tf.is_transparent(x_lo, x_hi);
                assert_eq!(
                    tf.is_transparent_entries(cell(entries, i)),
                    transparent,
                    "cell {i}, window {lo}..{hi}"
                );
                decided[transparent as usize] += 1;
                let j = (i * 7 + 3) % 64;
                let (y_lo, y_hi) = window.range(ranges[j]);
                assert_eq!(
                    cell(entries, i).union(cell(entries, j)),
                    TfTables::entry_range(x_lo.min(y_lo), x_hi.max(y_hi)),
                    "cells {i} and {j}"
                );
            }
        }
        assert!(decided[0] > 20 && decided[1] > 20, "{decided:?}");
    }
}
