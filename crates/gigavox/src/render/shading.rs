//! Phong shading with a headlight: the light sits at the eye, so the light direction is the reversed ray
//! direction and the half vector equals it. Lighting is two-sided (volumes have no inside/outside). The
//! normal is the brick's precomputed normal field ([`crate::brick::normals`]), interpolated and blended
//! across levels like the values.
//! Constants are shared with the GPU backend's WGSL.

use glam::Vec3;

pub const AMBIENT: f32 = 0.25;
pub const DIFFUSE: f32 = 0.75;
pub const SPECULAR: f32 = 0.25;
/// The specular exponent: an integer, so `cos^SHININESS` is a few multiplications, not a `powf`.
pub const SHININESS: i32 = 24;
/// Defined beside the normals it decides (the data model), used here too.
pub use crate::brick::MIN_GRADIENT_SQUARED;

/// Shades colour `rgb` for a sample with (unnormalised) normal `gradient` seen along `view_dir`.
#[inline]
pub fn phong(rgb: [f32; 3], gradient: Vec3, view_dir: Vec3) -> [f32; 3] {
    let len2 = gradient.length_squared();
    if len2 < MIN_GRADIENT_SQUARED {
        return rgb;
    }
    let cos = (gradient.dot(view_dir) / len2.sqrt()).abs();
    let diffuse = AMBIENT + DIFFUSE * cos;
    let specular = SPECULAR * cos.powi(SHININESS);
    rgb.map(|c| (c * diffuse + specular).min(1.0))
}
