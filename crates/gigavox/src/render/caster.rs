//! The CPU ray caster: GigaVoxels' rendering on rayon, and the reference the GPU backend must match.
//!
//! Per ray (all in one pass over the image, tiles of pixels in parallel, [`super::pixel_tiles`]):
//! 1. Clip to the volume's real bounds (world box); outside it there is nothing.
//! 2. March sample positions `t_k` along the ray. At each new node, *kd-restart*: descend from the root to
//!    the node containing `p(t)` at the fine level of the level-of-detail rule ([`super::lod`]) for the
//!    pixel's cone at `t`. No stack: the next node is found again from the root — or taken from the
//!    previous ray of the tile, which crossed about the same nodes, where one of its descents provably
//!    ends at the same node ([`super::recent_descents`]: five descents in six at 512² on the CT bunny).
//! 3. Stop descending early where the tree ends (terminal), where the children are not resident (a
//!    *subdivision request*), at a constant node (integrated in closed form), or at a node whose value
//!    range the transfer function makes transparent (skipped without touching a brick).
//! 4. In a data node, sample its brick (or, if it is absent — a *brick request* — the finest resident
//!    ancestor's) every `step_voxels` voxels of that level until the ray leaves the node, blending with the
//!    parent level's brick by the fractional level of detail (quadrilinear filtering: no popping). What
//!    the march needs is set up once per node: brick coordinates linear in `t`, the level's chord
//!    (no logarithm per sample), whether the parent is needed at all. Shading reads the bricks'
//!    precomputed normals, blended like the values. Runs of macro cells (4³ voxels, with their value
//!    ranges stored beside the brick) that the transfer function makes transparent are jumped over in
//!    one step, also inside the blend (see `FrameConstants::skip_transparent_cells`), tested as
//!    transfer-function table entries converted once per slot and render ([`super::cell_entries`]).
//! 5. Composite front to back with pre-integrated segments; stop at `termination_opacity`.
//!
//! Every tile and brick slot a ray uses is stamped with the frame number; each stamp or request that is new
//! this frame goes to the thread's feedback lists, which are merged after the frame.
//!
//! Two kinds of pass share this march ([`Mode`]):
//! - An *interactive frame* ([`render`]) casts every ray from the eye and shows the finest resident
//!   ancestor where data is missing.
//! - A *still pass* ([`render_pass`]) continues each unfinished ray from where the previous pass left it
//!   ([`RayState`]). A ray stops where the data it wants is not resident — a node not subdivided deep
//!   enough, its brick, or the parent brick its level-of-detail blend needs — before it samples anything
//!   there, records the requests, and resumes at the same `t` with the same accumulated colour in a later
//!   pass. It never falls back to coarser data, so the operations it performs are exactly those of one
//!   uninterrupted ray over fully resident data: a converged still is the same image bit for bit whatever
//!   the pools' sizes. Finished rays are locked (never cast again), so what they used may be evicted; a
//!   stopped ray reports as used only what it needs where it stopped, so the pool has to hold only the
//!   stopped rays' next bricks, not the frame's working set. After stopping, a ray may *look ahead*: march
//!   on with coarser fallbacks, composite nothing, stamp nothing, and report what it will want further
//!   along as prefetch requests, which the cache manager serves after the stopped rays' own requests.

use rustc_hash::FxHashSet;
use std::sync::atomic::{AtomicU32, Ordering};

use glam::{UVec3, Vec3, Vec4};
use rayon::prelude::*;
use wide::f32x4;

use super::amplify::AmplifyConstants;
use super::camera::{RayGenerator, intersect_box};
use super::cell_entries::{self, BlendCells, CellEntries};
use super::lod::{Lod, LodLine, MAX_LEVELS, fine_weight, target_of};
use super::pixel_tiles::{PixelTile, pixel_tiles, split_by_tile, to_row_major};
use super::recent_descents::{Reach, RecentDescents};
use super::shading::phong;
use super::transfer::{EntryRange, Segment, TfTables, Window};
use super::{Image, RenderSettings, RenderStats, Shading, View};
use crate::brick::{BrickLayout, CELL_VOXELS, Normal, normal_at, sample_trilinear, trilinear_at};
use crate::float_index::cell_index3;
use crate::node::SlotCoord;
use crate::pool::{CpuPools, Feedback, Request, RequestKind};
use crate::tree::child_index;
use crate::volume::VolumeInfo;

/// Look-ahead requests use the request-flag bits above the [`RequestKind::flag`] bits.
const PREFETCH_FLAG_SHIFT: u32 = 2;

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
    /// The level-of-detail rule: levels, blend weights, steps, the gradient scale.
    lod: Lod,
    /// Noise detail past the finest level ([`super::amplify`]); no octaves when off.
    amplify: AmplifyConstants,
    n: u32,
    brick_size: f32,
    edge: usize,
    /// Macro cells per brick axis.
    cells_per_axis: usize,
    /// The cells' transfer-function entries for this render.
    cell_entries: &'a CellEntries,
    /// The tree's bricks.
    brick_layout: BrickLayout,
}

/// Per-thread feedback and counters. Rayon folds contiguous tiles in order and merges accumulators in
/// order, so lists built without the shared atomic stamps (a still's) come out in ray order.
#[derive(Default)]
struct Scratch {
    used_tiles: Vec<u32>,
    used_slots: Vec<u32>,
    requests: Vec<Request>,
    prefetch: Vec<Request>,
    /// What a still pass has listed already (per accumulator; the cache manager takes repeats).
    still_seen: StillSeen,
    stats: RenderStats,
    /// Descents by the level they ended at. A descent visits one node per level down to its last, so
    /// these give [`RenderStats::nodes_visited`] at the end (one count per descent, not per visit).
    descent_ends: [u64; MAX_LEVELS],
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
    fn merge(mut self, mut other: Scratch) -> Scratch {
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
}

/// How a march treats data that is not resident, and what it reports.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// An interactive frame: sample the finest resident ancestor, stamp what is used, request the rest.
    Frame,
    /// A still pass: stop before the first node whose data is not all resident; stamp only what the
    /// stopped ray needs there.
    Still,
    /// Look-ahead after a still ray stopped: like `Frame`, but compositing into a copy that is thrown
    /// away, stamping nothing, and filing requests as prefetch.
    LookAhead,
}

/// Where a ray of a still stands between passes: everything the march carries from one sample to the
/// next, so a resumed ray continues exactly as if it had never stopped.
#[derive(Clone, Copy, Debug)]
pub struct RayState {
    status: RayStatus,
    t: f32,
    colour: Vec3,
    transmittance: f32,
    depth: f32,
    prev: Option<Prev>,
    prev_transparent: bool,
    /// The windowed field at `t` read from the border of the data region the ray left just before it
    /// stopped: what that region's bricks (no longer held) would give a transparent node entered at `t`.
    border_x: Option<f32>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum RayStatus {
    /// Not cast yet.
    Fresh,
    /// Stopped at `t` for data that was not resident.
    Stopped,
    /// Left the volume or reached the termination opacity: its pixel is final.
    Done,
}

impl Default for RayState {
    fn default() -> Self {
        Self {
            status: RayStatus::Fresh,
            t: 0.0,
            colour: Vec3::ZERO,
            transmittance: 1.0,
            depth: f32::INFINITY,
            prev: None,
            prev_transparent: true,
            border_x: None,
        }
    }
}

impl RayState {
    /// True once the ray's pixel is final.
    pub fn is_done(&self) -> bool {
        self.status == RayStatus::Done
    }

    /// Premultiplied RGBA over `background` of what the ray has accumulated so far.
    fn rgba(&self, background: [f32; 4]) -> [f32; 4] {
        let (c, tr) = (self.colour, self.transmittance);
        [
            c.x + tr * background[0],
            c.y + tr * background[1],
            c.z + tr * background[2],
            (1.0 - tr) + tr * background[3],
        ]
    }
}

/// A brick to sample: its voxels and the tree-space box of its node.
#[derive(Clone, Copy)]
struct BrickRef<'a> {
    /// Slot index, for the usage stamp.
    slot: u32,
    voxels: &'a [u16],
    normals: &'a [Normal],
    /// Macro-cell ranges of the brick as this render's transfer-function entries ([`cell_entries`]),
    /// for skipping transparent cells inside it (the packed unorm16 ones are `CpuPools::cells`).
    entries: &'a [AtomicU32],
    lo: Vec3,
    inv_size: f32,
    level: u32,
    /// Integer coordinates of the node within its level (the noise lattice's address).
    node: UVec3,
    /// Which child of its parent the node is, per axis (`node mod N`): where its cells lie in the parent's
    /// brick ([`crate::brick::footprint_ranges`]).
    child: [u8; 3],
}

/// A brick found on the way down, before its slices are taken ([`FrameConstants::brick_ref`]).
#[derive(Clone, Copy)]
struct BrickAt {
    slot: SlotCoord,
    lo: Vec3,
    size: f32,
    level: u32,
    node: UVec3,
    /// `node mod N`: which child of its parent the node is.
    child: [u8; 3],
}

/// Where a descent ended.
#[derive(Clone, Copy)]
enum Located<'a> {
    /// A region of one transfer-function coordinate: constant nodes (`exact`: the field is `lo = hi`
    /// throughout), and data nodes whose whole windowed range `[lo, hi]` is transparent (see
    /// [`stand_in`]).
    Uniform { lo: f32, hi: f32, exact: bool },
    /// A data region sampled from `fine`, blended with `coarse` (its parent) when present.
    Data {
        fine: BrickRef<'a>,
        coarse: Option<BrickRef<'a>>,
    },
    /// Nothing resident at all (only before the root brick exists): treated as transparent.
    Nothing,
}

/// The value a uniform region stands for: a constant node's, or for a transparent data node the range
/// value nearest the previous sample `x_prev` (values inside only matter at the region's two ends).
#[inline]
fn stand_in(lo: f32, hi: f32, x_prev: Option<f32>) -> f32 {
    x_prev.map_or(lo, |x| x.clamp(lo, hi))
}

#[derive(Clone, Copy)]
struct Descent<'a> {
    located: Located<'a>,
    /// Tree-space box of the deepest node reached: the ray samples this result until it leaves it.
    lo: Vec3,
    size: f32,
    /// Level and pool index of the deepest node, and of its parent with whether the parent has a brick.
    level: u32,
    parent: Option<(u32, bool)>,
    /// Node tiles passed on the way down, root tile first: what the ray needs resident to get here.
    path: [u32; MAX_LEVELS],
    path_len: usize,
    /// Pool index of the deepest node, whether it has a brick, and whether it stopped the descent for
    /// want of children (not subdivided): what [`FrameConstants::file_requests`] asks for.
    node: u32,
    has_brick: bool,
    unsubdivided: bool,
    /// Target levels (inclusive) whose descents to the same point stop at this node: one where the
    /// level of detail stopped it, all from its level down where the tree did ([`RecentDescents`]).
    targets: [u32; 2],
}

impl Descent<'_> {
    /// The descent reached the node the level of detail wants (or a terminal, constant or transparent
    /// node above it) and that node's own brick: nothing coarser stands in.
    fn complete(&self) -> bool {
        matches!(self.located, Located::Uniform { .. }) || (!self.unsubdivided && self.has_brick)
    }
}

/// The previous sample of a ray: position, transfer-function coordinate and its integral entry.
#[derive(Clone, Copy, Debug)]
struct Prev {
    t: f32,
    x: f32,
    integral: Vec4,
    /// `x` stands in for an unknown value (the end of a skipped transparent node).
    estimated: bool,
}

/// Brick coordinates along a ray inside one node: `c(t) = c0 + dc·t`, with no per-sample transform.
/// In lanes x, y, z (lane 3 zero), as the fetches take them ([`trilinear_at`]); the skip walk reads one
/// axis at a time through `as_array_ref` (indexing a `Vec3` by a variable is a three-way match).
#[derive(Clone, Copy)]
struct BrickLine {
    c0: f32x4,
    dc: f32x4,
}

impl BrickLine {
    fn new(c0: Vec3, dc: Vec3) -> Self {
        let lanes = |v: Vec3| f32x4::new([v.x, v.y, v.z, 0.0]);
        Self {
            c0: lanes(c0),
            dc: lanes(dc),
        }
    }

    /// `c(t)` in lanes: per lane the product and sum `Vec3` arithmetic does (no fused multiply-add), so
    /// the same coordinates bit for bit.
    #[inline]
    fn lanes_at(&self, t: f32) -> f32x4 {
        self.c0 + self.dc * f32x4::splat(t)
    }

    #[inline]
    fn at(&self, t: f32) -> Vec3 {
        xyz(self.lanes_at(t))
    }
}

/// Lanes x, y, z as a `Vec3`.
#[inline(always)]
fn xyz(lanes: f32x4) -> Vec3 {
    let [x, y, z, _] = lanes.to_array();
    Vec3::new(x, y, z)
}

/// What the skip walk needs of a brick line's direction, per axis and fixed for the node, so that a step
/// from macro cell to macro cell selects by the direction's sign instead of branching on it: the axis a
/// step crosses follows the ray's path, a pattern a branch predictor guesses badly.
#[derive(Clone, Copy)]
struct CellWalk {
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
    fn new(line: &BrickLine, brick_size: f32) -> Self {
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
struct Span {
    /// The current sample, the node's exit and the step.
    t: f32,
    exit: f32,
    step: f32,
    /// Noise detail may apply in this node: cell ranges are widened by what it can add.
    noisy: bool,
}

/// The data region a ray left last, for the first value of a transparent node entered next.
#[derive(Clone, Copy)]
enum LastData<'a> {
    Bricks(BrickRef<'a>, Option<BrickRef<'a>>),
    /// The value those bricks gave at the point where the ray stopped (a resumed ray holds no bricks).
    Value(f32),
}

impl LastData<'_> {
    /// The windowed field at `p = p(t)`.
    #[inline]
    fn value(&self, frame: &FrameConstants, p: Vec3, t: f32) -> f32 {
        match self {
            LastData::Bricks(fine, coarse) => {
                frame.field_at(fine, coarse.as_ref(), p, frame.lod.level(t))
            }
            LastData::Value(x) => *x,
        }
    }
}

/// Composites a segment front to back into `(colour, transmittance, depth)`; the depth records `t` where
/// the opacity first reaches `depth_opacity`.
#[inline]
fn composite(
    seg: Segment,
    t: f32,
    (colour, transmittance, depth): (&mut Vec3, &mut f32, &mut f32),
    depth_opacity: f32,
) {
    if seg.alpha > 0.0 {
        *colour += Vec3::from(seg.rgb) * (*transmittance * seg.alpha);
        *transmittance *= 1.0 - seg.alpha;
        if depth.is_infinite() && 1.0 - *transmittance >= depth_opacity {
            *depth = t;
        }
    }
}

/// Renders `view` from `pools` as an interactive frame, stamping usage with `frame`. Returns the image,
/// the deduplicated feedback, and the frame's counters. Clears the request flags it reports.
pub fn render(
    pools: &CpuPools,
    info: &VolumeInfo,
    view: &View,
    frame: u32,
) -> (Image, Feedback, RenderStats) {
    render_with(pools, info, view, frame, None)
}

/// One pass of a still: continues every unfinished ray in `rays` (one per pixel, in the caster's
/// tile-major order, [`super::pixel_tiles`]; all [`RayState::default`] for the first pass) from where it
/// stopped, until it finishes or reaches data that is not resident. `look_ahead` lets stopped rays
/// report what they will want further along ([`Feedback::prefetch`]). The image shows what every ray
/// has accumulated so far; once every ray is done it is the converged still.
///
/// # Panics
/// If `rays.len()` is not the view's pixel count.
pub fn render_pass(
    pools: &CpuPools,
    info: &VolumeInfo,
    view: &View,
    frame: u32,
    rays: &mut [RayState],
    look_ahead: bool,
) -> (Image, Feedback, RenderStats) {
    assert_eq!(
        rays.len(),
        view.width as usize * view.height as usize,
        "one ray state per pixel"
    );
    render_with(pools, info, view, frame, Some((rays, look_ahead)))
}

fn render_with(
    pools: &CpuPools,
    info: &VolumeInfo,
    view: &View,
    frame: u32,
    still: Option<(&mut [RayState], bool)>,
) -> (Image, Feedback, RenderStats) {
    let start = std::time::Instant::now();
    let cell_entries = take_cell_entries(pools);
    let constants = FrameConstants::new(pools, info, view, frame, &cell_entries);
    let width = view.width as usize;
    let tiles = pixel_tiles(width, view.height as usize);
    let pixels = width * view.height as usize;
    // Tile-major while casting (see `pixel_tiles`): each tile, a work item, owns one slice of each.
    let mut rgba = vec![[0.0f32; 4]; pixels];
    let mut depth = vec![f32::INFINITY; pixels];
    let still_pass = still.is_some();
    // A still pass's ray states are tile-major too: each tile's work item resumes its own.
    let (states, look_ahead): (Vec<Option<&mut [RayState]>>, bool) = match still {
        Some((states, look_ahead)) => {
            let by_tile = split_by_tile(states, &tiles);
            (by_tile.into_iter().map(Some).collect(), look_ahead)
        }
        None => (tiles.iter().map(|_| None).collect(), false),
    };
    let work: Vec<_> = tiles
        .iter()
        .zip(split_by_tile(&mut rgba, &tiles))
        .zip(split_by_tile(&mut depth, &tiles))
        .zip(states)
        .map(|(((tile, colour), depth), states)| (*tile, colour, depth, states))
        .collect();
    let scratch = work
        .into_par_iter()
        .fold(
            Scratch::default,
            |mut scratch, (tile, colour, depth, states)| {
                constants.tile(tile, colour, depth, states, look_ahead, &mut scratch);
                scratch
            },
        )
        .reduce(Scratch::default, Scratch::merge);
    give_back_cell_entries(pools, cell_entries);
    let Scratch {
        mut used_tiles,
        mut used_slots,
        mut requests,
        mut prefetch,
        mut stats,
        descent_ends,
        ..
    } = scratch;
    stats.nodes_visited = nodes_visited(&descent_ends);
    if !still_pass {
        // Two threads may both see a stamp change in the same frame: deduplicate.
        used_tiles.sort_unstable();
        used_tiles.dedup();
        used_slots.sort_unstable();
        used_slots.dedup();
        requests.dedup();
    }
    // A still pass keeps its lists in ray order (see `Feedback`); repeats across threads are harmless.
    prefetch.dedup();
    pools.clear_requests(&requests);
    pools.clear_requests(&prefetch);
    let image = Image {
        width: view.width,
        height: view.height,
        rgba: to_row_major(&rgba, width, &tiles),
        depth: to_row_major(&depth, width, &tiles),
    };
    stats.seconds = start.elapsed().as_secs_f64();
    let feedback = Feedback {
        frame,
        used_tiles,
        used_slots,
        requests,
        prefetch,
        bytes_read_back: 0,
    };
    (image, feedback, stats)
}

/// Node visits per level from the levels descents ended at: each visited one node on every level above.
fn nodes_visited(descent_ends: &[u64; MAX_LEVELS]) -> Vec<u64> {
    let Some(deepest) = descent_ends.iter().rposition(|&n| n > 0) else {
        return Vec::new();
    };
    let mut visits: Vec<u64> = descent_ends[..=deepest]
        .iter()
        .rev()
        .scan(0, |below, &n| {
            *below += n;
            Some(*below)
        })
        .collect();
    visits.reverse();
    visits
}

/// The pools' cell-entry table, begun for a new render (a fresh one if another render holds it).
fn take_cell_entries(pools: &CpuPools) -> CellEntries {
    let (slots, cells) = (
        pools.layout.slots() as usize,
        pools.layout.cells_per_brick(),
    );
    let kept = pools
        .cell_entries
        .lock()
        .ok()
        .and_then(|mut kept| kept.take())
        .filter(|t| t.fits(slots, cells));
    let mut table = kept.unwrap_or_else(|| CellEntries::new(slots, cells));
    table.begin();
    table
}

fn give_back_cell_entries(pools: &CpuPools, table: CellEntries) {
    if let Ok(mut kept) = pools.cell_entries.lock() {
        *kept = Some(table);
    }
}

impl<'a> FrameConstants<'a> {
    fn new(
        pools: &'a CpuPools,
        info: &VolumeInfo,
        view: &'a View,
        frame: u32,
        cell_entries: &'a CellEntries,
    ) -> Self {
        let rays = view
            .camera
            .rays(view.width, view.height)
            .expect("View cameras are validated when built");
        let tree = info.tree;
        Self {
            pools,
            rays,
            tf: &view.tf,
            window: view.window,
            settings: view.settings,
            frame,
            world_hi: info.world_extent(),
            tree_from_world: info.tree_extent().recip(),
            lod: Lod::new(info, &view.settings, &rays),
            amplify: AmplifyConstants::new(&view.settings.amplify, &tree),
            n: tree.n,
            brick_size: tree.brick_size as f32,
            edge: BrickLayout::new(tree.brick_size).edge(),
            cells_per_axis: crate::brick::cells_per_axis(tree.brick_size),
            cell_entries,
            brick_layout: BrickLayout::new(tree.brick_size),
        }
    }
}

impl FrameConstants<'_> {
    /// One tile's rays, row by row; `colour`, `depth` and (in a still pass) `states` are the tile's
    /// pixels in that order. The tile keeps its own recent descents, so what they hold depends only on
    /// its earlier rays, whatever thread casts it, and the descents a render counts are the same on any
    /// number of threads.
    fn tile(
        &self,
        tile: PixelTile,
        colour: &mut [[f32; 4]],
        depth: &mut [f32],
        mut states: Option<&mut [RayState]>,
        look_ahead: bool,
        scratch: &mut Scratch,
    ) {
        let recent = &mut RecentDescents::default();
        for y in 0..tile.height {
            for x in 0..tile.width {
                let i = y * tile.width + x;
                let (px, py) = ((tile.x0 + x) as u32, (tile.y0 + y) as u32);
                recent.begin_ray();
                let state = match states.as_deref_mut() {
                    Some(states) => {
                        let state = &mut states[i];
                        if !state.is_done() {
                            self.march(px, py, state, Mode::Still, recent, scratch);
                            if look_ahead && state.status == RayStatus::Stopped {
                                let mut probe = *state;
                                self.march(px, py, &mut probe, Mode::LookAhead, recent, scratch);
                            }
                        }
                        *state
                    }
                    None => {
                        let mut state = RayState::default();
                        self.march(px, py, &mut state, Mode::Frame, recent, scratch);
                        state
                    }
                };
                colour[i] = state.rgba(self.settings.background);
                depth[i] = state.depth;
            }
        }
    }

    /// Marches one ray from where `state` stands until it leaves the volume or becomes opaque — or, in a
    /// still pass, until it reaches data that is not resident (see the module docs).
    fn march<'d>(
        &'d self,
        px: u32,
        py: u32,
        state: &mut RayState,
        mode: Mode,
        recent: &mut RecentDescents<Descent<'d>>,
        scratch: &mut Scratch,
    ) {
        if mode != Mode::LookAhead {
            scratch.stats.rays += 1;
        }
        let ray = self.rays.ray_at(px, py, self.settings.subpixel);
        let Some((t_near, t_far)) = intersect_box(&ray, Vec3::ZERO, self.world_hi) else {
            state.status = RayStatus::Done;
            return;
        };
        let origin = ray.origin * self.tree_from_world;
        let dir = ray.direction * self.tree_from_world;
        let inv_dir = dir.recip();
        let view_dir = ray.direction;
        let shaded = self.settings.shading == Shading::Phong;
        let done_opacity = self.settings.termination_opacity;
        let depth_opacity = self.settings.depth_opacity;

        let mut colour = state.colour;
        let mut transmittance = state.transmittance;
        let mut depth = state.depth;
        let mut prev = state.prev;
        // The previous sample may be transparent (σ = 0): only then can a transparent cell be skipped.
        let mut prev_transparent = state.prev_transparent;
        // The data region the ray just left, whose brick border still covers the next half voxel.
        let mut last_data = state.border_x.map(LastData::Value);
        let mut t = if state.status == RayStatus::Fresh {
            t_near
        } else {
            state.t
        };

        'ray: while t <= t_far && 1.0 - transmittance < done_opacity {
            let level_wanted = self.lod.level(t);
            let p = origin + dir * t;
            let (descent, new) = self.locate(p, level_wanted, mode, recent, scratch);
            let exit = exit_distance(origin, inv_dir, descent.lo, descent.size).min(t_far);
            // The level along the ray inside a data node: its chord, exact at entry and exit.
            let line = matches!(descent.located, Located::Data { .. })
                .then(|| self.lod.line_from(level_wanted, t, exit));
            match mode {
                // A reused descent was stamped when it was new, this frame.
                Mode::Frame if new => self.stamp_descent(descent, mode, scratch),
                Mode::Frame => {}
                Mode::Still if !self.all_resident(descent, line.as_ref(), exit, scratch) => {
                    // Stop before sampling anything here; what the ray needs to go on stays protected.
                    self.stamp_descent(descent, mode, scratch);
                    *state = RayState {
                        status: RayStatus::Stopped,
                        t,
                        colour,
                        transmittance,
                        depth,
                        prev,
                        prev_transparent,
                        border_x: last_data.map(|last| last.value(self, p, t)),
                    };
                    scratch.stats.rays_stopped += 1;
                    return;
                }
                Mode::Still | Mode::LookAhead => {}
            }
            match descent.located {
                Located::Nothing => {
                    prev = None;
                    prev_transparent = true;
                    last_data = None;
                    t = self.next_sample_after(exit, t, t_near);
                }
                Located::Uniform { lo, hi, exact } => {
                    let x = stand_in(lo, hi, prev.map(|q| q.x));
                    // Entering a transparent data node: its first sample lies within a step of the region
                    // just left, whose brick border holds the true value there.
                    let x_here = match (exact, last_data) {
                        (false, Some(last)) => last.value(self, p, t),
                        _ => x,
                    };
                    let i_here = self.tf.integral_at(x_here);
                    if let Some(q) = prev {
                        composite(
                            self.tf.segment(q.x, q.integral, x_here, i_here, t - q.t),
                            t,
                            (&mut colour, &mut transmittance, &mut depth),
                            depth_opacity,
                        );
                    }
                    // Every sample inside is x (a constant node) or transparent (a skipped data node):
                    // integrate to the last grid point inside in one segment, and resume on the grid of
                    // the level wanted at the exit.
                    let exit_step = self.lod.step(self.lod.target_level(exit));
                    let t_next = next_sample_on_grid(exit, t, t_near, exit_step);
                    let t_last = (t_next - exit_step).max(t);
                    let i_x = self.tf.integral_at(x);
                    if t_last > t {
                        composite(
                            self.tf.segment(x, i_x, x, i_x, t_last - t),
                            t_last,
                            (&mut colour, &mut transmittance, &mut depth),
                            depth_opacity,
                        );
                    }
                    // A skipped node's value at its last sample is not known; the next data region
                    // reads it from its own border (see below).
                    prev = Some(Prev {
                        t: t_last,
                        x,
                        integral: i_x,
                        estimated: !exact,
                    });
                    prev_transparent = self.tf.point_at(x).w <= 0.0;
                    last_data = None;
                    t = t_next;
                }
                Located::Data { fine, coarse } => {
                    let line = line.unwrap_or_else(|| self.lod.line_from(level_wanted, t, exit));
                    let step = self.lod.march_step(fine.level, line.level(t));
                    // Noise may apply somewhere inside (the level only coarsens along the ray).
                    let noisy = self.amplify.active(fine.level, line.level(t));
                    // The level of detail only coarsens along a ray: if the fine level's weight is still 1
                    // where the ray leaves the node, no sample here blends, and the coarse brick is idle.
                    let coarse = coarse.filter(|_| fine_weight(line.level(exit), fine.level) < 1.0);
                    let blend = coarse.as_ref().map(|cb| self.blend_cells(&fine, cb));
                    let fine_line = self.brick_line(&fine, origin, dir);
                    let walk = CellWalk::new(&fine_line, self.brick_size);
                    let coarse_line = coarse.as_ref().map(|c| self.brick_line(c, origin, dir));
                    // Where the ray leaves the macro cell last found to hold visible values: no need to
                    // check it again before.
                    let mut visible_until = f32::NEG_INFINITY;
                    if let Some(q) = prev.as_mut().filter(|q| q.estimated) {
                        let at = origin + dir * q.t;
                        q.x = self.field_at(&fine, coarse.as_ref(), at, self.lod.level(q.t));
                        q.integral = self.tf.integral_at(q.x);
                        q.estimated = false;
                        prev_transparent = self.tf.point_at(q.x).w <= 0.0;
                    }
                    loop {
                        if prev_transparent
                            && let Some(t_skip) = self.skip_transparent_cells(
                                &fine,
                                (&fine_line, &walk),
                                blend,
                                prev.as_ref(),
                                Span {
                                    t,
                                    exit,
                                    step,
                                    noisy,
                                },
                                &mut visible_until,
                            )
                        {
                            t = t_skip;
                        }
                        let c_fine = fine_line.lanes_at(t);
                        let mut value = trilinear_at(fine.voxels, self.edge, c_fine);
                        // The coarse level's brick coordinates and the fine level's weight, if blending.
                        let mut blend = None;
                        if let (Some(cb), Some(cl)) = (&coarse, &coarse_line) {
                            let w = fine_weight(line.level(t), fine.level);
                            if w < 1.0 {
                                let c_coarse = cl.lanes_at(t);
                                let vc = trilinear_at(cb.voxels, self.edge, c_coarse);
                                value = vc + (value - vc) * w;
                                blend = Some((cb, c_coarse, w));
                            }
                        }
                        scratch.stats.samples += 1;
                        let mut x = self.window.apply(value);
                        if noisy {
                            x = self.amplify.apply(x, xyz(c_fine), fine.node, line.level(t));
                        }
                        let i_x = self.tf.integral_at(x);
                        if let Some(q) = prev {
                            let mut seg = self.tf.segment(q.x, q.integral, x, i_x, t - q.t);
                            if shaded && seg.alpha > 1e-4 {
                                let n = Vec3::from(normal_at(fine.normals, self.edge, c_fine));
                                let n = match blend {
                                    Some((cb, c_coarse, w)) => {
                                        let nc =
                                            Vec3::from(normal_at(cb.normals, self.edge, c_coarse));
                                        nc + (n - nc) * w
                                    }
                                    None => n,
                                };
                                seg.rgb = phong(seg.rgb, n * self.lod.gradient_scale, view_dir);
                            }
                            // A segment that absorbs nothing has σ = 0 at its back end (σ ≥ 0): the cheap
                            // test that lets the next sample try to skip a transparent cell.
                            prev_transparent = seg.alpha <= 0.0;
                            composite(
                                seg,
                                t,
                                (&mut colour, &mut transmittance, &mut depth),
                                depth_opacity,
                            );
                        }
                        prev = Some(Prev {
                            t,
                            x,
                            integral: i_x,
                            estimated: false,
                        });
                        t += step;
                        if 1.0 - transmittance >= done_opacity {
                            break 'ray;
                        }
                        if t > exit {
                            break;
                        }
                    }
                    last_data = Some(LastData::Bricks(fine, coarse));
                }
            }
        }
        *state = RayState {
            status: RayStatus::Done,
            t,
            colour,
            transmittance,
            depth,
            prev,
            prev_transparent,
            border_x: None,
        };
    }

    /// In a still pass: whether everything the ray wants at this descent is resident — the node the level
    /// of detail asks for, its own brick, and its parent's brick if the blend inside the node uses it.
    /// When the parent's brick is missing it is requested here, with the rest, so both arrive together.
    /// `line` is the node's level line, made once per data descent for this check and the march.
    fn all_resident(
        &self,
        descent: &Descent,
        line: Option<&LodLine>,
        exit: f32,
        scratch: &mut Scratch,
    ) -> bool {
        match &descent.located {
            Located::Nothing => false,
            Located::Uniform { .. } => true,
            Located::Data { coarse, .. } => {
                let level = descent.level;
                // `line` is the data node's level line (the caller makes one for every data descent).
                let needs_coarse =
                    level > 0 && line.is_some_and(|l| fine_weight(l.level(exit), level) < 1.0);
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
    fn stamp_descent(&self, descent: &Descent, mode: Mode, scratch: &mut Scratch) {
        let slots = match &descent.located {
            Located::Data { fine, coarse } => [Some(fine.slot), coarse.map(|c| c.slot)],
            _ => [None, None],
        };
        let tiles = &descent.path[..descent.path_len];
        if mode == Mode::Still {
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
            return;
        }
        for &tile in tiles {
            self.stamp_tile(tile, scratch);
        }
        for slot in slots.into_iter().flatten() {
            self.stamp_slot(slot, scratch);
        }
    }

    /// The first sample position after a region ending at `exit` that was entered at `t`: on the step grid
    /// (measured from the volume entry `t_near`) of the level wanted at `exit`. Step lengths of successive
    /// levels divide each other, so the grids are nested and the positions agree with the samples a
    /// finer-level march would take (the dense reference's, when the finest level is forced).
    #[inline]
    fn next_sample_after(&self, exit: f32, t: f32, t_near: f32) -> f32 {
        next_sample_on_grid(exit, t, t_near, self.lod.step(self.lod.target_level(exit)))
    }

    /// The node containing `p` at the wanted level: a recent descent of this tile that answers it
    /// ([`RecentDescents`]), or a new descent (kept for the next rays). Files what the descent asks for
    /// either way. Returns whether the descent is new: only a new one has anything to stamp in a frame.
    #[inline]
    fn locate<'d, 'r>(
        &'d self,
        p: Vec3,
        level_wanted: f32,
        mode: Mode,
        recent: &'r mut RecentDescents<Descent<'d>>,
        scratch: &mut Scratch,
    ) -> (&'r Descent<'d>, bool) {
        let target = target_of(level_wanted);
        let noisy = self.noisy_below(level_wanted);
        if let Some(i) = recent.find(p, target, noisy) {
            scratch.stats.descents_reused += 1;
            let descent = recent.get(i);
            self.file_requests(descent, level_wanted, mode, scratch);
            return (descent, false);
        }
        let descent = self.descend(p, target, noisy, scratch);
        self.file_requests(&descent, level_wanted, mode, scratch);
        let reach = Reach::new(
            descent.lo,
            descent.size,
            descent.level,
            descent.targets,
            noisy,
        );
        (recent.insert(reach, descent), true)
    }

    /// Noise may apply below `level_wanted`: value ranges widen by what it can add (`amplify::widen`).
    #[inline]
    fn noisy_below(&self, level_wanted: f32) -> bool {
        self.amplify.octaves > 0 && level_wanted > self.amplify.finest as f32
    }

    /// Files the requests a descent makes for what is missing where it ended (as prefetch when looking
    /// ahead): the deepest node's children if it stopped for want of them, its brick, or else its
    /// parent's brick if the level of detail blends the two. Ancestors higher up are never needed again
    /// once a finer brick is resident, so asking for them would only churn the pool.
    #[inline]
    fn file_requests(&self, d: &Descent, level_wanted: f32, mode: Mode, scratch: &mut Scratch) {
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

    /// kd-restart: from the root down to the node containing `p` at level `target`, or as far as the
    /// resident tree allows, with value ranges widened by the noise where `noisy`. Files no requests
    /// ([`Self::file_requests`]) and stamps nothing — the caller decides what counts as used
    /// ([`Self::stamp_descent`]).
    fn descend(&self, p: Vec3, target: u32, noisy: bool, scratch: &mut Scratch) -> Descent<'_> {
        let pools = self.pools;
        let n = self.n;
        let mut node_index = 0u32;
        let mut level = 0u32;
        let mut lo = Vec3::ZERO;
        let mut size = 1.0f32;
        let mut best: Option<BrickAt> = None;
        let mut parent_of_best: Option<BrickAt> = None;
        let mut deepest_has_brick;
        // The node above the current one, and whether it has a brick.
        let mut parent_index: Option<(u32, bool)> = None;
        let mut path = [0u32; MAX_LEVELS];
        let mut path_len = 1;
        let mut unsubdivided = false;
        let mut coords = UVec3::ZERO;
        let mut child = [0u8; 3];
        scratch.stats.descents += 1;
        // Where the tree stops a descent, every deeper target stops there too; where the target does,
        // only that target.
        let targets = loop {
            let node = pools.nodes[node_index as usize];
            let (x_lo, x_hi) = self.window.range(pools.ranges[node_index as usize]);
            let (w_lo, w_hi) = self.noise_widened((x_lo, x_hi), noisy);
            let uniform = if node.is_constant() {
                let x = self.window.apply(node.constant_value());
                Some(Located::Uniform {
                    lo: x,
                    hi: x,
                    exact: true,
                })
            } else if self.tf.is_transparent(w_lo, w_hi) {
                Some(Located::Uniform {
                    lo: x_lo,
                    hi: x_hi,
                    exact: false,
                })
            } else {
                None
            };
            if let Some(located) = uniform {
                scratch.descent_ends[level as usize] += 1;
                return Descent {
                    located,
                    lo,
                    size,
                    level,
                    parent: parent_index,
                    path,
                    path_len,
                    node: node_index,
                    has_brick: node.brick().is_some(),
                    unsubdivided: false,
                    targets: [level, u32::MAX],
                };
            }
            // Only where a brick is, and without building its slices: most levels of a descent are passed
            // through, and only the last two bricks found are sampled.
            let here = node.brick().map(|slot| BrickAt {
                slot,
                lo,
                size,
                level,
                node: coords,
                child,
            });
            deepest_has_brick = here.is_some();
            if let Some(b) = here {
                parent_of_best = if best.is_some_and(|pb| pb.level + 1 == level) {
                    best
                } else {
                    None
                };
                best = Some(b);
            }
            if node.is_terminal() {
                break [level, u32::MAX];
            }
            if level >= target {
                break [level, level];
            }
            let tile = node.child_tile();
            if tile == 0 {
                unsubdivided = true;
                break [level + 1, u32::MAX];
            }
            // A tree has at most MAX_LEVELS levels, so the path (one tile per level) fits.
            path[path_len] = tile;
            path_len += 1;
            // The child holding p; rounding may put p a hair outside the node: the nearest child then.
            let rel = (p - lo) * (n as f32 / size);
            let c = cell_index3(rel.x, rel.y, rel.z, n - 1);
            size /= n as f32;
            lo += Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32) * size;
            child = c.map(|c| c as u8);
            coords = coords
                .wrapping_mul(UVec3::splat(n))
                .wrapping_add(UVec3::from(c));
            parent_index = Some((node_index, deepest_has_brick));
            node_index = tile * pools.layout.tile_nodes + child_index(n, c);
            level += 1;
        };
        // Only the bricks a ray samples count as used: ancestors passed on the way down may be evicted
        // (the root's brick, pinned, is the last fallback).
        scratch.descent_ends[level as usize] += 1;
        let located = match best {
            // Blend only when the sampled brick is the deepest node's own (not a fallback ancestor's).
            Some(fine) => {
                let coarse = if fine.level == level {
                    parent_of_best.map(|b| self.brick_ref(b))
                } else {
                    None
                };
                Located::Data {
                    fine: self.brick_ref(fine),
                    coarse,
                }
            }
            None => Located::Nothing,
        };
        Descent {
            located,
            lo,
            size,
            level,
            parent: parent_index,
            path,
            path_len,
            node: node_index,
            has_brick: deepest_has_brick,
            unsubdivided,
            targets,
        }
    }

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
    fn skip_transparent_cells(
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
    fn blend_cells<'s>(&'s self, fine: &BrickRef, coarse: &BrickRef) -> BlendCells<'s> {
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
    fn noise_widened(&self, (lo, hi): (f32, f32), noisy: bool) -> (f32, f32) {
        if noisy {
            self.amplify.widen(lo, hi)
        } else {
            (lo, hi)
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
    fn field_at(&self, fine: &BrickRef, coarse: Option<&BrickRef>, p: Vec3, level: f32) -> f32 {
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
    fn brick_line(&self, brick: &BrickRef, origin: Vec3, dir: Vec3) -> BrickLine {
        let scale = brick.inv_size * self.brick_size;
        BrickLine::new(Vec3::ONE + (origin - brick.lo) * scale, dir * scale)
    }

    /// The slices of the brick a descent chose.
    #[inline]
    fn brick_ref(&self, at: BrickAt) -> BrickRef<'_> {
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

/// Where the ray leaves a macro cell whose far faces it crosses at `faces` (per axis, from
/// [`cell_face`]) — or the node, at `exit`, if sooner — and through which axis's face
/// (`None`: the node's exit; the lowest axis on a tie).
///
/// Selects, not branches: which face a walk step crosses follows the ray's path from cell to cell, a
/// pattern a branch predictor guesses badly (callgrind's branch simulation put an eighth of the warm
/// bunny frame's mispredictions on this comparison).
#[inline(always)]
fn earliest_face(faces: [f32; 3], exit: f32) -> (f32, Option<usize>) {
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
fn cell_face(line: &BrickLine, walk: &CellWalk, a: usize, k_a: usize) -> f32 {
    let cell_lo = 1.0 + (k_a * CELL_VOXELS) as f32;
    // Where the coordinate falls, `cell_lo + 0` is `cell_lo` and the infinite cap leaves it.
    let bound = (cell_lo + walk.far[a]).min(walk.cap[a]);
    let t = (bound - line.c0.as_array_ref()[a]) * walk.inv_dc[a];
    if walk.parallel[a] { f32::INFINITY } else { t }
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
fn exit_distance(origin: Vec3, inv_dir: Vec3, lo: Vec3, size: f32) -> f32 {
    let hi = lo + Vec3::splat(size);
    let t0 = (lo - origin) * inv_dir;
    let t1 = (hi - origin) * inv_dir;
    t0.max(t1).min_element()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A brick line's coordinates in lanes are `c0 + dc·t` as `Vec3` arithmetic computes it, bit for bit
    /// (it fails if either side fuses the multiply-add), lane 3 zero.
    #[test]
    fn brick_line_lanes_are_its_coordinates() {
        let mut next = crate::test_random::xorshift(0x1a7e_5eed);
        let mut float = || (next() as f32 / u32::MAX as f32 - 0.5) * 80.0;
        for _ in 0..10_000 {
            let (c0, dc) = (
                Vec3::new(float(), float(), float()),
                Vec3::new(float(), float(), float()) * 0.01,
            );
            let line = BrickLine::new(c0, dc);
            let t = float().abs() * 4.0;
            let [x, y, z, w] = line.lanes_at(t).to_array();
            assert_eq!(
                [x, y, z].map(f32::to_bits),
                (c0 + dc * t).to_array().map(f32::to_bits)
            );
            assert_eq!(w, 0.0);
        }
    }

    /// The skip walk's cell faces: where the ray leaves cell column `k` along an axis it rises along, its
    /// coordinate is the column's upper face (capped at the node's far face M + 1); along a falling axis
    /// the lower face; parallel to an axis, never. And the earliest face: the node's exit wins ties, then
    /// the lowest axis.
    #[test]
    fn cell_faces_are_where_the_line_crosses_them() {
        let brick_size = 10.0; // three cells per axis, the last one short: its face is capped
        let mut next = crate::test_random::xorshift(0xfa_ce5);
        let mut float = || next() as f32 / u32::MAX as f32;
        for _ in 0..10_000 {
            let c0 = Vec3::new(float(), float(), float()) * brick_size + Vec3::ONE;
            let mut dc = Vec3::new(float(), float(), float()) - Vec3::splat(0.5);
            let parallel_axis = (float() * 4.0) as usize;
            if parallel_axis < 3 {
                dc[parallel_axis] = 0.0;
            }
            let line = BrickLine::new(c0, dc);
            let walk = CellWalk::new(&line, brick_size);
            for a in 0..3 {
                for k in 0..3 {
                    let t = cell_face(&line, &walk, a, k);
                    if dc[a] == 0.0 {
                        assert_eq!(t, f32::INFINITY);
                        continue;
                    }
                    let lo = 1.0 + (k * CELL_VOXELS) as f32;
                    let face = if dc[a] > 0.0 {
                        (lo + CELL_VOXELS as f32).min(brick_size + 1.0)
                    } else {
                        lo
                    };
                    let at = c0[a] + dc[a] * t;
                    assert!(
                        (at - face).abs() <= 1e-4 * (1.0 + t.abs() * dc[a].abs()),
                        "{at} {face}"
                    );
                }
            }
        }
        assert_eq!(earliest_face([3.0, 2.0, 2.0], 5.0), (2.0, Some(1)));
        assert_eq!(earliest_face([2.0, 3.0, 4.0], 2.0), (2.0, None));
        assert_eq!(
            earliest_face([f32::INFINITY, 7.0, 6.0], 9.0),
            (6.0, Some(2))
        );
        assert_eq!(earliest_face([f32::INFINITY; 3], 9.0), (9.0, None));
    }

    /// What a descent found, comparable: where it ended and what it located there.
    fn summary(d: &Descent) -> (Vec3, f32, u32, [u32; 2], u32, bool, bool, Vec<u32>, String) {
        let located = match d.located {
            Located::Uniform { lo, hi, exact } => format!("uniform {lo} {hi} {exact}"),
            Located::Data { fine, coarse } => {
                format!("data {} {:?}", fine.slot, coarse.map(|c| c.slot))
            }
            Located::Nothing => "nothing".into(),
        };
        (
            d.lo,
            d.size,
            d.level,
            d.targets,
            d.node,
            d.complete(),
            d.unsubdivided,
            d.path[..d.path_len].to_vec(),
            located,
        )
    }

    /// The claim `RecentDescents` rests on: wherever a stored descent's reach answers a point, a new
    /// descent to that point ends at the same node with the same result. Points are drawn near node
    /// faces (within a few margins), where rounding could send a descent elsewhere, and anywhere; the
    /// tree is a converged still's, for N = 2 and N = 3, every target level, with and without noise.
    #[test]
    fn a_reused_descent_is_the_descent_a_new_one_makes() {
        use crate::backend::CpuBackend;
        use crate::cache::CacheConfig;
        use crate::pool::{PoolBudget, PoolLayout};
        use crate::producer::Producer;
        use crate::producer::menger::MengerSponge;
        use crate::producer::sdf::{SdfProducer, SdfShape};
        use crate::render::camera::Camera;
        use crate::render::transfer::TransferFunction;
        use crate::session::Session;
        use std::sync::Arc;

        let sphere = SdfShape::SphereShell {
            centre: [0.5; 3],
            radius: 0.35,
            thickness: 0.05,
        };
        let producers: Vec<Arc<dyn Producer>> = vec![
            Arc::new(SdfProducer::new(sphere, 2, 8, 5).expect("sphere")),
            Arc::new(MengerSponge::new(9, 4).expect("sponge")),
        ];
        let mut checked = 0usize;
        for producer in producers {
            let info = producer.info().clone();
            let layout = PoolLayout::new(
                &info.tree,
                PoolBudget::default(),
                crate::pool::CPU_MAX_TEXTURE_EDGE,
            )
            .expect("layout");
            let tf = TransferFunction::preset("sponge", 1.0).expect("preset");
            let view = View {
                camera: Camera::framing(info.world_extent()),
                width: 48,
                height: 48,
                tf: std::sync::Arc::new(TfTables::new(&tf)),
                window: Window::IDENTITY,
                settings: RenderSettings::default(),
            };
            let mut session = Session::new(
                producer.clone(),
                CpuBackend::new(info.clone(), layout),
                CacheConfig::default(),
            )
            .expect("session");
            session.render_still(&view, 64, |_| {}).expect("still");
            let pools = session.backend().pools();
            let cell_entries = take_cell_entries(pools);
            let frame = FrameConstants::new(pools, &info, &view, 1, &cell_entries);
            let depth = info.tree.depth;
            let mut unit = crate::test_random::unit_stream(0x4f6c_dd1d);
            for _ in 0..4000 {
                let target = (unit() * depth as f32) as u32;
                let noisy = unit() < 0.25;
                let p = Vec3::new(unit(), unit(), unit()) * 0.98 + Vec3::splat(0.01);
                let mut scratch = Scratch::default();
                let first = frame.descend(p, target, noisy, &mut scratch);
                let reach = Reach::new(first.lo, first.size, first.level, first.targets, noisy);
                let m = crate::render::recent_descents::margin(first.level);
                for _ in 0..8 {
                    // Near a face or a corner of the node (either side), or anywhere inside.
                    let mut q = first.lo + Vec3::new(unit(), unit(), unit()) * first.size;
                    for a in 0..3 {
                        let pick = unit();
                        let offset = (unit() * 2.0 - 1.0) * 3.0 * m;
                        if pick < 0.3 {
                            q[a] = first.lo[a] + offset;
                        } else if pick < 0.6 {
                            q[a] = first.lo[a] + first.size + offset;
                        }
                    }
                    let t = target + (unit() * 3.0) as u32;
                    if !reach.answers(q, t, noisy) {
                        continue;
                    }
                    let again = frame.descend(q, t, noisy, &mut scratch);
                    assert_eq!(summary(&again), summary(&first), "{q} at target {t}");
                    checked += 1;
                }
            }
            give_back_cell_entries(pools, cell_entries);
        }
        assert!(checked > 5_000, "only {checked} points answered");
    }

    #[test]
    fn nodes_visited_counts_every_level_above_where_descents_ended() {
        let mut ends = [0u64; MAX_LEVELS];
        assert!(nodes_visited(&ends).is_empty());
        ends[0] = 2;
        ends[3] = 5;
        ends[1] = 1;
        assert_eq!(nodes_visited(&ends), vec![8, 6, 5, 5]);
    }
}
