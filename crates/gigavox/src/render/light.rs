//! Participating media lit by a light: the single-scattering model of `--shading scatter`, its
//! Henyey–Greenstein phase function, and the cone a sample's shadow is traced along. Both casters take
//! these definitions (the GPU's `shadow.wgsl` and `shading.wgsl` carry the same names, operation for
//! operation).
//!
//! # The model
//!
//! The transfer function gives extinction `σ` and a scattering colour (albedo) `a`. A directional light
//! of radiance `E` arriving from direction `L` (world space, pointing from the volume towards the light)
//! scatters towards the eye with the phase function `p(cos θ)`, `cos θ = L·d` for a view ray of
//! direction `d` (so `g > 0`, forward scattering, lights a cloud seen against the light). A segment's
//! colour becomes
//!
//! ```text
//! c = a · (ambient + E · 4π·p(cos θ) · T_light(x)) + emission · a
//! ```
//!
//! with `T_light` the light's transmittance from the sample to the volume's edge. `4π·p` is the phase
//! function relative to an isotropic one, so a white light of radiance 1 on an isotropic medium gives the
//! albedo: the radiance scale of the options. The ambient term is an unshadowed isotropic sky; the
//! emission term keeps the transfer function's colour as light of its own (fire, glowing gas).
//!
//! # The shadow cone
//!
//! `T_light(x) = exp(−∫σ)` along the ray from `x` towards the light, traced through the same tree as a
//! cone: its diameter starts at the sample's own footprint (the primary ray's cone there) and widens by
//! `2·tan(½·shadow_cone)` per unit of distance, the light's angular size. The level of detail follows the
//! diameter by the primary rays' rule ([`super::lod`]), so a wide cone reads coarse bricks after a short
//! distance, with steps to match: a soft shadow costs a few coarse lookups. A cone angle of zero is a
//! hard shadow at the footprint's level (the finest level when the level of detail is forced there).
//! The optical depth is summed with the midpoint rule over steps of the level sampled, the last one cut
//! at the volume's edge, so a homogeneous region of length `l` gives `σ·l` exactly; the cone stops once
//! the transmittance is below [`SHADOW_CUTOFF`].

use glam::Vec3;

/// The transmittance below which a shadow cone stops: the light it would still let through is under
/// 1/10000 of the light's radiance, invisible in 8 bits.
pub const SHADOW_CUTOFF: f32 = 1.0e-4;

/// How a scattering medium is lit (`--light`, `--ambient`, `--phase`, `--emission`, `--shadow-cone`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Lighting {
    /// Unit vector from the volume towards the light, world space.
    pub direction: [f32; 3],
    /// The light's radiance per colour channel (1: a white light that gives an isotropic medium its
    /// albedo).
    pub radiance: [f32; 3],
    /// The unshadowed isotropic sky light, as a fraction of the albedo.
    pub ambient: f32,
    /// Henyey–Greenstein asymmetry `g` in `(−1, 1)`: 0 isotropic, > 0 forward scattering.
    pub phase_g: f32,
    /// How strongly the transfer function's colour emits light of its own.
    pub emission: f32,
    /// The light's angular size in degrees (the shadow cone's apex angle); `None`: no shadows.
    pub shadow_cone_degrees: Option<f32>,
}

/// The asymmetry of forward scattering clouds and smoke show without a measured one.
pub const DEFAULT_PHASE_G: f32 = 0.3;
pub const DEFAULT_AMBIENT: f32 = 0.15;
/// A soft shadow: an overcast sun's size, wide enough that the cones read coarse levels early.
pub const DEFAULT_SHADOW_CONE_DEGREES: f32 = 4.0;

impl Default for Lighting {
    fn default() -> Self {
        Self {
            direction: default_direction(Vec3::new(0.0, 0.0, -1.0), Vec3::Y, Vec3::X).to_array(),
            radiance: [1.0; 3],
            ambient: DEFAULT_AMBIENT,
            phase_g: DEFAULT_PHASE_G,
            emission: 0.0,
            shadow_cone_degrees: Some(DEFAULT_SHADOW_CONE_DEGREES),
        }
    }
}

/// The default light of a camera looking along `forward` with `up` and `right`: from over the viewer's
/// right shoulder — behind the viewer, above and to the right — so lit faces face the viewer and the
/// shadows fall down and to the left, where they are seen.
pub fn default_direction(forward: Vec3, up: Vec3, right: Vec3) -> Vec3 {
    (-forward * 0.6 + up * 0.65 + right * 0.45).normalize()
}

/// The Henyey–Greenstein phase function, normalised over the sphere (`∫ p dω = 1`), at `cos θ` for
/// asymmetry `g`.
#[inline]
pub fn henyey_greenstein(g: f32, cos_theta: f32) -> f32 {
    relative_phase(g, cos_theta) / (4.0 * std::f32::consts::PI)
}

/// `4π·p(cos θ)`: the phase function relative to an isotropic one, what the shading multiplies with.
#[inline]
pub fn relative_phase(g: f32, cos_theta: f32) -> f32 {
    let g2 = g * g;
    let d = 1.0 + g2 - 2.0 * g * cos_theta;
    (1.0 - g2) / (d * d.sqrt())
}

/// What the per-sample shading needs of [`Lighting`], derived once per frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightConstants {
    pub direction: Vec3,
    pub radiance: Vec3,
    pub ambient: f32,
    pub phase_g: f32,
    pub emission: f32,
    pub shadows: bool,
    /// The cone's diameter grows by this per unit of distance: `2·tan(½·angle)`.
    pub cone_spread: f32,
}

impl LightConstants {
    pub fn new(lighting: &Lighting) -> Self {
        let direction = Vec3::from(lighting.direction).normalize_or(Vec3::Y);
        Self {
            direction,
            radiance: Vec3::from(lighting.radiance),
            ambient: lighting.ambient,
            phase_g: lighting.phase_g,
            emission: lighting.emission,
            shadows: lighting.shadow_cone_degrees.is_some(),
            cone_spread: lighting
                .shadow_cone_degrees
                .map_or(0.0, |a| 2.0 * (0.5 * a.to_radians()).tan()),
        }
    }

    /// The relative phase `4π·p(L·d)` towards an eye looking along `view_dir`: constant along a ray
    /// (the light is directional), so a caster takes it once per ray.
    #[inline]
    pub fn phase_towards(&self, view_dir: Vec3) -> f32 {
        relative_phase(self.phase_g, self.direction.dot(view_dir))
    }

    /// The light scattered towards the eye by a segment of albedo `rgb` where the light's
    /// transmittance is `transmittance`, `phase` being [`Self::phase_towards`] the eye, plus the
    /// ambient and emitted light.
    #[inline]
    pub fn scatter(&self, rgb: [f32; 3], phase: f32, transmittance: f32) -> [f32; 3] {
        let light =
            self.radiance * (phase * transmittance) + Vec3::splat(self.ambient + self.emission);
        [rgb[0] * light.x, rgb[1] * light.y, rgb[2] * light.z]
    }

    /// The shadow cone's diameter at distance `s` from a sample of footprint `footprint`.
    #[inline]
    pub fn cone_width(&self, footprint: f32, s: f32) -> f32 {
        footprint + self.cone_spread * s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ∫ p dω = 2π ∫₋₁¹ p(μ) dμ, by the midpoint rule on a fine grid.
    fn sphere_integral(g: f32) -> f64 {
        let n = 200_000;
        let h = 2.0 / n as f64;
        let sum: f64 = (0..n)
            .map(|i| henyey_greenstein(g, (-1.0 + (i as f64 + 0.5) * h) as f32) as f64)
            .sum();
        2.0 * std::f64::consts::PI * sum * h
    }

    #[test]
    fn henyey_greenstein_integrates_to_one_and_is_isotropic_at_zero() {
        for g in [-0.8, -0.3, 0.0, 0.3, 0.6, 0.9] {
            let integral = sphere_integral(g);
            assert!((integral - 1.0).abs() < 1e-3, "g = {g}: ∫p = {integral}");
        }
        for mu in [-1.0, -0.2, 0.0, 0.7, 1.0] {
            let p = henyey_greenstein(0.0, mu);
            assert!((p - 1.0 / (4.0 * std::f32::consts::PI)).abs() < 1e-7);
            assert_eq!(relative_phase(0.0, mu), 1.0);
        }
    }

    #[test]
    fn forward_scattering_peaks_towards_the_light() {
        let forward = relative_phase(0.5, 1.0);
        let side = relative_phase(0.5, 0.0);
        let back = relative_phase(0.5, -1.0);
        assert!(forward > side && side > back);
        // The mean cosine of HG is g.
        let n = 100_000;
        let h = 2.0 / n as f64;
        let mean: f64 = (0..n)
            .map(|i| {
                let mu = -1.0 + (i as f64 + 0.5) * h;
                mu * henyey_greenstein(0.5, mu as f32) as f64
            })
            .sum::<f64>()
            * 2.0
            * std::f64::consts::PI
            * h;
        assert!((mean - 0.5).abs() < 1e-3, "mean cosine {mean}");
    }

    #[test]
    fn white_light_on_an_isotropic_medium_gives_the_albedo() {
        let light = LightConstants::new(&Lighting {
            phase_g: 0.0,
            ambient: 0.0,
            ..Lighting::default()
        });
        let phase = light.phase_towards(Vec3::X);
        let c = light.scatter([0.2, 0.5, 0.8], phase, 1.0);
        assert_eq!(c, [0.2, 0.5, 0.8]);
        assert_eq!(light.scatter([0.2, 0.5, 0.8], phase, 0.0), [0.0; 3]);
    }

    #[test]
    fn the_default_light_comes_from_behind_and_above_the_viewer() {
        let d = default_direction(Vec3::new(0.0, 0.0, -1.0), Vec3::Y, Vec3::X);
        assert!(d.z > 0.0 && d.y > 0.0 && d.x > 0.0);
        assert!((d.length() - 1.0).abs() < 1e-6);
    }
}
