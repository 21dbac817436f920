//! The live HUD: frame rate, backend, resolution scale, pool occupancy, production and eviction rates,
//! bytes read and uploaded, resident bricks per level, convergence, and a plot of the last frames' times
//! and productions drawn with the painter.

use std::collections::VecDeque;
use std::time::Duration;

use web_time::Instant;

use gigavox::cache::CacheStats;
use gigavox::pool::PoolLayout;

use crate::cache_state::CacheState;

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
    pub cache: &'a CacheState,
    pub status: &'a str,
}

const MIB: f64 = (1u64 << 20) as f64;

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
        let (l, c) = (s.layout, s.cache);
        ui.label(format!(
            "bricks: {}/{} slots, {:.1} MiB pool",
            c.slots_in_use,
            l.slots(),
            l.brick_pool_bytes() as f64 / MIB
        ));
        ui.label(format!(
            "nodes: {}/{} tiles, {:.1} MiB pool",
            c.tiles_in_use,
            l.tiles,
            l.node_pool_bytes() as f64 / MIB
        ));
        ui.label(format!(
            "produced {produced:.0}/s, evicted {evicted:.0}/s, pending {}",
            c.pending
        ));
        ui.label(format!(
            "total: {} bricks produced, {} requests, hit rate {:.1}%",
            c.totals.bricks_produced,
            c.totals.requests,
            c.totals.hit_rate() * 100.0
        ));
        let read = c.bytes_read.map_or("read: not known here".into(), |b| {
            format!("read {:.1} MiB", b as f64 / MIB)
        });
        ui.label(format!(
            "{read}, uploaded {:.1} MiB",
            c.totals.bytes_uploaded as f64 / MIB
        ));
        ui.label(format!(
            "resident bricks per level: {}",
            resident_levels(&c.resident_levels)
        ));
        ui.label(s.status);
        self.plot(ui);
    }

    /// Frame times of the last frames as bars, with the 50 ms (20 fps) line, and the bricks each produced
    /// as dots (scaled to their maximum).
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
        let top_bricks = self
            .samples
            .iter()
            .map(|s| s.bricks_produced)
            .max()
            .unwrap_or(0)
            .max(1);
        for (i, s) in self.samples.iter().enumerate() {
            if s.bricks_produced > 0 {
                let x = rect.min.x + (i as f32 + 0.5) * bar;
                let h = s.bricks_produced as f32 / top_bricks as f32 * (rect.height() - 4.0);
                painter.circle_filled(
                    egui::pos2(x, rect.max.y - 2.0 - h),
                    1.5,
                    egui::Color32::from_rgb(120, 220, 120),
                );
            }
        }
        painter.text(
            rect.left_top() + egui::vec2(2.0, 2.0),
            egui::Align2::LEFT_TOP,
            format!(
                "frame time (bars), max {top_ms:.0} ms; line 50 ms\nbricks produced (dots), max {top_bricks}"
            ),
            egui::FontId::proportional(10.0),
            egui::Color32::GRAY,
        );
    }
}

/// `0:1 1:8 2:37`: the levels that hold any resident brick.
fn resident_levels(per_level: &[u32]) -> String {
    let parts: Vec<String> = per_level
        .iter()
        .enumerate()
        .filter(|(_, c)| **c > 0)
        .map(|(level, c)| format!("{level}:{c}"))
        .collect();
    if parts.is_empty() {
        "none".into()
    } else {
        parts.join(" ")
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use egui_kittest::Harness;
    use egui_kittest::kittest::Queryable;
    use gigavox::backend::CpuBackend;
    use gigavox::cache::{CacheConfig, FrameBudget, ProductionMode};
    use gigavox::pool::{CPU_MAX_TEXTURE_EDGE, PoolBudget};
    use gigavox::producer::Producer;
    use gigavox::producer::menger::MengerSponge;
    use gigavox::render::camera::Camera;
    use gigavox::render::transfer::{TfTables, TransferFunction, Window};
    use gigavox::render::{RenderSettings, View};
    use gigavox::session::Session;

    use super::*;

    #[test]
    fn the_hud_shows_the_cache_counters_of_the_session() {
        let producer: Arc<dyn Producer> = Arc::new(MengerSponge::new(9, 3).unwrap());
        let info = producer.info().clone();
        let layout = PoolLayout::new(
            &info.tree,
            PoolBudget {
                node_pool_bytes: 1 << 20,
                brick_pool_bytes: 16 << 20,
            },
            CPU_MAX_TEXTURE_EDGE,
        )
        .unwrap();
        let config = CacheConfig {
            budget: FrameBudget::interactive(),
            mode: ProductionMode::Deterministic,
        };
        let mut session =
            Session::new(producer, CpuBackend::new(info.clone(), layout), config).unwrap();
        let view = View {
            camera: Camera::framing(info.world_extent()),
            width: 32,
            height: 32,
            tf: Arc::new(TfTables::new(
                &TransferFunction::preset("sponge", 1.0).unwrap(),
            )),
            window: Window::IDENTITY,
            settings: RenderSettings::default(),
        };
        let mut hud = Hud::default();
        for _ in 0..4 {
            let report = session.frame(&view).unwrap();
            hud.record(report.wall_seconds, &report.cache);
        }
        let cache = CacheState::of(session.cache(), None);
        assert!(cache.totals.bricks_produced > 0 && cache.slots_in_use > 0);
        let state_layout = *session.cache().layout();
        let mut h = Harness::builder()
            .with_size(egui::vec2(420.0, 400.0))
            .build_ui(move |ui| {
                hud.ui(
                    ui,
                    &HudState {
                        backend: "cpu (test)",
                        scale: 1.0,
                        moving_scale: 0.5,
                        width: 32,
                        height: 32,
                        layout: &state_layout,
                        cache: &cache,
                        status: "converged (1 spp)",
                    },
                )
            });
        h.run();
        let shown = CacheState::of(session.cache(), None);
        let expect = [
            format!("bricks: {}/{} slots", shown.slots_in_use, layout.slots()),
            format!("nodes: {}/{} tiles", shown.tiles_in_use, layout.tiles),
            format!(
                "total: {} bricks produced, {} requests",
                shown.totals.bricks_produced, shown.totals.requests
            ),
            format!(
                "uploaded {:.1} MiB",
                shown.totals.bytes_uploaded as f64 / MIB
            ),
            format!(
                "resident bricks per level: {}",
                resident_levels(&shown.resident_levels)
            ),
            "read: not known here".into(),
            "backend: cpu (test)".into(),
            "converged (1 spp)".into(),
        ];
        for text in &expect {
            assert!(
                h.query_by_label_contains(text).is_some(),
                "the HUD shows {text:?}"
            );
        }
        assert!(
            resident_levels(&shown.resident_levels).starts_with("0:1"),
            "the root's brick is resident"
        );
    }
}
