//! What rays report: every node tile and brick slot a ray uses is stamped with the frame number, and
//! every node whose data it missed gets request bits; each stamp or request new this frame goes to the
//! thread's lists ([`Scratch`]), merged after the frame into the pools' [`Feedback`]. A still pass lists
//! instead, in ray order, only what its stopped rays need where they stopped ([`FrameConstants::all_resident`]).

use std::sync::atomic::Ordering;

use rustc_hash::FxHashSet;

use super::descend::{Descent, Located};
use super::{FrameConstants, Mode, nodes_visited};
use crate::pool::{CpuPools, Feedback, Request, RequestKind};
use crate::render::RenderStats;
use crate::render::lod::{LodLine, MAX_LEVELS, fine_weight};

/// Look-ahead requests use the request-flag bits above the [`RequestKind::flag`] bits.
const PREFETCH_FLAG_SHIFT: u32 = 2;

/// Per-thread feedback and counters. Rayon folds contiguous tiles in order and merges accumulators in
/// order, so lists built without the shared atomic stamps (a still's) come out in ray order.
#[derive(Default)]
pub(super) struct Scratch {
    used_tiles: Vec<u32>,
    used_slots: Vec<u32>,
    requests: Vec<Request>,
    prefetch: Vec<Request>,
    /// What a still pass has listed already (per accumulator; the cache manager takes repeats).
    still_seen: StillSeen,
    pub(super) stats: RenderStats,
    /// Descents by the level they ended at. A descent visits one node per level down to its last, so
    /// these give [`RenderStats::nodes_visited`] at the end (one count per descent, not per visit).
    pub(super) descent_ends: [u64; MAX_LEVELS],
    /// The descents of the shadow cone being traced in a still pass: what the ray needs again when it
    /// resumes, listed only if the cone stops it ([`FrameConstants::list_shadow_trail`]).
    pub(super) shadow_trail: Vec<ShadowTrailEntry>,
}

/// What one descent of a shadow cone used: its path's tiles and the bricks it located.
#[derive(Clone, Copy)]
pub(super) struct ShadowTrailEntry {
    path: [u32; MAX_LEVELS],
    path_len: usize,
    slots: [Option<u32>; 2],
}

/// Keys are pool indices the caster made, not input an attacker picks: a fast hash without DoS
/// resistance is the right one.
#[derive(Default)]
struct StillSeen {
    tiles: FxHashSet<u32>,
    slots: FxHashSet<u32>,
    requests: FxHashSet<Request>,
}

impl Scratch {
    /// Notes a still pass's shadow descent on the cone's trail.
    pub(super) fn note_shadow_descent(&mut self, descent: &Descent) {
        self.shadow_trail.push(ShadowTrailEntry {
            path: descent.path,
            path_len: descent.path_len,
            slots: used_slots(descent),
        });
    }

    pub(super) fn merge(mut self, mut other: Scratch) -> Scratch {
        for (a, b) in self.descent_ends.iter_mut().zip(other.descent_ends) {
            *a += b;
        }
        self.used_tiles.append(&mut other.used_tiles);
        self.used_slots.append(&mut other.used_slots);
        self.requests.append(&mut other.requests);
        self.prefetch.append(&mut other.prefetch);
        self.stats.merge(&other.stats);
        self
    }

    /// The render's feedback and counters from the merged lists, clearing the request flags reported.
    pub(super) fn into_feedback(
        self,
        pools: &CpuPools,
        frame: u32,
        still_pass: bool,
    ) -> (Feedback, RenderStats) {
        let Scratch {
            mut used_tiles,
            mut used_slots,
            mut requests,
            mut prefetch,
            mut stats,
            descent_ends,
            ..
        } = self;
        stats.nodes_visited = nodes_visited(&descent_ends);
        if !still_pass {
            // Two threads may both see a stamp change in the same frame: deduplicate.
            used_tiles.sort_unstable();
            used_tiles.dedup();
            used_slots.sort_unstable();
            used_slots.dedup();
            requests.dedup();
        }
        // A still pass keeps its lists in ray order (see `Feedback`); repeats across threads are
        // harmless.
        prefetch.dedup();
        pools.clear_requests(&requests);
        pools.clear_requests(&prefetch);
        let feedback = Feedback {
            frame,
            used_tiles,
            used_slots,
            requests,
            prefetch,
            bytes_read_back: 0,
        };
        (feedback, stats)
    }
}

impl FrameConstants<'_> {
    /// In a still pass: whether everything the ray wants at this descent is resident — the node the level
    /// of detail asks for, its own brick, and its parent's brick if the blend inside the node uses it.
    /// When the parent's brick is missing it is requested here, with the rest, so both arrive together.
    /// `line` is the node's level line over the piece `[t, exit]` the ray marches next
    /// ([`crate::render::lod::Lod::piece_end`]), made once per data descent for this check and the march.
    pub(super) fn all_resident(
        &self,
        descent: &Descent,
        line: Option<&LodLine>,
        t: f32,
        exit: f32,
        scratch: &mut Scratch,
    ) -> bool {
        match &descent.located {
            Located::Nothing => false,
            Located::Uniform { .. } => true,
            Located::Data { coarse, .. } => {
                let level = descent.level;
                // `line` is the data node's level line over the piece `[t, exit]` (the caller makes one
                // for every data descent); its coarsest end decides whether the blend reads the parent.
                let needs_coarse = level > 0
                    && line.is_some_and(|l| {
                        fine_weight(self.lod.coarsest_on(l, t, exit), level) < 1.0
                    });
                let coarse_missing = needs_coarse && coarse.is_none();
                if coarse_missing && let Some((parent, false)) = descent.parent {
                    self.request(parent, RequestKind::Brick, Mode::Still, scratch);
                }
                descent.complete() && !coarse_missing
            }
        }
    }

    /// Reports what a descent used: the tiles on its path and the bricks it located. An interactive frame
    /// stamps them (each reported once per frame, in any order); a stopped still ray lists them in ray
    /// order, so that the cache manager knows whose needs come first.
    pub(super) fn stamp_descent(&self, descent: &Descent, mode: Mode, scratch: &mut Scratch) {
        let slots = used_slots(descent);
        let tiles = &descent.path[..descent.path_len];
        if mode == Mode::Still {
            list_still_use(tiles, slots, scratch);
            return;
        }
        for &tile in tiles {
            self.stamp_tile(tile, scratch);
        }
        for slot in slots.into_iter().flatten() {
            self.stamp_slot(slot, scratch);
        }
    }

    /// Files the requests a descent makes for what is missing where it ended (as prefetch when looking
    /// ahead): the deepest node's children if it stopped for want of them, its brick, or else its
    /// parent's brick if the level of detail blends the two. Ancestors higher up are never needed again
    /// once a finer brick is resident, so asking for them would only churn the pool.
    #[inline]
    pub(super) fn file_requests(
        &self,
        d: &Descent,
        level_wanted: f32,
        mode: Mode,
        scratch: &mut Scratch,
    ) {
        if matches!(d.located, Located::Uniform { .. }) {
            return;
        }
        if d.unsubdivided {
            self.request(d.node, RequestKind::Subdivide, mode, scratch);
        }
        if !d.has_brick {
            self.request(d.node, RequestKind::Brick, mode, scratch);
        } else if let Some((parent, false)) = d.parent
            && level_wanted < d.level as f32
        {
            self.request(parent, RequestKind::Brick, mode, scratch);
        }
    }

    /// Lists what the shadow cone that stopped a still ray used on its way, as the ray's needs.
    pub(super) fn list_shadow_trail(&self, scratch: &mut Scratch) {
        let trail = std::mem::take(&mut scratch.shadow_trail);
        for entry in &trail {
            list_still_use(&entry.path[..entry.path_len], entry.slots, scratch);
        }
        scratch.shadow_trail = trail;
    }

    /// Requests a brick in a still pass (in ray order).
    pub(super) fn request_still_brick(&self, node: u32, scratch: &mut Scratch) {
        self.request(node, RequestKind::Brick, Mode::Still, scratch);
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

    /// Files a request once per frame and list: look-ahead requests have flag bits of their own, so a
    /// node a look-ahead asked for first can still be asked for by a stopped ray. A still's own requests
    /// are listed in ray order, like its used entries.
    #[inline]
    fn request(&self, node: u32, kind: RequestKind, mode: Mode, scratch: &mut Scratch) {
        let request = Request { node, kind };
        let flags = &self.pools.request_flags[node as usize];
        let (bit, list) = match mode {
            Mode::Still => {
                if scratch.still_seen.requests.insert(request) {
                    scratch.requests.push(request);
                }
                return;
            }
            Mode::LookAhead => (kind.flag() << PREFETCH_FLAG_SHIFT, &mut scratch.prefetch),
            Mode::Frame => (kind.flag(), &mut scratch.requests),
        };
        if flags.load(Ordering::Relaxed) & bit == 0
            && flags.fetch_or(bit, Ordering::Relaxed) & bit == 0
        {
            list.push(request);
        }
    }
}

/// The bricks a descent samples: its fine brick and the parent's it blends with.
#[inline]
fn used_slots(descent: &Descent) -> [Option<u32>; 2] {
    match &descent.located {
        Located::Data { fine, coarse } => [Some(fine.slot), coarse.map(|c| c.slot)],
        _ => [None, None],
    }
}

/// Lists a still ray's needs once per accumulator, in ray order.
fn list_still_use(tiles: &[u32], slots: [Option<u32>; 2], scratch: &mut Scratch) {
    let seen = &mut scratch.still_seen;
    for &tile in tiles {
        if seen.tiles.insert(tile) {
            scratch.used_tiles.push(tile);
        }
    }
    for slot in slots.into_iter().flatten() {
        if seen.slots.insert(slot) {
            scratch.used_slots.push(slot);
        }
    }
}
