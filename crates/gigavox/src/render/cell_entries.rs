//! The bricks' macro-cell value ranges as transfer-function table entries, converted once per slot and
//! render, for the CPU caster's empty-space skipping inside bricks.
//!
//! Skipping a run of macro cells (`caster::FrameConstants::skip_transparent_cells`) tests the union of
//! the value ranges of the cells a ray crosses. From the stored unorm16 ranges each test costs two window
//! applications and a float-to-entry conversion per cell, and a ray makes such tests at most of its
//! samples in air (a third of the CT bunny's frame time went there). As [`EntryRange`]s the same test is a
//! load, an integer min/max per cell and one table look-up, and it decides exactly the same: the entry
//! range of a union is the union of the entry ranges ([`TfTables::entry_range`] is monotone in both ends).
//!
//! The entries depend on the render's window and transfer function, so a table belongs to one render:
//! the caster takes it from the pools for the render and gives it back after (a render running beside
//! it builds its own). A slot is converted the first time a ray of the render takes its brick — its
//! `cells_per_brick` conversions against the many tests rays make inside it — by whichever thread gets
//! there first; two threads converting one slot at once store the same words. Memory: one word per
//! macro cell beside the brick's own packed ranges, 1/64 of its voxels' values.

use std::sync::atomic::{AtomicU32, Ordering};

use super::transfer::{EntryRange, TfTables, Window};

/// Per slot, its cells' entry ranges for the current render ([`CellEntries::begin`]).
#[derive(Debug)]
pub struct CellEntries {
    /// The current render; 0 is never one, so a slot filled for no render reads as stale.
    render: u32,
    /// Per slot: the render its entries were converted for.
    filled: Vec<AtomicU32>,
    /// Per slot and cell (x fastest, as the brick's ranges): [`EntryRange::pack`].
    entries: Vec<AtomicU32>,
    cells: usize,
}

impl CellEntries {
    pub fn new(slots: usize, cells_per_brick: usize) -> Self {
        Self {
            render: 0,
            filled: (0..slots).map(|_| AtomicU32::new(0)).collect(),
            entries: (0..slots * cells_per_brick)
                .map(|_| AtomicU32::new(0))
                .collect(),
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
            for f in &self.filled {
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
                let (lo, hi) = window.range(packed);
                entry.store(TfTables::entry_range(lo, hi).pack(), Ordering::Relaxed);
            }
            self.filled[s].store(self.render, Ordering::Release);
        }
        out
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
    use crate::node::pack_range;
    use crate::render::transfer::TransferFunction;

    /// Every cell's entry range, and every union of two, decides transparency as the windowed float
    /// ranges do, for windows that clip either end; a new render re-converts with its own window.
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
