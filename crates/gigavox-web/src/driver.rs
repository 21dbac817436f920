//! The session on the UI loop: what the native viewer's render worker does on its thread, done here in
//! steps that never wait, because a browser tab has one thread and nothing on it may block. An order
//! (an interactive frame, or the still of the view) is submitted to the GPU; each turn of the UI loop
//! [`Driver::poll`]s it, and the frame's results are collected once the GPU's mappings are done (their
//! callbacks fire from the browser's event loop between turns). A still submits its next pass when the
//! previous one has come back. Production is deterministic within the per-frame budget (no threads):
//! the bricks a frame's rays asked for are produced when its feedback arrives, bounded by the budget's
//! count and time.

use gigavox::cache::CacheStats;
use gigavox::render::{Image, View};
use gigavox::session::{PassStart, Session, StillRun};
use gigavox_gpu::GpuBackend;
use gigavox_viewer::cache_state::CacheState;
use gigavox_viewer::refine::Pass;

/// Passes a still may take before it is shown as it stands.
const STILL_MAX_PASSES: u32 = 100_000;

/// What an order brought back.
#[derive(Debug)]
pub enum Reply {
    /// The interactive frame ordered, with the time its rays took.
    Frame {
        pass: Pass,
        generation: u64,
        image: Image,
        seconds: f64,
        frame_cache: CacheStats,
    },
    /// A pass of the still at work (more follow).
    StillPass {
        generation: u64,
        image: Image,
        seconds: f64,
        frame_cache: CacheStats,
    },
    /// The still is done (`None`: given up, the view changed).
    Still(Option<Image>),
}

#[derive(Debug)]
enum Work {
    Idle,
    Frame {
        pass: Pass,
        generation: u64,
        start: PassStart,
    },
    Still {
        run: Box<StillRun>,
        generation: u64,
        start: PassStart,
    },
}

#[derive(Debug)]
pub struct Driver {
    session: Session<GpuBackend>,
    work: Work,
    /// The cache after the latest frame.
    pub cache: CacheState,
}

impl Driver {
    pub fn new(session: Session<GpuBackend>) -> Self {
        Self {
            session,
            work: Work::Idle,
            cache: CacheState::default(),
        }
    }

    pub fn session(&self) -> &Session<GpuBackend> {
        &self.session
    }

    /// An order is at work.
    pub fn busy(&self) -> bool {
        !matches!(self.work, Work::Idle)
    }

    /// Submits `pass` of `view`: an interactive frame, or the still (its `spp` sub-pixel samples) when
    /// `pass.still`. Must not be busy.
    pub fn submit(&mut self, view: View, pass: Pass, generation: u64) -> anyhow::Result<()> {
        anyhow::ensure!(!self.busy(), "one order at a time");
        if pass.still {
            let run = self.session.begin_still(&view, STILL_MAX_PASSES)?;
            let start = self.submit_still_pass(&run)?;
            self.work = Work::Still {
                run: Box::new(run),
                generation,
                start,
            };
        } else {
            let start = self.session.begin_pass()?;
            self.session
                .backend_mut()
                .submit_frame(&view, start.frame, None)?;
            self.work = Work::Frame {
                pass,
                generation,
                start,
            };
        }
        Ok(())
    }

    fn submit_still_pass(&mut self, run: &StillRun) -> anyhow::Result<PassStart> {
        let (view, restart, _look_ahead) = run.next_pass();
        let start = self.session.begin_pass()?;
        self.session
            .backend_mut()
            .submit_frame(&view, start.frame, Some(restart))?;
        Ok(start)
    }

    /// What the order at work has brought back since, if anything; never waits. `generation` is the
    /// view's count of changes now: a still whose view changed gives up after the pass at work.
    pub fn poll(&mut self, generation: u64) -> anyhow::Result<Option<Reply>> {
        if !self.busy() {
            return Ok(None);
        }
        let Some(frame) = self.session.backend_mut().collect()? else {
            return Ok(None);
        };
        match std::mem::replace(&mut self.work, Work::Idle) {
            Work::Idle => Ok(None),
            Work::Frame {
                pass,
                generation: ordered,
                start,
            } => {
                let report = self.session.end_pass(start, frame);
                self.cache = CacheState::of(self.session.cache(), None);
                Ok(Some(Reply::Frame {
                    pass,
                    generation: ordered,
                    seconds: report.render.seconds,
                    frame_cache: report.cache,
                    image: report.image,
                }))
            }
            Work::Still {
                mut run,
                generation: ordered,
                start,
            } => {
                let report = self.session.end_pass(start, frame);
                self.cache = CacheState::of(self.session.cache(), None);
                if ordered != generation {
                    self.session.end_still();
                    return Ok(Some(Reply::Still(None)));
                }
                if let Some(result) = run.absorb(&report, self.session.cache()) {
                    self.session.end_still();
                    return Ok(Some(Reply::Still(Some(result.image))));
                }
                let start = self.submit_still_pass(&run)?;
                self.work = Work::Still {
                    run,
                    generation: ordered,
                    start,
                };
                Ok(Some(Reply::StillPass {
                    generation: ordered,
                    seconds: report.render.seconds,
                    frame_cache: report.cache,
                    image: report.image,
                }))
            }
        }
    }
}
