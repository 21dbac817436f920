//! The level-of-detail rule, defined once: which level of the tree a ray samples at distance `t`, how it
//! blends two levels, and how long its steps are. The CPU caster calls these functions; the GPU backend
//! builds its uniforms from [`Lod`] and its WGSL functions carry the same names (`lod_level`,
//! `lod_target_level`, `lod_line`, `lod_fine_weight`).
//!
//! # The rule
//!
//! A pixel's cone has diameter `c(t) = cone_base + cone_slope·t` (its footprint). A voxel of level `l` is
//! `r·N^-l` wide, `r` the root voxel's width. The *continuous level* is
//!
//! ```text
//! λ(t) = log_N( r / (lod_bias · c(t)) ) − LOD_SHIFT,     clamped to ≤ finest
//! ```
//!
//! A ray descends to the *fine* level `f = ⌈λ⌉` and samples `lerp(coarse, fine, w)` with the parent
//! ("coarse", level `f − 1`) and the fine weight `w = λ − (f − 1) ∈ (0, 1]`. With `λ = L + w` the fine
//! voxel is `lod_bias·c·N^(LOD_SHIFT − 1 + w)` wide and the coarse one `N` times that.
//!
//! Why `LOD_SHIFT = ½`: with no shift, the fine level's voxels range down to `c/N` — a third of a pixel in
//! a 27-tree — and one ray per pixel point-samples detail finer than its pixel: moiré on every data set
//! finer than the image. With the shift, the finest level sampled is never finer than `c/√N` (0.71 px for
//! N = 2, 0.58 px for N = 3) and only with a weight that goes to 0 there, while the log-weighted mean voxel
//! `w·log(fine) + (1−w)·log(coarse)` is `c·√N` for every `w`: each sample is an average over about a pixel,
//! which is what a filtered (mipmapped) image means. Jittered sub-pixel rays ([`super::subpixel`]) remove
//! the rest of the aliasing in stills. Orthographic views have a constant cone, so a constant level.
//!
//! # Blend weight along a ray
//!
//! `λ(t)` costs a logarithm. Inside one node a ray samples along the chord of `λ` between the node's entry
//! and exit ([`Lod::line`]): linear in `t`, exact at both ends, so the weight is continuous across nodes
//! and never needs a `ln` per sample. `λ` decreases along a perspective ray (`c` grows), so the weight at
//! the exit bounds the weights inside.

use glam::Vec3;

use super::RenderSettings;
use super::camera::RayGenerator;
use crate::volume::VolumeInfo;

/// Levels the casters support (per-level step lengths; GPU counters). gigavox's deepest legal tree
/// (virtual resolution 2²², M ≥ 4, N = 2) has 21.
pub const MAX_LEVELS: usize = 24;

/// How many levels coarser than "voxel = footprint" a ray samples; see the module docs.
pub const LOD_SHIFT: f32 = 0.5;

/// Stands in for an unbounded level (a zero footprint): far above any tree's finest level, and finite
/// so that the GPU never sees an infinity in a uniform.
const UNBOUNDED_LEVEL: f32 = 1.0e6;

/// The per-frame constants of the level-of-detail rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lod {
    /// `λ(t) = level_offset − ln(c(t))·inv_ln_n` before the clamp: `log_N(r / lod_bias) − LOD_SHIFT`.
    pub level_offset: f32,
    /// `1 / ln N`.
    pub inv_ln_n: f32,
    pub cone_base: f32,
    pub cone_slope: f32,
    /// The finest level of the tree's data.
    pub finest: u32,
    /// `λ` never exceeds it: `finest`, or `finest + octaves` with amplification ([`super::amplify`]),
    /// whose virtual levels have steps of their own.
    pub cap: u32,
    /// World step length of each level (virtual ones included): `step_voxels` times the level's voxel
    /// width.
    pub level_step: [f32; MAX_LEVELS],
    /// Brick-space gradient → world-space gradient direction (1/spacing, up to a common factor).
    pub gradient_scale: Vec3,
}

/// The continuous level along a ray inside one node: `λ(t) ≈ a + b·t` (the chord between the node's
/// entry and exit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LodLine {
    pub a: f32,
    pub b: f32,
}

impl LodLine {
    /// The chord through `(t_entry, l0)` and `(t_exit, l1)` (constant `l0` over an empty or unbounded
    /// span): a primary ray's level inside a node, and a shadow cone's ([`super::light`]).
    #[inline]
    pub fn chord(l0: f32, l1: f32, t_entry: f32, t_exit: f32) -> Self {
        let span = t_exit - t_entry;
        if span > 0.0 && span.is_finite() {
            let b = (l1 - l0) / span;
            Self {
                a: l0 - b * t_entry,
                b,
            }
        } else {
            Self { a: l0, b: 0.0 }
        }
    }

    #[inline]
    pub fn level(&self, t: f32) -> f32 {
        self.a + self.b * t
    }
}

impl Lod {
    pub fn new(info: &VolumeInfo, settings: &RenderSettings, rays: &RayGenerator) -> Self {
        let tree = info.tree;
        let inv_ln_n = 1.0 / (tree.n as f32).ln();
        let root_voxel = info.voxel_world_size(0);
        let level_offset = if settings.lod_bias > 0.0 {
            ((root_voxel / settings.lod_bias).ln() * inv_ln_n - LOD_SHIFT)
                .clamp(-UNBOUNDED_LEVEL, UNBOUNDED_LEVEL)
        } else {
            UNBOUNDED_LEVEL
        };
        let cap = tree.finest_level() + settings.amplify.virtual_levels(&tree);
        let mut level_step = [0.0; MAX_LEVELS];
        let finest_voxel = info.voxel_world_size(tree.finest_level());
        for (level, step) in level_step.iter_mut().enumerate().take(cap as usize + 1) {
            let level = level as u32;
            let voxel = if level <= tree.finest_level() {
                info.voxel_world_size(level)
            } else {
                finest_voxel / (tree.n as f32).powi((level - tree.finest_level()) as i32)
            };
            *step = settings.step_voxels * voxel;
        }
        let spacing = Vec3::new(
            info.spacing[0] as f32,
            info.spacing[1] as f32,
            info.spacing[2] as f32,
        );
        Self {
            level_offset,
            inv_ln_n,
            cone_base: rays.cone_base,
            cone_slope: rays.cone_slope,
            finest: tree.finest_level(),
            cap,
            level_step,
            gradient_scale: spacing.recip() * spacing.max_element(),
        }
    }

    /// The continuous level `λ(t)` (see the module docs); the cap where the cone is empty.
    #[inline]
    pub fn level(&self, t: f32) -> f32 {
        self.level_of_footprint(self.cone_base + self.cone_slope * t)
    }

    /// The continuous level for a cone of diameter `cone` (world units): a pixel's footprint, or a
    /// shadow cone's ([`super::light`]); the cap where the cone is empty.
    #[inline]
    pub fn level_of_footprint(&self, cone: f32) -> f32 {
        if cone <= 0.0 {
            return self.cap as f32;
        }
        (self.level_offset - cone.ln() * self.inv_ln_n).min(self.cap as f32)
    }

    /// The level a descent at distance `t` aims for: the fine level `⌈λ(t)⌉` (≥ 0).
    #[inline]
    pub fn target_level(&self, t: f32) -> u32 {
        target_of(self.level(t))
    }

    /// The chord of `λ` over `[t_entry, t_exit]`: what a ray uses for every sample inside one node.
    #[inline]
    pub fn line(&self, t_entry: f32, t_exit: f32) -> LodLine {
        self.line_from(self.level(t_entry), t_entry, t_exit)
    }

    /// [`Self::line`] given `l0 = λ(t_entry)`, which a descent at `t_entry` has already computed: one
    /// logarithm fewer per node.
    #[inline]
    pub fn line_from(&self, l0: f32, t_entry: f32, t_exit: f32) -> LodLine {
        LodLine::chord(l0, self.level(t_exit), t_entry, t_exit)
    }

    /// World step length of `level`.
    #[inline]
    pub fn step(&self, level: u32) -> f32 {
        self.level_step[level as usize]
    }

    /// The step inside a data node of `node_level` entered at continuous level `level`: the node's own
    /// level's, or, for a finest-level node sampled past the finest level (amplification), the virtual
    /// level's the entry wants. The level only coarsens along a ray, so the entry's is the finest needed.
    #[inline]
    pub fn march_step(&self, node_level: u32, level: f32) -> f32 {
        if node_level == self.finest && level > self.finest as f32 {
            self.step(target_of(level).min(self.cap))
        } else {
            self.step(node_level)
        }
    }
}

/// `⌈max(λ, 0)⌉`.
#[inline]
pub fn target_of(level: f32) -> u32 {
    level.max(0.0).ceil() as u32
}

/// The weight of `fine_level` in the blend with its parent at continuous level `level`: 1 samples the
/// fine level alone, 0 the parent alone.
#[inline]
pub fn fine_weight(level: f32, fine_level: u32) -> f32 {
    (level - (fine_level as f32 - 1.0)).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::camera::Camera;
    use crate::tree::TreeShape;

    fn make_lod(n: u32, camera: Camera, size: u32, lod_bias: f32) -> (Lod, VolumeInfo) {
        let tree = TreeShape::new(n, 8, 8).unwrap();
        let info = VolumeInfo::unit_cube("test", tree);
        let rays = camera.rays(size, size).unwrap();
        let settings = RenderSettings {
            lod_bias,
            ..Default::default()
        };
        (Lod::new(&info, &settings, &rays), info)
    }

    #[test]
    fn orthographic_level_is_where_a_voxel_is_root_over_n_to_the_level() {
        for n in [2u32, 3] {
            // Frame width 1 over 64 pixels: footprint 1/64 everywhere.
            let camera = Camera {
                eye: Vec3::new(0.5, 0.5, -1.0),
                target: Vec3::splat(0.5),
                up: Vec3::Y,
                projection: crate::render::camera::Projection::Orthographic { width: 1.0 },
            };
            let (lod, info) = make_lod(n, camera, 64, 1.0);
            let root = info.voxel_world_size(0);
            let expected = (root * 64.0).ln() / (n as f32).ln() - 0.5;
            for t in [0.0, 0.5, 3.0] {
                assert!(
                    (lod.level(t) - expected).abs() < 1e-5,
                    "{n}: {}",
                    lod.level(t)
                );
            }
            // The fine level's voxel is at least footprint/√N; its parent's at most footprint·√N·N.
            let f = lod.target_level(1.0);
            let fine_voxel = info.voxel_world_size(f);
            let footprint = 1.0 / 64.0;
            assert!(fine_voxel >= footprint / (n as f32).sqrt() * 0.999);
            assert!(fine_voxel <= footprint * (n as f32).sqrt() * 1.001);
            // The log-weighted mean voxel is footprint·√N.
            let w = fine_weight(lod.level(1.0), f);
            let coarse_voxel = fine_voxel * n as f32;
            let mean = (w * fine_voxel.ln() + (1.0 - w) * coarse_voxel.ln()).exp();
            assert!(
                (mean / (footprint * (n as f32).sqrt()) - 1.0).abs() < 1e-3,
                "{n}: mean voxel {mean}"
            );
        }
    }

    #[test]
    fn perspective_level_drops_by_one_each_time_the_distance_grows_n_fold() {
        for n in [2u32, 3] {
            let (lod, _) = make_lod(n, Camera::framing(Vec3::ONE), 256, 1.0);
            for t in [0.01f32, 0.3, 1.0] {
                let d = lod.level(t) - lod.level(t * n as f32);
                if lod.level(t) < lod.finest as f32 {
                    assert!((d - 1.0).abs() < 1e-4, "{n} at {t}: {d}");
                }
            }
            // lod_bias scales the footprint: a bias of N is one level coarser.
            let (coarser, _) = make_lod(n, Camera::framing(Vec3::ONE), 256, n as f32);
            assert!((lod.level(2.0) - coarser.level(2.0) - 1.0).abs() < 1e-4);
            // A tiny bias forces the finest level; a zero one too.
            let (forced, _) = make_lod(n, Camera::framing(Vec3::ONE), 256, 1e-6);
            assert_eq!(forced.target_level(2.0), forced.finest);
            let (zero, _) = make_lod(n, Camera::framing(Vec3::ONE), 256, 0.0);
            assert_eq!(zero.target_level(2.0), zero.finest);
        }
    }

    #[test]
    fn blend_weight_is_continuous_along_a_ray_across_nodes_and_levels() {
        for n in [2u32, 3] {
            let (lod, _) = make_lod(n, Camera::framing(Vec3::ONE), 512, 1.0);
            // Nodes along a ray: boundaries at geometric spacing, as a ray crossing ever coarser nodes.
            let mut bounds = vec![0.05f32];
            while *bounds.last().unwrap() < 4.0 {
                let t = *bounds.last().unwrap();
                bounds.push(t * 1.07 + 0.01);
            }
            let mut prev: Option<(f32, f32)> = None; // (t, blended level)
            for pair in bounds.windows(2) {
                let line = lod.line(pair[0], pair[1]);
                // Exact at both ends.
                assert!((line.level(pair[0]) - lod.level(pair[0])).abs() < 1e-4);
                assert!((line.level(pair[1]) - lod.level(pair[1])).abs() < 1e-4);
                for k in 0..=8 {
                    let t = pair[0] + (pair[1] - pair[0]) * k as f32 / 8.0;
                    let l = line.level(t);
                    // Within the chord error of the true curve.
                    assert!(
                        (l - lod.level(t)).abs() < 0.01,
                        "{t}: {l} vs {}",
                        lod.level(t)
                    );
                    if let Some((tp, lp)) = prev {
                        // Continuous and monotone: no jump larger than the slope allows.
                        let slope = (1.0 / (tp.max(1e-3) * (n as f32).ln())) * 1.5;
                        assert!(l <= lp + 1e-4 && lp - l <= slope * (t - tp) + 1e-4, "{t}");
                    }
                    prev = Some((t, l));
                }
            }
            // The sampled field mixes two levels whose weights sum to one and change continuously as the
            // fine level switches: at λ = L exactly, level L alone (w = 1 of fine L == w = 0 of fine L+1).
            let l = 3.0f32;
            assert_eq!(fine_weight(l, 3), 1.0);
            assert_eq!(fine_weight(l, 4), 0.0);
            assert!(fine_weight(l + 1e-5, 4) < 2e-5);
            assert!(fine_weight(l + 1e-3, 4) < 2e-3);
            assert_eq!(target_of(l), 3);
            assert_eq!(target_of(l + 1e-3), 4);
        }
    }
}
