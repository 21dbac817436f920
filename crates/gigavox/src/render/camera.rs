//! Cameras (docs/ARCHITECTURE.md conventions): right-handed, `eye`/`target`/`up`, vertical field of view in degrees or
//! orthographic with a frame width in world units. Pixel `(px, py)` shoots through its centre
//! `(px+½, py+½)`; row 0 is the top of the image.

use glam::Vec3;
use thiserror::Error;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Projection {
    /// Vertical field of view in degrees, in `(0, 180)`.
    Perspective { fov_y_degrees: f32 },
    /// Width of the frame in world units.
    Orthographic { width: f32 },
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Camera {
    pub eye: Vec3,
    pub target: Vec3,
    pub up: Vec3,
    pub projection: Projection,
}

#[derive(Debug, Error, PartialEq)]
pub enum CameraError {
    #[error("eye and target coincide at {}: the view direction is undefined", point(*.0))]
    EyeAtTarget(Vec3),
    #[error("up vector {} is parallel to the view direction {}", point(*up), point(*forward))]
    UpParallel { up: Vec3, forward: Vec3 },
    #[error("field of view must be in (0, 180) degrees (got {0})")]
    BadFov(f32),
    #[error("orthographic width must be positive and finite (got {0})")]
    BadOrthoWidth(f32),
    #[error("image size must be at least 1×1 (got {0}×{1})")]
    BadSize(u32, u32),
}

/// A vector as people write one, `(1, 0.5, -2)`, for messages (Rust's `Vec3(1.0, 0.5, -2.0)` is not).
pub fn point(v: Vec3) -> String {
    format!("({}, {}, {})", v.x, v.y, v.z)
}

pub const DEFAULT_FOV_DEGREES: f32 = 30.0;

/// `camera` turned by `fraction` of a full circle about its `up` axis through its target: the orbit of
/// `gigavox render --path orbit`, the benchmark's warm frames and the examples.
pub fn orbit(camera: &Camera, fraction: f32) -> Camera {
    let angle = fraction * std::f32::consts::TAU;
    let rotation = glam::Quat::from_axis_angle(camera.up.normalize(), angle);
    Camera {
        eye: camera.target + rotation * (camera.eye - camera.target),
        ..*camera
    }
}

/// The zoom of `gigavox render --path zoom` and of the benchmark's fractal dive.
pub const DEFAULT_DIVE_ZOOM: f32 = 1000.0;

/// `camera` moved towards its target so that its distance is divided by `zoom^fraction` (an exponential
/// dive: equal zoom ratios per frame); an orthographic frame width shrinks alike. The path of
/// `gigavox render --path zoom` (frame i of n at fraction i/(n−1)) and of the benchmark's fractal dive.
pub fn dive(camera: &Camera, zoom: f32, fraction: f32) -> Camera {
    let scale = zoom.powf(-fraction);
    let projection = match camera.projection {
        Projection::Orthographic { width } => Projection::Orthographic {
            width: width * scale,
        },
        p => p,
    };
    Camera {
        eye: camera.target + (camera.eye - camera.target) * scale,
        projection,
        ..*camera
    }
}

impl Camera {
    /// The default camera: looks at the centre of a box of `extent` (origin at 0) from a three-quarter
    /// view above it, far enough that the box's bounding sphere fills the frame.
    pub fn framing(extent: Vec3) -> Self {
        Self::framing_from(extent, Vec3::new(0.55, 0.45, 0.7))
    }

    /// Like [`Camera::framing`], looking at the box from `direction` (from the centre towards the eye).
    pub fn framing_from(extent: Vec3, direction: Vec3) -> Self {
        Self::framing_towards(extent, direction, Vec3::Y, DEFAULT_FOV_DEGREES)
    }

    /// The framing rule every front end uses: a camera looking at the centre of a box of `extent`
    /// (origin at 0) from `direction`, with `up` and a vertical field of view of `fov_y_degrees`, far
    /// enough (2 % margin) that the box's bounding sphere fits the frame's height. Callers check the
    /// result with [`Camera::rays`] (a `direction` parallel to `up` has no image plane).
    pub fn framing_towards(extent: Vec3, direction: Vec3, up: Vec3, fov_y_degrees: f32) -> Self {
        let centre = extent * 0.5;
        let radius = extent.length() * 0.5;
        let distance = radius / (fov_y_degrees.to_radians() * 0.5).sin() * 1.02;
        let direction = direction.normalize();
        Self {
            eye: centre + direction * distance,
            target: centre,
            up,
            projection: Projection::Perspective { fov_y_degrees },
        }
    }

    /// Precomputes what every ray of a `width × height` image needs.
    pub fn rays(&self, width: u32, height: u32) -> Result<RayGenerator, CameraError> {
        if width == 0 || height == 0 {
            return Err(CameraError::BadSize(width, height));
        }
        let to_target = self.target - self.eye;
        if to_target.length_squared() <= f32::MIN_POSITIVE || !to_target.is_finite() {
            return Err(CameraError::EyeAtTarget(self.eye));
        }
        let forward = to_target.normalize();
        let right = forward.cross(self.up);
        if right.length_squared() < 1e-12 {
            return Err(CameraError::UpParallel {
                up: self.up,
                forward,
            });
        }
        let right = right.normalize();
        let up = right.cross(forward);
        let aspect = width as f32 / height as f32;
        let (half_height, cone_slope, cone_base) = match self.projection {
            Projection::Perspective { fov_y_degrees } => {
                if !(fov_y_degrees > 0.0 && fov_y_degrees < 180.0) {
                    return Err(CameraError::BadFov(fov_y_degrees));
                }
                let h = (fov_y_degrees.to_radians() * 0.5).tan();
                // A pixel subtends 2h/height of the image plane at distance 1.
                (h, 2.0 * h / height as f32, 0.0)
            }
            Projection::Orthographic { width: w } => {
                if !(w > 0.0 && w.is_finite()) {
                    return Err(CameraError::BadOrthoWidth(w));
                }
                let half = 0.5 * w / aspect;
                (half, 0.0, w / width as f32)
            }
        };
        Ok(RayGenerator {
            eye: self.eye,
            forward,
            right,
            up,
            half_width: half_height * aspect,
            half_height,
            width,
            height,
            orthographic: matches!(self.projection, Projection::Orthographic { .. }),
            cone_slope,
            cone_base,
            target_distance: to_target.length(),
        })
    }
}

/// A ray: `origin + t·direction`, `direction` unit length, so `t` is world distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    pub origin: Vec3,
    pub direction: Vec3,
}

/// The per-frame camera basis. Also defines each pixel's *cone*: the world width a pixel covers at
/// distance `t` along its ray, `cone_base + cone_slope·t`.
#[derive(Debug, Clone, Copy)]
pub struct RayGenerator {
    pub eye: Vec3,
    pub forward: Vec3,
    pub right: Vec3,
    pub up: Vec3,
    pub half_width: f32,
    pub half_height: f32,
    pub width: u32,
    pub height: u32,
    pub orthographic: bool,
    pub cone_slope: f32,
    pub cone_base: f32,
    /// `|target − eye|`: the default focus distance of a lens ([`super::lens`]).
    pub target_distance: f32,
}

impl RayGenerator {
    /// The ray through the centre of pixel `(px, py)`.
    #[inline]
    pub fn ray(&self, px: u32, py: u32) -> Ray {
        self.ray_at(px, py, [0.5, 0.5])
    }

    /// The ray through point `(px + sub[0], py + sub[1])` of the image (`sub ∈ [0,1)²` inside the pixel;
    /// `[½, ½]` is its centre).
    #[inline]
    pub fn ray_at(&self, px: u32, py: u32, sub: [f32; 2]) -> Ray {
        let sx = (2.0 * (px as f32 + sub[0]) / self.width as f32 - 1.0) * self.half_width;
        let sy = (1.0 - 2.0 * (py as f32 + sub[1]) / self.height as f32) * self.half_height;
        if self.orthographic {
            Ray {
                origin: self.eye + self.right * sx + self.up * sy,
                direction: self.forward,
            }
        } else {
            Ray {
                origin: self.eye,
                direction: (self.forward + self.right * sx + self.up * sy).normalize(),
            }
        }
    }

    /// [`Self::ray_at`] through a thin lens: the ray starts at `lens` (world units along `right` and `up`
    /// from where the pinhole ray starts) and passes through the point where the pinhole ray meets the
    /// focal plane, at depth `focus` along `forward` ([`super::lens`]). `lens = [0, 0]` is the pinhole ray,
    /// bit for bit.
    #[inline]
    pub fn ray_through_lens(
        &self,
        px: u32,
        py: u32,
        sub: [f32; 2],
        lens: [f32; 2],
        focus: f32,
    ) -> Ray {
        let pinhole = self.ray_at(px, py, sub);
        if lens == [0.0, 0.0] {
            return pinhole;
        }
        // The pinhole direction has a positive component along `forward` (the image plane lies ahead).
        let focal_point =
            pinhole.origin + pinhole.direction * (focus / pinhole.direction.dot(self.forward));
        let origin = pinhole.origin + self.right * lens[0] + self.up * lens[1];
        Ray {
            origin,
            direction: (focal_point - origin).normalize(),
        }
    }

    /// Cone diameter (pixel footprint) at distance `t`.
    #[inline]
    pub fn cone(&self, t: f32) -> f32 {
        self.cone_base + self.cone_slope * t
    }
}

/// Intersects a ray with the box `[lo, hi]`; returns `(t_near, t_far)` clipped to `t ≥ 0`, or `None`.
/// Axis-parallel rays (zero direction components, either sign) work: the division yields ±∞ and a ray in
/// the slab plane of a face is treated as inside it.
#[inline]
pub fn intersect_box(ray: &Ray, lo: Vec3, hi: Vec3) -> Option<(f32, f32)> {
    let inv = ray.direction.recip();
    let t0 = (lo - ray.origin) * inv;
    let t1 = (hi - ray.origin) * inv;
    // NaN arises for 0·∞ (origin on a face plane, parallel ray); min/max below drop NaN operands.
    let near = t0.min(t1);
    let far = t0.max(t1);
    let t_near = near.max_element().max(0.0);
    let t_far = far.min_element();
    (t_far > t_near).then_some((t_near, t_far))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_pixel_looks_at_target_and_rows_go_down() {
        let cam = Camera {
            eye: Vec3::new(0.0, 0.0, 5.0),
            target: Vec3::ZERO,
            up: Vec3::Y,
            projection: Projection::Perspective {
                fov_y_degrees: 90.0,
            },
        };
        let g = cam.rays(3, 3).unwrap();
        let r = g.ray(1, 1);
        assert!((r.direction - Vec3::new(0.0, 0.0, -1.0)).length() < 1e-6);
        assert!(g.ray(1, 0).direction.y > 0.0, "row 0 is the top");
        assert!(
            g.ray(2, 1).direction.x > 0.0,
            "right is +x when looking down −z with +y up"
        );
        // 90° fov, 3 rows: a pixel is 2/3 of the unit-distance plane.
        assert!((g.cone(1.0) - 2.0 / 3.0).abs() < 1e-6);
    }

    #[test]
    fn orthographic_rays_are_parallel_with_constant_cone() {
        let cam = Camera {
            eye: Vec3::new(0.5, 0.5, -1.0),
            target: Vec3::new(0.5, 0.5, 0.0),
            up: Vec3::Y,
            projection: Projection::Orthographic { width: 2.0 },
        };
        let g = cam.rays(4, 2).unwrap();
        let a = g.ray(0, 0);
        let b = g.ray(3, 1);
        assert_eq!(a.direction, b.direction);
        assert!((g.cone(0.0) - 0.5).abs() < 1e-6 && (g.cone(100.0) - 0.5).abs() < 1e-6);
        // Frame 2 wide, 1 high: pixel (0,0) centre at x offset −0.75, y offset +0.25.
        assert!((a.origin.y - 0.75).abs() < 1e-6);
    }

    #[test]
    fn lens_rays_meet_the_pinhole_ray_on_the_focal_plane() {
        for projection in [
            Projection::Perspective {
                fov_y_degrees: 40.0,
            },
            Projection::Orthographic { width: 2.0 },
        ] {
            let cam = Camera {
                eye: Vec3::new(0.3, 0.2, 4.0),
                target: Vec3::new(0.5, 0.5, 0.5),
                up: Vec3::Y,
                projection,
            };
            let g = cam.rays(8, 6).unwrap();
            assert!((g.target_distance - (cam.target - cam.eye).length()).abs() < 1e-6);
            let focus = 2.5;
            for (px, py, sub) in [(0, 0, [0.5, 0.5]), (7, 5, [0.1, 0.9]), (3, 2, [0.5, 0.2])] {
                let pinhole = g.ray_at(px, py, sub);
                assert_eq!(g.ray_through_lens(px, py, sub, [0.0, 0.0], focus), pinhole);
                let lens = g.ray_through_lens(px, py, sub, [0.1, -0.05], focus);
                assert!((lens.direction.length() - 1.0).abs() < 1e-6);
                assert!(
                    (lens.origin - pinhole.origin - g.right * 0.1 + g.up * 0.05).length() < 1e-6
                );
                // Both reach depth `focus` (along forward) at the same point.
                let at_focus = |r: Ray| {
                    let t =
                        (focus - (r.origin - g.eye).dot(g.forward)) / r.direction.dot(g.forward);
                    r.origin + r.direction * t
                };
                assert!((at_focus(lens) - at_focus(pinhole)).length() < 1e-5);
            }
        }
    }

    #[test]
    fn bad_cameras_are_errors() {
        let mut cam = Camera::framing(Vec3::ONE);
        assert!(cam.rays(0, 10).is_err());
        cam.up = cam.target - cam.eye;
        assert!(matches!(
            cam.rays(4, 4),
            Err(CameraError::UpParallel { .. })
        ));
        cam = Camera::framing(Vec3::ONE);
        cam.projection = Projection::Perspective {
            fov_y_degrees: 180.0,
        };
        assert!(cam.rays(4, 4).is_err());
        cam.eye = cam.target;
        assert!(cam.rays(4, 4).is_err());
    }

    #[test]
    fn box_intersection_edge_cases() {
        let lo = Vec3::ZERO;
        let hi = Vec3::ONE;
        // Axis-parallel with −0 and +0 components.
        for d in [
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(-0.0, 0.0, 1.0),
            Vec3::new(0.0, -0.0, 1.0),
        ] {
            let r = Ray {
                origin: Vec3::new(0.5, 0.5, -1.0),
                direction: d,
            };
            assert_eq!(intersect_box(&r, lo, hi), Some((1.0, 2.0)));
        }
        // Starting inside.
        let r = Ray {
            origin: Vec3::splat(0.5),
            direction: Vec3::X,
        };
        assert_eq!(intersect_box(&r, lo, hi), Some((0.0, 0.5)));
        // Missing the box, and pointing away.
        let r = Ray {
            origin: Vec3::new(2.0, 2.0, -1.0),
            direction: Vec3::Z,
        };
        assert_eq!(intersect_box(&r, lo, hi), None);
        let r = Ray {
            origin: Vec3::new(0.5, 0.5, 2.0),
            direction: Vec3::Z,
        };
        assert_eq!(intersect_box(&r, lo, hi), None);
        // Starting on a face, going in.
        let r = Ray {
            origin: Vec3::new(0.5, 0.5, 0.0),
            direction: Vec3::Z,
        };
        assert_eq!(intersect_box(&r, lo, hi), Some((0.0, 1.0)));
    }
}
