//! The statistics of a still render, as `gigavox render --stats` writes them and the Python package's
//! `Renderer.stats` returns them: one definition, so the two always have the same keys.

use crate::cache::CacheStats;
use crate::pool::PoolLayout;
use crate::render::RenderStats;
use crate::session::Convergence;
use crate::tree::TreeShape;

/// Statistics of one still (or one interactive frame, with `passes = 1`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct StillStats {
    /// The image file written, when there is one.
    pub output: Option<String>,
    pub scene: String,
    pub width: u32,
    pub height: u32,
    pub tree: TreeShape,
    pub passes: u32,
    /// Sub-pixel rays per pixel averaged into the image.
    pub spp: u32,
    pub convergence: Convergence,
    pub seconds_total: f64,
    /// The final pass: rays, samples, nodes visited per level, descents, seconds.
    pub last_pass: RenderStats,
    /// All passes together: rays cast (a ray resumed in k passes counts k times), samples, seconds.
    pub rendered: RenderStats,
    /// Rates over all passes.
    pub rays_per_second: f64,
    pub samples_per_second: f64,
    pub bricks_produced: u64,
    pub bricks_produced_per_pass: Vec<u64>,
    /// Rays that finished in each pass (their pixels are locked from then on), all sub-pixel positions.
    pub rays_finished_per_pass: Vec<u64>,
    pub cache: CacheStats,
    pub hit_rate: f64,
    pub pool: PoolLayout,
    pub slots_in_use: u32,
    pub tiles_in_use: u32,
    /// Bricks resident (distinct contents) and nodes pointing at them (a shared brick counts once per node).
    pub distinct_bricks: u32,
    pub brick_references: u64,
    /// Node tiles resident (distinct subtrees, the root tile included) and references to them: parents
    /// pointing at them plus one for the root tile (a shared tile counts once per parent; equal to
    /// `distinct_tiles` when no tile is shared). [`crate::cache::CacheManager::tile_sharing`].
    pub distinct_tiles: u32,
    pub tile_references: u64,
    /// World distances that depth 0 and 65534 stand for, when a depth image was written.
    pub depth_range: Option<[f32; 2]>,
    /// Bytes the process read through the kernel while rendering (`rchar` of /proc/self/io): for a store,
    /// the compressed chunks it fetched. `None` where the platform does not say.
    pub bytes_read: Option<u64>,
    /// Peak resident memory of the process (VmHWM), when the platform says.
    pub peak_rss_bytes: Option<u64>,
    /// Reads a lazy source answered for this render (the Python package's array-likes: calls of their
    /// slicing); `None` for sources that are not read that way.
    pub reads: Option<u64>,
}

/// The world distances that 16-bit depth 0 and 65534 stand for: the span of the volume's bounding sphere
/// along the view (the eye's distance to its centre ∓ its radius, never before the eye).
pub fn depth_range(view: &crate::render::View, info: &crate::volume::VolumeInfo) -> [f32; 2] {
    let extent = info.world_extent();
    let radius = extent.length() * 0.5;
    let distance = (extent * 0.5 - view.camera.eye).length();
    [(distance - radius).max(0.0), distance + radius]
}

/// Bytes this process has read so far through read-like system calls (Linux `rchar`).
pub fn bytes_read_so_far() -> Option<u64> {
    let io = std::fs::read_to_string("/proc/self/io").ok()?;
    io.lines()
        .find_map(|l| l.strip_prefix("rchar:"))
        .and_then(|v| v.trim().parse().ok())
}

impl StillStats {
    /// The statistics of `still`, rendered by `session` with `view`; `bricks_produced_per_pass` as the
    /// still's `on_pass` collected them. The fields only a front end knows — `output`, `depth_range`,
    /// `bytes_read`, `peak_rss_bytes` — are `None` for it to fill.
    pub fn of_still<B: crate::backend::Backend>(
        info: &crate::volume::VolumeInfo,
        view: &crate::render::View,
        still: &crate::session::StillResult,
        session: &crate::session::Session<B>,
        bricks_produced_per_pass: Vec<u64>,
    ) -> Self {
        let cache = session.cache();
        let all = &still.rendered;
        let seconds = all.seconds.max(1e-9);
        Self {
            output: None,
            scene: info.name.clone(),
            width: view.width,
            height: view.height,
            tree: info.tree,
            passes: still.passes,
            spp: still.spp,
            convergence: still.convergence,
            seconds_total: still.seconds,
            last_pass: still.last_pass.clone(),
            rendered: all.clone(),
            rays_per_second: all.rays as f64 / seconds,
            samples_per_second: all.samples as f64 / seconds,
            bricks_produced: still.cache.bricks_produced,
            bricks_produced_per_pass,
            rays_finished_per_pass: still.rays_finished_per_pass.clone(),
            cache: still.cache,
            hit_rate: still.cache.hit_rate(),
            pool: *cache.layout(),
            slots_in_use: cache.occupancy().0,
            tiles_in_use: cache.occupancy().1,
            distinct_bricks: cache.brick_sharing().0,
            brick_references: cache.brick_sharing().1,
            distinct_tiles: cache.tile_sharing().0,
            tile_references: cache.tile_sharing().1,
            depth_range: None,
            bytes_read: None,
            peak_rss_bytes: None,
            reads: None,
        }
    }
}
