//! The render worker: the session on a thread of its own, so the window's frame loop never waits for rays,
//! for a GPU readback or for producers. The window hands it one order at a time and keeps drawing,
//! panning and editing while it works; the result arrives with the next window frame (the worker wakes
//! the window), so what the rays asked for is seen by the cache a frame later than the input that caused
//! it, and the input is never held up by it.

use std::sync::mpsc;
use std::thread::JoinHandle;

use eframe::egui;
use gigavox::backend::Backend;
use gigavox::cache::{CacheManager, CacheStats};
use gigavox::render::{Image, View};
use gigavox::session::Session;

use super::refine::Pass;
use crate::output::FrameRow;

/// The cache as the HUD shows it, after the latest frame.
#[derive(Debug, Clone, Default)]
pub struct CacheState {
    pub slots_in_use: u32,
    pub tiles_in_use: u32,
    pub pending: usize,
    pub totals: CacheStats,
    /// Live nodes with a resident brick per level.
    pub resident_levels: Vec<u32>,
    /// Bytes the process has read since the viewer started (a store's chunks), where the platform says.
    pub bytes_read: Option<u64>,
}

impl CacheState {
    /// The state of `cache` now; `read_at_start` is [`gigavox::stats::bytes_read_so_far`] when the
    /// viewer started.
    pub fn of(cache: &CacheManager, read_at_start: Option<u64>) -> Self {
        let (slots_in_use, tiles_in_use) = cache.occupancy();
        Self {
            slots_in_use,
            tiles_in_use,
            pending: cache.pending(),
            totals: cache.stats(),
            resident_levels: cache.resident_bricks_per_level(),
            bytes_read: gigavox::stats::bytes_read_so_far()
                .zip(read_at_start)
                .map(|(now, start)| now.saturating_sub(start)),
        }
    }
}

/// A frame the worker rendered for an order.
#[derive(Debug)]
pub struct Rendered {
    pub pass: Pass,
    /// The window's count of view changes when it gave the order: an older count means the camera or
    /// the transfer function changed while the frame was rendered.
    pub generation: u64,
    pub image: Image,
    /// The frame asked for nothing and no production is pending: its image is final for its view.
    pub complete: bool,
    pub render_seconds: f64,
    /// This frame's cache counters.
    pub frame_cache: CacheStats,
    pub row: FrameRow,
    pub cache: CacheState,
}

enum Order {
    Frame {
        view: View,
        pass: Pass,
        generation: u64,
        /// The window's number for the frame (its row in `--record`).
        frame: u32,
    },
    /// Render `view` as it is (a screenshot when no full-resolution image is there yet).
    Image(View),
}

enum Done {
    Frame(anyhow::Result<Box<Rendered>>),
    Image(anyhow::Result<Image>),
}

#[derive(Debug)]
pub struct RenderWorker {
    orders: Option<mpsc::Sender<Order>>,
    done: mpsc::Receiver<Done>,
    thread: Option<JoinHandle<()>>,
    busy: bool,
}

impl std::fmt::Debug for Order {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Order::Frame { .. } => "Order::Frame",
            Order::Image(_) => "Order::Image",
        })
    }
}

impl std::fmt::Debug for Done {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Done::Frame(_) => "Done::Frame",
            Done::Image(_) => "Done::Image",
        })
    }
}

impl RenderWorker {
    /// Moves `session` onto the worker thread; `ctx` is woken whenever a frame is done. When the worker
    /// is dropped it finishes the order at hand, waits for the productions in flight and ends.
    pub fn spawn<B: Backend + Send + 'static>(
        mut session: Session<B>,
        ctx: egui::Context,
    ) -> anyhow::Result<Self> {
        let (orders, inbox) = mpsc::channel::<Order>();
        let (outbox, done) = mpsc::channel::<Done>();
        let thread = std::thread::Builder::new()
            .name("gigavox-render".into())
            .spawn(move || {
                let read_at_start = gigavox::stats::bytes_read_so_far();
                let start = std::time::Instant::now();
                for order in inbox {
                    let reply = match order {
                        Order::Frame {
                            view,
                            pass,
                            generation,
                            frame,
                        } => Done::Frame(render_frame(
                            &mut session,
                            &view,
                            pass,
                            generation,
                            frame,
                            read_at_start,
                            start,
                        )),
                        Order::Image(view) => Done::Image(
                            session
                                .frame(&view)
                                .map(|report| report.image)
                                .map_err(anyhow::Error::from),
                        ),
                    };
                    if outbox.send(reply).is_err() {
                        break;
                    }
                    ctx.request_repaint();
                }
                // The window has gone: let the productions in flight finish before the pools go.
                session.cache_mut().wait_for_pending();
            })?;
        Ok(Self {
            orders: Some(orders),
            done,
            thread: Some(thread),
            busy: false,
        })
    }

    /// An order is at work.
    pub fn busy(&self) -> bool {
        self.busy
    }

    /// Gives the worker frame number `frame` to render; the worker must not be busy.
    pub fn submit(
        &mut self,
        view: View,
        pass: Pass,
        generation: u64,
        frame: u32,
    ) -> anyhow::Result<()> {
        debug_assert!(!self.busy, "one order at a time");
        self.send(Order::Frame {
            view,
            pass,
            generation,
            frame,
        })
    }

    /// The frame of the order at work, if it is done (never waits).
    pub fn poll(&mut self) -> Option<anyhow::Result<Box<Rendered>>> {
        if !self.busy {
            return None;
        }
        match self.done.try_recv() {
            Ok(done) => Some(self.frame_reply(done)),
            Err(mpsc::TryRecvError::Empty) => None,
            Err(mpsc::TryRecvError::Disconnected) => Some(Err(stopped())),
        }
    }

    /// Waits for the frame of the order at work; `None` when there is none.
    pub fn wait(&mut self) -> Option<anyhow::Result<Box<Rendered>>> {
        if !self.busy {
            return None;
        }
        Some(match self.done.recv() {
            Ok(done) => self.frame_reply(done),
            Err(_) => Err(stopped()),
        })
    }

    /// Renders `view` now and waits for its image; the worker must not be busy (see [`Self::wait`]).
    pub fn render_now(&mut self, view: View) -> anyhow::Result<Image> {
        debug_assert!(!self.busy, "one order at a time");
        self.send(Order::Image(view))?;
        self.busy = false;
        match self.done.recv() {
            Ok(Done::Image(image)) => image,
            Ok(Done::Frame(_)) => Err(anyhow::anyhow!("the render thread answered out of turn")),
            Err(_) => Err(stopped()),
        }
    }

    fn send(&mut self, order: Order) -> anyhow::Result<()> {
        let orders = self.orders.as_ref().ok_or_else(stopped)?;
        orders.send(order).map_err(|_| stopped())?;
        self.busy = true;
        Ok(())
    }

    fn frame_reply(&mut self, done: Done) -> anyhow::Result<Box<Rendered>> {
        self.busy = false;
        match done {
            Done::Frame(frame) => frame,
            Done::Image(_) => Err(anyhow::anyhow!("the render thread answered out of turn")),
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

fn render_frame<B: Backend>(
    session: &mut Session<B>,
    view: &View,
    pass: Pass,
    generation: u64,
    frame: u32,
    read_at_start: Option<u64>,
    start: std::time::Instant,
) -> anyhow::Result<Box<Rendered>> {
    let report = session.frame(view)?;
    let cache = CacheState::of(session.cache(), read_at_start);
    Ok(Box::new(Rendered {
        pass,
        generation,
        complete: report.decision.actionable == 0 && cache.pending == 0,
        render_seconds: report.render.seconds,
        frame_cache: report.cache,
        row: FrameRow::from_report(frame, &report, start.elapsed().as_secs_f64()),
        cache,
        image: report.image,
    }))
}
