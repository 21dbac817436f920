//! A rendering session: one producer, one backend, one cache manager, and the frame loop that joins them.
//!
//! A frame is: apply the cache manager's ready updates → render → hand the rays' feedback back. A camera
//! path renders one interactive frame per camera with the per-frame budget. A still image repeats passes
//! (GigaVoxels' multi-pass update): each pass continues the rays that stopped where data was missing, from
//! where they stopped, while finished pixels stay locked, until every ray is done — so the still is the
//! exact full-detail image whatever the pools' sizes, as long as they hold what one ray segment needs
//! ([`crate::pool::PoolLayout::check_still_minimum`]).

use std::ops::ControlFlow;
use std::sync::Arc;
use std::time::Instant;

use crate::backend::{Backend, BackendError};
use crate::cache::{CacheConfig, CacheError, CacheManager, CacheStats, FrameDecision};
use crate::producer::Producer;
use crate::render::{Image, RenderStats, View};

#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error(transparent)]
    Cache(#[from] CacheError),
    #[error("backend failed: {0}")]
    Backend(#[from] BackendError),
    #[error(transparent)]
    Pool(#[from] crate::pool::PoolError),
}

/// One frame's outcome.
#[derive(Debug, Clone)]
pub struct FrameReport {
    pub frame: u32,
    pub image: Image,
    pub render: RenderStats,
    /// The cache manager's counters for this frame alone.
    pub cache: CacheStats,
    pub decision: FrameDecision,
    /// Slots and tiles in use after the frame.
    pub slots_in_use: u32,
    pub tiles_in_use: u32,
    /// Bytes written to the pools before this frame.
    pub bytes_uploaded: u64,
    /// Slots and tiles this frame's rays used: the frame's working set.
    pub working_set_slots: usize,
    pub working_set_tiles: usize,
    pub wall_seconds: f64,
}

/// How a still render ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Convergence {
    /// The last pass asked for nothing: the image is the full-detail image.
    Converged,
    /// Requests remain but the pools cannot hold what they need: the image shows coarser data where
    /// finer data did not fit (backends whose rays cannot resume), or unfinished rays stop short.
    PoolTooSmall,
    /// `max_passes` was reached with requests left.
    PassLimit,
}

#[derive(Debug, Clone)]
pub struct StillResult {
    pub image: Image,
    pub passes: u32,
    pub convergence: Convergence,
    /// Sub-pixel samples averaged into `image` (`settings.spp`, fewer if the still stopped early).
    pub spp: u32,
    /// Counters of the last pass.
    pub last_pass: RenderStats,
    /// Counters summed over all passes (`seconds`: the time spent rendering them).
    pub rendered: RenderStats,
    /// Rays that finished in each pass (all sub-pixel positions, in order): a pixel is locked once its
    /// ray is done.
    pub rays_finished_per_pass: Vec<u64>,
    /// Cache counters summed over all passes.
    pub cache: CacheStats,
    pub seconds: f64,
}

#[derive(Debug)]
pub struct Session<B: Backend> {
    backend: B,
    cache: CacheManager,
    frame: u32,
}

impl<B: Backend> Session<B> {
    /// Starts a session; the pools receive the root before the first frame.
    pub fn new(
        producer: Arc<dyn Producer>,
        mut backend: B,
        config: CacheConfig,
    ) -> Result<Self, SessionError> {
        let mut cache = CacheManager::new(producer, *backend.layout(), config)?;
        if let Some(initial) = cache.take_initial_updates() {
            backend.apply(&initial)?;
        }
        Ok(Self {
            backend,
            cache,
            frame: 0,
        })
    }

    pub fn backend(&self) -> &B {
        &self.backend
    }

    pub fn cache(&self) -> &CacheManager {
        &self.cache
    }

    pub fn cache_mut(&mut self) -> &mut CacheManager {
        &mut self.cache
    }

    /// Renders one frame with whatever is resident, then feeds its requests to the cache manager.
    pub fn frame(&mut self, view: &View) -> Result<FrameReport, SessionError> {
        self.pass(view, None)
    }

    /// An interactive frame (`still: None`) or a still pass (`Some((restart, look_ahead))`).
    fn pass(
        &mut self,
        view: &View,
        still: Option<(bool, bool)>,
    ) -> Result<FrameReport, SessionError> {
        let start = Instant::now();
        self.frame += 1;
        let updates = self.cache.begin_frame(self.frame);
        let bytes_uploaded = updates.bytes();
        self.backend.apply(&updates)?;
        let frame = match still {
            None => self.backend.render(view, self.frame)?,
            Some((restart, look_ahead)) => self
                .backend
                .render_still_pass(view, self.frame, restart, look_ahead)?,
        };
        let decision = self.cache.end_frame(&frame.feedback);
        let (slots_in_use, tiles_in_use) = self.cache.occupancy();
        Ok(FrameReport {
            frame: self.frame,
            image: frame.image,
            render: frame.stats,
            cache: self.cache.frame_stats(),
            decision,
            slots_in_use,
            tiles_in_use,
            bytes_uploaded,
            working_set_slots: frame.feedback.used_slots.len(),
            working_set_tiles: frame.feedback.used_tiles.len(),
            wall_seconds: start.elapsed().as_secs_f64(),
        })
    }

    /// Repeats passes until every ray is done (or `max_passes`, or pools that cannot hold what one ray
    /// needs), calling `on_pass` after each. In async production mode each pass first waits for the
    /// previous pass's productions, so the result equals the deterministic one.
    ///
    /// With `view.settings.spp = S > 1` the still is supersampled: after the pixel-centre image has
    /// converged, each further sub-pixel position ([`crate::render::subpixel::offset`]) is converged the
    /// same way, and the result is the mean of the `S` images (premultiplied RGBA; depth from the centre
    /// sample). `max_passes` bounds all passes together. With `spp = 1` the rays start where
    /// `settings.subpixel` says (the centre by default).
    pub fn render_still(
        &mut self,
        view: &View,
        max_passes: u32,
        mut on_pass: impl FnMut(&FrameReport),
    ) -> Result<StillResult, SessionError> {
        let still = self.render_still_until(view, max_passes, |report| {
            on_pass(report);
            ControlFlow::Continue(())
        })?;
        Ok(still.expect("never interrupted"))
    }

    /// [`Session::render_still`] that `on_pass` can stop between passes (`ControlFlow::Break`: the
    /// viewer's camera moved): `None` then, and the pools keep what the passes produced.
    pub fn render_still_until(
        &mut self,
        view: &View,
        max_passes: u32,
        mut on_pass: impl FnMut(&FrameReport) -> ControlFlow<()>,
    ) -> Result<Option<StillResult>, SessionError> {
        let start = Instant::now();
        if self.backend.resumes_rays() {
            self.cache
                .layout()
                .check_still_minimum(&self.cache.tree())?;
        }
        let spp = view.settings.spp.max(1);
        let mut cache = CacheStats::default();
        let mut passes = 0;
        let mut sum: Option<Image> = None;
        let mut samples = 0;
        let mut last_pass = RenderStats::default();
        let mut convergence = Convergence::Converged;
        let mut finished = Vec::new();
        let mut rendered = RenderStats::default();
        for k in 0..spp {
            let mut sample_view = view.clone();
            if spp > 1 {
                sample_view.settings.subpixel = crate::render::subpixel::offset(k);
            }
            sample_view.settings.spp = 1;
            let converged = self.converge(
                &sample_view,
                max_passes.saturating_sub(passes).max(1),
                &mut passes,
                &mut cache,
                &mut finished,
                &mut |report: &FrameReport| {
                    rendered.merge(&report.render);
                    rendered.seconds += report.render.seconds;
                    on_pass(report)
                },
            )?;
            let Some((image, ended, stats)) = converged else {
                return Ok(None);
            };
            last_pass = stats;
            samples += 1;
            match sum.as_mut() {
                None => sum = Some(image),
                Some(acc) => {
                    for (a, b) in acc.rgba.iter_mut().zip(&image.rgba) {
                        for c in 0..4 {
                            a[c] += b[c];
                        }
                    }
                }
            }
            if ended != Convergence::Converged {
                convergence = ended;
                break;
            }
            if passes >= max_passes && k + 1 < spp {
                convergence = Convergence::PassLimit;
                break;
            }
        }
        let mut image = sum.expect("at least one sample is rendered");
        if samples > 1 {
            let inv = 1.0 / samples as f32;
            for p in &mut image.rgba {
                for c in p.iter_mut() {
                    *c *= inv;
                }
            }
        }
        Ok(Some(StillResult {
            image,
            passes,
            convergence,
            spp: samples,
            last_pass,
            rendered,
            rays_finished_per_pass: finished,
            cache,
            seconds: start.elapsed().as_secs_f64(),
        }))
    }

    /// Passes of one sub-pixel position until every ray is done (or the pools or `max_passes` stop it);
    /// `None` when `on_pass` breaks.
    #[allow(clippy::too_many_arguments)]
    fn converge(
        &mut self,
        view: &View,
        max_passes: u32,
        passes: &mut u32,
        cache: &mut CacheStats,
        finished: &mut Vec<u64>,
        on_pass: &mut impl FnMut(&FrameReport) -> ControlFlow<()>,
    ) -> Result<Option<(Image, Convergence, RenderStats)>, SessionError> {
        let mut own_passes = 0;
        let mut look_ahead = true;
        let mut unfinished = u64::from(view.width) * u64::from(view.height);
        self.cache.set_yielding(self.backend.resumes_rays());
        let outcome = loop {
            self.cache.wait_for_pending();
            let report = match self.pass(view, Some((own_passes == 0, look_ahead))) {
                Ok(report) => report,
                Err(e) => break Err(e),
            };
            own_passes += 1;
            *passes += 1;
            if on_pass(&report).is_break() {
                break Ok(None);
            }
            *cache = *cache + report.cache;
            finished.push(unfinished.saturating_sub(report.render.rays_stopped));
            unfinished = report.render.rays_stopped;
            // Look ahead while the pools have room for what is asked: with a small pool, prefetched bricks
            // would only be evicted before their rays reach them.
            look_ahead = report.decision.deferred == 0;
            let nothing_left = report.render.rays_stopped == 0
                && report.decision.actionable == 0
                && self.cache.pending() == 0;
            // A pass that could place nothing, with nothing on its way, will repeat itself forever.
            let placed_nothing = report.bytes_uploaded == 0 && own_passes > 1;
            let stalled = placed_nothing
                && self.cache.pending() == 0
                && (report.decision.dispatched == 0 || report.cache.failed_allocations > 0);
            let stalled = stalled
                || (self.cache.stats().failed_allocations > 0 && placed_nothing && own_passes > 2);
            let convergence = if nothing_left {
                Some(Convergence::Converged)
            } else if stalled {
                Some(Convergence::PoolTooSmall)
            } else if own_passes >= max_passes {
                Some(Convergence::PassLimit)
            } else {
                None
            };
            if let Some(convergence) = convergence {
                break Ok(Some((report.image, convergence, report.render)));
            }
        };
        self.cache.set_yielding(false);
        outcome
    }
}
