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
//!
//! The files follow the steps, with the same names as the WGSL caster's (`gigavox-gpu/shaders/raycast/`):
//! `march` the ray loop and its stop in a still pass, `descend` kd-restart, `segment` uniform
//! regions integrated in one segment and the sample grid, `sample` a data node's march through its
//! bricks, `skip` empty-space skipping inside a brick, `composite` what a ray accumulates,
//! `feedback` usage stamps and requests.

mod composite;
mod descend;
mod feedback;
mod march;
mod sample;
mod segment;
mod shadow;
mod skip;
#[cfg(test)]
mod tests;

use glam::Vec3;
use rayon::prelude::*;

use super::amplify::AmplifyConstants;
use super::camera::RayGenerator;
use super::cell_entries::CellEntries;
use super::light::LightConstants;
use super::light_cache::LightCache;
use super::lod::{Lod, MAX_LEVELS};
use super::pixel_tiles::{PixelTile, pixel_tiles, split_by_tile, to_row_major};
use super::transfer::{TfTables, Window};
use super::{Image, RenderSettings, RenderStats, View};
use crate::brick::BrickLayout;
use crate::pool::{CpuPools, Feedback};
use crate::volume::VolumeInfo;
pub use composite::RayState;
use composite::RayStatus;
use feedback::Scratch;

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
    /// The light of the scattering model ([`super::light`]).
    light: LightConstants,
    n: u32,
    brick_size: f32,
    edge: usize,
    /// Macro cells per brick axis.
    cells_per_axis: usize,
    /// The cells' transfer-function entries for this render.
    cell_entries: &'a CellEntries,
    /// The light's transmittance per brick, for an interactive frame's lit samples
    /// ([`super::light_cache`]); `None` in a still pass or without shadows.
    light_cache: Option<&'a LightCache>,
    /// The tree's bricks.
    brick_layout: BrickLayout,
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

/// What the caster keeps between renders of the same pools (their owner, the backend, keeps it): the
/// cells' transfer-function entries ([`super::cell_entries`]) and the light cache
/// ([`super::light_cache`]). Allocated by the first render that needs them.
#[derive(Debug, Default)]
pub struct CasterTables {
    pub cells: CellEntries,
    pub light: LightCache,
}

/// Renders `view` from `pools` as an interactive frame, stamping usage with `frame`. Returns the image,
/// the deduplicated feedback, and the frame's counters. Clears the request flags it reports.
/// `tables` are the caster's for these pools, kept by the caller between renders ([`CasterTables`]).
pub fn render(
    pools: &CpuPools,
    tables: &mut CasterTables,
    info: &VolumeInfo,
    view: &View,
    frame: u32,
) -> (Image, Feedback, RenderStats) {
    render_with(pools, tables, info, view, frame, None)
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
    tables: &mut CasterTables,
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
    render_with(pools, tables, info, view, frame, Some((rays, look_ahead)))
}

fn render_with(
    pools: &CpuPools,
    tables: &mut CasterTables,
    info: &VolumeInfo,
    view: &View,
    frame: u32,
    still: Option<(&mut [RayState], bool)>,
) -> (Image, Feedback, RenderStats) {
    let start = std::time::Instant::now();
    begin_cell_entries(pools, &mut tables.cells);
    let lit = view.settings.shading == super::Shading::Scatter
        && view.settings.lighting.shadow_cone_degrees.is_some();
    let light_cache = (lit && still.is_none()).then(|| {
        let slots = pools.layout.slots() as usize;
        tables.light.begin(view, slots, info.tree.brick_size);
        &tables.light
    });
    let constants = FrameConstants::new(pools, info, view, frame, &tables.cells, light_cache);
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
    let (feedback, mut stats) = scratch.into_feedback(pools, frame, still_pass);
    let image = Image {
        width: view.width,
        height: view.height,
        rgba: to_row_major(&rgba, width, &tiles),
        depth: to_row_major(&depth, width, &tiles),
    };
    stats.seconds = start.elapsed().as_secs_f64();
    (image, feedback, stats)
}

/// Readies `table` for a render from `pools`: sized for their slots (made anew if another layout's),
/// its entries from the last render forgotten.
fn begin_cell_entries(pools: &CpuPools, table: &mut CellEntries) {
    let (slots, cells) = (
        pools.layout.slots() as usize,
        pools.layout.cells_per_brick(),
    );
    if !table.fits(slots, cells) {
        *table = CellEntries::new(slots, cells);
    }
    table.begin();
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

impl<'a> FrameConstants<'a> {
    fn new(
        pools: &'a CpuPools,
        info: &VolumeInfo,
        view: &'a View,
        frame: u32,
        cell_entries: &'a CellEntries,
        light_cache: Option<&'a LightCache>,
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
            light: LightConstants::new(&view.settings.lighting),
            n: tree.n,
            brick_size: tree.brick_size as f32,
            edge: BrickLayout::new(tree.brick_size).edge(),
            cells_per_axis: crate::brick::cells_per_axis(tree.brick_size),
            cell_entries,
            light_cache,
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
        let recent = &mut march::TileDescents::default();
        for y in 0..tile.height {
            for x in 0..tile.width {
                let i = y * tile.width + x;
                let (px, py) = ((tile.x0 + x) as u32, (tile.y0 + y) as u32);
                recent.primary.begin_ray();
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
                depth[i] = state.depth();
            }
        }
    }
}
