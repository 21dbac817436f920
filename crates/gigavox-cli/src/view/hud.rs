//! The live HUD: frame rate, backend, resolution scale, pool occupancy, production and eviction rates,
//! convergence, and a plot of the last frame times drawn with the painter.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use eframe::egui;
use gigavox::cache::CacheStats;
use gigavox::pool::PoolLayout;

/// Frames kept for the plot.
const HISTORY: usize = 180;
/// Window of the per-second rates.
const RATE_WINDOW: Duration = Duration::from_secs(1);

#[derive(Debug, Clone, Copy)]
struct Sample {
    at: Instant,
    frame_seconds: f64,
    bricks_produced: u64,
    evicted: u64,
}

/// What the HUD shows besides its own history.
#[derive(Debug, Clone)]
pub struct HudState<'a> {
    pub backend: &'a str,
    /// Scale of the last frame rendered, and the scale the next moving frame will use.
    pub scale: f32,
    pub moving_scale: f32,
    pub width: u32,
    pub height: u32,
    pub layout: &'a PoolLayout,
    pub slots_in_use: u32,
    pub tiles_in_use: u32,
    pub pending: usize,
    pub totals: CacheStats,
    pub status: &'a str,
}

#[derive(Debug, Default)]
pub struct Hud {
    samples: VecDeque<Sample>,
}

impl Hud {
    pub fn record(&mut self, frame_seconds: f64, frame: &CacheStats) {
        if self.samples.len() == HISTORY {
            self.samples.pop_front();
        }
        self.samples.push_back(Sample {
            at: Instant::now(),
            frame_seconds,
            bricks_produced: frame.bricks_produced,
            evicted: frame.bricks_evicted,
        });
    }

    /// Frames, bricks produced and bricks evicted per second over the last second (zero once nothing
    /// has been rendered for a second, e.g. when converged).
    pub fn rates(&self) -> (f64, f64, f64) {
        let now = Instant::now();
        let recent: Vec<&Sample> = self
            .samples
            .iter()
            .filter(|s| now.duration_since(s.at) <= RATE_WINDOW)
            .collect();
        let span = RATE_WINDOW.as_secs_f64();
        let sum = |f: fn(&Sample) -> u64| recent.iter().map(|s| f(s)).sum::<u64>() as f64 / span;
        (
            recent.len() as f64 / span,
            sum(|s| s.bricks_produced),
            sum(|s| s.evicted),
        )
    }

    pub fn ui(&self, ui: &mut egui::Ui, s: &HudState) {
        let (fps, produced, evicted) = self.rates();
        let last_ms = self.samples.back().map_or(0.0, |x| x.frame_seconds * 1e3);
        ui.heading("Status");
        ui.label(format!("{fps:.1} fps, last frame {last_ms:.1} ms"));
        ui.label(format!("backend: {}", s.backend));
        ui.label(format!(
            "resolution: {}×{} (scale {:.2}; while moving {:.2})",
            s.width, s.height, s.scale, s.moving_scale
        ));
        let l = s.layout;
        ui.label(format!(
            "bricks: {}/{} slots, {:.1} MiB pool",
            s.slots_in_use,
            l.slots(),
            l.brick_pool_bytes() as f64 / (1u64 << 20) as f64
        ));
        ui.label(format!(
            "nodes: {}/{} tiles, {:.1} MiB pool",
            s.tiles_in_use,
            l.tiles,
            l.node_pool_bytes() as f64 / (1u64 << 20) as f64
        ));
        ui.label(format!(
            "produced {produced:.0}/s, evicted {evicted:.0}/s, pending {}",
            s.pending
        ));
        ui.label(format!(
            "total: {} bricks produced, {} requests, hit rate {:.1}%",
            s.totals.bricks_produced,
            s.totals.requests,
            s.totals.hit_rate() * 100.0
        ));
        ui.label(s.status);
        self.plot(ui);
    }

    /// Frame times of the last frames as bars, with the 50 ms (20 fps) line.
    fn plot(&self, ui: &mut egui::Ui) {
        let width = ui.available_width().max(100.0);
        let (rect, _) = ui.allocate_exact_size(egui::vec2(width, 60.0), egui::Sense::hover());
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 2.0, egui::Color32::from_gray(24));
        let top_ms = self
            .samples
            .iter()
            .map(|s| s.frame_seconds * 1e3)
            .fold(100.0f64, f64::max);
        let y = |ms: f64| rect.max.y - (ms / top_ms) as f32 * rect.height();
        let bar = rect.width() / HISTORY as f32;
        for (i, s) in self.samples.iter().enumerate() {
            let x = rect.min.x + i as f32 * bar;
            painter.rect_filled(
                egui::Rect::from_min_max(
                    egui::pos2(x, y(s.frame_seconds * 1e3)),
                    egui::pos2(x + bar.max(1.0), rect.max.y),
                ),
                0.0,
                egui::Color32::from_rgb(90, 160, 230),
            );
        }
        painter.hline(
            rect.x_range(),
            y(50.0),
            egui::Stroke::new(1.0, egui::Color32::from_rgb(230, 120, 60)),
        );
        painter.text(
            rect.left_top() + egui::vec2(2.0, 2.0),
            egui::Align2::LEFT_TOP,
            format!("frame time, max {top_ms:.0} ms; line 50 ms"),
            egui::FontId::proportional(10.0),
            egui::Color32::GRAY,
        );
    }
}
