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
use web_time::Instant;

use crate::backend::{Backend, BackendError, Frame};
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

/// A pass begun with [`Session::begin_pass`] and not yet ended.
#[derive(Debug, Clone, Copy)]
pub struct PassStart {
    /// The frame number to render it as.
    pub frame: u32,
    bytes_uploaded: u64,
    start: Instant,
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
        let pass = self.begin_pass()?;
        let frame = match still {
            None => self.backend.render(view, pass.frame)?,
            Some((restart, look_ahead)) => self
                .backend
                .render_still_pass(view, pass.frame, restart, look_ahead)?,
        };
        Ok(self.end_pass(pass, frame))
    }

    /// The first half of a frame for callers that render it themselves, without waiting (the web
    /// viewer submits to the GPU and collects the frame on a later turn of the browser's event loop):
    /// numbers the frame and applies the cache manager's ready updates. Render frame
    /// [`PassStart::frame`] with the backend, then hand it to [`Session::end_pass`]; no other pass may
    /// begin in between.
    pub fn begin_pass(&mut self) -> Result<PassStart, SessionError> {
        let start = Instant::now();
        self.frame += 1;
        let updates = self.cache.begin_frame(self.frame);
        let bytes_uploaded = updates.bytes();
        self.backend.apply(&updates)?;
        Ok(PassStart {
            frame: self.frame,
            bytes_uploaded,
            start,
        })
    }

    /// The second half: the rays' feedback of the pass begun as `pass` goes to the cache manager.
    pub fn end_pass(&mut self, pass: PassStart, frame: Frame) -> FrameReport {
        let decision = self.cache.end_frame(&frame.feedback);
        let (slots_in_use, tiles_in_use) = self.cache.occupancy();
        FrameReport {
            frame: pass.frame,
            image: frame.image,
            render: frame.stats,
            cache: self.cache.frame_stats(),
            decision,
            slots_in_use,
            tiles_in_use,
            bytes_uploaded: pass.bytes_uploaded,
            working_set_slots: frame.feedback.used_slots.len(),
            working_set_tiles: frame.feedback.used_tiles.len(),
            wall_seconds: pass.start.elapsed().as_secs_f64(),
        }
    }

    /// Mutable access to the backend, for callers of [`Session::begin_pass`] that render themselves.
    pub fn backend_mut(&mut self) -> &mut B {
        &mut self.backend
    }

    /// Checks that the pools can converge a still (backends that resume rays need what one ray segment
    /// needs) and starts one: drive it with [`StillRun::next_pass`] and [`StillRun::absorb`] (what
    /// [`Session::render_still_until`] does, waiting), with the cache manager yielding while it runs
    /// (call [`Session::end_still`] when it is done or given up).
    pub fn begin_still(&mut self, view: &View, max_passes: u32) -> Result<StillRun, SessionError> {
        if self.backend.resumes_rays() {
            self.cache
                .layout()
                .check_still_minimum(&self.cache.tree())?;
        }
        self.cache.set_yielding(self.backend.resumes_rays());
        Ok(StillRun::new(view, max_passes))
    }

    /// The still begun with [`Session::begin_still`] is over.
    pub fn end_still(&mut self) {
        self.cache.set_yielding(false);
    }

    /// Repeats passes until every ray is done (or `max_passes`, or pools that cannot hold what one ray
    /// needs), calling `on_pass` after each. In async production mode each pass first waits for the
    /// previous pass's productions, so the result equals the deterministic one.
    ///
    /// With `view.settings.spp = S > 1` the still is supersampled: after the pixel-centre image has
    /// converged, each further sub-pixel position ([`crate::render::subpixel::offset`]) is converged the
    /// same way, and the result is the mean of the `S` images (premultiplied RGBA; depth from the centre
    /// sample). With a lens (`settings.aperture > 0`) each sample also has its own lens point
    /// ([`crate::render::lens::sample`]). `max_passes` bounds all passes together. With `spp = 1` the rays start where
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
        let mut run = self.begin_still(view, max_passes)?;
        let outcome = loop {
            self.cache.wait_for_pending();
            let (pass_view, restart, look_ahead) = run.next_pass();
            let report = match self.pass(&pass_view, Some((restart, look_ahead))) {
                Ok(report) => report,
                Err(e) => break Err(e),
            };
            if on_pass(&report).is_break() {
                break Ok(None);
            }
            if let Some(result) = run.absorb(&report, &self.cache) {
                break Ok(Some(result));
            }
        };
        self.end_still();
        outcome
    }
}

/// A still in progress, pass by pass: which pass comes next and when the still is done, apart from who
/// renders the passes and how long they wait (the blocking [`Session::render_still_until`], or a caller
/// that renders each pass on a later turn of an event loop with [`Session::begin_pass`]).
///
/// With `view.settings.spp = S > 1` each sub-pixel position ([`crate::render::subpixel::offset`]) is
/// converged in turn and the result is the mean of the `S` images; see [`Session::render_still`].
#[derive(Debug, Clone)]
pub struct StillRun {
    view: View,
    max_passes: u32,
    spp: u32,
    /// The sub-pixel position at work and its own pass budget and state.
    k: u32,
    sample_view: View,
    sample_max_passes: u32,
    own_passes: u32,
    look_ahead: bool,
    unfinished: u64,
    passes: u32,
    cache: CacheStats,
    finished: Vec<u64>,
    rendered: RenderStats,
    sum: Option<Image>,
    samples: u32,
    start: Instant,
}

impl StillRun {
    fn new(view: &View, max_passes: u32) -> Self {
        let spp = view.settings.spp.max(1);
        let mut run = Self {
            view: view.clone(),
            max_passes,
            spp,
            k: 0,
            sample_view: view.clone(),
            sample_max_passes: 0,
            own_passes: 0,
            look_ahead: true,
            unfinished: 0,
            passes: 0,
            cache: CacheStats::default(),
            finished: Vec::new(),
            rendered: RenderStats::default(),
            sum: None,
            samples: 0,
            start: Instant::now(),
        };
        run.start_sample(0);
        run
    }

    /// Sub-pixel position `k` starts, with the passes left.
    fn start_sample(&mut self, k: u32) {
        self.k = k;
        let mut sample_view = self.view.clone();
        if self.spp > 1 {
            sample_view.settings.subpixel = crate::render::subpixel::offset(k);
            // With a lens, each sample also starts on its own lens point and its cone covers its share of
            // the lens (`render::lens`: the shares tile the lens, so the mean is a thin-lens image).
            let (lens, aperture) =
                crate::render::lens::sample(k, self.spp, self.view.settings.aperture);
            sample_view.settings.lens = lens;
            sample_view.settings.aperture = aperture;
        }
        sample_view.settings.spp = 1;
        self.sample_view = sample_view;
        self.sample_max_passes = self.max_passes.saturating_sub(self.passes).max(1);
        self.own_passes = 0;
        self.look_ahead = true;
        self.unfinished = u64::from(self.view.width) * u64::from(self.view.height);
    }

    /// The next pass: its view (one sub-pixel position), whether it restarts the rays, whether stopped
    /// rays look ahead.
    pub fn next_pass(&self) -> (View, bool, bool) {
        (
            self.sample_view.clone(),
            self.own_passes == 0,
            self.look_ahead,
        )
    }

    /// Passes rendered so far.
    pub fn passes(&self) -> u32 {
        self.passes
    }

    /// Takes the report of the pass [`Self::next_pass`] described, rendered by the session whose cache
    /// is `cache`; the still's result once it is done (converged, or stopped by the pools or the pass
    /// limit).
    pub fn absorb(&mut self, report: &FrameReport, cache: &CacheManager) -> Option<StillResult> {
        self.rendered.merge(&report.render);
        self.rendered.seconds += report.render.seconds;
        self.own_passes += 1;
        self.passes += 1;
        self.cache = self.cache + report.cache;
        self.finished
            .push(self.unfinished.saturating_sub(report.render.rays_stopped));
        self.unfinished = report.render.rays_stopped;
        // Look ahead while the pools have room for what is asked: with a small pool, prefetched bricks
        // would only be evicted before their rays reach them.
        self.look_ahead = report.decision.deferred == 0;
        let own_passes = self.own_passes;
        let nothing_left = report.render.rays_stopped == 0
            && report.decision.actionable == 0
            && cache.pending() == 0;
        // A pass that could place nothing, with nothing on its way, will repeat itself forever. Data the
        // producer is still fetching is on its way.
        let placed_nothing =
            report.bytes_uploaded == 0 && own_passes > 1 && report.cache.awaiting_data == 0;
        let stalled = placed_nothing
            && cache.pending() == 0
            && (report.decision.dispatched == 0 || report.cache.failed_allocations > 0);
        let stalled =
            stalled || (cache.stats().failed_allocations > 0 && placed_nothing && own_passes > 2);
        let ended = if nothing_left {
            Convergence::Converged
        } else if stalled {
            Convergence::PoolTooSmall
        } else if own_passes >= self.sample_max_passes {
            Convergence::PassLimit
        } else {
            return None;
        };
        // This sub-pixel position is done.
        self.samples += 1;
        match self.sum.as_mut() {
            None => self.sum = Some(report.image.clone()),
            Some(acc) => {
                for (a, b) in acc.rgba.iter_mut().zip(&report.image.rgba) {
                    for c in 0..4 {
                        a[c] += b[c];
                    }
                }
            }
        }
        let convergence = if ended != Convergence::Converged {
            Some(ended)
        } else if self.k + 1 == self.spp {
            Some(Convergence::Converged)
        } else if self.passes >= self.max_passes {
            Some(Convergence::PassLimit)
        } else {
            None
        };
        match convergence {
            None => {
                self.start_sample(self.k + 1);
                None
            }
            Some(convergence) => Some(self.result(convergence, report.render.clone())),
        }
    }

    fn result(&mut self, convergence: Convergence, last_pass: RenderStats) -> StillResult {
        let mut image = self.sum.take().expect("at least one sample is rendered");
        if self.samples > 1 {
            let inv = 1.0 / self.samples as f32;
            for p in &mut image.rgba {
                for c in p.iter_mut() {
                    *c *= inv;
                }
            }
        }
        StillResult {
            image,
            passes: self.passes,
            convergence,
            spp: self.samples,
            last_pass,
            rendered: std::mem::take(&mut self.rendered),
            rays_finished_per_pass: std::mem::take(&mut self.finished),
            cache: self.cache,
            seconds: self.start.elapsed().as_secs_f64(),
        }
    }
}
