//! The mouse on the volume view, for the native and the web viewer alike: primary drag orbits (or, in fly
//! mode, turns the head; with Shift held under `--shading scatter`, moves the light), secondary or
//! middle drag pans, the wheel zooms towards the pointer. The moves themselves are
//! [`crate::navigation`]'s.

use gigavox::render::camera::Camera;
use glam::Vec3;

use crate::navigation::{self, LIGHT_DEGREES_PER_PIXEL, ORBIT_DEGREES_PER_PIXEL, ZOOM_PER_SCROLL};

/// What a primary drag on the view does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PrimaryDrag {
    /// Orbits the camera about the target.
    Orbit,
    /// Fly mode: turns the view about the eye.
    Look,
    /// Moves the light ([`moved_light`]); the camera stays.
    Light,
}

/// The modifier that makes a primary drag move the light.
pub const LIGHT_MODIFIER: &str = "Shift";

impl PrimaryDrag {
    /// Shift held over a view with a movable light (`lit`): the light; in fly mode: looking; else the
    /// orbit.
    pub fn of(ctx: &egui::Context, flying: bool, lit: bool) -> Self {
        if lit && ctx.input(|i| i.modifiers.shift) {
            PrimaryDrag::Light
        } else if flying {
            PrimaryDrag::Look
        } else {
            PrimaryDrag::Orbit
        }
    }
}

/// The light's direction after this frame's primary drag on `response` seen through `camera`, or
/// `None` without one: dragging right turns it about the camera's up (as the orbit turns the eye),
/// dragging up raises it ([`navigation::orbit_light`]).
pub fn moved_light(
    response: &egui::Response,
    camera: &Camera,
    direction: [f32; 3],
) -> Option<[f32; 3]> {
    let d = response.drag_delta();
    if !response.dragged_by(egui::PointerButton::Primary) || d == egui::Vec2::ZERO {
        return None;
    }
    Some(light_dragged(camera, direction, d).to_array())
}

/// `direction` after a drag of `d` pixels.
fn light_dragged(camera: &Camera, direction: [f32; 3], d: egui::Vec2) -> Vec3 {
    navigation::orbit_light(
        camera,
        Vec3::from(direction),
        d.x * LIGHT_DEGREES_PER_PIXEL,
        -d.y * LIGHT_DEGREES_PER_PIXEL,
    )
}

/// Where an image of `width × height` pixels is drawn in `area`: as large as fits, centred, aspect kept.
pub fn fit_image(area: egui::Rect, width: u32, height: u32) -> egui::Rect {
    let (w, h) = (width as f32, height as f32);
    let s = (area.width() / w).min(area.height() / h);
    egui::Rect::from_center_size(area.center(), egui::vec2(w * s, h * s))
}

/// `camera` after this frame's pointer input on the view's `response` over `area`, whose image lies at
/// `image` ([`fit_image`]). `primary`: what a primary drag does (nothing to the camera when it moves
/// the light).
pub fn moved_camera(
    ctx: &egui::Context,
    response: &egui::Response,
    camera: &Camera,
    (area, image): (egui::Rect, egui::Rect),
    primary: PrimaryDrag,
) -> Camera {
    let mut camera = *camera;
    let d = response.drag_delta();
    if response.dragged_by(egui::PointerButton::Primary) && d != egui::Vec2::ZERO {
        let (yaw, pitch) = (
            -d.x * ORBIT_DEGREES_PER_PIXEL,
            d.y * ORBIT_DEGREES_PER_PIXEL,
        );
        camera = match primary {
            // Dragging up looks up, as a head turns.
            PrimaryDrag::Look => navigation::look(&camera, yaw, -pitch),
            PrimaryDrag::Orbit => navigation::orbit(&camera, yaw, pitch),
            PrimaryDrag::Light => camera,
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

#[cfg(test)]
mod tests {
    use gigavox::render::camera::Projection;

    use super::*;

    #[test]
    fn dragging_right_turns_the_light_like_the_orbit_and_up_raises_it() {
        let camera = Camera {
            eye: Vec3::new(0.5, 0.5, 3.0),
            target: Vec3::splat(0.5),
            up: Vec3::Y,
            projection: Projection::Perspective {
                fov_y_degrees: 30.0,
            },
        };
        // From behind the viewer: a drag to the right by 90° worth of pixels swings it to the right.
        let right = light_dragged(
            &camera,
            [0.0, 0.0, 1.0],
            egui::vec2(90.0 / LIGHT_DEGREES_PER_PIXEL, 0.0),
        );
        assert!((right - Vec3::X).length() < 1e-4, "{right:?}");
        let up = light_dragged(&camera, [0.0, 0.0, 1.0], egui::vec2(0.0, -10.0));
        assert!(up.y > 0.0 && (up.length() - 1.0).abs() < 1e-5, "{up:?}");
    }
}
