//! Phong shading with a headlight: the light sits at the eye, so the light direction is the reversed ray
//! direction and the half vector equals it. Lighting is two-sided (volumes have no inside/outside).
//! Constants are shared with the GPU backend's WGSL.

use glam::Vec3;

pub const AMBIENT: f32 = 0.25;
pub const DIFFUSE: f32 = 0.75;
pub const SPECULAR: f32 = 0.25;
pub const SHININESS: f32 = 24.0;
/// Central differences take samples this many voxels either side of the point.
pub const GRADIENT_HALF_STEP: f32 = 0.5;
/// Below this squared gradient length (in normalised value per voxel, squared) the normal is undefined
/// and the sample is left unshaded.
pub const MIN_GRADIENT_SQUARED: f32 = 1e-10;

/// Shades colour `rgb` for a sample with (unnormalised) gradient `gradient` seen along `view_dir`.
#[inline]
pub fn phong(rgb: [f32; 3], gradient: Vec3, view_dir: Vec3) -> [f32; 3] {
    let len2 = gradient.length_squared();
    if len2 < MIN_GRADIENT_SQUARED {
        return rgb;
    }
    let cos = (gradient.dot(view_dir) / len2.sqrt()).abs();
    let diffuse = AMBIENT + DIFFUSE * cos;
    let specular = SPECULAR * cos.powf(SHININESS);
    rgb.map(|c| (c * diffuse + specular).min(1.0))
}
