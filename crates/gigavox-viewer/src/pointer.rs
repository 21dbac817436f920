//! The mouse on the volume view, for the native and the web viewer alike: primary drag orbits (or, in fly
//! mode, turns the head), secondary or middle drag pans, the wheel zooms towards the pointer. The moves
//! themselves are [`crate::navigation`]'s.

use gigavox::render::camera::Camera;

use crate::navigation::{self, ORBIT_DEGREES_PER_PIXEL, ZOOM_PER_SCROLL};

/// Where an image of `width × height` pixels is drawn in `area`: as large as fits, centred, aspect kept.
pub fn fit_image(area: egui::Rect, width: u32, height: u32) -> egui::Rect {
    let (w, h) = (width as f32, height as f32);
    let s = (area.width() / w).min(area.height() / h);
    egui::Rect::from_center_size(area.center(), egui::vec2(w * s, h * s))
}

/// `camera` after this frame's pointer input on the view's `response` over `area`, whose image lies at
/// `image` ([`fit_image`]). `flying`: a primary drag looks around instead of orbiting.
pub fn moved_camera(
    ctx: &egui::Context,
    response: &egui::Response,
    camera: &Camera,
    (area, image): (egui::Rect, egui::Rect),
    flying: bool,
) -> Camera {
    let mut camera = *camera;
    let d = response.drag_delta();
    if response.dragged_by(egui::PointerButton::Primary) && d != egui::Vec2::ZERO {
        let (yaw, pitch) = (
            -d.x * ORBIT_DEGREES_PER_PIXEL,
            d.y * ORBIT_DEGREES_PER_PIXEL,
        );
        camera = if flying {
            // Dragging up looks up, as a head turns.
            navigation::look(&camera, yaw, -pitch)
        } else {
            navigation::orbit(&camera, yaw, pitch)
        };
    }
    if (response.dragged_by(egui::PointerButton::Secondary)
        || response.dragged_by(egui::PointerButton::Middle))
        && d != egui::Vec2::ZERO
    {
        let h = area.height().max(1.0);
        camera = navigation::pan(&camera, -d.x / h, d.y / h);
    }
    if let Some(pos) = response.hover_pos() {
        let scroll = ctx.input(|i| i.smooth_scroll_delta().y);
        if scroll != 0.0 {
            let h = image.height().max(1.0);
            let at = [
                (pos.x - image.center().x) / h,
                (image.center().y - pos.y) / h,
            ];
            camera = navigation::zoom_towards(&camera, (scroll * ZOOM_PER_SCROLL).exp(), at);
        }
    }
    camera
}
