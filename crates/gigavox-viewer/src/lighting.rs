//! The panel's controls of `--shading scatter`'s light, for the native and the web viewer alike: the
//! phase function's asymmetry, the ambient light, the emission and the shadow cone (with a toggle that
//! turns shadows off). The light's direction is moved by Shift+drag on the view ([`crate::pointer`]);
//! the panel shows it and puts it back where the viewer started.

use gigavox::render::light::{DEFAULT_SHADOW_CONE_DEGREES, Lighting};

/// The sliders' ranges: what the options take ([`gigavox::options::ViewOptions::validate`]), cut to
/// where a change still shows. A value typed into the ambient, emission and cone fields may go beyond the
/// upper ends (never outside the options' ranges).
const PHASE: std::ops::RangeInclusive<f32> = -0.95..=0.95;
const AMBIENT: std::ops::RangeInclusive<f32> = 0.0..=1.0;
const EMISSION: std::ops::RangeInclusive<f32> = 0.0..=4.0;
const CONE_DEGREES: std::ops::RangeInclusive<f32> = 0.0..=60.0;
/// The widest cone `--shadow-cone` takes is below 90°.
const MAX_CONE_DEGREES: f32 = 89.0;

#[derive(Debug, Clone)]
pub struct LightPanel {
    /// The light the viewer started with (the "Reset light" button's).
    initial: Lighting,
    /// The cone's angle while shadows are off, for when they are turned on again.
    cone: f32,
}

impl LightPanel {
    pub fn new(initial: Lighting) -> Self {
        Self {
            initial,
            cone: initial
                .shadow_cone_degrees
                .unwrap_or(DEFAULT_SHADOW_CONE_DEGREES),
        }
    }

    /// Shows the controls of `lighting`; true when it changed.
    pub fn ui(&mut self, ui: &mut egui::Ui, lighting: &mut Lighting) -> bool {
        let before = *lighting;
        ui.heading("Light");
        let [x, y, z] = lighting.direction;
        ui.label(format!(
            "direction {x:.2}, {y:.2}, {z:.2} (Shift+drag on the view moves it)"
        ));
        ui.add(
            egui::Slider::new(&mut lighting.phase_g, PHASE)
                .text("phase g")
                .clamping(egui::SliderClamping::Always),
        )
        .on_hover_text("Henyey–Greenstein asymmetry: 0 even, > 0 forward, < 0 backward");
        ui.add(
            egui::Slider::new(&mut lighting.ambient, AMBIENT)
                .text("ambient")
                .clamping(egui::SliderClamping::Never),
        );
        ui.add(
            egui::Slider::new(&mut lighting.emission, EMISSION)
                .text("emission")
                .clamping(egui::SliderClamping::Never),
        );
        let mut shadows = lighting.shadow_cone_degrees.is_some();
        ui.horizontal(|ui| {
            ui.checkbox(&mut shadows, "shadows");
            ui.add_enabled(
                shadows,
                egui::Slider::new(&mut self.cone, CONE_DEGREES)
                    .text("cone °")
                    .clamping(egui::SliderClamping::Never),
            );
        });
        self.cone = self.cone.clamp(0.0, MAX_CONE_DEGREES);
        lighting.shadow_cone_degrees = shadows.then_some(self.cone);
        // Typed values stay within what the options take.
        lighting.ambient = lighting.ambient.max(0.0);
        lighting.emission = lighting.emission.max(0.0);
        if ui.button("Reset light").clicked() {
            *lighting = self.initial;
            self.cone = self
                .initial
                .shadow_cone_degrees
                .unwrap_or(DEFAULT_SHADOW_CONE_DEGREES);
        }
        *lighting != before
    }
}

#[cfg(test)]
mod tests {
    use egui_kittest::Harness;
    use egui_kittest::kittest::Queryable;

    use super::*;

    struct State {
        panel: LightPanel,
        lighting: Lighting,
        changes: u32,
    }

    fn harness(initial: Lighting) -> Harness<'static, State> {
        let mut h = Harness::builder()
            .with_size(egui::vec2(360.0, 400.0))
            .build_ui_state(
                |ui, s: &mut State| {
                    if s.panel.ui(ui, &mut s.lighting) {
                        s.changes += 1;
                    }
                },
                State {
                    panel: LightPanel::new(initial),
                    lighting: initial,
                    changes: 0,
                },
            );
        h.run();
        h
    }

    #[test]
    fn the_shadow_toggle_turns_shadows_off_and_back_on_at_their_angle() {
        let initial = Lighting {
            shadow_cone_degrees: Some(12.0),
            ..Lighting::default()
        };
        let mut h = harness(initial);
        assert_eq!(h.state().changes, 0, "showing the panel changes nothing");
        assert!(h.query_all_by_label_contains("phase g").next().is_some());
        assert!(h.query_all_by_label_contains("Shift+drag").next().is_some());
        h.get_by_label("shadows").click();
        h.run();
        assert_eq!(h.state().lighting.shadow_cone_degrees, None);
        assert!(h.state().changes >= 1);
        h.get_by_label("shadows").click();
        h.run();
        assert_eq!(h.state().lighting.shadow_cone_degrees, Some(12.0));
    }

    #[test]
    fn reset_puts_back_the_starting_light() {
        let initial = Lighting::default();
        let mut h = harness(initial);
        h.state_mut().lighting = Lighting {
            direction: [0.0, 1.0, 0.0],
            phase_g: -0.5,
            shadow_cone_degrees: None,
            ..initial
        };
        h.run();
        h.get_by_label("Reset light").click();
        h.run();
        assert_eq!(h.state().lighting, initial);
    }
}
