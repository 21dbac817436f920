//! The panel's depth-of-field controls (`--aperture`, `--focus`): a slider for the lens radius and one for
//! the focus distance, scaled to the camera's distance from its target so that they suit any volume's
//! units. They change the controller's view ([`Controller::set_lens`]); a front end copies the values
//! into what it prints or links.

use crate::controller::Controller;

/// The widest lens the slider offers, as a fraction of the eye's distance to the target.
const MAX_APERTURE_FRACTION: f32 = 0.1;

/// The focus slider's range, as fractions of the eye's distance to the target.
const FOCUS_FRACTIONS: [f32; 2] = [0.05, 3.0];

/// Draws the controls; true if they changed the view (the controller has then been invalidated).
pub fn ui(ui: &mut egui::Ui, controller: &mut Controller) -> bool {
    let distance = (controller.camera().target - controller.camera().eye).length();
    if !(distance > 0.0 && distance.is_finite()) {
        return false;
    }
    let settings = controller.base().settings;
    let mut aperture = settings.aperture;
    let mut focus = settings.focus.unwrap_or(distance);
    ui.label("Depth of field");
    let max_aperture = (distance * MAX_APERTURE_FRACTION).max(aperture);
    let mut changed = ui
        .add(
            egui::Slider::new(&mut aperture, 0.0..=max_aperture)
                .text("aperture")
                .logarithmic(true)
                .smallest_positive(max_aperture as f64 * 1e-3),
        )
        .on_hover_text("Lens radius in world units (0: pinhole camera)")
        .changed();
    let [lo, hi] = FOCUS_FRACTIONS.map(|f| f * distance);
    let range = lo.min(focus)..=hi.max(focus);
    ui.add_enabled_ui(aperture > 0.0, |ui| {
        changed |= ui
            .add(
                egui::Slider::new(&mut focus, range)
                    .text("focus")
                    .logarithmic(true),
            )
            .on_hover_text("Focus distance along the view direction (default: to the target)")
            .changed();
    });
    if !changed {
        return false;
    }
    // The focus stays the default (the target's distance) until its slider is moved.
    let focus = (focus != distance || settings.focus.is_some()).then_some(focus);
    controller.set_lens(aperture, focus)
}
