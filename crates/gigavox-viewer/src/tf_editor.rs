//! The transfer-function panel: presets, the window in data units, draggable control points
//! (horizontal: value, vertical: extinction) over a histogram of the data ([`crate::histogram`]), save
//! and load of the JSON file `render --tf` reads.
//! An edit changes only the view's tables and window; the bricks in the pools stay valid.

use std::path::Path;
use std::sync::Arc;

use anyhow::Context;
use gigavox::render::transfer::{ControlPoint, PRESETS, TfTables, TransferFunction, Window};

use crate::histogram::ValueSample;

/// Bars of the histogram behind the curve.
const HISTOGRAM_BINS: usize = 64;
/// Height of the curve's area, and of the colour strip at its bottom (the plot is the rest).
const CURVE_HEIGHT: f32 = 120.0;
const STRIP_HEIGHT: f32 = 14.0;

#[derive(Debug)]
pub struct TfEditor {
    tf: TransferFunction,
    /// Preset name or file the TF came from; `None` once edited by hand.
    spec: Option<String>,
    window: [f64; 2],
    value_range: [f64; 2],
    scene_size: f32,
    /// The file of the Save/Load row (native only: a page has no file system).
    #[cfg_attr(target_arch = "wasm32", allow(dead_code))]
    file: String,
    message: String,
    sample: ValueSample,
    /// The histogram under the window it was binned for (recomputed when the window changes).
    histogram: Option<([f64; 2], Vec<u64>)>,
}

impl TfEditor {
    pub fn new(
        tf: TransferFunction,
        spec: Option<String>,
        window: [f64; 2],
        value_range: [f64; 2],
        scene_size: f32,
        sample: ValueSample,
    ) -> Self {
        Self {
            sample,
            histogram: None,
            file: spec
                .clone()
                .filter(|s| !PRESETS.contains(&s.as_str()))
                .unwrap_or_else(|| "tf.json".into()),
            tf,
            spec,
            window,
            value_range,
            scene_size,
            message: String::new(),
        }
    }

    pub fn spec(&self) -> Option<&str> {
        self.spec.as_deref()
    }

    pub fn window(&self) -> [f64; 2] {
        self.window
    }

    pub fn tables(&self) -> Arc<TfTables> {
        Arc::new(TfTables::new(&self.tf))
    }

    /// The window as the renderer takes it; an empty window (lo ≥ hi) is widened by the smallest step.
    pub fn render_window(&self) -> Window {
        let [lo, hi] = self.window;
        let hi = if hi > lo {
            hi
        } else {
            lo + (self.value_range[1] - self.value_range[0]).abs().max(1e-9) * 1e-3
        };
        Window::new(self.value_range, lo, hi).unwrap_or(Window::IDENTITY)
    }

    /// `{"points": [[v, r, g, b, extinction], ...]}`.
    pub fn to_json(&self) -> String {
        let points: Vec<[f32; 5]> = self
            .tf
            .points()
            .iter()
            .map(|p| [p.value, p.rgb[0], p.rgb[1], p.rgb[2], p.extinction])
            .collect();
        serde_json::json!({ "points": points }).to_string() + "\n"
    }

    pub fn save(&mut self, path: &Path) -> anyhow::Result<()> {
        let text = self.to_json();
        crate::files::write_atomically(path, |tmp| {
            std::fs::write(tmp, &text).with_context(|| format!("cannot write {}", path.display()))
        })?;
        self.spec = Some(path.display().to_string());
        Ok(())
    }

    pub fn load(&mut self, path: &Path) -> anyhow::Result<()> {
        self.tf = TransferFunction::from_file(path)?;
        self.spec = Some(path.display().to_string());
        Ok(())
    }

    /// Shows the panel; true when the TF or the window changed.
    pub fn ui(&mut self, ui: &mut egui::Ui) -> bool {
        let mut changed = false;
        ui.heading("Transfer function");
        let current = self.spec.clone().unwrap_or_else(|| "(edited)".into());
        egui::ComboBox::from_label("preset")
            .selected_text(current)
            .show_ui(ui, |ui| {
                for name in PRESETS {
                    if ui.selectable_label(false, *name).clicked()
                        && let Ok(tf) = TransferFunction::preset(name, self.scene_size)
                    {
                        self.tf = tf;
                        self.spec = Some(name.to_string());
                        changed = true;
                    }
                }
            });
        let [r0, r1] = self.value_range;
        let (lo_end, hi_end) = (r0.min(r1), r0.max(r1));
        ui.label("window (data units)");
        changed |= ui
            .add(egui::Slider::new(&mut self.window[0], lo_end..=hi_end).text("lo"))
            .changed();
        changed |= ui
            .add(egui::Slider::new(&mut self.window[1], lo_end..=hi_end).text("hi"))
            .changed();
        changed |= self.curve(ui);
        changed |= self.file_row(ui);
        if !self.message.is_empty() {
            ui.small(&self.message);
        }
        changed
    }

    /// Save and load of the `--tf` JSON file (native only: a page has no file system); true when a load
    /// changed the function.
    #[cfg(not(target_arch = "wasm32"))]
    fn file_row(&mut self, ui: &mut egui::Ui) -> bool {
        let mut changed = false;
        ui.horizontal(|ui| {
            let label = ui.label("file");
            ui.text_edit_singleline(&mut self.file)
                .labelled_by(label.id);
        });
        ui.horizontal(|ui| {
            if ui.button("Save").clicked() {
                let path = self.file.clone();
                self.message = match self.save(Path::new(&path)) {
                    Ok(()) => format!("saved {path}"),
                    Err(e) => format!("{e:#}"),
                };
            }
            if ui.button("Load").clicked() {
                let path = self.file.clone();
                self.message = match self.load(Path::new(&path)) {
                    Ok(()) => {
                        changed = true;
                        format!("loaded {path}")
                    }
                    Err(e) => format!("{e:#}"),
                };
            }
        });
        changed
    }

    #[cfg(target_arch = "wasm32")]
    fn file_row(&mut self, _ui: &mut egui::Ui) -> bool {
        false
    }

    /// The curve: colour strip below, extinction (normalised to its maximum) as a line; each control
    /// point can be dragged.
    fn curve(&mut self, ui: &mut egui::Ui) -> bool {
        let width = ui.available_width().max(100.0);
        let (rect, area) =
            ui.allocate_exact_size(egui::vec2(width, CURVE_HEIGHT), egui::Sense::hover());
        area.widget_info(|| {
            egui::WidgetInfo::labeled(egui::Role::Canvas, true, "transfer function curve")
        });
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 2.0, egui::Color32::from_gray(24));
        let points = self.tf.points().to_vec();
        let max_ext = points
            .iter()
            .map(|p| p.extinction)
            .fold(0.0f32, f32::max)
            .max(1e-12);
        let strip = STRIP_HEIGHT;
        let plot = egui::Rect::from_min_max(rect.min, egui::pos2(rect.max.x, rect.max.y - strip));
        let to_screen = |v: f32, e: f32| {
            egui::pos2(
                plot.min.x + v * plot.width(),
                plot.max.y - (e / max_ext) * plot.height(),
            )
        };
        if self
            .histogram
            .as_ref()
            .is_none_or(|(w, _)| *w != self.window)
        {
            let bins = self.sample.histogram(&self.render_window(), HISTOGRAM_BINS);
            self.histogram = Some((self.window, bins));
        }
        if let Some((_, bins)) = &self.histogram {
            // Log heights: CT and microscopy histograms span orders of magnitude.
            let top = bins.iter().copied().max().unwrap_or(0) as f32;
            let bar_width = plot.width() / bins.len() as f32;
            for (i, &count) in bins.iter().enumerate().filter(|(_, c)| **c > 0) {
                let h = (1.0 + count as f32).ln() / (1.0 + top).ln() * plot.height();
                let x0 = plot.min.x + i as f32 * bar_width;
                painter.rect_filled(
                    egui::Rect::from_min_max(
                        egui::pos2(x0, plot.max.y - h),
                        egui::pos2(x0 + bar_width, plot.max.y),
                    ),
                    0.0,
                    egui::Color32::from_gray(60),
                );
            }
        }
        let steps = 64;
        for i in 0..steps {
            let x = (i as f32 + 0.5) / steps as f32;
            let (rgb, _) = self.tf.eval(x);
            let c = egui::Color32::from_rgb(
                (rgb[0] * 255.0) as u8,
                (rgb[1] * 255.0) as u8,
                (rgb[2] * 255.0) as u8,
            );
            let x0 = rect.min.x + i as f32 / steps as f32 * rect.width();
            let x1 = rect.min.x + (i + 1) as f32 / steps as f32 * rect.width();
            painter.rect_filled(
                egui::Rect::from_min_max(
                    egui::pos2(x0, rect.max.y - strip),
                    egui::pos2(x1, rect.max.y),
                ),
                0.0,
                c,
            );
        }
        let line: Vec<egui::Pos2> = points
            .iter()
            .map(|p| to_screen(p.value, p.extinction))
            .collect();
        painter.add(egui::Shape::line(
            line,
            egui::Stroke::new(1.5, egui::Color32::LIGHT_GRAY),
        ));
        let mut edited = None;
        for (i, p) in points.iter().enumerate() {
            let at = to_screen(p.value, p.extinction);
            let hit = egui::Rect::from_center_size(at, egui::vec2(12.0, 12.0));
            let response = ui.interact(
                hit,
                ui.scope_id().with(("tf point", i)),
                egui::Sense::drag(),
            );
            let colour = if response.hovered() || response.dragged() {
                egui::Color32::YELLOW
            } else {
                egui::Color32::WHITE
            };
            response.widget_info(|| {
                egui::WidgetInfo::labeled(egui::Role::GraphicsObject, true, point_label(i))
            });
            painter.circle_filled(at, 4.0, colour);
            if response.dragged() {
                let d = response.drag_delta();
                let value = (p.value + d.x / plot.width()).clamp(0.0, 1.0);
                let extinction = (p.extinction - d.y / plot.height() * max_ext).max(0.0);
                edited = Some((i, value, extinction));
            }
        }
        if let Some((i, value, extinction)) = edited {
            let mut new_points: Vec<ControlPoint> = points;
            new_points[i].value = value;
            new_points[i].extinction = extinction;
            if let Ok(tf) = TransferFunction::new(new_points) {
                self.tf = tf;
                self.spec = None;
                return true;
            }
        }
        false
    }
}

/// The accessible name of control point `i` (screen readers, UI tests).
fn point_label(i: usize) -> String {
    format!("control point {i}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saved_json_loads_back_as_the_same_function() {
        let tf = TransferFunction::preset("bone", 170.0).unwrap();
        let mut editor = TfEditor::new(
            tf.clone(),
            Some("bone".into()),
            [0.0, 1.0],
            [0.0, 1.0],
            170.0,
            ValueSample::default(),
        );
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tf.json");
        editor.save(&path).unwrap();
        let back = TransferFunction::from_file(&path).unwrap();
        assert_eq!(back, tf);
        editor.load(&path).unwrap();
        assert_eq!(editor.spec(), Some(path.display().to_string().as_str()));
    }

    use egui_kittest::Harness;
    use egui_kittest::kittest::Queryable;

    fn bone_editor() -> TfEditor {
        TfEditor::new(
            TransferFunction::preset("bone", 1.0).unwrap(),
            Some("bone".into()),
            [0.0, 1.0],
            [0.0, 1.0],
            1.0,
            ValueSample::default(),
        )
    }

    fn harness(editor: TfEditor) -> Harness<'static, TfEditor> {
        let mut h = Harness::builder()
            .with_size(egui::vec2(320.0, 640.0))
            .build_ui_state(
                |ui, editor: &mut TfEditor| {
                    editor.ui(ui);
                },
                editor,
            );
        h.run();
        h
    }

    /// Presses at `from`, moves by `by` in `steps` frames, releases.
    fn drag(h: &mut Harness<'static, TfEditor>, from: egui::Pos2, by: egui::Vec2, steps: u32) {
        h.hover_at(from);
        h.run();
        h.drag_at(from);
        h.run();
        for k in 1..=steps {
            h.hover_at(from + by * (k as f32 / steps as f32));
            h.run();
        }
        h.drop_at(from + by);
        h.run();
    }

    #[test]
    fn dragging_a_control_point_changes_the_function_the_renderer_gets() {
        let mut h = harness(bone_editor());
        let before = h.state().tf.points().to_vec();
        let max_extinction = before.iter().map(|p| p.extinction).fold(0.0, f32::max);
        // Point 3 (value 0.7, below the largest extinction): right 24 px, down 10 px.
        let (plot_width, plot_height) = {
            let curve = h.get_by_label("transfer function curve").rect();
            (curve.width(), curve.height() - STRIP_HEIGHT)
        };
        let from = h.get_by_label("control point 3").rect().center();
        let before_tables = h.state().tables();
        drag(&mut h, from, egui::vec2(24.0, 10.0), 4);
        let after = h.state().tf.points().to_vec();
        let expected_value = before[3].value + 24.0 / plot_width;
        let expected_extinction = before[3].extinction - 10.0 / plot_height * max_extinction;
        assert!(
            (after[3].value - expected_value).abs() < 1e-4,
            "value {} → {}, expected {expected_value}",
            before[3].value,
            after[3].value
        );
        assert!(
            (after[3].extinction - expected_extinction).abs() < 1e-3 * max_extinction,
            "extinction {} → {}, expected {expected_extinction}",
            before[3].extinction,
            after[3].extinction
        );
        for i in [0, 1, 2, 4] {
            assert_eq!(after[i], before[i], "point {i} stays");
        }
        assert_eq!(h.state().spec(), None, "edited by hand");
        // The tables the renderer gets are the edited function's.
        let tables = h.state().tables();
        let edited = TfTables::new(&TransferFunction::new(after).unwrap());
        for k in 0..=100 {
            let x = k as f32 / 100.0;
            assert_eq!(tables.point_at(x), edited.point_at(x));
        }
        assert_ne!(
            tables.point_at(0.72),
            before_tables.point_at(0.72),
            "the renderer sees the change"
        );
    }

    #[test]
    fn save_and_load_in_the_panel_round_trip_the_function() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("edited.json");
        let mut h = harness(bone_editor());
        let from = h.get_by_label("control point 2").rect().center();
        drag(&mut h, from, egui::vec2(-15.0, -20.0), 3);
        let edited = h.state().tf.clone();
        assert_ne!(edited, TransferFunction::preset("bone", 1.0).unwrap());
        h.state_mut().file = path.display().to_string();
        h.get_by_label("Save").click();
        h.run();
        assert!(
            h.query_by_label_contains("saved").is_some(),
            "the panel says it saved"
        );
        assert_eq!(TransferFunction::from_file(&path).unwrap(), edited);
        // Another preset, then Load: the saved function is back.
        h.state_mut().tf = TransferFunction::preset("fire", 1.0).unwrap();
        h.get_by_label("Load").click();
        h.run();
        assert_eq!(h.state().tf, edited);
        assert_eq!(h.state().spec(), Some(path.display().to_string().as_str()));
    }
}
