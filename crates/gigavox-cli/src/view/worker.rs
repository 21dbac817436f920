//! The render worker: the session on a thread of its own, so the window's frame loop never waits for rays,
//! for a GPU readback or for producers. The window hands it one order at a time and keeps drawing,
//! panning and editing while it works; the result arrives with the next window frame (the worker wakes
//! the window), so what the rays asked for is seen by the cache a frame later than the input that caused
//! it, and the input is never held up by it.
//!
//! Orders: an interactive frame (while the camera moves), a still (when it stops: `Session`'s resumed,
//! supersampled still, so the converged view equals `gigavox render` whatever the pools; each pass is
//! shown as it comes, and the still gives up after the pass during which the view changed), or an image
//! of the view as it is (a screenshot before anything converged).

use std::ops::ControlFlow;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;

use eframe::egui;
use gigavox::backend::Backend;
use gigavox::cache::CacheStats;
use gigavox::render::{Image, View};
use gigavox::session::{FrameReport, Session};
pub use gigavox_viewer::cache_state::CacheState;

use crate::output::FrameRow;
use gigavox_viewer::refine::Pass;

/// A frame the worker rendered for an order, or a pass of a still.
#[derive(Debug)]
pub struct Rendered {
    pub pass: Pass,
    /// The window's count of view changes when it gave the order: an older count means the camera or
    /// the transfer function changed while the frame was rendered.
    pub generation: u64,
    pub image: Image,
    pub render_seconds: f64,
    /// This frame's cache counters.
    pub frame_cache: CacheStats,
    pub row: FrameRow,
    /// The cache after the frame (`None` for a pass of a still, while the session is busy).
    pub cache: Option<CacheState>,
}

/// What the worker sends back.
#[derive(Debug)]
pub enum Reply {
    /// The interactive frame ordered.
    Frame(Box<Rendered>),
    /// A pass of the still at work (more follow).
    StillPass(Box<Rendered>),
    /// The still ordered has converged (or stopped: pass limit), and the cache after it; no image when
    /// the view changed first.
    Still(Option<Box<Image>>, CacheState),
}

/// What the window tags an order with, and gets back with each frame of it.
#[derive(Debug, Clone, Copy)]
struct Ticket {
    pass: Pass,
    generation: u64,
    /// The window's number for the frame (its row in `--record`); a still's passes count on from it.
    frame: u32,
}

enum Order {
    Frame {
        view: View,
        ticket: Ticket,
    },
    Still {
        view: View,
        ticket: Ticket,
    },
    /// Render `view` as it is (a screenshot when no converged image is there yet).
    Image(View),
}

enum Done {
    Frame(anyhow::Result<Box<Rendered>>),
    StillPass(Box<Rendered>),
    Still(anyhow::Result<(Option<Box<Image>>, CacheState)>),
    Image(anyhow::Result<Image>),
}

/// Passes a still may take before it is shown as it stands.
const STILL_MAX_PASSES: u32 = 100_000;

#[derive(Debug)]
pub struct RenderWorker {
    orders: Option<mpsc::Sender<Order>>,
    done: mpsc::Receiver<Done>,
    thread: Option<JoinHandle<()>>,
    busy: bool,
    /// The window's count of view changes, read by the still between passes.
    generation: Arc<AtomicU64>,
}

impl std::fmt::Debug for Order {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Order::Frame { .. } => "Order::Frame",
            Order::Still { .. } => "Order::Still",
            Order::Image(_) => "Order::Image",
        })
    }
}

impl std::fmt::Debug for Done {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Done::Frame(_) => "Done::Frame",
            Done::StillPass(_) => "Done::StillPass",
            Done::Still(_) => "Done::Still",
            Done::Image(_) => "Done::Image",
        })
    }
}

/// What the worker thread keeps between orders.
struct Context<B: Backend> {
    session: Session<B>,
    outbox: mpsc::Sender<Done>,
    window: egui::Context,
    generation: Arc<AtomicU64>,
    read_at_start: Option<u64>,
    start: std::time::Instant,
}

impl RenderWorker {
    /// Moves `session` onto the worker thread; `ctx` is woken whenever a frame is done. When the worker
    /// is dropped it finishes the order at hand, waits for the productions in flight and ends.
    pub fn spawn<B: Backend + Send + 'static>(
        session: Session<B>,
        ctx: egui::Context,
    ) -> anyhow::Result<Self> {
        let (orders, inbox) = mpsc::channel::<Order>();
        let (outbox, done) = mpsc::channel::<Done>();
        let generation = Arc::new(AtomicU64::new(0));
        let mut worker = Context {
            session,
            outbox,
            window: ctx,
            generation: generation.clone(),
            read_at_start: gigavox::stats::bytes_read_so_far(),
            start: std::time::Instant::now(),
        };
        let thread = std::thread::Builder::new()
            .name("gigavox-render".into())
            .spawn(move || {
                for order in inbox {
                    let reply = worker.run(order);
                    if worker.outbox.send(reply).is_err() {
                        break;
                    }
                    worker.window.request_repaint();
                }
                // The window has gone: let the productions in flight finish before the pools go.
                worker.session.cache_mut().wait_for_pending();
            })?;
        Ok(Self {
            orders: Some(orders),
            done,
            thread: Some(thread),
            busy: false,
            generation,
        })
    }

    /// An order is at work.
    pub fn busy(&self) -> bool {
        self.busy
    }

    /// The view changed: a still at work gives up after its current pass.
    pub fn set_generation(&self, generation: u64) {
        self.generation.store(generation, Ordering::Relaxed);
    }

    /// Gives the worker `pass` of `view` to render, numbered `frame` (a still's passes count on from
    /// it): an interactive frame, or the still of the view (its `spp` sub-pixel samples) when
    /// `pass.still`. The worker must not be busy.
    pub fn submit(
        &mut self,
        view: View,
        pass: Pass,
        generation: u64,
        frame: u32,
    ) -> anyhow::Result<()> {
        debug_assert!(!self.busy, "one order at a time");
        let ticket = Ticket {
            pass,
            generation,
            frame,
        };
        self.send(if pass.still {
            Order::Still { view, ticket }
        } else {
            Order::Frame { view, ticket }
        })
    }

    /// What the worker has sent since, if anything (never waits).
    pub fn poll(&mut self) -> Option<anyhow::Result<Reply>> {
        if !self.busy {
            return None;
        }
        match self.done.try_recv() {
            Ok(done) => Some(self.reply(done)),
            Err(mpsc::TryRecvError::Empty) => None,
            Err(mpsc::TryRecvError::Disconnected) => {
                self.busy = false;
                Some(Err(stopped()))
            }
        }
    }

    /// Waits for the next thing the worker sends; `None` when nothing is at work.
    pub fn wait(&mut self) -> Option<anyhow::Result<Reply>> {
        if !self.busy {
            return None;
        }
        Some(match self.done.recv() {
            Ok(done) => self.reply(done),
            Err(_) => {
                self.busy = false;
                Err(stopped())
            }
        })
    }

    /// Renders `view` now and waits for its image; the worker must not be busy (see [`Self::wait`]).
    pub fn render_now(&mut self, view: View) -> anyhow::Result<Image> {
        debug_assert!(!self.busy, "one order at a time");
        self.send(Order::Image(view))?;
        self.busy = false;
        match self.done.recv() {
            Ok(Done::Image(image)) => image,
            Ok(_) => Err(anyhow::anyhow!("the render thread answered out of turn")),
            Err(_) => Err(stopped()),
        }
    }

    fn send(&mut self, order: Order) -> anyhow::Result<()> {
        let orders = self.orders.as_ref().ok_or_else(stopped)?;
        orders.send(order).map_err(|_| stopped())?;
        self.busy = true;
        Ok(())
    }

    fn reply(&mut self, done: Done) -> anyhow::Result<Reply> {
        match done {
            Done::StillPass(pass) => Ok(Reply::StillPass(pass)),
            Done::Frame(frame) => {
                self.busy = false;
                frame.map(Reply::Frame)
            }
            Done::Still(still) => {
                self.busy = false;
                still.map(|(image, cache)| Reply::Still(image, cache))
            }
            Done::Image(_) => {
                self.busy = false;
                Err(anyhow::anyhow!("the render thread answered out of turn"))
            }
        }
    }
}

impl Drop for RenderWorker {
    fn drop(&mut self) {
        // Closing the channel ends the worker's loop.
        self.orders = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

fn stopped() -> anyhow::Error {
    anyhow::anyhow!("the render thread stopped")
}

impl<B: Backend> Context<B> {
    fn run(&mut self, order: Order) -> Done {
        match order {
            Order::Frame { view, ticket } => Done::Frame(self.frame(&view, ticket)),
            Order::Still { view, ticket } => Done::Still(self.still(&view, ticket).map(|image| {
                (
                    image,
                    CacheState::of(self.session.cache(), self.read_at_start),
                )
            })),
            Order::Image(view) => Done::Image(
                self.session
                    .frame(&view)
                    .map(|report| report.image)
                    .map_err(anyhow::Error::from),
            ),
        }
    }

    fn frame(&mut self, view: &View, ticket: Ticket) -> anyhow::Result<Box<Rendered>> {
        let report = self.session.frame(view)?;
        let cache = CacheState::of(self.session.cache(), self.read_at_start);
        Ok(rendered(
            report,
            ticket,
            self.start.elapsed().as_secs_f64(),
            Some(cache),
        ))
    }

    /// The still of `view`, each pass sent as it comes; `None` once the window's view has changed.
    fn still(&mut self, view: &View, ticket: Ticket) -> anyhow::Result<Option<Box<Image>>> {
        let mut frame = ticket.frame;
        let (outbox, window) = (self.outbox.clone(), self.window.clone());
        let (current, start) = (self.generation.clone(), self.start);
        let still = self
            .session
            .render_still_until(view, STILL_MAX_PASSES, |report| {
                let elapsed = start.elapsed().as_secs_f64();
                // The session is at work: the HUD takes the pools' occupancy from the row.
                let pass_ticket = Ticket { frame, ..ticket };
                let shown = rendered(report.clone(), pass_ticket, elapsed, None);
                frame += 1;
                if outbox.send(Done::StillPass(shown)).is_ok() {
                    window.request_repaint();
                }
                if current.load(Ordering::Relaxed) == ticket.generation {
                    ControlFlow::Continue(())
                } else {
                    ControlFlow::Break(())
                }
            });
        Ok(still?.map(|s| Box::new(s.image)))
    }
}

/// The frame or still pass `report` as the window takes it; `cache` is `None` for a pass of a still,
/// whose row is marked as such.
fn rendered(
    report: FrameReport,
    ticket: Ticket,
    elapsed: f64,
    cache: Option<CacheState>,
) -> Box<Rendered> {
    let mut row = FrameRow::from_report(ticket.frame, &report, elapsed);
    row.still = ticket.pass.still;
    Box::new(Rendered {
        pass: ticket.pass,
        generation: ticket.generation,
        render_seconds: report.render.seconds,
        frame_cache: report.cache,
        row,
        cache,
        image: report.image,
    })
}
