//! Camera moves of the viewer: orbit about the target, pan in the image plane, zoom towards the target.
//! Pure functions of the camera, so scripts, the mouse and the tests agree on what a move is.
//!
//! - **Orbit** `[yaw, pitch]` in degrees: yaw turns the eye about the `up` axis through the target (right
//!   hand rule: positive yaw is counter-clockwise seen from above); pitch then turns it about the camera's
//!   right axis, stopping 1° short of the poles so the view never flips over `up`.
//! - **Pan** `[dx, dy]` in fractions of the view's height: the eye and the target move together, right and
//!   up in the image (a perspective pan is measured at the target's distance; an orthographic one in
//!   fractions of the frame's width).
//! - **Zoom** `factor`: the eye's distance to the target is divided by `factor` (> 1 moves closer); an
//!   orthographic frame's width is divided by it. The wheel zooms towards the cursor ([`zoom_towards`]).
//! - **Fly** `[forward, right, up]` in world units: the eye and the target move together along the view
//!   direction, the image's right and the image's up ([`fly`]); the viewer's fly mode moves at
//!   [`fly_speed`], the distance to the nearest data in view per second.
//! - **Look** `[yaw, pitch]` in degrees: the view direction turns about the eye (positive yaw turns left,
//!   positive pitch looks up; 1° short of the poles), the target staying at its distance ([`look`]).
//! - **Light** `[yaw, pitch]` in degrees: `--shading scatter`'s light direction turns about the target as
//!   the orbit turns the eye (yaw about `up`, pitch towards `up`; 1° short of the poles), the camera
//!   staying put ([`orbit_light`]).

use gigavox::render::camera::{Camera, Projection};
use glam::{Quat, Vec3};

/// Degrees of orbit per pixel dragged.
pub const ORBIT_DEGREES_PER_PIXEL: f32 = 0.4;
/// Zoom factor per point of wheel scroll: `exp(scroll · ZOOM_PER_SCROLL)`.
pub const ZOOM_PER_SCROLL: f32 = 0.0025;

/// Closest the view direction may come to `up` or `-up` when pitching.
const POLE_MARGIN_DEGREES: f32 = 1.0;

pub fn orbit(camera: &Camera, yaw_degrees: f32, pitch_degrees: f32) -> Camera {
    let up = camera.up.normalize();
    let offset = camera.eye - camera.target;
    let offset = Quat::from_axis_angle(up, yaw_degrees.to_radians()) * offset;
    // Pitch: positive raises the eye (the view looks further down).
    let polar = offset
        .normalize()
        .dot(up)
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees();
    let lo = POLE_MARGIN_DEGREES;
    let hi = 180.0 - POLE_MARGIN_DEGREES;
    let new_polar = (polar - pitch_degrees).clamp(lo.min(polar), hi.max(polar));
    let pitch = polar - new_polar;
    let right = up.cross(offset).normalize_or_zero();
    let offset = if right == Vec3::ZERO || pitch == 0.0 {
        offset
    } else {
        // Rotating about `right` by −pitch moves the offset towards `up` by `pitch`.
        Quat::from_axis_angle(right, -pitch.to_radians()) * offset
    };
    Camera {
        eye: camera.target + offset,
        ..*camera
    }
}

pub fn pan(camera: &Camera, dx: f32, dy: f32) -> Camera {
    let forward = (camera.target - camera.eye).normalize();
    let right = forward.cross(camera.up).normalize_or_zero();
    let image_up = right.cross(forward);
    let height = match camera.projection {
        Projection::Perspective { fov_y_degrees } => {
            2.0 * (camera.eye - camera.target).length() * (fov_y_degrees.to_radians() * 0.5).tan()
        }
        Projection::Orthographic { width } => width,
    };
    let shift = (right * dx + image_up * dy) * height;
    Camera {
        eye: camera.eye + shift,
        target: camera.target + shift,
        ..*camera
    }
}

pub fn zoom(camera: &Camera, factor: f32) -> Camera {
    let factor = if factor.is_finite() && factor > 0.0 {
        factor
    } else {
        1.0
    };
    match camera.projection {
        Projection::Perspective { .. } => Camera {
            eye: camera.target + (camera.eye - camera.target) / factor,
            ..*camera
        },
        Projection::Orthographic { width } => Camera {
            projection: Projection::Orthographic {
                width: width / factor,
            },
            ..*camera
        },
    }
}

/// Zoom by `factor` keeping the point under the cursor in place (on the plane through the target):
/// `at` is the cursor's offset from the image centre in fractions of the image height (right, up).
pub fn zoom_towards(camera: &Camera, factor: f32, at: [f32; 2]) -> Camera {
    if !(factor.is_finite() && factor > 0.0) {
        return *camera;
    }
    let keep = 1.0 - 1.0 / factor;
    zoom(&pan(camera, at[0] * keep, at[1] * keep), factor)
}

/// The camera's view direction, image right and image up (orthonormal).
fn axes(camera: &Camera) -> (Vec3, Vec3, Vec3) {
    let forward = (camera.target - camera.eye).normalize();
    let right = forward.cross(camera.up).normalize_or_zero();
    (forward, right, right.cross(forward))
}

pub fn fly(camera: &Camera, [forward, right, up]: [f32; 3]) -> Camera {
    let (f, r, u) = axes(camera);
    let shift = f * forward + r * right + u * up;
    if !shift.is_finite() {
        return *camera;
    }
    Camera {
        eye: camera.eye + shift,
        target: camera.target + shift,
        ..*camera
    }
}

pub fn look(camera: &Camera, yaw_degrees: f32, pitch_degrees: f32) -> Camera {
    // An orbit of the target about the eye: the orbit's "raise the eye" is "look up" here.
    let turned = orbit(
        &Camera {
            eye: camera.target,
            target: camera.eye,
            ..*camera
        },
        yaw_degrees,
        pitch_degrees,
    );
    Camera {
        target: turned.eye,
        ..*camera
    }
}

/// Degrees the light turns per pixel dragged (Shift+drag): as the orbit.
pub const LIGHT_DEGREES_PER_PIXEL: f32 = ORBIT_DEGREES_PER_PIXEL;

/// `direction` (towards the light) turned about the target by `yaw` about the camera's `up` and by
/// `pitch` towards it: the orbit's rule with the light in the eye's place. A unit vector.
pub fn orbit_light(camera: &Camera, direction: Vec3, yaw_degrees: f32, pitch_degrees: f32) -> Vec3 {
    let direction = direction.normalize_or(camera.up);
    if !direction.is_finite() {
        return camera.up.normalize_or(Vec3::Y);
    }
    let turned = orbit(
        &Camera {
            eye: direction,
            target: Vec3::ZERO,
            ..*camera
        },
        yaw_degrees,
        pitch_degrees,
    );
    turned.eye.normalize_or(direction)
}

/// Fly speed in world units per second: the distance to the nearest data in view (`nearest`, the last
/// frame's smallest depth) — so the approach slows down near a surface and never overshoots it — or a
/// quarter of the volume's diagonal when nothing is in view; never below a thousandth of the diagonal.
pub fn fly_speed(nearest: Option<f32>, diagonal: f32) -> f32 {
    let floor = diagonal * 1e-3;
    nearest
        .filter(|d| d.is_finite() && *d > 0.0)
        .unwrap_or(diagonal * 0.25)
        .max(floor)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> Camera {
        Camera {
            eye: Vec3::new(0.5, 0.5, 3.0),
            target: Vec3::splat(0.5),
            up: Vec3::Y,
            projection: Projection::Perspective {
                fov_y_degrees: 30.0,
            },
        }
    }

    #[test]
    fn yaw_turns_about_up_counter_clockwise() {
        let c = orbit(&camera(), 90.0, 0.0);
        assert!(
            (c.eye - Vec3::new(3.0, 0.5, 0.5)).length() < 1e-5,
            "{:?}",
            c.eye
        );
        assert_eq!(c.target, camera().target);
    }

    #[test]
    fn pitch_raises_the_eye_and_stops_short_of_the_pole() {
        let c = orbit(&camera(), 0.0, 30.0);
        let off = c.eye - c.target;
        assert!((off.length() - 2.5).abs() < 1e-5);
        assert!(
            (off.y - 2.5 * 30f32.to_radians().sin()).abs() < 1e-5,
            "{off:?}"
        );
        let c = orbit(&camera(), 0.0, 500.0);
        let polar = (c.eye - c.target)
            .normalize()
            .dot(Vec3::Y)
            .acos()
            .to_degrees();
        assert!((polar - 1.0).abs() < 1e-3, "{polar}");
    }

    #[test]
    fn zoom_divides_the_distance_and_pan_keeps_the_direction() {
        let c = zoom(&camera(), 1.25);
        assert!((c.eye - Vec3::new(0.5, 0.5, 2.5)).length() < 1e-6);
        let p = pan(&camera(), 0.5, 0.0);
        let height = 2.0 * 2.5 * 15f32.to_radians().tan();
        assert!((p.target - Vec3::new(0.5 + 0.5 * height, 0.5, 0.5)).length() < 1e-5);
        assert_eq!(p.eye - p.target, camera().eye - camera().target);
    }

    #[test]
    fn flying_moves_eye_and_target_along_the_view_axes() {
        let c = fly(&camera(), [1.0, 0.5, -0.25]);
        // Looking down −z with up +y: right is +x.
        let shift = Vec3::new(0.5, -0.25, -1.0);
        assert!((c.eye - (camera().eye + shift)).length() < 1e-6);
        assert!((c.target - (camera().target + shift)).length() < 1e-6);
        assert_eq!(fly(&camera(), [f32::NAN, 0.0, 0.0]), camera());
    }

    #[test]
    fn looking_turns_the_view_about_the_eye() {
        let c = look(&camera(), 90.0, 0.0);
        assert_eq!(c.eye, camera().eye);
        // Turning left from −z is −x, at the same distance.
        assert!(
            (c.target - (camera().eye + Vec3::new(-2.5, 0.0, 0.0))).length() < 1e-5,
            "{:?}",
            c.target
        );
        let up = look(&camera(), 0.0, 30.0);
        let d = (up.target - up.eye).normalize();
        assert!((d.y - 30f32.to_radians().sin()).abs() < 1e-5, "{d:?}");
    }

    #[test]
    fn the_light_turns_about_up_and_towards_it() {
        // From behind the viewer (+z), a quarter turn counter-clockwise seen from above: +x.
        let d = orbit_light(&camera(), Vec3::Z, 90.0, 0.0);
        assert!((d - Vec3::X).length() < 1e-5, "{d:?}");
        let d = orbit_light(&camera(), Vec3::new(0.0, 0.0, 2.0), 0.0, 30.0);
        assert!((d.length() - 1.0).abs() < 1e-6);
        assert!((d.y - 30f32.to_radians().sin()).abs() < 1e-5, "{d:?}");
        // Not past the pole, and a zero direction gives a usable one.
        let d = orbit_light(&camera(), Vec3::Z, 0.0, 500.0);
        assert!(
            (d.dot(Vec3::Y).acos().to_degrees() - 1.0).abs() < 1e-3,
            "{d:?}"
        );
        assert!(orbit_light(&camera(), Vec3::ZERO, 10.0, 10.0).is_normalized());
    }

    #[test]
    fn fly_speed_is_the_distance_to_the_nearest_data() {
        assert_eq!(fly_speed(Some(0.3), 2.0), 0.3);
        assert_eq!(fly_speed(None, 2.0), 0.5);
        assert_eq!(fly_speed(Some(f32::INFINITY), 2.0), 0.5);
        assert_eq!(fly_speed(Some(1e-9), 2.0), 2e-3);
    }

    #[test]
    fn zooming_towards_the_cursor_keeps_its_point_in_place() {
        // The target-plane point a quarter height right of the centre stays a quarter (new) height right.
        let c = camera();
        let height = |c: &Camera| 2.0 * (c.eye - c.target).length() * 15f32.to_radians().tan();
        let point = c.target.x + 0.25 * height(&c);
        let z = zoom_towards(&c, 2.0, [0.25, 0.0]);
        assert!((z.target.x + 0.25 * height(&z) - point).abs() < 1e-5);
        assert!(((z.eye - z.target).length() - 1.25).abs() < 1e-5);
        assert_eq!(zoom_towards(&c, 1.0, [0.3, 0.3]), c);
    }
}
