//! Rendering: what a frame is asked to show ([`View`]), how ([`RenderSettings`]), and what it returns
//! ([`Image`], [`RenderStats`]). The CPU ray caster lives in [`caster`], the brute-force dense reference in
//! [`dense`]; both share the camera and transfer-function conventions defined here and in the submodules.

pub mod amplify;
pub mod camera;
pub mod caster;
pub mod cell_entries;
pub mod dense;
pub mod lens;
pub mod light;
pub mod light_cache;
pub mod lod;
pub mod pixel_tiles;
pub mod recent_descents;
pub mod shading;
pub mod subpixel;
pub mod transfer;

use std::sync::Arc;

use camera::Camera;
use transfer::{TfTables, Window};

/// `--shading`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shading {
    /// Pure emission–absorption (the physics tests use it).
    None,
    /// Phong with a headlight, normals from the bricks' precomputed normal fields.
    Phong,
    /// Single scattering of a directional light with a phase function and cone-traced shadows
    /// ([`light`]): the transfer function's colour is the albedo.
    Scatter,
}

/// Knobs of the ray caster, shared by every backend. The level-of-detail rule they feed is [`lod`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RenderSettings {
    /// A level is fine enough when its voxel size ≤ `lod_bias` × the cone diameter; tiny values force the
    /// finest level.
    pub lod_bias: f32,
    /// Step length as a fraction of the voxel size of the level being sampled.
    pub step_voxels: f32,
    pub shading: Shading,
    /// Rays stop when their opacity reaches this.
    pub termination_opacity: f32,
    /// Premultiplied RGBA composited behind the volume.
    pub background: [f32; 4],
    /// Opacity at which the depth image records a ray's distance.
    pub depth_opacity: f32,
    /// Where in its pixel a ray starts, `[0,1)²` (`[½, ½]`: the centre). A still sets it per sample
    /// ([`subpixel::offset`]).
    pub subpixel: [f32; 2],
    /// Rays per pixel of a still ([`crate::session::Session::render_still`] averages this many jittered
    /// passes once the data has converged); 1 for interactive frames.
    pub spp: u32,
    /// Perlin-noise detail below the data's finest level ([`amplify`]); off by default.
    pub amplify: amplify::Amplify,
    /// The light of [`Shading::Scatter`] ([`light`]); the other models ignore it.
    pub lighting: light::Lighting,
    /// Depth of field ([`lens`]): the radius, in world units, of the thin lens whose circle of confusion
    /// widens each ray's cone (the level of detail blurs out-of-focus regions with the mipmaps). 0 is
    /// the pinhole camera, bit for bit. A still's sample views cover a share of the lens each
    /// ([`lens::sample`]).
    pub aperture: f32,
    /// The focus distance along the view direction, in world units (> 0); `None`: the distance from the
    /// eye to the camera's target.
    pub focus: Option<f32>,
    /// Where on the lens a ray starts, in world units along the camera's right and up axes; `[0, 0]`
    /// (the centre, the pinhole ray) by default. A still with `spp > 1` sets it per sample, like
    /// `subpixel`.
    pub lens: [f32; 2],
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            lod_bias: 1.0,
            step_voxels: 0.5,
            shading: Shading::Phong,
            termination_opacity: 0.99,
            background: [0.0; 4],
            depth_opacity: 0.5,
            subpixel: [0.5, 0.5],
            spp: 1,
            amplify: amplify::Amplify::OFF,
            lighting: light::Lighting::default(),
            aperture: 0.0,
            focus: None,
            lens: [0.0, 0.0],
        }
    }
}

impl RenderSettings {
    /// The focus distance for a camera whose rays are `rays`: `focus`, or the eye's distance to the
    /// target.
    pub fn focus_distance(&self, rays: &camera::RayGenerator) -> f32 {
        self.focus.unwrap_or(rays.target_distance)
    }
}

/// Everything a backend needs to render one frame.
#[derive(Debug, Clone)]
pub struct View {
    pub camera: Camera,
    pub width: u32,
    pub height: u32,
    pub tf: Arc<TfTables>,
    pub window: Window,
    pub settings: RenderSettings,
}

/// A rendered frame: premultiplied linear RGBA per pixel, row 0 at the top; optional depth (world
/// distance from the eye along the ray, `f32::INFINITY` where the ray never reached `depth_opacity`).
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<[f32; 4]>,
    pub depth: Vec<f32>,
}

impl Image {
    /// 8-bit RGBA with straight (non-premultiplied) alpha, as PNG stores it.
    pub fn to_rgba8(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.rgba.len() * 4);
        for p in &self.rgba {
            let a = p[3].clamp(0.0, 1.0);
            let un = |c: f32| {
                if a > 0.0 {
                    (c / a).clamp(0.0, 1.0)
                } else {
                    0.0
                }
            };
            let q = |c: f32| (c * 255.0 + 0.5) as u8;
            out.extend_from_slice(&[q(un(p[0])), q(un(p[1])), q(un(p[2])), q(a)]);
        }
        out
    }
}

impl Image {
    /// Per-channel comparison of the 8-bit images (as PNG stores them): the fraction of channels within
    /// `tolerance` and the largest difference. Images of different sizes, or empty ones, share nothing:
    /// `(0.0, 255)`. The one definition the oracle tests and the benchmark's oracle check use.
    pub fn compare_rgba8(&self, other: &Image, tolerance: u8) -> (f64, u8) {
        let (pa, pb) = (self.to_rgba8(), other.to_rgba8());
        if pa.len() != pb.len() || pa.is_empty() {
            return (0.0, u8::MAX);
        }
        let mut within = 0usize;
        let mut worst = 0u8;
        for (x, y) in pa.iter().zip(&pb) {
            let d = x.abs_diff(*y);
            worst = worst.max(d);
            within += usize::from(d <= tolerance);
        }
        (within as f64 / pa.len() as f64, worst)
    }
}

/// Counters of one frame.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RenderStats {
    pub rays: u64,
    /// Samples taken from bricks (constant and empty nodes cost none).
    pub samples: u64,
    /// Node visits during kd-restart descents, per level.
    pub nodes_visited: Vec<u64>,
    /// Descents (kd-restart steps) taken.
    pub descents: u64,
    /// Descents answered by a recent one of a neighbouring ray instead (CPU caster,
    /// [`recent_descents`]); not counted in `descents` or `nodes_visited`.
    pub descents_reused: u64,
    /// Rays of a still pass that stopped at data not yet resident; they continue in the next pass (0 in
    /// interactive frames, whose rays never stop).
    pub rays_stopped: u64,
    /// Shadow cones traced ([`light`]): per lit sample in a still, per light-cache grid point in a
    /// frame (the CPU caster; the GPU traces one per lit sample in both).
    pub shadow_cones: u64,
    pub seconds: f64,
}

impl RenderStats {
    pub fn merge(&mut self, other: &RenderStats) {
        self.rays += other.rays;
        self.samples += other.samples;
        self.descents += other.descents;
        self.descents_reused += other.descents_reused;
        self.rays_stopped += other.rays_stopped;
        self.shadow_cones += other.shadow_cones;
        if self.nodes_visited.len() < other.nodes_visited.len() {
            self.nodes_visited.resize(other.nodes_visited.len(), 0);
        }
        for (a, b) in self.nodes_visited.iter_mut().zip(&other.nodes_visited) {
            *a += b;
        }
    }

    /// Deepest level any ray visited, if any.
    pub fn finest_level_visited(&self) -> Option<usize> {
        self.nodes_visited.iter().rposition(|&n| n > 0)
    }
}
