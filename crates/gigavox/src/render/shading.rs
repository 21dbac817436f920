//! Phong shading with a headlight: the light sits at the eye, so the light direction is the reversed ray
//! direction and the half vector equals it. Lighting is two-sided (volumes have no inside/outside). The
//! normal is the brick's precomputed normal field ([`crate::brick::normals`]), interpolated and blended
//! across levels like the values.
//!
//! # Coherence
//!
//! The interpolated normal is a mean of unit normals (the voxel's corners, two levels): it is shorter
//! than 1 where they disagree, a surface rougher than the sample resolves. A coarse level of finely
//! structured data (a fractal, trabecular bone) is mostly such samples. Shading them as one sharp surface
//! gives them the full contrast of a single facet per pixel, which the same view supersampled does not
//! have: the 512² Menger sponge had 2.7× the high-frequency energy (mean |Laplacian| of luminance) of its
//! 2048² render box-filtered 4×4, and differed from it by 8.65/255. So the shading fades with the
//! normal's *coherence* `κ = min(1, |n| / COHERENT_NORMAL_LENGTH)^COHERENCE_EXPONENT` towards that of
//! normals spread over every direction, as Toksvig's mean-normal rule widens a lobe: the diffuse cosine
//! towards its mean over the sphere, ½, and the highlight by `κ`. Unit normals (up to their snorm8
//! rounding) keep `κ = 1` and plain Phong. With it the sponge has 1.46× and 3.48/255 against its own
//! supersampled image (`docs/benchmark-log.md`, issue 32).
//!
//! Constants are shared with the GPU backend's WGSL.

use glam::Vec3;

pub const AMBIENT: f32 = 0.25;
pub const DIFFUSE: f32 = 0.75;
pub const SPECULAR: f32 = 0.25;
/// The specular exponent: an integer, so `cos^SHININESS` is a few multiplications, not a `powf`.
pub const SHININESS: i32 = 24;
/// Defined beside the normals it decides (the data model), used here too.
pub use crate::brick::MIN_GRADIENT_SQUARED;
/// A mean normal at least this long is coherent (κ = 1): snorm8 unit normals are within 1 % of 1.
pub const COHERENT_NORMAL_LENGTH: f32 = 0.99;
/// κ's power of the normal's relative length, even so that κ needs no square root: the squared length to
/// the half of it. Measured on the sponge against its supersampled image: 1 leaves 1.99× its
/// high-frequency energy, 2 1.62×, 3 1.46×, 4 see `docs/benchmark-log.md`.
pub const COHERENCE_EXPONENT: i32 = 4;

/// The normal's coherence κ ∈ [0, 1] from its squared length (see the module documentation).
#[inline]
pub fn coherence(normal_len2: f32) -> f32 {
    (normal_len2 * (1.0 / (COHERENT_NORMAL_LENGTH * COHERENT_NORMAL_LENGTH)))
        .min(1.0)
        .powi(COHERENCE_EXPONENT / 2)
}

/// Shades colour `rgb` for a sample whose interpolated normal field is `normal` (a mean of unit normals,
/// in brick space) seen along `view_dir`; `gradient_scale` turns brick-space directions into world ones.
#[inline]
pub fn phong(rgb: [f32; 3], normal: Vec3, gradient_scale: Vec3, view_dir: Vec3) -> [f32; 3] {
    let gradient = normal * gradient_scale;
    let len2 = gradient.length_squared();
    if len2 < MIN_GRADIENT_SQUARED {
        return rgb;
    }
    let kappa = coherence(normal.length_squared());
    let cos = (gradient.dot(view_dir) / len2.sqrt()).abs();
    let diffuse = AMBIENT + DIFFUSE * (0.5 + (cos - 0.5) * kappa);
    let specular = SPECULAR * kappa * cos.powi(SHININESS);
    rgb.map(|c| (c * diffuse + specular).min(1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Plain Phong, the formula before coherence: what a coherent normal must give.
    fn plain(rgb: [f32; 3], cos: f32) -> [f32; 3] {
        rgb.map(|c| (c * (AMBIENT + DIFFUSE * cos) + SPECULAR * cos.powi(SHININESS)).min(1.0))
    }

    #[test]
    fn a_unit_normal_is_plain_phong() {
        let view = Vec3::new(0.0, 0.0, 1.0);
        for (normal, cos) in [
            (Vec3::Z, 1.0),
            (Vec3::new(0.6, 0.0, 0.8), 0.8),
            // snorm8 rounding: a unit normal stored as bytes is within 1 % of 1.
            (Vec3::new(0.6, 0.0, 0.8) * 0.992, 0.8),
        ] {
            let got = phong([0.5, 0.4, 0.3], normal, Vec3::ONE, view);
            let want = plain([0.5, 0.4, 0.3], cos);
            for (g, w) in got.iter().zip(want) {
                assert!((g - w).abs() < 1e-6, "{normal}: {got:?} vs {want:?}");
            }
        }
    }

    #[test]
    fn an_incoherent_normal_fades_towards_the_mean_over_all_directions() {
        let view = Vec3::Z;
        // Two facets at ±60° from the view, averaged: a mean normal of length ½ along the view.
        let mean = (Vec3::new(0.866, 0.0, 0.5) + Vec3::new(-0.866, 0.0, 0.5)) * 0.5;
        let kappa = coherence(mean.length_squared());
        assert!((kappa - (0.5f32 / COHERENT_NORMAL_LENGTH).powi(COHERENCE_EXPONENT)).abs() < 1e-6);
        let got = phong([0.5; 3], mean, Vec3::ONE, view)[0];
        let want = 0.5 * (AMBIENT + DIFFUSE * (0.5 + 0.5 * kappa)) + SPECULAR * kappa;
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        // Less contrast than the facet it points like: shorter mean normals shade closer to ½.
        assert!(got < plain([0.5; 3], 1.0)[0]);
        let mut last = 0.0;
        for len in [0.1f32, 0.3, 0.5, 0.8, 0.95, 1.0] {
            let k = coherence(len * len);
            assert!(k > last && k <= 1.0, "κ rises with the length: {len} → {k}");
            last = k;
        }
        assert_eq!(coherence(1.0), 1.0);
    }

    #[test]
    fn spacing_scales_the_direction_not_the_coherence() {
        // An anisotropic grid scales the gradient into world space; the coherence is the brick-space
        // normal's, so a unit normal stays coherent whatever the spacing.
        let normal = Vec3::new(0.0, 0.6, 0.8);
        let scale = Vec3::new(1.0, 2.0, 1.0);
        let view = (normal * scale).normalize();
        let got = phong([0.5; 3], normal, scale, view);
        assert!((got[0] - plain([0.5; 3], 1.0)[0]).abs() < 1e-6, "{got:?}");
    }
}
